"""
Fast unit tests of the estimator.

Settings, bad data, time resets, gating, covariance, undefined alpha before braking,
observability fallback, staleness and determinism.

The inputs are synthetic (a tractor rolling at constant speed, then braking at a constant
rate) so that these tests need neither the simulator nor a bag.
"""

import math
import re

import numpy as np
import pytest

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.estimator import (
    CSV_COLUMNS, EstimatorSettings, PitchEstimator, ROLE_ORDER)
from tractor_pitch_ros.core.measurements import (
    BrakeTorqueSample, GroundSpeedSample, ImuSample, WheelSlipSample, WheelTorqueSample)
from tractor_pitch_ros.core.params import GRAVITY_M_S2

PARAMS = load_params()


def quiet_ticks(after_s, count=round(EstimatorSettings().covariance_period_s / 0.002)):
    """IMU samples at rest every 2 ms after ``after_s``: enough to reach a covariance update."""
    return [ImuSample(after_s + 0.002 * k, 0.0, 0.0, math.nan) for k in range(1, count + 1)]


def synthetic(duration_s=3.0, brake_from_s=1.0, decel_g=0.3, seed=0, radar=True,
              brakes=True, wheels=True):
    """Build the samples of a straight run: 15 m/s, braking from ``brake_from_s`` (seeded)."""
    rng = np.random.default_rng(seed)
    out = []
    v = 15.0
    for k in range(1, int(duration_s * 500) + 1):
        t = k * 0.002
        on = min(max((t - brake_from_s) / 0.3, 0.0), 1.0)
        a = decel_g * GRAVITY_M_S2 * on
        v -= a * 0.002
        if brakes and k % 5 == 0:
            rear = 900.0 * decel_g / 0.5 * on
            torque = np.array([rear / 4, rear / 4, rear / 2, rear / 2])
            out.append(BrakeTorqueSample(t, torque * (1 + 0.01 * rng.standard_normal(4))))
        if wheels and k % 5 == 0:
            spin = np.array([v * 1.009 / 0.45] * 2 + [v / 0.66] * 2)
            out.append(WheelTorqueSample(t, np.full(4, np.nan),
                                         spin + 0.01 * rng.standard_normal(4)))
        if radar and k % 10 == 0:
            out.append(GroundSpeedSample(t, v + 0.02 * rng.standard_normal()))
        out.append(ImuSample(t, -a + 0.02 * rng.standard_normal(),
                             0.002 * rng.standard_normal(), math.nan))
    return out


def run(estimator, samples):
    return [e for e in (estimator.process(s) for s in samples) if e is not None]


def test_settings_reject_a_value_out_of_range():
    with pytest.raises(ParameterError, match='gate_probability'):
        EstimatorSettings(gate_probability=2.0)


def test_settings_from_mapping_ignore_vehicle_parameters_and_coerce_numbers():
    settings = EstimatorSettings.from_mapping({'mass_kg': 2500.0, 'accel_noise_m_s2': 1,
                                               'gate_max_consecutive': 7.0})
    assert settings.accel_noise_m_s2 == 1.0
    assert settings.gate_max_consecutive == 7
    with pytest.raises(ParameterError, match='unknown estimator setting'):
        EstimatorSettings.from_mapping({'mass_kg': 1.0}, strict=True)


@pytest.mark.parametrize('value', [0.5, math.nan, math.inf])
def test_an_integer_setting_given_a_fraction_is_refused_not_truncated(value):
    # tyre_dynamics: 0.5 in a YAML was read as 0 (the tyre model silently off).
    with pytest.raises(ParameterError, match=r'tyre_dynamics must be an integer'):
        EstimatorSettings.from_mapping({'tyre_dynamics': value})


def test_one_estimate_per_imu_sample_with_the_shared_columns():
    samples = synthetic(duration_s=0.5)
    estimates = run(PitchEstimator(PARAMS), samples)
    assert len(estimates) == sum(isinstance(s, ImuSample) for s in samples)
    row = estimates[-1].as_row()
    for column in CSV_COLUMNS:
        assert column in row
        if column != 'time_s':
            assert column + '_std' in row


@pytest.mark.parametrize('bad', [
    ImuSample(0.301, math.nan, 0.0, math.nan),
    ImuSample(0.301, 0.0, math.inf, math.nan),
    BrakeTorqueSample(0.301, np.array([math.inf, 1.0, 1.0, 1.0])),
    GroundSpeedSample(0.301, math.nan),
    WheelTorqueSample(0.301, np.full(4, np.nan), np.array([1.0, math.inf, 1.0, 1.0])),
])
def test_non_finite_samples_are_rejected_and_counted_never_raised(bad):
    estimator = PitchEstimator(PARAMS)
    samples = synthetic(duration_s=0.6)
    cut = next(i for i, s in enumerate(samples) if s.stamp_s > 0.3)
    estimates = run(estimator, samples[:cut] + [bad] + samples[cut:])
    health = estimator.health()
    role = {ImuSample: 'imu', BrakeTorqueSample: 'brake_torque',
            GroundSpeedSample: 'ground_speed', WheelTorqueSample: 'wheel_torque'}[type(bad)]
    assert health.inputs[role].rejected.get('not_finite', 0) == 1
    assert all(np.isfinite(e.pitch_pred_deg) for e in estimates)
    assert np.all(np.isfinite(estimator.x))


