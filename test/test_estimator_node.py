"""
The estimator node in-process: real DDS, an executor in a thread, its own rclpy Context.

Bad input at the node (NaN, wrong joint names, mismatched array lengths, out-of-order and
future stamps, a silent input, invalid parameter changes): the node keeps running, counts and
reports each on /diagnostics, and recovers when good data returns.
"""

import math
import re
import threading
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rcl_interfaces.srv import SetParameters
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from dds_peer import NodeAndPeer, wait_for
from tractor_pitch_ros.bag.contract import DEFAULT_JOINT_NAMES
from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.params import GRAVITY_M_S2, TractorParams
from tractor_pitch_ros.nodes import outputs
from tractor_pitch_ros.nodes.estimator_node import (EstimatorNode, InputStats,
                                                    RATE_CHANGE_GAPS, make_executor, spin)

pytestmark = pytest.mark.ros

RATE_HZ = 100.0
DECEL = 0.3 * GRAVITY_M_S2


class Harness(NodeAndPeer):
    """
    The node under test plus a peer node that feeds inputs and records outputs.

    Both are served by the executor the node's ``executor`` parameter names (the one its
    ``main()`` would use), spinning in a thread.
    """

    def __init__(self, overrides: list[Parameter] | None = None,
                 executor: str = 'single_threaded') -> None:
        overrides = [Parameter('executor', value=executor), *(overrides or [])]
        super().__init__(lambda context: EstimatorNode(context=context,
                                                       parameter_overrides=overrides),
                         'estimator_node_test_peer')
        qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = {
            'wheel_torque': self.peer.create_publisher(JointState, 'wheel_torque', qos),
            'brake_torque': self.peer.create_publisher(JointState, 'brake_torque', qos),
            'wheel_slip': self.peer.create_publisher(JointState, 'wheel_slip', qos),
            'ground_speed': self.peer.create_publisher(TwistStamped, 'ground_speed', qos),
            'imu': self.peer.create_publisher(Imu, 'imu', qos),
        }
        self.estimates: list[JointState] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.peer.create_subscription(JointState, 'pitch_estimate', self._on_estimate, qos)
        self.peer.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.start(make_executor(self.node))
        self.t0 = time.time() - 30.0
        self.tick = 0
        wait_for(lambda: all(p.get_subscription_count() > 0 for p in self.pubs.values()))

    def _on_estimate(self, msg: JointState) -> None:
        with self.lock:
            self.estimates.append(msg)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        with self.lock:
            self.diagnostics.append(msg)

    def stamp_s(self, tick: int) -> float:
        return self.t0 + tick / RATE_HZ

    def good(self, role: str, tick: int):
        """Build a consistent message of ``role`` for a steady -0.3 g braking run at ``tick``."""
        t = tick / RATE_HZ
        speed = max(10.0 - DECEL * t, 3.0)
        return make_message(role, self.stamp_s(tick), speed)

    def publish_ticks(self, count: int, skip: tuple[str, ...] = ()) -> None:
        """Publish ``count`` ticks of every input (IMU last), paced at about 4x real time."""
        for _ in range(count):
            for role in self.pubs:
                if role not in skip:
                    self.pubs[role].publish(self.good(role, self.tick))
            self.tick += 1
            time.sleep(0.25 / RATE_HZ)

    def estimate_count(self) -> int:
        with self.lock:
            return len(self.estimates)

    def latest_status(self, name_suffix: str, after: int = 0) -> dict[str, str]:
        """Key/values of the newest diagnostics status whose name ends in ``name_suffix``."""
        def found():
            with self.lock:
                arrays = self.diagnostics[after:]
            for array in reversed(arrays):
                for status in array.status:
                    if status.name.endswith(name_suffix):
                        return status
            return None
        wait_for(lambda: found() is not None, timeout=5.0)
        status = found()
        values = {kv.key: kv.value for kv in status.values}
        values['_level'] = int.from_bytes(status.level, 'little') \
            if isinstance(status.level, bytes) else int(status.level)
        values['_message'] = status.message
        return values

    def fresh_status(self, name_suffix: str) -> dict[str, str]:
        """Return a diagnostics status published after this call."""
        with self.lock:
            after = len(self.diagnostics)
        wait_for(lambda: len(self.diagnostics) > after, timeout=5.0)
        return self.latest_status(name_suffix, after)


