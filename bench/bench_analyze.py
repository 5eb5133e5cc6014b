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
    """The console script, or ``python -m`` where it is not installed beside python."""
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


def timed(run: Callable[[], Any]) -> float:
    start = time.perf_counter()
    run()
    return time.perf_counter() - start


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
        figures: dict[str, list[float]] = {k: [] for k in (
            'floor', 'jobs2', 'jobs2_cpu', 'jobs1', 'jobs1_cpu', 'read', 'filter')}
        for _ in range(args.repeats):
            figures['floor'].append(timed(lambda: rosbags_floor(bag)))
            for jobs in (2, 1):
                wall, cpu = run_cli(bag, out, jobs)
                figures[f'jobs{jobs}'].append(wall)
                figures[f'jobs{jobs}_cpu'].append(cpu)
            figures['floor'].append(timed(lambda: rosbags_floor(bag)))
        samples: list[Any] = []
        figures['read'].append(timed(lambda: samples.extend(bag_samples(bag))))

        def estimate() -> None:
            process = PitchEstimator(params).process
            for sample in samples:
                process(sample)
        figures['filter'].append(timed(estimate))
    load_end = os.getloadavg()
    med = {k: statistics.median(v) for k, v in figures.items()}
    floor = med['floor']
    print(f'analyze speed: {args.seconds:.0f} s recording, {count} messages, median of '
          f'{args.repeats} (floor: of {2 * args.repeats}); load average '
          f'{load_start[0]:.1f} -> {load_end[0]:.1f} on {os.cpu_count()} cores')
    print(f'  rosbags read + deserialize  {floor:7.2f} s   1.00x (the floor)')
    for jobs in (2, 1):
        wall = med[f'jobs{jobs}']
        verdict = 'met' if wall <= TARGET * floor else 'NOT met'
        print(f'  analyze --jobs {jobs}            {wall:7.2f} s {wall / floor:6.2f}x '
              f'(target <= {TARGET:.0f}x: {verdict}; CPU {med[f"jobs{jobs}_cpu"]:.2f} s, '
              f'{args.seconds / wall:.1f}x real time)')
    print(f'  of which, in one process:\n'
          f'    reading + decoding alone  {med["read"]:7.2f} s {med["read"] / floor:6.2f}x\n'
          f'    estimator alone           {med["filter"]:7.2f} s {med["filter"] / floor:6.2f}x '
          f'(the least --jobs 2 can take)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
