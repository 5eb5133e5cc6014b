"""The active front suspension's actuator and the step-wise truth model (issue #14)."""

import math

import numpy as np
import pytest

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.params import TractorParams
from tractor_pitch_ros.sim.actuator import ForceActuator
from tractor_pitch_ros.sim.manoeuvres import paper_braking
from tractor_pitch_ros.sim.run import build_model, simulate
from tractor_pitch_ros.sim.sensors import NOISE_FREE, draw_errors
from tractor_pitch_ros.sim.stepper import LiveSensors, Stepper

STEP_S = 0.001


def response(params: TractorParams, command_n: float, duration_s: float,
             step_s: float = STEP_S) -> tuple[np.ndarray, np.ndarray]:
    """Force after each step of a step command at t = 0."""
    actuator = ForceActuator(params)
    actuator.command(0.0, command_n)
    n = int(round(duration_s / step_s))
    force = np.array([actuator.advance(step_s) for _ in range(n)])
    return np.arange(1, n + 1) * step_s, force


def test_no_command_no_force():
    actuator = ForceActuator(TractorParams())
    assert [actuator.advance(STEP_S) for _ in range(100)] == [0.0] * 100


@pytest.mark.parametrize('bandwidth_hz, delay_s', [(8.0, 0.002), (20.0, 0.0), (3.0, 0.01)])
def test_small_step_is_first_order_after_the_delay(bandwidth_hz, delay_s):
    """Below the rate limit: F = u (1 - exp(-2 pi f_c (t - T_d))) for t > T_d, 0 before."""
    params = TractorParams(front_actuator_bandwidth_hz=bandwidth_hz,
                           front_actuator_delay_s=delay_s)
    t, force = response(params, 100.0, 0.5)
    lagged = np.clip(t - delay_s, 0.0, None)
    expected = 100.0 * (1.0 - np.exp(-2 * math.pi * bandwidth_hz * lagged))
    np.testing.assert_allclose(force, expected, atol=1e-9)
    assert np.all(force[t <= delay_s + 1e-12] == 0.0)


def test_large_step_is_rate_limited_then_exponential_and_force_limited():
    """A 50 kN command: a 100 kN/s ramp, then the lag's tail towards the 15 kN limit."""
    params = TractorParams()
    t, force = response(params, 50_000.0, 1.0)
    omega = 2 * math.pi * 8.0
    limit, rate = 15_000.0, 100_000.0
    # The ramp lasts while omega (F_max - F) > R: until F = F_max - R / omega.
    knee_n = limit - rate / omega
    knee_s = 0.002 + knee_n / rate
    ramp = t <= knee_s - 0.001
    np.testing.assert_allclose(force[ramp], rate * (t[ramp] - 0.002).clip(0.0), atol=1e-6)
    tail = t >= knee_s + 0.002
    expected = limit - (limit - knee_n) * np.exp(-omega * (t[tail] - knee_s))
    np.testing.assert_allclose(force[tail], expected, rtol=0.0, atol=30.0)
    assert force.max() <= limit
    assert np.max(np.diff(force)) <= rate * STEP_S + 1e-9


def test_negative_commands_are_limited_too():
    _, force = response(TractorParams(), -1e6, 1.0)
    assert force.min() == pytest.approx(-15_000.0, abs=1.0)
    assert force.min() >= -15_000.0


def test_a_non_finite_command_is_refused():
    with pytest.raises(ParameterError, match='must be finite'):
        ForceActuator(TractorParams()).command(0.1, math.nan)


@pytest.mark.parametrize('field, value', [('front_actuator_bandwidth_hz', 0.0),
                                          ('front_actuator_delay_s', -0.001),
                                          ('front_actuator_force_limit_n', -1.0),
                                          ('front_actuator_rate_limit_n_s', 0.0)])
def test_actuator_fields_are_validated(field, value):
    with pytest.raises(ParameterError, match=field):
        TractorParams(**{field: value})


def test_the_shipped_config_carries_the_actuator_defaults():
    params = load_params(None)
    assert (params.front_actuator_bandwidth_hz, params.front_actuator_delay_s,
            params.front_actuator_force_limit_n, params.front_actuator_rate_limit_n_s) == (
        8.0, 0.002, 15000.0, 100000.0)


@pytest.fixture(scope='module')
def braking():
    params = TractorParams()
    model = build_model(params)
    return params, model, paper_braking(params, model.effective_mass_kg, -0.5)


def test_stepper_without_command_follows_simulate(braking):
    _, model, run = braking
    batch = simulate(model, run, STEP_S)
    stepper = Stepper(model, run, STEP_S)
    rows = [stepper.y]
    while not stepper.finished:
        stepper.step()
        rows.append(stepper.y)
    np.testing.assert_allclose(np.array(rows), batch.states, rtol=0.0, atol=1e-8)


def test_a_lifting_force_pitches_the_nose_up_by_its_moment(braking):
    """Held F_a on rigid tyres at rest: steady pitch change -F_a l / (k_f l^2)."""
    params, _, run = braking
    model = build_model(params, rigid_tyres=True)
    stepper = Stepper(model, run, STEP_S)
    phi0 = stepper.state('phi')
    stepper.command(1000.0)
    for _ in range(1500):      # 1.5 s, before the braking starts at 2 s
        stepper.step()
    expected = -1000.0 / (params.front_suspension_stiffness_n_m * params.wheelbase_m)
    assert stepper.state('phi') - phi0 == pytest.approx(expected, rel=0.02)


def test_live_sensors_noise_free_match_the_truth(braking):
    params, model, run = braking
    rng = np.random.default_rng(3)
    sensors = LiveSensors(params, NOISE_FREE, draw_errors(NOISE_FREE, rng), rng, STEP_S)
    stepper = Stepper(model, run, STEP_S)
    seen = {}
    for _ in range(20):
        stepper.step()
        for sample in sensors.samples(stepper):
            seen.setdefault(sample.role, []).append(sample)
    assert {role: len(s) for role, s in seen.items()} == {
        'imu': 10, 'wheel_torque': 4, 'brake_torque': 4, 'ground_speed': 1, 'wheel_slip': 1}
    assert seen['ground_speed'][0].values[0] == pytest.approx(stepper.state('v'))
    assert seen['imu'][-1].values[2] == pytest.approx(stepper.state('phi_rate'))
