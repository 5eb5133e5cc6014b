"""
Bus (and ISO) rates against standard rates, seed by seed (issue #13's "bus <= 1.3x standard").

A cell "<x> bus" and its "<x> standard" run the same seeds, and a seed draws the same constant
sensor errors at every rate profile (radar scale, radii, biases, gains: the per-seed tables of
``report_blind.py --per-seed`` and ``report_accuracy.py --per-seed`` show it). So the two
cells' errors pair seed by seed, and the ratio of each seed's errors measures what the rates
do. The ratio of the two medians over seeds measures that too when the seeds' errors spread
evenly, but not when they split into two groups (half the -0.3 g seeds err by 0.01-0.03, the
other half, those the radar scale drives, by 0.07-0.10): then one seed crossing from one group
to the other moves a median by the width of the gap. :func:`rate_pairs` gives both, with the
ratio of the 90th percentiles and how many seeds are within ``limit``.
"""

from __future__ import annotations

from typing import Mapping, Optional, Sequence

import numpy as np

RATE_PROFILES = ('bus', 'iso')
"""Cell name suffixes paired with the cell of the same prefix and the suffix ``standard``."""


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
