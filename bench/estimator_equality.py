"""
Outputs of two versions of the estimator on the bench bags, compared field by field.

For refactors that must not change the estimates. The bags are the bench runs (seed 0,
standard profile): production and hub transducer sensor sets, 4x4 braking at -0.5 g and
-0.3 g, 4x2 braking at -0.5 g, 4x4 traction. Each version records every field of every
``Estimate``, the NIS of every tick and the final health (counts, state and std), with the
code on ``PYTHONPATH``::

    python bench/estimator_equality.py bags /tmp/eq               # simulate once
    PYTHONPATH=OLD_TREE python bench/estimator_equality.py record /tmp/eq before
    PYTHONPATH=NEW_TREE python bench/estimator_equality.py record /tmp/eq after
    python bench/estimator_equality.py compare /tmp/eq before after [-v]

``compare`` prints the largest absolute difference per run (``-v``: per field), whether the
nan patterns and the health records agree (rejection reasons compared in snake_case), and
exits 1 unless everything is within 1e-12. Fields and input roles that only one version has
(a new output, a new input that the bags do not carry: nothing accepted or rejected) are
listed, not compared.
"""

from __future__ import annotations

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - as the CLI runs; before numpy
import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

RUNS = [(sensors, name, manoeuvre, accel, driveline)
        for sensors in ('production', 'instrumented')
        for name, manoeuvre, accel, driveline in (
            ('4x4_m05', 'brake', -0.5, '4x4'), ('4x4_m03', 'brake', -0.3, '4x4'),
            ('4x2_m05', 'brake', -0.5, '4x2'), ('traction', 'traction', None, '4x4'))]
REGIMES = {'coasting': 0.0, 'braking': 1.0, 'traction': 2.0}
TOLERANCE = 1e-12
OLD_REASONS = {'redundant with wheel speed and ground speed': 'redundant'}
"""Rejection reasons of the estimator before they became snake_case (other than by '_')."""


def make_bags(folder: Path) -> None:
    """Simulate the bench runs into ``folder`` (existing ones are kept)."""
    from tractor_pitch_ros.bag.writer import write_bag
    from tractor_pitch_ros.config import load_params
    from tractor_pitch_ros.sim.run import run_scenario
    for sensors, name, manoeuvre, accel, driveline in RUNS:
        bag = folder / f'{sensors}_{name}'
        if not bag.exists():
            result = run_scenario(load_params().replace(driveline=driveline), manoeuvre,
                                  accel, sensor_set=sensors, seed=0)
            write_bag(bag, result.sensors)
            print('simulated', bag)


def record(folder: Path, tag: str) -> None:
    """Run the estimator on ``PYTHONPATH`` over every bag; keep its outputs under ``tag``."""
    from tractor_pitch_ros.cli.analyze import bag_samples
    from tractor_pitch_ros.config import load_params
    from tractor_pitch_ros.core.estimator import PitchEstimator
    for sensors, name, _, _, driveline in RUNS:
        estimator = PitchEstimator(load_params().replace(driveline=driveline))
        rows, nis = [], []
        for sample in bag_samples(folder / f'{sensors}_{name}'):
            estimate = estimator.process(sample)
            if estimate is not None:
                rows.append([REGIMES[v] if isinstance(v, str) else float(v) for v in estimate])
                nis.append(estimator.last_nis)
        health = estimator.health()
        record = {'ticks': health.ticks, 'resets': health.resets,
                  'inputs': {role: [h.accepted, h.rejected, h.late, h.stale]
                             for role, h in health.inputs.items()},
                  'sensor_set': health.sensor_set, 'unobservable': list(health.unobservable),
                  'state': health.state}
        stem = folder / f'{tag}_{sensors}_{name}'
        np.savez(stem.with_suffix('.npz'), rows=np.array(rows), nis=np.array(nis, dtype=float),
                 fields=np.array(type(estimate)._fields))
        stem.with_suffix('.json').write_text(json.dumps(record, sort_keys=True))
        print('recorded', stem, len(rows), 'estimates')


def _health(path: Path) -> str:
    record = json.loads(path.read_text())
    for role, counts in list(record['inputs'].items()):
        if counts[:3] == [0, {}, 0]:
            del record['inputs'][role]      # a role the bag does not carry
            continue
        counts[1] = {OLD_REASONS.get(reason, reason).replace(' ', '_'): n
                     for reason, n in counts[1].items()}
    return json.dumps(record, sort_keys=True)


def _common_fields(ra: Any, rb: Any) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Return the rows of both versions on the fields they share; print the others."""
    fa, fb = list(ra['fields']), list(rb['fields'])
    common = [f for f in fa if f in fb]
    only = sorted(set(fa) ^ set(fb))
    if only:
        print(f'  fields of one version only (not compared): {", ".join(only)}')
    return (ra['rows'][:, [fa.index(f) for f in common]],
            rb['rows'][:, [fb.index(f) for f in common]], common)


def compare(folder: Path, a: str, b: str, verbose: bool) -> int:
    """Print the differences of the runs recorded under ``a`` and ``b``; 0 if none."""
    worst = 0.0
    same = True
    for sensors, name, *_ in RUNS:
        stem = f'{sensors}_{name}'
        ra, rb = (np.load(folder / f'{tag}_{stem}.npz') for tag in (a, b))
        if ra['rows'].shape[0] != rb['rows'].shape[0]:
            print(f'{stem}: {ra["rows"].shape[0]} against {rb["rows"].shape[0]} estimates')
            return 1
        x, y, fields = _common_fields(ra, rb)
        if x.shape != y.shape:
            print(f'{stem}: {x.shape[0]} against {y.shape[0]} estimates')
            return 1
        nan_same = bool((np.isnan(x) == np.isnan(y)).all())
        with np.errstate(invalid='ignore'):
            diff = np.where((np.isnan(x) & np.isnan(y)) | (x == y), 0.0, np.abs(x - y))
        column = np.nanmax(diff, axis=0)
        health_same = _health(folder / f'{a}_{stem}.json') == _health(folder / f'{b}_{stem}.json')
        nis = float(np.abs(ra['nis'] - rb['nis']).max())
        worst = max(worst, float(column.max()), nis)
        same = same and nan_same and health_same
        where = f' ({fields[column.argmax()]})' if column.max() else ''
        print(f'{stem:22s} {x.shape[0]:5d} estimates: max |difference| {column.max():.3g}'
              f'{where}, NIS {nis:.3g}, nan pattern '
              f'{"same" if nan_same else "DIFFERENT"}, health '
              f'{"same" if health_same else "DIFFERENT"}')
        if verbose:
            for field, value in zip(fields, column):
                print(f'    {field:32s} {value:.3g}')
    print(f'largest absolute difference {worst:.3g} (tolerance {TOLERANCE:g})')
    return 0 if same and worst <= TOLERANCE else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('command', choices=('bags', 'record', 'compare'))
    parser.add_argument('folder', type=Path)
    parser.add_argument('tags', nargs='*')
    parser.add_argument('-v', '--verbose', action='store_true')
    args = parser.parse_args()
    args.folder.mkdir(parents=True, exist_ok=True)
    if args.command == 'bags':
        make_bags(args.folder)
    elif args.command == 'record':
        record(args.folder, *args.tags)
    else:
        return compare(args.folder, *args.tags, args.verbose)
    return 0


if __name__ == '__main__':
    sys.exit(main())
