"""
Parameters at the nodes over real DDS: typos in a parameter file and rejected changes.

A node warns once at start-up about each key of its sections (``/**`` and its own name) it
does not declare, naming the closest known name, and runs on. Every rejected run-time change
(an undeclared name, a NaN, a read-only parameter, a range) is counted on ``/diagnostics``
and logged with the name and the reason.
"""

import math
import os
import re
import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from dds_peer import NodeAndPeer, wait_for
from test_bag_reader import joint_state_bag
from tractor_pitch_ros.nodes import processes
from tractor_pitch_ros.nodes.estimator_node import EstimatorNode

pytestmark = pytest.mark.ros

TYPOS = """\
/**:
  ros__parameters:
    mas_kg: 4000.0
    rate: 2.0
    zzzz: 1
pitch_estimator:
  ros__parameters:
    frame_idd: base_link
    input_timeout_s: 5e-1
bag_replay:
  ros__parameters:
    rat: 1.0
some_other_node:
  ros__parameters:
    foo: 1
"""
"""Keys of every kind: the estimator's sections, the replay node's, a node outside the suite."""


def warnings_in(log: Path) -> list[str]:
    """Return the texts of the undeclared-parameter warnings a node logged."""
    return re.findall(r'\[WARN\] \[[0-9.]+\] \[\w+\]: (undeclared parameter .*)',
                      log.read_text())


@pytest.fixture
def env():
    return processes.ros_env(int(os.environ['ROS_DOMAIN_ID']))


def test_the_estimator_warns_once_per_undeclared_key_of_its_sections_and_runs(tmp_path, env):
    params = tmp_path / 'typos.yaml'
    params.write_text(TYPOS)
    log = tmp_path / 'estimator.log'
    context = rclpy.Context()
    rclpy.init(context=context)
    peer = rclpy.create_node('typo_test_peer', context=context)
    statuses = []
    peer.create_subscription(DiagnosticArray, '/diagnostics',
                             lambda msg: statuses.extend(s.name for s in msg.status), 10)
    estimator = processes.start_estimator(env, params_file=params, log=log,
                                          parameters=['diagnostics_period_s:=0.2'])
    try:
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(peer)
        deadline = time.monotonic() + 30.0
        while not any(s.startswith('pitch_estimator: filter') for s in statuses):
            assert time.monotonic() < deadline, log.read_text()
            assert estimator.poll() is None, log.read_text()
            executor.spin_once(timeout_sec=0.1)
    finally:
        assert processes.stop(estimator) == 0, log.read_text()
        peer.destroy_node()
        rclpy.shutdown(context=context)
    assert warnings_in(log) == [
        'undeclared parameter frame_idd ignored (from --params-file or -p); did you mean '
        'frame_id?',
        'undeclared parameter mas_kg ignored (from --params-file or -p); did you mean mass_kg?',
        'undeclared parameter rate ignored (from --params-file or -p); bag_replay declares it, '
        'pitch_estimator does not',
        'undeclared parameter zzzz ignored (from --params-file or -p)',
    ]


def test_bag_replay_warns_about_the_undeclared_keys_of_its_sections(tmp_path, env):
    params = tmp_path / 'typos.yaml'
    params.write_text(TYPOS)
    log = tmp_path / 'replay.log'
    bag = joint_state_bag(tmp_path / 'bag', n=5, period_ns=1_000_000)
    replay = processes.start_replay(env, bag, ['--ros-args', '--params-file', str(params)],
                                    log=log)
    assert replay.wait(timeout=60) == 0, log.read_text()
    assert warnings_in(log) == [
        'undeclared parameter mas_kg ignored (from --params-file or -p); did you mean mass_kg '
        '(a parameter of pitch_estimator)?',
        'undeclared parameter rat ignored (from --params-file or -p); did you mean rate?',
        'undeclared parameter zzzz ignored (from --params-file or -p)',
    ]


class Node(NodeAndPeer):
    """The estimator in-process with a peer that calls its parameter service over DDS."""

    def __init__(self) -> None:
        super().__init__(lambda context: EstimatorNode(context=context, parameter_overrides=[
            Parameter('executor', value='single_threaded'),
            Parameter('diagnostics_period_s', value=0.1)]), 'parameter_test_peer')
        self.client = self.peer.create_client(SetParameters, '/pitch_estimator/set_parameters')
        self.filter_values: list[dict[str, str]] = []
        self.peer.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.start(SingleThreadedExecutor(context=self.context))
        assert self.client.wait_for_service(timeout_sec=10.0)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith('filter'):
                self.filter_values.append({kv.key: kv.value for kv in status.values})

    def set(self, name, value):
        request = SetParameters.Request(parameters=[Parameter(name, value=value)
                                                    .to_parameter_msg()])
        future = self.client.call_async(request)
        wait_for(future.done, timeout=10.0)
        return future.result().results[0]


@pytest.fixture
def node():
    n = Node()
    yield n
    n.close()


@pytest.mark.parametrize('name, value, reason, logged', [
    ('mas_kg', 4000.0, 'mas_kg: undeclared parameter; did you mean mass_kg?',
     'mas_kg: undeclared parameter; did you mean mass_kg?'),
    ('input_timeout_s', math.nan, 'input_timeout_s out of range',
     'input_timeout_s = nan is out of range: allowed [0.001, 3600]'),
    ('qos_depth', 5, 'read-only', 'qos_depth is read-only; it is set at start-up'),
    ('mass_kg', 2500, 'type', 'mass_kg must be of type DOUBLE, got INTEGER'),
    ('mass_kg', -5.0, 'out of range', 'mass_kg = -5.0 is out of range: allowed [0, 1e+06]'),
    ('cg_to_front_axle_m', 2.5, 'outside the wheelbase',
     'cg_to_front_axle_m = 2.5 m puts the centre of gravity outside the wheelbase'),
])
def test_every_rejected_change_is_counted_with_its_name_and_reason(node, name, value, reason,
                                                                   logged):
    result = node.set(name, value)
    assert not result.successful
    assert reason in result.reason
    accepted = node.set('pole_height_m', 0.4)
    assert accepted.successful, accepted.reason
    wait_for(lambda: node.filter_values
             and node.filter_values[-1]['parameter_changes_accepted'] == '1', timeout=20.0)
    values = node.filter_values[-1]
    assert values['parameter_changes_rejected'] == '1'
    assert values['last_parameter_rejection'].startswith(logged)
    assert node.node.get_parameter('frame_id').value == 'base_link'
