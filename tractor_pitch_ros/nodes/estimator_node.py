"""
``pitch_estimator``: the online anti-dive line and pitch estimator as a ROS 2 node.

A thin wrapper: each input message arrives as CDR bytes (raw subscriptions) and goes through
the message views of :mod:`tractor_pitch_ros.bag.reader` and the decoders of
:mod:`tractor_pitch_ros.bag.contract` (the same code ``tractor-pitch analyze`` uses on a
bag), the decoded sample into :class:`~tractor_pitch_ros.core.estimator.PitchEstimator`, and every
estimate out as messages (:mod:`tractor_pitch_ros.nodes.outputs`). A malformed message is
counted per input and reason and reported on ``/diagnostics``; the node keeps running.

Determinism: the estimator is driven by the IMU tick and buffers the other inputs, so its
result does not depend on the arrival order of messages within one tick. Across ticks the
node needs the other inputs of a tick served before the IMU sample that closes it, as
``analyze`` reads the bag in stamp order. The ``events`` executor (the default, see
:func:`spin`) serves messages in the order they arrived, which for one publishing process
over loopback is the order they were sent (a bag's order, for ``bag_replay``); the
``single_threaded`` executor serves ready subscriptions in creation order, one message each
per pass, so the IMU subscription is created last.

Run: ``ros2 run tractor_pitch_ros pitch_estimator --ros-args --params-file
config/paper_tractor.yaml`` (or the ``pitch_estimator`` console script of the venv).
"""

from __future__ import annotations

import collections
import functools
import importlib
import math
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from tractor_pitch_ros.bag import contract
from tractor_pitch_ros.bag.reader import VIEWS, stream_decoder
from tractor_pitch_ros.core.errors import InputError, ParameterError
from tractor_pitch_ros.core.estimator import EstimatorSettings, PitchEstimator
from tractor_pitch_ros.core.measurements import ImuSample
from tractor_pitch_ros.core.params import TractorParams
from tractor_pitch_ros.node_parameters import (
    ESTIMATOR_NODE, ESTIMATOR_NODE_PARAMETERS, unknown_hint)
from tractor_pitch_ros.nodes import outputs
from tractor_pitch_ros.nodes.outputs import DIAGNOSTICS_TOPIC, MARKER_TOPIC, OUTPUT_TOPIC
from tractor_pitch_ros.nodes.ros_params import (
    apply_realtime_priority, changed_values, current_values, declare_fields, declare_table,
    descriptor_violation, run_node, warn_undeclared_overrides)

NODE_NAME = ESTIMATOR_NODE

RELIABILITIES = {'best_effort': ReliabilityPolicy.BEST_EFFORT,
                 'reliable': ReliabilityPolicy.RELIABLE}
"""Choices of ``input_reliability`` (best effort is the sensor-data QoS)."""

EXECUTORS: dict[str, Callable[..., Executor]] = {
    'events': EventsExecutor, 'single_threaded': SingleThreadedExecutor}
"""Choices of ``executor``: rclpy's C++ event-queue executor, or its default Python one."""

SPIN_TIMEOUT_S = 1.0
"""Wall time of one ``spin_until_future_complete`` call of :func:`spin`."""

CLOCK_READ_PERIOD_NS = 10_000_000
"""Wall time for which a node clock reading serves the future-stamp check (10 ms)."""

RATE_CHANGE_GAPS = 10
"""Long stamp gaps in a row that an input's rate has dropped rather than lost messages."""

STARTUP_HOLD_S = 0.1
"""Sample time for which non-IMU samples wait for the first IMU sample after a (re)start."""

NODE_PARAMETER_NAMES = tuple(p[0] for p in ESTIMATOR_NODE_PARAMETERS)


PARTIAL_REJECTION_SHARE = 0.1
"""Share of a window's messages rejected above which an input that is accepted is WARN."""

ROW_REASONS = frozenset({'innovation_gate', 'numerical', 'redundant'})
"""
Refusals that are no fault of the input: rows of accepted samples the update's gate drops,
and slips left out because the wheel speeds and the ground speed say as much.
"""

