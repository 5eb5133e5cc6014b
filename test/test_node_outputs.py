"""The estimator node's numeric output, serialised by hand, against rclpy's own serialiser."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from tractor_pitch_ros.nodes import outputs


def _estimate(seed: int, regime: str, alpha_defined: bool) -> SimpleNamespace:
    """Build an object with every attribute the output reads (NaN and inf among the values)."""
    rng = np.random.default_rng(seed)
    values = rng.normal(0.0, 1e3, len(outputs._ATTRIBUTES))
    values[rng.integers(0, values.size, 3)] = math.nan
    values[rng.integers(0, values.size)] = -math.inf
    return SimpleNamespace(**dict(zip(outputs._ATTRIBUTES, values.tolist())),
                           alpha_defined=alpha_defined, regime=regime)


def _reference(estimate, stamp: Time, frame_id: str) -> JointState:
    msg = JointState()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.name = list(outputs.OUTPUT_NAMES)
    msg.position = outputs.estimate_values(estimate)
    return msg


# Every frame id length modulo 8 moves the alignment of what follows it.
@pytest.mark.parametrize('frame_id', ['', 'a', 'ab', 'abc', 'abcd', 'abcde', 'abcdef',
                                      'base_link', 'chassis_frame_0', 'fahrzeug_ä'])
@pytest.mark.parametrize('regime, alpha_defined', [('braking', True), ('traction', False),
                                                   ('coasting', False)])
def test_the_serialised_output_deserialises_to_the_joint_state_rclpy_would_send(
        frame_id, regime, alpha_defined):
    estimate = _estimate(len(frame_id), regime, alpha_defined)
    stamp = Time(sec=1_765_000_000 + len(frame_id), nanosec=999_999_999 - len(frame_id))
    raw = outputs.NumericOutput(frame_id)(estimate, stamp)
    got = deserialize_message(raw, JointState)
    want = _reference(estimate, stamp, frame_id)
    assert got.header == want.header
    assert list(got.name) == list(outputs.OUTPUT_NAMES)
    np.testing.assert_array_equal(np.array(got.position), np.array(want.position))
    assert len(got.velocity) == len(got.effort) == 0
    # rclpy's serialiser fills the padding with whatever its buffer held; all else is equal.
    ref = serialize_message(want)
    differ = [i for i in range(len(raw)) if raw[i] != ref[i]]
    assert all(raw[i] == 0 for i in differ)


def test_values_by_name_reads_the_serialised_output_back():
    estimate = _estimate(1, 'braking', True)
    raw = outputs.NumericOutput('base_link')(estimate, Time(sec=1, nanosec=2))
    values = outputs.values_by_name(deserialize_message(raw, JointState))
    assert values['regime'] == 1.0 and values['alpha_defined'] == 1.0
    for name, attribute in outputs.VALUE_FIELDS:
        # SI on the wire: what the estimate (and the CSV) holds in degrees goes in radians.
        scale = math.pi / 180.0 if attribute.endswith('_deg') else 1.0
        assert name.endswith('_rad') == attribute.endswith('_deg')
        np.testing.assert_allclose(values[name], getattr(estimate, attribute) * scale,
                                   rtol=1e-15)
        np.testing.assert_allclose(values[f'{name}_std'],
                                   getattr(estimate, f'{attribute}_std') * scale, rtol=1e-15)


def test_the_numeric_output_names_no_degrees():
    assert not [n for n in outputs.OUTPUT_NAMES if 'deg' in n]
    assert {'gamma_rad', 'pitch_rad', 'pitch_pred_rad', 'feedforward_front_force_n',
            'feedforward_tyre_force_n', 'pitch_moment_nm'} <= set(outputs.OUTPUT_NAMES)


@pytest.mark.parametrize('frame_id', ['', 'a', 'abc', 'abcd', 'front_axle', 'vorderachse_ä'])
def test_the_serialised_feedforward_is_the_wrench_stamped_rclpy_would_send(frame_id):
    estimate = SimpleNamespace(feedforward_front_force_n=1234.5, feedforward_tyre_force_n=321.25,
                               pitch_moment_nm=2567.75)
    estimate.level_front_force_n = 1234.5 + 321.25
    stamp = Time(sec=1_765_000_000, nanosec=123_456_789)
    raw = outputs.FeedforwardOutput(frame_id)(estimate, stamp)
    got = deserialize_message(raw, WrenchStamped)
    want = WrenchStamped()
    want.header.stamp = stamp
    want.header.frame_id = frame_id
    want.wrench.force.z = 1555.75     # Q / l plus the tyres' part: holds the body level
    want.wrench.torque.y = 2567.75    # Q about the rear axle
    assert got == want
    ref = serialize_message(want)
    assert len(raw) == len(ref)
    assert all(raw[i] == 0 for i in range(len(raw)) if raw[i] != ref[i])