def make_message(role: str, stamp_s: float, speed: float):
    """One input message of the contract, braking at DECEL with the paper tractor."""
    params = TractorParams()
    sec = int(stamp_s)
    nanosec = int(round((stamp_s - sec) * 1e9))
    if role == 'ground_speed':
        msg = TwistStamped()
        msg.twist.linear.x = speed
    elif role == 'imu':
        msg = Imu()
        msg.linear_acceleration.x = -DECEL
        msg.orientation_covariance[0] = -1.0
    else:
        msg = JointState()
        msg.name = list(DEFAULT_JOINT_NAMES)
        total = params.mass_kg * DECEL
        front = 0.55 * total
        rear = total - front
        if role == 'wheel_torque':
            r_f, r_r = params.front_wheel_radius_m, params.rear_wheel_radius_m
            msg.effort = [-front / 2 * r_f] * 2 + [-rear / 2 * r_r] * 2
            msg.velocity = [speed / r_f * 0.99] * 2 + [speed / r_r * 0.99] * 2
        elif role == 'brake_torque':
            msg.effort = [front / 2 * params.front_wheel_radius_m * params.front_hub_ratio] * 2 \
                + [rear / 2 * params.rear_wheel_radius_m * params.rear_hub_ratio] * 2
        else:
            msg.position = [-0.01, -0.01, -0.008, -0.008]
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nanosec
    return msg


EXECUTORS = ('single_threaded', 'events')


@pytest.fixture
def harness():
    h = Harness([Parameter('diagnostics_period_s', value=0.2),
                 Parameter('input_timeout_s', value=0.3)])
    yield h
    h.close()


@pytest.fixture(params=EXECUTORS)
def each_executor(request):
    """Yield the harness once with each executor the ``executor`` parameter offers."""
    h = Harness([Parameter('diagnostics_period_s', value=0.2),
                 Parameter('input_timeout_s', value=0.3)], executor=request.param)
    yield h
    h.close()


def test_every_imu_tick_gives_one_estimate_stamped_with_the_input_time(each_executor):
    harness = each_executor
    harness.publish_ticks(50)
    wait_for(lambda: harness.estimate_count() >= 50)
    with harness.lock:
        msgs = list(harness.estimates)
    assert len(msgs) == 50
    assert list(msgs[0].name) == list(outputs.OUTPUT_NAMES)
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs]
    np.testing.assert_allclose(stamps, [harness.stamp_s(i) for i in range(50)], atol=1e-9)
    values = outputs.values_by_name(msgs[-1])
    assert values['regime'] == 1.0
    assert 0.0 < values['bf_share'] < 1.0


def _bad_joint_state(harness, role: str, change: str):
    msg = harness.good(role, harness.tick)
    if change == 'wrong_names':
        msg.name = ['a', 'b', 'c', 'd']
    elif change == 'length':
        msg.effort = list(msg.effort)[:3]
    return msg


@pytest.mark.parametrize('role, change, reason', [
    ('brake_torque', 'wrong_names', 'rejected.unknown_joint_names'),
    ('wheel_torque', 'length', 'rejected.length_mismatch'),
    ('brake_torque', 'length', 'rejected.length_mismatch'),
])
def test_a_malformed_joint_state_is_counted_by_reason_and_the_node_recovers(
        harness, role, change, reason):
    harness.publish_ticks(10)
    for _ in range(3):
        harness.pubs[role].publish(_bad_joint_state(harness, role, change))
    harness.publish_ticks(10)
    wait_for(lambda: harness.estimate_count() >= 20)
    status = harness.fresh_status(f'input {role}')
    assert status[reason] == '3'
    assert status['rejected'] == '3'
    assert status['received'] == '23'


def test_bytes_that_are_no_message_of_the_type_are_rejected_as_malformed(harness):
    harness.publish_ticks(5)
    harness.pubs['wheel_slip'].publish(b'\x00\x01\x00\x00' + bytes(range(7)))  # raw CDR
    harness.publish_ticks(5)
    wait_for(lambda: harness.estimate_count() >= 10)
    status = harness.fresh_status('input wheel_slip')
    assert status['rejected.malformed'] == '1'
    assert status['received'] == '11'


