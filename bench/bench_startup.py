"""
Start-up of the console script (issue 11): ``line``, and ``analyze`` to its first message.

Targets: ``tractor-pitch line`` at most 0.3 s end to end; ``analyze`` at most 0.5 s of
imports until the first message. Measured against the floor of ``python -c "import numpy,
yaml"`` in the same run (median of ``--repeats`` runs each, interleaved):

- ``line --bf-over-br 2.13 --alpha 1.36``, end to end;
- ``analyze`` of a bag holding a single IMU message, end to end: start-up, imports, opening
  the bag, the first (and only) message, the CSV and the events table, exit. It bounds
  "imports until the first message" from above;
- the reader process's path to the first message: ``import tractor_pitch_ros.cli.analyze``,
  rosbags, opening the bag and reading its first message, in a fresh interpreter;
- the imports alone: ``import tractor_pitch_ros.cli.analyze`` (what runs before the reader
  process starts) and ``import tractor_pitch_ros.core.estimator`` (what the filter adds
  while the reader reads), each in a fresh interpreter.

Wall time depends on the machine's load (it is shared); CPU time (user + system) much less,
so both are printed.

``python bench/bench_startup.py [--repeats 7]``
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_analyze import cli_command
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

LINE_TARGET_S = 0.3
FIRST_MESSAGE_TARGET_S = 0.5


def one_imu_bag(path: Path) -> None:
    """Write a bag with one IMU message stamped 2026-01-01 00:00 UTC."""
    store = get_typestore(Stores.ROS2_JAZZY)
    t = store.types
    stamp = t['builtin_interfaces/msg/Time'](sec=1_767_225_600, nanosec=0)
    vec = t['geometry_msgs/msg/Vector3']
    imu = t['sensor_msgs/msg/Imu'](
        header=t['std_msgs/msg/Header'](stamp=stamp, frame_id='base_link'),
        orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.array([-1.0] + [0.0] * 8),
        angular_velocity=vec(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=np.zeros(9),
        linear_acceleration=vec(x=0.0, y=0.0, z=0.0),
        linear_acceleration_covariance=np.zeros(9))
    with Writer(path, version=9) as writer:
        conn = writer.add_connection('/imu', 'sensor_msgs/msg/Imu', typestore=store)
        writer.write(conn, 1_767_225_600_000_000_000,
                     store.serialize_cdr(imu, 'sensor_msgs/msg/Imu'))


def wall(command: list[str]) -> tuple[float, float]:
    """Wall and CPU time (user + system, the process and its children) of ``command``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    elapsed = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return elapsed, (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=7)
    args = parser.parse_args()
    load = os.getloadavg()[0]
    python = [sys.executable, '-c']
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'bag'
        one_imu_bag(bag)
        commands = {
            'python': python + ['pass'],
            'numpy + yaml': python + ['import numpy, yaml'],
            'line': cli_command() + ['line', '--bf-over-br', '2.13', '--alpha', '1.36'],
            'analyze': cli_command() + ['analyze', str(bag), '--out', str(Path(tmp) / 'e.csv'),
                                        '--no-progress'],
            'import analyze': python + ['import tractor_pitch_ros.cli.analyze'],
            'first message': python + [
                'import tractor_pitch_ros.cli.analyze; from tractor_pitch_ros.bag.reader '
                f'import open_bag; next(open_bag({str(bag)!r}).messages())'],
            'import estimator': python + ['import tractor_pitch_ros.core.estimator'],
        }
        times: dict[str, list[tuple[float, float]]] = {k: [] for k in commands}
        for _ in range(args.repeats):
            for name, command in commands.items():
                times[name].append(wall(command))
    med = {k: statistics.median(w for w, _ in v) for k, v in times.items()}
    cpu = {k: statistics.median(c for _, c in v) for k, v in times.items()}
    print(f'start-up, median of {args.repeats} (load average {load:.1f} -> '
          f'{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores): wall time, CPU time')

    def line(label: str, key: str, note: str = '') -> None:
        print(f'  {label:<38s} {med[key]:5.2f} s  CPU {cpu[key]:5.2f} s{note}')
    line('python -c pass', 'python')
    line('python -c "import numpy, yaml"', 'numpy + yaml', ' (floor)')
    line('tractor-pitch line, end to end', 'line',
         f' (target <= {LINE_TARGET_S} s: {"met" if med["line"] <= LINE_TARGET_S else "NOT met"}'
         f' wall, {"met" if cpu["line"] <= LINE_TARGET_S else "NOT met"} CPU; '
         f'{med["line"] / med["numpy + yaml"]:.1f}x the floor)')
    line('tractor-pitch analyze, 1 message', 'analyze',
         f' (target <= {FIRST_MESSAGE_TARGET_S} s: '
         f'{"met" if med["analyze"] <= FIRST_MESSAGE_TARGET_S else "NOT met"} wall, '
         f'{"met" if cpu["analyze"] <= FIRST_MESSAGE_TARGET_S else "NOT met"} CPU)')
    line('python -c "import ...cli.analyze"', 'import analyze',
         ' (before the reader process starts)')
    line('... + rosbags, open, first message', 'first message',
         f' (the reader process\'s path to its first message; target '
         f'{"met" if cpu["first message"] <= FIRST_MESSAGE_TARGET_S else "NOT met"} CPU)')
    line('python -c "import ...core.estimator"', 'import estimator',
         ' (while the reader reads)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
