"""core.design: the pole that minimises a duty cycle's pitch, against the core and the paper."""

import math

import numpy as np
import pytest

from tractor_pitch_ros import paper
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core import design
from tractor_pitch_ros.core.antidive import (
    anti_dive_line, forces_4x2, forces_from_ratio, total_force_from_decel)
from tractor_pitch_ros.core.errors import OperatingPointError, ParameterError
from tractor_pitch_ros.core.pitch import predicted_pitch_rad, steady_pitch_rad

PAPER = load_params()
CONFIGURED = (PAPER.pole_distance_m, PAPER.pole_height_m)


def point_4x2(accel_g, brakes='hub', weight=1.0):
    params = PAPER.replace(driveline='4x2', brake_location=brakes)
    forces = forces_4x2(params, total_force_from_decel(params, accel_g))
    return design.OperatingPoint(f'{accel_g} {brakes}', weight, accel_g, params, forces)


def point_table_3(accel_g, weight=1.0):
    forces, _, _ = paper.table_3_forces(PAPER, accel_g)
    return design.OperatingPoint(f'{accel_g}', weight, accel_g, PAPER, forces)


def fixed_lsf(l_sf=0.5):
    return design.Region.box((l_sf, l_sf), (0.0, 1.5))


def random_points(rng, n):
    points = []
    for k in range(n):
        accel = float(rng.uniform(-0.6, 0.4))
        implement = float(rng.choice([0.0, 800.0]))
        params = PAPER.replace(implement_mass_kg=implement)
        alpha = math.inf if accel > 0.0 else float(rng.uniform(-0.5, 2.0))
        forces = forces_from_ratio(params, total_force_from_decel(params, accel),
                                   float(rng.uniform(0.2, 2.5)), alpha)
        points.append(design.OperatingPoint(f'p{k}', float(rng.uniform(0.1, 3.0)), accel,
                                            params, forces))
    return points


@pytest.mark.parametrize('tyres', [False, True])
def test_pitch_map_equals_the_cores_pitch_at_every_pole(tyres):
    rng = np.random.default_rng(3)
    points = random_points(rng, 7)
    terms = design.pitch_terms(points, tyres=tyres)
    l_sf = rng.uniform(0.1, 1.5, 5)
    h_sf = rng.uniform(-0.2, 1.0, 5)
    got = design.pitch_map(terms, l_sf, h_sf)
    pitch = predicted_pitch_rad if tyres else steady_pitch_rad
    for i, point in enumerate(points):
        for j in range(5):
            params = point.params.replace(pole_distance_m=l_sf[j], pole_height_m=h_sf[j])
            np.testing.assert_allclose(got[i, j], pitch(params, point.forces), rtol=1e-10,
                                       atol=1e-15)


def test_hsf_100_equals_the_cores_line_and_the_objective_is_the_weighted_rms():
    rng = np.random.default_rng(4)
    points = random_points(rng, 6)
    terms = design.pitch_terms(points)
    for i, point in enumerate(points):
        line = anti_dive_line(point.params.replace(pole_distance_m=0.7), point.forces)
        np.testing.assert_allclose(design.hsf_100_m(terms, 0.7)[i], line.hsf_100_m)
    phi = design.pitch_map(terms, 0.6, 0.4)
    w = np.array([p.weight for p in points])
    np.testing.assert_allclose(design.objective_map(terms, 0.6, 0.4),
                               math.sqrt(np.sum(w * phi ** 2) / np.sum(w)))


@pytest.mark.parametrize('region', [None, design.Region.box((0.2, 1.2), (0.2, 0.9)),
                                    fixed_lsf(0.5), fixed_lsf(0.8)])
@pytest.mark.parametrize('accel_g, brakes', [(-0.3, 'hub'), (-0.5, 'body')])
def test_one_operating_point_has_its_optimum_on_its_100_pct_line(region, accel_g, brakes):
    point = point_4x2(accel_g, brakes)
    terms = design.pitch_terms([point])
    region = design.default_region(PAPER) if region is None else region
    l_opt, h_opt = design.optimal_pole(terms, region, CONFIGURED)
    np.testing.assert_allclose(design.pitch_map(terms, l_opt, h_opt), 0.0, atol=1e-12)
    np.testing.assert_allclose(h_opt, design.hsf_100_m(terms, l_opt)[0], atol=1e-9)
    assert region.contains(l_opt, h_opt, tol_m=1e-7)


