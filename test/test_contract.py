"""The input contract decodes rosbags and rclpy messages identically and names bad input."""

import math

import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores

from tractor_pitch_ros.bag.contract import (
    brake_torque_sample, DEFAULT_JOINT_NAMES, imu_sample, wheel_slip_sample,
    wheel_torque_sample)
from tractor_pitch_ros.core.errors import InputError

STORE = get_typestore(Stores.ROS2_JAZZY)
NAMES = list(DEFAULT_JOINT_NAMES)


def rosbags_joint_state(names, position=(), velocity=(), effort=(), sec=12, nanosec=5):
    header = STORE.types['std_msgs/msg/Header'](
        stamp=STORE.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
        frame_id='')
    return STORE.types['sensor_msgs/msg/JointState'](
        header=header, name=list(names), position=np.array(position, dtype=float),
        velocity=np.array(velocity, dtype=float), effort=np.array(effort, dtype=float))


def rclpy_joint_state(names, position=(), velocity=(), effort=(), sec=12, nanosec=5):
    from sensor_msgs.msg import JointState
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity),
                     effort=list(effort))
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return msg


@pytest.mark.parametrize('make', [rosbags_joint_state, rclpy_joint_state])
def test_entries_are_matched_by_name_not_position(make):
    shuffled = [NAMES[3], NAMES[0], NAMES[2], NAMES[1]]
    sample = wheel_torque_sample(make(shuffled, effort=[4.0, 1.0, 3.0, 2.0],
                                      velocity=[40.0, 10.0, 30.0, 20.0]))
    np.testing.assert_array_equal(sample.effort_nm, [1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(sample.velocity_rad_s, [10.0, 20.0, 30.0, 40.0])
    assert sample.stamp_s == pytest.approx(12.000000005)


def test_rosbags_and_rclpy_messages_give_identical_samples():
    args = (NAMES, [-0.01, -0.02, -0.03, -0.04])
    a = wheel_slip_sample(rosbags_joint_state(*args))
    b = wheel_slip_sample(rclpy_joint_state(*args))
    assert a.stamp_s == b.stamp_s
    np.testing.assert_array_equal(a.slip, b.slip)


def test_an_empty_field_is_not_carried_and_a_missing_wheel_is_not_measured():
    sample = wheel_torque_sample(rosbags_joint_state(NAMES[:3], velocity=[1.0, 2.0, 3.0]))
    assert np.isnan(sample.effort_nm).all()
    assert np.isnan(sample.velocity_rad_s[3])


@pytest.mark.parametrize('msg, decode, message, reason', [
    (rosbags_joint_state(NAMES, effort=[1.0, 2.0, 3.0]), brake_torque_sample,
     'brake_torque: JointState.effort has 3 entries for 4 names', 'length_mismatch'),
    (rosbags_joint_state(['a', 'b'], effort=[1.0, 2.0]), brake_torque_sample,
     'brake_torque: none of the configured joints', 'unknown_joint_names'),
    (rosbags_joint_state([NAMES[0], NAMES[0]], effort=[1.0, 2.0]), brake_torque_sample,
     'duplicate joint names', 'duplicate_names'),
    (rosbags_joint_state(NAMES, effort=[1.0, -2.0, 3.0, 4.0]), brake_torque_sample,
     'brake torque must be >= 0', 'negative_brake_torque'),
    (rosbags_joint_state(NAMES, position=[0.0, math.inf, 0.0, 0.0]), wheel_slip_sample,
     'wheel_slip: JointState.position contains an infinite value', 'infinite_value'),
    (rosbags_joint_state(NAMES, position=[0.0] * 4, sec=0, nanosec=0), wheel_slip_sample,
     'wheel_slip: header.stamp is zero', 'bad_stamp'),
    (rosbags_joint_state(NAMES), wheel_torque_sample,
     'wheel_torque: neither effort nor velocity carries a value', 'no_value'),
])
def test_bad_messages_raise_an_error_naming_the_input_and_the_reason(msg, decode, message,
                                                                     reason):
    with pytest.raises(InputError, match=message) as caught:
        decode(msg)
    assert caught.value.reason == reason


def imu(pitch_rad=None):
    from sensor_msgs.msg import Imu
    msg = Imu()
    msg.header.stamp.sec = 3
    msg.linear_acceleration.x = -4.9
    msg.angular_velocity.y = 0.01
    if pitch_rad is None:
        msg.orientation_covariance[0] = -1.0
    else:
        msg.orientation.y, msg.orientation.w = math.sin(pitch_rad / 2), math.cos(pitch_rad / 2)
    return msg


def test_imu_pitch_is_read_only_when_orientation_is_provided():
    assert math.isnan(imu_sample(imu()).pitch_rad)
    np.testing.assert_allclose(imu_sample(imu(0.01)).pitch_rad, 0.01)
    assert imu_sample(imu()).accel_x_m_s2 == -4.9


def test_a_driver_that_leaves_the_orientation_at_its_defaults_gives_none():
    # Identity quaternion, all-zero covariance: what Imu() holds when a driver fills nothing.
    from sensor_msgs.msg import Imu
    untouched = Imu()
    untouched.header.stamp.sec = 3
    assert math.isnan(imu_sample(untouched).pitch_rad)
    level = imu(0.0)                       # a level AHRS reading with its covariance given
    level.orientation_covariance[0] = level.orientation_covariance[4] = 1e-6
    assert imu_sample(level).pitch_rad == 0.0


def test_every_role_of_the_contract_has_a_model_for_its_sample_type_in_the_same_order():
    from tractor_pitch_ros.bag.contract import INPUT_TOPICS
    from tractor_pitch_ros.core.models import INPUT_MODELS
    assert [(role, spec.sample_type) for role, spec in INPUT_TOPICS.items()] == [
        (model.role, model.sample_type) for model in INPUT_MODELS]
