"""The filter's schedule is a time, not a count of ticks (issue 13, item 4)."""

import math

import numpy as np
import pytest

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.estimator import EstimatorSettings, PitchEstimator
from tractor_pitch_ros.core.measurements import (
    BrakeTorqueSample, GroundSpeedSample, ImuSample, WheelTorqueSample)
from tractor_pitch_ros.core.models.base import SampleInterval
from tractor_pitch_ros.core.params import GRAVITY_M_S2

PARAMS = load_params()


def braking_run(imu_hz, other_hz, duration_s=3.0, seed=0, jitter_s=0.0):
    """Build a straight run from 15 m/s braking at 0.3 g from 1 s, in stamp order."""
    rng = np.random.default_rng(seed)
    out = []

    def speed(t):
        on = min(max((t - 1.0) / 0.3, 0.0), 1.0)
        late = max(t - 1.3, 0.0)
        ramp = min(max(t - 1.0, 0.0), 0.3)
        return 15.0 - 0.3 * GRAVITY_M_S2 * (ramp ** 2 / 0.6 + late), on

    for role, hz in (('imu', imu_hz), ('brake', other_hz), ('wheel', other_hz),
                     ('radar', other_hz / 2.5)):
        for k in range(1, int(duration_s * hz) + 1):
            t = k / hz + (jitter_s * rng.uniform(-1, 1) if role != 'imu' else 0.0)
            v, on = speed(t)
            if role == 'imu':
                out.append(ImuSample(t, -0.3 * GRAVITY_M_S2 * on + 0.02 * rng.standard_normal(),
                                     0.002 * rng.standard_normal(), math.nan))
            elif role == 'brake':
                rear = 540.0 * on
                torque = np.array([rear / 4, rear / 4, rear / 2, rear / 2])
                out.append(BrakeTorqueSample(t, torque * (1 + 0.01 * rng.standard_normal(4))))
            elif role == 'wheel':
                spin = np.array([v * 1.009 / 0.45] * 2 + [v / 0.66] * 2)
                out.append(WheelTorqueSample(t, np.full(4, np.nan),
                                             spin + 0.01 * rng.standard_normal(4)))
            else:
                out.append(GroundSpeedSample(t, v + 0.02 * rng.standard_normal()))
    return sorted(out, key=lambda s: s.stamp_s)


def run(samples, settings=None):
    estimator = PitchEstimator(PARAMS, settings)
    estimates = [e for e in map(estimator.process, samples) if e is not None]
    return estimator, estimates


@pytest.mark.parametrize('imu_hz', [500.0, 250.0, 100.0])
def test_the_covariance_updates_at_the_same_rate_in_seconds_at_every_imu_rate(imu_hz):
    estimator, _ = run(braking_run(imu_hz, 50.0, duration_s=2.0))
    # 0.01 s: one update per 10 ms from the first tick on, whatever the IMU rate.
    assert estimator.covariance_updates == pytest.approx(
        2.0 / EstimatorSettings().covariance_period_s, abs=1)


def test_the_same_settings_give_the_same_split_at_bus_rates():
    # The synthetic body does not pitch (its gyro reads 0 while braking at 0.3 g), which the
    # tyres' springs in the pitch dynamics explain only by B_f noise: over seeds 0-5 the bus
    # minus standard share is -0.010 +- 0.043 with them, -0.005 +- 0.016 with rigid tyres.
    # The scheduler's rates are what this checks: rigid tyres (on the simulator the tyre
    # model's bus and standard cells agree, docs/estimator.md).
    # One seed's bus minus standard share scatters by 0.02-0.024 (its share std is 0.09), so
    # the mean over 8 seeds is what is checked: -0.010 (this code; the code before the
    # compliance-given share of a force change -0.010 too).
    rigid = EstimatorSettings(tyre_dynamics=0)
    shares, stds = [], []
    for seed in range(8):
        late = [[e for e in run(braking_run(imu_hz, other_hz, seed=seed), rigid)[1]
                 if e.stamp_s > 2.5] for imu_hz, other_hz in ((500.0, 200.0), (100.0, 50.0))]
        shares.append([np.mean([e.bf_share for e in rows]) for rows in late])
        stds.append([np.mean([e.bf_share_std for e in rows]) for rows in late])
    standard, bus = np.array(shares).T
    assert np.mean(bus - standard) == pytest.approx(0.0, abs=0.02)
    np.testing.assert_allclose(np.array(stds)[:, 1], np.array(stds)[:, 0], rtol=0.5)


