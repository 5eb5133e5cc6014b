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
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from tractor_pitch_ros.bag.writer import STORAGES, BagWriter, prepare_bag_dir, truth_csv_text
from tractor_pitch_ros.cli.arguments import add_accel_g, finite, non_negative_int
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.errors import BagError, ManoeuvreError
from tractor_pitch_ros.core.params import BRAKE_LOCATIONS, DRIVELINES
from tractor_pitch_ros.sim.manoeuvres import load_manoeuvre
from tractor_pitch_ros.sim.run import prepare_scenario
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
                        help='production (no hub torque), instrumented (hub torque '
                        'transducers) or ahrs (production and the IMU\'s orientation); '
                        'default production')
    parser.add_argument('--profile', choices=tuple(PROFILES), default='standard',
                        help='sensor error profile and surface (default standard)')
    parser.add_argument('--rigid-tyres', action='store_true',
                        help='rigid tyres (the paper\'s Section 2 hypothesis)')
    parser.add_argument('--slip-stiffness-ratio', type=finite, default=1.0, metavar='R',
                        help='the front tyres\' slip stiffness per unit load over the rear '
                        'tyres\' (default 1: one tyre model on both axles)')
    parser.add_argument('--out', type=Path, required=True, metavar='DIR',
                        help='output directory: DIR/bag and DIR/truth.csv')
    parser.add_argument('--storage', choices=tuple(STORAGES), default='mcap',
                        help='rosbag2 storage plugin (default mcap)')
    parser.add_argument('--seed', type=non_negative_int, default=0, metavar='N',
                        help='seed of the sensor errors and surface (default 0)')
    parser.add_argument('--plot', type=Path, default=None, metavar='FILE.png',
                        help='also plot the truth like the paper\'s Figs. 8-10')
    parser.set_defaults(handler=run)


def describe(args: argparse.Namespace, params: Any, scenario: Any) -> dict[str, Any]:
    """Describe the run: options, vehicle configuration, the per-run sensor errors."""
    return {
        'manoeuvre': scenario.manoeuvre.name, 'seed': args.seed, 'profile': args.profile,
        'sensors': args.sensors, 'rigid_tyres': args.rigid_tyres,
        'driveline': params.driveline, 'brake_location': params.brake_location,
        'sensor_errors': dataclasses.asdict(scenario.errors),
        # Recorded only where it is not the default, which leaves default bags as they were.
        **({'slip_stiffness_ratio': args.slip_stiffness_ratio}
           if args.slip_stiffness_ratio != 1.0 else {}),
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
    scenario = prepare_scenario(params, manoeuvre, args.accel_g, profile=args.profile,
                                sensor_set=args.sensors, seed=args.seed,
                                rigid_tyres=args.rigid_tyres,
                                slip_stiffness_ratio=args.slip_stiffness_ratio)
    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise BagError(f'cannot create output directory {out}: {err.strerror}') from err
    prepare_bag_dir(out / 'bag')   # refuse a foreign folder before anything is written
    truth_path = out / 'truth.csv'
    record = describe(args, params, scenario)
    plotted: list[dict[str, Any]] = []
    duration = 0.0
    try:
        with truth_path.open('w', encoding='utf-8') as truth_csv, BagWriter(
                out / 'bag', args.storage,
                custom_data={'tractor_pitch_ros.simulation': json.dumps(record)}) as bag:
            for k, piece in enumerate(scenario.slices()):
                truth_csv.write(truth_csv_text(piece.truth, header=k == 0))
                bag.write(piece.sensors)
                duration = float(piece.truth['time_s'][-1])
                if args.plot is not None:
                    plotted.append(piece.truth)
    except BaseException as err:
        _remove_outputs(out)   # a diverged, failed or interrupted run leaves no output
        if isinstance(err, OSError) and not isinstance(err, BagError):
            raise BagError(f'cannot write {truth_path}: {err.strerror}') from err
        raise
    name = scenario.manoeuvre.name
    if args.plot is not None:
        from tractor_pitch_ros.plots import plot_run
        truth = {key: np.concatenate([part[key] for part in plotted]) for key in plotted[0]}
        plot_run(truth, None, args.plot, pole_height_m=params.pole_height_m,
                 title=f'{name}, {params.driveline}, brakes {params.brake_location} (truth)')
    print(f'{name}: {duration:.2f} s simulated, {bag.count} messages -> '
          f'{out / "bag"} ({args.storage}), truth -> {truth_path} '
          f'({time.perf_counter() - started:.2f} s)')
    return 0


def _remove_outputs(out: Path) -> None:
    """Remove a partly written bag and truth.csv."""
    shutil.rmtree(out / 'bag', ignore_errors=True)
    (out / 'truth.csv').unlink(missing_ok=True)