def test_out_of_range_values_are_rejected():
    estimator = PitchEstimator(PARAMS)
    extra = [ImuSample(0.5, 500.0, 0.0, math.nan), GroundSpeedSample(0.5, 400.0)]
    extra += quiet_ticks(0.5)
    run(estimator, synthetic(duration_s=0.2) + extra)
    health = estimator.health()
    assert health.inputs['imu'].rejected['out_of_range'] == 1
    assert health.inputs['ground_speed'].rejected['out_of_range'] == 1


@pytest.mark.parametrize('sample, role, reason', [
    (BrakeTorqueSample(0.5, np.full(4, np.nan)), 'brake_torque', 'no_value'),
    (WheelTorqueSample(0.5, np.full(4, np.nan), np.full(4, np.nan)), 'wheel_torque',
     'no_value'),
    # Wheel speeds without hub torques at a standstill: nothing to update, not a gated row.
    (WheelTorqueSample(0.5, np.full(4, np.nan), np.zeros(4)), 'wheel_torque',
     'below_minimum_speed'),
])
def test_a_sample_that_gives_no_row_is_rejected_with_its_reason(sample, role, reason):
    estimator = PitchEstimator(PARAMS)
    run(estimator, quiet_ticks(0.0) + [sample] + quiet_ticks(0.5))
    inp = estimator.health().inputs[role]
    assert (inp.accepted, inp.rejected) == (0, {reason: 1})


def test_time_going_backwards_resets_the_filter_cleanly_and_says_so():
    estimator = PitchEstimator(PARAMS)
    samples = synthetic(duration_s=1.0)
    first = run(estimator, samples)
    again = run(estimator, samples)          # the bag replayed from its start
    health = estimator.health()
    assert health.resets == 1
    assert 'backwards' in health.last_reset_reason
    assert len(again) == len(first)
    # A reset filter starts from its priors: the replay gives the same estimates again.
    np.testing.assert_allclose([e.pitch_pred_deg for e in again],
                               [e.pitch_pred_deg for e in first])


def test_a_duplicate_imu_stamp_is_rejected_not_reset():
    estimator = PitchEstimator(PARAMS)
    samples = synthetic(duration_s=0.2)
    last_imu = [s for s in samples if isinstance(s, ImuSample)][-1]
    run(estimator, samples + [last_imu])
    health = estimator.health()
    assert health.resets == 0
    assert health.inputs['imu'].rejected['duplicate_stamp'] == 1


def test_covariance_stays_symmetric_positive_definite_through_braking():
    estimator = PitchEstimator(PARAMS)
    for sample in synthetic(duration_s=3.0, seed=3):
        if estimator.process(sample) is not None and round(sample.stamp_s * 500) % 50 == 0:
            np.testing.assert_array_equal(estimator.P, estimator.P.T)
            assert np.linalg.eigvalsh(estimator.P).min() > 0.0
    assert math.isfinite(estimator.health().covariance_condition)


def test_alpha_and_gamma_are_undefined_before_braking_and_defined_once_it_acts():
    estimates = run(PitchEstimator(PARAMS), synthetic(duration_s=2.5, brake_from_s=1.0))
    before = [e for e in estimates if 0.5 < e.stamp_s < 0.95]
    assert all(e.regime == 'coasting' and not e.alpha_defined for e in before)
    assert all(math.isnan(e.alpha) and math.isnan(e.alpha_std) for e in before)
    assert all(math.isnan(e.gamma_deg) and math.isnan(e.hsf_100_m) for e in before)
    assert all(math.isfinite(e.pitch_pred_deg) for e in before)
    late = [e for e in estimates if e.stamp_s > 2.0]
    assert all(e.regime == 'braking' and e.alpha_defined for e in late)
    assert all(math.isfinite(e.alpha) and e.alpha_std > 0.0 for e in late)


def test_an_outlier_is_gated_on_its_innovation():
    estimator = PitchEstimator(PARAMS)
    samples = synthetic(duration_s=1.0)
    run(estimator, samples[:-40] + [GroundSpeedSample(0.93, 25.0)] + samples[-40:])
    assert estimator.health().inputs['ground_speed'].rejected['innovation_gate'] == 1
    assert abs(estimator.x[0] - 15.0) < 0.2


