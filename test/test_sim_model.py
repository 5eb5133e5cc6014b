"""Truth model mechanics: conservation, integration accuracy, tyres, inputs and their errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.errors import ManoeuvreError, ParameterError
from tractor_pitch_ros.core.params import GRAVITY_M_S2
from tractor_pitch_ros.sim.manoeuvres import (
    Manoeuvre, manoeuvre_from_mapping, paper_braking, traction)
from tractor_pitch_ros.sim.run import (
    build_model, initial_state, prepare_scenario, simulate, truth_table)
from tractor_pitch_ros.sim.tractor import AUX_NAMES, STATE_NAMES, SimParams, TractorModel
from tractor_pitch_ros.sim.sensors import _EncoderTrack, _encoder_speed
from tractor_pitch_ros.sim.tyres import (
    ASPHALT, BRUSH, FIELD_SOIL, TyreParams, longitudinal_force_n)


def coasting(duration_s: float = 6.0) -> Manoeuvre:
    """No brake, no drive: the tractor rolls on from 15 m/s."""
    return Manoeuvre('coast', 15.0, duration_s, 0.0, (0.0,), (0.0,), (0.0,), (0.0,))


@pytest.mark.parametrize('driveline', ['4x4', '4x2'])
def test_without_brakes_and_lead_the_speed_is_conserved(driveline):
    params = load_params().replace(driveline=driveline, front_wheel_lead=1.0)
    traj = simulate(TractorModel(params), coasting())
    np.testing.assert_allclose(traj.state('v'), 15.0, atol=1e-9)
    np.testing.assert_allclose(traj.state('B_f'), 0.0, atol=1e-6)
    np.testing.assert_allclose(traj.state('phi'), 0.0, atol=1e-12)


def test_with_lead_a_circulating_torque_appears_and_the_axle_forces_cancel():
    params = load_params()
    traj = simulate(TractorModel(params), coasting())
    b_f, b_r, mf_prime = traj.state('B_f'), traj.state('B_r'), traj.signal('mf_prime_nm')
    assert np.all(b_f < -300.0) and np.all(b_r > 300.0)   # the front pulls, the rear brakes
    assert np.all(mf_prime < -30.0)                       # ... driven through the driveline
    # The forces cancel up to the slip losses, which is all that decelerates the tractor.
    assert np.max(np.abs(b_f + b_r)) < 0.02 * np.min(np.abs(b_f))
    m = params.body().mass_kg
    np.testing.assert_allclose(-m * np.gradient(traj.state('v'), traj.t_s)[5:-5],
                               (b_f + b_r)[5:-5], rtol=1e-3, atol=1e-3)
    # Power balance: the kinetic energy lost equals the tyres' slip power (lossless driveline).
    model = TractorModel(params)
    slip_power = (b_f * (traj.state('v') - traj.state('w_f') * model.re_f)
                  + b_r * (traj.state('v') - traj.state('w_r') * model.re_r))
    assert np.all(slip_power > 0.0)
    kinetic = (0.5 * m * traj.state('v') ** 2 + 0.5 * model.i_f * traj.state('w_f') ** 2
               + 0.5 * model.i_r * traj.state('w_r') ** 2)
    lost = kinetic[0] - kinetic[-1]
    dissipated = np.sum(0.5 * (slip_power[1:] + slip_power[:-1]) * np.diff(traj.t_s))
    assert lost == pytest.approx(dissipated, rel=0.01)


COMPARED = ('B_f_n', 'B_r_n', 'mf_prime_nm', 'pitch_deg', 'slip_front', 'slip_rear',
            'load_front_n', 'speed_m_s', 'hsf_100_m', 'gamma_deg')


@pytest.mark.parametrize('driveline, brakes', [('4x4', 'hub'), ('4x2', 'body')])
def test_halving_the_step_changes_no_output_by_more_than_one_percent(driveline, brakes):
    params = load_params().replace(driveline=driveline, brake_location=brakes)
    model = build_model(params)
    manoeuvre = paper_braking(params, model.effective_mass_kg, -0.5)
    coarse = truth_table(params, simulate(model, manoeuvre, 0.004))
    fine = truth_table(params, simulate(model, manoeuvre, 0.002))
    n = min(coarse['time_s'].size, fine['time_s'][::2].size)   # the stop may differ a step
    np.testing.assert_allclose(fine['time_s'][::2][:n], coarse['time_s'][:n])
    for key in COMPARED:
        a, b = coarse[key][:n], fine[key][::2][:n]
        scale = np.nanmax(np.abs(b))
        assert np.nanmax(np.abs(a - b)) <= 0.01 * scale, key


def test_the_magic_formula_is_odd_with_its_slip_stiffness_and_peak():
    load = 6000.0
    slip = np.array([0.001, 0.05, 0.3])
    forces = [longitudinal_force_n(ASPHALT, s, load, load) for s in slip]
    negative = [longitudinal_force_n(ASPHALT, -s, load, load) for s in slip]
    np.testing.assert_allclose(negative, -np.array(forces))
    assert forces[0] / slip[0] == pytest.approx(ASPHALT.slip_stiffness_per_load * load, rel=1e-3)
    curve = [longitudinal_force_n(ASPHALT, s, load, load) for s in np.linspace(0, 1, 201)]
    assert max(curve) == pytest.approx(ASPHALT.friction * load, rel=1e-3)
    assert max(longitudinal_force_n(FIELD_SOIL, s, load, load) for s in np.linspace(0, 1, 201)
               ) < 0.7 * load
    assert longitudinal_force_n(ASPHALT, 0.1, 0.0, load) == 0.0


def test_the_brush_model_has_its_slip_stiffness_softens_towards_its_limit_and_slides():
    load = 6000.0
    stiffness, peak = BRUSH.slip_stiffness_per_load * load, BRUSH.friction * load
    for slip in (1e-5, -1e-5):
        assert longitudinal_force_n(BRUSH, slip, load, load) / slip == pytest.approx(
            stiffness, rel=1e-3)
    braking = np.array([-longitudinal_force_n(BRUSH, s, load, load)
                        for s in np.linspace(0.0, -0.99, 400)])
    assert np.all(np.diff(braking) >= 0.0) and braking[-1] == pytest.approx(peak)
    assert longitudinal_force_n(BRUSH, -1.0, load, load) == -peak       # locked: sliding
    assert longitudinal_force_n(BRUSH, 0.5, load, load) == pytest.approx(peak)
    # The secant stiffness (over the theoretical slip) at 58 % of the limit, as documented:
    # 0.77 K_x against the Magic Formula's 0.89.
    psi = 1.0 - 0.42 ** (1.0 / 3.0)
    sigma = -3.0 * peak * psi / stiffness
    force = -longitudinal_force_n(BRUSH, sigma / (1.0 - sigma), load, load)
    assert force == pytest.approx(0.58 * peak, rel=1e-9)
    assert force / (stiffness * -sigma) == pytest.approx(0.77, abs=0.005)


@pytest.mark.parametrize('changes, field', [
    ({'friction': 0.0}, 'friction'), ({'shape_factor': 2.5}, 'shape_factor'),
    ({'relaxation_length_m': float('nan')}, 'relaxation_length_m'), ({'model': 'bruhs'}, 'model')])
def test_bad_tyre_coefficients_are_refused_naming_the_field(changes, field):
    with pytest.raises(ParameterError, match=f'TyreParams.{field}'):
        dataclasses.replace(TyreParams(), **changes)


@pytest.mark.parametrize('changes, field', [
    ({'rear_tyre_damping_n_s_m': -1.0}, 'rear_tyre_damping_n_s_m'),
    ({'slip_stiffness_variation': 0.9}, 'slip_stiffness_variation'),
    ({'rear_rolling_radius_scale': 2.0}, 'rear_rolling_radius_scale'),
    ({'front_rear_slip_stiffness_ratio': 0.0}, 'front_rear_slip_stiffness_ratio'),
    ({'driveline_torsional_stiffness_n_m_rad': -1.0}, 'driveline_torsional_stiffness_n_m_rad')])
def test_bad_simulator_parameters_are_refused_naming_the_field(changes, field):
    with pytest.raises(ParameterError, match=f'SimParams.{field}'):
        SimParams(**changes)


@pytest.mark.parametrize('name', ['front_wheel_inertia_kg_m2', 'rear_wheel_inertia_kg_m2'])
def test_massless_wheels_are_refused_by_the_simulator_naming_the_field(name):
    with pytest.raises(ParameterError, match=f'{name} = 0.0: the simulator'):
        TractorModel(load_params().replace(**{name: 0.0}))


def test_an_undamped_front_node_is_refused():
    params = load_params().replace(front_suspension_damping_n_s_m=0.0)
    with pytest.raises(ParameterError, match='front_tyre_damping_n_s_m'):
        TractorModel(params, SimParams(front_tyre_damping_n_s_m=0.0))


GOOD = {'initial_speed_m_s': 12.0, 'duration_s': 4.0,
        'profile': {'time_s': [0.0, 1.0, 1.5], 'rear_brake_nm': [0.0, 0.0, 400.0]}}


@pytest.mark.parametrize('change, message', [
    ({'duration_s': -1.0}, 'duration_s = -1.0 is out of range'),
    ({'initial_speed_m_s': 'fast'}, 'initial_speed_m_s must be a finite number'),
    ({'brake': 1}, 'unknown field.s. brake'),
    ({'profile': {'time_s': [0.0, 2.0, 1.0], 'rear_brake_nm': [0, 1, 2]}},
     'profile.time_s must be strictly increasing'),
    ({'profile': {'time_s': [0.0, 1.0], 'rear_brake_nm': [0.0]}},
     'profile.rear_brake_nm has 1 values for 2'),
    ({'profile': {'time_s': [0.0, 1.0], 'front_brake_nm': [0.0, -5.0]}},
     'profile.front_brake_nm must be >= 0'),
    ({'profile': {'time_s': [0.0, 1.0], 'drive_nm': ['a', 1]}},
     'profile.drive_nm must be a list of numbers'),
    ({'profile': {'rear_brake_nm': [0.0]}}, 'missing field profile.time_s'),
])
def test_a_bad_manoeuvre_is_refused_naming_the_field(change, message):
    doc = {**GOOD, **change}
    with pytest.raises(ManoeuvreError, match=message):
        manoeuvre_from_mapping(doc, 'test.yaml')


@pytest.mark.parametrize('manoeuvre', ['brake', 'traction'])
@pytest.mark.parametrize('build_up_s', [0.3, 0.6])
def test_the_torque_builds_up_over_the_build_up_time(manoeuvre, build_up_s):
    chosen = prepare_scenario(load_params(), manoeuvre, build_up_s=build_up_s).manoeuvre
    torque = np.array(chosen.rear_brake_nm if manoeuvre == 'brake' else chosen.drive_nm)
    times = np.array(chosen.time_s)
    rising = times[(torque > 0.0) & (torque < torque.max())]
    start = times[np.flatnonzero(torque > 0.0)[0] - 1]
    full = times[np.flatnonzero(torque == torque.max())[0]]
    assert full - start == pytest.approx(build_up_s)
    assert rising.size > 3


@pytest.mark.parametrize('build_up_s', [0.0, -0.3, float('nan')])
def test_a_build_up_time_that_is_not_positive_is_refused(build_up_s):
    with pytest.raises(ManoeuvreError, match='build_up_s = .*positive duration'):
        prepare_scenario(load_params(), 'brake', build_up_s=build_up_s)


def test_a_user_profile_brakes_as_its_torques_say():
    params = load_params().replace(driveline='4x2')
    manoeuvre = manoeuvre_from_mapping(GOOD)
    truth = truth_table(params, simulate(TractorModel(params), manoeuvre))
    t = truth['time_s']
    assert np.all(truth['rear_brake_nm'][t < 1.0] == 0.0)
    np.testing.assert_allclose(truth['rear_brake_nm'][t >= 1.5], 400.0)
    # 400 N m at the rear brakes decelerate the tractor and the rear wheels' spin inertia:
    # B_r R_r = 400 / tau_r - I_r B_r / (m R_r).
    model = TractorModel(params)
    late = t > 3.0
    expected = (400.0 / params.rear_hub_ratio
                / (model.r_r + model.i_r / (model.m * model.r_r)))
    assert np.mean(truth['B_r_n'][late]) == pytest.approx(expected, rel=0.005)


def test_front_brake_torque_on_a_rear_braked_tractor_is_refused():
    params = load_params().replace(brake_location='rear')
    manoeuvre = manoeuvre_from_mapping(
        {**GOOD, 'profile': {'time_s': [0.0, 1.0], 'front_brake_nm': [0.0, 10.0]}})
    with pytest.raises(ManoeuvreError, match='profile.front_brake_nm must be zero'):
        simulate(TractorModel(params), manoeuvre)


def test_a_traction_run_accelerates_with_the_front_axle_pulling_too():
    params = load_params()
    model = build_model(params)
    truth = truth_table(params, simulate(model, traction(params, model.effective_mass_kg, 0.2)))
    late = truth['time_s'] > 3.0
    assert np.mean(truth['accel_x_m_s2'][late]) == pytest.approx(0.2 * GRAVITY_M_S2, rel=0.05)
    assert np.all(truth['B_f_n'][late] < 0.0) and np.all(truth['B_r_n'][late] < 0.0)
    assert np.all(truth['pitch_deg'][late] < 0.0)   # lift: nose up


def test_braking_decelerations_must_be_negative():
    params = load_params()
    with pytest.raises(ManoeuvreError, match='negative acceleration'):
        paper_braking(params, 2600.0, 0.3)


def test_the_model_uses_the_tyre_module_s_magic_formula():
    params = load_params()
    model = TractorModel(params, tyre=FIELD_SOIL)
    y = [0.0, 10.0, 10.0 / model.r_f * 0.97, 10.0 / model.r_r * 0.95, 0.0, 0.0, 100.0, 200.0,
         0.001, 0.0, 0.002, 0.0, 0.001]
    deriv, aux = model.derivatives(y, 50.0, 0.0, 100.0, 0.0)
    rate = 10.0 / FIELD_SOIL.relaxation_length_m
    load_f, load_r, slip_f, slip_r = aux[2:6]
    for i, (slip, load, nominal) in ((6, (slip_f, load_f, model.fz_f0)),
                                     (7, (slip_r, load_r, model.fz_r0))):
        expected = -2.0 * longitudinal_force_n(FIELD_SOIL, slip, 0.5 * load, 0.5 * nominal)
        assert y[i] + deriv[i] / rate == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize('ratio', [0.6, 1.6])
def test_the_front_slip_at_a_given_force_scales_with_the_inverse_stiffness_ratio(ratio):
    # In the linear range of the curve the force is K_x times the slip: the front tyres'
    # K_x is the rear-unchanged preset's times the ratio, so a front slip 1/ratio times as
    # large gives the same force, and the rear axle is untouched.
    params = load_params()
    base = TractorModel(params)
    changed = TractorModel(params, SimParams(front_rear_slip_stiffness_ratio=ratio))
    speed, slip = 10.0, -2e-5

    def rates(model, front_slip):
        y = [0.0, speed, speed * (1.0 + front_slip) / model.r_f,
             speed * (1.0 + slip) / model.r_r, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        deriv, _ = model.derivatives(y, 0.0, 0.0, 0.0, 0.0)
        return deriv[6], deriv[7]

    front, rear = rates(base, slip)
    front_scaled, rear_scaled = rates(changed, slip / ratio)
    assert front_scaled == pytest.approx(front, rel=1e-4)
    assert rear_scaled == rear
    assert rates(changed, slip)[0] == pytest.approx(ratio * front, rel=1e-4)


def test_each_axle_s_tyres_take_their_own_load_sensitivity():
    # p_k per axle: the front tyres' force follows the front p_k at a front load off the
    # static one (here the rigid-tyre model's static loads times 1.4 and 0.6), the rear's
    # the rear p_k; empty keeps the preset's on both.
    params = load_params()
    model = TractorModel(params, SimParams(slip_stiffness_load_sensitivity=(-0.2, -0.35)))
    assert model.tyre_f.slip_stiffness_load_sensitivity == -0.2
    assert model.tyre_r.slip_stiffness_load_sensitivity == -0.35
    assert TractorModel(params).tyre_r == ASPHALT
    for tyre, p_k, ratio in ((model.tyre_f, -0.2, 1.4), (model.tyre_r, -0.35, 0.6)):
        small = longitudinal_force_n(tyre, -1e-5, ratio * 1e4, 1e4)
        assert small == pytest.approx(-1e-5 * ASPHALT.slip_stiffness_per_load
                                      * (1.0 + p_k * (ratio - 1.0)) * ratio * 1e4, rel=1e-4)


@pytest.mark.parametrize('share', [0.0, 1.0 / 3.0])
def test_the_loaded_tyre_rolls_on_the_radius_its_deflection_share_leaves(share):
    # A front tyre compressed 10 mm beyond static rolls on R_e = R - share * 10 mm: the slip
    # the model reports is w R_e / v - 1 (0: constant rolling radii, the blind truth's).
    model = TractorModel(load_params(), SimParams(rolling_radius_deflection_share=share))
    speed, spin = 10.0, 10.0 / model.r_f
    y = [0.0, speed, spin, speed / model.r_r, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01]
    _, aux = model.derivatives(y, 0.0, 0.0, 0.0, 0.0)
    slip = aux[AUX_NAMES.index('slip_front')]
    assert slip == pytest.approx(spin * (model.r_f - share * 0.01) / speed - 1.0, rel=1e-9)


@pytest.mark.parametrize('value, message', [
    ((-0.2,), 'front and the rear p_k'),
    ((-0.2, -1.5), 'slip_stiffness_load_sensitivity')])
def test_a_bad_per_axle_load_sensitivity_is_refused(value, message):
    with pytest.raises(ParameterError, match=message):
        TractorModel(load_params(), SimParams(slip_stiffness_load_sensitivity=value))


def test_a_compliant_driveline_twists_through_the_build_up_and_keeps_the_steady_split():
    # Torsion between the axles (the blind truth's 4e5 N m/rad): the circulating torque of
    # the lead sits in the spring from the start, and the steady split is the rigid
    # coupling's (the twist is constant there).
    params = load_params()
    rigid = TractorModel(params)
    compliant = TractorModel(params, SimParams(driveline_torsional_stiffness_n_m_rad=4.0e5))
    runs = {}
    for name, model in (('rigid', rigid), ('compliant', compliant)):
        traj = simulate(model, paper_braking(params, model.effective_mass_kg, -0.5))
        runs[name] = (traj, truth_table(params, traj))
    (traj_r, rigid_truth), (traj_c, truth) = runs['rigid'], runs['compliant']
    twist = traj_c.state('th_f') - compliant.coupling * traj_c.state('th_r')
    assert twist[0] * 4.0e5 < -300.0 * params.front_wheel_radius_m     # the front pulls
    np.testing.assert_allclose(traj_c.state('B_f')[0], traj_r.state('B_f')[0], rtol=1e-6)
    steady = (truth['time_s'] > 3.0) & (truth['time_s'] < 4.0)
    np.testing.assert_allclose(truth['bf_share'][steady], rigid_truth['bf_share'][steady],
                               atol=2e-3)
    # The spring carries the driveline torque M_f' = tau_f T_c (hub brakes) ...
    spring = (4.0e5 * twist + compliant.c_twist
              * (traj_c.state('w_f') - compliant.coupling * traj_c.state('w_r')))
    np.testing.assert_allclose(params.front_hub_ratio * spring, traj_c.signal('mf_prime_nm'),
                               rtol=1e-9, atol=1e-6)
    assert np.ptp(twist) * 4.0e5 * params.front_hub_ratio > 0.5 * np.ptp(
        traj_r.signal('mf_prime_nm'))
    # ... and the tyres' slip damps the torsional mode: the torque follows the rigid
    # coupling's within 2 % even through the build-up.
    n = min(truth['time_s'].size, rigid_truth['time_s'].size)
    np.testing.assert_allclose(truth['mf_prime_nm'][:n], rigid_truth['mf_prime_nm'][:n],
                               atol=0.02 * np.max(np.abs(rigid_truth['mf_prime_nm'])))


@pytest.mark.parametrize('seed', [0, 11])
def test_a_compliant_driveline_starts_in_steady_rolling_whatever_the_drawn_radii(seed):
    # Seed 11's rolling radii (with the blind-like tyres) defeated a cold start of the
    # solver; from the rigid coupling's state it converges.
    scenario = prepare_scenario(load_params(), 'brake', -0.5, seed=seed,
                                slip_stiffness_ratio=1.5, sim_options=dict(
                                    slip_stiffness_load_sensitivity=(-0.2, -0.35),
                                    driveline_torsional_stiffness_n_m_rad=4.0e5))
    model = scenario.model
    y = initial_state(model, 15.0, (0.0, 0.0, 0.0, 0.0))
    deriv, _ = model.derivatives(y, 0.0, 0.0, 0.0, 0.0)
    for name in ('w_f', 'w_r', 'B_f', 'B_r', 'phi_rate'):
        assert abs(deriv[STATE_NAMES.index(name)]) < 1e-6, name


def test_a_softer_front_tyre_takes_a_smaller_share_of_the_braking():
    # The rigid 4x4 coupling imposes (nearly) the front slip of the rear: softer front tyres
    # (ratio 0.6) carry less of the force at the same slip, stiffer ones (1.6) more.
    params = load_params()
    shares = {}
    for ratio in (0.6, 1.0, 1.6):
        model = TractorModel(params, SimParams(front_rear_slip_stiffness_ratio=ratio))
        truth = truth_table(params, simulate(model, paper_braking(
            params, model.effective_mass_kg, -0.5)))
        steady = (truth['time_s'] > 3.0) & (truth['time_s'] < 4.0)
        shares[ratio] = float(np.mean(truth['bf_share'][steady]))
    assert shares[0.6] < shares[1.0] - 0.05 < shares[1.6] - 0.05


@pytest.mark.parametrize('window_s', [0.0, 0.1])
def test_an_encoder_counting_over_its_window_reads_the_speed_of_the_window_middle(window_s):
    # A wheel decelerating at 5 rad/s^2, 100 pulses a turn, sampled at 10 Hz: the speed of
    # the last pulse interval lags by 0.5-1.5 pulses (up to ~6 ms); the pulses counted over the
    # 0.1 s before each sample give its middle's speed (0.05 s back: 0.25 rad/s higher).
    t = np.arange(0.0, 2.0, 1e-3)
    spin = 20.0 - 5.0 * t
    track = _EncoderTrack()
    track.extend(t, 20.0 * t - 2.5 * t ** 2)
    t_samples = np.arange(0.5, 1.55, 0.1)
    speed = _encoder_speed(t, track, spin, t_samples, 100.0, 0.3, window_s)
    np.testing.assert_allclose(speed, 20.0 - 5.0 * (t_samples - 0.5 * window_s), atol=0.04)
