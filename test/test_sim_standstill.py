"""Truth model at low speed: regular tyres at rest, static-friction brakes, the day manoeuvre."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.errors import ManoeuvreError
from tractor_pitch_ros.sim.manoeuvres import (
    Manoeuvre, WorkingDay, manoeuvre_from_mapping, working_day)
from tractor_pitch_ros.sim.run import DivergenceError, build_model, simulate, truth_table
from tractor_pitch_ros.sim.tractor import _brake_share
from tractor_pitch_ros.sim.tyres import (
    ASPHALT, FIELD_SOIL, axle_braking_force_rate_n_s, longitudinal_force_n,
    low_speed_damping_n_s_m, peak_force_n)

LOAD = 12000.0


@pytest.mark.parametrize('tyre', [ASPHALT, FIELD_SOIL])
@pytest.mark.parametrize('slide', [-0.3, -0.01, 0.0, 0.02, 0.4])
def test_the_force_rate_is_continuous_at_the_low_speed_floor(tyre, slide):
    v_low = tyre.low_speed_m_s
    above = axle_braking_force_rate_n_s(tyre, 500.0, slide, v_low, LOAD, LOAD)
    below = axle_braking_force_rate_n_s(tyre, 500.0, slide, v_low * (1 - 1e-9), LOAD, LOAD)
    assert below == pytest.approx(above, rel=1e-6, abs=1e-3)


@pytest.mark.parametrize('tyre', [ASPHALT, FIELD_SOIL])
def test_at_rest_the_tyre_is_a_spring_of_stiffness_k_over_sigma(tyre):
    slide = 1e-4   # m/s, well inside the linear range
    rate = axle_braking_force_rate_n_s(tyre, 0.0, slide, 0.0, LOAD, LOAD)
    stiffness = tyre.slip_stiffness_per_load * LOAD   # N per unit slip, both tyres
    assert math.isfinite(rate)
    assert rate == pytest.approx(-stiffness * slide / tyre.relaxation_length_m, rel=1e-6)


def test_at_speed_the_force_relaxes_to_the_magic_formula():
    speed, slide, force = 8.0, -0.4, 300.0
    rate = axle_braking_force_rate_n_s(ASPHALT, force, slide, speed, LOAD, LOAD)
    target = -2.0 * longitudinal_force_n(ASPHALT, slide / speed, 0.5 * LOAD, 0.5 * LOAD)
    assert rate == pytest.approx(speed / ASPHALT.relaxation_length_m * (target - force))


def test_the_force_does_not_grow_beyond_friction_at_rest():
    limit = peak_force_n(ASPHALT, LOAD, LOAD)
    assert axle_braking_force_rate_n_s(ASPHALT, 1.01 * limit, -2.0, 0.0, LOAD, LOAD) == 0.0
    assert axle_braking_force_rate_n_s(ASPHALT, 1.01 * limit, 2.0, 0.0, LOAD, LOAD) < 0.0


@pytest.mark.parametrize('speed, share', [(0.0, 1.0), (0.5, 0.5), (1.0, 0.0), (12.0, 0.0)])
def test_the_low_speed_damping_fades_out_up_to_v_low(speed, share):
    full = ASPHALT.low_speed_damping_s_m * LOAD
    damping = low_speed_damping_n_s_m(ASPHALT, speed, LOAD)
    assert damping == pytest.approx(share * full, abs=1e-9)


@pytest.mark.parametrize('spin, other, expected', [
    (2.0, 50.0, (1.0, 100.0, 0.0)),          # rolling forward: full torque against the spin
    (-2.0, 50.0, (-1.0, -100.0, 0.0)),       # rolling back
    (0.05, 60.0, (0.6, 60.0, 2.5)),          # held: exactly the other torque; spin decays
    (0.0, -80.0, (-0.8, -80.0, 0.0)),
    (0.0, 150.0, (1.0, 100.0, 0.0)),         # too much drive torque: the brakes slip
    (0.01, 0.0, (0.0, 0.0, 0.5)),
])
def test_brakes_hold_what_they_can_and_slip_beyond(spin, other, expected):
    np.testing.assert_allclose(_brake_share(spin, other, 100.0), expected, atol=1e-12)


def test_released_brakes_leave_the_spin_free():
    assert _brake_share(0.0, 50.0, 0.0) == (0.0, 0.0, 0.0)


def stop_and_go(params, model) -> Manoeuvre:
    """Brake to a stop from 5 m/s, 6 s at rest with the brakes on, release and pull away."""
    return Manoeuvre(name='stop and go', initial_speed_m_s=5.0, duration_s=16.0,
                     stop_speed_m_s=0.0,
                     time_s=(0.0, 0.5, 0.8, 9.0, 9.3, 16.0),
                     front_brake_nm=(0.0, 0.0, 350.0, 350.0, 0.0, 0.0)
                     if params.brake_location != 'rear' else (0.0,) * 6,
                     rear_brake_nm=(0.0, 0.0, 700.0, 700.0, 0.0, 0.0),
                     drive_nm=(0.0, 0.0, 0.0, 0.0, 1200.0, 1200.0))


@pytest.mark.parametrize('driveline', ['4x4', '4x2'])
@pytest.mark.parametrize('brakes', ['hub', 'body', 'rear'])
@pytest.mark.parametrize('profile, rigid', [('standard', False), ('field-soil', True)])
def test_the_tractor_stops_stays_at_rest_and_pulls_away(driveline, brakes, profile, rigid):
    params = load_params().replace(driveline=driveline, brake_location=brakes)
    model = build_model(params, profile, rigid_tyres=rigid)
    traj = simulate(model, stop_and_go(params, model))
    t, v = traj.t_s, traj.state('v')
    resting = (t > 6.0) & (t < 9.0)
    assert np.abs(v[resting]).max() < 1e-3
    assert np.abs(traj.state('w_f')[resting]).max() < 1e-3
    assert np.abs(traj.state('w_r')[resting]).max() < 1e-3
    assert np.ptp(traj.state('x')[resting]) < 1e-3      # held in place
    assert v[-1] > 2.0                                   # pulled away
    assert np.isfinite(traj.states).all()


def test_the_day_runs_from_rest_through_every_event():
    params = load_params()
    model = build_model(params)
    day = WorkingDay(minutes=1.0, events=4, speed_m_s=(5.0,))
    traj = simulate(model, working_day(params, model.effective_mass_kg, day))
    truth = truth_table(params, traj)
    assert traj.t_s[-1] == pytest.approx(60.0)
    speed = truth['speed_m_s']
    moving = speed > 0.1
    starts = np.flatnonzero(np.diff(moving.astype(int)) == 1)
    assert starts.size == 2                              # two pull-aways
    assert speed.max() == pytest.approx(5.0, rel=0.1)
    assert np.abs(speed[-250:]).max() < 1e-3             # at rest at the end of the day
    assert np.isnan(truth['bf_share'][np.abs(speed) < 0.1]).all()


@pytest.mark.parametrize('fields, message', [
    ({'events': 3}, 'even number'),
    ({'events': 0}, 'even number'),
    ({'minutes': 0.0}, r'day\.minutes = 0'),
    ({'brake_g': (0.3,)}, r'day\.brake_g = 0\.3'),
    ({'traction_g': ()}, 'at least one'),
])
def test_a_bad_day_is_refused_naming_the_field(fields, message):
    with pytest.raises(ManoeuvreError, match=message):
        WorkingDay(**fields)


def test_a_day_too_short_for_its_events_says_what_it_needs():
    params = load_params()
    with pytest.raises(ManoeuvreError, match=r'cycle 1 needs [\d.]+ s .* but has 6\.0 s'):
        working_day(params, 2600.0, WorkingDay(minutes=0.5, events=10))


def test_a_day_file_reads_into_a_working_day():
    day = manoeuvre_from_mapping({'name': 'x', 'day': {'minutes': 2, 'events': 6,
                                                       'brake_g': -0.4}})
    assert day == WorkingDay(minutes=2, events=6, brake_g=(-0.4,))
    with pytest.raises(ManoeuvreError, match=r'unknown field\(s\) day\.event;'):
        manoeuvre_from_mapping({'day': {'event': 4}})
    with pytest.raises(ManoeuvreError, match='beside day'):
        manoeuvre_from_mapping({'day': {}, 'profile': {}})


def test_a_runaway_state_names_the_time_and_the_state():
    params = load_params()
    model = build_model(params)
    runaway = Manoeuvre(name='runaway', initial_speed_m_s=2.0, duration_s=3.0,
                        stop_speed_m_s=0.0, time_s=(0.0, 1.0, 1.3),
                        front_brake_nm=(0.0,) * 3, rear_brake_nm=(0.0,) * 3,
                        drive_nm=(0.0, 0.0, 2.0e5))
    with pytest.raises(DivergenceError, match=r'diverged at t = 1\.\d{3} s: state w_[fr] ='):
        simulate(model, runaway)
