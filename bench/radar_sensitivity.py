"""
The share's response to the radar scale, measured by scaling one bag's ground speeds.

For each run, the ground speed samples are multiplied by 1 - d and 1 + d (d = 0.5 %) and
the same estimator reads the bag twice; the printed figure is the change of the mean
steady-phase front share per unit radar scale, (share(+d) - share(-d)) / 2d.

Own simulator runs (-0.5 g, production sensors, tyres like the blind truth's: ratio 1.5,
p_k -0.2 / -0.35, declared with their load exponents) by seed; blind truth runs from the
folders ``bench/report_blind.py --declare sensors --keep DIR`` leaves (``DIR/case00/seed0``
...), read with their ``config_declared.yaml`` and the same tyre declaration; their steady
phase is the truth's (``truth.csv``, absolute stamps)::

    python bench/radar_sensitivity.py --seeds 6 [--constant-radii]
    python bench/radar_sensitivity.py --seeds 6 --blind /tmp/blind_runs/case00
"""

from __future__ import annotations

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - as the CLI runs; before numpy
import argparse
import csv
import dataclasses
import sys
import tempfile
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from tractor_pitch_ros.bag.writer import write_bag
from tractor_pitch_ros.cli.analyze import Origin, bag_samples, filter_origin_ns
from tractor_pitch_ros.config import load_params, load_ros_parameters
from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.estimator import EstimatorSettings, PitchEstimator
from tractor_pitch_ros.core.measurements import GroundSpeedSample
from tractor_pitch_ros.core.params import TractorParams
from tractor_pitch_ros.sim.run import run_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report_accuracy import declared_tyres, steady_window  # noqa: E402 - as the envelope
from report_blind import documented_settings  # noqa: E402 - as the blind report declares

BLIND_CASE = ['--accel-g', '-0.5']
"""The blind truth's -0.5 g case (bench/report_blind.py), whose tyres are declared."""
STEP = 0.005
"""Half the radar scale change, 1."""


def mean_share(params: TractorParams, settings: EstimatorSettings, samples: Sequence,
               window: tuple[float, float], scale: float) -> float:
    """Mean front share over ``window`` with every ground speed sample times ``scale``."""
    estimator = PitchEstimator(params, settings)
    shares = []
    for sample in samples:
        if isinstance(sample, GroundSpeedSample):
            sample = dataclasses.replace(sample, speed_m_s=sample.speed_m_s * scale)
        estimate = estimator.process(sample)
        if estimate is not None and window[0] <= estimate.stamp_s <= window[1]:
            shares.append(estimate.bf_share)
    return float(np.nanmean(shares))


def sensitivity(params: TractorParams, settings: EstimatorSettings, samples: Sequence,
                window: tuple[float, float]) -> float:
    """d(mean share) / d(radar scale) by central difference."""
    return (mean_share(params, settings, samples, window, 1.0 + STEP)
            - mean_share(params, settings, samples, window, 1.0 - STEP)) / (2.0 * STEP)


def own_run(seed: int, sim_options: dict[str, Any]) -> float:
    """Sensitivity on one own simulator run (``sim_options``: SimParams fields)."""
    params = load_params()
    result = run_scenario(params, 'brake', -0.5, seed=seed, slip_stiffness_ratio=1.5,
                          sim_options=sim_options)
    with tempfile.TemporaryDirectory() as tmp:
        write_bag(Path(tmp) / 'bag', result.sensors)
        samples = list(bag_samples(Path(tmp) / 'bag'))
    settings = EstimatorSettings(**declared_tyres(dict(slip_stiffness_ratio=1.5,
                                                       sim_options=sim_options)))
    return sensitivity(params, settings, samples,
                       steady_window(result.truth, 'brake'))


def blind_run(folder: Path) -> float:
    """Sensitivity on one kept blind truth run (its bag, configuration and steady phase)."""
    config = folder / 'config_declared.yaml'
    if not config.is_file():
        raise ValueError(f'no {config.name}: keep the runs with report_blind.py --declare')
    values = {**load_ros_parameters(config), **documented_settings(BLIND_CASE, 'tyres')}
    origin = Origin()
    samples = list(bag_samples(folder / 'bag', origin=origin))
    if origin.ns is None:
        raise ValueError('the bag has no input message')
    base_ns = filter_origin_ns(origin.ns)
    with open(folder / 'truth.csv', encoding='utf-8') as stream:
        steady = [int(row['stamp_ns']) for row in csv.DictReader(stream)
                  if row['phase'] == 'steady']
    if not steady:
        raise ValueError('truth.csv has no steady phase')
    window = ((steady[0] - base_ns) * 1e-9, (steady[-1] - base_ns) * 1e-9)
    return sensitivity(load_params(config), EstimatorSettings.from_mapping(values), samples,
                       window)


def main() -> int:
    """Print the sensitivity per seed on the own simulator and, if given, the blind truth."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--seeds', type=int, default=6, help='seeds 0..N-1')
    parser.add_argument('--blind', type=Path, default=None, metavar='CASE_DIR',
                        help='a case folder of report_blind.py --keep (its seedN folders)')
    parser.add_argument('--constant-radii', action='store_true',
                        help='the own simulator\'s tyres roll on constant radii, as the '
                        'blind truth\'s')
    args = parser.parse_args()
    print('d(mean steady front share) / d(radar scale), -0.5 g, tyres declared')
    sim_options: dict[str, Any] = {'slip_stiffness_load_sensitivity': (-0.2, -0.35)}
    if args.constant_radii:
        sim_options['rolling_radius_deflection_share'] = 0.0
    columns = {'own': [own_run(seed, sim_options) for seed in range(args.seeds)]}
    if args.blind is not None:
        try:
            columns['blind'] = [blind_run(args.blind / f'seed{seed}')
                                for seed in range(args.seeds)]
        except (OSError, KeyError, ValueError, ParameterError) as err:
            print(f'radar_sensitivity: {args.blind}: {err}', file=sys.stderr)
            return 1
    for seed in range(args.seeds):
        print(f'seed {seed}: ' + ', '.join(f'{name} {values[seed]:+.2f}'
                                           for name, values in columns.items()))
    for name, values in columns.items():
        print(f'{name}: median {np.median(values):+.2f}, range {min(values):+.2f} .. '
              f'{max(values):+.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
