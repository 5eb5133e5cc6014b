"""
Fault injection against a running ``pitch_estimator`` (``test/faults``, ``bench/faults.py``).

An :class:`Injector` in this process publishes the five inputs of a simulated bag at their
recorded rates over loopback DDS (the bag looped, its stamps shifted to the wall clock), and
applies scripted :class:`Fault`s in their time windows; a recorder in a process of its own
(:mod:`~tractor_pitch_ros.nodes.recorder`) notes each estimate and ``/diagnostics`` array with
its arrival and publish times. :func:`judge` then checks, for each fault: the
node alive, its output going on (or resuming within the fault's stated time once the fault
ends), ``/diagnostics`` naming the fault at the expected level, the front share back within
its band (0.05 of the undisturbed share at the same bag phase, in the next braking phase
after the fault) and the longest callback the node reported for the windows of the fault.
"""

from __future__ import annotations

import math
import struct
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String

from tractor_pitch_ros.bag.contract import INPUT_TOPICS
from tractor_pitch_ros.bag.reader import open_bag
from tractor_pitch_ros.nodes import processes
from tractor_pitch_ros.nodes.estimator_node import NODE_NAME, message_class
from tractor_pitch_ros.nodes.outputs import OUTPUT_TOPIC
from tractor_pitch_ros.nodes.recorder import Recorder, Records

NS = 1_000_000_000
OK, WARN, ERROR = (int.from_bytes(level, 'little') for level in (
    DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR))
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}
_STAMP = struct.Struct('<iI')

Message = tuple[str, bytes]
"""(role, CDR bytes) of one message to publish."""


def bag_messages(bag: Path) -> list[tuple[int, str, bytes]]:
    """Every input message of ``bag``: (stamp ns from its header, role, CDR bytes), sorted."""
    by_topic = {name: role for role, spec in INPUT_TOPICS.items()
                for name in (spec.name, '/' + spec.name)}
    out = []
    with open_bag(bag) as reader:
        for topic, _, _, raw in reader.messages(list(by_topic)):
            sec, nanosec = _STAMP.unpack_from(raw, 4)
            out.append((sec * NS + nanosec, by_topic[topic], bytes(raw)))
    out.sort(key=lambda m: m[0])
    return out


def restamped(raw: bytes, stamp_ns: int) -> bytes:
    """Return CDR bytes of a stamped message with ``header.stamp`` set to ``stamp_ns``."""
    sec, nanosec = divmod(stamp_ns, NS)
    return raw[:4] + _STAMP.pack(sec, nanosec) + raw[12:]


def edited(role: str, raw: bytes, change: Callable[[Any], None]) -> bytes:
    """Return ``raw`` deserialised, changed by ``change`` (in place) and serialised again."""
    msg = deserialize_message(raw, message_class(INPUT_TOPICS[role].msgtype))
    change(msg)
    return serialize_message(msg)


@dataclass
class Fault:
    """
    One scripted fault: what it does to the stream in its window, what the node must show.

    ``transform(injector, role, raw)`` returns the messages to publish instead of one
    message during the window (``[]`` drops it); ``at_start(injector)`` runs once when the
    window opens. ``status`` is the suffix of the ``/diagnostics`` status that must name
    the fault (``input imu``, ``filter``) at ``level`` with ``keyword`` in its message or
    values; ``resume_s`` is the longest the output may stop after the window closes (or
    during it, when ``stops_output`` is false). ``workers`` (as
    :class:`~tractor_pitch_ros.nodes.overload.Overload`) are started before the run, told
    its schedule when it begins (``go(injector)``: they wait for the window themselves, so
    that they publish from its first instant) and closed after it.
    """

    name: str
    duration_s: float
    status: str
    level: int
    keyword: str
    transform: Optional[Callable[[Any, str, bytes], list[Message]]] = None
    at_start: Optional[Callable[[Any], None]] = None
    stops_output: bool = False
    resume_s: float = 0.2
    settle_s: float = 1.0
    workers: Any = None  # publishers of its own: start(), wait_ready(), go(), close()
    start_s: float = 0.0  # set by the schedule


def _nan_imu(_inj: Any, role: str, raw: bytes) -> list[Message]:
    if role != 'imu':
        return [(role, raw)]
    return [(role, edited(role, raw, lambda m: setattr(m.linear_acceleration, 'x', math.nan)))]