def test_a_future_stamp_is_rejected_against_the_node_clock(harness):
    harness.publish_ticks(5)
    msg = harness.good('ground_speed', harness.tick)
    msg.header.stamp.sec = int(time.time()) + 60
    harness.pubs['ground_speed'].publish(msg)
    harness.publish_ticks(5)
    wait_for(lambda: harness.estimate_count() >= 10)
    status = harness.fresh_status('input ground_speed')
    assert status['rejected.future_stamp'] == '1'


def test_nan_in_the_imu_is_rejected_by_the_filter_and_estimates_continue(harness):
    harness.publish_ticks(10)
    msg = harness.good('imu', harness.tick)
    msg.linear_acceleration.x = math.nan
    msg.angular_velocity.y = math.nan
    harness.pubs['imu'].publish(msg)
    harness.tick += 1
    harness.publish_ticks(10)
    wait_for(lambda: harness.estimate_count() >= 20)
    status = harness.fresh_status('filter')
    rejected = {k: v for k, v in status.items()
                if 'reject' in k and 'imu' in k.lower() and v != '0'}
    assert rejected, status
    with harness.lock:
        last = outputs.values_by_name(harness.estimates[-1])
    assert math.isfinite(last['bf_share'])


def test_an_out_of_order_stamp_does_not_stop_the_estimates(harness):
    harness.publish_ticks(20)
    harness.pubs['brake_torque'].publish(harness.good('brake_torque', harness.tick - 15))
    harness.publish_ticks(10)
    wait_for(lambda: harness.estimate_count() >= 30)
    status = harness.fresh_status('filter')
    assert status['estimates_published'] == '30'
    late = {k: v for k, v in status.items()
            if 'brake' in k.lower() and ('late' in k or 'reject' in k) and v not in ('0', '')}
    assert late, status


def test_time_jumping_back_resets_the_filter_once_and_estimates_continue(harness):
    harness.publish_ticks(30)
    harness.tick = 0
    harness.publish_ticks(30)
    wait_for(lambda: harness.estimate_count() >= 60)
    status = harness.fresh_status('filter')
    assert status['health.resets'] == '1'
    assert 'backwards' in status['health.last_reset_reason']
    assert status['estimates_published'] == '60'


def test_a_silent_input_is_reported_stale_degrades_the_filter_and_recovers(harness):
    harness.publish_ticks(10)
    # The other inputs go on for longer than input_timeout_s (0.3 s of wall time).
    started = time.monotonic()
    while time.monotonic() - started < 0.45:
        harness.publish_ticks(10, skip=('brake_torque',))
    status = harness.fresh_status('input brake_torque')
    assert status['_level'] == 1
    assert 'silent' in status['_message']
    filter_status = harness.latest_status('filter')
    assert filter_status['health.inputs.brake_torque.stale'] == 'True'
    assert filter_status['_level'] == 1
    assert 'degraded' in filter_status['_message'] and 'alpha' in filter_status['_message']
    harness.publish_ticks(20)
    status = harness.fresh_status('input brake_torque')
    assert status['_level'] == 0


def test_a_silent_imu_is_an_error_because_no_estimate_is_due(harness):
    harness.publish_ticks(5)
    time.sleep(0.5)
    status = harness.fresh_status('input imu')
    assert status['_level'] == 2
    assert 'no estimates' in status['_message']
    filter_status = harness.fresh_status('filter')
    assert filter_status['_level'] == 2
    assert 'no IMU tick' in filter_status['_message']


def test_re_sent_copies_of_the_latest_messages_are_dropped_as_duplicates(harness):
    harness.publish_ticks(10)
    latest = {role: harness.good(role, harness.tick - 1) for role in harness.pubs}
    for _ in range(50):
        for role, msg in latest.items():
            harness.pubs[role].publish(msg)
    harness.publish_ticks(10)
    wait_for(lambda: harness.estimate_count() >= 20)
    status = harness.fresh_status('input imu')
    assert status['rejected.duplicate'] == '50'
    assert harness.fresh_status('filter')['estimates_published'] == '20'


