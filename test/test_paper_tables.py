"""The paper's Tables 2-4 reproduced from the shipped configuration of the paper tractor.

Tolerances: the paper prints h_sf to 0.1 mm and pitch to 0.01 deg. Its h_sf values of Table 2
(584.7/677.6 mm) come from the multibody force split, which is 0.1 % off the ideal brake ratio
(0.5265 gives 585.4/678.3 mm), hence 1 mm. Its analytic pitch values carry the same split and
two-digit rounding; with the per-wheel-station reading of k_f ours are 0.01-0.02 deg lower,
hence 0.03 deg (a factor-two misreading of k_f would be off by 0.2-0.5 deg and fail).
"""

import math

import numpy as np
import pytest

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.antidive import (
    anti_dive_line, forces_4x2, forces_from_ratio, total_force_from_decel)
from tractor_pitch_ros.core.pitch import predicted_pitch_rad, steady_pitch_rad, tyre_pitch_rad

PAPER = load_params()

# Table 2: (brakes, accel g, h_sf 100 % mm, current h_sf mm, analytic pitch deg)
TABLE_2 = [
    ('hub', -0.3, 584.7, 450.0, 0.20),
    ('hub', -0.5, 584.7, 450.0, 0.33),
    ('hub', -0.3, 584.7, 584.7, 0.00),
    ('hub', -0.5, 584.7, 584.7, 0.00),
    ('body', -0.3, 677.6, 450.0, 0.33),
    ('body', -0.5, 677.6, 450.0, 0.55),
    ('body', -0.3, 677.6, 677.6, 0.00),
    ('body', -0.5, 677.6, 677.6, 0.00),
]

# Table 3 (4x4, brakes on the hubs): (accel g, h_sf 100 % mm, current h_sf mm, pitch deg, label)
TABLE_3 = [
    (-0.3, 387.7, 450.0, -0.15, '>100'),
    (-0.5, 350.0, 450.0, -0.46, '>100'),
    (-0.3, 387.7, 350.0, 0.09, '<100'),
    (-0.5, 350.0, 350.0, 0.00, '100'),
]

# Table 4: (accel g, h_sf mm, suspension pitch, Eq. (39) pitch, total pitch), deg
TABLE_4 = [
    (-0.3, 450.0, -0.15, 0.36, 0.21),
    (-0.5, 450.0, -0.46, 0.60, 0.14),
    (-0.3, 350.0, 0.09, 0.36, 0.45),
    (-0.5, 350.0, 0.00, 0.60, 0.60),
]


def params_4x2(brakes: str, pole_height_m: float):
    return PAPER.replace(driveline='4x2', brake_location=brakes, pole_height_m=pole_height_m)


@pytest.mark.parametrize('brakes, accel_g, hsf_100_mm, hsf_mm, pitch_deg', TABLE_2)
def test_table_2_is_reproduced_within_1_mm_and_0_03_deg(brakes, accel_g, hsf_100_mm, hsf_mm,
                                                         pitch_deg):
    params = params_4x2(brakes, hsf_mm / 1000.0)
    forces = forces_4x2(params, total_force_from_decel(params, accel_g))
    line = anti_dive_line(params, forces)
    np.testing.assert_allclose(line.hsf_100_m * 1000.0, hsf_100_mm, atol=1.0)
    np.testing.assert_allclose(math.degrees(steady_pitch_rad(params, forces)), pitch_deg,
                               atol=0.03)
    if hsf_mm < hsf_100_mm:
        assert line.anti_dive_pct < 100.0


def test_table_2_brake_ratio_reads_as_torque_at_the_brakes():
    np.testing.assert_allclose(PAPER.front_to_rear_force_ratio_4x2, 0.5265, atol=1e-4)


def implied_front_share(accel_g: float) -> float:
    """B_f share implied by Table 3's analytic pitch rows at one deceleration.

    Each row gives phi = m|x''| s l (h_sf,100 - h_sf) / (l_sf k_f l^2) (Eq. 25 with the 100 %
    condition Eq. 26 substituted), linear in the share s: least squares over the rows whose
    pole is off the line.
    """
    m_a = total_force_from_decel(PAPER, accel_g)
    k_l2 = PAPER.front_suspension_stiffness_n_m * PAPER.wheelbase_m ** 2
    rows = [r for r in TABLE_3 if r[0] == accel_g and r[1] != r[2]]
    slope = np.array([m_a * PAPER.wheelbase_m * (h100 - hsf) / 1000.0
                      / (PAPER.pole_distance_m * k_l2) for _, h100, hsf, _, _ in rows])
    phi = np.radians([r[3] for r in rows])
    return float(slope @ phi / (slope @ slope))


