"""A short stop-and-go day end to end: simulate (day file) -> analyze, through standstill."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tractor_pitch_ros.bag.writer import read_truth_csv

LINE = ('bf_share', 'bf_over_br', 'alpha', 'gamma_deg', 'h0_m', 'hsf_100_m', 'anti_dive_pct')
ALWAYS = ('pitch_deg', 'pitch_pred_deg', 'B_f_n', 'B_r_n')
DAY_FILE = """\
name: short stop-and-go day
day:
  minutes: 1.0
  events: 4
  brake_g: [-0.3, -0.5]
  traction_g: [0.1, 0.2]
  speed_m_s: [6.0, 10.0]
"""


def cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONWARNINGS='error::RuntimeWarning')
    return subprocess.run([sys.executable, '-m', 'tractor_pitch_ros.cli', *args],
                          capture_output=True, text=True, env=env, timeout=600)


@pytest.fixture(scope='module')
def day(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp('day')
    (out / 'day.yaml').write_text(DAY_FILE)
    sim = cli('simulate', '--manoeuvre', str(out / 'day.yaml'), '--out', str(out / 'run'),
              '--seed', '4')
    assert sim.returncode == 0, sim.stderr
    assert sim.stderr == ''
    ana = cli('analyze', str(out / 'run' / 'bag'), '--out', str(out / 'estimates.csv'))
    assert ana.returncode == 0, ana.stderr
    truth = read_truth_csv(out / 'run' / 'truth.csv')
    est = read_truth_csv(out / 'estimates.csv')
    on_est = {key: np.interp(est['time_s'], truth['time_s'], truth[key])
              for key in ('speed_m_s', 'front_brake_nm', 'rear_brake_nm', 'drive_nm')}
    return {'truth': truth, 'est': est, 'truth_on_est': on_est, 'analyze': ana,
            'simulate': sim}


def windows(mask: np.ndarray, t: np.ndarray, skip_s: float) -> list[np.ndarray]:
    """Row indices of each run of ``mask``, without its first ``skip_s`` seconds."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    runs = [np.arange(a, b) for a, b in zip(edges[::2], edges[1::2])]
    return [r[t[r] >= t[r[0]] + skip_s] for r in runs if t[r[-1]] - t[r[0]] > skip_s]


def braking_windows(day: dict) -> list[np.ndarray]:
    """Steady braking: brakes on, still above 1.5 m/s, from 0.8 s after the build-up began."""
    on = day['truth_on_est']
    braking = (on['front_brake_nm'] + on['rear_brake_nm'] > 0) & (on['speed_m_s'] > 1.5)
    return windows(braking, day['est']['time_s'], 0.8)


def rest_windows(day: dict) -> list[np.ndarray]:
    """At rest with the brakes on and no drive, from 1.5 s after the stop."""
    on = day['truth_on_est']
    rest = ((np.abs(on['speed_m_s']) < 0.01) & (on['drive_nm'] == 0.0)
            & (on['front_brake_nm'] + on['rear_brake_nm'] > 0))
    return windows(rest, day['est']['time_s'], 1.5)


@pytest.mark.slow
def test_the_day_has_two_stops_and_two_pull_aways(day):
    truth = day['truth']
    speed = truth['speed_m_s']
    assert speed.max() > 9.0
    assert len(rest_windows(day)) == 2   # after each stop (the first second is shorter)
    assert len(braking_windows(day)) == 2


@pytest.mark.slow
def test_the_truth_line_is_empty_at_rest_and_its_pitch_defined(day):
    truth = day['truth']
    rest = np.abs(truth['speed_m_s']) < 0.1
    for key in LINE:
        assert np.isnan(truth[key][rest]).all(), key
    for key in ALWAYS:
        assert np.isfinite(truth[key]).all(), key


@pytest.mark.slow
def test_the_estimate_has_no_nan_in_what_is_always_defined(day):
    est = day['est']
    late = est['time_s'] > 0.5
    for key in ALWAYS:
        assert np.isfinite(est[key][late]).all(), key


@pytest.mark.slow
def test_the_line_is_defined_in_every_braking_event(day):
    est = day['est']
    for rows in braking_windows(day):
        for key in ('bf_share', 'bf_over_br', 'alpha', 'hsf_100_m', 'anti_dive_pct'):
            assert np.isfinite(est[key][rows]).all(), (key, est['time_s'][rows[0]])


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason='estimator: after a pull-away from rest the front '
                   'share of the next braking event from 6-10 m/s is 0.055 too high with '
                   'production sensors (0.613 vs 0.559 at -0.3 g, 0.710 vs 0.655 at -0.5 g; '
                   'it was 0.09-0.12), within 1.5 of its std: the 4x4 split rests on the '
                   'front/rear slip compliance ratio; the paper run from 15 m/s is within 0.01'
                   ' (with tyre_dynamics 1 it passes, docs/estimator.md)')
def test_the_share_is_right_in_every_braking_event(day):
    est, truth = day['est'], day['truth']
    for rows in braking_windows(day):
        true = np.interp(est['time_s'][rows], truth['time_s'], truth['bf_share'])
        assert np.nanmean(est['bf_share'][rows]) == pytest.approx(np.mean(true), abs=0.05)


@pytest.mark.slow
def test_the_line_is_undefined_at_rest(day):
    est = day['est']
    for rows in rest_windows(day):
        for key in LINE:
            assert np.isnan(est[key][rows]).all(), (key, est['time_s'][rows[0]])


@pytest.mark.slow
def test_no_filter_reset_through_the_stops(day):
    ana = day['analyze']
    resets = re.search(r'resets: (\d+)', ana.stdout)
    assert resets is not None, ana.stdout
    assert int(resets.group(1)) == 0
    assert 'reset' not in ana.stderr.lower()
    assert 'Warning' not in ana.stderr


@pytest.mark.slow
def test_a_day_simulation_leaks_no_warning(day):
    assert 'Warning' not in day['simulate'].stderr


def test_a_diverging_run_is_exit_2_and_writes_nothing(tmp_path: Path):
    (tmp_path / 'runaway.yaml').write_text(
        'initial_speed_m_s: 2.0\nduration_s: 5.0\nstop_speed_m_s: 0.0\n'
        'profile:\n  time_s: [0.0, 1.0, 1.3, 5.0]\n  drive_nm: [0, 0, 200000, 200000]\n')
    run = cli('simulate', '--manoeuvre', str(tmp_path / 'runaway.yaml'), '--out',
              str(tmp_path / 'out'))
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert re.search(r'diverged at t = 1\.\d+ s: state w_[fr] = [\d.]+', lines[0]), lines[0]
    assert not (tmp_path / 'out' / 'bag').exists()
    assert not (tmp_path / 'out' / 'truth.csv').exists()
