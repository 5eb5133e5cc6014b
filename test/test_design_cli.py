"""``tractor-pitch design``: duty cycles and events tables in, the pole, JSON and plots out."""

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from tractor_pitch_ros.cli import main

CONFIG_DIR = Path(__file__).resolve().parents[1] / 'config' / 'design'


def design_json(capsys, tmp_path, *args):
    out = tmp_path / 'out'
    assert main(['design', '--json', '--out', str(out), '--cache-dir',
                 str(tmp_path / 'cache'), *args]) == 0
    result = json.loads(capsys.readouterr().out)
    assert json.loads((out / 'design.json').read_text()) == result
    return result


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_paper_pair_at_fixed_l_sf_lies_between_its_lines(capsys, tmp_path):
    result = design_json(capsys, tmp_path, '--duty-cycle',
                         str(CONFIG_DIR / 'paper_4x4_pair.yaml'), '--region',
                         str(CONFIG_DIR / 'region_lsf_0_5.yaml'))
    assert result['l_sf_m'] == 0.5
    assert 0.350 < result['h_sf_m'] < 0.3877
    np.testing.assert_allclose([p['hsf_100_m'] for p in result['points']], [0.3877, 0.3500],
                               atol=5e-5)
    assert result['objective'] < result['configured']['objective']
    for point in result['points']:
        assert {'pitch_deg', 'pitch_configured_deg', 'hsf_100_m'} <= set(point)
    # Heavier -0.5 g weight (2 vs 1): nearer its 350 mm line than the midpoint.
    assert result['h_sf_m'] < 0.5 * (0.3877 + 0.350)


def test_writes_the_csv_and_two_plots(capsys, tmp_path):
    design_json(capsys, tmp_path, '--duty-cycle', str(CONFIG_DIR / 'paper_4x4_pair.yaml'))
    out = tmp_path / 'out'
    lines = (out / 'design_points.csv').read_text().splitlines()
    assert lines[0].startswith('name,accel_g,weight') and len(lines) == 3
    for png in ('design_pole_plane.png', 'design_pitch.png'):
        assert (out / png).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_4x2_duty_cycle_needs_no_split_and_its_optimum_is_the_table_2_pole(capsys, tmp_path):
    config = write(tmp_path, 'tractor.yaml',
                   '/**:\n  ros__parameters:\n    driveline: 4x2\n    brake_location: hub\n')
    duty = write(tmp_path, 'duty.yaml', 'points:\n  - {accel_g: -0.3, weight: 1}\n'
                 '  - {accel_g: -0.5, weight: 3}\n')
    region = write(tmp_path, 'region.yaml', 'l_sf_m: [0.5, 0.5]\nh_sf_m: [0.3, 0.9]\n')
    result = design_json(capsys, tmp_path, '--config', config, '--duty-cycle', duty,
                         '--region', region)
    np.testing.assert_allclose(result['h_sf_m'], 0.5854, atol=1e-4)
    np.testing.assert_allclose(result['objective'], 0.0, atol=1e-9)
    assert {p['split_source'] for p in result['points']} == {'4x2'}


def test_4x4_points_without_a_split_come_from_the_cached_simulator(capsys, tmp_path):
    duty = write(tmp_path, 'duty.yaml', 'points:\n  - {accel_g: -0.5, weight: 1}\n'
                 '  - {accel_g: 0.2, weight: 1}\n')
    first = design_json(capsys, tmp_path, '--duty-cycle', duty)
    cache = json.loads((tmp_path / 'cache' / 'design_splits.json').read_text())
    assert len(cache) == 2
    braking, traction = first['points']
    assert braking['split_source'] == 'simulator' and braking['alpha'] > 0.0
    assert braking['bf_over_br'] > 1.0          # the front force exceeds the rear (Fig. 8)
    assert traction['alpha'] == 'inf'
    # The simulator's -0.5 g line (docs/simulator.md: 352 mm at 0.5 m).
    np.testing.assert_allclose(braking['hsf_100_configured_m'], 0.352, atol=0.005)
    assert design_json(capsys, tmp_path, '--duty-cycle', duty) == first