MALFORMED_QUIET_NS = 5_000_000_000
"""After bytes the middleware could not deserialise, skip it (and its print) for this long."""


@dataclass
class InputStats:
    """Node-side bookkeeping of one input topic (the filter keeps its own in its health)."""

    topic: str
    received: int = 0
    rejected: collections.Counter = field(default_factory=collections.Counter)
    last_rejection: str = ''
    last_receipt_ns: Optional[int] = None
    last_stamp_ns: Optional[int] = None
    window_count: int = 0
    window_rejected: collections.Counter = field(default_factory=collections.Counter)
    period_ns: float = 0.0
    lost: int = 0
    long_gaps: int = 0  # in a row, and the losses they counted (count_losses)
    long_gaps_lost: int = 0
    longest_ns: int = 0
    longest_cpu_ns: int = 0
    core_accepted: int = 0
    core_rejected: dict = field(default_factory=dict)
    bad_since_ns: Optional[int] = None

    def reject(self, reason: str, text: str) -> None:
        self.rejected[reason] += 1
        self.window_rejected[reason] += 1
        self.last_rejection = text

    def count_losses(self, stamp_ns: int) -> None:
        """
        Note the last stamp passed to the filter; estimate the messages lost before it.

        From the gap of ``stamp_ns`` to the stamp before: the input's own period is the
        running mean of its regular gaps (those under 1.5 periods); a longer gap of k periods
        (up to 100: longer is silence, not loss) counts k - 1 lost messages. After
        :data:`RATE_CHANGE_GAPS` long gaps in a row the input's rate has dropped (as after an
        overload): the period becomes the last gap and the run's losses are taken back.
        """
        last, self.last_stamp_ns = self.last_stamp_ns, stamp_ns
        if last is None or stamp_ns <= last:
            return
        gap = stamp_ns - last
        period = self.period_ns
        if period <= 0.0 or gap < 1.5 * period:
            self.period_ns = gap if period <= 0.0 else period + 0.05 * (gap - period)
            self.long_gaps = self.long_gaps_lost = 0
        elif gap < 100.0 * period:
            lost = round(gap / period) - 1
            self.lost += lost
            self.long_gaps += 1
            self.long_gaps_lost += lost
            if self.long_gaps >= RATE_CHANGE_GAPS:
                self.lost -= self.long_gaps_lost
                self.period_ns = float(gap)
                self.long_gaps = self.long_gaps_lost = 0


@dataclass(frozen=True)
class _Config:
    """Everything a parameter set decides, validated as one."""

    params: TractorParams
    settings: EstimatorSettings
    node: dict