def _values(target: str, value: float) -> Callable[[Any, str, bytes], list[Message]]:
    def transform(_inj: Any, role: str, raw: bytes) -> list[Message]:
        if role != target:
            return [(role, raw)]
        return [(role, edited(role, raw, lambda m: setattr(m, 'effort', [value] * 4)))]
    return transform


def _joint_change(target: str, change: Callable[[Any], None]
                  ) -> Callable[[Any, str, bytes], list[Message]]:
    def transform(_inj: Any, role: str, raw: bytes) -> list[Message]:
        return [(role, edited(role, raw, change) if role == target else raw)]
    return transform


def _drop(target: str) -> Callable[[Any, str, bytes], list[Message]]:
    return lambda _inj, role, raw: [] if role == target else [(role, raw)]


def _shift(offset_s: float, once: bool = False, from_wall: bool = False
           ) -> Callable[[Any, str, bytes], list[Message]]:
    """Shift the stamps by ``offset_s`` (``from_wall``: to the wall clock plus it)."""
    done: set[str] = set()

    def transform(_inj: Any, role: str, raw: bytes) -> list[Message]:
        if once and role in done:
            return [(role, raw)]
        done.add(role)
        sec, nanosec = _STAMP.unpack_from(raw, 4)
        base = time.time_ns() if from_wall else sec * NS + nanosec
        return [(role, restamped(raw, base + int(offset_s * NS)))]
    return transform


def _copies(count: int) -> Callable[[Any, str, bytes], list[Message]]:
    return lambda _inj, role, raw: [(role, raw)] * count


def _burst(inj: Any) -> None:
    """1,000 re-sent copies of the latest message of each input (a replayed queue)."""
    for _ in range(1000):
        for role, raw in inj.latest.items():
            inj.publish(role, raw)


def _malformed(_inj: Any, role: str, raw: bytes) -> list[Message]:
    if role == 'brake_torque':  # names count of 2^24: lengths the views can tell
        return [(role, raw[:24] + struct.pack('<I', 1 << 24) + raw[28:])]
    if role == 'ground_speed':  # big-endian flag on little-endian bytes: the deserialiser's
        return [(role, raw[:1] + b'\x00' + raw[2:])]
    return [(role, raw)]


def _wrong_type(inj: Any) -> None:
    for _ in range(50):
        inj.wrong_type.publish(String(data='not a TwistStamped'))


def _bad_parameters(inj: Any) -> None:
    """Ask for three invalid changes from a thread: the injector publishes on meanwhile."""
    def ask() -> None:
        inj.rejected_replies = [inj.set_parameter(name, value) for name, value in (
            ('mass_kg', -1.0), ('input_timeout_s', math.nan), ('mas_kg', 4000.0))]
    threading.Thread(target=ask, daemon=True).start()


def standard_faults(long: bool = False) -> list[Fault]:
    """
    Return the scripted faults, in the order they run (``long``: the script's long cases).

    Levels: a fault the node drops at the door or the filter rejects is WARN on its input
    (ERROR once it lasts ``input_timeout_s``: 0.5 s); a fault that stops the IMU tick is
    ERROR on the IMU and the filter.
    """
    faults = [
        Fault('NaN IMU acceleration', 0.6, 'input imu', WARN, 'not_finite', _nan_imu),
        Fault('huge brake torque', 0.6, 'input brake_torque', WARN, 'out_of_range',
              _values('brake_torque', 1e12)),
        Fault('Inf hub torque', 0.6, 'input wheel_torque', WARN, 'infinite', _values(
            'wheel_torque', math.inf)),
        Fault('unknown joint names', 0.6, 'input wheel_slip', WARN, 'joint',
              _joint_change('wheel_slip', lambda m: setattr(m, 'name', list('abcd')))),
        Fault('3 efforts for 4 joints', 0.6, 'input brake_torque', WARN, 'length',
              _joint_change('brake_torque', lambda m: setattr(m, 'effort', m.effort[:3]))),
        # The injector itself needs about 0.2 s to publish the 5,000 copies.
        Fault('1,000 re-sent copies of each input', 0.5, 'input imu', WARN, 'duplicate',
              at_start=_burst, resume_s=0.4),
        Fault('IMU stamp 10 s back (glitch)', 0.3, 'filter', OK, '',
              _shift(-10.0, once=True)),
        Fault('stamps 100 s ahead (glitch)', 0.3, 'input imu', OK, 'future_stamp',
              _shift(100.0, once=True, from_wall=True)),
        Fault('IMU silent 2 s', 2.0, 'filter', ERROR, 'silent', _drop('imu'),
              stops_output=True),
        Fault('brake torque silent 2 s', 2.0, 'input brake_torque', WARN, 'silent',
              _drop('brake_torque')),
        Fault('malformed CDR', 0.6, 'input brake_torque', WARN, 'malformed', _malformed),
        Fault('wrong type on ground_speed', 0.6, 'input ground_speed', WARN, 'String',
              at_start=_wrong_type),
        Fault('invalid parameter changes', 0.6, 'filter', OK, 'mas_kg',
              at_start=_bad_parameters),
    ]
    if long:
        faults += [
            Fault('every stamp 100 s ahead for 3 s', 3.0, 'filter', ERROR, 'future_stamp',
                  _shift(100.0, from_wall=True), stops_output=True),
            Fault('every stamp 10 s back for 3 s', 3.0, 'filter', OK, '', _shift(-10.0),
                  settle_s=2.0),
            Fault('10x overload of every input for 3 s', 3.0, 'input imu', WARN,
                  'duplicate', _copies(10)),
        ]
    return faults