def test_one_point_in_the_open_plane_takes_the_line_pole_nearest_the_configured_one():
    terms = design.pitch_terms([point_4x2(-0.5)])
    l_opt, h_opt = design.optimal_pole(terms, design.default_region(PAPER), CONFIGURED)
    # The 100 % line is straight: its foot from the configured pole is perpendicular to it.
    direction = np.array([1.0, design.hsf_100_m(terms, 1.0)[0] - design.hsf_100_m(terms, 0.0)[0]])
    np.testing.assert_allclose(np.dot(np.subtract(CONFIGURED, (l_opt, h_opt)), direction), 0.0,
                               atol=1e-9)


@pytest.mark.parametrize('brakes, expected_mm', [('hub', 585.4), ('body', 678.3)])
def test_paper_4x2_100_pct_pole_at_0_5_m_is_table_2(brakes, expected_mm):
    terms = design.pitch_terms([point_4x2(-0.3, brakes), point_4x2(-0.5, brakes)])
    np.testing.assert_allclose(design.hsf_100_m(terms, 0.5) * 1000.0, expected_mm, atol=0.05)
    # Both decelerations share the 4x2 line, so the pair's optimum at l_sf = 0.5 m is on it.
    _, h_opt = design.optimal_pole(terms, fixed_lsf(), CONFIGURED)
    np.testing.assert_allclose(h_opt * 1000.0, expected_mm, atol=0.05)


def test_paper_4x4_pair_lines_are_table_3():
    terms = design.pitch_terms([point_table_3(-0.3), point_table_3(-0.5)])
    np.testing.assert_allclose(design.hsf_100_m(terms, 0.5) * 1000.0, [387.7, 350.0],
                               atol=1e-6)


@pytest.mark.parametrize('w_03, w_05', [(1.0, 1.0), (3.0, 1.0), (1.0, 3.0), (10.0, 1.0)])
def test_paper_4x4_pair_optimum_lies_between_their_lines(w_03, w_05):
    terms = design.pitch_terms([point_table_3(-0.3, w_03), point_table_3(-0.5, w_05)])
    _, h_opt = design.optimal_pole(terms, fixed_lsf(), CONFIGURED)
    assert 0.350 < h_opt < 0.3877
    pitch = design.pitch_map(terms, 0.5, h_opt)
    assert pitch[0] > 0.0 > pitch[1]   # under-compensated at -0.3 g, over at -0.5 g


def test_paper_4x4_pair_optimum_moves_toward_the_heavier_weighted_point():
    def h_opt(w_03, w_05):
        terms = design.pitch_terms([point_table_3(-0.3, w_03), point_table_3(-0.5, w_05)])
        return design.optimal_pole(terms, fixed_lsf(), CONFIGURED)[1]
    heights = [h_opt(1.0, w) for w in (0.1, 0.5, 1.0, 2.0, 10.0)]
    assert np.all(np.diff(heights) < 0.0)   # from 387.7 toward 350.0 mm
    np.testing.assert_allclose(h_opt(1.0, 1e-6), 0.3877, atol=1e-4)
    np.testing.assert_allclose(h_opt(1e-6, 1.0), 0.3500, atol=1e-4)


REGIONS = [
    design.Region.box((0.3, 0.7), (0.45, 0.60)),
    design.Region.box((0.2, 1.5), (0.0, 0.2)),
    design.Region.box((0.45, 0.45), (0.2, 0.3)),
    design.Region.box((0.6, 0.6), (0.4, 0.4)),
    design.Region.polygon([[0.3, 0.2], [0.9, 0.25], [0.9, 0.5], [0.55, 0.3], [0.3, 0.6]]),
    design.Region.polygon([[0.2, 0.7], [1.2, 0.7], [1.2, 1.0]]),
]


@pytest.mark.parametrize('region', REGIONS)
def test_the_optimum_respects_the_region_and_beats_a_dense_grid_inside_it(region):
    rng = np.random.default_rng(5)
    terms = design.pitch_terms(random_points(rng, 9))
    l_opt, h_opt = design.optimal_pole(terms, region, CONFIGURED)
    assert region.contains(l_opt, h_opt, tol_m=1e-7)
    l_min, l_max, h_min, h_max = region.bounds
    ll, hh = np.meshgrid(np.linspace(l_min, l_max, 301), np.linspace(h_min, h_max, 301))
    inside = region.contains(ll, hh)
    best_grid = float(design.objective_map(terms, ll[inside], hh[inside]).min())
    assert float(design.objective_map(terms, l_opt, h_opt)) <= best_grid + 1e-12


