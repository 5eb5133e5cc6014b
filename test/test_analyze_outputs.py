"""
``tractor-pitch analyze`` on recordings as a real recorder leaves them.

Unix-time stamps give the same estimates as the simulator's stamps from 0 (column by column),
the events table beside the CSV, ``--bag-out`` read back, and Ctrl-C leaving whole outputs.
"""

import csv
import os
import signal
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from rosbags.rosbag2 import Reader, Writer
from rosbags.typesys import Stores, get_typestore

from tractor_pitch_ros.bag.reader import open_bag
from tractor_pitch_ros.bag.writer import read_truth_csv, write_bag
from tractor_pitch_ros.cli import main
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.events import EVENT_COLUMNS
from tractor_pitch_ros.nodes.outputs import OUTPUT_NAMES
from tractor_pitch_ros.sim.manoeuvres import Manoeuvre
from tractor_pitch_ros.sim.run import run_scenario

EPOCH_SHIFT_NS = 1_700_000_000_000_000_000


def _manoeuvre(duration_s: float) -> Manoeuvre:
    """Braking at 0.3 g from 0.8 s to 2.3 s, then rolling on until ``duration_s``."""
    return Manoeuvre(name='stop and roll', initial_speed_m_s=12.0, duration_s=duration_s,
                     stop_speed_m_s=1.0, time_s=(0.0, 0.8, 1.1, 2.0, 2.3, duration_s),
                     front_brake_nm=(0.0, 0.0, 250.0, 250.0, 0.0, 0.0),
                     rear_brake_nm=(0.0, 0.0, 500.0, 500.0, 0.0, 0.0),
                     drive_nm=(0.0,) * 6)


