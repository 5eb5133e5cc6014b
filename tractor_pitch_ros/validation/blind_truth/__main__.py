"""Command line of the blind truth: one manoeuvre as DIR/bag, DIR/truth.csv."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tractor_pitch_ros.validation.blind_truth.run import generate
from tractor_pitch_ros.validation.blind_truth.sensors import CORNERS
from tractor_pitch_ros.validation.blind_truth.vehicle import (
    DEFAULT_SLIP_STIFFNESS_RATIO, BlindTruthError, Scenario, load_parameters, ros_parameters)

DEFAULT_CONFIG = Path(__file__).resolve().parents[3] / 'config' / 'paper_tractor.yaml'


def parser() -> argparse.ArgumentParser:
    """Build the argument parser."""
    p = argparse.ArgumentParser(prog='python -m tractor_pitch_ros.validation.blind_truth',
                                description=__doc__)
    p.add_argument('--config', type=Path, default=DEFAULT_CONFIG,
                   help='ROS parameter YAML of the vehicle (default: the paper tractor)')
    p.add_argument('--out', type=Path, required=True, help='output folder (DIR/bag, ...)')
    p.add_argument('--seed', type=int, default=0, help='seed of the sensor errors')
    p.add_argument('--accel-g', type=float, default=-0.5,
                   help='target acceleration in g: braking < 0, traction > 0')
    p.add_argument('--rates', choices=('standard', 'bus', 'iso'), default='standard')
    p.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    p.add_argument('--sensors', choices=('production', 'instrumented'), default='production')
    p.add_argument('--driveline', choices=('4x4', '4x2'))
    p.add_argument('--brakes', choices=('hub', 'body', 'rear'))
    p.add_argument('--slip-stiffness-ratio', type=float, default=DEFAULT_SLIP_STIFFNESS_RATIO,
                   help='front/rear per-load tyre slip stiffness coefficient')
    p.add_argument('--soil', choices=('road', 'field'), default='road')
    p.add_argument('--corner', choices=CORNERS, default='',
                   help='pin one constant sensor error at +-2 sigma')
    p.add_argument('--imu-orientation', action='store_true',
                   help='the IMU carries a measured pitch (0.1 deg bias 1 sigma)')
    p.add_argument('--mass-scale', type=float, default=1.0,
                   help='scale mass and pitch inertia (0.8..1.2), written to DIR/config.yaml')
    p.add_argument('--implement-kg', type=float, default=0.0,
                   help='rear-mounted implement mass (1 m behind the rear axle, 0.8 m high)')
    return p


def main(argv: list[str] | None = None) -> int:
    """Run; exit status 2 on bad input with one line naming it."""
    args = parser().parse_args(argv)
    overrides: dict[str, object] = {}
    if args.driveline:
        overrides['driveline'] = args.driveline
    if args.brakes:
        overrides['brake_location'] = args.brakes
    try:
        if not 0.5 <= args.mass_scale <= 1.5:
            raise BlindTruthError(f'--mass-scale {args.mass_scale}: allowed 0.5..1.5')
        if args.mass_scale != 1.0:
            params = ros_parameters(load_parameters(args.config))
            overrides['mass_kg'] = float(params['mass_kg']) * args.mass_scale
            overrides['pitch_inertia_kg_m2'] = (float(params['pitch_inertia_kg_m2'])
                                                * args.mass_scale)
        if args.implement_kg:
            overrides.update(implement_mass_kg=args.implement_kg, implement_x_m=-1.0,
                             implement_height_m=0.8,
                             implement_pitch_inertia_kg_m2=0.1 * args.implement_kg)
        scenario = Scenario(accel_g=args.accel_g, rates=args.rates, storage=args.storage,
                            sensors=args.sensors,
                            slip_stiffness_ratio=args.slip_stiffness_ratio, soil=args.soil,
                            corner=args.corner, imu_orientation=args.imu_orientation,
                            seed=args.seed, overrides=overrides)
        summary = generate(args.config, args.out, scenario)
    except (BlindTruthError, OSError) as err:
        print(f'blind_truth: error: {err}', file=sys.stderr)
        return 2
    print(json.dumps({k: round(v, 4) for k, v in summary.items()}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
