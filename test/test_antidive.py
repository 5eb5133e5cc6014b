"""Every case of the 100 % line, singular points included (Eqs. 10-11, 18-19, 26-28, 36-38)."""

import math

import numpy as np
import pytest

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.antidive import (
    alpha_from_beta, anti_dive_line, AxleForces, beta_from_alpha, forces_4x2, forces_from_ratio,
    total_force_from_decel)
from tractor_pitch_ros.core.errors import OperatingPointError
from tractor_pitch_ros.core.pitch import steady_pitch_rad

PAPER = load_params()
TAU_RF = PAPER.front_hub_ratio * PAPER.front_wheel_radius_m
H_OVER_L = PAPER.cg_height_m / PAPER.wheelbase_m
BRAKING = total_force_from_decel(PAPER, -0.5)
TRACTION = total_force_from_decel(PAPER, 0.3)


def line_of(alpha, ratio=2.0, total=BRAKING, params=PAPER):
    return anti_dive_line(params, forces_from_ratio(params, total, ratio, alpha))


def test_brakes_on_hubs_4x2_give_eq_11():
    params = PAPER.replace(driveline='4x2', brake_location='hub')
    line = anti_dive_line(params, forces_4x2(params, BRAKING))
    ratio = params.front_to_rear_force_ratio_4x2
    np.testing.assert_allclose(math.tan(math.radians(line.gamma_deg)),
                               H_OVER_L * (1.0 + ratio) / ratio)
    assert line.h0_m == 0.0
    assert line.alpha == 0.0


def test_brakes_on_body_4x2_give_eq_19():
    params = PAPER.replace(driveline='4x2', brake_location='body')
    line = anti_dive_line(params, forces_4x2(params, BRAKING))
    np.testing.assert_allclose(line.h0_m, TAU_RF)
    assert line.alpha == math.inf
    np.testing.assert_allclose(line.beta, 1.0)


@pytest.mark.parametrize('alpha', [0.0, 0.5, 1.36, 10.0, -0.3, -0.9])
def test_4x4_line_is_eq_28(alpha):
    line = line_of(alpha)
    expected = H_OVER_L * 1.5 / 1.0 * PAPER.pole_distance_m + alpha / (1 + alpha) * TAU_RF
    np.testing.assert_allclose(line.hsf_100_m, expected, rtol=1e-12)
    np.testing.assert_allclose(line.h0_m, alpha / (1 + alpha) * TAU_RF, rtol=1e-12)
    np.testing.assert_allclose(line.alpha, alpha, rtol=1e-9, atol=1e-12)


def test_alpha_between_minus_one_and_zero_puts_h0_below_the_road():
    assert line_of(-0.5).h0_m < 0.0
    assert line_of(-0.99).h0_m < line_of(-0.5).h0_m


def test_alpha_to_infinity_is_the_limit_of_brakes_on_the_body():
    np.testing.assert_allclose(line_of(1e12).h0_m, line_of(math.inf).h0_m, rtol=1e-9)
    np.testing.assert_allclose(line_of(math.inf).h0_m, TAU_RF)


def test_alpha_minus_one_means_no_front_force_and_a_vertical_line():
    line = line_of(-1.0, ratio=0.0)
    assert line.braking_front_n == 0.0
    assert line.gamma_deg == 90.0
    assert line.hsf_100_m == math.inf
    with pytest.raises(OperatingPointError, match='alpha = -1 requires B_f = 0'):
        line_of(-1.0, ratio=1.0)


def test_alpha_below_minus_one_gives_negative_front_force_and_negative_gamma():
    # M_f' < -M_brk: B_f < 0 while B_f + B_r > 0 (Section 3.2, third case).
    # beta = alpha/(1 + alpha) = 2 is alpha = -2.
    forces = AxleForces(-1000.0, BRAKING + 1000.0, 2.0 * TAU_RF * -1000.0)
    line = anti_dive_line(PAPER, forces)
    assert line.alpha < -1.0
    assert -90.0 < line.gamma_deg < 0.0


def test_front_force_through_zero_turns_gamma_to_90_deg_continuously():
    gammas = [anti_dive_line(PAPER, AxleForces(b_f, BRAKING - b_f, 0.0)).gamma_deg
              for b_f in (1.0, 1e-3, 0.0)]
    assert gammas[0] < gammas[1] < gammas[2] == 90.0
    np.testing.assert_allclose(gammas[1], 90.0, atol=1e-3)


def test_rear_wheel_drive_traction_needs_a_vertical_arm_eq_37():
    params = PAPER.replace(driveline='4x2')
    line = anti_dive_line(params, forces_4x2(params, TRACTION))
    assert line.gamma_deg == 90.0
    assert line.hsf_100_m == -math.inf
    assert line.residual_nm(0.0, 123.0) == 0.0


def test_front_wheel_drive_traction_is_eq_38():
    forces = forces_from_ratio(PAPER, TRACTION, math.inf, math.inf)
    line = anti_dive_line(PAPER, forces)
    np.testing.assert_allclose(line.hsf_100_m / PAPER.pole_distance_m,
                               H_OVER_L + TAU_RF / PAPER.pole_distance_m, rtol=1e-12)


def test_4x4_anti_lift_is_eq_36():
    line = line_of(math.inf, ratio=0.8, total=TRACTION)
    np.testing.assert_allclose(line.hsf_100_m / PAPER.pole_distance_m,
                               H_OVER_L * 1.8 / 0.8 + TAU_RF / PAPER.pole_distance_m,
                               rtol=1e-12)


def test_suspended_rigid_axle_has_no_vertical_shift():
    rigid = PAPER.replace(suspension_type='rigid_axle')
    line = line_of(math.inf, params=rigid)
    assert line.h0_m == 0.0
    np.testing.assert_allclose(line.hsf_100_m, H_OVER_L * 1.5 * PAPER.pole_distance_m)


def test_no_force_at_all_leaves_the_line_undefined_not_nan():
    line = anti_dive_line(PAPER, AxleForces(0.0, 0.0, 0.0))
    for name in ('gamma_deg', 'h0_m', 'hsf_100_m', 'anti_dive_pct', 'alpha', 'front_share'):
        assert getattr(line, name) is None


def test_pole_on_the_line_has_100_percent_and_no_pitch():
    forces = forces_from_ratio(PAPER, BRAKING, 2.0, 1.0)
    line = anti_dive_line(PAPER, forces)
    on_line = anti_dive_line(PAPER, forces, pole_height_m=line.hsf_100_m)
    np.testing.assert_allclose(on_line.anti_dive_pct, 100.0)
    np.testing.assert_allclose(steady_pitch_rad(PAPER, forces, pole_height_m=line.hsf_100_m),
                               0.0, atol=1e-15)


@pytest.mark.parametrize('alpha', [0.0, 0.25, 3.0, -0.5, math.inf])
def test_alpha_and_beta_are_inverse(alpha):
    assert alpha_from_beta(beta_from_alpha(alpha)) == pytest.approx(alpha)


@pytest.mark.parametrize('bad', [math.nan, math.inf])
def test_forces_must_be_finite(bad):
    with pytest.raises(OperatingPointError, match='braking_front_n must be finite'):
        AxleForces(bad, 1.0)