def test_missing_inputs_are_reported_unobservable_with_growing_uncertainty():
    estimator = PitchEstimator(PARAMS)
    estimates = run(estimator, synthetic(duration_s=2.0, radar=False, brakes=False,
                                         wheels=False))
    health = estimator.health()
    assert 'alpha (no brake torque)' in health.unobservable
    assert 'ground speed' in health.unobservable
    assert not health.ok
    assert health.inputs['brake_torque'].stale
    # Speed rests on the prior plus the integrated accelerometer: its std only grows.
    v_std = [estimator.health().state['v'][1]]
    for e in synthetic(duration_s=2.5, radar=False, brakes=False, wheels=False)[-200:]:
        estimator.process(e)
    v_std.append(estimator.health().state['v'][1])
    assert v_std[1] >= v_std[0] > 1.0
    assert all(math.isnan(e.alpha) for e in estimates)


def test_a_sensor_that_stops_is_detected_as_stale():
    estimator = PitchEstimator(PARAMS)
    samples = synthetic(duration_s=1.0)
    kept = [s for s in samples if not (isinstance(s, BrakeTorqueSample) and s.stamp_s > 0.5)]
    run(estimator, kept)
    health = estimator.health()
    assert health.inputs['brake_torque'].stale
    assert not health.inputs['imu'].stale


def test_estimates_do_not_depend_on_the_arrival_order_within_a_tick():
    samples = synthetic(duration_s=1.5, seed=5)
    # Deliver each tick's non-IMU samples in reverse role order, as DDS might.
    shuffled, group = [], []
    for s in samples:
        if isinstance(s, ImuSample):
            shuffled += group[::-1] + [s]
            group = []
        else:
            group.append(s)
    a = run(PitchEstimator(PARAMS), samples)
    b = run(PitchEstimator(PARAMS), shuffled)
    np.testing.assert_array_equal([e.bf_share for e in a], [e.bf_share for e in b])
    np.testing.assert_array_equal([e.pitch_pred_deg for e in a], [e.pitch_pred_deg for e in b])
    assert ROLE_ORDER[-1] == 'imu'


def test_a_late_sample_is_assimilated_at_the_next_tick_and_counted():
    estimator = PitchEstimator(PARAMS)
    samples = synthetic(duration_s=0.5)
    late = [GroundSpeedSample(0.49, 15.0)] + quiet_ticks(0.5)
    run(estimator, samples + late)
    health = estimator.health()
    assert health.inputs['ground_speed'].late == 1
    run(estimator, [GroundSpeedSample(0.1, 15.0)])
    assert estimator.health().inputs['ground_speed'].rejected['stale'] == 1


def test_hub_transducers_without_an_imu_tick_and_report_the_pitch_unobservable():
    estimator = PitchEstimator(PARAMS)
    samples = []
    for k in range(1, 501):
        t = k * 0.002
        samples.append(WheelTorqueSample(t, np.array([-100.0, -100.0, 150.0, 150.0]),
                                         np.array([34.0, 34.0, 22.7, 22.7])))
        if k % 5 == 0:
            samples.append(GroundSpeedSample(t, 15.0))
    estimates = run(estimator, samples)
    assert len(estimates) == 500
    health = estimator.health()
    assert 'pitch' in health.unobservable
    assert health.sensor_set.startswith('hub transducers')
    assert estimates[-1].pitch_deg_std > estimates[10].pitch_deg_std * 0.99


def test_every_rejection_reason_is_snake_case_like_the_contracts():
    estimator = PitchEstimator(PARAMS)
    samples = synthetic(duration_s=1.5)
    bad = [ImuSample(0.3011, math.nan, 0.0, math.nan), ImuSample(0.3013, 500.0, 0.0, math.nan),
           GroundSpeedSample(0.3015, 400.0), GroundSpeedSample(0.3017, 40.0),
           BrakeTorqueSample(0.3019, np.full(4, np.nan)), ImuSample(math.nan, 0.0, 0.0, 0.0),
           WheelSlipSample(0.3021, np.full(4, -0.05))]
    cut = next(i for i, s in enumerate(samples) if s.stamp_s > 0.3)
    samples = samples[:cut] + bad + samples[cut:]
    tick = next(i for i in range(cut + 30, len(samples)) if isinstance(samples[i], ImuSample))
    samples.insert(tick + 1, ImuSample(samples[tick].stamp_s, 0.0, 0.0, math.nan))  # again
    samples.append(GroundSpeedSample(0.5, 15.0))                    # too old: stale
    run(estimator, samples)
    reasons = {reason for health in estimator.health().inputs.values()
               for reason in health.rejected}
    assert reasons >= {'not_finite', 'out_of_range', 'innovation_gate', 'no_value',
                       'bad_stamp', 'stale', 'redundant', 'duplicate_stamp'}
    assert all(re.fullmatch('[a-z]+(_[a-z]+)*', reason) for reason in reasons), reasons
