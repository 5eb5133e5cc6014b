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


def test_the_constant_errors_that_drive_the_seeds_are_recovered():
    # Mean share error = 0.01 + 0.03 per % radar + 0.08 per % radius difference + 0.1 per
    # m/s^2 of bias, plus a little noise: the fit finds each slope and its 1 sigma.
    rng = np.random.default_rng(7)
    radar, diff, bias = rng.normal(0, 0.5, 40), rng.normal(0, 0.42, 40), rng.normal(0, 0.05, 40)
    mean = 0.01 + 0.03 * radar + 0.08 * diff + 0.1 * bias + 0.002 * rng.standard_normal(40)
    table = np.column_stack([np.abs(mean), mean, radar, diff, bias])
    e = paired.explained(table)
    np.testing.assert_allclose([e['intercept'], e['radar scale'], e['radius difference'],
                                e['accel bias']], [0.01, 0.03, 0.08, 0.1], atol=0.01)
    np.testing.assert_allclose(e['radius difference sd'], 0.08 * 0.3 * math.sqrt(2), rtol=0.1)
    assert e['residual sd'] < 0.003
    with pytest.raises(ValueError, match='4 seeds cannot fit 4 terms'):
        paired.explained(table[:4])


def test_the_bootstrap_interval_of_a_ratio_of_medians_holds_the_true_ratio():
    rng = np.random.default_rng(11)
    own, blind = rng.lognormal(-3.4, 0.4, 12), 1.3 * rng.lognormal(-3.4, 0.4, 12)
    ratio, low, high = paired.ratio_interval(own, blind)
    assert low < ratio < high
    assert low < 1.3 < high
    wide = paired.ratio_interval(own[:4], blind[:4])
    assert wide[2] - wide[1] > high - low


def test_the_per_seed_tables_of_both_reports_are_read(tmp_path):
    report = tmp_path / 'report.txt'
    report.write_text(
        '| cell | seed | share p95 | share mean error | radar scale % | radius front / rear % '
        '| accel bias m/s^2 | brake gain front / rear % |\n|---|---|---|---|---|---|---|---|\n'
        '| -0.5g bus | 1 | 0.051 | +0.036 | +0.45 | +0.13 / -0.16 | +0.017 | +1.0 / -3.9 |\n'
        '| -0.5g bus | 0 | 0.035 | -0.025 | -0.27 | +0.11 / +0.39 | +0.006 | +1.9 / +0.3 |\n'
        '| -0.5g bus | 0.035 | 0.05 | 1.00 | 1.00 | 0.36 | 0.99 |\n', encoding='utf-8')
    tables = paired.read_per_seed(report)
    assert list(tables) == ['-0.5g bus']
    np.testing.assert_allclose(tables['-0.5g bus'], [[0.035, -0.025, -0.27, -0.28, 0.006],
                                                     [0.051, 0.036, 0.45, 0.29, 0.017]])


@pytest.mark.parametrize('own, blind', [
    ('-0.5g slip stiffness ratio 0.6', '-0.5g slip ratio 0.6'),
    ('-0.5g IMU orientation', '-0.5g imu orientation'),
    ('-0.5g radar_scale_plus', '-0.5g radar_scale_plus'),
])
def test_the_two_reports_names_of_a_cell_are_one(own, blind):
    assert paired.same_cell(own) == paired.same_cell(blind)
    assert paired.same_cell('-0.5g standard') != paired.same_cell('-0.3g standard')
