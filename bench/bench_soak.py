"""
Benchmark: soak of pitch_estimator under a looping replay (time jumps back every loop).

``bag_replay --loop`` plays a simulated 4x4 -0.5 g braking run again and again into the node
(separate processes, loopback DDS, node pinned to one core); this process records the output
and samples the node's resident memory (``VmRSS``) every few seconds. Printed:

- RSS growth after the first minute (target < 5 %; for a short ``--minutes`` run the
  baseline is taken at a sixth of the run);
- per loop, whether its estimates equal ``tractor-pitch analyze``'s on the same bag (the
  filter restarts cleanly at every jump back, so every loop must give the first one's
  result: nothing drifts, nothing leaks from one loop into the next), and the steady-phase
  errors against the simulator's truth with the estimator's bands (front share 0.03, alpha
  0.15 or 15 %, h_sf for 100 % 20 mm, pitch 0.05 deg; production sensor set; the 95th
  percentile of the phase's errors, the criterion of ``bench/report_accuracy.py``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from tractor_pitch_ros.bag.reader import open_bag
from tractor_pitch_ros.cli.analyze import bag_samples
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.estimator import PitchEstimator
from tractor_pitch_ros.demo import BANDS, compare, read_csv, simulate, steady_phase
from tractor_pitch_ros.nodes import processes
from tractor_pitch_ros.nodes.outputs import OUTPUT_NAMES, csv_name, wire_name

COLUMNS = tuple(dict.fromkeys(b.column for b in BANDS))
_INDEX = [OUTPUT_NAMES.index(wire_name(c)) for c in COLUMNS]
_SCALE = [csv_name(wire_name(c))[1] for c in COLUMNS]
"""Radians on the wire to the CSV's degrees."""


def _keep(msg) -> tuple[float, ...]:
    """Only the stamp and the compared quantities: a 10-minute run stays small."""
    return (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
            *(msg.position[i] * k for i, k in zip(_INDEX, _SCALE)))


def rss_kib(pid: int) -> int:
    """Resident set size of a process, KiB."""
    with open(f'/proc/{pid}/status', encoding='ascii') as handle:
        for line in handle:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    return 0


def split_loops(rows: np.ndarray) -> list[np.ndarray]:
    """Cut the recorded rows where the stamp jumps back (a new loop of the bag)."""
    cuts = np.flatnonzero(np.diff(rows[:, 0]) < 0.0) + 1
    return np.split(rows, cuts)


def analyze_rows(bag: Path) -> dict[float, np.ndarray]:
    """``analyze``'s estimates of the bag (the compared columns) by stamp, s."""
    estimator = PitchEstimator(load_params())
    rows = {}
    for sample in bag_samples(bag):
        estimate = estimator.process(sample)
        if estimate is not None:
            rows[round(estimate.stamp_s, 6)] = np.array([getattr(estimate, c) for c in COLUMNS])
    return rows


def deviation_from(reference: dict[float, np.ndarray], loop: np.ndarray) -> tuple[float, int]:
    """Largest relative difference of a loop's estimates from the reference, and misses."""
    worst, missing = 0.0, 0
    for row in loop:
        ref = reference.get(round(float(row[0]), 6))
        if ref is None:
            missing += 1
            continue
        diff = np.abs(row[1:] - ref) / np.maximum(np.abs(ref), 1e-9)
        both_nan = np.isnan(row[1:]) & np.isnan(ref)
        diff[both_nan] = 0.0
        worst = max(worst, float(np.nanmax(np.where(np.isnan(diff), np.inf, diff))))
    return worst, missing


