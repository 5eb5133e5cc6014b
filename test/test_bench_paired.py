"""The bench's seed-by-seed comparison of rate profiles (``bench/paired.py``, issue 13)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))
import paired  # noqa: E402 - the bench's module


def test_two_groups_of_seeds_move_the_median_but_not_the_seeds_ratios():
    # Six seeds near 0.02, six near 0.08 (as the blind -0.3 g cell); at the other rates
    # every seed errs alike but for two low ones that cross to the high group.
    rng = np.random.default_rng(3)
    standard = np.concatenate([0.02 + 0.003 * rng.standard_normal(6),
                               0.08 + 0.005 * rng.standard_normal(6)])
    bus = standard.copy()
    bus[[4, 5]] = 0.075
    r = paired.paired_ratio(standard, bus)
    np.testing.assert_allclose(r['median_ratio'], 1.0)
    assert r['ratio_of_medians'] > 1.4
    np.testing.assert_allclose(r['ratio_of_p90'], 1.0)
    assert (r['within'], r['seeds']) == (10, 12)


def test_a_uniform_degradation_is_the_same_by_every_measure():
    standard = np.linspace(0.01, 0.1, 12)
    r = paired.paired_ratio(standard, 1.5 * standard)
    for key in ('median_ratio', 'ratio_of_medians', 'ratio_of_p90'):
        np.testing.assert_allclose(r[key], 1.5)
    assert r['within'] == 0


def test_a_failed_seed_drops_out_of_both_cells():
    r = paired.paired_ratio([0.02, math.nan, 0.04], [0.04, 0.03, 0.04])
    assert r['seeds'] == 2
    np.testing.assert_allclose(r['median_ratio'], 1.5)


@pytest.mark.parametrize('standard, other, match', [
    ([0.02, 0.03], [0.02], 'ran 2 and 1 seeds'),
    ([math.nan], [0.02], 'no seed has both'),
])
def test_cells_that_do_not_pair_are_refused(standard, other, match):
    with pytest.raises(ValueError, match=match):
        paired.paired_ratio(standard, other)


@pytest.mark.parametrize('name, standard', [
    ('-0.5g bus', '-0.5g standard'),
    ('-0.3g iso', '-0.3g standard'),
    ('-0.5g bus counted', '-0.5g standard'),
    ('-0.5g iso counted declared', '-0.5g standard'),
    ('-0.5g bus slip stiffness ratio 1.5 declared', '-0.5g slip stiffness ratio 1.5 declared'),
    ('-0.5g standard', None),
    ('-0.5g field soil', None),
    ('+0.3g traction', None),
])
def test_each_rate_cell_pairs_with_its_standard_cell(name, standard):
    assert paired.standard_cell(name) == standard


def test_the_rows_pair_only_cells_whose_standard_cell_ran():
    errors = {'-0.5g standard': [0.02, 0.04], '-0.5g bus': [0.03, 0.04],
              '-0.3g bus': [0.05, 0.05]}
    rows = paired.rate_pairs(errors)
    table = [row for row in rows if row.startswith('| -0.')]
    assert table == ['| -0.5g bus | -0.5g standard | 1.25 | 1.17 | 1.03 | 1 of 2 |']
    assert paired.rate_pairs({'-0.3g bus': [0.05]}) == []