def test_a_region_that_excludes_the_line_puts_the_optimum_on_its_boundary():
    terms = design.pitch_terms([point_4x2(-0.5)])   # 585.4 mm at 0.5 m
    region = design.Region.box((0.4, 0.6), (0.2, 0.5))
    l_opt, h_opt = design.optimal_pole(terms, region, CONFIGURED)
    np.testing.assert_allclose(h_opt, 0.5)    # the top edge, nearest the line
    assert 0.4 <= l_opt <= 0.6


def test_sensitivity_ends_are_at_plus_10_pct_of_the_objective():
    terms = design.pitch_terms([point_table_3(-0.3), point_table_3(-0.5, 2.0),
                                point_4x2(0.2)])
    l_opt, h_opt = design.optimal_pole(terms, design.default_region(PAPER), CONFIGURED)
    j_opt = float(design.objective_map(terms, l_opt, h_opt))
    ranges = design.sensitivity(terms, l_opt, h_opt)
    for h in ranges['h_sf_m']:
        np.testing.assert_allclose(design.objective_map(terms, l_opt, h), 1.1 * j_opt,
                                   rtol=1e-9)
    for l_sf in ranges['l_sf_m']:
        if math.isfinite(l_sf):
            np.testing.assert_allclose(design.objective_map(terms, l_sf, h_opt), 1.1 * j_opt,
                                       rtol=1e-9)
    assert ranges['h_sf_m'][0] < h_opt < ranges['h_sf_m'][1]


def test_peak_factor_is_the_exact_odes_overshoot():
    damping = 2000.0
    params = PAPER.replace(front_suspension_damping_n_s_m=damping)
    l2 = params.wheelbase_m ** 2
    omega = math.sqrt(params.front_suspension_stiffness_n_m * l2 / params.pitch_inertia_kg_m2)
    zeta = damping * l2 / (2.0 * params.pitch_inertia_kg_m2 * omega)
    step = 1.0 + math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta ** 2))
    np.testing.assert_allclose(design.peak_factor(params, 0.0), step, rtol=2e-3)
    assert 1.0 < design.peak_factor(params, 0.3) < step
    # The paper tractor's pitch mode is overdamped: the peak is the steady pitch.
    np.testing.assert_allclose(design.peak_factor(PAPER, 0.3), 1.0, atol=1e-4)


def test_transient_objective_scales_each_points_suspension_pitch():
    soft = PAPER.replace(front_suspension_damping_n_s_m=2000.0)
    forces = forces_4x2(soft.replace(driveline='4x2'), total_force_from_decel(soft, -0.3))
    point = design.OperatingPoint('p', 1.0, -0.3, soft, forces)
    steady = design.pitch_map(design.pitch_terms([point]), 0.5, 0.45)
    peak = design.pitch_map(design.pitch_terms([point], transient=True), 0.5, 0.45)
    np.testing.assert_allclose(peak, steady * design.peak_factor(soft, 0.3))


@pytest.mark.parametrize('make, match', [
    (lambda: design.Region.box((0.6, 0.4), (0.0, 1.0)), 'l_sf_m must be'),
    (lambda: design.Region.box((0.4, 0.6), (1.0, 0.0)), 'h_sf_m must be'),
    (lambda: design.Region.box((0.0, 0.6), (0.0, 1.0)), 'l_sf_m must be > 0'),
    (lambda: design.Region.polygon([[0.3, 0.3], [0.6, 0.3]]), 'at least 3'),
    (lambda: design.Region.polygon([[0.3, 0.3], [0.6, 0.6], [0.6, 0.3], [0.3, 0.6]]),
     'crosses itself'),
    (lambda: design.Region.polygon([[0.3, 0.3], [0.6, math.nan], [0.6, 0.3]]), 'finite'),
])
def test_bad_regions_are_refused_with_one_line(make, match):
    with pytest.raises(ParameterError, match=match):
        make()


def test_bad_duty_cycles_are_refused():
    with pytest.raises(OperatingPointError, match='no operating points'):
        design.pitch_terms([])
    with pytest.raises(OperatingPointError, match='sum to 0'):
        design.pitch_terms([point_4x2(-0.3, weight=0.0)])
    with pytest.raises(OperatingPointError, match='weight must be'):
        point_4x2(-0.3, weight=-1.0)
