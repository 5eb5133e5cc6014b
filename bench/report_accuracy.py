"""
Accuracy and consistency of the estimator over seeded simulated runs (issue 4 report).

For each case (sensor set x manoeuvre) and each seed: simulate the run (standard error
profile, the seed draws the constant errors), write it as a bag, run the estimator over the
decoded bag and compare with the truth over the steady phase (from 0.5 s after the brake
torque reaches 90 % of its final value until the speed falls below 3 m/s; for traction from
1 s after the drive torque is complete to the end). Printed per quantity:

- e95: 95th percentile of |estimate - truth| over the steady phase, median over the seeds,
  and the share of seeds whose e95 lies within the issue's band;
- NEES: mean over seeds and steady-phase samples of (error / reported std)^2, with the
  two-sided 95 % chi-square band of the mean of as many independent runs;
- coverage: share of steady-phase samples whose truth lies within 1 and 2 reported std;
- NIS: mean normalised innovation squared per degree of freedom of every tick.

Usage: ``python bench/report_accuracy.py [SEEDS]`` (default 50; the test suite uses fewer).
"""

from __future__ import annotations

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - as the CLI runs; before numpy
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from tractor_pitch_ros.bag.writer import write_bag
from tractor_pitch_ros.cli.analyze import bag_samples
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.estimator import PitchEstimator
from tractor_pitch_ros.sim.run import run_scenario

QUANTITIES = (('bf_share', 'bf_share'), ('alpha', 'alpha'), ('hsf_100_m', 'hsf_100_m'),
              ('pitch_deg', 'pitch_deg'), ('pitch_pred_deg', 'pitch_deg'))
"""(estimate column, truth column). Both pitch estimates are compared with the true pitch:
``pitch_deg`` (the filter's body pitch) and ``pitch_pred_deg`` (the steady suspension plus
tyre pitch of the estimated forces, Table 4's prediction)."""

BANDS = {'production': {'bf_share': 0.03, 'alpha': (0.15, 0.15), 'hsf_100_m': 0.020,
                        'pitch_pred_deg': 0.05},
         'instrumented': {'bf_share': 0.01, 'alpha': (0.08, 0.08), 'hsf_100_m': 0.008,
                          'pitch_pred_deg': 0.02}}
for _bands in BANDS.values():
    _bands['pitch_deg'] = _bands['pitch_pred_deg']
"""The issue's bands; alpha's is (absolute, relative), whichever is larger."""


@dataclass
class RunResult:
    """Errors, stds and NIS of one run over its steady phase."""

    errors: dict[str, np.ndarray]
    stds: dict[str, np.ndarray]
    truth_mean: dict[str, float]
    nis_per_dof: float


def steady_window(truth: dict[str, np.ndarray], manoeuvre: str) -> tuple[float, float]:
    """Return the steady phase of the issue: 0.5 s after 90 % brake torque to 3 m/s."""
    t = truth['time_s']
    if manoeuvre == 'traction':
        drive = truth['drive_nm']
        return float(t[np.argmax(drive >= 0.999 * drive.max())]) + 1.0, float(t[-1])
    brake = truth['front_brake_nm'] + truth['rear_brake_nm']
    t90 = float(t[np.argmax(brake >= 0.9 * brake.max())])
    slow = t[(t > t90) & (truth['speed_m_s'] < 3.0)]
    return t90 + 0.5, float(slow[0] if slow.size else t[-1])


