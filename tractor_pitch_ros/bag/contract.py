"""
The input topic contract in one place: names, types, field meanings and decoding.

Shared by the simulator (which writes these topics), ``analyze`` (which reads them from a bag
with rosbags) and the estimator node (which receives them over DDS). Decoding works on any
object with the message's attribute names, so rosbags' dataclasses and rclpy's messages go
through the same code and give bit-identical samples.

===============  ==============================  =============================================
topic            type                            fields used
===============  ==============================  =============================================
wheel_torque     sensor_msgs/msg/JointState      effort: axle torque on the wheel, N m, +
                                                 drives forward; velocity: spin, rad/s
brake_torque     sensor_msgs/msg/JointState      effort: service brake torque at the brake,
                                                 N m, >= 0
wheel_slip       sensor_msgs/msg/JointState      position: slip ratio (omega R_e - v)/|v|,
                                                 negative in braking (ISO 8855)
ground_speed     geometry_msgs/msg/TwistStamped  twist.linear.x: ground speed, m/s (radar)
imu              sensor_msgs/msg/Imu             linear_acceleration.x, angular_velocity.y,
                                                 orientation (optional measured pitch)
===============  ==============================  =============================================

``front_suspension_force`` (geometry_msgs/msg/WrenchStamped): ``wrench.force.z``, the force
of an active front suspension's actuator, N, positive lifts the body's front (measured, or
the command where that is all there is); absent on a passive tractor.

Entries are matched by joint name, never by position; ``nan`` means "not measured" and an
empty array means the field is not carried.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from operator import itemgetter
from typing import Any, Callable, Sequence

import numpy as np

from tractor_pitch_ros.core.errors import InputError
from tractor_pitch_ros.core.measurements import (
    BrakeTorqueSample, GroundSpeedSample, ImuSample, Sample, WheelSlipSample,
    WheelTorqueSample)
from tractor_pitch_ros.core.models.suspension_force import SuspensionForceSample

DEFAULT_JOINT_NAMES = ('front_left_wheel_joint', 'front_right_wheel_joint',
                       'rear_left_wheel_joint', 'rear_right_wheel_joint')
"""Joint names of the four wheels, in the core's WHEEL_ORDER (front left first)."""


@dataclass(frozen=True)
class TopicSpec:
    """
    One input role: default (relative, remappable) topic name, ROS type, meaning, decoding.

    ``decode`` turns a message (any object with the type's attribute names) into the
    core's ``sample_type``; with ``per_joint`` it takes the wheel joint names as its second
    argument, and it takes the keyword ``origin_ns``: the sample's ``stamp_s`` is seconds
    after that absolute stamp (:func:`decoder`). The estimator finds the role's measurement
    model by the sample type (:data:`tractor_pitch_ros.core.models.INPUT_MODELS`).
    """

    name: str
    msgtype: str
    meaning: str
    sample_type: type
    decode: Callable[..., Sample]
    per_joint: bool = False


def stamp_ns(msg: Any) -> int:
    """Integer nanoseconds of a message's ``header.stamp``."""
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _check_stamp(role: str, msg: Any) -> int:
    """Return the message's stamp in integer nanoseconds, refusing a zero or negative one."""
    ns = stamp_ns(msg)
    if ns <= 0:
        raise InputError(f'{role}: header.stamp is zero or negative ({ns} ns); the contract '
                         f'needs stamped messages', reason='bad_stamp')
    return ns


@functools.lru_cache(maxsize=256)
def _joint_lookup(names: tuple[str, ...], joint_names: tuple[str, ...]
                  ) -> tuple[bool, Callable[[Sequence[float]], tuple] | None]:
    """
    Whether ``names`` repeats a name, and a getter of the ``joint_names`` values.

    The getter maps a value sequence one-to-one with ``names`` to a tuple in ``joint_names``
    order, with nan for a joint absent from ``names``; it is None when none is present.
    Messages carry the same names one after the other, hence the cache.
    """
    index = {name: i for i, name in enumerate(names)}
    duplicate = len(index) != len(names)
    if not any(name in index for name in joint_names):
        return duplicate, None
    if all(name in index for name in joint_names):
        getter = itemgetter(*(index[n] for n in joint_names))
        if len(joint_names) == 1:
            return duplicate, lambda values: (getter(values),)
        return duplicate, getter
    where = [index.get(n) for n in joint_names]
    return duplicate, lambda values: tuple(math.nan if i is None else values[i] for i in where)


