"""
Launch the pitch estimator; optionally a bag replay with /clock, the simulator, the controller.

::

    ros2 launch tractor_pitch_ros tractor_pitch.launch.py
    ros2 launch tractor_pitch_ros tractor_pitch.launch.py replay:=true bag:=b use_sim_time:=true
    ros2 launch tractor_pitch_ros tractor_pitch.launch.py simulator:=true controller:=true

Arguments: ``params_file`` (one ROS parameter file for every node, default the shipped paper
tractor, ``config/paper_tractor.yaml``), ``use_sim_time`` (the nodes follow ``/clock``; set
it with ``replay:=true``, whose ``bag_replay`` publishes ``/clock`` from the bag's time),
``namespace`` (of every node; the relative topics follow it, ``/diagnostics`` and
``/clock`` stay absolute), ``replay`` and ``bag`` (play a recording into the estimator),
``replay_rate``, ``simulator`` (``tractor_sim``: the truth model publishing the input topics)
and ``controller`` (``suspension_controller``: the active suspension's reference controller
fed by ``pitch_feedforward``).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'tractor_pitch_ros'

ARGUMENTS = (
    ('params_file', PathJoinSubstitution([FindPackageShare(PACKAGE), 'config',
                                          'paper_tractor.yaml']),
     'ROS parameter file of every node (vehicle, filter and node parameters)'),
    ('use_sim_time', 'false', 'follow /clock (true with replay:=true)'),
    ('namespace', '', 'namespace of every node and its relative topics'),
    ('replay', 'false', 'play the recording `bag` into the estimator, publishing /clock'),
    ('bag', '', 'recording to replay: bag folder or .mcap/.db3 file'),
    ('replay_rate', '1.0', 'playback rate of the replay'),
    ('clock_hz', '100.0', 'rate of the replay\'s /clock, Hz'),
    ('simulator', 'false', 'run the truth model (tractor_sim) publishing the input topics'),
    ('controller', 'false', 'run the reference suspension controller (suspension_controller)'),
)
"""(name, default, description) of each launch argument."""


def generate_launch_description() -> LaunchDescription:
    """Declare the arguments and the nodes (the optional ones under their conditions)."""
    arg = LaunchConfiguration
    common = {'namespace': arg('namespace'), 'output': 'screen'}
    parameters = [arg('params_file'), {'use_sim_time': arg('use_sim_time')}]
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, default, text in ARGUMENTS),
        Node(package=PACKAGE, executable='pitch_estimator', name='pitch_estimator',
             parameters=parameters, **common),
        # The replay publishes /clock from the bag's time; it runs on the wall clock itself.
        Node(package=PACKAGE, executable='bag_replay', name='bag_replay',
             parameters=[{'bag': arg('bag'), 'rate': arg('replay_rate'),
                          'clock': arg('clock_hz')}],
             condition=IfCondition(arg('replay')), **common),
        Node(package=PACKAGE, executable='tractor_sim', name='tractor_sim',
             parameters=parameters, condition=IfCondition(arg('simulator')), **common),
        Node(package=PACKAGE, executable='suspension_controller',
             name='suspension_controller', parameters=parameters,
             condition=IfCondition(arg('controller')), **common),
    ])
