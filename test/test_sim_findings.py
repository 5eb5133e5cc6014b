"""The truth model against the paper: the 4x4 findings of Section 4.2 and Table 2 (4x2)."""

from __future__ import annotations

import numpy as np
import pytest

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.sim.manoeuvres import BUILD_UP_S, PAPER_BRAKE_START_S
from tractor_pitch_ros.sim.run import run_scenario

BUILT_UP_S = PAPER_BRAKE_START_S + BUILD_UP_S + 0.5
"""From here on the braking has built up and the transients have settled."""


def steady(truth: dict[str, np.ndarray], key: str) -> float:
    """Mean of a truth column over the steady part of the braking (until 0.3 s before the end)."""
    t = truth['time_s']
    window = (t >= BUILT_UP_S) & (t <= t[-1] - 0.3)
    return float(np.mean(truth[key][window]))


@pytest.fixture(scope='module')
def runs_4x4() -> dict[float, dict[str, np.ndarray]]:
    """Simulate the paper tractor's 4x4 braking runs (hub brakes, exact rolling radii)."""
    params = load_params()
    return {a: run_scenario(params, 'brake', a, profile='noise-free').truth
            for a in (-0.3, -0.5)}


@pytest.mark.parametrize('accel_g', [-0.3, -0.5])
def test_before_braking_the_leading_front_wheels_pull_and_the_rear_ones_resist(
        runs_4x4, accel_g):
    truth = runs_4x4[accel_g]
    cruise = truth['time_s'] < PAPER_BRAKE_START_S
    assert np.all(truth['B_f_n'][cruise] < -100.0)      # traction: negative braking force
    assert np.all(truth['B_r_n'][cruise] > 100.0)
    assert np.all(truth['mf_prime_nm'][cruise] < 0.0)   # the driveline drives the front


@pytest.mark.parametrize('accel_g', [-0.3, -0.5])
def test_in_steady_braking_the_front_force_exceeds_the_rear_although_the_rear_brakes_give_more(
        runs_4x4, accel_g):
    truth = runs_4x4[accel_g]
    assert steady(truth, 'rear_brake_nm') > steady(truth, 'front_brake_nm')
    assert steady(truth, 'B_f_n') > 1.05 * steady(truth, 'B_r_n')
    assert steady(truth, 'mf_prime_nm') > 0.0   # the driveline carries rear braking forward


@pytest.mark.parametrize('accel_g', [-0.3, -0.5])
def test_the_runs_reach_their_target_deceleration(runs_4x4, accel_g):
    assert steady(runs_4x4[accel_g], 'decel_g') == pytest.approx(-accel_g, rel=0.03)


def test_the_100_pct_pole_height_at_minus_0_3_g_is_above_that_at_minus_0_5_g(runs_4x4):
    high, low = steady(runs_4x4[-0.3], 'hsf_100_m'), steady(runs_4x4[-0.5], 'hsf_100_m')
    assert high > low + 0.02
    # Table 3: 387.7 mm and 350.0 mm; the open tyre model lands within 25 mm of both.
    assert high == pytest.approx(0.3877, abs=0.025)
    assert low == pytest.approx(0.350, abs=0.025)


@pytest.mark.parametrize('accel_g', [-0.3, -0.5])
def test_alpha_is_positive_once_the_braking_has_built_up(runs_4x4, accel_g):
    truth = runs_4x4[accel_g]
    built = truth['time_s'] >= BUILT_UP_S
    assert np.all(truth['alpha'][built] > 0.0)
    assert np.all(np.isnan(truth['alpha'][truth['time_s'] < PAPER_BRAKE_START_S]))


@pytest.mark.parametrize('accel_g', [-0.3, -0.5])
def test_gamma_alpha_and_h0_move_while_the_braking_builds_up(runs_4x4, accel_g):
    truth = runs_4x4[accel_g]
    t = truth['time_s']
    build = (t > PAPER_BRAKE_START_S + 0.05) & (t < BUILT_UP_S)
    assert np.ptp(truth['gamma_deg'][build]) > 5.0
    assert np.ptp(truth['alpha'][build]) > 0.3
    assert np.ptp(truth['h0_m'][build]) > 0.01
    # ... and settle to different steady values at the two decelerations (Fig. 10).
    if accel_g == -0.5:
        other = runs_4x4[-0.3]
        assert abs(steady(truth, 'gamma_deg') - steady(other, 'gamma_deg')) > 2.0
        assert abs(steady(truth, 'h0_m') - steady(other, 'h0_m')) > 0.005


TABLE_2 = [  # brakes, accel_g, steady pitch in deg (Table 2, analytical, horizontal arms)
    ('hub', -0.3, 0.20), ('hub', -0.5, 0.33), ('body', -0.3, 0.33), ('body', -0.5, 0.55)]


@pytest.mark.parametrize('brakes, accel_g, pitch_deg', TABLE_2)
def test_4x2_rigid_tyre_runs_land_on_table_2_with_the_brake_ratio_force_split(
        brakes, accel_g, pitch_deg):
    params = load_params().replace(driveline='4x2', brake_location=brakes)
    truth = run_scenario(params, 'brake', accel_g, profile='noise-free', rigid_tyres=True).truth
    assert steady(truth, 'pitch_deg') == pytest.approx(pitch_deg, abs=0.03)
    # The brake ratio gives B_f/B_r = 0.5265 for massless wheels; the wheels' spin inertia
    # takes a few per cent of each axle's brake torque, and at -0.5 g the rear tyres of a
    # 4x2 run near their peak (20 % slip), so their wheels decelerate less than the ground.
    assert steady(truth, 'bf_over_br') == pytest.approx(0.5265, rel=0.015)
    # Table 2: Eqs. (10), (18). With body brakes h_0 = M_f'/B_f also holds the torque that
    # decelerates the front wheels (+6 mm), and at -0.5 g the force split adds 4 mm.
    assert steady(truth, 'hsf_100_m') == pytest.approx(0.5847 if brakes == 'hub' else 0.6776,
                                                       abs=0.015)


@pytest.mark.parametrize('brakes, hsf_100', [('hub', 0.5847), ('body', 0.6776)])
def test_a_4x2_pole_on_the_100_pct_line_keeps_the_body_level(brakes, hsf_100):
    params = load_params().replace(driveline='4x2', brake_location=brakes,
                                   pole_height_m=hsf_100)
    truth = run_scenario(params, 'brake', -0.5, profile='noise-free', rigid_tyres=True).truth
    assert abs(steady(truth, 'pitch_deg')) < 0.03
