"""
The recorder of the estimator's outputs, in a process of its own (``test/faults``, ``bench``).

A recorder in the injector's process lagged the node by 0.6-4 s under the 10x overload: one
single-threaded rclpy executor serving a reliable topic at thousands of messages a second,
beside the injector, in one interpreter. :class:`Recorder` runs in a spawned process (its own
interpreter, rclpy context and node, the same loopback domain) and does nothing but take the
estimates and ``/diagnostics`` arrays: it waits on a wait set of its two subscriptions and,
at each wake, drains every message waiting (raw CDR, no executor, one wait per batch rather
than per message). Per message it notes the arrival on the monotonic clock (shared by every
process of the machine) and the middleware's message info: ``source_timestamp``, the wall
time at which the node's writer published it (so that the node's publish times are known
whatever the recorder's own lag), and the publication sequence number. At the end it
decodes what the judging needs (the stamp of the IMU sample an estimate answers, its front
share) and hands the records back through a pipe.

:func:`recovery_s` is the definition of "the output is live again" after a fault.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from dataclasses import dataclass
from typing import Any, Optional, Sequence

import numpy as np

from tractor_pitch_ros.nodes.outputs import DIAGNOSTICS_TOPIC, OUTPUT_NAMES, OUTPUT_TOPIC

_SHARE = OUTPUT_NAMES.index('bf_share')
DEPTH = 20_000
"""History depth of the recorder's reliable subscription to the estimates (40 s at 500 Hz)."""

LIVE_S = 0.02
"""An estimate later than this after its IMU sample was due (s) is late: the output lags."""
RATE_WINDOW_S = 0.1
"""Window of IMU samples (by due time) over which the output's rate is counted (s)."""
RATE_TOLERANCE = 0.1
"""Relative deviation of a window's count from the IMU rate's that still is that rate."""
HOLD_S = 0.5
"""How long (s) the output must stay live from an instant for it to be live again then."""
SEARCH_S = 1.0
"""How long after the fault's end (s) :func:`recovery_s` looks for that instant."""


@dataclass
class Records:
    """
    What the recorder took, times in s from the run's start (``t0``, ``wall0_ns``).

    Estimates, one entry each, in arrival order: ``arrival`` (monotonic clock, when the
    recorder took it), ``published`` (the node's writer's ``source_timestamp``, wall
    clock), ``stamp`` (its header stamp: the stamp of the IMU sample it answers, wall clock)
    and ``share`` (front share, nan when undefined). ``missed``: estimates the node's writer
    published that never reached the recorder (the gaps in their publication sequence
    numbers).
    ``diagnostics``: (arrival, CDR bytes) of each ``/diagnostics`` array.
    """

    arrival: np.ndarray
    published: np.ndarray
    stamp: np.ndarray
    share: np.ndarray
    missed: int
    diagnostics: list[tuple[float, bytes]]