class EstimatorNode(Node):
    """Subscribes to the input contract, runs the estimator, publishes its estimates."""

    def __init__(self, *, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._vehicle_names = declare_fields(self, TractorParams)
        self._filter_names = declare_fields(self, EstimatorSettings)
        self._declare_node_parameters()
        warn_undeclared_overrides(self, ESTIMATOR_NODE)
        self._config = self._validated({})
        self._lock = threading.Lock()
        self._estimator = PitchEstimator(self._config.params, self._config.settings)
        self._decoders = self._make_decoders(self._config.node['joint_names'])
        self._parsers = {role: _cdr_parser(role) for role in contract.INPUT_TOPICS}
        self._held: Optional[list] = []
        self._clock_read_ns = -(1 << 62)
        self._clock_ns = 0
        self._future_limit_ns = 1 << 80
        self._window_estimates = 0
        self._longest_ns = self._longest_cpu_ns = 0
        self._pending: Optional[_Config] = None
        self._pending_error = ''
        self._estimates = 0
        self._last_estimate: Any = None
        self._last_marker_s = -math.inf
        self._resets_seen = 0
        self._last_tick_s: Optional[float] = None
        self._param_changes = collections.Counter()
        self._last_param_rejection = ''
        self._window_start_ns = time.monotonic_ns()

        depth = int(self._config.node['qos_depth'])
        reliability = RELIABILITIES[self._config.node['input_reliability']]
        sensor_qos = QoSProfile(depth=depth, reliability=reliability,
                                durability=qos_profile_sensor_data.durability,
                                history=qos_profile_sensor_data.history)
        output_depth = int(self._config.node['output_qos_depth'])
        self._out = self.create_publisher(JointState, OUTPUT_TOPIC, output_depth)
        self._numeric = outputs.NumericOutput(self._config.node['frame_id'])
        self._feedforward_out = self.create_publisher(WrenchStamped, outputs.FEEDFORWARD_TOPIC,
                                                      output_depth)
        self._feedforward = outputs.FeedforwardOutput(self._config.node['feedforward_frame_id'])
        self._markers = self.create_publisher(MarkerArray, MARKER_TOPIC, 10)
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._stats: dict[str, InputStats] = {}
        # Creation order matters (module docstring): the contract lists the IMU last.
        for role, spec in contract.INPUT_TOPICS.items():
            # raw: rclpy's conversion of a message to Python objects costs more than the
            # reader's views of its CDR bytes (_cdr_parser).
            sub = self.create_subscription(message_class(spec.msgtype), spec.name,
                                           self._callback(role), sensor_qos, raw=True)
            self._stats[role] = InputStats(topic=sub.topic_name)
        period_s = float(self._config.node['diagnostics_period_s'])
        self._diagnostics_period_ns = round(period_s * 1e9)
        self._timer = self.create_timer(period_s, self._on_diagnostics_timer,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.add_pre_set_parameters_callback(self._check_parameters)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.get_logger().info(
            f'estimating from {", ".join(s.topic for s in self._stats.values())}; publishing '
            f'{self._out.topic_name}, {self._feedforward_out.topic_name}, '
            f'{self._markers.topic_name}, {DIAGNOSTICS_TOPIC}')

    # --- parameters -----------------------------------------------------------------------

    def _declare_node_parameters(self) -> None:
        declare_table(self, ESTIMATOR_NODE_PARAMETERS)

    def _validated(self, changes: dict) -> _Config:
        """Return the configuration after ``changes``, or raise ParameterError saying why."""
        vehicle = current_values(self, self._vehicle_names)
        vehicle.update(changed_values(changes, self._vehicle_names))
        settings = current_values(self, self._filter_names)
        settings.update(changed_values(changes, self._filter_names))
        node = current_values(self, NODE_PARAMETER_NAMES)
        node.update(changed_values(changes, NODE_PARAMETER_NAMES))
        names = list(node['joint_names'])
        if len(names) != 4 or len(set(names)) != 4 or not all(names):
            raise ParameterError(f'joint_names must be 4 distinct, non-empty names (front '
                                 f'left, front right, rear left, rear right), got {names}')
        for name, choices in (('input_reliability', RELIABILITIES), ('executor', EXECUTORS)):
            if node[name] not in choices:
                raise ParameterError(f'{name} = {node[name]!r}: choose one of '
                                     f'{", ".join(choices)}')
        return _Config(TractorParams.from_mapping(vehicle),
                       EstimatorSettings.from_mapping(settings), node)

    def _check_parameters(self, parameters: list[Parameter]) -> list[Parameter]:
        """
        Validate a change before rclpy's own checks so that every rejection is counted.

        A rejected change is counted, logged with its name and reason, and refused by
        :meth:`_validate_parameters` with that reason. rclpy checks the names only after this
        callback, and its error for an undeclared name lists none ("undeclared
        parameter(s): []": it builds the list from a spent generator); so for a change that
        names an undeclared parameter, a harmless declared one (``frame_id`` at its current
        value) goes on in its place, to be refused with this reason.
        """
        changes = {p.name: p.value for p in parameters}
        undeclared = [p.name for p in parameters if not self.has_parameter(p.name)]
        try:
            if undeclared:
                raise ParameterError(f'{undeclared[0]}: undeclared parameter'
                                     f'{unknown_hint(undeclared[0], (ESTIMATOR_NODE,))}')
            for p in parameters:
                why = descriptor_violation(self, p)
                if why:
                    raise ParameterError(why)
            self._pending = self._validated(changes)
            self._pending_error = ''
        except ParameterError as err:
            self._pending = None
            self._pending_error = str(err)
            self._param_changes['rejected'] += 1
            self._last_param_rejection = self._pending_error
            self.get_logger().warning(f'parameter change rejected, nothing changed: {err}')
            if undeclared:
                return [Parameter('frame_id', value=self.get_parameter('frame_id').value)]
        return parameters

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        if self._pending is None:
            return SetParametersResult(successful=False, reason=self._pending_error)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        config, self._pending = self._pending, None
        if config is None:
            return
        names = ', '.join(f'{p.name}={p.value}' for p in parameters)
        rebuild = any(p.name in self._vehicle_names or p.name in self._filter_names
                      for p in parameters)
        with self._lock:
            self._config = config
            self._clock_read_ns = -(1 << 62)  # the future-stamp tolerance may have changed
            self._decoders = self._make_decoders(config.node['joint_names'])
            self._numeric = outputs.NumericOutput(config.node['frame_id'])
            self._feedforward = outputs.FeedforwardOutput(config.node['feedforward_frame_id'])
            if rebuild:
                self._estimator = PitchEstimator(config.params, config.settings)
                self._resets_seen = 0
                self._last_tick_s = None
                self._held = []
        self._last_tick_s: Optional[float] = None
        self._param_changes['accepted'] += 1
        if rebuild:
            self.get_logger().info(f'parameters changed ({names}): vehicle/filter rebuilt, '
                                   f'filter reset')
        else:
            self.get_logger().info(f'parameters changed ({names})')

    @staticmethod
    def _make_decoders(joint_names: list[str]) -> dict[str, Callable[[Any], Any]]:
        return {role: contract.decoder(role, tuple(joint_names))
                for role in contract.INPUT_TOPICS}

    # --- inputs ---------------------------------------------------------------------------

    def _callback(self, role: str) -> Callable[[Any], None]:
        return functools.partial(self._on_message, role)

    def _on_message(self, role: str, raw: bytes) -> None:
        """
        Handle one input message: parse it, drop duplicates, decode it, feed the filter.

        This runs for every input message (2500 a second at the target load), so it keeps to
        plain attribute arithmetic; the clock is read at most every
        :data:`CLOCK_READ_PERIOD_NS` (:meth:`_read_clock`). A message with the stamp of the
        last one passed to the filter for that input (a re-sent message: a bridge replaying
        its queue of the latest sample) is dropped and counted as ``duplicate`` before it is
        decoded (older stamps go on to the filter, which takes time going back for a
        restart); so is one the views take for malformed CDR (``malformed``). The stamps are
        compared as integer nanoseconds. Its wall and CPU durations are noted (the longest
        of each window on ``/diagnostics``).
        """
        stats = self._stats[role]
        stats.received += 1
        stats.window_count += 1
        receipt_ns = stats.last_receipt_ns = time.monotonic_ns()
        cpu_ns = time.thread_time_ns()
        try:
            self._handle(role, raw, stats, receipt_ns)
        finally:
            stats.longest_ns = max(stats.longest_ns, time.monotonic_ns() - receipt_ns)
            stats.longest_cpu_ns = max(stats.longest_cpu_ns, time.thread_time_ns() - cpu_ns)
        if receipt_ns - self._window_start_ns >= self._diagnostics_period_ns:
            # A report due while messages keep the executor busy goes out from here: under an
            # overload the timer's event waits behind them (4 reports in 3 s instead of 15).
            self._publish_diagnostics()

    def _handle(self, role: str, raw: bytes, stats: InputStats, receipt_ns: int) -> None:
        """Do the work of :meth:`_on_message`."""
        try:
            msg = self._parsers[role](raw)
            stamp = msg.header.stamp
            stamp_ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
            if stamp_ns == stats.last_stamp_ns:
                stats.reject('duplicate', f'{role}: stamp {stamp_ns} ns received again')
                return
            sample = self._decoders[role](msg)
        except InputError as err:
            self._reject(role, err.reason, str(err))
            return
        stamp_s = sample.stamp_s
        if receipt_ns - self._clock_read_ns > CLOCK_READ_PERIOD_NS:
            self._read_clock(receipt_ns)
        if stamp_ns > self._future_limit_ns:
            self._reject(role, 'future_stamp',
                         f'{role}: stamped {(stamp_ns - self._clock_ns) * 1e-9:.3f} s ahead '
                         f'of the node clock')
            return
        stats.count_losses(stamp_ns)
        with self._lock:
            if self._held is None:  # the steady state: no start-up hold (see _feed)
                estimate = self._estimator.process(sample)
                if role == 'imu':
                    self._check_time_jump(stamp_s)
                estimates = () if estimate is None else (estimate,)
            else:
                estimates = self._feed(role, sample)
        for estimate in estimates:
            out_stamp = (msg.header.stamp if estimate.stamp_s == stamp_s
                         else outputs.stamp_from_seconds(estimate.stamp_s))
            self._publish(estimate, out_stamp)

    def _feed(self, role: str, sample: Any) -> list[Any]:
        """
        Pass a sample to the estimator during the start-up hold (see below).

        When the filter (re)starts, the first messages may wait in the queues together, and
        the ``single_threaded`` executor serves the IMU subscription last (the ``events``
        executor serves them as they arrived, which may put a ``wheel_torque`` sample of the
        same stamp first); the estimator would then tick on a ``wheel_torque`` sample (its
        mode for a hub-transducer set without an IMU) before the IMU sample that precedes it
        in time. So until the first IMU sample, the other samples are held back and fed after
        it; if no IMU sample comes within :data:`STARTUP_HOLD_S` of sample time, there is
        none, and they are fed as they are.
        """
        held = self._held
        if role != 'imu':
            held.append(sample)
            if sample.stamp_s - min(s.stamp_s for s in held) <= STARTUP_HOLD_S:
                return []
            order = sorted(held, key=lambda s: s.stamp_s)
        else:
            order = [sample] + sorted(held, key=lambda s: s.stamp_s)
        self._held = None
        estimates = []
        for item in order:
            estimate = self._estimator.process(item)
            if isinstance(item, ImuSample):
                self._check_time_jump(item.stamp_s)
            if estimate is not None:
                estimates.append(estimate)
        return estimates

    def _read_clock(self, monotonic_ns: int) -> None:
        """
        Read the node clock (ROS or simulated time) and set the future-stamp limit from it.

        Reading the clock costs more than the rest of the stamp check; against a future-stamp
        tolerance of half a second (default) a reading up to 10 ms old is as good. While a
        simulated clock has not started (zero), no stamp is judged.
        """
        self._clock_read_ns = monotonic_ns
        self._clock_ns = self.get_clock().now().nanoseconds
        self._future_limit_ns = (
            self._clock_ns + int(self._config.node['future_stamp_tolerance_s'] * 1e9)
            if self._clock_ns > 0 else 1 << 80)

    def _reject(self, role: str, reason: str, text: str) -> None:
        self._stats[role].reject(reason, text)
        self.get_logger().warning(f'rejected {role} message ({reason}): {text}',
                                  throttle_duration_sec=5.0)

    def _check_time_jump(self, stamp_s: float) -> None:
        """
        Say once why the filter restarted when the IMU time jumped (e.g. a looping bag).

        The estimator resets itself when a tick is older than the last one or follows a gap
        longer than ``max_step_s``; only then is its (costly) health record consulted.
        """
        last, self._last_tick_s = self._last_tick_s, stamp_s
        if last is None or last < stamp_s <= last + self._config.settings.max_step_s:
            return
        health = self._estimator.health()
        if health.resets > self._resets_seen:
            self._resets_seen = health.resets
            self.get_logger().info(f'filter reset: {health.last_reset_reason}')

    def _publish(self, estimate: Any, stamp: Any) -> None:
        node = self._config.node
        frame_id = node['frame_id']
        self._out.publish(self._numeric(estimate, stamp))
        self._feedforward_out.publish(self._feedforward(estimate, stamp))
        self._estimates += 1
        self._last_estimate = estimate
        due = estimate.stamp_s - self._last_marker_s
        if due >= node['marker_period_s'] or due < 0.0:
            self._last_marker_s = estimate.stamp_s
            stamp = Time(sec=stamp.sec, nanosec=stamp.nanosec)  # a message view's, maybe
            self._markers.publish(outputs.markers(self._config.params, estimate, stamp,
                                                  frame_id, node['marker_pitch_scale']))

    # --- diagnostics ----------------------------------------------------------------------

    def _on_diagnostics_timer(self) -> None:
        """Publish the report unless a message callback published one half a period ago."""
        if time.monotonic_ns() - self._window_start_ns >= self._diagnostics_period_ns // 2:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        now_ns = time.monotonic_ns()
        window_s = max((now_ns - self._window_start_ns) * 1e-9, 1e-9)
        self._window_start_ns = now_ns
        timeout_s = self._config.node['input_timeout_s']
        with self._lock:
            health = self._estimator.health()
            estimate = self._last_estimate
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        for role, stats in self._stats.items():
            msg.status.append(self._input_status(role, stats, health.inputs.get(role), now_ns,
                                                 window_s, timeout_s))
        imu = next(st for st in msg.status if st.name.endswith(' imu'))
        msg.status.append(self._filter_status(health, estimate, imu))
        for stats in self._stats.values():
            stats.window_count = 0
            stats.window_rejected.clear()
            self._longest_ns = max(self._longest_ns, stats.longest_ns)
            self._longest_cpu_ns = max(self._longest_cpu_ns, stats.longest_cpu_ns)
            stats.longest_ns = stats.longest_cpu_ns = 0
        self._window_estimates = self._estimates
        self._diagnostics.publish(msg)

    def _input_status(self, role: str, stats: InputStats, core: Any, now_ns: int,
                      window_s: float, timeout_s: float) -> DiagnosticStatus:
        """
        Judge one input by what the window accepted, not by what arrived.

        Accepted: the samples the filter took in the window (its counters' change);
        rejected: the node's refusals at the door and the filter's, by reason (the gate's
        refusals of rows of accepted samples aside). An input all of whose messages were
        rejected is WARN, and ERROR once that has lasted ``input_timeout_s``; one with more
        than :data:`PARTIAL_REJECTION_SHARE` of its messages rejected is WARN.
        """
        status = DiagnosticStatus(name=f'{self.get_name()}: input {role}',
                                  hardware_id=stats.topic)
        missing_level = DiagnosticStatus.ERROR if role == 'imu' else DiagnosticStatus.WARN
        rejected = collections.Counter(stats.window_rejected)
        accepted = 0
        if core is not None:
            accepted = core.accepted - stats.core_accepted
            stats.core_accepted = core.accepted
            for reason, count in core.rejected.items():
                if reason not in ROW_REASONS:
                    rejected[reason] += count - stats.core_rejected.get(reason, 0)
            stats.core_rejected = dict(core.rejected)
        rejected = +rejected  # a reset of the filter's counters leaves no negative count
        n_rejected = sum(rejected.values())
        dominant = rejected.most_common(1)[0][0] if rejected else ''
        msgtype = contract.INPUT_TOPICS[role].msgtype
        others = sorted({info.topic_type for info in self.get_publishers_info_by_topic(
            stats.topic) if info.topic_type != msgtype})
        if stats.last_receipt_ns is None:
            age_s = math.inf
            status.level, status.message = missing_level, 'no message received yet'
        else:
            age_s = (now_ns - stats.last_receipt_ns) * 1e-9
            all_rejected = n_rejected and accepted <= 0
            if not all_rejected:
                stats.bad_since_ns = None
            elif stats.bad_since_ns is None:
                stats.bad_since_ns = now_ns - int(window_s * 1e9)
            if age_s > timeout_s:
                status.level = missing_level
                status.message = f'silent for {age_s:.1f} s'
            elif all_rejected:
                bad_s = (now_ns - stats.bad_since_ns) * 1e-9
                status.level = (DiagnosticStatus.ERROR if bad_s >= timeout_s
                                else DiagnosticStatus.WARN)
                status.message = (f'all {n_rejected} messages rejected for {bad_s:.1f} s '
                                  f'({dominant})')
            elif others:
                status.level = DiagnosticStatus.WARN
                status.message = f'a publisher of {others[0]} on this topic (not received)'
            elif n_rejected > PARTIAL_REJECTION_SHARE * max(stats.window_count, 1):
                status.level = DiagnosticStatus.WARN
                status.message = (f'{n_rejected} of {stats.window_count} messages rejected '
                                  f'({dominant})')
            else:
                status.level, status.message = DiagnosticStatus.OK, 'receiving'
        if role == 'imu' and status.level == DiagnosticStatus.ERROR:
            status.message += ': no estimates without the IMU tick'
        period_s = stats.period_ns * 1e-9
        values = {
            'topic': stats.topic,
            'type': msgtype,
            'received': str(stats.received),
            'rate_hz': f'{stats.window_count / window_s:.1f}',
            'accepted_in_window': str(max(accepted, 0)),
            'rejected_in_window': str(n_rejected),
            'stamp_rate_hz': f'{1.0 / period_s:.1f}' if period_s > 0.0 else 'nan',
            'lost_estimated': str(stats.lost),
            'staleness_s': f'{age_s:.3f}',
            'last_stamp_ns': str(stats.last_stamp_ns or 0),
            'longest_callback_ms': f'{stats.longest_ns * 1e-6:.3f}',
            'longest_callback_cpu_ms': f'{stats.longest_cpu_ns * 1e-6:.3f}',
            'rejected': str(sum(stats.rejected.values())),
        }
        values.update({f'rejected.{k}': str(v) for k, v in sorted(stats.rejected.items())})
        if stats.last_rejection:
            values['last_rejection'] = stats.last_rejection
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        return status

    def _filter_status(self, health: Any, estimate: Any, imu: DiagnosticStatus
                       ) -> DiagnosticStatus:
        """
        Judge the filter by what it published in the window.

        ERROR when its IMU tick is gone (the IMU input is ERROR: silent, or all rejected for
        ``input_timeout_s``); WARN when it published nothing in the window, or only priors
        (nothing of the state measured), or something rests on the priors.
        """
        status = DiagnosticStatus(name=f'{self.get_name()}: filter', hardware_id='estimator')
        published = self._estimates - self._window_estimates
        values = {
            'estimates_published': str(self._estimates),
            'estimates_in_window': str(published),
            'longest_callback_ms': f'{self._longest_ns * 1e-6:.3f}',
            'longest_callback_cpu_ms': f'{self._longest_cpu_ns * 1e-6:.3f}',
            'parameter_changes_accepted': str(self._param_changes['accepted']),
            'parameter_changes_rejected': str(self._param_changes['rejected']),
        }
        if self._last_param_rejection:
            values['last_parameter_rejection'] = self._last_param_rejection
        if estimate is not None:
            values['alpha_defined'] = str(bool(estimate.alpha_defined))
            values['regime'] = str(estimate.regime)
        values.update(dict(outputs.flatten('health', health)))
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        unobservable = health.unobservable
        if imu.level == DiagnosticStatus.ERROR:
            status.level = DiagnosticStatus.ERROR
            status.message = f'no IMU tick, no estimates (imu: {imu.message.split(":")[0]})'
        elif self._estimates == 0:
            status.level, status.message = DiagnosticStatus.WARN, 'no estimate yet'
        elif published == 0:
            status.level, status.message = DiagnosticStatus.WARN, 'no estimate in the window'
        elif unobservable:
            status.level = DiagnosticStatus.WARN
            only = ' (only priors)' if 'total force' in unobservable else ''
            status.message = (f'degraded{only}, falling back to priors for: '
                              + ', '.join(sorted(unobservable)))
        else:
            # A weakly observable share is estimated, its std says how well: OK, and named.
            status.level = DiagnosticStatus.OK
            status.message = '; '.join(('estimating', *health.weakly_observable))
        return status


def message_class(msgtype: str) -> type:
    """Return the rclpy message class of a ROS type name (``sensor_msgs/msg/Imu``)."""
    package, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def _cdr_parser(role: str) -> Callable[[bytes], Any]:
    """
    Return the parser of one input's CDR bytes into a message view (what ``analyze`` reads).

    Bytes whose lengths the reader's views can tell are no message (a sequence longer than
    the bytes left) are rejected as ``malformed`` at once; other bytes the views do not take
    as regular CDR (big-endian, say) are deserialised by rclpy, whose middleware prints a
    line for each message it cannot read; after such a failure, the bytes the views do not
    take are rejected without it for :data:`MALFORMED_QUIET_NS` (the print throttled).
    """
    msgtype = contract.INPUT_TOPICS[role].msgtype
    msg_class = message_class(msgtype)
    quiet_until = [0]

    def malformed(raw: bytes, problem: str) -> Any:
        raise InputError(f'{role}: the message is no {msgtype} ({problem})', reason='malformed')

    def fallback(raw: bytes) -> Any:
        now = time.monotonic_ns()
        if now < quiet_until[0]:
            malformed(raw, 'not regular CDR; the deserialiser failed on this topic less than '
                           f'{MALFORMED_QUIET_NS * 1e-9:.0f} s ago')
        try:
            return deserialize_message(raw, msg_class)
        except Exception as err:  # rclpy raises RuntimeError, TypeError, ... for bad bytes
            quiet_until[0] = now + MALFORMED_QUIET_NS
            raise InputError(f'{role}: the message is no {msgtype} ({err})',
                             reason='malformed') from err
    # A type without a view (WrenchStamped: one message every few ticks) goes to rclpy.
    return stream_decoder(msgtype, fallback, malformed) if msgtype in VIEWS else fallback


def make_executor(node: EstimatorNode) -> Executor:
    """Return the executor the node's ``executor`` parameter names, in the node's context."""
    return EXECUTORS[node.get_parameter('executor').value](context=node.context)


def spin(node: EstimatorNode) -> None:
    """
    Serve the node's callbacks with its chosen executor until its context shuts down.

    ``rclpy.spin`` calls ``spin_once()`` without a timeout; this rclpy's ``EventsExecutor``
    then busy-waits and never serves a callback (its own ``spin()`` too), so every call here
    has a timeout. One ``spin_until_future_complete`` on a future nobody completes serves
    callbacks for :data:`SPIN_TIMEOUT_S` inside the executor, where a ``spin_once`` loop
    would return to Python (and check the context) for each one. Raises
    ``ExternalShutdownException`` when the context shuts down (Ctrl-C).
    """
    executor = make_executor(node)
    executor.add_node(node)
    try:
        while node.context.ok():
            # A new future each time: each call leaves a done-callback on it.
            executor.spin_until_future_complete(Future(), timeout_sec=SPIN_TIMEOUT_S)
    finally:
        executor.remove_node(node)


def _serve(node: EstimatorNode) -> None:
    apply_realtime_priority(node)
    spin(node)


def main(args: Optional[list[str]] = None) -> int:
    """Entry point of the ``pitch_estimator`` console script (Jazzy node life cycle)."""
    return run_node(NODE_NAME, EstimatorNode, _serve, args)


if __name__ == '__main__':
    sys.exit(main())