def events_csv(tmp_path):
    """Write an events table with the columns of analyze's *.events.csv (core/events.py)."""
    return write(tmp_path, 'events.csv',
                 'recording,event,kind,duration_s,mean_accel_g,steady_accel_g,bf_share_mean,'
                 'alpha_mean,hsf_100_m_mean\n'
                 'a,1,braking,2.0,-0.28,-0.3,0.59289,1.0290,0.39\n'
                 'a,2,braking,4.0,-0.47,-0.5,0.68076,1.3617,0.35\n'
                 'b,1,traction,3.0,0.14,0.15,0.5,,0.5\n')


def test_events_table_weights_by_duration(capsys, tmp_path):
    result = design_json(capsys, tmp_path, '--events', events_csv(tmp_path))
    points = result['points']
    assert [p['weight'] for p in points] == [2.0, 4.0, 3.0]
    assert [p['accel_g'] for p in points] == [-0.3, -0.5, 0.15]   # the steady plateau
    assert [p['name'] for p in points] == ['a event 1', 'a event 2', 'b event 1']
    np.testing.assert_allclose(points[1]['bf_over_br'], 0.68076 / (1 - 0.68076), rtol=1e-9)
    np.testing.assert_allclose([p['hsf_100_configured_m'] for p in points[:2]],
                               [0.3877, 0.3500], atol=2e-4)
    assert points[2]['alpha'] == 'inf' and points[2]['split_source'] == 'given'


def test_plain_events_columns_are_read_too(capsys, tmp_path):
    path = write(tmp_path, 'events.csv', 'accel_g,bf_over_br,alpha\n-0.5,2.1362,1.3625\n')
    (point,) = design_json(capsys, tmp_path, '--events', path)['points']
    assert point['weight'] == 1.0 and point['name'] == 'event 1'
    np.testing.assert_allclose(point['hsf_100_configured_m'], 0.3500, atol=1e-4)


def test_parquet_events_give_the_same_design_as_the_csv(capsys, tmp_path):
    pa = pytest.importorskip('pyarrow')
    import pyarrow.parquet as pq
    nan = float('nan')
    table = pa.table({'recording': ['a', 'a', 'b'], 'event': [1, 2, 1],
                      'kind': ['braking', 'braking', 'traction'],
                      'duration_s': [2.0, 4.0, 3.0], 'mean_accel_g': [-0.28, -0.47, 0.14],
                      'steady_accel_g': [-0.3, -0.5, 0.15],
                      'bf_share_mean': [0.59289, 0.68076, 0.5],
                      'alpha_mean': [1.0290, 1.3617, nan], 'hsf_100_m_mean': [0.39, 0.35, 0.5]})
    pq.write_table(table, tmp_path / 'events.parquet')
    from_parquet = design_json(capsys, tmp_path, '--events', str(tmp_path / 'events.parquet'))
    from_csv = design_json(capsys, tmp_path, '--events', events_csv(tmp_path))
    assert from_parquet == from_csv


