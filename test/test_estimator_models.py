"""Each measurement model's Jacobian against central finite differences over a grid of states."""

import dataclasses
import math

import numpy as np
import pytest

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.ekf import GatedEKF, Rows
from tractor_pitch_ros.core.estimator import PitchEstimator
from tractor_pitch_ros.core.measurements import (
    BrakeTorqueSample, GroundSpeedSample, ImuSample, WheelSlipSample, WheelTorqueSample)
from tractor_pitch_ros.core.models import INPUT_MODELS, ROLE_ORDER
from tractor_pitch_ros.core.models.base import Prior, SensorFacts
from tractor_pitch_ros.core.models.pseudo import PseudoMeasurements
from tractor_pitch_ros.core.models.suspension_force import SuspensionForceSample
from tractor_pitch_ros.core.models.wheel_torque import WheelTorqueModel
from tractor_pitch_ros.core.settings import EstimatorSettings
from tractor_pitch_ros.core.state import (
    N_STATES, STATE, STATE_NAMES, X, prior_covariance, prior_mean)
from tractor_pitch_ros.core.models.wheel_slip import slip_model
from tractor_pitch_ros.core.vehicle import VehicleModel, axle_loads_n, slip_load_factor

SAMPLES = {
    'imu': ImuSample(1.0, -3.0, 0.01, 0.004),
    'brake_torque': BrakeTorqueSample(1.0, np.array([900.0, 1100.0, 2000.0, 2100.0])),
    'wheel_torque': WheelTorqueSample(1.0, np.array([-600.0, -640.0, -1500.0, -1450.0]),
                                      np.array([9.0, 9.1, 7.0, 7.05])),
    'wheel_slip': WheelSlipSample(1.0, np.array([-0.04, -0.05, -0.03, math.nan])),
    'ground_speed': GroundSpeedSample(1.0, 8.0),
    'front_suspension_force': SuspensionForceSample(1.0, 2500.0),
}
"""A sample of each role with every row present (the IMU with its orientation, one slip wheel
unmeasured)."""

INPUTS_WITHOUT_ROWS = ('front_suspension_force',)
"""Inputs of the process model, not measurements: their samples add no row of the update
(the actuator force drives the pitch dynamics; its terms are checked against the ODE by
central differences in ``test_suspension_force.py``)."""
ROW_MODELS = [m for m in INPUT_MODELS if m.role not in INPUTS_WITHOUT_ROWS]

SETUPS = [('4x4', 'hub'), ('4x2', 'hub'), ('4x4', 'body')]


WEIGHT_KN = VehicleModel.from_params(load_params()).mass_kg * 9.81 / 1000.0


def grid_of_states(count: int, seed: int) -> list[np.ndarray]:
    """
    Plausible states in internal units: rolling, braking or driving, errors of a few %.

    The total force stays within -0.5 g .. 0.8 g, where no axle load reaches its floor (5 %
    of the static load, below which the slip model holds the load constant).
    """
    rng = np.random.default_rng(seed)
    u = rng.uniform
    states = []
    for _ in range(count):
        x = np.zeros(N_STATES)
        x[X.v] = u(2.0, 20.0)
        x[X.F] = u(-0.5, 0.8) * WEIGHT_KN
        x[X.Fd] = u(-80.0, 80.0)
        x[X.Bf] = x[X.F] * u(0.2, 0.7)
        x[X.phi], x[X.dphi] = u(-10.0, 10.0), u(-30.0, 30.0)
        x[X.ba], x[X.bg] = u(-0.1, 0.1), u(-2.0, 2.0)
        x[[X.s, X.gf, X.gr, X.gwf, X.gwr, X.ef, X.er]] = u(-0.05, 0.05, 7)
        x[X.Mbf], x[X.Mbr] = u(0.0, 3.0), u(0.0, 5.0)
        x[[X.cf, X.cr]] = u(0.05, 0.2, 2)
        x[X.Md] = u(-0.5, 0.5)
        x[X.th], x[X.pe] = u(-20.0, 20.0), u(-2.0, 2.0)
        x[X.bo] = 1.5 * x[X.pe]         # no draw: the grid stays that of the other states
        states.append(x)
    return states