def test_inputs_all_rejected_are_warn_then_error_and_the_filter_error(harness):
    harness.publish_ticks(10)
    harness.t0 += 100.0  # a clock that jumped: every stamp 100 s in the future
    started = time.monotonic()
    statuses, filters = [], []
    while time.monotonic() - started < 1.5 and not (statuses and statuses[-1]['_level'] == 2):
        harness.publish_ticks(5)
        with harness.lock:
            after = len(harness.diagnostics)
        harness.publish_ticks(5)
        statuses.append(harness.latest_status('input imu', after))
        filters.append(harness.latest_status('filter', after))
    levels = [status['_level'] for status in statuses]
    assert 1 in levels and levels[-1] == 2, levels
    assert 'all' in statuses[-1]['_message'], statuses[-1]['_message']
    assert 'future_stamp' in statuses[-1]['_message']
    assert statuses[-1]['accepted_in_window'] == '0'
    assert filters[-1]['_level'] == 2, filters[-1]['_message']


def test_losses_are_estimated_from_the_gaps_of_the_stamps(harness):
    harness.publish_ticks(20)
    harness.tick += 7  # seven ticks of every input lost on the way
    harness.publish_ticks(20)
    wait_for(lambda: harness.estimate_count() >= 40)
    assert harness.fresh_status('input ground_speed')['lost_estimated'] == '7'


@pytest.mark.parametrize('lost_per_gap', [1, 9])
def test_a_rate_that_drops_after_an_overload_is_not_counted_as_losses(lost_per_gap):
    stats = InputStats('imu')
    fast, slow = 200_000, 200_000 * (lost_per_gap + 1)  # ns: 5 kHz, then slower
    stamps = list(range(0, 100 * fast, fast))
    stamps += [stamps[-1] + slow * (k + 1) for k in range(RATE_CHANGE_GAPS + 50)]
    stamps.append(stamps[-1] + 3 * slow)  # then two messages lost at the new rate
    for stamp in stamps:
        stats.count_losses(stamp)
    assert stats.lost == 2
    np.testing.assert_allclose(stats.period_ns, slow, rtol=1e-6)


@pytest.mark.parametrize('name, value, why', [
    ('mass_kg', -5.0, 'out of range'),
    ('cg_to_front_axle_m', 2.5, 'out of range|outside the wheelbase'),
    ('driveline', '6x6', 'not allowed'),
    ('mass_kg', 2500, 'type'),
    ('joint_names', ['a', 'a', 'b', 'c'], 'distinct'),
    ('qos_depth', 5, 'read-only'),
])
def test_an_invalid_parameter_change_says_why_and_changes_nothing(harness, name, value, why):
    before = harness.node.get_parameter(name).value
    result = harness.node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful
    assert result.reason
    assert re.search(why, result.reason + ' ' + harness.node._last_param_rejection), \
        result.reason
    assert harness.node.get_parameter(name).value == before
    harness.publish_ticks(5)
    wait_for(lambda: harness.estimate_count() >= 5)
    status = harness.fresh_status('filter')
    assert status['parameter_changes_rejected'] == '1'


def test_a_valid_parameter_change_rebuilds_and_resets_the_filter(harness):
    harness.publish_ticks(10)
    result = harness.node.set_parameters([Parameter('pole_height_m', value=0.35)])[0]
    assert result.successful, result.reason
    assert harness.node._config.params.pole_height_m == 0.35
    harness.publish_ticks(10)
    wait_for(lambda: harness.estimate_count() >= 20)
    status = harness.fresh_status('filter')
    assert status['parameter_changes_accepted'] == '1'


def test_renamed_joints_are_matched_by_the_new_names():
    names = ['fl', 'fr', 'rl', 'rr']
    h = Harness([Parameter('joint_names', value=names),
                 Parameter('diagnostics_period_s', value=0.2)])
    try:
        h.publish_ticks(5)
        wait_for(lambda: h.estimate_count() >= 5)
        status = h.fresh_status('input brake_torque')
        assert status['rejected.unknown_joint_names'] == '5'
    finally:
        h.close()


@pytest.mark.parametrize('executor', EXECUTORS)
def test_on_simulated_time_future_stamps_are_judged_against_clock(executor):
    h = Harness([Parameter('use_sim_time', value=True),
                 Parameter('diagnostics_period_s', value=0.2)], executor=executor)
    try:
        clock_pub = h.peer.create_publisher(Clock, '/clock', 10)
        wait_for(lambda: clock_pub.get_subscription_count() > 0)
        now = Clock()
        now.clock.sec = int(h.stamp_s(0)) + 1
        clock_pub.publish(now)
        wait_for(lambda: h.node.get_clock().now().nanoseconds > 0)
        h.publish_ticks(5)
        late = h.good('ground_speed', h.tick)
        late.header.stamp.sec = now.clock.sec + 5
        h.pubs['ground_speed'].publish(late)
        h.publish_ticks(5)
        wait_for(lambda: h.estimate_count() >= 10)
        status = h.fresh_status('input ground_speed')
        assert status['rejected.future_stamp'] == '1'
        assert status['received'] == '11'
    finally:
        h.close()