def _record(conn: Any) -> None:
    """Run the recorder process: subscribe, say ready, take until told to stop, report."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('fault_recorder', context=context)
    try:
        estimates = node.create_subscription(
            JointState, OUTPUT_TOPIC, lambda _: None,
            QoSProfile(depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE), raw=True)
        diagnostics = node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               lambda _: None, 100, raw=True)
        wait_set = _rclpy.WaitSet(2, 0, 0, 0, 0, 0, context.handle)
        taken: tuple[list, list] = ([], [])  # (monotonic ns, message info, CDR bytes)
        while not conn.poll():
            if estimates.get_publisher_count() and diagnostics.get_publisher_count():
                conn.send('ready')
                break
            time.sleep(0.05)
        while not conn.poll():
            wait_set.clear_entities()
            wait_set.add_subscription(estimates.handle)
            wait_set.add_subscription(diagnostics.handle)
            wait_set.wait(100_000_000)
            for sub, into in ((estimates, taken[0]), (diagnostics, taken[1])):
                while True:
                    with sub.handle:
                        item = sub.handle.take_message(sub.msg_type, True)
                    if item is None:
                        break
                    into.append((time.monotonic_ns(), item[1], item[0]))
        t0_ns, wall0_ns = conn.recv()
        rows, sequence = [], []
        for mono, info, raw in taken[0]:
            sequence.append(info['publication_sequence_number'])
            msg = deserialize_message(raw, JointState)
            share = msg.position[_SHARE] if len(msg.position) > _SHARE else math.nan
            rows.append((mono - t0_ns, info['source_timestamp'] - wall0_ns,
                         msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                         - wall0_ns, share))
        table = np.array(rows, dtype=float).reshape(-1, 4)
        table[:, :3] *= 1e-9
        diag = [((mono - t0_ns) * 1e-9, raw) for mono, _, raw in taken[1]]
        # One writer (the node's numeric output): its numbers count up by one, from 1.
        missed = (max(sequence) - min(sequence) + 1 - len(set(sequence))) if sequence else 0
        conn.send(Records(*table.T, missed, diag))
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


class Recorder:
    """The recorder process (module docstring): :meth:`start`, :meth:`wait_ready`, stop."""

    def __init__(self) -> None:
        self._proc: Any = None
        self._conn: Any = None

    def start(self) -> None:
        """Start the recorder process (spawned: a fresh interpreter)."""
        ctx = multiprocessing.get_context('spawn')
        self._conn, theirs = ctx.Pipe()
        self._proc = ctx.Process(target=_record, args=(theirs,), daemon=True)
        self._proc.start()

    def wait_ready(self, timeout_s: float = 60.0) -> bool:
        """Wait until the recorder has matched the node's output and diagnostics."""
        return self._conn.poll(timeout_s) and self._conn.recv() == 'ready'

    def stop(self, t0: float, wall0_ns: int, timeout_s: float = 60.0) -> Optional[Records]:
        """
        Stop taking; return the records, times from ``t0`` (monotonic s) and ``wall0_ns``.

        None if the process does not answer within ``timeout_s``; the process is ended
        either way (killed if need be).
        """
        records = None
        try:
            self._conn.send((round(t0 * 1e9), wall0_ns))  # the stop and the clocks' origins
            if self._conn.poll(timeout_s):
                records = self._conn.recv()
        except (OSError, EOFError):  # the process died: ended below
            pass
        self.close()
        return records

    def close(self) -> None:
        """End the process (killed if it does not end of itself within 5 s); idempotent."""
        if self._proc is None:
            return
        self._proc.join(timeout=5.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join()
        self._proc = None


def recovery_s(due: Sequence[float], arrival: Sequence[float], end: float, period_s: float,
               live_s: float = LIVE_S, hold_s: float = HOLD_S,
               search_s: float = SEARCH_S) -> float:
    """
    Return how long after ``end`` (s) the output was live again; inf if not within ``search_s``.

    ``due`` and ``arrival`` pair up per estimate (any order, s on one clock): the time the
    IMU sample it answers was due, and the time it arrived (or was published). The output is
    live from an instant t when, for ``hold_s`` from t, (a) every estimate that arrives then
    arrives within ``live_s`` of its IMU sample's due time (no backlog, no stall), and
    (b) every window of :data:`RATE_WINDOW_S` of IMU samples due then (a window from t, and
    one from each due time up to ``t + hold_s - RATE_WINDOW_S``) has its estimates, at the
    IMU rate (``RATE_WINDOW_S / period_s``) within :data:`RATE_TOLERANCE` (no sample left
    unanswered, lost or thinned). The result is the earliest such t, ``end`` or an arrival
    after it, less ``end``; the record must reach ``t + hold_s``.
    """
    due_arr, times = np.asarray(due, dtype=float), np.asarray(arrival, dtype=float)
    if times.size == 0:
        return math.inf
    late = np.sort(times[times - due_arr > live_s])
    due_sorted = np.sort(due_arr)
    expected = RATE_WINDOW_S / period_s
    allowed = RATE_TOLERANCE * expected

    def count(starts: np.ndarray) -> np.ndarray:
        return (np.searchsorted(due_sorted, starts + RATE_WINDOW_S, side='left')
                - np.searchsorted(due_sorted, starts, side='left'))

    off_rate = due_sorted[np.abs(count(due_sorted) - expected) > allowed]
    last = times.max()
    for t in np.concatenate([[end], np.sort(times[(times > end) & (times <= end + search_s)])]):
        if t + hold_s > last:
            break
        hold_end = t + hold_s
        if np.searchsorted(late, hold_end, side='right') > np.searchsorted(late, t, 'left'):
            continue  # a late arrival in [t, t + hold_s]
        window_end = hold_end - RATE_WINDOW_S
        if (np.searchsorted(off_rate, window_end, side='right')
                > np.searchsorted(off_rate, t, side='left')):
            continue  # a window off the rate
        if abs(count(np.array([t]))[0] - expected) <= allowed:
            return float(t - end)
    return math.inf