def model_rows(add, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, residuals) of the rows ``add(prior, rows)`` gives at ``x``."""
    ekf = GatedEKF(x.copy(), np.eye(N_STATES), 0.99999, 10)
    prior = Prior(x.tolist(), ekf, False, 5.0, lambda role: True)
    rows = Rows()
    add(prior, rows)
    h = np.zeros((len(rows), N_STATES))
    np.add.at(h, (rows.at_row, rows.at_col), rows.entries)
    return h, np.array(rows.resid)


AGED_TOLERANCE = {'wheel_torque': (0.03, 1e-3)}
"""
Looser tolerance of an aged sample's rows where the model's age correction is first order.

The wheel speeds of a sample ``age`` old are moved back along v' = -F/m with the Jacobian of
the prior, omega(t_s) = omega + (F/m) age d omega/dv: the term F (age/m) d^2 omega/(dv dF)
is left out of d h/d F (1.3 % of it on this grid at a 12 ms age, ~0.1 % at the 2 ms of
a tick).
"""


EXACT = (1e-5, 1e-7)
"""Relative tolerance, and absolute tolerance as a share of each row's largest entry."""


def assert_jacobian_matches(add, x: np.ndarray, tolerance: tuple[float, float] = EXACT
                            ) -> None:
    """Check the rows' H against -d(residual)/dx by central differences (resid = z - h(x))."""
    h, resid = model_rows(add, x)
    assert resid.size and np.isfinite(resid).all()
    rtol, share = tolerance
    atol = share * (1.0 + np.abs(h).max(axis=1))
    for j in range(N_STATES):
        step = 1e-5 * max(1.0, abs(x[j]))
        hi, lo = x.copy(), x.copy()
        hi[j] += step
        lo[j] -= step
        numeric = -(model_rows(add, hi)[1] - model_rows(add, lo)[1]) / (2.0 * step)
        assert (np.abs(h[:, j] - numeric) <= atol + rtol * np.abs(numeric)).all(), (
            f'd/d{STATE_NAMES[j]}: {h[:, j]} against {numeric}')


@pytest.mark.parametrize('driveline,brakes', SETUPS)
@pytest.mark.parametrize('model_class', ROW_MODELS, ids=[m.role for m in ROW_MODELS])
@pytest.mark.parametrize('age_s', [0.0, 0.012])
def test_input_model_jacobian(model_class, driveline, brakes, age_s):
    params = load_params().replace(driveline=driveline, brake_location=brakes)
    settings = EstimatorSettings()
    model = model_class(VehicleModel.from_params(params, 1.0 / 3.0), settings)
    sample = SAMPLES[model.role]

    def add(prior: Prior, rows: Rows) -> None:
        assert model.assimilate(sample, age_s, prior, SensorFacts(), rows) is None

    tolerance = AGED_TOLERANCE.get(model.role, EXACT) if age_s else EXACT
    for x in grid_of_states(12, seed=len(model.role)):
        assert_jacobian_matches(add, x, tolerance)


LOAD_SENSITIVE = dict(slip_load_exponent_front=0.8, slip_load_exponent_rear=0.65)
"""Tyres whose slip stiffness grows less than in proportion to the load (brush-like)."""


def load_sensitive_vehicle(**changes) -> VehicleModel:
    """Return the shipped tractor with :data:`LOAD_SENSITIVE` tyres."""
    return dataclasses.replace(
        VehicleModel.from_params(load_params().replace(**changes), 1.0 / 3.0), **LOAD_SENSITIVE)


@pytest.mark.parametrize('role', ['wheel_slip', 'wheel_torque'])
def test_slip_rows_of_load_sensitive_tyres_match_finite_differences(role):
    model = next(m for m in ROW_MODELS if m.role == role)(load_sensitive_vehicle(),
                                                          EstimatorSettings())

    def add(prior: Prior, rows: Rows) -> None:
        assert model.assimilate(SAMPLES[role], 0.0, prior, SensorFacts(), rows) is None

    for x in grid_of_states(12, seed=11):
        assert_jacobian_matches(add, x)