def _restamped(source, target, shift_ns: int) -> None:
    """Copy a bag with every header stamp and receive time moved by ``shift_ns``."""
    store = get_typestore(Stores.ROS2_JAZZY)
    stamp = struct.Struct('<iI')  # header.stamp right after the 4-byte CDR encapsulation
    with Reader(source) as reader, Writer(target, version=9) as writer:
        out = {conn.id: writer.add_connection(conn.topic, conn.msgtype, typestore=store)
               for conn in reader.connections}
        for conn, timestamp, raw in reader.messages():
            data = bytearray(raw)
            sec, nsec = stamp.unpack_from(data, 4)
            ns = sec * 1_000_000_000 + nsec + shift_ns
            stamp.pack_into(data, 4, ns // 1_000_000_000, ns % 1_000_000_000)
            writer.write(out[conn.id], timestamp + shift_ns, bytes(data))


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Write a 4 s run with one braking, stamped from 0 and in Unix time (+1.7e18 ns)."""
    folder = tmp_path_factory.mktemp('stamps')
    result = run_scenario(load_params(), _manoeuvre(4.0), seed=5)
    write_bag(folder / 'sim', result.sensors)
    _restamped(folder / 'sim', folder / 'unix', EPOCH_SHIFT_NS)
    return folder


def _csv_rows(path):
    with open(path, newline='') as handle:
        return list(csv.reader(handle))


def test_unix_time_stamps_give_the_same_estimates_column_by_column(bags, tmp_path, capsys):
    sim, unix = tmp_path / 'sim.csv', tmp_path / 'unix.csv'
    assert main(['analyze', str(bags / 'sim'), '--out', str(sim)]) == 0
    assert main(['analyze', str(bags / 'unix'), '--out', str(unix)]) == 0
    assert '2023-11-14 22:13:20.002 UTC' in capsys.readouterr().out
    a, b = read_truth_csv(sim), read_truth_csv(unix)
    assert list(a) == list(b) and list(a)[:2] == ['time_s', 'stamp_ns']
    for column in a:
        if column != 'stamp_ns':
            np.testing.assert_array_equal(b[column], a[column], err_msg=column)
    # Full resolution: one distinct time per row, stamps exact integers.
    assert np.unique(b['time_s']).size == b['time_s'].size == 2000
    sim_rows, unix_rows = _csv_rows(sim)[1:], _csv_rows(unix)[1:]
    for x, y in zip(sim_rows, unix_rows):
        assert int(y[1]) - int(x[1]) == EPOCH_SHIFT_NS
        assert int(x[1]) == 2_000_000 + round(float(x[0]) * 1e9)
    # The events tables agree too, but for the absolute stamps.
    ea, eb = (_csv_rows(tmp_path / f'{name}.events.csv') for name in ('sim', 'unix'))
    assert ea[0] == eb[0] == list(EVENT_COLUMNS)
    assert len(ea) == 2 and ea[1][1] == 'braking'
    stamps = [EVENT_COLUMNS.index(c) for c in ('start_stamp_ns', 'end_stamp_ns')]
    for k, (x, y) in enumerate(zip(ea[1], eb[1])):
        assert int(y) - int(x) == EPOCH_SHIFT_NS if k in stamps else x == y


def test_the_plot_of_a_unix_time_recording_is_labelled_with_its_utc_start(bags, tmp_path,
                                                                          capsys):
    png = tmp_path / 'unix.png'
    assert main(['analyze', str(bags / 'unix'), '--out', str(tmp_path / 'u.csv'),
                 '--plot', str(png)]) == 0
    assert png.stat().st_size > 10000
    assert f'plot -> {png}' in capsys.readouterr().out


def test_bag_out_holds_the_nodes_output_topics_equal_to_the_csv(bags, tmp_path):
    out, bag_out = tmp_path / 'e.csv', tmp_path / 'estimates'
    assert main(['analyze', str(bags / 'unix'), '--out', str(out), '--bag-out',
                 str(bag_out)]) == 0
    rows = read_truth_csv(out)
    with open_bag(bag_out) as bag:
        assert bag.storage == 'mcap'
        assert {name: info.msgtype for name, info in bag.topics.items()} == {
            '/pitch_estimate': 'sensor_msgs/msg/JointState',
            '/pitch_markers': 'visualization_msgs/msg/MarkerArray'}
        assert bag.topics['/pitch_estimate'].count == rows['time_s'].size
        # Markers every 0.05 s of input time, as the node publishes them.
        assert bag.topics['/pitch_markers'].count == pytest.approx(4.0 / 0.05, abs=2)
        estimates, stamps = [], []
        for topic, msgtype, timestamp, raw in bag.messages():
            msg = bag.deserialize(raw, msgtype)
            header = msg.header if topic == '/pitch_estimate' else msg.markers[0].header
            assert header.stamp.sec * 1_000_000_000 + header.stamp.nanosec == timestamp
            if topic == '/pitch_estimate':
                assert tuple(msg.name) == OUTPUT_NAMES
                estimates.append(dict(zip(msg.name, msg.position.tolist())))
                stamps.append(timestamp)
    assert stamps == [int(row[1]) for row in _csv_rows(out)[1:]]
    for column in ('bf_share', 'alpha', 'hsf_100_m', 'B_f_n_std'):
        np.testing.assert_allclose([e[column] for e in estimates], rows[column],
                                   rtol=1e-9, equal_nan=True, err_msg=column)
    # On the wire in radians (REP-103), in the CSV in degrees.
    np.testing.assert_allclose(np.degrees([e['pitch_rad'] for e in estimates]),
                               rows['pitch_deg'], rtol=1e-9, equal_nan=True)


def test_ctrl_c_leaves_a_complete_csv_and_events_table_of_what_was_processed(tmp_path):
    result = run_scenario(load_params(), _manoeuvre(40.0), seed=6)
    write_bag(tmp_path / 'bag', result.sensors)
    out = tmp_path / 'est.csv'
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    process = subprocess.Popen(
        [sys.executable, '-m', 'tractor_pitch_ros.cli', 'analyze', str(tmp_path / 'bag'),
         '--out', str(out)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    try:
        # Wait for the first blocks of rows (in the braking phase), then interrupt.
        while process.poll() is None and (not out.exists() or out.stat().st_size < 2_000_000):
            time.sleep(0.02)
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 130, stderr
    assert stderr.strip().count('\n') == 0 and 'interrupted after' in stderr
    assert 'Traceback' not in stderr
    text = out.read_text()
    assert text.endswith('\n')
    rows = _csv_rows(out)
    assert all(len(row) == len(rows[0]) for row in rows)
    assert 1000 < len(rows) - 1 < 20000  # stopped early, somewhere in the recording
    times = np.array([float(row[0]) for row in rows[1:]])
    assert np.all(np.diff(times) > 0)
    events = _csv_rows(tmp_path / 'est.events.csv')
    assert events[0] == list(EVENT_COLUMNS) and len(events) == 2
    assert float(events[1][EVENT_COLUMNS.index('end_time_s')]) < 2.5 < times[-1]
    assert f'{len(rows) - 1} estimates' in stdout


def test_a_reader_process_gives_the_same_csv_as_one_process(bags, tmp_path):
    one, two = tmp_path / 'one.csv', tmp_path / 'two.csv'
    assert main(['analyze', str(bags / 'unix'), '--out', str(one), '--jobs', '1']) == 0
    assert main(['analyze', str(bags / 'unix'), '--out', str(two), '--jobs', '2']) == 0
    assert one.read_text() == two.read_text()
    assert (tmp_path / 'one.events.csv').read_text() == (tmp_path / 'two.events.csv').read_text()


def _with_early_wheel_message(source, target, lead_ns: int) -> int:
    """Copy a bag with one more wheel_torque message, ``lead_ns`` before every other one."""
    store = get_typestore(Stores.ROS2_JAZZY)
    stamp = struct.Struct('<iI')
    with Reader(source) as reader, Writer(target, version=9) as writer:
        out = {conn.id: writer.add_connection(conn.topic, conn.msgtype, typestore=store)
               for conn in reader.connections}
        messages = list(reader.messages())
        first_ns = min(t for _, t, _ in messages)
        wheel = next((c, r) for c, _, r in messages if c.topic.endswith('wheel_torque'))
        data = bytearray(wheel[1])
        early = first_ns - lead_ns
        stamp.pack_into(data, 4, early // 1_000_000_000, early % 1_000_000_000)
        writer.write(out[wheel[0].id], early, bytes(data))
        imu = 0
        for conn, timestamp, raw in messages:
            writer.write(out[conn.id], timestamp, raw)
            imu += conn.topic.endswith('imu')
    return imu


@pytest.mark.parametrize('jobs', ['1', '2'])
def test_a_wheel_message_first_does_not_tick_a_recording_with_an_imu(bags, tmp_path, jobs):
    imu_count = _with_early_wheel_message(bags / 'unix', tmp_path / 'early', 1_000_000)
    early, plain = tmp_path / 'early.csv', tmp_path / 'plain.csv'
    assert main(['analyze', str(tmp_path / 'early'), '--out', str(early), '--jobs', jobs]) == 0
    assert main(['analyze', str(bags / 'unix'), '--out', str(plain), '--jobs', jobs]) == 0
    rows, reference = _csv_rows(early), _csv_rows(plain)
    # One estimate per IMU tick, the first at the first IMU stamp: the early wheel_torque
    # message is assimilated, not ticked on.
    assert len(rows) - 1 == imu_count == len(reference) - 1
    stamp = rows[0].index('stamp_ns')
    assert [r[stamp] for r in rows[1:]] == [r[stamp] for r in reference[1:]]
