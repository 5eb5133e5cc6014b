"""Build script of the tractor_pitch_ros ament_python package."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'tractor_pitch_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml', 'LICENSE']),
        (f'share/{PACKAGE}/launch', glob('launch/*.launch.py')),
        (f'share/{PACKAGE}/config', glob('config/*.yaml')),
        (f'share/{PACKAGE}/config/design', glob('config/design/*.yaml')),
        (f'share/{PACKAGE}/config/manoeuvres', glob('config/manoeuvres/*.yaml')),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='tractor_pitch_ros developers',
    maintainer_email='dev@tractor-pitch.invalid',
    description='Online anti-dive line and pitch estimation for suspended-front-axle tractors.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'tractor-pitch = tractor_pitch_ros.cli:main',
            'pitch_estimator = tractor_pitch_ros.nodes.estimator_node:main',
            'bag_replay = tractor_pitch_ros.nodes.replay_node:main',
            'tractor_sim = tractor_pitch_ros.nodes.sim_node:main',
            'suspension_controller = tractor_pitch_ros.nodes.controller_node:main',
        ],
    },
)
