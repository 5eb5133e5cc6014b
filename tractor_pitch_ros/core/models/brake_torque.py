"""
Service brake torques: measured = (1 + g) M_b per axle, with an unknown gain error g.

On production tractors the torque is derived from the brake pressure (standard profile: 1 %
of the reading + 5 N m of noise per wheel, a gain error of 3 % per axle).
"""

from __future__ import annotations

import math
from typing import Optional

from tractor_pitch_ros.core.ekf import Rows
from tractor_pitch_ros.core.measurements import BrakeTorqueSample
from tractor_pitch_ros.core.models.base import (
    InputModel, Prior, SensorFacts, any_above, any_inf, both_nan, four, mean2)
from tractor_pitch_ros.core.state import KN, X

AXLES = ((X.gf, X.Mbf), (X.gr, X.Mbr))
"""(gain error, true torque) states of the front and rear axle."""


def brake_torque_row(x: list[float], gain: int, state: int
                     ) -> tuple[float, tuple[int, int], list[float]]:
    """(h(x), indices, Jacobian) of one axle's measured brake torque, h = (1 + g) M_b."""
    return (1.0 + x[gain]) * x[state], (state, gain), [1.0 + x[gain], x[state]]


class BrakeTorqueModel(InputModel):
    """``brake_torque``: one row per axle with a measured wheel."""

    role = 'brake_torque'
    sample_type = BrakeTorqueSample
    stale_setting = 'stale_brake_s'

    def assimilate(self, sample: BrakeTorqueSample, age_s: float, prior: Prior,
                   facts: SensorFacts, rows: Rows) -> Optional[str]:
        """Check the torques (finite, in range, >= 0) and add one row per axle."""
        s = self.settings
        x = prior.x
        tq = four(sample.torque_nm)
        if tq is None or any_inf(tq):
            return 'not_finite'
        if any_above(tq, s.max_torque_nm) or any(v < 0.0 for v in tq):
            return 'out_of_range'
        if both_nan(tq[:2]) and both_nan(tq[2:]):
            return 'no_value'
        for axle, (gain, state) in enumerate(AXLES):
            pair = tq[2 * axle:2 * axle + 2]
            if both_nan(pair):
                continue
            # One wheel missing: the brake circuit gives both wheels of an axle equal torque.
            total = 2.0 * mean2(pair) / KN
            sd = math.sqrt(2.0) * (s.brake_noise_rel * total * KN / 2 + s.brake_noise_nm)
            value, idx, jac = brake_torque_row(x, gain, state)
            prior.brake_rows.append(rows.add(idx, jac, total - value, (sd / KN) ** 2,
                                             self.role))
            if axle == 0:
                facts.brake_front_nm = total * KN
        if not self.vehicle.front_brakes:
            facts.brake_front_nm = 0.0
        facts.brake_seen = True
        return None