@pytest.mark.parametrize('duty, match', [
    ('points: []\n', 'points is empty'),
    ('points:\n  - {weight: 1}\n', 'point 1: missing accel_g'),
    ('points:\n  - {accel_g: -0.3, wieght: 1}\n', "point 1: unknown field\\(s\\) wieght"),
    ('points:\n  - {accel_g: fast}\n', "point 1: accel_g must be a number, got 'fast'"),
    ('points:\n  - {accel_g: -0.3, driveline: 6x6}\n', 'driveline must be one of 4x4, 4x2'),
    ('points:\n  - {accel_g: -0.3, weight: -2}\n', 'weight must be a finite number >= 0'),
    ('points:\n  - {accel_g: -0.3, weight: 0}\n', 'weights sum to 0'),
    ('points:\n  - {accel_g: -0.3, implement: plough}\n', "unknown implement 'plough'"),
    ('points:\n  - {accel_g: -0.3, implement: {mass_kg: 1e5, x_m: -30}}\n',
     'outside the wheelbase'),
    ('points:\n  - {accel_g: -0.3, bf_over_br: -1, alpha: 0}\n', 'B_f/B_r = -1'),
    ('[1, 2]\n', 'expected a mapping with a list under points'),
    ('points: [\n', 'is not valid YAML'),
])
def test_bad_duty_cycles_give_one_line_and_exit_2(capsys, tmp_path, duty, match):
    path = write(tmp_path, 'duty.yaml', duty)
    assert main(['design', '--duty-cycle', path, '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert re.search(match, err), err


@pytest.mark.parametrize('region, match', [
    ('l_sf_m: [0.8, 0.4]\nh_sf_m: [0, 1]\n', 'l_sf_m must be \\[min, max\\]'),
    ('l_sf_m: [0.4, 0.8]\n', 'h_sf_m must be \\[min, max\\]'),
    ('l_sf_m: [-0.1, 0.8]\nh_sf_m: [0, 1]\n', 'l_sf_m must be > 0'),
    ('polygon: [[0.3, 0.3], [0.6, 0.6], [0.6, 0.3], [0.3, 0.6]]\n', 'crosses itself'),
    ('polygon: [[0.3, 0.3], [0.6]]\n', 'list of \\[l_sf_m, h_sf_m\\] pairs'),
    ('box: [1, 2]\n', 'unknown field\\(s\\) box'),
    ('l_sf_m: [0.4, x]\nh_sf_m: [0, 1]\n', "l_sf_m must be a number, got 'x'"),
])
def test_bad_regions_give_one_line_and_exit_2(capsys, tmp_path, region, match):
    path = write(tmp_path, 'region.yaml', region)
    code = main(['design', '--duty-cycle', str(CONFIG_DIR / 'paper_4x4_pair.yaml'),
                 '--region', path, '--out', str(tmp_path / 'o')])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert re.search(match, err), err


@pytest.mark.parametrize('args, match', [
    (['--events', 'missing.csv'], 'cannot read events table'),
    (['--duty-cycle', 'missing.yaml'], 'cannot read duty cycle'),
])
def test_missing_inputs_give_one_line(capsys, tmp_path, args, match):
    assert main(['design', *args, '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count('\n') == 1


def test_events_without_accel_g_name_the_columns(capsys, tmp_path):
    path = write(tmp_path, 'events.csv', 'decel_g,duration_s\n0.3,1\n')
    assert main(['design', '--events', path, '--out', str(tmp_path / 'o')]) == 2
    assert 'no acceleration column' in capsys.readouterr().err


def test_duty_cycle_and_events_are_exclusive(capsys, tmp_path):
    assert main(['design', '--duty-cycle', 'a.yaml', '--events', 'b.csv', '--out', 'o']) == 2
    assert 'not allowed with' in capsys.readouterr().err


def test_the_shipped_field_duty_cycle_in_the_shipped_polygon(capsys, tmp_path):
    result = design_json(capsys, tmp_path, '--duty-cycle', str(CONFIG_DIR / 'field_4x4.yaml'),
                         '--region', str(CONFIG_DIR / 'region_polygon.yaml'))
    sources = [p['split_source'] for p in result['points']]
    assert sources == ['given'] + ['simulator'] * 5
    assert [p['implement_mass_kg'] for p in result['points']] == [0, 0, 0, 900, 0, 900]
    vertices = result['region']['vertices']
    assert len(vertices) == 5
    assert result['objective'] <= result['configured']['objective']
    ranges = result['sensitivity']['h_sf_m']
    assert ranges[0] <= result['h_sf_m'] <= ranges[1]


def test_peak_objective_scales_an_underdamped_suspensions_pitch(capsys, tmp_path):
    config = write(tmp_path, 'soft.yaml', '/**:\n  ros__parameters:\n    driveline: 4x2\n'
                   '    front_suspension_damping_n_s_m: 2000.0\n')
    duty = write(tmp_path, 'duty.yaml', 'points:\n  - {accel_g: -0.3, build_up_s: 0.0}\n')
    steady = design_json(capsys, tmp_path, '--config', config, '--duty-cycle', duty)
    peak = design_json(capsys, tmp_path, '--config', config, '--duty-cycle', duty,
                       '--objective', 'peak')
    (s,), (p,) = steady['points'], peak['points']
    assert s['peak_factor'] == 1.0 and 1.6 < p['peak_factor'] < 1.65   # step overshoot
    np.testing.assert_allclose(p['pitch_configured_deg'],
                               p['peak_factor'] * s['pitch_configured_deg'])
    assert 'peak' in peak['objective_kind']


def test_parquet_without_pyarrow_gives_one_line(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, 'pyarrow', None)
    monkeypatch.setitem(sys.modules, 'pyarrow.parquet', None)
    path = write(tmp_path, 'events.parquet', 'not read')
    assert main(['design', '--events', path, '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert 'needs pyarrow' in err and err.count('\n') == 1
