"""
The launch file against stub ``launch``/``launch_ros`` modules, setup.py and package.xml.

ROS 2's ``launch`` is not on PyPI here (the PyPI package of that name is another one), so the
modules the launch file imports are stubs that record what it builds: its arguments, its
nodes with their executables, parameters and conditions. The executables are checked against
the console scripts setup.py declares (read by running setup.py with ``setuptools.setup``
replaced), so a launch file naming an executable the package does not install fails.
"""

import os
import runpy
import sys
import types
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest
import setuptools

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / 'launch' / 'tractor_pitch.launch.py'


class _Recorded:
    """A stub launch entity: keeps its positional and keyword arguments."""

    def __init__(self, *args, **kwargs):
        self.args = args
        self.kwargs = kwargs

    def __repr__(self):
        return f'{type(self).__name__}{self.args}{self.kwargs}'


def _stub_class(name):
    return type(name, (_Recorded,), {})


STUBS = {
    'launch': ['LaunchDescription'],
    'launch.actions': ['DeclareLaunchArgument'],
    'launch.conditions': ['IfCondition', 'UnlessCondition'],
    'launch.substitutions': ['LaunchConfiguration', 'PathJoinSubstitution',
                             'PythonExpression'],
    'launch_ros': [],
    'launch_ros.actions': ['Node'],
    'launch_ros.substitutions': ['FindPackageShare'],
}


@pytest.fixture
def description(monkeypatch):
    """Build the launch file's description against the stubs."""
    for module_name, classes in STUBS.items():
        module = types.ModuleType(module_name)
        for cls in classes:
            setattr(module, cls, _stub_class(cls))
        monkeypatch.setitem(sys.modules, module_name, module)
    namespace = runpy.run_path(str(LAUNCH_FILE))
    return namespace['generate_launch_description']()


@pytest.fixture(scope='module')
def setup_kwargs():
    """Return the keyword arguments setup.py passes to setuptools.setup (source tree)."""
    captured = {}
    original = setuptools.setup
    cwd = Path.cwd()
    try:
        setuptools.setup = lambda **kwargs: captured.update(kwargs)
        os.chdir(ROOT)
        runpy.run_path(str(ROOT / 'setup.py'), run_name='__main__')
    finally:
        setuptools.setup = original
        os.chdir(cwd)
    return captured


def _entities(description, kind):
    (entities,) = description.args
    return [e for e in entities if type(e).__name__ == kind]


def _configurations(value):
    """Names of every LaunchConfiguration inside a (nested) launch value."""
    if type(value).__name__ == 'LaunchConfiguration':
        yield value.args[0]
    elif isinstance(value, _Recorded):
        for item in (*value.args, *value.kwargs.values()):
            yield from _configurations(item)
    elif isinstance(value, dict):
        for item in value.values():
            yield from _configurations(item)
    elif isinstance(value, (list, tuple)):
        for item in value:
            yield from _configurations(item)


def _console_scripts(setup_kwargs):
    return {line.split('=')[0].strip(): line.split('=')[1].strip()
            for line in setup_kwargs['entry_points']['console_scripts']}


def test_the_launch_arguments_are_declared_and_every_one_used_is_declared(description):
    declared = [a.args[0] for a in _entities(description, 'DeclareLaunchArgument')]
    assert {'params_file', 'use_sim_time', 'namespace', 'replay', 'bag', 'simulator',
            'controller'} <= set(declared)
    assert len(declared) == len(set(declared))
    used = set(_configurations(_entities(description, 'Node')))
    assert used <= set(declared), used - set(declared)
    assert set(declared) <= used, set(declared) - used     # none declared in vain
    for arg in _entities(description, 'DeclareLaunchArgument'):
        assert arg.kwargs['description'] and 'default_value' in arg.kwargs


def test_every_node_runs_an_executable_that_setup_py_installs(description, setup_kwargs):
    scripts = _console_scripts(setup_kwargs)
    nodes = _entities(description, 'Node')
    assert {n.kwargs['executable'] for n in nodes} == {
        'pitch_estimator', 'bag_replay', 'tractor_sim', 'suspension_controller'}
    for node in nodes:
        assert node.kwargs['package'] == 'tractor_pitch_ros'
        assert node.kwargs['executable'] in scripts, node.kwargs['executable']
    assert scripts['tractor_sim'] == 'tractor_pitch_ros.nodes.sim_node:main'
    assert scripts['suspension_controller'] == 'tractor_pitch_ros.nodes.controller_node:main'


def test_the_estimator_always_runs_and_the_others_on_their_arguments(description):
    nodes = {n.kwargs['executable']: n for n in _entities(description, 'Node')}
    assert 'condition' not in nodes['pitch_estimator'].kwargs
    for executable, argument in (('bag_replay', 'replay'), ('tractor_sim', 'simulator'),
                                 ('suspension_controller', 'controller')):
        condition = nodes[executable].kwargs['condition']
        assert type(condition).__name__ == 'IfCondition'
        assert list(_configurations(condition)) == [argument]
    for node in nodes.values():
        assert list(_configurations(node.kwargs['namespace'])) == ['namespace']


def test_the_nodes_read_the_parameter_file_and_sim_time_the_replay_publishes_clock(description):
    nodes = {n.kwargs['executable']: n for n in _entities(description, 'Node')}
    for executable in ('pitch_estimator', 'tractor_sim', 'suspension_controller'):
        params = nodes[executable].kwargs['parameters']
        assert list(_configurations(params[0])) == ['params_file']
        assert list(_configurations(params[1]['use_sim_time'])) == ['use_sim_time']
    replay = nodes['bag_replay'].kwargs['parameters'][0]
    assert {'bag', 'clock', 'rate'} <= set(replay) and 'use_sim_time' not in replay
    # Replay parameter names are the node's own options.
    from tractor_pitch_ros.node_parameters import REPLAY_OPTIONS
    assert set(replay) <= {o.name for o in REPLAY_OPTIONS}


def test_the_default_parameter_file_is_the_shipped_one(description):
    (params_file,) = [a for a in _entities(description, 'DeclareLaunchArgument')
                      if a.args[0] == 'params_file']
    default = params_file.kwargs['default_value']
    share, *parts = default.args[0]
    assert share.args == ('tractor_pitch_ros',) and parts == ['config', 'paper_tractor.yaml']
    assert (ROOT / 'config' / 'paper_tractor.yaml').is_file()


def test_setup_py_installs_the_launch_file_and_package_xml_declares_ros2launch(setup_kwargs):
    installed = {dest: files for dest, files in setup_kwargs['data_files']}
    assert 'launch/tractor_pitch.launch.py' in installed['share/tractor_pitch_ros/launch']
    depends = {e.text for e in ElementTree.parse(ROOT / 'package.xml').getroot()
               if e.tag == 'exec_depend'}
    assert {'ros2launch', 'ament_index_python'} <= depends
