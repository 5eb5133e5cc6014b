"""
``suspension_controller``: the reference controller of an active front suspension.

A thin rclpy wrapper of :class:`~tractor_pitch_ros.core.control.SuspensionController`. It
answers every ``imu`` sample (pitch rate ``angular_velocity.y``) with a
``front_suspension_force_command`` (geometry_msgs/WrenchStamped, ``force.z`` N, positive
lifts the body's front, frame ``front_axle``) stamped with that sample's stamp, so that the
simulator (or a tractor's logger) can measure the loop latency. The body pitch comes from
the estimator's numeric output ``pitch_estimate`` and the feedforward from its
``pitch_feedforward`` (``force.z``); until a ``pitch_feedforward`` arrives, the numeric
output's ``feedforward_front_force_n`` (Q/l without the tyres' part) stands in for it. Both
names of the numeric output are in :data:`BODY_PITCH_FIELDS` and
:data:`FEEDFORWARD_FIELD`, the one place that knows them; their ``_std`` entries tell the
controller whether the estimate is worth acting on yet (``max_pitch_std_rad``,
``max_feedforward_std_n``). Times are message stamps, so a stalled estimator fades the
feedforward out in the sensors' time.

Gains and limits are the fields of :class:`~tractor_pitch_ros.core.control.ControllerSettings`,
declared as parameters with their ranges (read at start-up); ``realtime_priority`` puts the
node's threads under ``SCHED_FIFO``.
"""

from __future__ import annotations

import math
import sys
from typing import Any, Optional

from geometry_msgs.msg import WrenchStamped
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.task import Future
from sensor_msgs.msg import Imu, JointState

from tractor_pitch_ros.core.control import ControllerSettings, SuspensionController
from tractor_pitch_ros.node_parameters import (
    CONTROLLER_NODE, CONTROLLER_NODE_PARAMETERS, SUITE_NODES, declared_names)
from tractor_pitch_ros.nodes.ros_params import (
    apply_realtime_priority, current_values, declare_fields, declare_table, run_node)

COMMAND_TOPIC = 'front_suspension_force_command'
FEEDFORWARD_TOPIC = 'pitch_feedforward'
ESTIMATE_TOPIC = 'pitch_estimate'
COMMAND_FRAME_ID = 'front_axle'

BODY_PITCH_FIELDS = (('pitch_rad', 1.0), ('pitch_deg', math.pi / 180.0))
"""Names of the estimated body pitch in ``pitch_estimate`` and their factor to rad, in order
of preference (the SI name first); each is followed by ``<name>_std``."""
FEEDFORWARD_FIELD = 'feedforward_front_force_n'
"""The numeric output's feedforward (Q/l), used until ``pitch_feedforward`` arrives; its
``_std`` is the feedforward's confidence either way."""


def _stamp_s(msg: object) -> float:
    stamp = msg.header.stamp  # type: ignore[attr-defined]
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


class ControllerNode(Node):
    """Subscribes to imu, pitch_estimate, pitch_feedforward; publishes the command."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the gains, then subscribe and advertise (``kwargs``: rclpy's Node's)."""
        super().__init__(CONTROLLER_NODE, **kwargs)
        names = declare_fields(self, ControllerSettings)
        declare_table(self, CONTROLLER_NODE_PARAMETERS)
        self._warn_foreign_keys()
        self.settings = ControllerSettings(**current_values(self, names))
        self.controller = SuspensionController(self.settings)
        self.pitch_rad = self.pitch_std_rad = math.nan
        self.feedforward_std_n = math.nan
        self._pitch_index: Optional[tuple[int, Optional[int], float]] = None
        self._ff_index: Optional[tuple[int, Optional[int]]] = None
        self._ff_topic_seen = False
        self._pub = self.create_publisher(WrenchStamped, COMMAND_TOPIC,
                                          qos_profile_sensor_data)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(Imu, 'imu', self._on_imu, qos_profile_sensor_data)
        self.create_subscription(JointState, ESTIMATE_TOPIC, self._on_estimate, reliable)
        self.create_subscription(WrenchStamped, FEEDFORWARD_TOPIC, self._on_feedforward,
                                 reliable)
        self.get_logger().info(f'mode {self.settings.mode}')

    def _warn_foreign_keys(self) -> None:
        """Warn about given parameters no node of the suite declares (others' are fine)."""
        known = frozenset().union(*(declared_names(n) for n in SUITE_NODES))
        for name in sorted(self._parameter_overrides):
            if not self.has_parameter(name) and name not in known:
                self.get_logger().warning(f'undeclared parameter {name} ignored')

    def _on_estimate(self, msg: JointState) -> None:
        if self._pitch_index is None or self._ff_index is None:
            names = list(msg.name)

            def std_of(field: str) -> Optional[int]:
                return names.index(field + '_std') if field + '_std' in names else None
            for field, scale in BODY_PITCH_FIELDS:
                if field in names:
                    self._pitch_index = (names.index(field), std_of(field), scale)
                    break
            if FEEDFORWARD_FIELD in names:
                self._ff_index = (names.index(FEEDFORWARD_FIELD), std_of(FEEDFORWARD_FIELD))
        values = msg.position
        # An output without a std (not this suite's estimator) is taken as confident.
        if self._pitch_index is not None:
            index, std, scale = self._pitch_index
            self.pitch_rad = float(values[index]) * scale
            self.pitch_std_rad = 0.0 if std is None else float(values[std]) * scale
        if self._ff_index is not None:
            index, std = self._ff_index
            self.feedforward_std_n = 0.0 if std is None else float(values[std])
            if not self._ff_topic_seen:
                self.controller.set_feedforward(_stamp_s(msg), float(values[index]),
                                                self.feedforward_std_n)

    def _on_feedforward(self, msg: WrenchStamped) -> None:
        self._ff_topic_seen = True
        self.controller.set_feedforward(_stamp_s(msg), float(msg.wrench.force.z),
                                        self.feedforward_std_n)

    def _on_imu(self, msg: Imu) -> None:
        command = self.controller.update(_stamp_s(msg), self.pitch_rad,
                                         float(msg.angular_velocity.y), self.pitch_std_rad)
        out = WrenchStamped()
        out.header.stamp, out.header.frame_id = msg.header.stamp, COMMAND_FRAME_ID
        out.wrench.force.z = command
        self._pub.publish(out)


def _serve(node: Node) -> None:
    """Serve the node with rclpy's EventsExecutor until its context shuts down."""
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    apply_realtime_priority(node)
    while node.context.ok():
        # A timeout on each call: this rclpy's EventsExecutor busy-waits without one.
        executor.spin_until_future_complete(Future(), timeout_sec=1.0)


def main(args: Optional[list[str]] = None) -> int:
    """Entry point of the ``suspension_controller`` console script."""
    return run_node(CONTROLLER_NODE, ControllerNode, _serve, args)


if __name__ == '__main__':
    sys.exit(main())
