"""
Faster-than-real-time ratio of ``tractor-pitch simulate`` with every sensor at 500 Hz.

One paper braking run (4x4, brakes on the hubs, -0.5 g and -0.3 g), instrumented sensor set
with every topic at 500 Hz, the whole pipeline in process: truth model integration, truth
columns (with the core's line functions), sensor models, mcap bag writing (also timed on its
own) and truth.csv.
Imports are excluded (they are paid once per process). The first run of a process also pays
rosbags' one-off serialiser generation (reported as "cold"); the others are "warm".
Target (issue 3): at least 20x real time.

Then stop-and-go days (issue 11): ``tractor-pitch simulate --manoeuvre`` of a day file (the
default production sensors), each in its own process so that its wall and CPU time and its
maximum resident memory are its own: days of ``--day-minutes`` (default 1 and 3; a 1-minute
day has 4 events, the 3-minute one 10, the ``day`` default, others three a minute), and the
memory each extra simulated minute costs between the shortest and the longest. ``simulate``
writes in 60 s slices, so the figure to watch is that max RSS stays flat in the day's length
(``--day-minutes 1 5 30``; ``--days-only`` skips the braking runs).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from tractor_pitch_ros.bag.writer import write_bag, write_truth_csv
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.sim import run as sim_run
from tractor_pitch_ros.sim.sensors import PROFILES, draw_errors, simulate_sensors

RATE_HZ = 500.0
REPEATS = 5


def one_run(out: Path, accel_g: float) -> tuple[float, float, float, int, float]:
    """Run the pipeline once: simulated seconds, wall and CPU s, messages, bag writing CPU s."""
    params = load_params()
    profile = dataclasses.replace(PROFILES['standard'], imu_rate_hz=RATE_HZ,
                                  brake_rate_hz=RATE_HZ, hub_rate_hz=RATE_HZ,
                                  wheel_rate_hz=RATE_HZ, radar_rate_hz=RATE_HZ)
    started, cpu = time.perf_counter(), time.process_time()
    rng = np.random.default_rng(0)
    errors = draw_errors(profile, rng)
    model = sim_run.build_model(params, 'standard', errors)
    manoeuvre = sim_run.paper_braking(params, model.effective_mass_kg, accel_g)
    traj = sim_run.simulate(model, manoeuvre)
    truth = sim_run.truth_table(params, traj)
    angles = np.stack([traj.state('th_f'), traj.state('th_r')], axis=1)
    sensors = simulate_sensors(params, truth, angles, profile, errors, 'instrumented', rng)
    writing = time.process_time()
    count = write_bag(out / 'bag', sensors, 'mcap')
    writing = time.process_time() - writing
    write_truth_csv(out / 'truth.csv', truth)
    return (float(traj.t_s[-1]), time.perf_counter() - started, time.process_time() - cpu,
            count, writing)


def day_run(out: Path, minutes: float, events: int) -> tuple[float, float, float]:
    """Simulate a day in a child process: wall s, CPU s (user + system), max RSS MB."""
    day_file = out / f'day_{minutes:g}.yaml'
    day_file.write_text(f'day:\n  minutes: {minutes}\n  events: {events}\n')
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               OPENBLAS_NUM_THREADS='1')
    started = time.perf_counter()
    child = subprocess.Popen([sys.executable, '-m', 'tractor_pitch_ros.cli', 'simulate',
                              '--manoeuvre', str(day_file), '--out', str(out / 'day')],
                             env=env, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - started
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f'the {minutes:g}-minute day failed')
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0


def day_events(minutes: float) -> int:
    """Events of the benchmark's day of ``minutes``: 4 for 1 min, 10 for 3, else 3 a minute."""
    return {1.0: 4, 3.0: 10}.get(minutes, max(2, 2 * round(1.5 * minutes)))


def days(minutes: list[float]) -> None:
    """Print the speed and memory of a day of each length in ``minutes``."""
    runs = []
    for m in minutes:
        with tempfile.TemporaryDirectory() as tmp:
            wall, cpu, rss = day_run(Path(tmp), m, day_events(m))
        runs.append((m, rss))
        print(f'day {m:g} min, {day_events(m)} events: {60 * m / wall:.1f}x real time wall '
              f'({wall:.1f} s), {60 * m / cpu:.1f}x on CPU time, max RSS {rss:.0f} MB '
              f'(load {os.getloadavg()[0]:.2f})', flush=True)
    (m1, rss1), (m2, rss2) = min(runs), max(runs)
    if m2 > m1:
        print(f'  memory per extra simulated minute: {(rss2 - rss1) / (m2 - m1):.1f} MB '
              f'({m1:g} to {m2:g} min; max RSS ratio {rss2 / rss1:.2f})')


def main() -> int:
    """Print the cold and warm ratios of both paper runs, then the days' figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--day-minutes', type=float, nargs='+', default=[1.0, 3.0],
                        metavar='MIN', help='lengths of the days to run (default 1 3)')
    parser.add_argument('--days-only', action='store_true',
                        help='skip the braking runs, run the days only')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for accel_g in () if args.days_only else (-0.5, -0.3):
            ratios, cpu_ratios, writes = [], [], []
            for k in range(REPEATS):
                sim_s, wall_s, cpu_s, count, write_s = one_run(Path(tmp), accel_g)
                writes.append(write_s)
                ratios.append(sim_s / wall_s)
                cpu_ratios.append(sim_s / cpu_s)
                if k == 0:
                    print(f'brake {accel_g:+.1f} g: {sim_s:.2f} s simulated, {count} messages '
                          f'(all topics at {RATE_HZ:.0f} Hz, instrumented)')
                    print(f'  cold: {wall_s:.3f} s wall = {ratios[0]:.1f}x real time '
                          f'({cpu_ratios[0]:.1f}x on CPU time)')
            warm, warm_cpu = ratios[1:], cpu_ratios[1:]
            print(f'  warm: median {statistics.median(warm):.1f}x, best {max(warm):.1f}x '
                  f'real time over {len(warm)} runs ({statistics.median(warm_cpu):.1f}x on '
                  f'CPU time; target >= 20x)')
            write_s = statistics.median(writes[1:])
            print(f'  bag writing (mcap, rosbags public Writer API): median {write_s:.3f} s '
                  f'CPU = {1e6 * write_s / count:.1f} us a message')
    days(args.day_minutes)
    print(f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs (others slow the '
          f'wall-clock figures; CPU time counts this process only)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
