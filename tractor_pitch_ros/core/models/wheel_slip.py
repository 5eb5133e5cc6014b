"""
Wheel slip per axle: the linear slip-force relation with the load transfer (ISO 8855 sign).

kappa_m = -c g B / F_z + e - s + d F: the slip compliance c = 1/C of the axle (C the slip
stiffness per unit load at the static load), its load factor g
(:func:`~tractor_pitch_ros.core.vehicle.slip_load_factor`), the axle load F_z with the
longitudinal transfer, the rolling radius error e, the radar scale error s (the slip is
computed from the radar speed) and the rolling radius shrink d of the loaded tyre.
"""

from __future__ import annotations

from typing import Optional, Sequence

from tractor_pitch_ros.core.ekf import Rows
from tractor_pitch_ros.core.measurements import WheelSlipSample
from tractor_pitch_ros.core.models.base import (
    InputModel, Prior, SampleInterval, SensorFacts, any_above, any_inf, both_nan, four, mean2)
from tractor_pitch_ros.core.settings import EstimatorSettings
from tractor_pitch_ros.core.state import KN, X
from tractor_pitch_ros.core.vehicle import VehicleModel, axle_loads_n, slip_load_factor

SLIP_FRONT_IDX = (X.F, X.Bf, X.cf, X.ef, X.s)
SLIP_REAR_IDX = (X.F, X.Bf, X.cr, X.er, X.s)
RATE_HZ = 50.0
"""Standard-profile rate of ``wheel_slip`` (its model error is correlated, see
``model_error_time_s``)."""
_F, _BF, _CF, _CR, _EF, _ER, _SR = X.F, X.Bf, X.cf, X.cr, X.ef, X.er, X.s


def slip_model(model: VehicleModel, x: Sequence[float], front: bool
               ) -> tuple[float, tuple[int, ...], list[float]]:
    """
    Mean measured slip of one axle: kappa_m = -c g B / F_z + e - s + d F.

    Slip-force relation B = C F_z (-kappa) / g with the compliance c = 1/C at the static load
    and the load factor g = (F_z/F_z0)^(1-p), the load F_z with the longitudinal transfer
    F h/l; a rolling radius error e adds e, a radar scale error s
    subtracts s (kappa_m = omega R_cfg / v_m - 1). Returns (h(x), indices, Jacobian
    entries) as plain Python numbers.
    """
    load_f, load_r = axle_loads_n(model, x[_F])
    if front:
        force, comp, load, sign = x[_BF], x[_CF], load_f, 1.0
        idx = SLIP_FRONT_IDX
    else:
        force, comp, load, sign = x[_F] - x[_BF], x[_CR], load_r, -1.0
        idx = SLIP_REAR_IDX
    factor = slip_load_factor(model, front, load)
    per_force = comp * factor * KN / load
    d_force = (0.0, -per_force) if front else (-per_force, per_force)
    # The loaded tyre rolls on a smaller effective radius (a share of its extra deflection,
    # Pacejka 2002, Section 8.2): the load transfer slows the front wheels, speeds the rear.
    shrink = model.radius_shrink_front if front else model.radius_shrink_rear
    value = (-per_force * force + x[_EF if front else _ER] - x[_SR] + shrink * x[_F])
    # d/dF through the load: -c B d(g/F_z)/dF_z dF_z/dF, d(g/F_z)/dF_z = -p g/F_z^2,
    # dF_z/dF = +-h/l * KN.
    exponent = model.slip_load_exponent_front if front else model.slip_load_exponent_rear
    d_load = exponent * per_force * force / load * sign * model.load_transfer * KN
    jac = [d_force[0] + d_load + shrink, d_force[1], -force * factor * KN / load, 1.0, -1.0]
    return value, idx, jac


def slip_model_variance(model: VehicleModel, settings: EstimatorSettings, x: Sequence[float],
                        front: bool) -> float:
    """Variance of the slip-force relation's error (nonlinear tyre, load sensitivity)."""
    s = settings
    load_f, load_r = axle_loads_n(model, x[_F])
    if front:
        kappa = x[_CF] * slip_load_factor(model, True, load_f) * x[_BF] * KN / load_f
    else:
        kappa = (x[_CR] * slip_load_factor(model, False, load_r) * (x[_F] - x[_BF]) * KN
                 / load_r)
    return (s.slip_model_error_rel * abs(kappa) + s.slip_model_error) ** 2


class WheelSlipModel(InputModel):
    """``wheel_slip``: one row per axle with a measured wheel, while rolling."""

    role = 'wheel_slip'
    sample_type = WheelSlipSample
    stale_setting = 'stale_slip_s'

    def __init__(self, vehicle: VehicleModel, settings: EstimatorSettings) -> None:
        """Bind the constants; the model error's correlation by the samples' intervals."""
        super().__init__(vehicle, settings)
        self._interval = SampleInterval(settings.model_error_time_s, RATE_HZ)

    def row_at_prior(self, prior: Prior, front: bool
                     ) -> tuple[float, tuple[int, ...], list[float], float]:
        """(h(x), indices, Jacobian, model error variance) of one axle, once per update."""
        key = ('slip', front)
        row = prior.cache.get(key)
        if row is None:
            row = slip_model(self.vehicle, prior.x, front) + (
                slip_model_variance(self.vehicle, self.settings, prior.x, front),)
            prior.cache[key] = row
        return row

    def assimilate(self, sample: WheelSlipSample, age_s: float, prior: Prior,
                   facts: SensorFacts, rows: Rows) -> Optional[str]:
        """Check the slips; unless the wheel speeds already say it, one row per axle."""
        s = self.settings
        slip = four(sample.slip)
        if slip is None or any_inf(slip) or (both_nan(slip[:2]) and both_nan(slip[2:])):
            return 'not_finite'
        if any_above(slip, s.max_slip):
            return 'out_of_range'
        if prior.x[X.v] < s.min_slip_speed_m_s:
            return 'below_minimum_speed'
        if facts.wheel_speed_recent and prior.live('wheel_torque'):
            # wheel_slip is computed from the wheel speeds and the radar the filter already
            # has: using it too would count the same information twice.
            return 'redundant'
        per_sample = self._interval.factor(sample.stamp_s)
        for axle, front in ((0, True), (1, False)):
            pair = slip[2 * axle:2 * axle + 2]
            if both_nan(pair):
                continue
            value, idx, jac, model = self.row_at_prior(prior, front)
            n = 2 - (pair[0] != pair[0]) - (pair[1] != pair[1])
            rows.add(idx, jac, mean2(pair) - value,
                     s.slip_noise ** 2 / n + model * per_sample, self.role)
        return None
