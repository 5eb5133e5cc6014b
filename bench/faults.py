"""
Fault-injection script: the long cases against a real ``pitch_estimator`` process.

Simulates the paper's 4x4 -0.5 g braking run into a bag, starts the node (loopback DDS, its
own domain), publishes the bag's inputs at their recorded rates, looped, with every scripted
fault of :func:`~tractor_pitch_ros.nodes.fault_injection.standard_faults` (``long``: also
stamps 100 s ahead and 10 s back for 3 s, a 10x overload for 3 s), and prints the fault
table (scenario, expected, observed, the longest callback the node reported in the fault's
windows), then the bad parameter files. ``long`` also runs a real 10x overload of every input
for 3 s with distinct stamps, from publisher processes of its own
(:mod:`~tractor_pitch_ros.nodes.overload`), and prints its figures: the rates injected and
taken per input, the node's output rate and longest gap during it (by its publish times and
at the recorder, a process of its own: :mod:`~tractor_pitch_ros.nodes.recorder`), the
delays from an IMU sample's due time to its estimate's publishing and arrival, before and
during it, the time from its end until the output is live again
(:func:`~tractor_pitch_ros.nodes.recorder.recovery_s`, at the recorder and by the node's
publish times) and the front share back in its band (``--overload``: that scenario
alone)::

    python bench/faults.py [--short | --overload] [--qos-depth N] [--realtime-priority P]
                           [--out DIR]
"""

from __future__ import annotations

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - as the node runs; before numpy
import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from tractor_pitch_ros.demo import simulate
from tractor_pitch_ros.nodes import fault_injection
from tractor_pitch_ros.nodes.overload import Overload
from tractor_pitch_ros.nodes.recorder import (
    HOLD_S, LIVE_S, RATE_TOLERANCE, RATE_WINDOW_S, SEARCH_S, recovery_s)

IMU_HZ = 500.0
BAND = 0.05  # of the front share, as the fault table's


def _steady_from(times: np.ndarray, ok: np.ndarray, after: float, hold_s: float = 0.5) -> float:
    """First time >= ``after`` from which ``ok`` holds for ``hold_s`` (nan if never)."""
    for t in times[(times >= after) & ok]:
        inside = (times >= t) & (times <= t + hold_s)
        if ok[inside].all():
            return float(t)
    return float('nan')


def _ms(values: np.ndarray) -> str:
    """Median, 99th percentile and largest of ``values`` (s), in ms."""
    if not values.size:
        return 'none'
    p50, p99 = np.percentile(values, [50, 99]) * 1e3
    return f'{p50:.1f} / {p99:.1f} / {values.max() * 1e3:.0f} ms'


def _recovery(due: np.ndarray, times: np.ndarray, end: float) -> str:
    found = recovery_s(due, times, end, 1.0 / IMU_HZ)
    return f'{found:.3f} s' if np.isfinite(found) else f'not within {SEARCH_S:.0f} s'