def test_a_load_sensitive_slip_stiffness_scales_the_compliance_with_the_load():
    # kappa_m = -c (F_z/F_z0)^(1-p) B / F_z + e - s + d F: at the static load (F = 0 cannot
    # carry a force, so compare the slip per unit force across exponents) the factor is 1,
    # under load transfer it is the power of the load ratio.
    proportional = VehicleModel.from_params(load_params(), 1.0 / 3.0)
    sensitive = load_sensitive_vehicle()
    x = grid_of_states(1, seed=5)[0]
    x[X.F], x[X.Bf] = -0.4 * WEIGHT_KN, -0.25 * WEIGHT_KN
    load_f, load_r = axle_loads_n(proportional, x[X.F])
    for front, load, static, exponent in (
            (True, load_f, proportional.static_load_front_n, 0.8),
            (False, load_r, proportional.static_load_rear_n, 0.65)):
        base = slip_model(proportional, x, front)[0]
        other = slip_model(sensitive, x, front)[0]
        offset = (x[X.ef if front else X.er] - x[X.s]
                  + (proportional.radius_shrink_front if front
                     else proportional.radius_shrink_rear) * x[X.F])
        np.testing.assert_allclose(other - offset, (base - offset)
                                   * (load / static) ** (1.0 - exponent), rtol=1e-12)
        assert slip_load_factor(sensitive, front, static) == pytest.approx(1.0)


def test_every_input_has_a_sample_here_and_the_row_less_ones_add_no_row():
    assert set(SAMPLES) == set(ROLE_ORDER)
    for model_class in INPUT_MODELS:
        if model_class.role in INPUTS_WITHOUT_ROWS:
            model = model_class(VehicleModel.from_params(load_params()), EstimatorSettings())
            h, _ = model_rows(lambda prior, rows: model.assimilate(
                SAMPLES[model.role], 0.0, prior, SensorFacts(), rows), grid_of_states(1, 0)[0])
            assert h.size == 0


@pytest.mark.parametrize('driveline,brakes', SETUPS)
@pytest.mark.parametrize('tyres', [False, True], ids=['rigid', 'tyre_dynamics'])
def test_pseudo_measurement_jacobian(driveline, brakes, tyres):
    params = load_params().replace(driveline=driveline, brake_location=brakes)
    pseudo = PseudoMeasurements(VehicleModel.from_params(params, 0.0, tyres),
                                EstimatorSettings())
    for x in grid_of_states(5, seed=7):
        assert_jacobian_matches(
            lambda prior, rows: pseudo.add_rows(prior.x, 0.01, True, True, rows), x)


def test_the_state_table_names_every_index_once():
    assert [getattr(X, spec.name) for spec in STATE] == list(range(N_STATES))
    assert len(set(STATE_NAMES)) == N_STATES
    assert all(spec.unit for spec in STATE) and all(spec.meaning for spec in STATE)


@pytest.mark.parametrize('ratio', [0.6, 1.0, 1.6])
def test_the_compliance_prior_follows_the_declared_slip_stiffness_ratio(ratio):
    # C_f / C_r = ratio: the prior compliances in the inverse ratio, their geometric mean the
    # configured one, their ratio uncertain by compliance_ratio_prior (relative, 1 sigma).
    settings = EstimatorSettings(slip_stiffness_ratio=ratio, compliance_ratio_prior=0.2)
    vehicle = VehicleModel.from_params(load_params())
    mean, cov = prior_mean(settings, vehicle), prior_covariance(settings, vehicle)
    assert mean[X.cf] / mean[X.cr] == pytest.approx(1.0 / ratio)
    assert math.sqrt(mean[X.cf] * mean[X.cr]) == pytest.approx(settings.compliance_mean)
    relative = np.zeros(N_STATES)
    relative[X.cf], relative[X.cr] = 1.0 / mean[X.cf], -1.0 / mean[X.cr]
    assert math.sqrt(relative @ cov @ relative) == pytest.approx(0.2)
    assert np.all(np.linalg.eigvalsh(cov) > 0.0)