def test_the_parameter_service_accepts_and_rejects_changes_with_each_executor(each_executor):
    harness = each_executor
    client = harness.peer.create_client(SetParameters, '/pitch_estimator/set_parameters')
    assert client.wait_for_service(timeout_sec=5.0)

    def call(name, value):
        parameter = Parameter(name, value=value).to_parameter_msg()
        future = client.call_async(SetParameters.Request(parameters=[parameter]))
        wait_for(future.done, timeout=5.0)
        return future.result().results[0]
    assert call('pole_height_m', 0.35).successful
    rejected = call('mass_kg', -5.0)
    assert not rejected.successful and 'range' in rejected.reason
    assert harness.node._config.params.pole_height_m == 0.35
    harness.publish_ticks(5)
    wait_for(lambda: harness.estimate_count() >= 5)
    status = harness.fresh_status('filter')
    assert status['parameter_changes_accepted'] == '1'
    assert status['parameter_changes_rejected'] == '1'


@pytest.mark.parametrize('executor', EXECUTORS)
def test_spin_serves_the_node_until_its_context_shuts_down(executor):
    context = rclpy.Context()
    rclpy.init(context=context)
    node = EstimatorNode(context=context, parameter_overrides=[
        Parameter('executor', value=executor), Parameter('diagnostics_period_s', value=0.05)])
    ended = []

    def run():
        try:
            spin(node)
        except ExternalShutdownException:
            ended.append('shutdown')
    thread = threading.Thread(target=run, daemon=True)
    try:
        started = node._window_start_ns
        thread.start()
        wait_for(lambda: node._window_start_ns != started, timeout=5.0)  # the timer ran
        rclpy.shutdown(context=context)
        thread.join(timeout=5.0)
        assert not thread.is_alive()
        assert ended == ['shutdown']
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_an_unknown_executor_stops_the_node_naming_the_choices():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        with pytest.raises(ParameterError, match='executor.*events, single_threaded'):
            EstimatorNode(context=context,
                          parameter_overrides=[Parameter('executor', value='multi')])
    finally:
        rclpy.shutdown(context=context)


def markers_after_ticks(harness):
    """Return the last estimate, the vehicle and its markers (by id) after 20 ticks."""
    harness.publish_ticks(20)
    wait_for(lambda: harness.estimate_count() >= 20)
    estimate = harness.node._last_estimate
    params = harness.node._config.params
    array = outputs.markers(params, estimate, outputs.stamp_from_seconds(1.0), 'base_link',
                            20.0)
    return estimate, params, {m.id: m for m in array.markers}


def test_the_markers_put_the_pole_for_100_percent_on_the_drawn_line(harness):
    estimate, params, by_id = markers_after_ticks(harness)
    line, pole_100 = by_id[outputs.LINE_ID], by_id[outputs.POLE_100_ID]
    assert line.action == line.ADD and pole_100.action == pole_100.ADD
    (x0, z0), (x1, z1) = [(p.x, p.z) for p in line.points]
    x, z = pole_100.pose.position.x, pole_100.pose.position.z
    cross = (x1 - x0) * (z - z0) - (z1 - z0) * (x - x0)
    assert abs(cross) < 1e-9
    np.testing.assert_allclose(x, params.wheelbase_m - params.pole_distance_m)
    np.testing.assert_allclose(z, estimate.hsf_100_m - params.rear_wheel_radius_m)


def test_a_nose_down_pitch_lowers_the_front_of_the_drawn_body(harness):
    estimate, _, by_id = markers_after_ticks(harness)
    body, rest = by_id[outputs.BODY_ID], by_id[outputs.BODY_REST_ID]
    front_drop = rest.points[1].z - body.points[1].z
    assert estimate.pitch_pred_deg > 0.0
    assert front_drop > 0.0
    np.testing.assert_allclose(
        front_drop, rest.points[1].x * math.sin(math.radians(estimate.pitch_pred_deg) * 20.0),
        rtol=0.05)