def run(minutes: float, out: Path, cpu: int) -> int:
    bag = simulate(out / 'sim')
    with open_bag(bag) as reader:
        imu_count = next(t.count for name, t in reader.topics.items()
                         if name.lstrip('/') == 'imu')
    truth = read_csv(out / 'sim' / 'truth.csv')
    reference = analyze_rows(bag)
    start_s, end_s = steady_phase(truth)
    env = processes.ros_env()
    recorder = processes.Recorder('bench_soak_recorder', keep=_keep)
    node = processes.start_estimator(env, cpu=cpu, log=out / 'estimator.log')
    samples: list[tuple[float, int]] = []
    duration_s = minutes * 60.0
    try:
        if not recorder.wait_for_estimator():
            print('pitch_estimator did not start; see', out / 'estimator.log')
            return 1
        replay = processes.start_replay(env, bag, ['--loop', '--delay', '2.0'],
                                        log=out / 'replay.log')
        t0 = time.monotonic()
        while time.monotonic() - t0 < duration_s:
            if node.poll() is not None or replay.poll() is not None:
                print('a process ended early; see', out)
                return 1
            samples.append((time.monotonic() - t0, rss_kib(node.pid)))
            time.sleep(5.0)
        samples.append((time.monotonic() - t0, rss_kib(node.pid)))
        processes.stop(replay)
        recorder.wait_idle(1.0)
    finally:
        processes.stop(node)
        recorder.close()

    baseline_at = min(60.0, duration_s / 6.0)
    baseline = next(kib for t, kib in samples if t >= baseline_at)
    final = samples[-1][1]
    growth = 100.0 * (final - baseline) / baseline
    rows = np.array([item for _, item in recorder.estimates])
    loops = split_loops(rows)
    complete = [lp for lp in loops[:-1] if lp[-1, 0] >= end_s and lp[0, 0] <= start_s]
    print(f'pitch_estimator soak: {minutes:g} min of looping replay, {len(rows)} estimates, '
          f'{len(complete)} complete loops, node pinned to CPU {cpu}')
    print(f'  RSS: {samples[0][1] / 1024:.1f} MiB at start, {baseline / 1024:.1f} MiB at '
          f'{baseline_at:.0f} s, {final / 1024:.1f} MiB at the end: growth {growth:+.2f} % '
          f'after the first {"minute" if baseline_at == 60.0 else f"{baseline_at:.0f} s"} '
          f'(target < 5 %)')
    per_loop = [len(lp) for lp in complete]
    if per_loop:
        print(f'  estimates per complete loop: min {min(per_loop)}, max {max(per_loop)} of '
              f'{imu_count} IMU messages in the bag (best-effort inputs, as from live sensors)')
    deviations = [deviation_from(reference, loop) for loop in complete]
    same = sum(1 for worst_rel, missing in deviations if worst_rel <= 1e-6 and not missing)
    if deviations:
        print(f'  loops equal to analyze on the same bag (relative 1e-6, every stamp): '
              f'{same} of {len(complete)}; largest difference '
              f'{max(d for d, _ in deviations):.2g}, stamps missing in the worst loop '
              f'{max(m for _, m in deviations)}')
    within = {b.column: 0 for b in BANDS if b.band is not None}
    worst = {b.column: 0.0 for b in BANDS if b.band is not None}
    for loop in complete:
        columns = {'time_s': loop[:, 0]}
        columns.update({c: loop[:, 1 + i] for i, c in enumerate(COLUMNS)})
        for spec, row in zip(BANDS, compare(columns, truth)):
            if spec.band is not None:
                within[spec.column] += int(row['within'])
                worst[spec.column] = max(worst[spec.column], row['p95_error'])
    print(f'  loops whose steady-phase errors lie within the band (95th percentile, '
          f'{start_s:.2f}-{end_s:.2f} s):')
    for spec in BANDS:
        if spec.band is not None:
            print(f'    {spec.label:<28} {within[spec.column]:3d} of {len(complete)}, '
                  f'worst loop {worst[spec.column] * spec.scale:.3g} {spec.unit}')
    print(f'  memory target met: {"yes" if growth < 5.0 else "no"}; every loop equal to '
          f'analyze: {"yes" if complete and same == len(complete) else "no"}; bands met on '
          f'every loop: '
          f'{"yes" if complete and all(v == len(complete) for v in within.values()) else "no"}')
    return 0  # a benchmark reports; it does not fail the run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--minutes', type=float, default=10.0, help='soak duration, min')
    parser.add_argument('--cpu', type=int, default=None,
                        help='core for the node (default: the last one available)')
    parser.add_argument('--out', type=Path, default=None, help='keep files here')
    args = parser.parse_args(argv)
    cpu = args.cpu if args.cpu is not None else max(os.sched_getaffinity(0))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        return run(args.minutes, args.out, cpu)
    with tempfile.TemporaryDirectory() as tmp:
        return run(args.minutes, Path(tmp), cpu)


if __name__ == '__main__':
    sys.exit(main())