@dataclass
class Outcome:
    """What :func:`judge` found for one fault."""

    fault: Fault
    alive: bool
    longest_gap_s: float
    resumed: bool
    diagnosis: str
    named: bool
    share_error: float
    longest_callback_ms: float
    longest_callback_cpu_ms: float

    @property
    def survived(self) -> bool:
        """
        Tell whether the node lived, its output came back after the fault and it named it.

        And whether the front share came back in its band, where that was judged (not when
        another fault overlaps its window, in a packed schedule: ``n/a``). No time limit
        (the test suite's check): see :attr:`passed`.
        """
        return (self.alive and self.resumed and self.named
                and not self.share_error > 0.0)

    @property
    def passed(self) -> bool:
        """Tell whether it :attr:`survived` and its output went on or resumed in time."""
        f = self.fault
        allowed = (f.duration_s if f.stops_output else 0.0) + f.resume_s
        return self.survived and self.longest_gap_s <= allowed

    @property
    def expected(self) -> str:
        """Return the expectation in words (output, diagnosis)."""
        f = self.fault
        output = (f'resumes <= {f.resume_s:.1f} s after' if f.stops_output
                  else f'gaps <= {f.resume_s:.1f} s')
        return f'{output}; {f.status} {LEVEL_NAMES[f.level]} {f.keyword}'.rstrip()


