"""
``tractor-pitch analyze`` end to end on real bags from the simulator.

The CSV contract, the plot with the truth overlaid, topic remapping, and one-line errors
for unusable bags.
"""

import io
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

from tractor_pitch_ros.bag.writer import read_truth_csv, write_bag, write_truth_csv
from tractor_pitch_ros.cli import analyze, main
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.estimator import CSV_COLUMNS
from tractor_pitch_ros.sim.manoeuvres import Manoeuvre
from tractor_pitch_ros.sim.run import run_scenario

SHORT = Manoeuvre(name='short stop', initial_speed_m_s=12.0, duration_s=2.0,
                  stop_speed_m_s=1.0, time_s=(0.0, 0.8, 1.1, 2.0),
                  front_brake_nm=(0.0, 0.0, 250.0, 250.0),
                  rear_brake_nm=(0.0, 0.0, 500.0, 500.0), drive_nm=(0.0, 0.0, 0.0, 0.0))


@pytest.fixture(scope='module')
def short_run(tmp_path_factory):
    """Write a 2 s braking run as ``DIR/bag`` (default names) and ``DIR/truth.csv``."""
    result = run_scenario(load_params(), SHORT, seed=4)
    folder = tmp_path_factory.mktemp('run')
    write_bag(folder / 'bag', result.sensors)
    write_truth_csv(folder / 'truth.csv', result.truth)
    renamed = tmp_path_factory.mktemp('renamed') / 'bag'
    write_bag(renamed, result.sensors, 'sqlite3', topic_names={'imu': '/tractor/imu'})
    return folder, renamed, result


def test_analyze_writes_one_row_per_imu_sample_with_the_shared_columns_and_a_plot(
        short_run, tmp_path, capsys):
    folder, _, result = short_run
    out, png = tmp_path / 'e.csv', tmp_path / 'e.png'
    assert main(['analyze', str(folder / 'bag'), '--out', str(out), '--plot', str(png)]) == 0
    columns = read_truth_csv(out)
    for column in CSV_COLUMNS:
        assert column in columns
        assert column == 'time_s' or column + '_std' in columns
    assert columns['time_s'].size == result.sensors.imu.stamp_ns.size
    # Undefined before braking (empty cells), defined while braking.
    before = columns['time_s'] < 0.7
    assert np.isnan(columns['alpha'][before]).all()
    assert np.isfinite(columns['alpha'][columns['time_s'] > 1.6]).all()
    assert png.stat().st_size > 10000
    assert 'x real time' in capsys.readouterr().out


def test_a_truth_with_a_text_column_is_overlaid(short_run, tmp_path, monkeypatch):
    # A validation truth carries a text column (phase): the plot reads the columns it draws.
    from tractor_pitch_ros.cli import analyze
    folder, _, result = short_run
    lines = (folder / 'truth.csv').read_text().splitlines()
    (tmp_path / 'truth.csv').write_text('\n'.join(
        [lines[0] + ',phase'] + [line + ',cruise' for line in lines[1:]]) + '\n')
    (tmp_path / 'bag').symlink_to(folder / 'bag', target_is_directory=True)
    summary = analyze._truth_beside(tmp_path / 'bag')
    assert summary is not None and 'phase' not in summary
    assert np.nanmax(summary['B_f_n']) > 1000.0
    png = tmp_path / 'e.png'
    assert main(['analyze', str(tmp_path / 'bag'), '--out', str(tmp_path / 'e.csv'),
                 '--plot', str(png)]) == 0
    assert png.stat().st_size > 10000


def test_remapped_topics_give_the_same_estimates_from_sqlite3(short_run, tmp_path):
    folder, renamed, _ = short_run
    default, remapped = tmp_path / 'a.csv', tmp_path / 'b.csv'
    assert main(['analyze', str(folder / 'bag'), '--out', str(default)]) == 0
    assert main(['analyze', str(renamed), '--out', str(remapped),
                 '--topic', 'imu:=/tractor/imu']) == 0
    a, b = read_truth_csv(default), read_truth_csv(remapped)
    np.testing.assert_allclose(b['bf_share'], a['bf_share'], equal_nan=True)


def test_wrong_joint_names_are_counted_not_fatal(short_run, tmp_path, capsys):
    folder, _, _ = short_run
    code = main(['analyze', str(folder / 'bag'), '--out', str(tmp_path / 'c.csv'),
                 '--joints', 'a,b,c,d'])
    assert code == 0
    assert 'undecodable' in capsys.readouterr().out


def _bag_with(path, topic, msgtype, message):
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(path, version=8) as writer:
        conn = writer.add_connection(topic, msgtype, typestore=store)
        writer.write(conn, 1_000_000_000, store.serialize_cdr(message, msgtype))


@pytest.mark.parametrize('problem', ['missing', 'no topics', 'wrong type', 'broken',
                                     'bad remap'])
def test_unusable_bags_give_one_line_and_exit_2(problem, short_run, tmp_path, capsys):
    folder, _, _ = short_run
    bag = tmp_path / 'bag'
    args = []
    if problem == 'missing':
        bag = tmp_path / 'nowhere'
    elif problem == 'no topics' or problem == 'wrong type':
        store = get_typestore(Stores.ROS2_JAZZY)
        string = store.types['std_msgs/msg/String']
        _bag_with(bag, 'chatter' if problem == 'no topics' else 'imu', 'std_msgs/msg/String',
                  string(data='hello'))
    elif problem == 'broken':
        bag = tmp_path / 'broken.mcap'
        bag.write_bytes(b'\x89MCAP0\r\n' + b'garbage' * 100)
    elif problem == 'bad remap':
        bag = folder / 'bag'
        args = ['--topic', 'imu:=/nowhere']
    code = main(['analyze', str(bag), '--out', str(tmp_path / 'x.csv')] + args)
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert 'Traceback' not in err
    expected = {'missing': 'no such file', 'no topics': 'none of the input topics',
                'wrong type': 'expected sensor_msgs/msg/Imu', 'broken': 'corrupt',
                'bad remap': 'no topic /nowhere'}[problem]
    assert expected in err


def test_the_progress_bar_redraws_at_most_ten_times_a_second_and_only_on_a_terminal(
        monkeypatch):
    class Terminal(io.StringIO):
        def isatty(self):
            return True
    terminal, clock = Terminal(), [0.0]
    monkeypatch.setattr(sys, 'stderr', terminal)
    monkeypatch.setattr(analyze.time, 'perf_counter', lambda: clock[0])
    bar = analyze._Progress(100_000, enabled=True)
    for done in range(1, 100_001):
        clock[0] = done * 1e-5  # the whole bag in 1 s
        if done >= bar.due:
            bar.update(done)
    bar.close(100_000)
    lines = terminal.getvalue().split('\r')[1:]
    assert 9 <= len(lines) <= 11  # every 0.1 s, and the final state
    assert lines[-1].startswith('analyze [' + '#' * 30 + '] 100.0 %  ')
    assert lines[-1].endswith(' 100000 msg/s\n')
    monkeypatch.setattr(sys, 'stderr', io.StringIO())
    piped = analyze._Progress(100_000, enabled=True)
    assert not piped.enabled and piped.due == sys.maxsize
