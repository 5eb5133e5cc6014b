"""``tractor-pitch line``: the designer's view of one operating point."""

import json
import subprocess
import sys

import numpy as np
import pytest

from tractor_pitch_ros.cli import main


def run_json(capsys, *args):
    assert main(['line', '--json', *args]) == 0
    return json.loads(capsys.readouterr().out)


def test_json_has_the_contract_keys(capsys):
    report = run_json(capsys, '--bf-over-br', '2.13', '--alpha', '1.36')
    for key in ('gamma_deg', 'h0_m', 'hsf_100_m', 'anti_dive_pct', 'pitch_ss_deg',
                'pitch_tyre_deg'):
        assert isinstance(report[key], float)
    np.testing.assert_allclose(report['hsf_100_m'], 0.350, atol=0.001)


def test_a_4x2_config_needs_no_force_split(tmp_path, capsys):
    config = tmp_path / 'tractor_4x2.yaml'
    config.write_text('/**:\n  ros__parameters:\n    driveline: 4x2\n    brake_location: body\n')
    report = run_json(capsys, '--config', str(config), '--accel-g', '-0.3')
    np.testing.assert_allclose(report['hsf_100_m'], 0.6783, atol=1e-4)
    np.testing.assert_allclose(report['pitch_ss_deg'], 0.32, atol=0.03)


def test_infinities_are_reported_as_such(capsys):
    report = run_json(capsys, '--bf-over-br', '0', '--alpha', 'inf')
    assert report['gamma_deg'] == 90.0
    assert report['hsf_100_m'] == 'inf'
    assert report['h0_m'] is None


def test_positive_acceleration_is_the_anti_lift_line(capsys):
    report = run_json(capsys, '--accel-g', '0.3', '--bf-over-br', '0.8')
    assert report['mode'] == 'anti-lift'
    np.testing.assert_allclose(report['h0_m'], 13 / 63 * 0.45)


def test_the_readable_table_names_each_quantity(capsys):
    assert main(['line', '--bf-over-br', '2', '--alpha', '1', '--hsf', '0.35']) == 0
    out = capsys.readouterr().out
    assert 'h_sf for 100 % at l_sf (Eq. 28)' in out
    assert 'actual pole height h_sf' in out and '0.35' in out


@pytest.mark.parametrize('args, message', [
    ([], '4x4: B_f/B_r and alpha are not statically determined'),
    (['--alpha', '-1', '--bf-over-br', '1'], 'alpha = -1 requires B_f = 0'),
    (['--accel-g', 'nan'], 'NaN is not an operating point'),
    (['--alpha', 'many'], "not a number: 'many'"),
    (['--config', '/no/such.yaml', '--bf-over-br', '1', '--alpha', '0'],
     'cannot read parameter file'),
])
def test_bad_arguments_give_one_line_and_status_2(args, message):
    result = subprocess.run([sys.executable, '-m', 'tractor_pitch_ros.cli', 'line', *args],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 2
    assert message in result.stderr
    assert 'Traceback' not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize('argv', [
    ['line', '--decel-g', '0.3'],
    ['line', '--decel-g=-0.5', '--json'],
    ['line', '--decel-g'],
    ['simulate', '--decel-g', '-0.3'],
])
def test_the_withdrawn_decel_g_names_its_replacement(argv):
    result = subprocess.run([sys.executable, '-m', 'tractor_pitch_ros.cli', *argv],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"tractor-pitch {argv[0]}: error: --decel-g was replaced by --accel-g with the "
        f"paper's sign: braking is negative (see --help)"]
    assert result.stdout == ''


@pytest.mark.parametrize('accel_g, mode', [(-0.3, 'anti-dive'), (0.2, 'anti-lift')])
def test_accel_g_has_the_papers_sign(capsys, accel_g, mode):
    report = run_json(capsys, '--accel-g', str(accel_g), '--bf-over-br', '0.8',
                      '--alpha', '1.0')
    assert report['mode'] == mode
    sign = -1.0 if accel_g < 0 else 1.0
    assert sign * (report['B_f_n'] + report['B_r_n']) < 0.0
