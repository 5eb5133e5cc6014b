"""
Seed by seed: the rates against standard rates, and the blind truth against the own (#13).

Rates (issue 13's "bus <= 1.3x standard"): a cell "<x> bus" and its "<x> standard" run the
same seeds, and a seed draws the same constant sensor errors at every rate profile (radar
scale, radii, biases, gains: the per-seed tables of ``report_blind.py --per-seed`` and
``report_accuracy.py --per-seed`` show it). So the two cells' errors pair seed by seed, and
the ratio of each seed's errors measures what the rates do. The ratio of the two medians over
seeds measures that too when the seeds' errors spread evenly, but not when they split into two
groups (half the -0.3 g seeds err by 0.01-0.03, the other half, those the radar scale drives,
by 0.07-0.10): then one seed crossing from one group to the other moves a median by the width
of the gap. :func:`rate_pairs` gives both, with the ratio of the 90th percentiles and how many
seeds are within ``limit``.

As a script it reads the per-seed tables that ``report_accuracy.py --envelope --per-seed``
and ``report_blind.py --per-seed`` print, and gives per cell the two truths' medians, their
ratio with a bootstrap interval (the seeds of the two truths draw different errors: they do
not pair), and per truth how much of each seed's mean share error the drawn constant errors
explain (least squares on the radar scale, the front-rear rolling radius difference and the
accelerometer bias; the 1 sigma they imply at the standard profile's priors)::

    python bench/paired.py OWN_REPORT.txt BLIND_REPORT.txt
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

RATE_PROFILES = ('bus', 'iso')
"""The rate profiles a cell names as its second word (``-0.5g bus``); see
:func:`standard_cell`."""


def paired_ratio(standard: Sequence[float], other: Sequence[float], *,
                 limit: float = 1.3) -> dict[str, float]:
    """
    Compare two cells' per-seed errors, seed i against seed i (nan where a seed failed).

    Returns ``median_ratio`` (median over seeds of other / standard), ``ratio_of_medians``,
    ``ratio_of_p90`` (90th percentiles over seeds), ``within`` (seeds with a ratio at most
    ``limit``) and ``seeds`` (seeds with both errors finite and the standard one positive).
    """
    base, cmp_ = np.asarray(standard, dtype=float), np.asarray(other, dtype=float)
    if base.shape != cmp_.shape:
        raise ValueError(f'the cells ran {base.size} and {cmp_.size} seeds: they do not pair')
    ok = np.isfinite(base) & np.isfinite(cmp_) & (base > 0.0)
    if not ok.any():
        raise ValueError('no seed has both errors')
    base, cmp_ = base[ok], cmp_[ok]
    ratios = cmp_ / base
    return {'median_ratio': float(np.median(ratios)),
            'ratio_of_medians': float(np.median(cmp_) / np.median(base)),
            'ratio_of_p90': float(np.percentile(cmp_, 90) / np.percentile(base, 90)),
            'within': int(np.sum(ratios <= limit)), 'seeds': int(ok.sum())}


def standard_cell(name: str) -> Optional[str]:
    """
    Return the standard-rate cell a rate cell pairs with, None for a cell at standard rates.

    The rate profile is the name's second word (``-0.5g bus``); the own simulator's "counted"
    cells (wheel speeds counted over each sample, ``counted declared`` where the
    configuration says so) pair with the same standard cell: ``-0.5g bus counted declared``
    -> ``-0.5g standard``, ``-0.5g bus slip stiffness ratio 1.5`` -> ``-0.5g slip stiffness
    ratio 1.5``.
    """
    words = name.split(' ')
    if len(words) < 2 or words[1] not in RATE_PROFILES:
        return None
    rest = words[2:]
    if rest[:1] == ['counted']:
        rest = rest[2:] if rest[1:2] == ['declared'] else rest[1:]
    return ' '.join([words[0]] + (rest or ['standard']))


def rate_pairs(errors: Mapping[str, Sequence[float]], *, limit: float = 1.3) -> list[str]:
    """
    Markdown rows, one per rate cell whose :func:`standard_cell` ran too (none: no rows).

    ``errors``: per cell name, the per-seed error (the share's steady-phase p95), in seed
    order.
    """
    rows = []
    for name, values in errors.items():
        standard = standard_cell(name)
        if standard is None or standard not in errors:
            continue
        r = paired_ratio(errors[standard], values, limit=limit)
        rows.append(f'| {name} | {standard} | {r["median_ratio"]:.2f} | '
                    f'{r["ratio_of_medians"]:.2f} | {r["ratio_of_p90"]:.2f} | '
                    f'{r["within"]} of {r["seeds"]} |')
    if rows:
        rows[:0] = ['', f'Rates against standard rates, seed by seed (share p95; within: seeds '
                    f'at most {limit}x their standard-rate error):', '',
                    '| cell | against | median of the seeds\' ratios | ratio of the medians | '
                    'ratio of the 90th percentiles | within |', '|---|---|---|---|---|---|']
    return rows


PER_SEED_ROW = re.compile(
    r'^\| (?P<cell>[^|]+?) \| (?P<seed>\d+) \| (?P<p95>[\d.]+) \| (?P<mean>[-+\d.]+) \| '
    r'(?P<radar>[-+\d.]+) \| (?P<front>[-+\d.]+) / (?P<rear>[-+\d.]+) \| (?P<bias>[-+\d.]+) \|')
"""A row of the per-seed table both reports print (radar scale and radii in %)."""

PRIOR_SD = {'radar scale': 0.5, 'radius difference': 0.3 * 2 ** 0.5, 'accel bias': 0.05}
"""1 sigma of each constant error at the standard profile (DESIGN-NOTES section 7): %, %,
m/s^2 (the radius difference of two independent 0.3 % radii)."""


def same_cell(name: str) -> str:
    """
    Return the name both reports give a cell.

    The blind report's ``-0.5g slip ratio 0.6`` and ``-0.5g imu orientation`` are the
    envelope's ``-0.5g slip stiffness ratio 0.6`` and ``-0.5g IMU orientation``.
    """
    return name.lower().replace('slip stiffness ratio', 'slip ratio')


def read_per_seed(path: Path) -> dict[str, np.ndarray]:
    """
    Per cell, the rows of a report's per-seed table, seed order.

    Columns: share p95, share mean error, radar scale %, radius front - rear %, accel bias.
    """
    rows: dict[str, list[tuple[int, list[float]]]] = {}
    for line in path.read_text(encoding='utf-8').splitlines():
        m = PER_SEED_ROW.match(line)
        if m:
            rows.setdefault(m['cell'], []).append((int(m['seed']), [
                float(m['p95']), float(m['mean']), float(m['radar']),
                float(m['front']) - float(m['rear']), float(m['bias'])]))
    return {cell: np.array([v for _s, v in sorted(r)]) for cell, r in rows.items()}


def ratio_interval(own: Sequence[float], other: Sequence[float], *, draws: int = 4000,
                   level: float = 0.9, seed: int = 0) -> tuple[float, float, float]:
    """
    Ratio of the medians of two unpaired samples and its bootstrap interval (``level``).

    Each draw resamples both samples with replacement; the interval is the central
    ``level`` of the ratios of the resampled medians.
    """
    a, b = np.asarray(own, dtype=float), np.asarray(other, dtype=float)
    rng = np.random.default_rng(seed)
    ra = np.median(rng.choice(a, (draws, a.size)), axis=1)
    rb = np.median(rng.choice(b, (draws, b.size)), axis=1)
    low, high = np.percentile(rb / ra, [50 * (1 - level), 50 * (1 + level)])
    return float(np.median(b) / np.median(a)), float(low), float(high)


def explained(table: np.ndarray) -> dict[str, float]:
    """
    Least squares of the seeds' mean share error on the drawn constant errors.

    Returns the intercept, the slope of each error (share per % or per m/s^2), the 1 sigma
    each implies at :data:`PRIOR_SD`, and the residual's standard deviation.
    """
    y = table[:, 1]
    x = np.column_stack([np.ones(y.size), table[:, 2], table[:, 3], table[:, 4]])
    if y.size <= x.shape[1]:
        raise ValueError(f'{y.size} seeds cannot fit {x.shape[1]} terms')
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    out = {'intercept': float(coef[0])}
    for name, c in zip(PRIOR_SD, coef[1:]):
        out[name] = float(c)
        out[f'{name} sd'] = float(abs(c) * PRIOR_SD[name])
    out['residual sd'] = float(np.std(y - x @ coef, ddof=x.shape[1]))
    return out


def main() -> int:
    """Print both truths' cells side by side, then what explains each seed's error."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('own', type=Path, help='report_accuracy.py --envelope --per-seed output')
    parser.add_argument('blind', type=Path, help='report_blind.py --per-seed output')
    args = parser.parse_args()
    for path in (args.own, args.blind):
        if not path.is_file():
            parser.error(f'{path}: no such file')
    own, blind = read_per_seed(args.own), read_per_seed(args.blind)
    if not own or not blind:
        parser.error(f'{args.own if not own else args.blind}: no per-seed table (run the '
                     'report with --per-seed)')
    blind_named = {same_cell(cell): cell for cell in blind}
    print('| cell | own median | blind median | blind / own | 90 % interval |')
    print('|---|---|---|---|---|')
    for cell in own:
        other = blind_named.get(same_cell(cell))
        if other is None:
            continue
        ratio, low, high = ratio_interval(own[cell][:, 0], blind[other][:, 0])
        print(f'| {cell} | {np.median(own[cell][:, 0]):.3f} | '
              f'{np.median(blind[other][:, 0]):.3f} | {ratio:.2f} | {low:.2f}-{high:.2f} |')
    print('\nThe seeds\' mean share error against the drawn constant errors (slope, and the 1 '
          'sigma it implies at the standard profile):\n')
    print('| truth | cell | intercept | radar scale, per % | radius front - rear, per % | '
          'accel bias, per m/s^2 | residual sd | error sd |')
    print('|---|---|---|---|---|---|---|---|')
    for truth, tables in (('own', own), ('blind', blind)):
        for cell, table in tables.items():
            try:
                e = explained(table)
            except ValueError as err:
                print(f'| {truth} | {cell} | {err} | | | | | |')
                continue
            print(f'| {truth} | {cell} | {e["intercept"]:+.3f} | ' + ' | '.join(
                f'{e[name]:+.4f} ({e[name + " sd"]:.3f})' for name in PRIOR_SD)
                + f' | {e["residual sd"]:.3f} | {np.std(table[:, 1], ddof=1):.3f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
