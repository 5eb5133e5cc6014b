"""The blind truth (issue #13 item 1): its bag, its truth.csv and the paper's findings."""

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from tractor_pitch_ros.validation.blind_truth import BlindTruthError, Scenario, generate
from tractor_pitch_ros.validation.blind_truth.__main__ import main

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'paper_tractor.yaml'
JOINTS = ['front_left_wheel_joint', 'front_right_wheel_joint', 'rear_left_wheel_joint',
          'rear_right_wheel_joint']
TYPES = {'/imu': 'sensor_msgs/msg/Imu', '/wheel_torque': 'sensor_msgs/msg/JointState',
         '/brake_torque': 'sensor_msgs/msg/JointState',
         '/wheel_slip': 'sensor_msgs/msg/JointState',
         '/ground_speed': 'geometry_msgs/msg/TwistStamped'}
TS = get_typestore(Stores.ROS2_JAZZY)


def read_bag(path):
    """Return {topic: [(log_ns, msg)]} and the connection types."""
    out, types = {}, {}
    with Reader(path) as reader:
        for conn in reader.connections:
            types[conn.topic] = conn.msgtype
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, TS.deserialize_cdr(raw, conn.msgtype)))
    return out, types


def read_truth(path):
    """Return the truth rows as dicts."""
    with open(path, encoding='utf-8') as stream:
        return list(csv.DictReader(stream))


def col(rows, name, phase=None):
    """Float column (nan for empty cells), optionally one phase only."""
    return np.array([float(r[name]) if r[name] else math.nan for r in rows
                     if phase is None or r['phase'] == phase])


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """-0.5 g (mcap) and -0.3 g (sqlite3) runs of the paper tractor, seed 3."""
    base = tmp_path_factory.mktemp('blind')
    out = {}
    for accel, storage in ((-0.5, 'mcap'), (-0.3, 'sqlite3')):
        d = base / f'{storage}'
        generate(CONFIG, d, Scenario(accel_g=accel, storage=storage, seed=3))
        out[accel] = d
    return out


@pytest.mark.parametrize('accel', [-0.5, -0.3])
def test_bag_topics_types_joints_and_absolute_stamps(runs, accel):
    msgs, types = read_bag(runs[accel] / 'bag')
    assert types == TYPES
    stamps = []
    for topic, items in msgs.items():
        for log_ns, msg in items:
            stamp = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
            stamps.append(stamp)
            assert log_ns >= stamp
            if hasattr(msg, 'name'):
                assert list(msg.name) == JOINTS
    assert min(stamps) > 1.6e18       # Unix epoch, not seconds since start
    first = read_truth(runs[accel] / 'truth.csv')[0]
    assert int(first['stamp_ns']) == min(stamps)
    assert float(first['time_s']) == 0.0


def test_production_fields(runs):
    msgs, _ = read_bag(runs[-0.5] / 'bag')
    wheel = [m for _t, m in msgs['/wheel_torque']]
    assert all(m.effort.size == 0 and m.velocity.size == 4 for m in wheel)
    assert all((m.effort >= 0.0).all() for _t, m in msgs['/brake_torque'])
    imu = msgs['/imu'][0][1]
    assert imu.orientation_covariance[0] == -1.0
    np.testing.assert_allclose(imu.linear_acceleration.z, 9.80665, atol=0.1)
    # 500 Hz IMU over the run, 200 Hz wheel speeds, 50 Hz radar
    duration = (msgs['/imu'][-1][0] - msgs['/imu'][0][0]) * 1e-9
    np.testing.assert_allclose(len(msgs['/imu']) / duration, 500.0, rtol=0.01)
    np.testing.assert_allclose(len(msgs['/ground_speed']) / duration, 50.0, rtol=0.03)


def test_truth_columns(runs):
    rows = read_truth(runs[-0.5] / 'truth.csv')
    for name in ('time_s', 'stamp_ns', 'bf_share', 'bf_over_br', 'alpha', 'gamma_deg', 'h0_m',
                 'hsf_100_m', 'anti_dive_pct', 'pitch_deg', 'B_f_n', 'B_r_n', 'mf_prime_nm',
                 'accel_g', 'phase'):
        assert name in rows[0]
    assert {r['phase'] for r in rows} == {'cruise', 'buildup', 'steady', 'release'}
    assert all(r['alpha'] == '' for r in rows if r['phase'] == 'cruise')
    np.testing.assert_allclose(np.median(col(rows, 'accel_g', 'steady')), -0.5, atol=0.02)


