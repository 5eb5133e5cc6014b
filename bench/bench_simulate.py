"""Faster-than-real-time ratio of ``tractor-pitch simulate`` with every sensor at 500 Hz.

One paper braking run (4x4, brakes on the hubs, -0.5 g and -0.3 g), instrumented sensor set
with every topic at 500 Hz, the whole pipeline in process: truth model integration, truth
columns (with the core's line functions), sensor models, mcap bag writing and truth.csv.
Imports are excluded (they are paid once per process). The first run of a process also pays
rosbags' one-off serialiser generation (reported as "cold"); the others are "warm".
Target (issue 3): at least 20x real time.
"""

from __future__ import annotations

import dataclasses
import statistics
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


def one_run(out: Path, accel_g: float) -> tuple[float, float, int]:
    """Run the pipeline once: simulated seconds, wall seconds, message count."""
    params = load_params()
    profile = dataclasses.replace(PROFILES['standard'], imu_rate_hz=RATE_HZ,
                                  brake_rate_hz=RATE_HZ, hub_rate_hz=RATE_HZ,
                                  wheel_rate_hz=RATE_HZ, radar_rate_hz=RATE_HZ)
    started = time.perf_counter()
    rng = np.random.default_rng(0)
    errors = draw_errors(profile, rng)
    model = sim_run.build_model(params, 'standard', errors)
    manoeuvre = sim_run.paper_braking(params, model.effective_mass_kg, accel_g)
    traj = sim_run.simulate(model, manoeuvre)
    truth = sim_run.truth_table(params, traj)
    angles = np.stack([traj.state('th_f'), traj.state('th_r')], axis=1)
    sensors = simulate_sensors(params, truth, angles, profile, errors, 'instrumented', rng)
    count = write_bag(out / 'bag', sensors, 'mcap')
    write_truth_csv(out / 'truth.csv', truth)
    return float(traj.t_s[-1]), time.perf_counter() - started, count


def main() -> int:
    """Print the cold and warm ratios of both paper runs."""
    with tempfile.TemporaryDirectory() as tmp:
        for accel_g in (-0.5, -0.3):
            ratios = []
            for k in range(REPEATS):
                sim_s, wall_s, count = one_run(Path(tmp), accel_g)
                ratios.append(sim_s / wall_s)
                if k == 0:
                    print(f'brake {accel_g:+.1f} g: {sim_s:.2f} s simulated, {count} messages '
                          f'(all topics at {RATE_HZ:.0f} Hz, instrumented)')
                    print(f'  cold: {wall_s:.3f} s wall = {ratios[0]:.1f}x real time')
            warm = ratios[1:]
            print(f'  warm: median {statistics.median(warm):.1f}x, best {max(warm):.1f}x '
                  f'real time over {len(warm)} runs (target >= 20x)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
