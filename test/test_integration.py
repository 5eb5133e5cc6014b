"""
End to end with real processes over loopback DDS: bag_replay -> pitch_estimator -> us.

On a simulated braking bag, every input message is consumed by the node and the estimates it
publishes equal ``tractor-pitch analyze`` on the same bag within float tolerance.
"""

import csv
import subprocess
import sys
import time

import numpy as np
import pytest

from tractor_pitch_ros.bag.contract import INPUT_TOPICS
from tractor_pitch_ros.bag.reader import open_bag
from tractor_pitch_ros.nodes import processes
from tractor_pitch_ros.nodes.outputs import values_by_name, wire_name

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _cli(*args: str) -> None:
    subprocess.run([sys.executable, '-m', 'tractor_pitch_ros.cli', *args], check=True,
                   stdout=subprocess.DEVNULL, timeout=300)


def _topic_counts(bag) -> dict[str, int]:
    with open_bag(bag) as reader:
        counts = {name: topic.count for name, topic in reader.topics.items()}
    return {role: counts.get('/' + spec.name, counts.get(spec.name, 0))
            for role, spec in INPUT_TOPICS.items()}


def _diagnostic_values(array) -> dict[str, dict[str, str]]:
    return {status.name: {kv.key: kv.value for kv in status.values} for status in array.status}


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    """Simulate, analyze, then replay through the node; everything the tests compare."""
    tmp = tmp_path_factory.mktemp('integration')
    _cli('simulate', '--out', str(tmp / 'sim'), '--seed', '7')
    bag = tmp / 'sim' / 'bag'
    _cli('analyze', str(bag), '--out', str(tmp / 'analyze.csv'))
    with open(tmp / 'analyze.csv', newline='') as handle:
        rows = list(csv.DictReader(handle))

    env = processes.ros_env()
    recorder = processes.Recorder()
    estimator = processes.start_estimator(
        env, parameters=['diagnostics_period_s:=0.25', 'input_reliability:=reliable',
                         'qos_depth:=5000'],
        log=tmp / 'estimator.log')
    try:
        assert recorder.wait_for_estimator(), (tmp / 'estimator.log').read_text()
        # The recorder sees the node's writers before they see its readers; once a
        # /diagnostics message arrived, the node's writers have matched this process (on a
        # loaded machine that may take longer than the replay's delay).
        deadline = time.monotonic() + 30.0
        while recorder.last_diagnostics() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        replay = processes.start_replay(
            # Half speed and a linger: on a loaded machine the node may lag, and a reliable
            # writer that goes away takes its unacknowledged messages with it.
            env, bag, ['--wait-for-subscribers', '30', '--delay', '0.5', '--rate', '0.5',
                       '--linger', '3'],
            log=tmp / 'replay.log',
            reliable_overrides=processes.reliable_inputs_overrides(tmp / 'qos.yaml'))
        assert replay.wait(timeout=120) == 0, (tmp / 'replay.log').read_text()
        recorder.wait_idle(1.0)
        time.sleep(0.6)  # one more diagnostics period after the last message
        diagnostics = _diagnostic_values(recorder.last_diagnostics())
        estimates = [msg for _, msg in recorder.estimates]
    finally:
        assert processes.stop(estimator) == 0, (tmp / 'estimator.log').read_text()
        recorder.close()
    return {'bag': bag, 'rows': rows, 'estimates': estimates, 'diagnostics': diagnostics}


def test_every_input_message_of_the_bag_is_consumed(run):
    counts = _topic_counts(run['bag'])
    assert counts['imu'] > 1000
    for role, count in counts.items():
        status = run['diagnostics'][f'pitch_estimator: input {role}']
        assert int(status['received']) == count, role
        assert int(status['rejected']) == 0, role


def test_one_estimate_per_imu_message_at_the_same_stamps_as_analyze(run):
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in run['estimates']]
    expected = [int(r['stamp_ns']) * 1e-9 for r in run['rows']]
    assert len(stamps) == len(expected) == _topic_counts(run['bag'])['imu']
    np.testing.assert_allclose(stamps, expected, rtol=0.0, atol=1e-6)


def test_published_estimates_equal_analyze_on_the_same_bag(run):
    columns = [c for c in run['rows'][0] if c not in ('time_s', 'stamp_ns')]
    published = [values_by_name(m) for m in run['estimates']]
    # The CSV keeps degrees for people; the wire carries radians (*_rad).
    shared = [c for c in columns if wire_name(c) in published[0]]
    assert len(shared) >= 18, shared
    assert 'gamma_deg' in shared and 'pitch_pred_deg_std' in shared
    for column in shared:
        node = np.array([p[wire_name(column)] for p in published])
        offline = np.array([float(r[column]) if r[column] != '' else np.nan
                            for r in run['rows']])
        if '_deg' in column:
            offline = np.radians(offline)
        np.testing.assert_allclose(node, offline, rtol=1e-6, atol=1e-9, equal_nan=True,
                                   err_msg=column)
