"""Properties over random valid tractors and operating points (hypothesis)."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np

from tractor_pitch_ros.core.antidive import anti_dive_line, forces_from_ratio
from tractor_pitch_ros.core.params import TractorParams
from tractor_pitch_ros.core.pitch import pitch_moment_nm, steady_pitch_rad


@st.composite
def tractors(draw):
    wheelbase = draw(st.floats(1.5, 4.0))
    return TractorParams(
        mass_kg=draw(st.floats(1000.0, 20000.0)),
        pitch_inertia_kg_m2=draw(st.floats(500.0, 50000.0)),
        wheelbase_m=wheelbase,
        cg_height_m=draw(st.floats(0.5, 1.5)),
        cg_to_front_axle_m=wheelbase * draw(st.floats(0.2, 0.8)),
        front_wheel_radius_m=draw(st.floats(0.3, 0.8)),
        rear_wheel_radius_m=draw(st.floats(0.5, 1.0)),
        front_suspension_stiffness_n_m=draw(st.floats(2e4, 1e6)),
        pole_distance_m=draw(st.floats(0.1, 2.0)),
        pole_height_m=draw(st.floats(0.0, 1.5)),
        suspension_type=draw(st.sampled_from(['independent', 'rigid_axle'])),
        front_hub_ratio=draw(st.floats(0.1, 0.5)),
    )


@st.composite
def operating_points(draw):
    """(tractor, acceleration in g, B_f/B_r, alpha) with a non-zero front force."""
    params = draw(tractors())
    accel = draw(st.floats(0.05, 0.8)) * draw(st.sampled_from([-1.0, 1.0]))
    ratio = draw(st.floats(0.05, 20.0))
    alpha = draw(st.one_of(st.floats(-0.95, 50.0), st.just(math.inf)))
    return params, accel, ratio, alpha


def forces(params, accel_g, ratio, alpha):
    total = -params.body().mass_kg * accel_g * 9.80665
    return forces_from_ratio(params, total, ratio, alpha)


@settings(max_examples=200, deadline=None)
@given(operating_points())
def test_pitch_is_zero_on_the_100_percent_line(point):
    params, accel, ratio, alpha = point
    f = forces(params, accel, ratio, alpha)
    h100 = anti_dive_line(params, f).hsf_100_m
    scale = abs(f.total_n) * params.cg_height_m
    assert abs(pitch_moment_nm(params, f, pole_height_m=h100)) <= 1e-9 * scale


@settings(max_examples=200, deadline=None)
@given(operating_points(), st.floats(0.005, 0.5))
def test_pitch_changes_sign_across_the_line(point, offset):
    params, accel, ratio, alpha = point
    f = forces(params, accel, ratio, alpha)
    h100 = anti_dive_line(params, f).hsf_100_m
    above = steady_pitch_rad(params, f, pole_height_m=h100 + offset)
    below = steady_pitch_rad(params, f, pole_height_m=h100 - offset)
    assert above * below < 0.0
    # Above the line the suspension over-compensates: nose up while braking (B_f > 0).
    assert math.copysign(1.0, above) == -math.copysign(1.0, f.braking_front_n)


@settings(max_examples=200, deadline=None)
@given(operating_points(), st.floats(0.1, 5.0))
def test_pitch_scales_linearly_with_deceleration(point, factor):
    params, accel, ratio, alpha = point
    base = steady_pitch_rad(params, forces(params, accel, ratio, alpha))
    scaled = steady_pitch_rad(params, forces(params, accel * factor, ratio, alpha))
    np.testing.assert_allclose(scaled, factor * base, rtol=1e-9, atol=1e-15)
