"""
Accuracy and consistency of the estimator against the simulator's truth (issue 4).

The simulated paper manoeuvres (4x4, brakes on the hubs, -0.5 g and -0.3 g; a traction run;
a 4x2 run) with the standard error profile go through a real bag and the contract decoders.
Errors are the 95th percentile of |estimate - truth| over the steady braking phase. The
bands are the issue's where they are reachable with this error budget, otherwise the
reachable ones derived in ``docs/estimator.md`` ("Observability and the reachable bands").
``bench/report_accuracy.py`` is the full-size version (50 seeds per case); it is imported
here so that both measure the same way. Every test here simulates, so all are slow.
"""

import functools
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))
import report_accuracy as report  # noqa: E402 - the bench script's evaluation

from tractor_pitch_ros.core.settings import EstimatorSettings  # noqa: E402

# Reachable 95 % bands (docs/estimator.md): production, then instrumented. Alpha as
# (absolute, relative to the truth), whichever is larger.
REACHABLE = {
    'production': {'bf_share': 0.07, 'alpha': (0.25, 0.25), 'hsf_100_m': 0.035,
                   'pitch_deg': 0.15, 'pitch_pred_deg': 0.15},
    'instrumented': {'bf_share': 0.01, 'alpha': (0.15, 0.15), 'hsf_100_m': 0.008,
                     'pitch_deg': 0.03, 'pitch_pred_deg': 0.06},
}


@functools.lru_cache(maxsize=None)
def case(sensors, manoeuvre, accel_g, seed, driveline='4x4', settings=None):
    return report.run_case(sensors, manoeuvre, accel_g, seed, driveline, settings=settings)


def e95(run, name):
    return float(np.nanpercentile(np.abs(run.errors[name]), 95))


def band(sensors, name, truth_mean):
    value = REACHABLE[sensors][name]
    if isinstance(value, tuple):
        return max(value[0], value[1] * abs(truth_mean))
    return value


@pytest.mark.slow
@pytest.mark.parametrize('sensors', ['production', 'instrumented'])
@pytest.mark.parametrize('accel_g', [-0.5, -0.3])
def test_steady_braking_estimates_lie_within_the_reachable_bands(sensors, accel_g):
    run = case(sensors, 'brake', accel_g, 1)
    for name, _ in report.QUANTITIES:
        limit = band(sensors, name, run.truth_mean[name])
        assert e95(run, name) <= limit, f'{name}: e95 {e95(run, name):.4f} > {limit}'


@pytest.mark.slow
@pytest.mark.parametrize('accel_g', [-0.5, -0.3])
def test_hub_transducers_meet_the_issue_bands_of_split_line_and_pitch(accel_g):
    run = case('instrumented', 'brake', accel_g, 2)
    assert e95(run, 'bf_share') <= 0.01
    assert e95(run, 'hsf_100_m') <= 0.008
    assert e95(run, 'pitch_deg') <= 0.02


@pytest.mark.slow
def test_the_4x4_split_moves_forward_with_the_deceleration_as_in_the_paper():
    # Section 4.2: the front force exceeds the rear one, more so at -0.5 g; hence h_sf for
    # 100 % is lower at -0.5 g (350 mm) than at -0.3 g (387.7 mm).
    strong, mild = case('production', 'brake', -0.5, 1), case('production', 'brake', -0.3, 1)
    strong_share, mild_share = (run.truth_mean['bf_share'] + float(np.nanmean(
        run.errors['bf_share'])) for run in (strong, mild))
    assert strong_share > mild_share > 0.5


@pytest.mark.slow
def test_traction_run_estimates_the_anti_lift_line():
    run = case('production', 'traction', 0.2, 1)
    assert run.truth_mean['bf_share'] == pytest.approx(0.49, abs=0.1)
    assert e95(run, 'bf_share') <= 0.07
    assert e95(run, 'hsf_100_m') <= 0.06
    assert e95(run, 'pitch_deg') <= 0.10
    assert math.isnan(run.truth_mean['alpha'])      # no brake: alpha undefined