def table_3_forces(accel_g: float):
    """Forces of a Table 3 deceleration: its printed h_sf,100 plus the implied share."""
    share = implied_front_share(accel_g)
    h100 = next(r[1] for r in TABLE_3 if r[0] == accel_g) / 1000.0
    body = PAPER.body()
    h0 = h100 - PAPER.pole_distance_m * body.cg_height_m / (PAPER.wheelbase_m * share)
    beta = h0 / (PAPER.front_hub_ratio * PAPER.front_wheel_radius_m)
    alpha = beta / (1.0 - beta)
    total = total_force_from_decel(PAPER, accel_g)
    return forces_from_ratio(PAPER, total, share / (1.0 - share), alpha), share, alpha


@pytest.mark.parametrize('accel_g, hsf_100_mm, hsf_mm, pitch_deg, label', TABLE_3)
def test_table_3_rows_follow_from_its_h_sf_and_one_share_per_deceleration(
        accel_g, hsf_100_mm, hsf_mm, pitch_deg, label):
    forces, _, _ = table_3_forces(accel_g)
    params = PAPER.replace(pole_height_m=hsf_mm / 1000.0)
    line = anti_dive_line(params, forces)
    np.testing.assert_allclose(line.hsf_100_m * 1000.0, hsf_100_mm, atol=1e-6)
    np.testing.assert_allclose(math.degrees(steady_pitch_rad(params, forces)), pitch_deg,
                               atol=0.01)
    pct = line.anti_dive_pct
    assert {'>100': pct > 100.0, '<100': pct < 100.0, '100': abs(pct - 100.0) < 1e-9}[label]


def test_table_3_minus_0_3_g_rows_imply_the_same_front_share():
    m_a = total_force_from_decel(PAPER, -0.3)
    k_l2 = PAPER.front_suspension_stiffness_n_m * PAPER.wheelbase_m ** 2
    shares = [math.radians(phi) * PAPER.pole_distance_m * k_l2
              / (m_a * PAPER.wheelbase_m * (h100 - hsf) / 1000.0)
              for a, h100, hsf, phi, _ in TABLE_3 if a == -0.3]
    # 0.005 deg of rounding on 0.09 deg is 6 %: the shares agree within that.
    np.testing.assert_allclose(shares[0], shares[1], rtol=0.06)


def test_table_3_implied_split_matches_the_papers_4x4_findings():
    _, share_3, alpha_3 = table_3_forces(-0.3)
    _, share_5, alpha_5 = table_3_forces(-0.5)
    # Front force exceeds the rear although the rear brakes give more torque (Fig. 8),
    # more so at -0.5 g; alpha > 0 once braking has built up (Fig. 10B).
    assert 0.5 < share_3 < share_5 < 0.75
    assert 0.0 < alpha_3 < alpha_5


@pytest.mark.parametrize('accel_g, hsf_mm, susp_deg, tyre_deg, total_deg', TABLE_4)
def test_table_4_total_pitch_is_the_sum_of_suspension_and_tyre_pitch(accel_g, hsf_mm,
                                                                      susp_deg, tyre_deg,
                                                                      total_deg):
    np.testing.assert_allclose(susp_deg + tyre_deg, total_deg, atol=1e-9)
    forces, _, _ = table_3_forces(accel_g)
    params = PAPER.replace(pole_height_m=hsf_mm / 1000.0)
    np.testing.assert_allclose(
        predicted_pitch_rad(params, forces),
        steady_pitch_rad(params, forces) + tyre_pitch_rad(params, forces.total_n), rtol=1e-12)
    np.testing.assert_allclose(math.degrees(steady_pitch_rad(params, forces)), susp_deg,
                               atol=0.01)


@pytest.mark.parametrize('accel_g, table_deg', [(-0.3, 0.36), (-0.5, 0.60)])
def test_table_4_tyre_pitch_is_the_maximum_eq_39_allows(accel_g, table_deg):
    total = total_force_from_decel(PAPER, accel_g)
    ours = math.degrees(tyre_pitch_rad(PAPER, total))
    body = PAPER.body()
    series = math.degrees(total * body.cg_height_m / PAPER.wheelbase_m ** 2 * (
        1.0 / (2.0 * PAPER.front_tyre_stiffness_n_m) + 1.0 / (2.0 * PAPER.rear_tyre_stiffness_n_m)))
    np.testing.assert_allclose(ours, series, rtol=1e-4)
    for l_f in np.linspace(0.05, PAPER.wheelbase_m - 0.05, 41):
        other = PAPER.replace(cg_to_front_axle_m=float(l_f))
        assert math.degrees(tyre_pitch_rad(other, total)) <= ours + 1e-9
    assert ours < table_deg
    np.testing.assert_allclose(ours / table_deg, 0.833, atol=0.01)
