"""
The closed loop over real DDS, and the new nodes' parameters (issue #14).

tractor_sim, pitch_estimator and suspension_controller run as three processes.
"""

import json
import math

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

from tractor_pitch_ros.bag.reader import open_bag
from tractor_pitch_ros.cli.closed_loop import run_closed_loop
from tractor_pitch_ros.config import check_sections, read_parameter_file, shipped_config_path
from tractor_pitch_ros.core.control import CONTROLLER_FIELD_NAMES
from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.node_parameters import CONTROLLER_NODE, SIM_NODE, declared_names

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def loop(tmp_path_factory):
    out = tmp_path_factory.mktemp('loop')
    run = run_closed_loop(out, controller='both', manoeuvre='brake', accel_g=-0.5,
                          overrides={'driveline': '4x2', 'brake_location': 'body'})
    return out, run


def test_the_loop_closes_commands_reach_the_actuator(loop):
    out, run = loop
    truth = run.truth
    duration = truth['time_s'][-1]
    assert duration > 4.0
    latency = np.genfromtxt(out / 'latency.csv', delimiter=',', names=True)
    # One command per IMU sample answered (500 Hz); best effort on a busy machine may lose a
    # few, never most.
    assert latency.size > 0.5 * 500 * duration
    # The hops: publish -> command received, -> applied; how far the step ran behind.
    assert {'wall_received_ms', 'wall_latency_ms', 'step_behind_ms'} <= set(latency.dtype.names)
    received = latency['wall_received_ms'][np.isfinite(latency['wall_received_ms'])]
    applied = latency['wall_latency_ms'][np.isfinite(latency['wall_latency_ms'])]
    assert np.median(applied) >= np.median(received)
    force = truth['actuator_force_n']
    assert np.max(np.abs(force)) > 100.0
    assert np.max(np.abs(force)) <= 15000.0
    assert np.all(np.isfinite(truth['actuator_command_n']))


def test_summary_has_the_contract_keys(loop):
    _, run = loop
    s = run.summary
    for key in ('controller', 'peak_pitch_deg', 'steady_pitch_deg', 'peak_force_n',
                'loop_latency_p99_ms', 'share_p95_error'):
        assert key in s
    assert s['controller'] == 'both'
    assert all(math.isfinite(s[k]) for k in ('peak_pitch_deg', 'steady_pitch_deg',
                                             'peak_force_n', 'loop_latency_p99_ms'))
    json.dumps(s)


def test_the_run_is_recorded_as_a_bag_and_estimates(loop):
    out, run = loop
    with open_bag(out / 'bag') as bag:
        topics = set(bag.topics)
    assert {'/imu', '/wheel_torque', '/brake_torque', '/wheel_slip',
            '/ground_speed'} <= topics
    assert run.estimate['time_s'].size > 1000


def test_sim_and_controller_parameters_are_in_the_suite_tables():
    assert {'front_actuator_bandwidth_hz', 'front_actuator_delay_s', 'manoeuvre',
            'out_dir'} <= declared_names(SIM_NODE)
    assert set(CONTROLLER_FIELD_NAMES) <= declared_names(CONTROLLER_NODE)
    # The shipped config (with the actuator keys) passes the CLIs' unknown-key check.
    path = shipped_config_path()
    check_sections(path, read_parameter_file(path))


def test_a_controller_section_is_checked(tmp_path):
    good = tmp_path / 'good.yaml'
    good.write_text('suspension_controller:\n  ros__parameters:\n    pitch_gain_n_rad: 1.0\n')
    check_sections(good, read_parameter_file(good))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('suspension_controller:\n  ros__parameters:\n    pitch_gain_n_ra: 1.0\n')
    with pytest.raises(ParameterError, match='did you mean pitch_gain_n_rad'):
        check_sections(bad, read_parameter_file(bad))


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def test_controller_declares_its_gains_with_ranges(context):
    from tractor_pitch_ros.nodes.controller_node import ControllerNode
    node = ControllerNode(context=context,
                          parameter_overrides=[Parameter('mode', value='feedback')])
    try:
        assert node.settings.mode == 'feedback'
        desc = node.describe_parameter('pitch_gain_n_rad')
        assert desc.floating_point_range[0].from_value == 0.0
        assert 'N/rad' in desc.description
    finally:
        node.destroy_node()


def test_controller_refuses_a_gain_out_of_range(context):
    from tractor_pitch_ros.nodes.controller_node import ControllerNode
    with pytest.raises(ParameterError, match='pitch_rate_gain_n_s_rad'):
        ControllerNode(context=context,
                       parameter_overrides=[Parameter('pitch_rate_gain_n_s_rad', value=-5.0)])


def _sim_node(**kwargs):
    from tractor_pitch_ros.nodes.sim_node import SimNode
    return SimNode(**kwargs)


def _controller_node(**kwargs):
    from tractor_pitch_ros.nodes.controller_node import ControllerNode
    return ControllerNode(**kwargs)


@pytest.mark.parametrize('make', [_sim_node, _controller_node], ids=['sim', 'controller'])
def test_realtime_priority_is_a_read_only_parameter_in_0_99(context, make):
    node = make(context=context, parameter_overrides=[Parameter('realtime_priority', value=7)])
    try:
        assert node.get_parameter('realtime_priority').value == 7
        desc = node.describe_parameter('realtime_priority')
        assert desc.read_only
        assert (desc.integer_range[0].from_value, desc.integer_range[0].to_value) == (0, 99)
    finally:
        node.destroy_node()
    assert 'realtime_priority' in declared_names(SIM_NODE) & declared_names(CONTROLLER_NODE)


@pytest.mark.parametrize('make', [_sim_node, _controller_node], ids=['sim', 'controller'])
def test_realtime_priority_out_of_range_is_refused(context, make):
    with pytest.raises(ParameterError, match='realtime_priority'):
        make(context=context, parameter_overrides=[Parameter('realtime_priority', value=100)])


def test_closed_loop_refuses_a_priority_out_of_range(tmp_path):
    with pytest.raises(ParameterError, match='--realtime-priority 100'):
        run_closed_loop(tmp_path, realtime_priority=100)