def front_force_variance_added(build_up_s: float, settings: EstimatorSettings,
                               manoeuvre: bool = True) -> float:
    """B_f's variance (kN^2) a build-up of F from 0 to 12 kN over ``build_up_s`` adds."""
    runs = []
    for sd in (settings.front_share_build_up_sd, 0.0):
        # A quiet jerk model: the total force's own uncertainty would fill B_f's to its cap.
        estimator = PitchEstimator(load_params(), dataclasses.replace(
            settings, front_share_build_up_sd=sd, force_jerk_psd=1e-6))
        period = settings.covariance_period_s
        steps = round(build_up_s / period)
        estimator._t = estimator._t_cov = 0.0
        estimator._ekf.P[:] = 1e-6 * np.eye(N_STATES)    # well below every prior's cap
        for i in range(1, steps + 1):
            estimator._t = i * period
            estimator._active_until = estimator._t if manoeuvre else -math.inf
            estimator._ekf.x[X.F] = 12.0 * (i - 0.5) / steps     # the interval's middle
            estimator._fd_sum = 12.0 / steps
            estimator._predict_cov()
        runs.append(estimator._ekf.P[X.Bf, X.Bf])
    return runs[0] - runs[1]


def braking_state(cf: float, cr: float, total_kn: float, front_kn: float) -> list[float]:
    """Return a state (internal units) with the compliances and the total and front force."""
    x = [0.0] * N_STATES
    x[X.v], x[X.cf], x[X.cr], x[X.F], x[X.Bf] = 10.0, cf, cr, total_kn, front_kn
    return x


@pytest.mark.parametrize('sensitive', [False, True], ids=['proportional', 'load_sensitive'])
def test_the_front_share_of_a_change_keeps_the_geared_wheels_slip_difference(sensitive):
    # In 4x4 the front takes the share of a change of F that keeps u_f B_f - u_r B_r (the
    # slip difference, u = c g / F_z) as it is while the load transfers: integrated over a
    # -0.5 g build-up from a circulating state, the difference holds.
    model = load_sensitive_vehicle() if sensitive else VehicleModel.from_params(load_params())
    cf, cr = 0.09, 0.13
    x = braking_state(cf, cr, 0.0, 0.4)

    def difference(x: list[float]) -> float:
        load_f, load_r = axle_loads_n(model, x[X.F])
        return (cf * slip_load_factor(model, True, load_f) / load_f * x[X.Bf]
                - cr * slip_load_factor(model, False, load_r) / load_r * (x[X.F] - x[X.Bf]))

    start, steps = difference(x), 2000
    for _ in range(steps):
        step = 0.5 * WEIGHT_KN / steps
        half = list(x)
        half[X.F] += 0.5 * step
        half[X.Bf] += 0.5 * step * model.change_front_share(x)[0]
        x[X.Bf] += step * model.change_front_share(half)[0]
        x[X.F] += step
    np.testing.assert_allclose(difference(x), start, atol=1e-9 * x[X.Bf])
    share = x[X.Bf] / x[X.F]
    assert 0.55 < share < 0.8
    assert model.change_front_share(x)[0] > share     # the front takes more as it loads


def test_the_share_of_a_change_moves_with_the_compliances_as_its_derivatives_say():
    model = load_sensitive_vehicle()
    for total, front in ((0.0, 0.3), (-5.0, -3.0), (9.0, 6.5), (12.0, 8.0)):
        x = braking_state(0.09, 0.13, total, front)
        _share, d_cf, d_cr = model.change_front_share(x)
        for index, derivative in ((X.cf, d_cf), (X.cr, d_cr)):
            step = 1e-6
            up, down = list(x), list(x)
            up[index] += step
            down[index] -= step
            numeric = (model.change_front_share(up)[0]
                       - model.change_front_share(down)[0]) / (2.0 * step)
            np.testing.assert_allclose(derivative, numeric, rtol=1e-6)
        assert d_cf < 0.0 < d_cr    # a softer front takes less of the change


