"""
The node's controller interface over real DDS: pitch_feedforward, and the actuator force input.

A peer publishes IMU samples of a steady deceleration (and, in one run, the actuator's force
on ``front_suspension_force``); the node publishes for each estimate a ``pitch_feedforward``
WrenchStamped in the front axle frame equal to the numeric output's parts, and says on
/diagnostics which pitch model it assumes.
"""

import math
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState

from dds_peer import NodeAndPeer, wait_for
from tractor_pitch_ros.core.estimator import PASSIVE_PITCH_MODEL
from tractor_pitch_ros.core.params import GRAVITY_M_S2
from tractor_pitch_ros.nodes import outputs
from tractor_pitch_ros.nodes.estimator_node import EstimatorNode

pytestmark = pytest.mark.ros

RATE_HZ = 100.0
ACTUATOR_N = 800.0


def _stamp(msg, stamp_s: float):
    msg.header.stamp.sec = int(stamp_s)
    msg.header.stamp.nanosec = int(round((stamp_s - int(stamp_s)) * 1e9))
    return msg


class Peer(NodeAndPeer):
    """The node under test and a peer that feeds it and records its outputs (one executor)."""

    def __init__(self) -> None:
        super().__init__(lambda context: EstimatorNode(context=context, parameter_overrides=[
            Parameter('executor', value='single_threaded'),
            Parameter('diagnostics_period_s', value=0.1)]), 'feedforward_test_peer')
        qos = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)
        self.imu = self.peer.create_publisher(Imu, 'imu', qos)
        self.force = self.peer.create_publisher(WrenchStamped, 'front_suspension_force', qos)
        self.got = {'estimate': [], 'feedforward': [], 'diagnostics': []}
        for kind, msg_type, topic in (('estimate', JointState, 'pitch_estimate'),
                                      ('feedforward', WrenchStamped, 'pitch_feedforward'),
                                      ('diagnostics', DiagnosticArray, '/diagnostics')):
            self.peer.create_subscription(msg_type, topic, self._keep(kind), qos)
        self.start(SingleThreadedExecutor(context=self.context))
        wait_for(lambda: self.imu.get_subscription_count() > 0
                 and self.force.get_subscription_count() > 0, timeout=15.0)

    def _keep(self, kind):
        def keep(msg):
            with self.lock:
                self.got[kind].append(msg)
        return keep

    def publish(self, ticks: int, with_force: bool) -> None:
        t0 = time.time() - 10.0
        for k in range(ticks):
            if with_force:
                wrench = WrenchStamped()
                wrench.wrench.force.z = ACTUATOR_N
                self.force.publish(_stamp(wrench, t0 + (k - 0.5) / RATE_HZ))
            imu = Imu()
            imu.linear_acceleration.x = -0.3 * GRAVITY_M_S2
            imu.orientation_covariance[0] = -1.0
            self.imu.publish(_stamp(imu, t0 + k / RATE_HZ))
            time.sleep(0.25 / RATE_HZ)

    def count(self, kind: str) -> int:
        with self.lock:
            return len(self.got[kind])

    def filter_status(self) -> dict[str, str]:
        """Wait for a /diagnostics report after now; the filter's key/values."""
        seen = self.count('diagnostics')
        wait_for(lambda: self.count('diagnostics') > seen + 1, timeout=15.0)
        with self.lock:
            msg = self.got['diagnostics'][-1]
        (status,) = [s for s in msg.status if s.name.endswith(': filter')]
        return {kv.key: kv.value for kv in status.values}


@pytest.fixture
def peer():
    harness = Peer()
    yield harness
    harness.close()


def test_pitch_feedforward_carries_the_level_force_and_q_of_each_estimate(peer):
    peer.publish(40, with_force=False)
    wait_for(lambda: peer.count('estimate') >= 40 and peer.count('feedforward') >= 40,
             timeout=15.0)
    with peer.lock:
        estimates = list(peer.got['estimate'])
        feedforwards = list(peer.got['feedforward'])
    assert len(estimates) == len(feedforwards) == 40
    for estimate, feedforward in zip(estimates, feedforwards):
        assert feedforward.header.stamp == estimate.header.stamp
        assert feedforward.header.frame_id == 'front_axle'
        values = outputs.values_by_name(estimate)
        assert feedforward.wrench.force.z == pytest.approx(
            values['feedforward_front_force_n'] + values['feedforward_tyre_force_n'],
            rel=1e-12)
        assert feedforward.wrench.torque.y == values['pitch_moment_nm']
        assert (feedforward.wrench.force.x, feedforward.wrench.torque.x) == (0.0, 0.0)
    # Braking at -0.3 g: the tyres' part is positive (their deflection drops the front).
    assert values['feedforward_tyre_force_n'] > 0.0
    assert math.isfinite(values['pitch_pred_rad'])
    assert peer.filter_status()['health.pitch_model'] == PASSIVE_PITCH_MODEL


def test_the_actuator_force_reaches_the_pitch_model(peer):
    peer.publish(40, with_force=True)
    wait_for(lambda: peer.count('estimate') >= 40, timeout=15.0)
    status = peer.filter_status()
    assert int(status['health.inputs.front_suspension_force.accepted']) >= 30
    assert status['health.pitch_model'] == (
        f'active suspension: front_suspension_force {ACTUATOR_N:.0f} N in Eq. (25)')