@pytest.mark.slow
@pytest.mark.parametrize('sensors', ['production', 'instrumented'])
def test_4x2_run_has_alpha_zero_and_the_statically_determined_split(sensors):
    run = case(sensors, 'brake', -0.5, 1, '4x2')
    assert np.nanmax(np.abs(run.errors['alpha'])) == 0.0
    assert e95(run, 'bf_share') <= (0.03 if sensors == 'production' else 0.015)
    # The 4x2 line is 1.7 m per unit of share at this split: the brake gains set its band.
    assert e95(run, 'hsf_100_m') <= (0.05 if sensors == 'production' else 0.025)


@pytest.mark.slow
@pytest.mark.parametrize('ratio_sd', [0.0, None])
def test_reported_std_are_consistent_with_the_errors_over_seeded_runs(ratio_sd):
    # Four runs are four independent samples (a run's errors are strongly correlated): the
    # mean NEES must lie in the chi-square band of four runs; coverage is checked loosely
    # here and reported over 50 runs by bench/report_accuracy.py (docs/estimator.md).
    # With the slip stiffness ratio known exactly (sd 0) the std are the filter's own; the
    # default sd of an undeclared pair of tyres (0.4) adds what a ratio other than the
    # declared one would shift, so on these tyres (ratio 1, the declared one) the split's
    # std are conservative: NEES at most the band's top (the body pitch's too: it leans on
    # the split through the pitch model). The pitch's std carry the pitch stiffnesses'
    # uncertainty (seeds 1-4: pitch NEES 0.76, 1.66 without it).
    settings = None if ratio_sd is None else EstimatorSettings(slip_stiffness_ratio_sd=ratio_sd)
    runs = [case('production', 'brake', -0.5, seed, settings=settings) for seed in range(1, 5)]
    summary = report.summarise('production', runs)
    for name in ('bf_share', 'hsf_100_m', 'pitch_deg', 'pitch_pred_deg'):
        q = summary[name]
        low = q['nees_low'] if settings is not None else 0.0
        assert low <= q['nees'] <= q['nees_high'], f'{name}: NEES {q["nees"]:.2f}'
        assert q['cover2'] >= 0.75, f'{name}: 2-std coverage {q["cover2"]:.2f}'
    assert 0.02 < summary['nis']['per_dof'] < 2.0


def share_nees(run) -> float:
    return float(np.nanmean((run.errors['bf_share'] / run.stds['bf_share']) ** 2))


@pytest.mark.slow
@pytest.mark.parametrize('accel_g', [-0.5, -0.3])
@pytest.mark.parametrize('ratio', [0.6, 1.6])
def test_the_share_std_covers_a_front_rear_slip_stiffness_ratio_nobody_declared(ratio, accel_g):
    # Issue 13: without hub transducers the 4x4 split rests on the ratio of the front and
    # rear slip compliances. Tyres with another ratio than the declared one (1) shift the
    # split (by 0.10-0.13 at 0.6); the reported std must cover it (before: NEES 9-11 at 0.6,
    # the prior tied the compliances within 10 % and nothing else carried the ratio), and
    # the health says why it is large.
    run = report.run_case('production', 'brake', accel_g, 1, slip_stiffness_ratio=ratio)
    assert share_nees(run) <= 1.5
    assert run.health.weakly_observable
    assert 'front/rear slip stiffness ratio unknown' in run.health.weakly_observable[0]


@pytest.mark.slow
def test_the_body_pitch_std_carries_the_split_an_undeclared_ratio_moves():
    # The body pitch leans on the pitch model, fed by the split, which rests on the
    # front/rear slip stiffness ratio: the ratio's B_f term reaches the pitch along their
    # posterior correlation. Ratio 0.6, seeds 0-3: pitch NEES 0.40, 1.26 without it.
    nees = {}
    for sd in (None, 0.0):
        settings = None if sd is None else EstimatorSettings(slip_stiffness_ratio_sd=sd)
        runs = [report.run_case('production', 'brake', -0.5, seed, slip_stiffness_ratio=0.6,
                                settings=settings) for seed in range(4)]
        nees[sd] = np.mean([pitch_nees(run) for run in runs])
    assert nees[None] <= 0.6 and nees[0.0] >= 1.0