def _joint_field(role: str, msg: Any, field: str, joint_names: Sequence[str],
                 *, required: bool) -> np.ndarray:
    """Values of ``field`` for ``joint_names`` (nan where a joint is absent or not carried)."""
    # Plain Python on the few values (numpy's per-call overhead dominates at this size).
    names = tuple(msg.name)
    values = getattr(msg, field)
    size = len(values)
    if size == 0:
        if required:
            raise InputError(f'{role}: JointState.{field} is empty; it must carry one value '
                             f'per name', reason='empty_field')
        return np.array([math.nan] * len(joint_names))  # half the time of np.full here
    if size != len(names):
        raise InputError(f'{role}: JointState.{field} has {size} entries for '
                         f'{len(names)} names', reason='length_mismatch')
    duplicate, getter = _joint_lookup(names, tuple(joint_names))
    if duplicate:
        raise InputError(f'{role}: duplicate joint names {list(names)}',
                         reason='duplicate_names')
    if any(map(math.isinf, values)):
        raise InputError(f'{role}: JointState.{field} contains an infinite value',
                         reason='infinite_value')
    if getter is None:
        raise InputError(f'{role}: none of the configured joints {list(joint_names)} is in '
                         f'the message names {list(names)}', reason='unknown_joint_names')
    return np.array(getter(values), dtype=float)


def wheel_torque_sample(msg: Any, joint_names: Sequence[str] = DEFAULT_JOINT_NAMES,
                        role: str = 'wheel_torque', origin_ns: int = 0) -> WheelTorqueSample:
    """Decode a ``wheel_torque`` JointState (effort and/or velocity may be empty)."""
    ns = _check_stamp(role, msg) - origin_ns
    stamp = ns * 1e-9
    effort = _joint_field(role, msg, 'effort', joint_names, required=False)
    velocity = _joint_field(role, msg, 'velocity', joint_names, required=False)
    # On Python floats (tolist): iterating a small array costs more than the whole check.
    if all(map(math.isnan, effort.tolist())) and all(map(math.isnan, velocity.tolist())):
        raise InputError(f'{role}: neither effort nor velocity carries a value',
                         reason='no_value')
    return WheelTorqueSample(stamp, effort, velocity, ns)


def brake_torque_sample(msg: Any, joint_names: Sequence[str] = DEFAULT_JOINT_NAMES,
                        role: str = 'brake_torque', origin_ns: int = 0) -> BrakeTorqueSample:
    """Decode a ``brake_torque`` JointState; a negative brake torque is rejected."""
    ns = _check_stamp(role, msg) - origin_ns
    stamp = ns * 1e-9
    torque = _joint_field(role, msg, 'effort', joint_names, required=True)
    if any(map((0.0).__gt__, torque.tolist())):  # any torque < 0 (nan is not)
        raise InputError(f'{role}: brake torque must be >= 0 N m, got {torque.tolist()}',
                         reason='negative_brake_torque')
    return BrakeTorqueSample(stamp, torque, ns)


def wheel_slip_sample(msg: Any, joint_names: Sequence[str] = DEFAULT_JOINT_NAMES,
                      role: str = 'wheel_slip', origin_ns: int = 0) -> WheelSlipSample:
    """Decode a ``wheel_slip`` JointState (slip ratio in ``position``)."""
    ns = _check_stamp(role, msg) - origin_ns
    stamp = ns * 1e-9
    return WheelSlipSample(stamp, _joint_field(role, msg, 'position', joint_names,
                                               required=True), ns)


def ground_speed_sample(msg: Any, role: str = 'ground_speed', origin_ns: int = 0
                        ) -> GroundSpeedSample:
    """Decode a ``ground_speed`` TwistStamped."""
    ns = _check_stamp(role, msg) - origin_ns
    stamp = ns * 1e-9
    speed = float(msg.twist.linear.x)
    if math.isinf(speed):
        raise InputError(f'{role}: twist.linear.x is infinite', reason='infinite_value')
    return GroundSpeedSample(stamp, speed, ns)


