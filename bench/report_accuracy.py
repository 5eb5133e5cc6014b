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

``python bench/report_accuracy.py --envelope [--seeds N] [--only CELL ...] [--set NAME=VALUE
...]`` prints the operating envelope of issue 13 on this simulator (with the estimator
settings ``--set`` changes), one markdown row per cell (beside
``bench/report_blind.py``, the same cells on the blind truth): median / 90th percentile over
the seeds of the steady-phase p95 |error| of bf_share, alpha, hsf_100_m (mm) and pitch_deg,
the 2-sigma coverage of the share and the pitch, and for each of the two its NEES (mean over
seeds) and its reported std (median over the seeds of the steady phase's median).
Rates ``bus`` are IMU 100 Hz, wheel speeds and brake torque 50 Hz, radar 20 Hz; ``iso``
is that with 10 Hz wheel-based and radar speeds. Corner cells fix one constant error at
+-2 sigma of the standard profile (the others drawn from the seed).
"""

from __future__ import annotations

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - as the CLI runs; before numpy
import argparse
import dataclasses
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np
from scipy.stats import chi2

from tractor_pitch_ros.bag.writer import write_bag
from tractor_pitch_ros.cli.analyze import bag_samples
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.errors import ManoeuvreError, ParameterError
from tractor_pitch_ros.core.estimator import EstimatorSettings, PitchEstimator
from tractor_pitch_ros.sim import run as sim_run
from tractor_pitch_ros.sim.manoeuvres import BUILD_UP_S
from tractor_pitch_ros.sim.run import run_scenario
from tractor_pitch_ros.sim.sensors import PROFILES, draw_errors
from tractor_pitch_ros.sim.tractor import SimParams
from tractor_pitch_ros.sim.tyres import ROLLING_RADIUS_DEFLECTION_SHARE, TyreParams

sys.path.insert(0, str(Path(__file__).resolve().parent))
from paired import rate_pairs  # noqa: E402 - the bench folder's own module

# Input rates of the envelope as profiles of their own (this script's process only).
for _name, _rates in (('bus', dict(imu_rate_hz=100.0, brake_rate_hz=50.0, wheel_rate_hz=50.0,
                                   hub_rate_hz=100.0, radar_rate_hz=20.0)),
                      ('iso', dict(imu_rate_hz=100.0, brake_rate_hz=50.0, wheel_rate_hz=10.0,
                                   hub_rate_hz=100.0, radar_rate_hz=10.0))):
    PROFILES.setdefault(_name, dataclasses.replace(PROFILES['standard'], **_rates))
    sim_run.SURFACES.setdefault(_name, sim_run.SURFACES['standard'])
    # The same rates with the wheel speeds' pulses counted over each sample interval.
    PROFILES.setdefault(f'{_name}-window',
                        dataclasses.replace(PROFILES[_name], encoder_window=1.0))
    sim_run.SURFACES.setdefault(f'{_name}-window', sim_run.SURFACES['standard'])
# The standard rates on brush-model tyres (sim/tyres.py BRUSH).
PROFILES.setdefault('brush', PROFILES['standard'])
sim_run.SURFACES.setdefault('brush', 'asphalt-brush')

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
BANDS['ahrs'] = BANDS['production']
"""The issue's bands; alpha's is (absolute, relative), whichever is larger."""


@dataclass
class RunResult:
    """Errors, stds and NIS of one run over its steady phase."""

    errors: dict[str, np.ndarray]
    stds: dict[str, np.ndarray]
    truth_mean: dict[str, float]
    nis_per_dof: float
    health: Any = None
    """The estimator's ``FilterHealth`` at the end of the run."""
    drawn: Any = None
    """The simulator's constant sensor errors of the run (``RunErrors``)."""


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


CORNERS = {
    'radar_scale_plus': ('radar_scale', lambda p: 1.0 + 2.0 * p.radar_scale_error),
    'radar_scale_minus': ('radar_scale', lambda p: 1.0 - 2.0 * p.radar_scale_error),
    'accel_bias_plus': ('accel_bias_m_s2', lambda p: 2.0 * p.accel_bias_m_s2),
    'brake_gain_front_plus': ('brake_gain', None),
    'radius_front_plus': ('radius_scale', None),
}
"""Constant errors fixed at 2 sigma of the profile for the corner cells."""


def _cornered(corner: str):
    """draw_errors with one constant error fixed at its corner (the others from the seed)."""
    field, value = CORNERS[corner]

    def draw(profile, rng):
        errors = draw_errors(profile, rng)
        if corner == 'brake_gain_front_plus':
            fixed: Any = (1.0 + 2.0 * profile.brake_gain_error, errors.brake_gain[1])
        elif corner == 'radius_front_plus':
            fixed = (1.0 + 2.0 * profile.radius_error, errors.radius_scale[1])
        else:
            fixed = value(profile)
        return dataclasses.replace(errors, **{field: fixed})
    return draw


def run_case(sensors: str, manoeuvre: str, accel_g: float, seed: int,
             driveline: str = '4x4', *, profile: str = 'standard', brakes: Optional[str] = None,
             mass_scale: float = 1.0, implement_kg: float = 0.0,
             corner: Optional[str] = None, slip_stiffness_ratio: float = 1.0,
             sim_options: Optional[dict[str, Any]] = None,
             settings: Optional[EstimatorSettings] = None,
             build_up_s: float = BUILD_UP_S) -> RunResult:
    """One seeded run through a real bag; errors against the truth over the steady phase."""
    params = load_params().replace(driveline=driveline)
    if brakes:
        params = params.replace(brake_location=brakes)
    if mass_scale != 1.0:
        params = params.replace(mass_kg=params.mass_kg * mass_scale)
    if implement_kg:
        params = params.replace(implement_mass_kg=implement_kg)
    if corner:
        sim_run.draw_errors = _cornered(corner)
    try:
        result = run_scenario(params, manoeuvre, accel_g, sensor_set=sensors, seed=seed,
                              profile=profile, slip_stiffness_ratio=slip_stiffness_ratio,
                              sim_options=sim_options, build_up_s=build_up_s)
    finally:
        sim_run.draw_errors = draw_errors
    with tempfile.TemporaryDirectory() as tmp:
        write_bag(Path(tmp) / 'bag', result.sensors)
        samples = list(bag_samples(Path(tmp) / 'bag'))
    estimator = PitchEstimator(params, settings)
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
    return RunResult(errors, stds, means, nis / max(dof, 1), estimator.health(), result.errors)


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


ENVELOPE: dict[str, dict[str, Any]] = {
    '-0.5g standard': dict(accel_g=-0.5),
    '-0.3g standard': dict(accel_g=-0.3),
    '-0.5g bus': dict(accel_g=-0.5, profile='bus'),
    '-0.3g bus': dict(accel_g=-0.3, profile='bus'),
    '-0.5g iso': dict(accel_g=-0.5, profile='iso'),
    **{f'{accel:.1f}g {rates} counted{declared}': dict(
        accel_g=accel, profile=f'{rates}-window',
        declared=dict(wheel_speed_window=1.0) if declared else {})
       for accel in (-0.5, -0.3) for rates in ('bus', 'iso') for declared in ('', ' declared')},
    '-0.15g standard': dict(accel_g=-0.15),
    '-0.6g standard': dict(accel_g=-0.6),
    '-0.5g instrumented': dict(accel_g=-0.5, sensors='instrumented'),
    '-0.3g instrumented': dict(accel_g=-0.3, sensors='instrumented'),
    '-0.5g IMU orientation': dict(accel_g=-0.5, sensors='ahrs'),
    '-0.3g IMU orientation': dict(accel_g=-0.3, sensors='ahrs'),
    '-0.5g IMU orientation radar_scale_minus': dict(accel_g=-0.5, sensors='ahrs',
                                                    corner='radar_scale_minus'),
    '-0.5g field soil': dict(accel_g=-0.5, profile='field-soil'),
    '-0.5g field soil declared': dict(accel_g=-0.5, profile='field-soil', declared=dict(
        radar_scale_prior=0.02, radius_prior=0.01, radar_noise_m_s=0.05)),
    '-0.3g 4x2': dict(accel_g=-0.3, driveline='4x2'),
    '-0.5g body brakes': dict(accel_g=-0.5, brakes='body'),
    '-0.5g mass +20%': dict(accel_g=-0.5, mass_scale=1.2),
    '-0.5g mass -20%': dict(accel_g=-0.5, mass_scale=0.8),
    '-0.5g implement 800 kg': dict(accel_g=-0.5, implement_kg=800.0),
    **{f'{accel:.1f}g slip stiffness ratio {ratio}': dict(
        accel_g=accel, slip_stiffness_ratio=ratio)
       for ratio in (0.6, 1.6) for accel in (-0.5, -0.3)},
    # The blind truth's tyres: front/rear ratio 1.5 (docs/validation.md), undeclared or
    # declared as a user who knows the tyres fitted would.
    **{f'{accel:.1f}g{rates} slip stiffness ratio 1.5{declared}': dict(
        accel_g=accel, slip_stiffness_ratio=1.5, profile=profile,
        declared=dict(slip_stiffness_ratio=1.5, slip_stiffness_ratio_sd=0.1)
        if declared else {})
       for accel in (-0.5, -0.3) for rates, profile in (('', 'standard'), (' bus', 'bus'))
       for declared in ('', ' declared')},
    # Tyres like the blind truth's: ratio 1.5 at the static loads, the slip stiffness growing
    # as F_z^0.8 front and F_z^0.65 rear (p_k -0.2, -0.35), undeclared, the ratio declared,
    # or the ratio and the load exponents declared (a datasheet's values: known to 20 %).
    **{f'{accel:.1f}g load-sensitive tyres{declared}': dict(
        accel_g=accel, slip_stiffness_ratio=1.5,
        sim_options=dict(slip_stiffness_load_sensitivity=(-0.2, -0.35)),
        declared=dict(slip_stiffness_ratio=1.5, slip_stiffness_ratio_sd=0.2, **(
            dict(slip_load_exponent_front=0.8, slip_load_exponent_rear=0.65)
            if declared == ' declared' else {})) if declared else {})
       for accel in (-0.5, -0.3) for declared in ('', ' ratio declared', ' declared')},
    # A slower brake build-up (0.6 s against the paper's quick 0.3 s, as the blind truth's
    # driver ramps its demand over 0.45 s).
    **{f'{accel:.1f}g slow build-up': dict(accel_g=accel, build_up_s=0.6)
       for accel in (-0.5, -0.3)},
    # Physics the shipped simulator lacks (the blind truth has both, docs/validation.md):
    # brush-model tyres (sim/tyres.py), at the quick and the slow build-up, and a compliant
    # driveline between the axles (the blind truth's 4e5 N m/rad, 1.5e3 N m s/rad).
    **{f'{accel:.1f}g brush tyres{slow}': dict(
        accel_g=accel, profile='brush', build_up_s=0.6 if slow else BUILD_UP_S)
       for accel in (-0.5, -0.3) for slow in ('', ' slow build-up')},
    '-0.5g compliant driveline': dict(accel_g=-0.5, sim_options=dict(
        driveline_torsional_stiffness_n_m_rad=4.0e5)),
    **{f'-0.5g {corner}': dict(accel_g=-0.5, corner=corner) for corner in CORNERS},
    '+0.3g traction': dict(accel_g=0.3, manoeuvre='traction'),
}
"""The cells of the operating envelope (names as in bench/report_blind.py)."""


def per_seed_rows(name: str, runs: list[RunResult]) -> list[str]:
    """Per seed: the share's p95 and mean signed error beside the run's constant errors."""
    rows = []
    for seed, r in enumerate(runs):
        e = r.drawn
        err = r.errors['bf_share']
        rows.append(f'| {name} | {seed} | {np.nanpercentile(np.abs(err), 95):.3f} | '
                    f'{np.nanmean(err):+.3f} | {100 * (e.radar_scale - 1):+.2f} | '
                    f'{100 * (e.radius_scale[0] - 1):+.2f} / {100 * (e.radius_scale[1] - 1):+.2f}'
                    f' | {e.accel_bias_m_s2:+.3f} | {100 * (e.brake_gain[0] - 1):+.1f} / '
                    f'{100 * (e.brake_gain[1] - 1):+.1f} |')
    return rows


def envelope_cell(cell: dict[str, Any], seeds: int,
                  settings: Optional[EstimatorSettings] = None,
                  per_seed: Optional[list[str]] = None, name: str = '', *,
                  shares: Optional[dict[str, list[float]]] = None) -> str:
    """
    One markdown row: median / 90th pct of e95 over seeds, 2-sigma coverage, share NEES.

    ``per_seed``, a list, gets the cell's :func:`per_seed_rows`; ``shares``, a dict, the
    share's e95 of each seed under ``name`` (for :func:`paired.rate_pairs`).
    """
    cell = dict(cell)
    declared = cell.pop('declared', {})
    if declared:
        settings = dataclasses.replace(settings or EstimatorSettings(), **declared)
    cell['settings'] = settings
    sensors = cell.pop('sensors', 'production')
    accel = cell.pop('accel_g')
    manoeuvre = cell.pop('manoeuvre', 'brake')
    driveline = cell.pop('driveline', '4x4')
    runs = [run_case(sensors, manoeuvre, accel, seed, driveline, **cell)
            for seed in range(seeds)]
    if per_seed is not None:
        per_seed += per_seed_rows(name, runs)
    cells = []
    for quantity, scale in (('bf_share', 1.0), ('alpha', 1.0), ('hsf_100_m', 1e3),
                            ('pitch_deg', 1.0)):
        e95 = np.array([np.nanpercentile(np.abs(r.errors[quantity]), 95)
                        if np.isfinite(r.errors[quantity]).any() else np.nan
                        for r in runs]) * scale
        if quantity == 'bf_share' and shares is not None:
            shares[name] = e95.tolist()     # per seed, nan where a seed has none
        e95 = e95[np.isfinite(e95)]
        digits = 1 if quantity == 'hsf_100_m' else 3
        cells.append(f'{np.median(e95):.{digits}f} / {np.percentile(e95, 90):.{digits}f}'
                     if e95.size else '-')
    for name in ('bf_share', 'pitch_deg'):
        z = np.concatenate([r.errors[name] / r.stds[name] for r in runs])
        z = z[np.isfinite(z)]
        cells.append(f'{np.mean(np.abs(z) <= 2.0):.2f}' if z.size else '-')
    for name in ('bf_share', 'pitch_deg'):
        nees = [np.nanmean((r.errors[name] / r.stds[name]) ** 2) for r in runs
                if np.isfinite(r.errors[name]).any()]
        cells.append(f'{np.mean(nees):.2f}' if nees else '-')
        stds = [np.nanmedian(r.stds[name]) for r in runs if np.isfinite(r.stds[name]).any()]
        cells.append(f'{np.median(stds):.3f}' if stds else '-')
    return ' | '.join(cells)


def declared_tyres(cell: dict[str, Any]) -> dict[str, float]:
    """
    Return the settings that declare a cell's simulated tyres as a datasheet would.

    The front/rear slip stiffness ratio at the static loads, known to 20 %, and the load
    exponents of the slip stiffness, 1 + p_k at the static load (K_x = k_x F_z (1 + p_k
    df_z) grows there as F_z^(1 + p_k); the presets' p_k is -0.1 on both axles), and the
    share of a tyre's deflection its rolling radius loses (the estimator's default, 1/3,
    unless the cell's tyres roll on constant radii: ``--constant-radii``).
    """
    preset = TyreParams().slip_stiffness_load_sensitivity
    sim = cell.get('sim_options') or {}
    front, rear = sim.get('slip_stiffness_load_sensitivity') or (preset, preset)
    return dict(slip_stiffness_ratio=cell.get('slip_stiffness_ratio', 1.0),
                slip_stiffness_ratio_sd=0.2, slip_load_exponent_front=1.0 + front,
                slip_load_exponent_rear=1.0 + rear, rolling_radius_deflection_share=sim.get(
                    'rolling_radius_deflection_share', ROLLING_RADIUS_DEFLECTION_SHARE))


def envelope(seeds: int, only: Optional[list[str]],
             settings: Optional[EstimatorSettings] = None,
             tyre_ratio: Optional[float] = None, per_seed: bool = False, *,
             sim_options: Optional[dict[str, Any]] = None, declare_tyres: bool = False) -> int:
    """
    Print the envelope table on this simulator (estimator ``settings``: the defaults).

    ``tyre_ratio``: the simulator's front/rear slip stiffness ratio in every cell that does
    not set its own (the blind truth's tyres have 1.5); ``sim_options``: simulator
    parameters of every cell beside its own (``slip_stiffness_load_sensitivity``: the blind
    truth's tyres grow as F_z^0.8 and F_z^0.65, p_k -0.2 and -0.35;
    ``rolling_radius_deflection_share``: its rolling radii are constant, 0).
    ``declare_tyres``: every cell's configuration declares its simulated tyres
    (:func:`declared_tyres`) beside what the cell declares itself.
    """
    print(f'{seeds} seeds per cell; steady-phase p95 |error|, median / 90th percentile over '
          'seeds; cov = 2-sigma coverage over all steady rows; NEES of the share (mean over '
          'seeds)\n')
    if tyre_ratio is not None:
        print(f'simulated tyres: front/rear slip stiffness ratio {tyre_ratio} where a cell sets '
              'none\n')
    if sim_options:
        print(f'simulator parameters where a cell sets none: {sim_options}\n')
    if declare_tyres:
        print('every configuration declares its simulated tyres: ratio to 20 %, load '
              'exponents 1 + p_k\n')
    if settings is not None:
        changed = {f.name: getattr(settings, f.name) for f in dataclasses.fields(settings)
                   if getattr(settings, f.name) != f.default}
        print(f'estimator settings changed: {changed}\n')
    rows: Optional[list[str]] = [] if per_seed else None
    shares: dict[str, list[float]] = {}
    print('| cell | bf_share | alpha | hsf_100 mm | pitch deg | cov share | cov pitch | '
          'NEES share | std share | NEES pitch | std pitch deg |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    for name, cell in ENVELOPE.items():
        if only and name not in only:
            continue
        if tyre_ratio is not None:
            cell = dict(cell, slip_stiffness_ratio=cell.get('slip_stiffness_ratio', tyre_ratio))
        if sim_options:
            cell = dict(cell, sim_options={**sim_options, **cell.get('sim_options', {})})
        if declare_tyres:
            cell = dict(cell, declared={**declared_tyres(cell), **cell.get('declared', {})})
        try:
            row = envelope_cell(cell, seeds, settings, rows, name, shares=shares)
        except (ParameterError, ManoeuvreError) as err:   # the other cells still run
            row = f'not run: {err}'
        print(f'| {name} | {row} |')
        sys.stdout.flush()
    pairs = rate_pairs(shares)
    if pairs:
        print('\n'.join(pairs))
    if per_seed:
        print('\n| cell | seed | share p95 | share mean error | radar scale % | radius front / '
              'rear % | accel bias m/s^2 | brake gain front / rear % |')
        print('|---|---|---|---|---|---|---|---|')
        print('\n'.join(rows))
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description='accuracy and consistency of the estimator '
                                     'over seeded simulated runs')
    parser.add_argument('runs', nargs='?', type=int, default=None,
                        help='seeds per case of the accuracy report (default 50)')
    parser.add_argument('--envelope', action='store_true',
                        help='the operating envelope of issue 13 instead')
    parser.add_argument('--seeds', type=int, default=6, help='seeds per envelope cell')
    parser.add_argument('--only', nargs='*', default=None, help='envelope cells to run')
    parser.add_argument('--set', nargs='*', action='extend', default=[], metavar='NAME=VALUE',
                        help='estimator settings other than the defaults (envelope)')
    parser.add_argument('--per-seed', action='store_true',
                        help='also print each seed\'s share error beside the run\'s '
                        'constant sensor errors (envelope)')
    parser.add_argument('--tyre-ratio', type=float, default=None, metavar='R',
                        help='front/rear slip stiffness ratio of the simulated tyres in the '
                        'cells that set none (envelope; the blind truth\'s: 1.5)')
    parser.add_argument('--tyre-load-sensitivity', type=float, nargs=2, default=None,
                        metavar=('P_F', 'P_R'), help='front and rear p_k of the simulated '
                        'tyres in the cells that set none (envelope; like the blind '
                        'truth\'s: -0.2 -0.35)')
    parser.add_argument('--constant-radii', action='store_true',
                        help='the simulated tyres roll on constant radii, as the blind '
                        'truth\'s (envelope)')
    parser.add_argument('--declare-tyres', action='store_true',
                        help='every configuration declares its simulated tyres (ratio to '
                        '20 %%, load exponents; envelope)')
    args = parser.parse_args()
    if args.envelope:
        unknown = sorted(set(args.only or ()) - set(ENVELOPE))
        if unknown:
            parser.error(f'unknown cell(s): {", ".join(unknown)}')
        try:
            changes = {k: float(v) for k, v in (item.split('=', 1) for item in args.set)}
            settings = (EstimatorSettings.from_mapping(changes, strict=True)
                        if changes else None)
        except (ValueError, ParameterError) as err:
            parser.error(f'--set: {err}')
        sim_options: dict[str, Any] = {}
        if args.tyre_load_sensitivity:
            sim_options['slip_stiffness_load_sensitivity'] = tuple(args.tyre_load_sensitivity)
        if args.constant_radii:
            sim_options['rolling_radius_deflection_share'] = 0.0
        try:
            SimParams(**sim_options)
        except ParameterError as err:
            parser.error(f'--tyre-load-sensitivity: {err}')
        return envelope(args.seeds, args.only, settings, args.tyre_ratio, args.per_seed,
                        sim_options=sim_options, declare_tyres=args.declare_tyres)
    seeds = 50 if args.runs is None else args.runs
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