@pytest.mark.slow
def test_a_declared_slip_stiffness_ratio_makes_the_share_accurate_again():
    known = EstimatorSettings(slip_stiffness_ratio=0.6, slip_stiffness_ratio_sd=0.1)
    unknown = report.run_case('production', 'brake', -0.5, 1, slip_stiffness_ratio=0.6)
    declared = report.run_case('production', 'brake', -0.5, 1, slip_stiffness_ratio=0.6,
                               settings=known)
    assert e95(declared, 'bf_share') < 0.6 * e95(unknown, 'bf_share')
    assert e95(declared, 'bf_share') <= 0.07
    assert share_nees(declared) <= 1.5


@pytest.mark.slow
def test_declared_load_exponents_take_the_load_transfer_out_of_the_declared_ratio():
    # Tyres whose slip stiffness grows less than the load (p_k -0.2 front, -0.35 rear, as
    # F_z^0.8 and F_z^0.65): under braking the front/rear ratio per unit load falls from its
    # static 1.5. Declaring the ratio alone leaves that in the split; declaring the
    # exponents too takes it out (noise-free sensors, -0.5 g, the slow 0.6 s build-up: mean
    # error +0.047 -> +0.014; the quick one adds the rigid-tyre pitch model's transient
    # error to both, +0.059 -> +0.035).
    runs = {}
    for name, exponents in (('ratio', {}), ('exponents', dict(
            slip_load_exponent_front=0.8, slip_load_exponent_rear=0.65))):
        settings = EstimatorSettings(slip_stiffness_ratio=1.5, slip_stiffness_ratio_sd=0.2,
                                     **exponents)
        runs[name] = report.run_case('production', 'brake', -0.5, 0, profile='noise-free',
                                     slip_stiffness_ratio=1.5,
                                     sim_options=dict(
                                         slip_stiffness_load_sensitivity=(-0.2, -0.35)),
                                     settings=settings, build_up_s=0.6)
    bias = {name: float(np.nanmean(run.errors['bf_share'])) for name, run in runs.items()}
    assert abs(bias['exponents']) < 0.5 * abs(bias['ratio'])
    assert e95(runs['exponents'], 'bf_share') < 0.8 * e95(runs['ratio'], 'bf_share')


@functools.lru_cache(maxsize=None)
def day_run(driveline, brakes):
    """Run the short stop-and-go day of test_stop_and_go (seed 4) through a bag, with truth."""
    import tempfile
    from tractor_pitch_ros.bag.writer import write_bag
    from tractor_pitch_ros.cli.analyze import bag_samples
    from tractor_pitch_ros.config import load_params
    from tractor_pitch_ros.core.estimator import PitchEstimator
    from tractor_pitch_ros.sim.manoeuvres import WorkingDay
    from tractor_pitch_ros.sim.run import run_scenario
    params = load_params().replace(driveline=driveline, brake_location=brakes)
    day = WorkingDay(minutes=1.0, events=4, brake_g=(-0.3, -0.5), traction_g=(0.1, 0.2),
                     speed_m_s=(6.0, 10.0))
    result = run_scenario(params, day, sensor_set='production', seed=4)
    with tempfile.TemporaryDirectory() as tmp:
        write_bag(Path(tmp) / 'bag', result.sensors)
        estimator = PitchEstimator(params)
        rows = [e for e in map(estimator.process, bag_samples(Path(tmp) / 'bag'))
                if e is not None]
    t = np.array([r.stamp_s for r in rows])
    truth = {k: np.interp(t, result.truth['time_s'], v) for k, v in result.truth.items()}
    return rows, t, truth


def phases(mask, t, skip_s):
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    return [r[t[r] >= t[r[0]] + skip_s] for r in
            (np.arange(a, b) for a, b in zip(edges[::2], edges[1::2]))
            if t[r[-1]] - t[r[0]] > 2.0 * skip_s]


