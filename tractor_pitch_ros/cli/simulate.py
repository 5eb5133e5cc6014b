"""
``tractor-pitch simulate``: a truth-model manoeuvre as a rosbag2 bag plus ``truth.csv``.

Writes ``DIR/bag`` (the sensor topics of the input contract, as ``ros2 bag record`` would)
and ``DIR/truth.csv`` (the ground truth at every 4 ms integration step, the shared column
names first). Defaults: the paper tractor's -0.5 g 4x4 braking run with brakes on the hubs,
production sensors with the standard error profile, seed 0, mcap storage.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

from tractor_pitch_ros.bag.writer import STORAGES, prepare_bag_dir, write_bag, write_truth_csv
from tractor_pitch_ros.cli.arguments import add_accel_g, non_negative_int
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.errors import BagError, ManoeuvreError
from tractor_pitch_ros.core.params import BRAKE_LOCATIONS, DRIVELINES
from tractor_pitch_ros.sim.manoeuvres import load_manoeuvre
from tractor_pitch_ros.sim.run import run_scenario
from tractor_pitch_ros.sim.sensors import PROFILES, SENSOR_SETS


def register(subparsers: Any) -> None:
    """Add the ``simulate`` subcommand."""
    parser = subparsers.add_parser(
        'simulate', help='simulate a manoeuvre: rosbag2 bag of the sensors plus truth.csv',
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--config', type=Path, default=None,
                        help='ROS parameter YAML of the tractor (default: the paper tractor)')
    parser.add_argument('--manoeuvre', default='brake',
                        metavar='brake|traction|day|FILE.yaml',
                        help='the paper\'s braking run, a traction run, a stop-and-go day '
                        '(10 braking and traction events over 3 min), or a YAML file: a '
                        'torque profile or a day (docs/simulator.md; default: brake)')
    add_accel_g(parser, None, 'longitudinal acceleration in g with the paper\'s sign: '
                'negative for brake (default -0.5), positive for traction (default 0.2)')
    parser.add_argument('--driveline', choices=DRIVELINES, default=None,
                        help='override the config\'s driveline')
    parser.add_argument('--brakes', choices=BRAKE_LOCATIONS, default=None,
                        help='override the config\'s front brake location')
    parser.add_argument('--sensors', choices=SENSOR_SETS, default='production',
                        help='production (no hub torque) or instrumented (hub torque '
                        'transducers and IMU orientation); default production')
    parser.add_argument('--profile', choices=tuple(PROFILES), default='standard',
                        help='sensor error profile and surface (default standard)')
    parser.add_argument('--rigid-tyres', action='store_true',
                        help='rigid tyres (the paper\'s Section 2 hypothesis)')
    parser.add_argument('--out', type=Path, required=True, metavar='DIR',
                        help='output directory: DIR/bag and DIR/truth.csv')
    parser.add_argument('--storage', choices=tuple(STORAGES), default='mcap',
                        help='rosbag2 storage plugin (default mcap)')
    parser.add_argument('--seed', type=non_negative_int, default=0, metavar='N',
                        help='seed of the sensor errors and surface (default 0)')
    parser.add_argument('--plot', type=Path, default=None, metavar='FILE.png',
                        help='also plot the truth like the paper\'s Figs. 8-10')
    parser.set_defaults(handler=run)


TRUTH_ROWS_PER_PART = 25_000
"""Rows of truth.csv formatted at a time (100 s of truth): the text of a long day is never
held whole."""


def write_truth_in_parts(path: Path, truth: dict[str, Any]) -> None:
    """Write ``truth.csv`` part by part with :func:`write_truth_csv` (the same bytes)."""
    part_path = path.with_name(path.name + '.part')
    rows = len(truth['time_s'])
    try:
        with path.open('w', encoding='utf-8') as out:
            for start in range(0, max(rows, 1), TRUTH_ROWS_PER_PART):
                write_truth_csv(part_path, {key: column[start:start + TRUTH_ROWS_PER_PART]
                                            for key, column in truth.items()})
                text = part_path.read_text(encoding='utf-8')
                out.write(text if start == 0 else text.split('\n', 1)[1])
    except OSError as err:
        raise BagError(f'cannot write {path}: {err.strerror}') from err
    finally:
        part_path.unlink(missing_ok=True)


def describe(args: argparse.Namespace, params: Any, result: Any) -> dict[str, Any]:
    """Describe the run: options, vehicle configuration, the per-run sensor errors."""
    return {
        'manoeuvre': result.manoeuvre.name, 'seed': args.seed, 'profile': args.profile,
        'sensors': args.sensors, 'rigid_tyres': args.rigid_tyres,
        'driveline': params.driveline, 'brake_location': params.brake_location,
        'sensor_errors': dataclasses.asdict(result.errors),
    }


def run(args: argparse.Namespace) -> int:
    """Simulate, write the bag and the truth, print a one-line summary."""
    started = time.perf_counter()
    params = load_params(args.config)
    changes = {}
    if args.driveline is not None:
        changes['driveline'] = args.driveline
    if args.brakes is not None:
        changes['brake_location'] = args.brakes
    params = params.replace(**changes) if changes else params
    if args.manoeuvre in ('brake', 'traction'):
        manoeuvre: Any = args.manoeuvre
    elif args.accel_g is not None:
        raise ManoeuvreError('--accel-g applies to the brake and traction manoeuvres; a '
                             'day or a manoeuvre file sets its own torques')
    elif args.manoeuvre == 'day':
        manoeuvre = 'day'
    else:
        manoeuvre = load_manoeuvre(args.manoeuvre)
    result = run_scenario(params, manoeuvre, args.accel_g, profile=args.profile,
                          sensor_set=args.sensors, seed=args.seed,
                          rigid_tyres=args.rigid_tyres)
    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise BagError(f'cannot create output directory {out}: {err.strerror}') from err
    prepare_bag_dir(out / 'bag')   # refuse a foreign folder before anything is written
    # The truth first, so that only the sensor topics are held while the bag is rendered.
    write_truth_in_parts(out / 'truth.csv', result.truth)
    name, duration = result.manoeuvre.name, float(result.truth['time_s'][-1])
    if args.plot is not None:
        from tractor_pitch_ros.plots import plot_run
        plot_run(result.truth, None, args.plot, pole_height_m=params.pole_height_m,
                 title=f'{name}, {params.driveline}, brakes {params.brake_location} (truth)')
    record, sensors = describe(args, params, result), result.sensors
    del result
    count = write_bag(out / 'bag', sensors, args.storage,
                      custom_data={'tractor_pitch_ros.simulation': json.dumps(record)})
    print(f'{name}: {duration:.2f} s simulated, {count} messages -> '
          f'{out / "bag"} ({args.storage}), truth -> {out / "truth.csv"} '
          f'({time.perf_counter() - started:.2f} s)')
    return 0
