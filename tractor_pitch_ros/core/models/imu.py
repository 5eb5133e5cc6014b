"""
The IMU: the accelerometer (a measurement) and the gyro (the input of the strapdown pitch).

The gyro's pitch rate drives the body pitch th in the prediction, th' = gyro - b_g (the
trapezoid of the rates at the ends of the tick interval); the accelerometer's specific force
is a row of the update, and so is the IMU's orientation pitch where the message has one
(``orientation_covariance[0] != -1``, REP-145): theta_m = th + b_o, b_o the orientation's
constant bias (mounting and alignment), its noise correlated over ``orientation_error_time_s``
(each sample counts for its interval, so the information per second is the same at every
IMU rate). Through the accelerometer's gravity term
(-g sin th) the absolute pitch separates the accelerometer bias from the body pitch.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

from tractor_pitch_ros.core.ekf import Rows
from tractor_pitch_ros.core.measurements import ImuSample
from tractor_pitch_ros.core.models.base import InputModel, Prior, SampleInterval, SensorFacts
from tractor_pitch_ros.core.settings import EstimatorSettings
from tractor_pitch_ros.core.params import GRAVITY_M_S2
from tractor_pitch_ros.core.state import KN, MRAD, X
from tractor_pitch_ros.core.vehicle import VehicleModel

ACCEL_IDX = (X.F, X.th, X.ba, X.Fd)
ORIENTATION_IDX = (X.th, X.bo)
RATE_HZ = 500.0
"""Standard-profile IMU rate (the orientation's correlated noise, see SampleInterval)."""
MAX_ORIENTATION_PITCH_RAD = 0.5
"""An orientation pitch beyond this (29 deg) is not a tractor's body pitch: not used."""
_F, _FD, _TH, _BA, _BO = X.F, X.Fd, X.th, X.ba, X.bo


def accel_model(model: VehicleModel, x: Sequence[float], age_s: float = 0.0,
                rate_mrad_s: float = 0.0) -> tuple[float, tuple[int, ...], list[float]]:
    """
    Accelerometer x: f_x = x'' cos(theta) - g sin(theta) + b_a, theta the body pitch.

    Returns (h(x), indices, Jacobian entries) for a sample ``age_s`` older than the state
    (F and theta moved back along F' and the gyro rate). Nose down positive tilts the x
    axis downwards, so gravity adds -g sin theta to the specific force; the heave
    acceleration is neglected (it is small against g). x'' = -F/m (Eqs. 16, 24).
    """
    theta = (x[_TH] - rate_mrad_s * age_s) * MRAD
    force = x[_F] - x[_FD] * age_s
    accel = -force * KN / model.mass_kg
    c, s = math.cos(theta), math.sin(theta)
    value = accel * c - GRAVITY_M_S2 * s + x[_BA]
    d_force = -KN / model.mass_kg * c
    jac = [d_force, (-accel * s - GRAVITY_M_S2 * c) * MRAD, 1.0, -age_s * d_force]
    return value, ACCEL_IDX, jac


def orientation_model(x: Sequence[float], age_s: float = 0.0, rate_mrad_s: float = 0.0
                      ) -> tuple[float, tuple[int, ...], list[float]]:
    """
    Orientation pitch, mrad: theta_m = th + b_o, th moved back along the gyro rate by the age.

    Returns (h(x), indices, Jacobian entries); nose down positive (REP-103 about +y).
    """
    return x[_TH] - rate_mrad_s * age_s + x[_BO], ORIENTATION_IDX, [1.0, 1.0]


def strapdown_rate(gyro_rad_s: float, previous_mrad_s: float) -> tuple[float, float]:
    """
    Rate that drives th over the tick interval, mrad/s, and the sample's rate for the next.

    The trapezoid of the interval's end rates (the previous one nan: this one alone); the
    strapdown pitch is th' = omega_y - b_g, b_g a state.
    """
    gyro = gyro_rad_s / MRAD
    prev = gyro if previous_mrad_s != previous_mrad_s else previous_mrad_s
    return 0.5 * (prev + gyro), gyro


class ImuModel(InputModel):
    """``imu``: accelerometer rows at the covariance updates; the gyro rate at every tick."""

    role = 'imu'
    sample_type = ImuSample
    stale_setting = 'stale_imu_s'

    def __init__(self, vehicle: VehicleModel, settings: EstimatorSettings) -> None:
        """Bind the constants; the orientation noise's correlation by the samples' intervals."""
        super().__init__(vehicle, settings)
        self._orientation_interval = SampleInterval(settings.orientation_error_time_s, RATE_HZ)

    def check(self, sample: ImuSample) -> Optional[str]:
        """Refuse a sample whose acceleration or rate is not finite or out of range."""
        s = self.settings
        acc, gyro = sample.accel_x_m_s2, sample.gyro_y_rad_s
        if not (math.isfinite(acc) and math.isfinite(gyro)):
            return 'not_finite'
        if abs(acc) > s.max_accel_m_s2 or abs(gyro) > s.max_rate_rad_s:
            return 'out_of_range'
        return None

    def assimilate(self, sample: ImuSample, age_s: float, prior: Prior, facts: SensorFacts,
                   rows: Rows) -> Optional[str]:
        """Accelerometer row (the sample passed :meth:`check` when it ticked), orientation row."""
        s = self.settings
        value, idx, jac = accel_model(self.vehicle, prior.x, age_s, prior.gyro_rate_mrad_s)
        prior.accel_rows.append(rows.add(idx, jac, sample.accel_x_m_s2 - value,
                                         s.accel_noise_m_s2 ** 2, self.role))
        pitch = sample.pitch_rad
        facts.orientation_recent = abs(pitch) <= MAX_ORIENTATION_PITCH_RAD  # nan: false
        if facts.orientation_recent:
            value, idx, jac = orientation_model(prior.x, age_s, prior.gyro_rate_mrad_s)
            rows.add(idx, jac, pitch / MRAD - value, (s.orientation_noise_rad / MRAD) ** 2
                     * self._orientation_interval.factor(sample.stamp_s), self.role)
        return None