@pytest.mark.slow
def test_a_4x2_front_axle_carries_no_force_while_coasting_after_a_pull_away():
    # The 4x2's undriven front wheels carry only their braking force: no phantom
    # circulating force after traction and standstill (it was +-700 N and -0.28 deg here).
    rows, t, truth = day_run('4x2', 'body')
    brake = truth['front_brake_nm'] + truth['rear_brake_nm']
    coast = (brake == 0) & (truth['drive_nm'] == 0) & (truth['speed_m_s'] > 1.0)
    front = np.array([r.braking_front_n for r in rows])
    pitch = np.array([r.pitch_deg for r in rows])
    share = np.array([r.bf_share for r in rows])
    windows = phases(coast, t, 0.5)
    assert len(windows) == 2
    for w in windows:
        assert np.abs(front[w]).mean() < 150.0
        assert np.abs(pitch[w] - truth['pitch_deg'][w]).mean() < 0.05
    for w in phases((brake > 0) & (truth['speed_m_s'] > 1.5), t, 0.8):
        assert np.nanmean(share[w]) == pytest.approx(truth['bf_share'][w].mean(), abs=0.03)


@pytest.mark.slow
def test_a_4x4_coasting_after_a_pull_away_shows_the_circulating_force():
    # The faster front wheels (lead 1.009) pull while the rear ones resist (Section 4.2);
    # a pull-away's low-speed slips no longer pass for rolling radius errors.
    rows, t, truth = day_run('4x4', 'hub')
    brake = truth['front_brake_nm'] + truth['rear_brake_nm']
    coast = (brake == 0) & (truth['drive_nm'] == 0) & (truth['speed_m_s'] > 1.0)
    front = np.array([r.braking_front_n for r in rows])
    for w in phases(coast, t, 0.5):
        assert front[w].mean() == pytest.approx(truth['B_f_n'][w].mean(), abs=150.0)


@pytest.mark.slow
@pytest.mark.parametrize('seed', [1, 2])
def test_the_imus_orientation_is_used_where_the_message_has_one(seed):
    # Production sensors with an AHRS (sensor set ahrs): the same run but for the IMU's
    # orientation pitch (bias 0.1 deg per run). Its row pins the absolute body pitch.
    without, with_ = case('production', 'brake', -0.5, seed), case('ahrs', 'brake', -0.5, seed)
    assert e95(with_, 'pitch_deg') <= 0.7 * e95(without, 'pitch_deg')
    assert np.nanmedian(with_.stds['pitch_deg']) < np.nanmedian(without.stds['pitch_deg'])
    assert e95(with_, 'bf_share') <= REACHABLE['production']['bf_share']


def pitch_nees(run) -> float:
    return float(np.nanmean((run.errors['pitch_deg'] / run.stds['pitch_deg']) ** 2))


@pytest.mark.slow
def test_the_pitch_std_carries_the_pitch_stiffnesses_uncertainty():
    # The filter's body pitch leans on the pitch model (Eqs. 25, 39), and with the IMU's
    # orientation so does the orientation bias it learns: over 8 seeds the pitch NEES is
    # 1.49 without the stiffnesses' uncertainty carried (seeds 3, 5, 6: 4.9, 2.9, 2.5) and
    # 0.50 with it (the slip stiffness ratio's term left out, as where the ratio is known).
    nees, worst = {}, {}
    for sd in (0.1, 0.0):
        settings = EstimatorSettings(pitch_stiffness_sd=sd, slip_stiffness_ratio_sd=0.0)
        runs = [case('ahrs', 'brake', -0.5, seed, settings=settings) for seed in range(8)]
        nees[sd] = np.mean([pitch_nees(run) for run in runs])
        worst[sd] = max(pitch_nees(run) for run in runs)
    assert nees[0.1] <= 1.5 and worst[0.1] <= 2.0
    assert nees[0.0] > 2.5 * nees[0.1] and worst[0.0] > 4.0
