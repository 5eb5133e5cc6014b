"""
``tractor-pitch analyze`` wall time against rosbags reading the same recording (issue 11).

Target: analyze at most 3x the time rosbags needs to read and deserialize every message of
the same bag, both measured in this run, interleaved (the machine is shared; each figure
is the median of ``--repeats``). The recording is the paper's -0.5 g braking run repeated
and re-stamped to ``--seconds`` of Unix time (``long_bag.py``), standard sensors.

Printed, per figure, wall time and the ratio to the rosbags floor:

- rosbags floor: ``Reader.messages()`` and ``deserialize_cdr`` of every message (in this
  process, imports done: the floor is as low as it gets);
- analyze, as a user runs it: the console script in a subprocess (interpreter start and
  imports included), ``--jobs 2`` (the default here: a reader process beside the filter)
  and ``--jobs 1``; its CPU time (both processes) beside;
- where the time goes, in this process: reading + decoding alone (``bag_samples``), and the
  estimator alone over the decoded samples (``process``, construction included).

``python bench/bench_analyze.py [--seconds 666] [--repeats 3]``
"""

from __future__ import annotations

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - as the CLI runs; before numpy
import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from long_bag import long_bag
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from tractor_pitch_ros.cli.analyze import bag_samples
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.estimator import PitchEstimator

TARGET = 3.0


def rosbags_floor(bag: Path) -> None:
    """Read and deserialize every message with rosbags alone."""
    store = get_typestore(Stores.ROS2_JAZZY)
    deserialize = store.deserialize_cdr
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            deserialize(raw, conn.msgtype)


def cli_command() -> list[str]:
    """Return the console script, or ``python -m`` where it is not installed beside python."""
    script = Path(sys.executable).with_name('tractor-pitch')
    return [str(script)] if script.exists() else [sys.executable, '-m',
                                                  'tractor_pitch_ros.cli']


def run_cli(bag: Path, out: Path, jobs: int) -> tuple[float, float]:
    """Wall and CPU time (the process and its reader) of the console script."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(cli_command() + ['analyze', str(bag), '--out', str(out), '--no-progress',
                                    '--jobs', str(jobs)],
                   check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return wall, cpu


def timed(run: Callable[[], Any]) -> tuple[float, float]:
    """Wall and CPU time of ``run()`` in this process."""
    start, start_cpu = time.perf_counter(), time.process_time()
    run()
    return time.perf_counter() - start, time.process_time() - start_cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=67.0, help='recording length, s')
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args()
    params = load_params()
    load_start = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        bag, out = Path(tmp) / 'bag', Path(tmp) / 'est.csv'
        count = long_bag(bag, args.seconds)
        figures: dict[str, list[tuple[float, float]]] = {
            k: [] for k in ('floor', 'jobs2', 'jobs1', 'read', 'filter')}
        samples: list[Any] = []

        def estimate() -> None:
            process = PitchEstimator(params).process
            for sample in samples:
                process(sample)
        for _ in range(args.repeats):
            figures['floor'].append(timed(lambda: rosbags_floor(bag)))
            for jobs in (2, 1):
                figures[f'jobs{jobs}'].append(run_cli(bag, out, jobs))
            samples.clear()
            figures['read'].append(timed(lambda: samples.extend(bag_samples(bag))))
            figures['filter'].append(timed(estimate))
    load_end = os.getloadavg()
    wall = {k: statistics.median(w for w, _ in v) for k, v in figures.items()}
    cpu = {k: statistics.median(c for _, c in v) for k, v in figures.items()}
    print(f'analyze speed: {args.seconds:.0f} s recording, {count} messages, median of '
          f'{args.repeats}; load average {load_start[0]:.1f} -> {load_end[0]:.1f} on '
          f'{os.cpu_count()} cores. Wall time, its ratio to the floor; CPU time (all '
          f'processes), its ratio to the floor\'s CPU time')

    def line(label: str, key: str, note: str = '') -> None:
        print(f'  {label:<30s} {wall[key]:7.2f} s {wall[key] / wall["floor"]:6.2f}x   CPU '
              f'{cpu[key]:7.2f} s {cpu[key] / cpu["floor"]:6.2f}x{note}')
    line('rosbags read + deserialize', 'floor', '  (the floor)')
    for jobs in (2, 1):
        ratio = wall[f'jobs{jobs}'] / wall['floor']
        line(f'analyze --jobs {jobs}', f'jobs{jobs}',
             f'  (target <= {TARGET:.0f}x wall: {"met" if ratio <= TARGET else "NOT met"}; '
             f'{args.seconds / wall[f"jobs{jobs}"]:.1f}x real time)')
    print('  in this process:')
    line('  reading + decoding alone', 'read')
    line('  estimator alone', 'filter', '  (the least --jobs 2 can take on idle cores)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
