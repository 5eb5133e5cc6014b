"""
The paper's printed results (Tables 2-4) and their comparison with the core's formulas.

Reference data for the tests and for ``make demo``. Table 3's multibody force split and alpha
are not printed: :func:`table_3_forces` recovers them from the table itself (its h_sf for 100 %
plus the B_f share that its analytic pitch rows imply).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from tractor_pitch_ros.core.antidive import (
    anti_dive_line, AxleForces, forces_4x2, forces_from_ratio, total_force_from_decel)
from tractor_pitch_ros.core.params import TractorParams
from tractor_pitch_ros.core.pitch import steady_pitch_rad, tyre_pitch_rad


class Row(NamedTuple):
    """One analytic row: configuration, acceleration, h_sf for 100 %, actual h_sf, pitch."""

    brakes: str
    accel_g: float
    hsf_100_mm: float
    hsf_mm: float
    pitch_deg: float
    anti_dive: str


TABLE_2 = (
    Row('hub', -0.3, 584.7, 450.0, 0.20, '<100'),
    Row('hub', -0.5, 584.7, 450.0, 0.33, '<100'),
    Row('hub', -0.3, 584.7, 584.7, 0.00, '100'),
    Row('hub', -0.5, 584.7, 584.7, 0.00, '100'),
    Row('body', -0.3, 677.6, 450.0, 0.33, '<100'),
    Row('body', -0.5, 677.6, 450.0, 0.55, '<100'),
    Row('body', -0.3, 677.6, 677.6, 0.00, '100'),
    Row('body', -0.5, 677.6, 677.6, 0.00, '100'),
)
"""Table 2: 4x2, brakes on the hubs or on the body (Eqs. 10, 18), l_sf = 0.5 m."""

TABLE_3 = (
    Row('hub', -0.3, 387.7, 450.0, -0.15, '>100'),
    Row('hub', -0.5, 350.0, 450.0, -0.46, '>100'),
    Row('hub', -0.3, 387.7, 350.0, 0.09, '<100'),
    Row('hub', -0.5, 350.0, 350.0, 0.00, '100'),
)
"""Table 3: 4x4, brakes on the hubs (Eq. 27), l_sf = 0.5 m."""

TABLE_4_TYRE_DEG = {-0.3: 0.36, -0.5: 0.60}
"""Table 4's Eq. (39) column, deg (its total column is suspension + this)."""


def table_2_computed(params: TractorParams, row: Row) -> tuple[float, float, float]:
    """(h_sf for 100 % mm, steady pitch deg, anti-dive %) of a Table 2 row."""
    config = params.replace(driveline='4x2', brake_location=row.brakes,
                            pole_height_m=row.hsf_mm / 1000.0)
    forces = forces_4x2(config, total_force_from_decel(config, row.accel_g))
    line = anti_dive_line(config, forces)
    return (line.hsf_100_m * 1000.0, math.degrees(steady_pitch_rad(config, forces)),
            line.anti_dive_pct)


def implied_front_share(params: TractorParams, accel_g: float) -> float:
    """
    B_f share implied by Table 3's analytic pitch rows at one deceleration.

    With the 100 % condition (Eq. 26) substituted, Eq. (25) gives
    phi = (B_f + B_r) s l (h_sf,100 - h_sf) / (l_sf k_f l^2), linear in the share s: least
    squares over the rows whose pole is off the line.
    """
    total = total_force_from_decel(params, accel_g)
    k_l2 = params.front_suspension_stiffness_n_m * params.wheelbase_m ** 2
    rows = [r for r in TABLE_3 if r.accel_g == accel_g and r.hsf_100_mm != r.hsf_mm]
    slope = np.array([total * params.wheelbase_m * (r.hsf_100_mm - r.hsf_mm) / 1000.0
                      / (params.pole_distance_m * k_l2) for r in rows])
    phi = np.radians([r.pitch_deg for r in rows])
    return float(slope @ phi / (slope @ slope))


def table_3_forces(params: TractorParams, accel_g: float) -> tuple[AxleForces, float, float]:
    """
    Return (forces, share, alpha) of a Table 3 deceleration: its h_sf,100 plus the implied share.

    h_0 = h_sf,100 - l_sf (h/l) / s (Eq. 28), then beta = h_0/(tau R_f) and alpha follow.
    """
    share = implied_front_share(params, accel_g)
    h100 = next(r.hsf_100_mm for r in TABLE_3 if r.accel_g == accel_g) / 1000.0
    body = params.body()
    h0 = h100 - params.pole_distance_m * body.cg_height_m / (params.wheelbase_m * share)
    beta = h0 / (params.front_hub_ratio * params.front_wheel_radius_m)
    alpha = beta / (1.0 - beta)
    total = total_force_from_decel(params, accel_g)
    return forces_from_ratio(params, total, share / (1.0 - share), alpha), share, alpha


def comparison_report(params: TractorParams) -> str:
    """Tables 2-4 side by side with the values the core computes from ``params``."""
    lines = ['Table 2 (4x2): paper vs computed (Eqs. 10, 18 and 9, 17)',
             f'{"brakes":<6} {"accel":>6} {"h_sf,100 paper":>15} {"computed":>9} '
             f'{"h_sf":>6} {"pitch paper":>12} {"computed":>9} {"anti-dive":>10}']
    for row in TABLE_2:
        hsf100, pitch, pct = table_2_computed(params, row)
        lines.append(f'{row.brakes:<6} {row.accel_g:>5.1f}g {row.hsf_100_mm:>12.1f} mm '
                     f'{hsf100:>6.1f} mm {row.hsf_mm:>6.1f} {row.pitch_deg:>8.2f} deg '
                     f'{pitch:>5.2f} deg {pct:>8.1f} %')
    lines += ['', 'Table 3 (4x4, hub brakes): split implied by the table, pitch paper vs computed',
              f'{"accel":>6} {"share":>6} {"alpha":>6} {"h_sf,100":>9} {"h_sf":>6} '
              f'{"pitch paper":>12} {"computed":>9} {"tyres Eq.39":>12} {"Table 4":>8}']
    for row in TABLE_3:
        forces, share, alpha = table_3_forces(params, row.accel_g)
        config = params.replace(pole_height_m=row.hsf_mm / 1000.0)
        pitch = math.degrees(steady_pitch_rad(config, forces))
        tyre = math.degrees(tyre_pitch_rad(config, forces.total_n))
        lines.append(f'{row.accel_g:>5.1f}g {share:>6.3f} {alpha:>6.2f} '
                     f'{row.hsf_100_mm:>6.1f} mm {row.hsf_mm:>6.1f} {row.pitch_deg:>8.2f} deg '
                     f'{pitch:>5.2f} deg {tyre:>8.2f} deg {TABLE_4_TYRE_DEG[row.accel_g]:>4.2f}')
    return '\n'.join(lines)
