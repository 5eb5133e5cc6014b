"""
``front_suspension_force``: the force of an active front suspension's actuator, an input of Eq. 25.

An actuator in parallel with the front spring-damper acts between the front axle and the body
with the arm l about the rear axle O, as the spring force does (Eq. 2). With its force F_a
(N, positive lifts the body's front) the pitch equation of the suspension becomes::

    J phi'' + r_f l^2 phi' + k_f l^2 phi = Q - l F_a            (Eq. 25 with the actuator)

so the steady pitch is (Q - l F_a) / (k_f l^2). F_a is internal to the sprung and unsprung
masses: at equilibrium the tyre loads, hence the tyre pitch of Eq. (39), do not change with
it, and Q (the braking forces) neither. The filter therefore takes F_a as a known input of
the suspension pitch's dynamics (as the gyro is the input of the strapdown pitch), not as a
measurement of a state: the measured body pitch the actuator causes is explained by F_a,
and cannot be read as a change of the force split. The force's own error (a measurement's,
or the lag of an actuator behind its command where only the command is known) enters as
process noise of phi' (:meth:`SuspensionForceModel.rate_psd`).

Without the input (a passive tractor) the pitch path assumes F_a = 0 and says so in the
filter's health (``pitch_model``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from tractor_pitch_ros.core.ekf import Rows
from tractor_pitch_ros.core.models.base import InputModel, Prior, SensorFacts
from tractor_pitch_ros.core.settings import EstimatorSettings
from tractor_pitch_ros.core.vehicle import VehicleModel


@dataclass(frozen=True)
class SuspensionForceSample:
    """``front_suspension_force``: actuator force F_a, N (positive lifts the body's front)."""

    stamp_s: float
    force_n: float
    stamp_ns: int = -1


class SuspensionForceModel(InputModel):
    """
    The actuator force as the input of the suspension pitch (Eq. 25 with Q - l F_a).

    A sample adds no row: it sets the force the prediction applies from its stamp on, held
    until the next sample's stamp (the zero-order hold of a sampled force), dropped to 0
    when the input goes stale. The estimator takes each sample at the tick that follows it
    (:meth:`~tractor_pitch_ros.core.estimator.PitchEstimator.process`), not at the
    covariance updates: a force held for a covariance period (10 ms) behind its stamp
    would lag the force that acted by 2-12 ms.
    """

    role = 'front_suspension_force'
    sample_type = SuspensionForceSample
    stale_setting = 'stale_wheel_s'
    max_force_n = 1.0e5
    """Forces beyond this are out of range, N (four times the paper tractor's weight)."""
    relative_error = 0.01
    """
    Error of the force as the pitch sees it, relative: a command's lag, a load cell's gain.
    """
    rigid_tyre_error = 0.04
    """
    Further relative error with rigid tyres in the pitch model (``tyre_dynamics`` 0): the
    tyres' part of the body's response, which Eq. (25) lacks (on the simulator's compliant
    tyres a 1 kN step's pitch differs from Eq. (25)'s by up to 5 %, from the tyre model's by
    0.2 %; with rigid tyres at 1 % in all the closed loop's share error grows to 1.3-1.5
    times the passive one, ``docs/closed_loop.md``).
    """
    absolute_error_n = 50.0
    """Its absolute part, N."""

    def __init__(self, vehicle: VehicleModel, settings: EstimatorSettings) -> None:
        """Bind the pitch acceleration per newton of force and the force's relative error."""
        super().__init__(vehicle, settings)
        self._accel_per_n = abs(float(vehicle.pitch_block()[2][1]))
        self._relative = self.relative_error + (0.0 if vehicle.tyre_dynamics
                                                else self.rigid_tyre_error)

    def check(self, sample: SuspensionForceSample) -> Optional[str]:
        """Return why a sample is refused (non-finite, out of range), or None."""
        force = sample.force_n
        if not math.isfinite(force):
            return 'not_finite'
        if abs(force) > self.max_force_n:
            return 'out_of_range'
        return None

    def assimilate(self, sample: SuspensionForceSample, age_s: float, prior: Prior,
                   facts: SensorFacts, rows: Rows) -> Optional[str]:
        """Take the force as the last one measured (no row); refuse a bad one."""
        reason = self.check(sample)
        if reason is None:
            facts.suspension_force_measured_n = sample.force_n
        return reason

    def rate_psd(self, force_n: float) -> float:
        """
        PSD of the white noise the force's error adds to phi', (mrad/s)^2 / s.

        An error e of F_a accelerates the pitch by b e, b = l / J_O with rigid tyres (Eq. 25),
        the pitch block's b_a with the tyres (``VehicleModel.pitch_block``); correlated over
        ``model_error_time_s`` T it random-walks phi' with the PSD (b e)^2 T.
        """
        error = self._relative * abs(force_n) + self.absolute_error_n
        return (self._accel_per_n * error) ** 2 * self.settings.model_error_time_s