def run_case(sensors: str, manoeuvre: str, accel_g: float, seed: int,
             driveline: str = '4x4') -> RunResult:
    """One seeded run through a real bag; errors against the truth over the steady phase."""
    params = load_params().replace(driveline=driveline)
    result = run_scenario(params, manoeuvre, accel_g, sensor_set=sensors, seed=seed)
    with tempfile.TemporaryDirectory() as tmp:
        write_bag(Path(tmp) / 'bag', result.sensors)
        samples = list(bag_samples(Path(tmp) / 'bag'))
    estimator = PitchEstimator(params)
    rows, nis, dof = [], 0.0, 0
    for sample in samples:
        estimate = estimator.process(sample)
        if estimate is not None:
            rows.append(estimate)
            value, count = estimator.last_nis
            nis += value
            dof += count
    truth = result.truth
    start, stop = steady_window(truth, manoeuvre)
    stamps = np.array([r.stamp_s for r in rows])
    inside = (stamps >= start) & (stamps <= stop)
    errors, stds, means = {}, {}, {}
    for name, column in QUANTITIES:
        true = np.interp(stamps[inside], truth['time_s'], truth[column])
        value = np.array([getattr(r, name) for r in rows])[inside]
        errors[name] = value - true
        stds[name] = np.array([getattr(r, name + '_std') for r in rows])[inside]
        means[name] = float(np.nanmean(true))
    return RunResult(errors, stds, means, nis / max(dof, 1))


def band_of(sensors: str, name: str, truth_mean: float) -> float:
    """Return the issue's band of a quantity (alpha: 0.15 or 15 %, whichever is larger)."""
    band = BANDS[sensors][name]
    if isinstance(band, tuple):
        return max(band[0], band[1] * abs(truth_mean))
    return band


def summarise(sensors: str, runs: list[RunResult]) -> dict[str, dict[str, float]]:
    """Per quantity: median e95, share within the band, NEES, band of NEES, coverage."""
    out = {}
    n = len(runs)
    for name, _ in QUANTITIES:
        e95 = np.array([np.nanpercentile(np.abs(r.errors[name]), 95) for r in runs])
        within = np.mean([e <= band_of(sensors, name, r.truth_mean[name])
                          for e, r in zip(e95, runs)])
        z = np.concatenate([r.errors[name] / r.stds[name] for r in runs])
        z = z[np.isfinite(z)]
        # One NEES per run (its samples are strongly correlated), then the mean over runs.
        nees_runs = [np.nanmean((r.errors[name] / r.stds[name]) ** 2) for r in runs]
        out[name] = {
            'e95': float(np.median(e95)), 'within': float(within),
            'nees': float(np.mean(nees_runs)),
            'nees_low': float(chi2.ppf(0.025, n) / n), 'nees_high': float(chi2.ppf(0.975, n) / n),
            'cover1': float(np.mean(np.abs(z) <= 1.0)), 'cover2': float(np.mean(np.abs(z) <= 2.0)),
            'truth': float(np.mean([r.truth_mean[name] for r in runs])),
        }
    out['nis'] = {'per_dof': float(np.mean([r.nis_per_dof for r in runs]))}
    return out


CASES = (('production', 'brake', -0.5, '4x4'), ('production', 'brake', -0.3, '4x4'),
         ('instrumented', 'brake', -0.5, '4x4'), ('instrumented', 'brake', -0.3, '4x4'),
         ('production', 'traction', 0.2, '4x4'), ('production', 'brake', -0.5, '4x2'),
         ('instrumented', 'brake', -0.5, '4x2'))


def main() -> int:
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 50
    for sensors, manoeuvre, accel, driveline in CASES:
        runs = [run_case(sensors, manoeuvre, accel, seed, driveline) for seed in range(seeds)]
        summary = summarise(sensors, runs)
        print(f'== {sensors}, {driveline} {manoeuvre} {accel:+.1f} g, {seeds} seeds; '
              f'NIS per dof {summary["nis"]["per_dof"]:.2f}')
        for name, _ in QUANTITIES:
            q = summary[name]
            print(f'  {name:15s} truth {q["truth"]:8.4f}  e95 {q["e95"]:.4f} (within the '
                  f'band: {100 * q["within"]:3.0f} % of seeds)  NEES {q["nees"]:6.2f} '
                  f'[{q["nees_low"]:.2f}, {q["nees_high"]:.2f}]  coverage 1 std '
                  f'{100 * q["cover1"]:4.1f} %, 2 std {100 * q["cover2"]:4.1f} %')
        sys.stdout.flush()
    return 0


if __name__ == '__main__':
    sys.exit(main())
