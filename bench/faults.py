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
received per input, the node's output rate and longest gap during it, the time from its end
until the output is back at the IMU rate and the front share back in its band
(``--overload``: that scenario alone)::

    python bench/faults.py [--short | --overload] [--qos-depth N] [--out DIR]
"""

from __future__ import annotations

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - as the node runs; before numpy
import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from tractor_pitch_ros.demo import simulate
from tractor_pitch_ros.nodes import fault_injection
from tractor_pitch_ros.nodes.overload import Overload

IMU_HZ = 500.0
BAND = 0.05  # of the front share, as the fault table's
LIVE_S = 0.02  # an estimate received later than this after its IMU sample was due lags


def _steady_from(times: np.ndarray, ok: np.ndarray, after: float, hold_s: float = 0.5) -> float:
    """First time >= ``after`` from which ``ok`` holds for ``hold_s`` (nan if never)."""
    for t in times[(times >= after) & ok]:
        inside = (times >= t) & (times <= t + hold_s)
        if ok[inside].all():
            return float(t)
    return float('nan')


def overload_figures(run: fault_injection.Run, fault: fault_injection.Fault,
                     overload: Overload, loop_s: float) -> list[str]:
    """Return the overload's figures (module docstring), one line each."""
    start, end = fault.start_s, fault.start_s + fault.duration_s
    times, share = run.estimates[:, 0], run.estimates[:, 1]
    during = (times >= start) & (times < end)
    near = during | ((times >= end) & (times < end + 0.5))
    gaps = np.diff(np.concatenate([[start], times[near]]))
    injected = overload.injected_hz(fault.duration_s)
    lines = ['injected (messages/s over the window): ' + ', '.join(
        f'{role} {hz:.0f}' for role, hz in sorted(injected.items()))
        + f'; last message {max(r["lag_s"] for r in overload.reports) * 1e3:.0f} ms late']
    received: dict[str, list[float]] = {}
    rejected: dict[str, dict[str, int]] = {}
    published: list[tuple[float, int]] = []  # (node clock s, estimates published so far)
    before: dict[str, dict[str, int]] = {}
    for t, array in run.diagnostics:
        stamp_s = array.header.stamp.sec + array.header.stamp.nanosec * 1e-9
        for status in array.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name.endswith(': filter') and start <= t <= end:
                published.append((stamp_s, int(values['estimates_published'])))
            if ': input ' not in status.name:
                continue
            role = status.name.rsplit(' ', 1)[-1]
            if role not in injected:
                continue
            if start + 0.4 <= t <= end:  # a diagnostics window (0.2 s) inside the overload
                received.setdefault(role, []).append(float(values['rate_hz']))
            counts = {k[9:]: int(v) for k, v in values.items() if k.startswith('rejected.')}
            counts['lost'] = int(values['lost_estimated'])
            if t < start:
                before[role] = counts
            elif t <= end + 1.0:
                rejected[role] = {k: v - before.get(role, {}).get(k, 0)
                                  for k, v in counts.items()}
    lines.append('received at the node (rate_hz, median of its windows): ' + ', '.join(
        f'{role} {np.median(hz):.0f}' for role, hz in sorted(received.items())))
    lines.append('lost (estimated by the node) and rejected, from its start to 1 s after: '
                 + '; '.join(f'{role} ' + ', '.join(f'{k} {v}' for k, v in sorted(c.items())
                                                    if v)
                             for role, c in sorted(rejected.items()) if any(c.values())))
    (t_a, n_a), (t_b, n_b) = (published[0], published[-1]) if published else ((0, 0), (1, 0))
    lines.append(f'published by the node (estimates_published over its diagnostics\' stamps): '
                 f'{(n_b - n_a) / max(t_b - t_a, 1e-9):.0f} /s')
    lines.append(f'received during it: {during.sum() / fault.duration_s:.0f} estimates/s '
                 f'(IMU rate {IMU_HZ:.0f} Hz standard, {IMU_HZ * overload.factor:.0f} Hz '
                 f'injected); longest gap {gaps.max():.3f} s (to 0.5 s after)')
    # Output back at the IMU rate: every 0.1 s from then on holds 500 +- 10 % estimates.
    counts = np.array([((times >= t) & (times < t + 0.1)).sum() for t in times])
    at_rate = np.abs(counts - 0.1 * IMU_HZ) <= 0.1 * 0.1 * IMU_HZ
    rate_back = _steady_from(times, at_rate, end) - end
    # Output live again: each estimate received within 20 ms of its input's stamp being due
    # (Injector.run publishes bag time t of loop L at t + L span, stamped t - L span).
    stamps = run.estimates[:, 2]
    loops = np.round((times - stamps) / (2.0 * loop_s))
    delay = times - stamps - 2.0 * loops * loop_s
    live_back = _steady_from(times, delay < LIVE_S, end) - end
    lines.append(f'output delay (receipt - due time of its IMU sample): median before '
                 f'{np.median(delay[times < start]) * 1e3:.1f} ms, longest during it '
                 f'{delay[during].max():.3f} s')
    # Front share back in its band: within 0.05 of the first loop's at the same bag phase.
    first = times < loop_s
    reference = np.interp(times % loop_s, times[first], share[first])
    in_band = ~(np.abs(share - reference) > BAND)  # nan (share undefined) counts as in band
    band_back = _steady_from(times, in_band, end) - end
    lines.append(f'recovery after its end (target <= 0.2 s): output live ({LIVE_S * 1e3:.0f} ms) '
                 f'after {live_back:.3f} s, at the IMU rate after {rate_back:.3f} s, '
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
                        help="the node's qos_depth (default: the shipped 1000)")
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
        extra = () if args.qos_depth is None else (f'qos_depth:={args.qos_depth}',)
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