def test_paper_findings_4x4(runs):
    """Section 4.2 / Figs. 8-10, as DESIGN-NOTES section 3 lists them."""
    r5, r3 = read_truth(runs[-0.5] / 'truth.csv'), read_truth(runs[-0.3] / 'truth.csv')
    # cruise: the faster front wheels pull, the rear resist (circulating torque)
    assert np.all(col(r5, 'B_f_n', 'cruise') < -100.0)
    assert np.all(col(r5, 'B_r_n', 'cruise') > 100.0)
    # steady: front force above rear although the rear brakes give twice the torque
    assert np.all(col(r5, 'B_f_n', 'steady') > col(r5, 'B_r_n', 'steady'))
    assert np.all(col(r5, 'm_brk_rear_nm', 'steady') > col(r5, 'm_brk_front_nm', 'steady'))
    # the share depends on the deceleration: h_sf for 100 % higher at -0.3 g
    h5 = np.median(col(r5, 'hsf_100_m', 'steady'))
    h3 = np.median(col(r3, 'hsf_100_m', 'steady'))
    assert h3 > h5 + 0.015
    # alpha > 0 once built up; gamma, alpha and h_0 move during the build-up
    assert np.all(col(r5, 'alpha', 'steady') > 0.0)
    build = [r for r in r5 if r['phase'] == 'buildup' and float(r['accel_g']) < -0.2]
    for name, spread in (('gamma_deg', 1.0), ('alpha', 0.1), ('h0_m', 0.005)):
        vals = col(build, name)
        assert np.nanmax(vals) - np.nanmin(vals) > spread, name


@pytest.mark.parametrize('accel, paper_mm', [(-0.5, 350.0), (-0.3, 387.7)])
def test_hsf_100_near_paper(runs, accel, paper_mm):
    """Table 3 within a generous band: other tyres than the paper's multibody model."""
    rows = read_truth(runs[accel] / 'truth.csv')
    np.testing.assert_allclose(np.median(col(rows, 'hsf_100_m', 'steady')) * 1000.0,
                               paper_mm, atol=35.0)


def test_deterministic_per_seed(tmp_path, runs):
    generate(CONFIG, tmp_path / 'a', Scenario(accel_g=-0.5, storage='mcap', seed=3))
    assert ((tmp_path / 'a' / 'truth.csv').read_bytes()
            == (runs[-0.5] / 'truth.csv').read_bytes())
    a, _ = read_bag(tmp_path / 'a' / 'bag')
    b, _ = read_bag(runs[-0.5] / 'bag')
    np.testing.assert_array_equal([m.linear_acceleration.x for _t, m in a['/imu']],
                                  [m.linear_acceleration.x for _t, m in b['/imu']])
    generate(CONFIG, tmp_path / 'c', Scenario(accel_g=-0.5, seed=4))
    c, _ = read_bag(tmp_path / 'c' / 'bag')
    assert c['/ground_speed'][0][1].twist.linear.x != b['/ground_speed'][0][1].twist.linear.x


def test_instrumented_bus_rates_orientation_4x2(tmp_path):
    """Hub torques carried; bus rates; measured pitch with its covariance; the 4x2 split."""
    generate(CONFIG, tmp_path, Scenario(accel_g=-0.3, rates='bus', sensors='instrumented',
                                        imu_orientation=True, seed=1,
                                        overrides={'driveline': '4x2'}))
    msgs, _ = read_bag(tmp_path / 'bag')
    with_effort = [m for _t, m in msgs['/wheel_torque'] if m.effort.size == 4]
    assert with_effort and all(m.effort[0] < 0.0 for m in with_effort[-200:-100])
    imu = msgs['/imu'][len(msgs['/imu']) // 2][1]
    assert imu.orientation_covariance[0] > 0.0 and imu.orientation.y != 0.0
    duration = (msgs['/imu'][-1][0] - msgs['/imu'][0][0]) * 1e-9
    np.testing.assert_allclose(len(msgs['/imu']) / duration, 100.0, rtol=0.02)
    rows = read_truth(tmp_path / 'truth.csv')
    # 4x2, hub brakes: B_f/B_r = 0.5 (tau_r/tau_f)(R_r/R_f) = 0.5265 less the wheels' spin
    # inertia (which the brakes also decelerate), alpha = 0, h_0 = 0
    np.testing.assert_allclose(np.median(col(rows, 'bf_over_br', 'steady')), 0.5265,
                               rtol=0.06)
    np.testing.assert_allclose(col(rows, 'alpha', 'steady'), 0.0, atol=1e-9)


def test_bad_option_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(['--out', str(tmp_path / 'x'), '--slip-stiffness-ratio', '9']) == 2
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and 'slip-stiffness-ratio' in err
    with pytest.raises(BlindTruthError, match='no "ros__parameters"'):
        bad = tmp_path / 'bad.yaml'
        bad.write_text('a: 1\n')
        generate(bad, tmp_path / 'y', Scenario())
