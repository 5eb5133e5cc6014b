"""
Measurement samples as the core sees them: float seconds, SI units, no ROS types.

Each also carries its stamp as integer nanoseconds on the same time base as ``stamp_s``
(``stamp_ns``: the message's ``header.stamp`` less the decoder's origin, so that
``stamp_s == stamp_ns * 1e-9``; -1 when made without one), which the estimator's duplicate,
order and staleness checks compare: float seconds resolve only about 240 ns at Unix-epoch
times.

One sample type per input topic of the contract (README, "Input topics"). Per-wheel arrays
are in :data:`WHEEL_ORDER`; ``nan`` means "not measured" for that wheel. Torques keep the
ROS sign convention (positive drives the wheel forward); the estimator converts to the
paper's braking-positive forces once, at its input.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

import numpy as np

WHEEL_ORDER = ('front_left', 'front_right', 'rear_left', 'rear_right')
"""Order of the per-wheel arrays (the topics carry names, this is the core's fixed order)."""


@dataclass(frozen=True)
class WheelTorqueSample:
    """``wheel_torque``: hub torque on each wheel (N m, + drives forward) and spin (rad/s)."""

    stamp_s: float
    effort_nm: np.ndarray
    velocity_rad_s: np.ndarray
    stamp_ns: int = -1


@dataclass(frozen=True)
class BrakeTorqueSample:
    """``brake_torque``: torque of each service brake at the brake, N m, >= 0."""

    stamp_s: float
    torque_nm: np.ndarray
    stamp_ns: int = -1


@dataclass(frozen=True)
class WheelSlipSample:
    """``wheel_slip``: longitudinal slip ratio kappa = (omega R_e - v)/|v| (< 0 braking)."""

    stamp_s: float
    slip: np.ndarray
    stamp_ns: int = -1


@dataclass(frozen=True)
class GroundSpeedSample:
    """``ground_speed``: true ground speed along body x, m/s (radar)."""

    stamp_s: float
    speed_m_s: float
    stamp_ns: int = -1


@dataclass(frozen=True)
class ImuSample:
    """
    ``imu``: specific force along x (m/s^2), pitch rate about y (rad/s), pitch (rad or nan).

    ``pitch_rad`` follows REP-103 about +y, which is nose down positive, the paper's phi.
    """

    stamp_s: float
    accel_x_m_s2: float
    gyro_y_rad_s: float
    pitch_rad: float
    stamp_ns: int = -1


Sample = Union[WheelTorqueSample, BrakeTorqueSample, WheelSlipSample, GroundSpeedSample,
               ImuSample]
"""Any measurement sample."""