def test_in_4x2_a_change_splits_at_the_brake_ratio_whatever_the_compliances():
    model = VehicleModel.from_params(load_params().replace(driveline='4x2'))
    assert model.change_front_share(braking_state(0.05, 0.2, 10.0, 4.0)) == (
        model.nominal_front_share, 0.0, 0.0)


@pytest.mark.parametrize('build_up_s', [0.1, 0.3, 0.6, 1.2])
def test_a_build_up_leaves_the_front_force_uncertain_by_a_share_of_it_however_long(build_up_s):
    # The share of the force a manoeuvre builds up that goes to the front is uncertain by
    # front_share_build_up_sd, held over the build-up: B_f's variance grows by (sd F)^2 from
    # 0 to F whatever the duration. (Drawn afresh every covariance period, as outside a
    # manoeuvre, a 0.6 s build-up left its std half what a 0.15 s one did: the split pinned.)
    settings = EstimatorSettings()
    added = front_force_variance_added(build_up_s, settings)
    np.testing.assert_allclose(added, (settings.front_share_build_up_sd * 12.0) ** 2,
                               rtol=1e-9)
    assert front_force_variance_added(build_up_s, settings, manoeuvre=False) == 0.0


@pytest.mark.parametrize('ratio', [0.6, 1.0, 1.5])
def test_the_compliance_ratio_drifts_only_at_its_own_rate_whatever_ratio_is_declared(ratio):
    # Both compliances drift by the same relative amount (one tyre family, one surface); their
    # ratio only at compliance_difference_psd. (An equal absolute drift of both, the old
    # noise, let the ratio of a declared 1.5 drift 18 times faster.)
    settings = EstimatorSettings(slip_stiffness_ratio=ratio)
    estimator = PitchEstimator(load_params(), settings)
    mean = prior_mean(settings, estimator.model)
    dt = 0.01
    q = estimator._process_step(dt, 0.0, 0.0)[1]
    difference, common = np.zeros(N_STATES), np.zeros(N_STATES)
    difference[X.cf], difference[X.cr] = 1.0 / mean[X.cf], -1.0 / mean[X.cr]
    common[X.cf], common[X.cr] = 1.0 / mean[X.cf], 1.0 / mean[X.cr]
    scale = settings.compliance_mean ** 2
    np.testing.assert_allclose(difference @ q @ difference * scale,
                               settings.compliance_difference_psd * dt, rtol=1e-6)
    np.testing.assert_allclose(q[X.cf, X.cf] / mean[X.cf] ** 2,
                               q[X.cr, X.cr] / mean[X.cr] ** 2, rtol=1e-9)
    np.testing.assert_allclose(common @ q @ common * scale, (4.0 * settings.compliance_psd
                               - settings.compliance_difference_psd) * dt, rtol=1e-6)


@pytest.mark.parametrize('window', [0.5, 1.0])
def test_a_counted_wheel_speed_stands_for_the_middle_of_its_span(window):
    # Pulses counted over a share of the 0.1 s since the previous sample give the mean
    # speed over that span: the rows are those of an instant sample half the span older.
    vehicle = VehicleModel.from_params(load_params())
    previous = dataclasses.replace(SAMPLES['wheel_torque'], stamp_s=0.9)

    def rows_of(settings: EstimatorSettings, age_s: float):
        def add(prior: Prior, rows: Rows) -> None:
            model = WheelTorqueModel(vehicle, settings)
            assert model.assimilate(previous, 0.0, prior, SensorFacts(), Rows()) is None
            assert model.assimilate(SAMPLES['wheel_torque'], age_s, prior, SensorFacts(),
                                    rows) is None
        return add

    counted = rows_of(EstimatorSettings(wheel_speed_window=window), 0.0)
    aged = rows_of(EstimatorSettings(), 0.05 * window)
    for x in grid_of_states(6, seed=3):
        for got, expected in zip(model_rows(counted, x), model_rows(aged, x)):
            np.testing.assert_allclose(got, expected, rtol=1e-12)
        assert_jacobian_matches(counted, x, AGED_TOLERANCE['wheel_torque'])
