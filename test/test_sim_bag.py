"""simulate -> rosbag2 bag on disk -> rosbags -> every message decodes; truth.csv; CLI errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from tractor_pitch_ros.bag.contract import DEFAULT_JOINT_NAMES, INPUT_TOPICS, decoder
from tractor_pitch_ros.bag.writer import read_truth_csv
from tractor_pitch_ros.cli import main
from tractor_pitch_ros.sim.run import TRUTH_COLUMNS

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
SHARED = ('time_s', 'bf_share', 'bf_over_br', 'alpha', 'gamma_deg', 'h0_m', 'hsf_100_m',
          'anti_dive_pct', 'pitch_pred_deg', 'pitch_deg')


def simulate(out: Path, *extra: str) -> None:
    assert main(['simulate', '--out', str(out), *extra]) == 0


@pytest.mark.parametrize('storage, sensors', [('mcap', 'production'),
                                              ('sqlite3', 'instrumented'), ('mcap', 'ahrs')])
def test_every_message_of_a_simulated_bag_decodes_with_rosbags(tmp_path, storage, sensors):
    simulate(tmp_path, '--storage', storage, '--sensors', sensors, '--seed', '7')
    bag = tmp_path / 'bag'
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == storage
    record = json.loads(meta['custom_data']['tractor_pitch_ros.simulation'])
    assert record['seed'] == 7 and record['sensors'] == sensors
    assert set(record['sensor_errors']) >= {'accel_bias_m_s2', 'brake_gain', 'radius_scale'}
    counts: dict[str, int] = {}
    efforts = orientations = 0
    with Reader(bag) as reader:
        # Every input of the contract but an active suspension's force: the tractor is passive.
        assert {c.topic: c.msgtype for c in reader.connections} == {
            f'/{role}': spec.msgtype for role, spec in INPUT_TOPICS.items()
            if role != 'front_suspension_force'}
        for conn in reader.connections:
            (qos,) = conn.ext.offered_qos_profiles
            assert (qos.reliability.name, qos.durability.name) == ('BEST_EFFORT', 'VOLATILE')
        for conn, timestamp, raw in reader.messages():
            msg = TYPESTORE.deserialize_cdr(raw, conn.msgtype)
            role = conn.topic[1:]
            sample = decoder(role)(msg)
            assert round(sample.stamp_s * 1e9) == timestamp
            counts[role] = counts.get(role, 0) + 1
            if role in ('wheel_torque', 'brake_torque', 'wheel_slip'):
                assert list(msg.name) == list(DEFAULT_JOINT_NAMES)
            if role == 'wheel_torque':
                efforts += len(msg.effort) > 0
            if role == 'imu':
                orientations += msg.orientation_covariance[0] != -1.0
                assert msg.header.frame_id == 'base_link'
        assert counts == {c.topic[1:]: c.msgcount for c in reader.connections}
    duration = meta['duration']['nanoseconds'] * 1e-9
    assert counts['imu'] == pytest.approx(500 * duration, abs=2)
    assert counts['ground_speed'] == pytest.approx(50 * duration, abs=2)
    if sensors == 'instrumented':
        assert efforts == pytest.approx(500 * duration, abs=2)
    else:
        assert efforts == 0
    assert orientations == (counts['imu'] if sensors == 'ahrs' else 0)


def test_truth_csv_has_the_shared_columns_and_empty_cells_for_undefined_alpha(tmp_path):
    simulate(tmp_path, '--accel-g', '-0.3')
    text = (tmp_path / 'truth.csv').read_text().splitlines()
    assert tuple(text[0].split(',')) == TRUTH_COLUMNS
    assert TRUTH_COLUMNS[:len(SHARED)] == SHARED
    first = dict(zip(TRUTH_COLUMNS, text[1].split(',')))
    assert first['alpha'] == '' and first['gamma_deg'] != ''
    truth = read_truth_csv(tmp_path / 'truth.csv')
    assert np.all(np.diff(truth['time_s']) > 0.0)
    assert np.nanmax(truth['decel_g']) == pytest.approx(0.3, abs=0.02)


def test_the_same_seed_writes_the_same_bag_and_another_seed_does_not(tmp_path):
    for name, seed in (('a', '3'), ('b', '3'), ('c', '4')):
        simulate(tmp_path / name, '--seed', seed)
    raw = {name: (tmp_path / name / 'bag' / 'bag.mcap').read_bytes() for name in 'abc'}
    assert raw['a'] == raw['b']
    assert raw['a'] != raw['c']


def test_the_default_slip_stiffness_ratio_writes_the_bag_and_truth_without_it(tmp_path):
    simulate(tmp_path / 'plain', '--seed', '2')
    simulate(tmp_path / 'one', '--seed', '2', '--slip-stiffness-ratio', '1')
    simulate(tmp_path / 'soft', '--seed', '2', '--slip-stiffness-ratio', '0.6')
    for name in ('bag/bag.mcap', 'truth.csv'):
        plain = (tmp_path / 'plain' / name).read_bytes()
        assert (tmp_path / 'one' / name).read_bytes() == plain
        assert (tmp_path / 'soft' / name).read_bytes() != plain
    meta = yaml.safe_load((tmp_path / 'soft' / 'bag' / 'metadata.yaml').read_text())
    record = json.loads(meta['rosbag2_bagfile_information']['custom_data'][
        'tractor_pitch_ros.simulation'])
    assert record['slip_stiffness_ratio'] == 0.6


def test_noise_free_sensors_read_the_truth(tmp_path):
    simulate(tmp_path, '--profile', 'noise-free', '--driveline', '4x2')
    truth = read_truth_csv(tmp_path / 'truth.csv')
    with Reader(tmp_path / 'bag') as reader:
        imu = [decoder('imu')(TYPESTORE.deserialize_cdr(raw, c.msgtype))
               for c, _, raw in reader.messages() if c.topic == '/imu']
        radar = [decoder('ground_speed')(TYPESTORE.deserialize_cdr(raw, c.msgtype))
                 for c, _, raw in reader.messages() if c.topic == '/ground_speed']
    t = np.array([s.stamp_s for s in radar])
    np.testing.assert_allclose([s.speed_m_s for s in radar],
                               np.interp(t, truth['time_s'], truth['speed_m_s']), atol=1e-6)
    t = np.array([s.stamp_s for s in imu])
    np.testing.assert_allclose([s.gyro_y_rad_s for s in imu],
                               np.radians(np.interp(t, truth['time_s'],
                                                    truth['pitch_rate_deg_s'])), atol=1e-4)


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize('content, message', [
    ('initial_speed_m_s: 10\nduration_s: 5\nprofile:\n  time_s: [0, 1]\n'
     '  rear_brake_nm: [0]\n', 'profile.rear_brake_nm has 1 values for 2 time_s knots'),
    ('initial_speed_m_s: 10\nprofile:\n  time_s: [0]\n', 'missing field duration_s'),
    ('initial_speed_m_s: [10\n', 'is not valid YAML'),
])
def test_a_bad_manoeuvre_file_is_one_line_naming_the_field(tmp_path, capsys, content,
                                                           message):
    path = write(tmp_path / 'm.yaml', content)
    assert main(['simulate', '--out', str(tmp_path / 'o'), '--manoeuvre', str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and message in err and 'm.yaml' in err


def test_a_bad_parameter_file_is_one_line_naming_the_parameter(tmp_path, capsys):
    path = write(tmp_path / 'p.yaml', '/**:\n  ros__parameters:\n    mass_kg: -5.0\n')
    assert main(['simulate', '--out', str(tmp_path / 'o'), '--config', str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'mass_kg' in err


def test_accel_g_with_a_manoeuvre_file_is_refused(tmp_path, capsys):
    path = write(tmp_path / 'm.yaml', 'initial_speed_m_s: 5\nduration_s: 1\nprofile:\n'
                 '  time_s: [0]\n')
    assert main(['simulate', '--out', str(tmp_path / 'o'), '--manoeuvre', str(path),
                 '--accel-g', '-0.3']) == 2
    assert '--accel-g applies to the brake and traction' in capsys.readouterr().err


def test_a_user_manoeuvre_file_runs(tmp_path):
    path = write(tmp_path / 'stop.yaml', 'name: gentle stop\ninitial_speed_m_s: 8\n'
                 'duration_s: 4\nprofile:\n  time_s: [0, 1, 1.5]\n  front_brake_nm: [0, 0, 150]'
                 '\n  rear_brake_nm: [0, 0, 300]\n')
    simulate(tmp_path / 'o', '--manoeuvre', str(path))
    truth = read_truth_csv(tmp_path / 'o' / 'truth.csv')
    assert truth['speed_m_s'][0] == 8.0 and truth['speed_m_s'][-1] < 8.0


def test_an_output_directory_that_is_not_a_bag_is_never_overwritten(tmp_path, capsys):
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'notes.txt').write_text('keep me')
    assert main(['simulate', '--out', str(tmp_path)]) == 2
    assert 'not a previous bag' in capsys.readouterr().err
    assert (tmp_path / 'bag' / 'notes.txt').read_text() == 'keep me'


def test_a_run_plots_with_truth_and_estimate_bands(tmp_path):
    simulate(tmp_path, '--accel-g', '-0.3', '--plot', str(tmp_path / 'run.png'))
    png = (tmp_path / 'run.png').read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 20_000
    truth = read_truth_csv(tmp_path / 'truth.csv')
    estimate = {'time_s': truth['time_s'], 'hsf_100_m': truth['hsf_100_m'] + 0.01,
                'hsf_100_m_std': np.full(truth['time_s'].size, 0.005)}
    from tractor_pitch_ros.plots import plot_run
    out = plot_run(truth, estimate, tmp_path / 'both.png', pole_height_m=0.45)
    assert out.stat().st_size > 20_000
    with pytest.raises(ValueError, match='truth or estimate'):
        plot_run(None, None, tmp_path / 'none.png')


@pytest.mark.parametrize('manoeuvre, accel_g, message', [
    ('brake', '0.3', '--accel-g = 0.3: a braking run needs a negative acceleration'),
    ('traction', '-0.2', '--accel-g = -0.2: a traction run needs a positive acceleration'),
])
def test_accel_g_of_the_wrong_sign_is_refused(tmp_path, capsys, manoeuvre, accel_g, message):
    assert main(['simulate', '--out', str(tmp_path / 'o'), '--manoeuvre', manoeuvre,
                 '--accel-g', accel_g]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / 'o').exists()