def test_arrival_order_across_topics_within_an_update_changes_nothing():
    samples = braking_run(500.0, 50.0, duration_s=2.0)
    # Deliver every non-IMU sample up to 8 ms late (after later IMU ticks), but before the
    # covariance update that assimilates it: the estimates are the same to the last bit.
    period = EstimatorSettings().covariance_period_s
    late = sorted(samples, key=lambda s: (s.stamp_s if isinstance(s, ImuSample) else
                                          math.ceil(s.stamp_s / period - 1e-9) * period
                                          - 1e-7))
    assert [type(s) for s in late] != [type(s) for s in samples]
    a = np.array([e.bf_share for e in run(samples)[1]])
    b = np.array([e.bf_share for e in run(late)[1]])
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a[~np.isnan(a)], b[~np.isnan(b)], rtol=0, atol=1e-12)


def test_jitter_of_the_other_topics_within_5_ms_moves_the_split_little():
    exact = run(braking_run(500.0, 50.0))[1]
    jittered = run(braking_run(500.0, 50.0, jitter_s=0.005))[1]
    a = np.mean([e.bf_share for e in exact if e.stamp_s > 2.5])
    b = np.mean([e.bf_share for e in jittered if e.stamp_s > 2.5])
    assert b == pytest.approx(a, abs=0.005)


@pytest.mark.parametrize('seed', [1, 2])
def test_arrival_up_to_50_ms_late_across_topics_moves_the_split_little(seed):
    # Every non-IMU sample delivered 0-50 ms after its stamp (a bus, a bridge): after later
    # IMU ticks and covariance updates, the topics interleaved anew; each topic in its own
    # order, as DDS delivers one writer's samples. Each is assimilated at its age, none lost.
    rng = np.random.default_rng(seed)
    samples = braking_run(500.0, 50.0)
    arrival, last = {}, {}
    for sample in samples:
        kind = type(sample)
        delay = 0.0 if kind is ImuSample else rng.uniform(0.0, 0.05)
        last[kind] = arrival[id(sample)] = max(sample.stamp_s + delay, last.get(kind, 0.0))
    late = sorted(samples, key=lambda s: arrival[id(s)])
    assert [type(s) for s in late] != [type(s) for s in samples]
    exact_est, exact = run(samples)
    late_est, delayed = run(late)
    a = np.mean([e.bf_share for e in exact if e.stamp_s > 2.5])
    b = np.mean([e.bf_share for e in delayed if e.stamp_s > 2.5])
    std = np.mean([e.bf_share_std for e in exact if e.stamp_s > 2.5])
    # Measured: 0.007 (a seventh of the std): a sample assimilated late is moved back along
    # v' = -F/m, but the brake torques, random walks, are taken as they are now.
    assert b == pytest.approx(a, abs=0.2 * std)
    # Every sample taken (a last IMU tick after the last arrival), none stale or thinned.
    for estimator in (exact_est, late_est):
        estimator.process(ImuSample(3.1, 0.0, 0.0, math.nan))
    for role, inp in late_est.health().inputs.items():
        exact_inp = exact_est.health().inputs[role]
        assert inp.accepted + sum(inp.rejected.values()) == (
            exact_inp.accepted + sum(exact_inp.rejected.values())), role
        assert not {'stale', 'thinned'} & set(inp.rejected), role


@pytest.mark.parametrize('second_s, factor', [
    (1.02, 0.5 / 0.02),         # the measured interval
    (1.004, 0.5 / 0.004),
    (3.0, 0.5 / 0.02),          # after a gap longer than the correlation: nominal
    (0.5, 0.5 / 0.02),          # backwards (a replay): nominal
])
def test_a_model_error_is_correlated_over_the_time_between_samples(second_s, factor):
    spacing = SampleInterval(0.5, 50.0)
    assert spacing.factor(1.0) == pytest.approx(0.5 / 0.02)    # the first: nominal (50 Hz)
    assert spacing.factor(second_s) == pytest.approx(factor)


def test_a_loose_front_share_is_reported_weakly_observable_with_its_cause():
    estimator, estimates = run(braking_run(500.0, 50.0))
    settings = EstimatorSettings(weak_share_std=0.0)
    loose, _ = run(braking_run(500.0, 50.0), settings)
    said = loose.health().weakly_observable
    assert len(said) == 1 and said[0].startswith('front share weakly observable (std ')
    assert said[0].endswith('unknown')
    assert loose.health().ok == estimator.health().ok


def test_a_declared_tyre_ratio_is_named_with_its_uncertainty_when_the_share_is_loose():
    settings = EstimatorSettings(weak_share_std=0.0, slip_stiffness_ratio=1.5,
                                 slip_stiffness_ratio_sd=0.2)
    loose, _ = run(braking_run(500.0, 50.0), settings)
    said = loose.health().weakly_observable
    assert len(said) == 1
    assert said[0].endswith('front/rear slip stiffness ratio declared to only 20 %')
