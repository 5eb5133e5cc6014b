"""
Fault injection against a real ``pitch_estimator`` process over loopback DDS (issue #15).

One run of the node: the injector publishes a simulated braking bag at its recorded rates,
looped, with the fast scripted faults one after another; each test checks one fault (the
node alive, its output back after the fault, ``/diagnostics`` naming the fault at its level,
the front share back in its band where no other fault overlaps). The long cases and the
timed figures (the output's longest gap against the stated time, the callback durations)
are ``bench/faults.py``'s: no timed assertions in tests.
"""

import struct

import pytest

from tractor_pitch_ros.bag.reader import stream_decoder
from tractor_pitch_ros.demo import simulate
from tractor_pitch_ros.nodes import fault_injection

pytestmark = pytest.mark.ros

FAULTS = fault_injection.standard_faults()


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp('faults')
    bag = simulate(out / 'sim')
    return fault_injection.run_faults(bag, out, fault_injection.standard_faults())


@pytest.mark.parametrize('index', range(len(FAULTS)), ids=[f.name for f in FAULTS])
def test_each_fault_is_survived_named_and_recovered(run, index):
    outcome = run.outcomes[index]  # the time limits are bench/faults.py's figures
    assert outcome.survived, fault_injection.table([outcome])


def test_the_node_logs_no_traceback_and_exits_cleanly(run):
    assert 'Traceback' not in run.log
    assert run.exit_status == 0


def test_every_invalid_parameter_change_is_refused_with_its_reason(run):
    assert len(run.replies) == 3
    assert 'mass_kg' in run.replies[0] and 'nan' in run.replies[1]
    assert 'did you mean mass_kg' in run.replies[2]


def test_bad_parameter_files_warn_or_stop_with_one_line(tmp_path):
    for case, expected, observed, ok in fault_injection.bad_parameter_files(tmp_path):
        assert ok, f'{case}: expected {expected}, observed {observed}'


def _joint_state(names_count: int) -> bytes:
    frame = b'base\x00'
    raw = b'\x00\x01\x00\x00' + struct.pack('<iII', 1, 2, len(frame)) + frame
    raw += b'\x00' * ((4 - len(raw)) & 3)
    return raw + struct.pack('<I', names_count) + b'\x00' * 16


@pytest.mark.parametrize('count', [1 << 24, 1000])
def test_the_views_reject_a_sequence_longer_than_the_bytes_without_the_fallback(count):
    problems = []

    def fallback(raw):
        raise AssertionError('the deserialiser was called')

    decode = stream_decoder('sensor_msgs/msg/JointState', fallback,
                            lambda raw, problem: problems.append(problem))
    decode(_joint_state(count))
    assert problems and 'exceeds' in problems[0]
