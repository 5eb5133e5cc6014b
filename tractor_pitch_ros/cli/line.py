"""
``tractor-pitch line``: the 100 % anti-dive/anti-lift line and the pitch at one operating point.

For a 4x2 tractor the force split and alpha follow from the configuration (Section 3.1); for a
4x4 they are not statically determined (Section 3.2) and must be given (``--bf-over-br``,
``--alpha``), e.g. from ``tractor-pitch analyze`` of a recorded run.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any, Optional

from tractor_pitch_ros.cli.arguments import add_accel_g, finite, finite_or_inf
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.antidive import (
    AxleForces, anti_dive_line, forces_4x2, forces_from_ratio, total_force_from_decel)
from tractor_pitch_ros.core.errors import OperatingPointError
from tractor_pitch_ros.core.params import TractorParams
from tractor_pitch_ros.core.pitch import (
    cancelling_front_force_n, pitch_moment_nm, steady_pitch_rad, tyre_pitch_rad)


def register(subparsers: Any) -> None:
    """Add the ``line`` subcommand."""
    parser = subparsers.add_parser(
        'line', help='100 %% anti-dive/anti-lift line and pitch at one operating point',
        description=__doc__)
    parser.add_argument('--config', type=Path, default=None,
                        help='ROS parameter YAML of the tractor (default: the paper tractor)')
    add_accel_g(parser, -0.5, 'longitudinal acceleration in g with the paper\'s sign: '
                'negative braking (anti-dive line), positive traction (anti-lift line); '
                'default -0.5')
    parser.add_argument('--bf-over-br', type=finite_or_inf, default=None, metavar='R',
                        help='front/rear longitudinal force ratio B_f/B_r (or T_f/T_r); '
                        'required for 4x4')
    parser.add_argument('--alpha', type=finite_or_inf, default=None, metavar='A|inf',
                        help='driveline torque ratio alpha = M_f\'/M_brk of Eq. (21); '
                        'required for 4x4 braking')
    parser.add_argument('--hsf', type=finite, default=None, metavar='M',
                        help='actual pole height h_sf, m (default: the config\'s)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.set_defaults(handler=run)


def operating_forces(params: TractorParams, accel_g: float, bf_over_br: Optional[float],
                     alpha: Optional[float]) -> AxleForces:
    """Compute the forces of the operating point from the configuration and the overrides."""
    total = total_force_from_decel(params, accel_g)
    if bf_over_br is None and alpha is None and params.driveline == '4x2':
        return forces_4x2(params, total)
    if accel_g > 0.0 and alpha is None:
        # Traction: the whole front torque comes through the driveline (Eq. 33).
        alpha = math.inf
    if bf_over_br is None or alpha is None:
        if params.driveline == '4x4':
            raise OperatingPointError(
                '4x4: B_f/B_r and alpha are not statically determined (Section 3.2); give '
                '--bf-over-br and --alpha (e.g. from `tractor-pitch analyze`)')
        default = forces_4x2(params, total)
        line = anti_dive_line(params, default)
        bf_over_br = line.bf_over_br if bf_over_br is None else bf_over_br
        alpha = line.alpha if alpha is None else alpha
    return forces_from_ratio(params, total, bf_over_br, alpha)


def line_report(params: TractorParams, forces: AxleForces) -> dict[str, Any]:
    """Every quantity of the operating point; inf as is, undefined (0/0) as None."""
    line = anti_dive_line(params, forces)
    return {
        'mode': 'anti-lift' if forces.total_n < 0.0 else 'anti-dive',
        'B_f_n': forces.braking_front_n,
        'B_r_n': forces.braking_rear_n,
        'mf_prime_nm': forces.front_driveline_torque_nm,
        'bf_share': line.front_share,
        'bf_over_br': line.bf_over_br,
        'alpha': line.alpha,
        'gamma_deg': line.gamma_deg,
        'h0_m': line.h0_m,
        'hsf_100_m': line.hsf_100_m,
        'hsf_m': params.pole_height_m,
        'lsf_m': params.pole_distance_m,
        'anti_dive_pct': line.anti_dive_pct,
        'pitch_moment_nm': pitch_moment_nm(params, forces),
        'cancelling_front_force_n': cancelling_front_force_n(params, forces),
        'pitch_ss_deg': math.degrees(steady_pitch_rad(params, forces)),
        'pitch_tyre_deg': math.degrees(tyre_pitch_rad(params, forces.total_n)),
        'pitch_total_deg': math.degrees(steady_pitch_rad(params, forces)
                                        + tyre_pitch_rad(params, forces.total_n)),
    }


def _json_value(value: Any) -> Any:
    """JSON has no infinity: write it as the string "inf" / "-inf"."""
    if isinstance(value, float) and math.isinf(value):
        return 'inf' if value > 0 else '-inf'
    return value


LABELS = {
    'mode': ('', 'line'),
    'B_f_n': ('N', 'front braking force B_f'),
    'B_r_n': ('N', 'rear braking force B_r'),
    'mf_prime_nm': ('N m', "driveline torque at front hub input M_f'"),
    'bf_share': ('', 'front share B_f/(B_f+B_r)'),
    'bf_over_br': ('', 'B_f/B_r'),
    'alpha': ('', 'alpha (Eq. 21)'),
    'gamma_deg': ('deg', 'slope gamma (Eq. 27)'),
    'h0_m': ('m', 'vertical shift h_0 (Eq. 27)'),
    'hsf_100_m': ('m', 'h_sf for 100 % at l_sf (Eq. 28)'),
    'hsf_m': ('m', 'actual pole height h_sf'),
    'lsf_m': ('m', 'pole distance l_sf'),
    'anti_dive_pct': ('%', 'anti-dive / anti-lift of the actual pole'),
    'pitch_moment_nm': ('N m', 'pitch moment about the rear axle Q'),
    'cancelling_front_force_n': ('N', 'front force cancelling Q (Q/l)'),
    'pitch_ss_deg': ('deg', 'steady suspension pitch (Eq. 25)'),
    'pitch_tyre_deg': ('deg', 'tyre pitch (Eq. 39)'),
    'pitch_total_deg': ('deg', 'total pitch (Table 4 sum)'),
}


def format_value(value: Any) -> str:
    """Human-readable value: 'undefined' for None, 'inf' for infinities."""
    if value is None:
        return 'undefined'
    if isinstance(value, str):
        return value
    if math.isinf(value):
        return 'inf' if value > 0 else '-inf'
    return f'{value:.4g}' if abs(value) < 1e5 else f'{value:.0f}'


def run(args: argparse.Namespace) -> int:
    """Print the report of one operating point as a table or JSON."""
    params = load_params(args.config)
    if args.hsf is not None:
        params = params.replace(pole_height_m=args.hsf)
    forces = operating_forces(params, args.accel_g, args.bf_over_br, args.alpha)
    report = line_report(params, forces)
    if args.json:
        print(json.dumps({k: _json_value(v) for k, v in report.items()}, allow_nan=False))
        return 0
    for key, value in report.items():
        unit, label = LABELS[key]
        print(f'{label:<44} {format_value(value):>12} {unit}')
    return 0
