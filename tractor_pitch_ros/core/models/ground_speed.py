"""Radar ground speed: measured = (1 + s) v(t_s), s the radar's scale error."""

from __future__ import annotations

import math
from typing import Optional, Sequence

from tractor_pitch_ros.core.ekf import Rows
from tractor_pitch_ros.core.measurements import GroundSpeedSample
from tractor_pitch_ros.core.models.base import InputModel, Prior, SensorFacts
from tractor_pitch_ros.core.state import KN, X
from tractor_pitch_ros.core.vehicle import VehicleModel

RADAR_IDX = (X.v, X.s, X.F)
_V, _SR, _F = X.v, X.s, X.F


def radar_model(model: VehicleModel, x: Sequence[float], age_s: float
                ) -> tuple[float, tuple[int, ...], list[float]]:
    """
    (h(x), indices, Jacobian) of a radar sample ``age_s`` older than the state.

    The state is at the tick, the sample earlier: v(t_s) = v + F/m age (x'' = -F/m).
    """
    back = KN / model.mass_kg * age_s
    speed = x[_V] + back * x[_F]
    one_s = 1.0 + x[_SR]
    return one_s * speed, RADAR_IDX, [one_s, speed, one_s * back]


class GroundSpeedModel(InputModel):
    """``ground_speed``: one row; the first fix is taken whatever its innovation."""

    role = 'ground_speed'
    sample_type = GroundSpeedSample
    stale_setting = 'stale_speed_s'

    def assimilate(self, sample: GroundSpeedSample, age_s: float, prior: Prior,
                   facts: SensorFacts, rows: Rows) -> Optional[str]:
        """Check the speed (finite, in range) and add its row."""
        s = self.settings
        v = sample.speed_m_s
        if not math.isfinite(v):
            return 'not_finite'
        if abs(v) > s.max_speed_m_s:
            return 'out_of_range'
        pred, idx, jac = radar_model(self.vehicle, prior.x, age_s)
        if prior.first_update or prior.ekf.P[_V, _V] > 4.0:
            # First fix: take the speed directly rather than gating against the prior.
            prior.ekf.resync(self.role)
        rows.add(idx, jac, v - pred, s.radar_noise_m_s ** 2, self.role)
        return None
