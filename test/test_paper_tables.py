"""
The paper's Tables 2-4 reproduced from the shipped configuration of the paper tractor.

Tolerances: the paper prints h_sf to 0.1 mm and pitch to 0.01 deg. Its h_sf values of Table 2
(584.7/677.6 mm) come from the multibody force split, which is 0.1 % off the ideal brake ratio
(0.5265 gives 585.4/678.3 mm), hence 1 mm. Its analytic pitch values carry the same split and
two-digit rounding; with the per-wheel-station reading of k_f ours are 0.01-0.02 deg lower,
hence 0.03 deg (a factor-two misreading of k_f would be off by 0.2-0.5 deg and fail).
"""

import math

import numpy as np
import pytest

from tractor_pitch_ros import paper
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.antidive import anti_dive_line, total_force_from_decel
from tractor_pitch_ros.core.pitch import predicted_pitch_rad, steady_pitch_rad, tyre_pitch_rad

PAPER = load_params()
TABLE_3 = [r[1:] for r in paper.TABLE_3]

# Table 4: (accel g, h_sf mm, suspension pitch, Eq. (39) pitch, total pitch), deg
TABLE_4 = [
    (-0.3, 450.0, -0.15, 0.36, 0.21),
    (-0.5, 450.0, -0.46, 0.60, 0.14),
    (-0.3, 350.0, 0.09, 0.36, 0.45),
    (-0.5, 350.0, 0.00, 0.60, 0.60),
]


@pytest.mark.parametrize('row', paper.TABLE_2)
def test_table_2_is_reproduced_within_1_mm_and_0_03_deg(row):
    hsf_100_mm, pitch_deg, anti_dive_pct = paper.table_2_computed(PAPER, row)
    np.testing.assert_allclose(hsf_100_mm, row.hsf_100_mm, atol=1.0)
    np.testing.assert_allclose(pitch_deg, row.pitch_deg, atol=0.03)
    if row.anti_dive == '<100':
        assert anti_dive_pct < 100.0


def test_table_2_brake_ratio_reads_as_torque_at_the_brakes():
    np.testing.assert_allclose(PAPER.front_to_rear_force_ratio_4x2, 0.5265, atol=1e-4)


def table_3_forces(accel_g: float):
    return paper.table_3_forces(PAPER, accel_g)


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
def test_table_4_total_pitch_is_the_sum_of_suspension_and_tyre_pitch(
        accel_g, hsf_mm, susp_deg, tyre_deg, total_deg):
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
    compliance = (1.0 / (2.0 * PAPER.front_tyre_stiffness_n_m)
                  + 1.0 / (2.0 * PAPER.rear_tyre_stiffness_n_m))
    series = math.degrees(total * body.cg_height_m / PAPER.wheelbase_m ** 2 * compliance)
    np.testing.assert_allclose(ours, series, rtol=1e-4)
    for l_f in np.linspace(0.05, PAPER.wheelbase_m - 0.05, 41):
        other = PAPER.replace(cg_to_front_axle_m=float(l_f))
        assert math.degrees(tyre_pitch_rad(other, total)) <= ours + 1e-9
    assert ours < table_deg
    np.testing.assert_allclose(ours / table_deg, 0.833, atol=0.01)