def overload_figures(run: fault_injection.Run, fault: fault_injection.Fault,
                     overload: Overload, loop_s: float) -> list[str]:
    """Return the overload's figures (module docstring), one line each."""
    start, end = fault.start_s, fault.start_s + fault.duration_s
    rec, due = run.records, run.due
    times, published, share = rec.arrival, rec.published, rec.share
    during = (times >= start) & (times < end)
    injected = overload.injected_hz(fault.duration_s)
    lines = ['injected (messages/s over the window): ' + ', '.join(
        f'{role} {hz:.0f}' for role, hz in sorted(injected.items()))
        + f'; last message {max(r["lag_s"] for r in overload.reports) * 1e3:.0f} ms late']
    # What the node took: its inputs' received counters over the diagnostics windows that end
    # inside the overload (the node's timer fires late under it: windows up to 2 s).
    taken: dict[str, list[int]] = {}  # role: received counter of each report
    stamps: list[float] = []  # node clock s of each report, arrivals in (start - 0.25, end]
    rejected: dict[str, dict[str, int]] = {}
    before: dict[str, dict[str, int]] = {}
    arrivals = [t for t, _ in run.diagnostics if start < t <= end]
    for t, array in run.diagnostics:
        inside = start - 0.25 < t <= end
        if inside:
            stamps.append(array.header.stamp.sec + array.header.stamp.nanosec * 1e-9)
        for status in array.status:
            values = {kv.key: kv.value for kv in status.values}
            role = status.name.rsplit(' ', 1)[-1]
            if ': input ' not in status.name or role not in injected:
                continue
            if inside:
                taken.setdefault(role, []).append(int(values['received']))
            counts = {k[9:]: int(v) for k, v in values.items() if k.startswith('rejected.')}
            counts['lost'] = int(values['lost_estimated'])
            if t < start:
                before[role] = counts
            elif t <= end + 1.0:
                rejected[role] = {k: v - before.get(role, {}).get(k, 0)
                                  for k, v in counts.items()}
    span = stamps[-1] - stamps[0] if len(stamps) > 1 else math.nan
    lines.append(f'taken by the node (its received counters over {span:.2f} s of its '
                 f'diagnostics windows; reports during it: {len(arrivals)}, longest interval '
                 f'{np.diff([start, *arrivals, end]).max():.2f} s for 0.2 s): ' + ', '.join(
                     f'{role} {(c[-1] - c[0]) / span:.0f}' for role, c in sorted(taken.items())))
    lines.append('lost (estimated by the node) and rejected, from its start to 1 s after: '
                 + '; '.join(f'{role} ' + ', '.join(f'{k} {v}' for k, v in sorted(c.items())
                                                    if v)
                             for role, c in sorted(rejected.items()) if any(c.values())))
    by_stamp = ((published >= start) & (published < end)).sum() / fault.duration_s
    lines.append(f'published by the node during it: {by_stamp:.0f} estimates/s by their '
                 f'publish times, received {during.sum() / fault.duration_s:.0f} /s (IMU rate '
                 f'{IMU_HZ:.0f} Hz, {IMU_HZ * overload.factor:.0f} Hz injected); estimates '
                 f'published and never received by the recorder over the run: {rec.missed}')
    near = (published >= start) & (published < end + 0.5)
    gaps = np.diff(np.concatenate([[start], np.sort(published[near])]))
    near_rx = (times >= start) & (times < end + 0.5)
    gaps_rx = np.diff(np.concatenate([[start], times[near_rx]]))
    lines.append(f'longest output gap (start to 0.5 s after): {gaps.max():.3f} s published, '
                 f'{gaps_rx.max():.3f} s received')
    quiet = (due > start - loop_s) & (due < start - 0.1)  # the loop before the overload
    lines.append(f'before it (median / p99 / max): node due -> publish '
                 f'{_ms(published[quiet] - due[quiet])}; publish -> recorder '
                 f'{_ms(times[quiet] - published[quiet])}; due -> recorder '
                 f'{_ms(times[quiet] - due[quiet])}; the definition below applied from '
                 f'{start - 1.5:.1f} s: live after {_recovery(due, times, start - 1.5)}')
    lines.append(f'during it (median / p99 / max): node due -> publish '
                 f'{_ms(published[during] - due[during])}; publish -> recorder '
                 f'{_ms(times[during] - published[during])}')
    # Front share back in its band: within 0.05 of the first loop's at the same bag phase.
    first = times < loop_s
    reference = np.interp(times % loop_s, times[first], share[first])
    in_band = ~(np.abs(share - reference) > BAND)  # nan (share undefined) counts as in band
    band_back = _steady_from(times, in_band, end) - end
    lines.append(f'recovery after its end (target <= 0.2 s; live: every estimate within '
                 f'{LIVE_S * 1e3:.0f} ms of its IMU sample\'s due time and every '
                 f'{RATE_WINDOW_S:.1f} s of IMU samples answered at its rate '
                 f'+-{RATE_TOLERANCE:.0%}, '
                 f'for {HOLD_S:.1f} s): at the recorder {_recovery(due, times, end)}, '
                 f'by the node\'s publish times {_recovery(due, published, end)}; '
                 f'front share in its band ({BAND}) after {band_back:.3f} s')
    lines.append(f'longest callback {fault.name}: ' + next(
        f'{o.longest_callback_ms:.2f} ms wall ({o.longest_callback_cpu_ms:.2f} ms CPU)'
        for o in run.outcomes if o.fault is fault))
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--short', action='store_true', help='the fast cases only')
    parser.add_argument('--overload', action='store_true', help='the 10x overload only')
    parser.add_argument('--qos-depth', type=int, default=None,
                        help="the node's qos_depth (default: the shipped 100)")
    parser.add_argument('--realtime-priority', type=int, default=None,
                        help="the node's realtime_priority (SCHED_FIFO; default: the shipped 0)")
    parser.add_argument('--out', type=Path, default=None, help='keep files here')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        bag = simulate(out / 'sim')
        messages = fault_injection.bag_messages(bag)
        loop_s = (messages[-1][0] - messages[0][0]) * 1e-9 + 0.002
        overload = Overload(messages)
        faults = [] if args.overload else fault_injection.standard_faults(long=not args.short)
        if not args.short:
            faults.append(overload.fault(3.0))
        extra = tuple(f'{name}:={value}' for name, value in (
            ('qos_depth', args.qos_depth), ('realtime_priority', args.realtime_priority))
            if value is not None)
        run = fault_injection.run_faults(bag, out, faults, gap_s=0.5, spaced=True,
                                         parameters=extra)
        print(f'load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores')
        print(fault_injection.table(run.outcomes))
        print(f'node exit status {run.exit_status}; traceback in its log: '
              f'{"yes" if "Traceback" in run.log else "no"}')
        if not args.short:
            print(f'{faults[-1].name}:')
            for line in overload_figures(run, faults[-1], overload, loop_s):
                print(f'  {line}')
        if args.overload:
            return 0
        print('replies to the invalid parameter changes:')
        for reply in run.replies:
            print(f'  {reply}')
        print('bad parameter files:')
        for case, expected, observed, ok in fault_injection.bad_parameter_files(out):
            print(f'  {case}: expected {expected}; observed {observed}; '
                  f'{"yes" if ok else "NO"}')
    return 0  # a benchmark reports; it does not fail the run


if __name__ == '__main__':
    sys.exit(main())
