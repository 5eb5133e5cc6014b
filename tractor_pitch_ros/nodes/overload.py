"""
A real 10x overload of every input, from several publisher processes (``bench/faults.py``).

One Python process re-sending each message ten times reaches about 2.5x of the standard
rates and sends copies (same stamps). :class:`Overload` starts one publisher process per
group of inputs (each its own rclpy context and node, same loopback domain: the IMU alone,
since its stamps must arrive in order) before the fault run, and sends them the schedule as
the run begins (:meth:`Overload.go`). When the overload's window opens the in-process
injector falls silent and each process, which has slept until then, publishes its inputs'
messages of the window at ``factor`` times their density: each message re-sent ``factor``
times, its stamp shifted by ``k * period / factor`` (k = 0 .. factor - 1), so every message
has a new distinct stamp, paced on the shared monotonic clock. The CDR bytes are the bag's,
re-stamped in place (no serialisation). Each process reports how many messages it published
per input and how late its last one was.
"""

from __future__ import annotations

import multiprocessing
import time
from typing import Any, Iterator, Optional

from tractor_pitch_ros.bag.contract import INPUT_TOPICS
from tractor_pitch_ros.nodes import fault_injection as fi

GROUPS = (('imu',), ('wheel_torque', 'brake_torque'),
          ('wheel_slip', 'ground_speed', 'front_suspension_force'))
"""Inputs per publisher process (the IMU, 5 kHz at 10x, alone)."""


def _schedule(messages: list[tuple[int, str, bytes]], roles: tuple[str, ...],
              plan: dict[str, Any]) -> Iterator[tuple[float, str, bytes]]:
    """
    Yield (due monotonic s, role, CDR bytes) of ``roles`` in the window of ``plan``, densified.

    The stamps follow :meth:`~fault_injection.Injector.run`'s mapping (loop L of the bag is
    published L spans later and stamped L spans earlier than the first).
    """
    first, span, factor = messages[0][0], plan['span_ns'], plan['factor']
    periods = {}
    for role in roles:
        stamps = [s for s, r, _ in messages if r == role]
        if len(stamps) > 1:
            periods[role] = (stamps[-1] - stamps[0]) // (len(stamps) - 1)
    mine = [(s - first, r, raw) for s, r, raw in messages if r in periods]
    start_ns, end_ns = int(plan['start_s'] * fi.NS), int(plan['end_s'] * fi.NS)
    loop = start_ns // span
    while True:
        for offset, role, raw in mine:
            rel = offset + loop * span
            if rel < start_ns:
                continue
            if rel >= end_ns:
                return
            stamp = plan['wall0_ns'] + offset - loop * span
            step = periods[role] // factor
            for k in range(factor):
                yield (plan['t0'] + (rel + k * step) * 1e-9, role,
                       fi.restamped(raw, stamp + k * step))
        loop += 1


def _publisher(roles: tuple[str, ...], messages: list[tuple[int, str, bytes]],
               conn: Any) -> None:
    """Run one publisher process: ready, wait for the plan, publish, report the counts."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from tractor_pitch_ros.nodes.estimator_node import message_class
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(f'overload_{roles[0]}', context=context)
    try:
        qos = QoSProfile(depth=2000, reliability=ReliabilityPolicy.BEST_EFFORT)
        pubs = {role: node.create_publisher(message_class(INPUT_TOPICS[role].msgtype),
                                            INPUT_TOPICS[role].name, qos) for role in roles}
        deadline = time.monotonic() + 30.0
        while (time.monotonic() < deadline
               and not all(p.get_subscription_count() > 0 for p in pubs.values())):
            time.sleep(0.05)
        conn.send('ready')
        plan = conn.recv()
        if plan is None:
            return
        counts = dict.fromkeys(roles, 0)
        last_s = None
        for due, role, raw in _schedule(messages, roles, plan):
            wait = due - time.monotonic()
            if wait > 0.001:  # ahead by more than a millisecond: sleep; else publish now
                time.sleep(wait)
            pubs[role].publish(raw)
            counts[role] += 1
            last_s = time.monotonic()
        conn.send({'counts': counts, 'lag_s': (last_s or 0.0) - plan['t0'] - plan['end_s']})
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


class Overload:
    """The publisher processes of a ``factor``-times overload of every input."""

    def __init__(self, messages: list[tuple[int, str, bytes]], factor: int = 10) -> None:
        self.messages = [m for m in messages if any(m[1] in g for g in GROUPS)]
        self.factor = factor
        self.reports: list[dict[str, Any]] = []
        self._procs: list[Any] = []
        self._conns: list[Any] = []
        self._fault: Optional[fi.Fault] = None
        self._sent = False

    def fault(self, duration_s: float) -> fi.Fault:
        """Return the scripted fault: the injector silent, the processes publishing."""
        self._fault = fi.Fault(
            f'{self.factor}x overload, distinct stamps, {duration_s:.0f} s', duration_s,
            'filter', fi.OK, '', lambda _inj, _role, _raw: [], settle_s=1.0, workers=self)
        return self._fault

    def start(self) -> None:
        """Start the publisher processes (spawned: a fresh interpreter each)."""
        ctx = multiprocessing.get_context('spawn')
        for roles in GROUPS:
            ours, theirs = ctx.Pipe()
            proc = ctx.Process(target=_publisher, args=(roles, self.messages, theirs),
                               daemon=True)
            proc.start()
            self._procs.append(proc)
            self._conns.append(ours)

    def wait_ready(self, timeout_s: float = 60.0) -> bool:
        """Wait until every process has matched the node's subscriptions."""
        deadline = time.monotonic() + timeout_s
        return all(c.poll(max(deadline - time.monotonic(), 0.0)) and c.recv() == 'ready'
                   for c in self._conns)

    def go(self, injector: fi.Injector) -> None:
        """Send the processes the window and the run's clocks (as the run begins)."""
        fault = self._fault
        plan = {'t0': injector.t0, 'wall0_ns': injector.wall0_ns, 'span_ns': injector.span_ns,
                'start_s': fault.start_s, 'end_s': fault.start_s + fault.duration_s,
                'factor': self.factor}
        for conn in self._conns:
            conn.send(plan)
        self._sent = True

    def close(self) -> None:
        """Collect the reports; stop every process (killed if it does not end)."""
        for conn in self._conns:
            try:
                if not self._sent:
                    conn.send(None)  # never went: the processes end without publishing
                elif conn.poll(10.0):
                    self.reports.append(conn.recv())
            except (OSError, EOFError):  # a process that died: killed below
                pass
        for proc in self._procs:
            proc.join(timeout=5.0)
            if proc.is_alive():
                proc.kill()
                proc.join()
        self._procs, self._conns = [], []

    def injected_hz(self, duration_s: float) -> dict[str, float]:
        """Return the rate each input was published at over a window of ``duration_s``."""
        return {role: count / duration_s for report in self.reports
                for role, count in report['counts'].items() if count}
