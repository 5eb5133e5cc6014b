"""Pitch moment, exact transient discretisation and tyre term."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.antidive import forces_from_ratio, total_force_from_decel
from tractor_pitch_ros.core.errors import OperatingPointError
from tractor_pitch_ros.core.pitch import (
    cancelling_front_force_n, pitch_moment_nm, pitch_stiffness_nm_per_rad, PitchDynamics,
    steady_pitch_rad)

PAPER = load_params()


def q_history(t):
    """Build up the moment like Fig. 5 of the pitch moment: ramp over 0.4 s, then constant."""
    return 3000.0 * np.clip((t - 0.2) / 0.4, 0.0, 1.0)


def test_transient_matches_an_accurate_ode_solution():
    t = np.arange(0.0, 3.0, 0.002)
    phi, rate = PitchDynamics(PAPER).simulate(t, q_history(t))
    inertia = PAPER.pitch_inertia_kg_m2
    l2 = PAPER.wheelbase_m ** 2

    def rhs(time, x):
        q = float(q_history(np.array(time)))
        return [x[1], (q - PAPER.front_suspension_damping_n_s_m * l2 * x[1]
                       - PAPER.front_suspension_stiffness_n_m * l2 * x[0]) / inertia]

    ref = solve_ivp(rhs, (0.0, 3.0), [0.0, 0.0], t_eval=t, rtol=1e-10, atol=1e-13,
                    max_step=0.001)
    np.testing.assert_allclose(phi, ref.y[0], atol=1e-8)
    np.testing.assert_allclose(rate, ref.y[1], atol=1e-7)


def test_transient_settles_on_the_steady_pitch():
    forces = forces_from_ratio(PAPER, total_force_from_decel(PAPER, -0.5), 2.1, 1.3)
    q = pitch_moment_nm(PAPER, forces)
    t = np.arange(0.0, 5.0, 0.01)
    phi, _ = PitchDynamics(PAPER).simulate(t, np.full_like(t, q))
    np.testing.assert_allclose(phi[-1], steady_pitch_rad(PAPER, forces), rtol=1e-6)


def test_step_and_simulate_agree_with_uneven_steps():
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.001, 0.004, 400))
    q = q_history(t)
    phi, _ = PitchDynamics(PAPER).simulate(t, q)
    stepper = PitchDynamics(PAPER)
    stepper.reset(q_nm=float(q[0]))
    stepped = [0.0] + [stepper.step(float(q[k]), float(t[k] - t[k - 1]))
                       for k in range(1, t.size)]
    np.testing.assert_allclose(stepped, phi, rtol=1e-12, atol=1e-15)


def test_cancelling_force_times_wheelbase_is_the_pitch_moment():
    forces = forces_from_ratio(PAPER, 9000.0, 1.7, 0.8)
    np.testing.assert_allclose(cancelling_front_force_n(PAPER, forces) * PAPER.wheelbase_m,
                               pitch_moment_nm(PAPER, forces))


def test_implement_increases_inertia_and_moves_the_cg():
    plough = PAPER.replace(implement_mass_kg=600.0, implement_x_m=-1.2,
                           implement_height_m=0.7, implement_pitch_inertia_kg_m2=150.0)
    body = plough.body()
    assert body.mass_kg == 3100.0
    assert body.cg_to_rear_axle_m < PAPER.cg_to_rear_axle_m
    assert body.pitch_inertia_kg_m2 > PAPER.pitch_inertia_kg_m2 + 150.0
    np.testing.assert_allclose(body.cg_to_front_axle_m + body.cg_to_rear_axle_m,
                               PAPER.wheelbase_m)


@pytest.mark.parametrize('dt', [0.0, -0.01, math.inf])
def test_invalid_time_step_is_refused(dt):
    with pytest.raises(OperatingPointError, match='time step must be positive'):
        PitchDynamics(PAPER).step(1.0, dt)


def test_pitch_stiffness_is_k_f_l_squared():
    np.testing.assert_allclose(pitch_stiffness_nm_per_rad(PAPER), 100000.0 * 2.08 ** 2)