class Injector:
    """The publisher of the inputs (and the client of the node's parameters)."""

    def __init__(self, messages: list[tuple[int, str, bytes]], context: Any) -> None:
        self.messages = messages
        self.span_ns = messages[-1][0] - messages[0][0] + 2_000_000
        self.node = rclpy.create_node('fault_injector', context=context)
        qos = QoSProfile(depth=2000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.pubs = {role: self.node.create_publisher(message_class(spec.msgtype), spec.name,
                                                      qos)
                     for role, spec in INPUT_TOPICS.items()}
        # Another type on an input name needs a participant (a context) of its own.
        self._other = rclpy.Context()
        rclpy.init(context=self._other)
        self._other_node = rclpy.create_node('fault_injector_wrong_type', context=self._other)
        self.wrong_type = self._other_node.create_publisher(
            String, INPUT_TOPICS['ground_speed'].name, 10)
        self.params = self.node.create_client(SetParameters, f'/{NODE_NAME}/set_parameters')
        self.latest: dict[str, bytes] = {}
        self.t0, self.wall0_ns = 0.0, 0  # of the run: its monotonic start, wall stamp base
        self.rejected_replies: list[str] = []

    def publish(self, role: str, raw: bytes) -> None:
        """Publish CDR bytes on the input topic of ``role``."""
        self.pubs[role].publish(raw)

    def set_parameter(self, name: str, value: Any) -> str:
        """Ask the node to set one parameter; return its reply's reason ('' when accepted)."""
        request = SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()])
        future = self.params.call_async(request)
        deadline = time.monotonic() + 5.0
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        return future.result().results[0].reason if future.done() else 'no reply'

    def wait_ready(self, timeout_s: float = 30.0) -> bool:
        """Wait until the node subscribes to every input and publishes its output."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if (self.node.count_publishers(OUTPUT_TOPIC) > 0
                    and all(p.get_subscription_count() > 0 for p in self.pubs.values())
                    and self.params.service_is_ready()):
                return True
            time.sleep(0.05)
        return False

    def run(self, faults: list[Fault], lead_s: float, gap_s: float,
            window: Optional[Callable[[Fault], tuple[float, float]]] = None) -> float:
        """
        Publish the looped bag in real time with ``faults`` one after another; return t0.

        The first ``lead_s`` (a loop of the bag: the reference of the band) is undisturbed;
        each fault then takes its window followed by ``gap_s``,
        or, with ``window`` (the fault's judged window of the front share), the next fault
        starts ``gap_s`` after that window closes.
        """
        start = lead_s
        for fault in faults:
            fault.start_s = start
            start += fault.duration_s + gap_s
            if window is not None:
                start = window(fault)[1] + gap_s
        total_s = start
        t0 = self.t0 = time.monotonic()
        wall0_ns = self.wall0_ns = time.time_ns()
        for fault in faults:
            if fault.workers is not None:
                fault.workers.go(self)
        first = self.messages[0][0]
        loop, index, active = 0, 0, None
        begun: set[int] = set()
        while True:
            if index == len(self.messages):
                loop, index = loop + 1, 0
            stamp_ns, role, raw = self.messages[index]
            rel_ns = stamp_ns - first + loop * self.span_ns
            if rel_ns > total_s * NS:
                return t0
            due = t0 + rel_ns * 1e-9
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            # Each loop replays the bag's stamps one span earlier than the loop before: time
            # goes back, the filter restarts from its priors as at the first loop (a looped
            # bag's stamps continued forward would join the end of a braking run at low
            # speed to the coasting start at speed, which no filter should follow).
            raw = restamped(raw, wall0_ns + stamp_ns - first - loop * self.span_ns)
            now_s = rel_ns * 1e-9
            active = next((i for i, f in enumerate(faults)
                           if f.start_s <= now_s < f.start_s + f.duration_s), None)
            out = [(role, raw)]
            if active is not None:
                fault = faults[active]
                if active not in begun:
                    begun.add(active)
                    if fault.at_start is not None:
                        fault.at_start(self)
                if fault.transform is not None:
                    out = fault.transform(self, role, raw)
            for item in out:
                self.publish(*item)
            self.latest[role] = raw
            index += 1

    def close(self) -> None:
        """Destroy the nodes (their publishers and subscriptions go with them)."""
        self.node.destroy_node()
        self._other_node.destroy_node()
        rclpy.try_shutdown(context=self._other)


def _level(status: Any) -> int:
    level = status.level
    return int.from_bytes(level, 'little') if isinstance(level, bytes) else int(level)


def _named(status: Any, fault: Fault) -> bool:
    if _level(status) != fault.level:
        return False
    text = status.message + ' ' + ' '.join(f'{kv.key}={kv.value}' for kv in status.values)
    return fault.keyword.lower() in text.lower()


def braking_phase(messages: list[tuple[int, str, bytes]]) -> tuple[float, float]:
    """Phase of the bag (s from its first message) while the brake torque is above 10 %."""
    first = messages[0][0]
    msgtype = message_class(INPUT_TOPICS['brake_torque'].msgtype)
    brake = [((stamp - first) * 1e-9, sum(deserialize_message(raw, msgtype).effort))
             for stamp, role, raw in messages if role == 'brake_torque']
    peak = max(abs(torque) for _, torque in brake)
    on = [t for t, torque in brake if abs(torque) > 0.1 * peak]
    return (on[0], on[-1]) if on else (0.0, 0.0)


def share_window(fault: Fault, loop_s: float, braking: tuple[float, float]
                 ) -> tuple[float, float]:
    """
    Return the window in which the front share is judged after ``fault``: 0.5 s of braking.

    The share is defined while braking only: the window opens 0.5 s (past the onset) into
    the first braking phase of the looped bag that starts ``settle_s`` or more after the
    fault ends.
    """
    ready = fault.start_s + fault.duration_s + fault.settle_s
    start = math.ceil((ready - braking[0]) / loop_s) * loop_s + braking[0]
    return start + 0.5, start + min(1.0, braking[1] - braking[0])


def _band_error(times: np.ndarray, share: np.ndarray, window: tuple[float, float],
                loop_s: float, band: float) -> float:
    """
    How far the front share in ``window`` strays beyond ``band`` from the undisturbed one.

    The reference is the same bag phase in the first loop (each loop starts from the
    priors: :meth:`Injector.run`), interpolated; compared where both shares are finite:
    the median absolute difference less ``band``, at least 0. Nan when fewer than 10
    estimates compare.
    """
    loop = times < loop_s
    after = (times >= window[0]) & (times <= window[1])
    if not after.any() or loop.sum() < 2:
        return math.nan
    reference = np.interp(times[after] % loop_s, times[loop], share[loop])
    observed = share[after]
    both = np.isfinite(observed) & np.isfinite(reference)
    if both.sum() < 10:
        return math.nan
    return float(max(np.median(np.abs(observed[both] - reference[both])) - band, 0.0))


def judge(records: Records, diagnostics: list[tuple[float, DiagnosticArray]],
          faults: list[Fault], alive: bool, loop_s: float, braking: tuple[float, float],
          band: float = 0.05) -> list[Outcome]:
    """
    Check each fault against what the recorder took (module docstring).

    The output's gaps are those of the node's publish times (the recorder's scheduling
    aside). ``diagnostics``: (arrival, array) of each ``/diagnostics`` array; every time in
    s from the run's start.
    """
    times, share = records.arrival, records.share
    published = np.sort(records.published)
    outcomes = []
    for fault in faults:
        start, end = fault.start_s, fault.start_s + fault.duration_s
        close = end + fault.resume_s + 1.0
        inside = (published >= start - 0.05) & (published <= close)
        # From the fault's start to its window's close (an output that never resumes counts).
        last_s = diagnostics[-1][0] if diagnostics else close
        tail = min(close, last_s)
        resumed = bool(((published > end) & (published <= close)).any())
        gaps = np.diff(np.concatenate([[start], published[inside], [tail]]))
        longest_gap = float(gaps.max()) if gaps.size else math.inf
        named, diagnosis, longest_cb, longest_cpu = False, '', 0.0, 0.0
        for received, array in diagnostics:
            if not start <= received <= end + 1.0:
                continue
            for status in array.status:
                values = {kv.key: kv.value for kv in status.values}
                if ': input ' in status.name:
                    longest_cb = max(longest_cb, float(values['longest_callback_ms']))
                    longest_cpu = max(longest_cpu, float(values['longest_callback_cpu_ms']))
                if status.name.endswith(fault.status) and not named:
                    diagnosis = f'{LEVEL_NAMES.get(_level(status), "?")} {status.message}'
                    named = _named(status, fault)
        window = share_window(fault, loop_s, braking)
        clean = all(other is fault or other.start_s > window[1]
                    or other.start_s + other.duration_s + other.settle_s < window[0]
                    for other in faults)
        error = _band_error(times, share, window, loop_s, band) if clean else math.nan
        outcomes.append(Outcome(fault, alive, longest_gap, resumed, diagnosis, named, error,
                                longest_cb, longest_cpu))
    return outcomes


def table(outcomes: list[Outcome]) -> str:
    """Return the fault table: scenario, expected, observed, longest callback (wall, CPU)."""
    rows = [('scenario', 'expected', 'observed', 'longest cb ms (cpu)', 'pass')]
    for o in outcomes:
        band = 'n/a' if math.isnan(o.share_error) else f'{o.share_error:.3f}'
        observed = (f'{"alive" if o.alive else "DEAD"}; longest gap {o.longest_gap_s:.2f} s; '
                    f'{o.fault.status}: {o.diagnosis}; band error {band}')
        rows.append((o.fault.name, o.expected, observed,
                     f'{o.longest_callback_ms:.2f} ({o.longest_callback_cpu_ms:.2f})',
                     'yes' if o.passed else 'NO'))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    return '\n'.join('  '.join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)


@dataclass
class Run:
    """
    One run of the suite: the outcomes, the node's log and its exit status.

    And what the recorder took, its times in s from the run's start: ``records`` (each
    estimate's arrival, publish time, stamp, front share), ``due`` (the time each estimate's
    IMU sample was due: :func:`due_times`) and ``diagnostics`` (arrival, array).
    """

    outcomes: list[Outcome]
    log: str
    exit_status: int
    replies: list[str]
    records: Records
    due: np.ndarray
    diagnostics: list[tuple[float, DiagnosticArray]]


def due_times(stamp: np.ndarray, published: np.ndarray, span_s: float) -> np.ndarray:
    """
    Return the time each IMU sample stamped ``stamp`` was due for publishing (s, run's clock).

    :meth:`Injector.run` (and the overload's processes) publish bag time t of loop L at
    t + L span, stamped t - L span: due = stamp + 2 L span, L the nearest whole number of
    (``published`` - stamp) / (2 span) (publish time of the estimate answering it).
    """
    loops = np.round((published - stamp) / (2.0 * span_s))
    return stamp + 2.0 * loops * span_s


def run_faults(bag: Path, out: Path, faults: list[Fault], gap_s: float = 1.5,
               spaced: bool = False, parameters: tuple[str, ...] = ()) -> Run:
    """
    Start ``pitch_estimator`` (a process, loopback DDS), inject ``faults``, judge them.

    The node runs with ``diagnostics_period_s`` 0.2 s (so a fault of 0.6 s spans windows)
    and the shipped parameters otherwise (``parameters``: more ``name:=value``). ``spaced``:
    each fault starts after the previous one's front share was judged (its band judged
    clean; a loop of the bag per fault), else ``gap_s`` after the previous one ends (the
    band judged where no other fault overlaps). The estimates are kept in
    ``out/estimates.npy`` (rows: arrival, publish time, stamp, due time, front share).
    """
    messages = bag_messages(bag)
    loop_s = (messages[-1][0] - messages[0][0]) * 1e-9 + 0.002
    braking = braking_phase(messages)
    env = processes.ros_env()
    log = out / 'estimator.log'
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    injector = Injector(messages, context)
    executor.add_node(injector.node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    recorder = Recorder()
    recorder.start()
    node = processes.start_estimator(env, parameters=['diagnostics_period_s:=0.2', *parameters],
                                     log=log)
    workers = [f.workers for f in faults if f.workers is not None]
    try:
        for w in workers:
            w.start()
        if not (injector.wait_ready() and recorder.wait_ready()
                and all(w.wait_ready() for w in workers)):
            raise RuntimeError(f'pitch_estimator did not come up; see {log}')
        time.sleep(0.5)
        window = (lambda f: share_window(f, loop_s, braking)) if spaced else None
        t0 = injector.run(faults, lead_s=loop_s + 0.5, gap_s=gap_s, window=window)
        time.sleep(0.5)
        alive = node.poll() is None
        records = recorder.stop(t0, injector.wall0_ns)
        if records is None:
            raise RuntimeError('the recorder of the estimates did not report')
        diagnostics = [(t, deserialize_message(raw, DiagnosticArray))
                       for t, raw in records.diagnostics]
        outcomes = judge(records, diagnostics, faults, alive, loop_s, braking)
        due = due_times(records.stamp, records.published, injector.span_ns * 1e-9)
        np.save(out / 'estimates.npy', np.stack([records.arrival, records.published,
                                                 records.stamp, due, records.share]))
    finally:
        for w in workers:
            w.close()
        recorder.close()
        status = processes.stop(node)
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=2.0)
        injector.close()
        rclpy.try_shutdown(context=context)
    return Run(outcomes, log.read_text(encoding='utf-8', errors='replace'), status,
               injector.rejected_replies, records, due, diagnostics)


def bad_parameter_files(out: Path) -> list[tuple[str, str, str, bool]]:
    """
    Start the node on bad parameter files: (case, expected, observed, as expected).

    A misspelt key (``mas_kg``) starts the node on its defaults with a warning naming the
    key; an invalid value (``mass_kg: -5``) stops it with exit status 2 and one line.
    """
    env = processes.ros_env()
    rows = []
    for case, body, expect_exit in (
            ('misspelt key mas_kg', 'mas_kg: 4000.0', None),
            ('mass_kg: -5.0', 'mass_kg: -5.0', 2)):
        path = out / f'bad_{len(rows)}.yaml'
        path.write_text(f'{NODE_NAME}:\n  ros__parameters:\n    {body}\n', encoding='utf-8')
        log = out / f'bad_{len(rows)}.log'
        proc = processes.start_estimator(env, params_file=path, log=log)
        try:
            proc.wait(timeout=8.0)
        except subprocess.TimeoutExpired:
            pass
        running = proc.poll() is None
        status = processes.stop(proc)
        text = log.read_text(encoding='utf-8', errors='replace')
        lines = [line for line in text.splitlines() if 'mas' in line or 'error' in line]
        traceback = 'Traceback' in text
        if expect_exit is None:
            ok = running and 'mas_kg' in text and not traceback
            expected = 'runs; a warning names mas_kg'
            state = 'runs' if running else f'exit {status}'
            observed = f'{state}; ' + (lines[0] if lines else 'no warning')
        else:
            ok = not running and status == expect_exit and not traceback
            expected = f'exit {expect_exit}, one line, no traceback'
            observed = f'exit {status}; ' + (lines[0] if lines else text.strip()[:80])
        rows.append((case, expected, observed.strip(), ok))
    return rows
