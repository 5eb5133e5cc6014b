"""The simulator in time slices: the same sensors and bag whatever the slicing; truth CSV text."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from tractor_pitch_ros.bag.writer import BagWriter, read_truth_csv, write_bag
from tractor_pitch_ros.cli import main
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.errors import BagError
from tractor_pitch_ros.plots import plot_run
from tractor_pitch_ros.sim.manoeuvres import WorkingDay
from tractor_pitch_ros.sim.run import TRUTH_COLUMNS, prepare_scenario
from tractor_pitch_ros.sim.sensors import STANDARD, concatenate_sensors

# A 30 s day: the wheels stop and pull away again inside the slices and across them.
SHORT_DAY = WorkingDay(minutes=0.5, events=2)
# The standard profile's constant errors and encoders (100 pulses a turn), no white noise:
# the values then do not depend on the order in which the noise is drawn.
NO_WHITE_NOISE = dataclasses.replace(
    STANDARD, accel_noise_m_s2=0.0, gyro_noise_rad_s=0.0, orientation_noise_rad=0.0,
    brake_noise_rel=0.0, brake_noise_nm=0.0, hub_noise_rel=0.0, hub_noise_nm=0.0,
    wheel_noise_rad_s=0.0, radar_noise_m_s=0.0)


def messages(bag: Path) -> list[tuple[str, int, bytes]]:
    with Reader(bag) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def scenario(sensor_set: str, seed: int = 5, profile=NO_WHITE_NOISE):
    setup = prepare_scenario(load_params(), SHORT_DAY, sensor_set=sensor_set, seed=seed)
    return dataclasses.replace(setup, sensor_profile=profile)


# Pulses counted over each 0.1 s wheel speed sample (an ISO 11783-like bus ECU).
COUNTED = dataclasses.replace(NO_WHITE_NOISE, wheel_rate_hz=10.0, encoder_window=1.0)


@functools.lru_cache(maxsize=None)
def slices(sensor_set: str, slice_s: float, white_noise: bool = False,
           counted: bool = False) -> list:
    """Return the slices of the short day with seed 5 (computed once per module)."""
    profile = COUNTED if counted else STANDARD if white_noise else NO_WHITE_NOISE
    return list(scenario(sensor_set, profile=profile).slices(slice_s))


def streams(data) -> dict[str, np.ndarray]:
    out = {}
    for role in ('wheel_torque', 'brake_torque', 'wheel_slip', 'ground_speed', 'imu'):
        stream = getattr(data, role)
        for item in dataclasses.fields(stream):
            value = getattr(stream, item.name)
            if isinstance(value, np.ndarray):
                out[f'{role}.{item.name}'] = value
    return out


@pytest.mark.parametrize('sensor_set,counted', [
    ('production', False), ('instrumented', False), ('production', True)])
def test_slices_of_any_length_give_the_sensors_of_the_whole_run(sensor_set, counted):
    whole = slices(sensor_set, 600.0, counted=counted)
    sliced = slices(sensor_set, 10.0, counted=counted)
    assert (len(whole), len(sliced)) == (1, 4)
    a, b = streams(whole[0].sensors), streams(concatenate_sensors([s.sensors for s in sliced]))
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    # The encoders saw the wheels stop: quantised speeds, zero at rest, across the slices.
    speeds = a['wheel_torque.velocity'][:, 0][np.isfinite(a['wheel_torque.velocity'][:, 0])]
    least = 10 if counted else 100      # 10 Hz samples: a tenth as many
    assert (speeds == 0.0).sum() > least and np.unique(speeds).size > 5 * least
    for key in TRUTH_COLUMNS:
        np.testing.assert_array_equal(
            whole[0].truth[key], np.concatenate([s.truth[key] for s in sliced]), err_msg=key)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_bag_written_slice_by_slice_is_the_bag_of_the_slices_joined(tmp_path, storage):
    pieces = [s.sensors for s in slices('instrumented', 10.0, white_noise=True)]
    with BagWriter(tmp_path / 'sliced', storage) as bag:
        for piece in pieces:
            bag.write(piece)
    count = write_bag(tmp_path / 'joined', concatenate_sensors(pieces), storage)
    assert bag.count == count == sum(p.message_count() for p in pieces)
    assert messages(tmp_path / 'sliced') == messages(tmp_path / 'joined')


def test_the_noise_of_a_sliced_run_is_the_same_for_one_seed_only():
    def imu_accel(seed: int) -> np.ndarray:
        parts = scenario('instrumented', seed, STANDARD).slices(10.0)
        return np.concatenate([s.sensors.imu.accel for s in parts])
    once = np.concatenate([s.sensors.imu.accel for s in slices('instrumented', 10.0, True)])
    np.testing.assert_array_equal(imu_accel(5), once)
    assert not np.array_equal(imu_accel(6), once)


def test_a_slice_that_does_not_follow_the_previous_one_is_refused(tmp_path):
    first, second = [s.sensors for s in slices('production', 10.0)][:2]
    with BagWriter(tmp_path / 'bag') as bag:
        bag.write(second)
        with pytest.raises(BagError, match='not after the previous slice'):
            bag.write(first)


def test_a_truth_csv_with_a_text_column_keeps_it_as_strings(tmp_path):
    path = tmp_path / 'truth.csv'
    path.write_text('time_s,phase,pitch_deg\n0,cruise,0.5\n0.004,cruise,\n0.008,brake,-1.25\n')
    columns = read_truth_csv(path)
    assert columns['phase'].tolist() == ['cruise', 'cruise', 'brake']
    np.testing.assert_array_equal(columns['time_s'], [0.0, 0.004, 0.008])
    np.testing.assert_array_equal(columns['pitch_deg'], [0.5, np.nan, -1.25])
    plot_run(columns, None, tmp_path / 'truth.png')   # the numbers plot, the text is left out
    assert (tmp_path / 'truth.png').stat().st_size > 0


def test_a_truth_csv_row_of_the_wrong_width_is_one_line(tmp_path):
    path = tmp_path / 'truth.csv'
    path.write_text('time_s,pitch_deg\n0,0.5\n0.004\n')
    with pytest.raises(BagError, match=r'truth.csv: line 3 has 1 cells, the header 2'):
        read_truth_csv(path)


def test_a_run_diverging_after_its_first_slice_leaves_no_output(tmp_path, capsys):
    path = tmp_path / 'late_runaway.yaml'
    path.write_text('initial_speed_m_s: 2.0\nduration_s: 63.0\nstop_speed_m_s: 0.0\n'
                    'profile:\n  time_s: [0.0, 61.0, 61.3, 63.0]\n'
                    '  drive_nm: [0, 0, 200000, 200000]\n')
    out = tmp_path / 'out'
    assert main(['simulate', '--manoeuvre', str(path), '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'diverged at t = 61.' in err, err
    assert not (out / 'bag').exists() and not (out / 'truth.csv').exists()
