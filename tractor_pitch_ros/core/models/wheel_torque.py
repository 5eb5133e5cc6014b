"""
``wheel_torque``: hub torque transducers (effort) and wheel spin (velocity), two models.

Hub torque of an axle: measured = -(1 + g_w) M, with M = R B - I w' the torque the axle
applies to the wheels (Eq. 20 with the wheels' spin inertia; the transducer's sign: + drives
forward) and g_w the transducer's gain error. Wheel spin of an axle:
omega = v (1 + kappa + e) / R_cfg with the slip model of
:mod:`~tractor_pitch_ros.core.models.wheel_slip` (its radar term excepted).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

from tractor_pitch_ros.core.ekf import Rows
from tractor_pitch_ros.core.measurements import WheelTorqueSample
from tractor_pitch_ros.core.models.base import (
    InputModel, Prior, SampleInterval, SensorFacts, any_above, any_inf, both_nan, four, mean2,
    sparse)
from tractor_pitch_ros.core.models.wheel_slip import slip_model, slip_model_variance
from tractor_pitch_ros.core.settings import EstimatorSettings
from tractor_pitch_ros.core.state import KN, X
from tractor_pitch_ros.core.vehicle import VehicleModel

WHEEL_FRONT_IDX = (X.v, X.F, X.Bf, X.cf, X.ef)
WHEEL_REAR_IDX = (X.v, X.F, X.Bf, X.cr, X.er)
HUB_TORQUE_RATE_HZ = 500.0
"""Standard-profile rate of the hub torque (its model error is correlated)."""
WHEEL_SPEED_RATE_HZ = 200.0
"""Standard-profile rate of the wheel speeds."""
_V, _SR = X.v, X.s


def wheel_speed_model(model: VehicleModel, x: Sequence[float], front: bool
                      ) -> tuple[float, tuple[int, ...], list[float]]:
    """Mean wheel spin of one axle, rad/s: omega = v (1 + kappa + e) / R_cfg."""
    radius = model.front_radius_m if front else model.rear_radius_m
    kappa, _, jac_k = slip_model(model, x, front)
    rel = 1.0 + kappa + x[_SR]           # the slip model's -s belongs to the radar only
    value = x[_V] * rel / radius
    scale = x[_V] / radius
    jac = [rel / radius, scale * jac_k[0], scale * jac_k[1], scale * jac_k[2],
           scale * jac_k[3]]
    return value, WHEEL_FRONT_IDX if front else WHEEL_REAR_IDX, jac


def hub_torque_model(x: Sequence[float], torque_row: tuple[tuple[int, ...], list[float]],
                     gain: int) -> tuple[float, tuple[int, ...], list[float]]:
    """
    Measured hub torque of one axle (kN m, + drives forward): h = -(1 + g_w) r . x.

    ``torque_row`` is the sparse row r of the axle's torque on its wheels
    (:meth:`~tractor_pitch_ros.core.vehicle.VehicleModel.front_wheel_torque_row`).
    """
    row_idx, row = torque_row
    torque = sum(r * x[i] for i, r in zip(row_idx, row))
    one_g = 1.0 + x[gain]
    return -one_g * torque, row_idx + (gain,), [-one_g * r for r in row] + [-torque]


class WheelTorqueModel(InputModel):
    """``wheel_torque``: a hub torque row and a wheel speed row per axle with a value."""

    role = 'wheel_torque'
    sample_type = WheelTorqueSample
    stale_setting = 'stale_wheel_s'

    def __init__(self, vehicle: VehicleModel, settings: EstimatorSettings) -> None:
        """Evaluate the axles' wheel torque rows once."""
        super().__init__(vehicle, settings)
        self._torque_rows = [(sparse(row), gain) for row, gain in (
            (vehicle.front_wheel_torque_row(), X.gwf),
            (vehicle.rear_wheel_torque_row(), X.gwr))]
        # The model errors' correlation by the samples' intervals (the standard rates first).
        self._hub_interval = SampleInterval(settings.model_error_time_s, HUB_TORQUE_RATE_HZ)
        self._speed_interval = SampleInterval(settings.model_error_time_s,
                                              WHEEL_SPEED_RATE_HZ)

    def speed_row_at_prior(self, prior: Prior, front: bool
                           ) -> tuple[float, tuple[int, ...], list[float], float]:
        """(h(x), indices, Jacobian, model error variance) of one axle, once per update."""
        key = ('wheel_speed', front)
        row = prior.cache.get(key)
        if row is None:
            m = self.vehicle
            radius = m.front_radius_m if front else m.rear_radius_m
            row = wheel_speed_model(m, prior.x, front) + (
                slip_model_variance(m, self.settings, prior.x, front)
                * (prior.x[_V] / radius) ** 2,)
            prior.cache[key] = row
        return row

    def assimilate(self, sample: WheelTorqueSample, age_s: float, prior: Prior,
                   facts: SensorFacts, rows: Rows) -> Optional[str]:
        """Check the torques and speeds; hub torque rows, then wheel speed rows (rolling)."""
        s = self.settings
        x = prior.x
        eff = four(sample.effort_nm)
        vel = four(sample.velocity_rad_s)
        if eff is None or vel is None or any_inf(eff) or any_inf(vel):
            return 'not_finite'
        if any_above(eff, s.max_torque_nm) or any_above(vel, s.max_speed_m_s / 0.1):
            return 'out_of_range'
        fd = abs(x[X.Fd])
        facts.hub_torque_recent = not both_nan(eff[:2]) or not both_nan(eff[2:])
        hub_per_sample = (self._hub_interval.factor(sample.stamp_s)
                          if facts.hub_torque_recent else 0.0)
        for axle, (torque_row, gain) in enumerate(self._torque_rows):
            pair = eff[2 * axle:2 * axle + 2]
            if both_nan(pair):
                continue
            # Transducers give the torque the axle applies to the wheel (+ drives): -M_f.
            total = 2.0 * mean2(pair) / KN
            sd = math.sqrt(2.0) * (s.hub_torque_noise_rel * abs(total) * KN / 2
                                   + s.hub_torque_noise_nm)
            value, idx, jac = hub_torque_model(x, torque_row, gain)
            # Model error: the wheels' spin acceleration is taken as v'/R, which the slip
            # build-up violates while the forces change (correlated, see model_error_time_s).
            model = (s.hub_model_error_nm + s.transient_wheel_torque_s * fd) / KN
            rows.add(idx, jac, total - value,
                     (sd / KN) ** 2 + model * model * hub_per_sample, self.role)
        facts.wheel_speed_recent = not both_nan(vel[:2]) or not both_nan(vel[2:])
        if not facts.wheel_speed_recent:
            return None if facts.hub_torque_recent else 'no_value'
        if x[_V] <= s.min_slip_speed_m_s:
            # The hub torques (if any) are used; the wheel speeds need a rolling wheel.
            return None if facts.hub_torque_recent else 'below_minimum_speed'
        interval = self._speed_interval.advance(sample.stamp_s)
        speed_per_sample = self._speed_interval.correlation_s / interval
        # A mean over the sample's span stands for the span's middle (first order).
        age_s += 0.5 * s.wheel_speed_window * interval
        for axle, front in ((0, True), (1, False)):
            pair = vel[2 * axle:2 * axle + 2]
            if both_nan(pair):
                continue
            value, idx, jac, model = self.speed_row_at_prior(prior, front)
            if age_s:
                # The sample is older than the state by its age (and half its span): the
                # speed was higher by F/m age then (first order; idx is (v, F, ...), d/dv =
                # rel/R).
                back = KN / self.vehicle.mass_kg * age_s
                value += back * x[X.F] * jac[0]
                jac = [jac[0], jac[1] + back * jac[0]] + jac[2:]
            n = 2 - (pair[0] != pair[0]) - (pair[1] != pair[1])
            rows.add(idx, jac, mean2(pair) - value,
                     s.wheel_speed_noise_rad_s ** 2 / n + model * speed_per_sample,
                     self.role)
        return None
