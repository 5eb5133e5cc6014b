"""
``tractor_sim``: the truth model as a ROS 2 node, in real time, with an active suspension.

Publishes the input topics of the contract (:mod:`tractor_pitch_ros.bag.contract`: same
types, fields, joint names and frames as the simulator's bags, sensor-data QoS) from the
:class:`~tractor_pitch_ros.sim.stepper.Stepper` and its
:class:`~tractor_pitch_ros.sim.stepper.LiveSensors`, and the actuator's measured force as
``front_suspension_force`` (geometry_msgs/WrenchStamped, ``force.z`` N, positive lifts the
body's front) with each IMU sample. It takes ``front_suspension_force_command`` (same type)
at the next 1 ms step; a non-finite command is refused with a warning.

Stamps are wall time: the run's epoch plus the simulated time, and the stepping thread keeps
the simulated time on the wall clock (a step that falls behind is caught up without sleeping).
The loop latency of each command is the simulated time at which it is applied minus its
``header.stamp`` (a controller stamps its command with the sensor sample it answers).

At the end, with ``out_dir``, the node writes ``truth.csv`` (the simulator's truth columns
plus ``actuator_force_n`` and ``actuator_command_n``), ``latency.csv`` (one row per applied
command), ``run.json`` (the run's epoch) and ``bag/`` (what it published on the input
topics, mcap), then leaves.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from pathlib import Path
from typing import Any, Optional

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.task import Future
from sensor_msgs.msg import Imu, JointState

from tractor_pitch_ros.bag.contract import DEFAULT_JOINT_NAMES
from tractor_pitch_ros.bag.writer import FRAME_ID, write_bag, write_truth_csv
from tractor_pitch_ros.core.params import TractorParams
from tractor_pitch_ros.node_parameters import SIM_NODE, SIM_NODE_PARAMETERS
from tractor_pitch_ros.nodes.ros_params import (
    apply_realtime_priority, current_values, declare_fields, declare_table, run_node,
    warn_undeclared_overrides)
from tractor_pitch_ros.sim.loop import LiveRow, live_run, live_truth
from tractor_pitch_ros.sim.sensors import ImuStream, JointStream, SensorData, SpeedStream
from tractor_pitch_ros.sim.stepper import LiveSample

COMMAND_TOPIC = 'front_suspension_force_command'
FORCE_TOPIC = 'front_suspension_force'
FORCE_FRAME_ID = 'front_axle'
"""Frame of the actuator force and its command (the front axle, z up)."""

SWITCH_INTERVAL_S = 0.0005


class SimNode(Node):
    """The simulator node; :meth:`run` steps the manoeuvre in real time."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the vehicle and run parameters, build the model, run and sensors."""
        super().__init__(SIM_NODE, **kwargs)
        vehicle = declare_fields(self, TractorParams)
        declare_table(self, SIM_NODE_PARAMETERS)
        warn_undeclared_overrides(self, SIM_NODE)
        self.params = TractorParams.from_mapping(current_values(self, vehicle))
        cfg = current_values(self, tuple(p[0] for p in SIM_NODE_PARAMETERS))
        self.cfg = cfg
        self.run_name, self.stepper, self.sensors = live_run(
            self.params, cfg['manoeuvre'], float(cfg['accel_g']), cfg['profile'],
            int(cfg['seed']))
        self._pubs = {
            'imu': self.create_publisher(Imu, 'imu', qos_profile_sensor_data),
            'wheel_torque': self.create_publisher(JointState, 'wheel_torque',
                                                  qos_profile_sensor_data),
            'brake_torque': self.create_publisher(JointState, 'brake_torque',
                                                  qos_profile_sensor_data),
            'wheel_slip': self.create_publisher(JointState, 'wheel_slip',
                                                qos_profile_sensor_data),
            'ground_speed': self.create_publisher(TwistStamped, 'ground_speed',
                                                  qos_profile_sensor_data),
        }
        self._force_pub = self.create_publisher(WrenchStamped, FORCE_TOPIC,
                                                qos_profile_sensor_data)
        self._lock = threading.Lock()
        self._inbox: list[tuple[int, float, int]] = []
        self.create_subscription(WrenchStamped, COMMAND_TOPIC, self._on_command,
                                 qos_profile_sensor_data)
        self.epoch_ns = 0

    def _on_command(self, msg: WrenchStamped) -> None:
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        force = float(msg.wrench.force.z)
        if not math.isfinite(force):
            self.get_logger().warning(f'{COMMAND_TOPIC}: force.z = {force} refused')
            return
        with self._lock:
            self._inbox.append((stamp, force, time.perf_counter_ns()))

    def _wait_for_peers(self) -> None:
        want = int(self.cfg['wait_for_subscribers'])
        deadline = time.monotonic() + float(self.cfg['wait_timeout_s'])
        while want and time.monotonic() < deadline:
            found = (self.count_subscribers('imu')
                     + self.count_publishers(COMMAND_TOPIC))
            if found >= want:
                return
            time.sleep(0.05)
        if want:
            self.get_logger().warning(f'started without all {want} peers')

    def run(self) -> None:
        """Step the manoeuvre on the wall clock, publish, apply commands; write the record."""
        self._wait_for_peers()
        st = self.stepper
        rows: list[LiveRow] = []
        samples: list[LiveSample] = []
        latency: list[tuple[int, int, float, float, float, float]] = []
        published: dict[int, int] = {}
        command = 0.0
        start_ns = time.perf_counter_ns()
        start = start_ns * 1e-9
        self.epoch_ns = time.time_ns()
        while True:
            k = st.index
            _sleep_until(start + k * st.step_s)
            with self._lock:
                inbox, self._inbox = self._inbox, []
            now_ns = self.epoch_ns + int(round(st.t_s * 1e9))
            wall = time.perf_counter_ns()
            behind_ms = (wall - start_ns) * 1e-6 - st.t_s * 1e3
            for stamp, force, received in inbox:
                st.command(force)
                command = force
                sent = published.get(stamp)
                latency.append((stamp - self.epoch_ns, now_ns - stamp, force,
                                math.nan if sent is None else (wall - sent) * 1e-6,
                                math.nan if sent is None else (received - sent) * 1e-6,
                                behind_ms))
            rows.append((st.y, st.aux, st.torques, st.actuator.force_n, command))
            if st.finished:
                break
            st.step()
            for sample in self.sensors.samples(st):
                self._publish(sample, st.actuator.force_n)
                samples.append(sample)
                if sample.role == 'imu':
                    published[self.epoch_ns + sample.stamp_ns] = time.perf_counter_ns()
        self.get_logger().info(f'{self.run_name}: {st.t_s:.2f} s simulated, '
                               f'{len(latency)} commands applied')
        if self.cfg['out_dir']:
            self._write(Path(self.cfg['out_dir']), rows, samples, latency)

    def _publish(self, sample: LiveSample, force_n: float) -> None:
        total = self.epoch_ns + sample.stamp_ns
        stamp = Time(sec=total // 1_000_000_000, nanosec=total % 1_000_000_000)
        role, v = sample.role, sample.values
        if role == 'imu':
            msg = Imu()
            msg.header.stamp, msg.header.frame_id = stamp, FRAME_ID
            msg.linear_acceleration.x, msg.linear_acceleration.z = v[0], v[1]
            msg.angular_velocity.y = v[2]
            p = self.sensors.profile
            if math.isnan(v[3]):
                msg.orientation_covariance[0] = -1.0   # REP-145: no orientation
            else:
                msg.orientation.y, msg.orientation.w = math.sin(0.5 * v[3]), math.cos(0.5 * v[3])
                for i in (0, 4, 8):
                    msg.orientation_covariance[i] = p.orientation_noise_rad ** 2
            for i in (0, 4, 8):
                msg.angular_velocity_covariance[i] = p.gyro_noise_rad_s ** 2
                msg.linear_acceleration_covariance[i] = p.accel_noise_m_s2 ** 2
            self._pubs['imu'].publish(msg)
            force = WrenchStamped()
            force.header.stamp, force.header.frame_id = stamp, FORCE_FRAME_ID
            force.wrench.force.z = force_n
            self._force_pub.publish(force)
        elif role == 'ground_speed':
            msg = TwistStamped()
            msg.header.stamp, msg.header.frame_id = stamp, FRAME_ID
            msg.twist.linear.x = v[0]
            self._pubs[role].publish(msg)
        else:
            msg = JointState()
            msg.header.stamp = stamp
            msg.name = list(DEFAULT_JOINT_NAMES)
            setattr(msg, _JOINT_FIELD[role], list(v))
            self._pubs[role].publish(msg)

    def _write(self, out: Path, rows: list[LiveRow], samples: list[LiveSample],
               latency: list[tuple[int, int, float, float, float, float]]) -> None:
        out.mkdir(parents=True, exist_ok=True)
        st = self.stepper
        write_truth_csv(out / 'truth.csv', live_truth(self.params, rows, st.step_s))
        lat = np.array(latency, dtype=float).reshape(-1, 6)
        write_truth_csv(out / 'latency.csv', {
            'stamp_s': lat[:, 0] * 1e-9, 'loop_latency_ms': lat[:, 1] * 1e-6,
            'command_n': lat[:, 2], 'wall_latency_ms': lat[:, 3],
            'wall_received_ms': lat[:, 4], 'step_behind_ms': lat[:, 5]})
        (out / 'run.json').write_text(json.dumps({
            'manoeuvre': self.run_name, 'epoch_ns': self.epoch_ns, 'step_s': st.step_s,
            'driveline': self.params.driveline, 'brake_location': self.params.brake_location,
        }) + '\n', encoding='utf-8')
        write_bag(out / 'bag', _sensor_data(samples, self.epoch_ns, self.sensors.profile))


_JOINT_FIELD = {'wheel_torque': 'velocity', 'brake_torque': 'effort', 'wheel_slip': 'position'}


def _sensor_data(samples: list[LiveSample], epoch_ns: int, profile: Any) -> SensorData:
    """Collect the published samples as the bag writer's streams (absolute stamps)."""
    by_role: dict[str, list[LiveSample]] = {role: [] for role in
                                            ('imu', 'wheel_torque', 'brake_torque',
                                             'wheel_slip', 'ground_speed')}
    for sample in samples:
        by_role[sample.role].append(sample)

    def stamps(role: str) -> np.ndarray:
        return np.array([s.stamp_ns for s in by_role[role]], dtype=np.int64) + epoch_ns

    def values(role: str, width: int) -> np.ndarray:
        return np.array([s.values for s in by_role[role]], dtype=float).reshape(-1, width)

    imu = values('imu', 4)
    n = imu.shape[0]
    accel = np.stack([imu[:, 0], np.zeros(n), imu[:, 1]], axis=1)
    gyro = np.stack([np.zeros(n), imu[:, 2], np.zeros(n)], axis=1)
    return SensorData(
        wheel_torque=JointStream(stamps('wheel_torque'), velocity=values('wheel_torque', 4)),
        brake_torque=JointStream(stamps('brake_torque'), effort=values('brake_torque', 4)),
        wheel_slip=JointStream(stamps('wheel_slip'), position=values('wheel_slip', 4)),
        ground_speed=SpeedStream(stamps('ground_speed'), values('ground_speed', 1)[:, 0]),
        imu=ImuStream(stamps('imu'), accel, gyro, None, profile.accel_noise_m_s2 ** 2,
                      profile.gyro_noise_rad_s ** 2, profile.orientation_noise_rad ** 2))


def _sleep_until(deadline: float) -> None:
    """Sleep until ``perf_counter()`` reaches ``deadline`` (not when behind)."""
    remaining = deadline - time.perf_counter()
    if remaining > 0.0:
        time.sleep(remaining)


def main(args: Optional[list[str]] = None) -> int:
    """Entry point of the ``tractor_sim`` console script."""
    # The stepping thread and the executor's share the GIL: hand it over within 0.5 ms, so
    # that a command waits for the next step, not for Python's 5 ms switch interval.
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    return run_node(SIM_NODE, SimNode, _serve, args)


def _serve(node: SimNode) -> None:
    """Serve the command subscription in a thread while :meth:`SimNode.run` steps the run."""
    # The events executor's queue is C++: a command costs the stepping thread less of the GIL
    # than the SingleThreadedExecutor's Python wait loop (the step falls behind less).
    executor = EventsExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=_spin, args=(executor,), daemon=True)
    spinner.start()
    try:
        apply_realtime_priority(node)
        node.run()
        while not node.cfg['exit_when_done'] and rclpy.ok():
            time.sleep(0.1)
    finally:
        rclpy.try_shutdown()
        spinner.join(timeout=2.0)
        executor.shutdown(timeout_sec=1.0)


def _spin(executor: EventsExecutor) -> None:
    """Serve the command subscription until the context shuts down."""
    try:
        while executor.context.ok():
            # A timeout on each call: this rclpy's EventsExecutor busy-waits without one.
            executor.spin_until_future_complete(Future(), timeout_sec=1.0)
    except ExternalShutdownException:
        pass


if __name__ == '__main__':
    sys.exit(main())