def suspension_force_sample(msg: Any, role: str = 'front_suspension_force',
                            origin_ns: int = 0) -> SuspensionForceSample:
    """Decode a ``front_suspension_force`` WrenchStamped (``wrench.force.z``, N)."""
    ns = _check_stamp(role, msg) - origin_ns
    force = float(msg.wrench.force.z)
    if math.isinf(force):
        raise InputError(f'{role}: wrench.force.z is infinite', reason='infinite_value')
    return SuspensionForceSample(ns * 1e-9, force, ns)


def pitch_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Pitch about +y (REP-103, nose down positive) of a unit quaternion, rad."""
    sinp = 2.0 * (w * y - z * x)
    return math.asin(max(-1.0, min(1.0, sinp)))


def imu_sample(msg: Any, role: str = 'imu', origin_ns: int = 0) -> ImuSample:
    """
    Decode an ``imu`` message; orientation counts only when its covariance says it exists.

    REP-145 marks a missing orientation with ``orientation_covariance[0] = -1``; a driver
    that leaves the message's defaults instead (the identity quaternion with an all-zero
    covariance) is taken as having none too, and so is a quaternion that is not a unit one.
    """
    ns = _check_stamp(role, msg) - origin_ns
    stamp = ns * 1e-9
    accel = float(msg.linear_acceleration.x)
    gyro = float(msg.angular_velocity.y)
    if math.isinf(accel) or math.isinf(gyro):
        raise InputError(f'{role}: linear_acceleration.x or angular_velocity.y is infinite',
                         reason='infinite_value')
    q = msg.orientation
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    cov = msg.orientation_covariance
    defaults = (q.w == 1.0 and q.x == q.y == q.z == 0.0 and not any(cov))
    has_orientation = cov[0] != -1.0 and abs(norm - 1.0) < 1e-3 and not defaults
    pitch = pitch_from_quaternion(q.x, q.y, q.z, q.w) if has_orientation else math.nan
    return ImuSample(stamp, accel, gyro, pitch, ns)


INPUT_TOPICS: dict[str, TopicSpec] = {
    'wheel_torque': TopicSpec('wheel_torque', 'sensor_msgs/msg/JointState',
                              'hub torque per wheel (effort, N m) and wheel spin (velocity)',
                              WheelTorqueSample, wheel_torque_sample, per_joint=True),
    'brake_torque': TopicSpec('brake_torque', 'sensor_msgs/msg/JointState',
                              'service brake torque per wheel at the brake (effort, N m)',
                              BrakeTorqueSample, brake_torque_sample, per_joint=True),
    'wheel_slip': TopicSpec('wheel_slip', 'sensor_msgs/msg/JointState',
                            'longitudinal slip ratio per wheel (position)',
                            WheelSlipSample, wheel_slip_sample, per_joint=True),
    'ground_speed': TopicSpec('ground_speed', 'geometry_msgs/msg/TwistStamped',
                              'radar ground speed (twist.linear.x, m/s)',
                              GroundSpeedSample, ground_speed_sample),
    'front_suspension_force': TopicSpec(
        'front_suspension_force', 'geometry_msgs/msg/WrenchStamped',
        "active front suspension's actuator force (wrench.force.z, N, + lifts the front)",
        SuspensionForceSample, suspension_force_sample),
    'imu': TopicSpec('imu', 'sensor_msgs/msg/Imu',
                     'longitudinal specific force, pitch rate, optional orientation',
                     ImuSample, imu_sample),
}
"""
The registry of input roles, keyed by role (the default topic name is the role).

The simulator's bag writer, ``analyze``, the replay tools and the estimator node all take
the roles, types and decoders from here.
"""


def decoder(role: str, joint_names: Sequence[str] = DEFAULT_JOINT_NAMES, origin_ns: int = 0
            ) -> Callable[[Any], Sample]:
    """
    Return the decoding function of an input role, with the joint names bound.

    The samples' ``stamp_s`` are seconds after ``origin_ns`` (an absolute stamp, e.g. the
    recording's first message): float seconds of a Unix-time stamp would keep only about
    0.2 us, and the difference of the integer stamps is exact.
    """
    spec = INPUT_TOPICS.get(role)
    if spec is None:
        raise InputError(f'unknown input role {role!r}: expected one of '
                         f'{", ".join(INPUT_TOPICS)}')
    decode = spec.decode
    if spec.per_joint:
        return lambda msg: decode(msg, joint_names, origin_ns=origin_ns)
    return functools.partial(decode, origin_ns=origin_ns) if origin_ns else decode
