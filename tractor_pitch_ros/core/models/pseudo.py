"""
The pseudo-measurements: model relations the filter applies as zero-valued rows every update.

Their model errors are correlated over ``model_error_time_s``, so the variance per update is
the error squared times that time over the interval since the last update (the information
per second is then that of the error, not of 500 independent samples).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from tractor_pitch_ros.core.ekf import Rows
from tractor_pitch_ros.core.models.base import sparse
from tractor_pitch_ros.core.settings import EstimatorSettings
from tractor_pitch_ros.core.state import KN, MRAD, N_STATES, X
from tractor_pitch_ros.core.vehicle import VehicleModel


def pitch_relation_row(model: VehicleModel) -> np.ndarray:
    """
    Row r with r . x = th - phi - phi_tyres - pe (mrad), the pitch relation.

    The strapdown pitch equals the pitch model's up to the model error pe, a slowly varying
    state: a constant model error then cannot pass for a gyro bias. With the tyres' springs
    in the pitch dynamics (``tyre_dynamics``) phi is the body's pitch on suspension and tyres
    (:meth:`~tractor_pitch_ros.core.vehicle.VehicleModel.pitch_block`) and phi_tyres = 0;
    with rigid tyres phi is the suspension pitch of Eq. (25) and phi_tyres the tyre pitch of
    Eq. (39), quasi-static. An active suspension's force F_a enters through phi's dynamics
    (:mod:`~tractor_pitch_ros.core.models.suspension_force`); the row is the same with and
    without the actuator.
    """
    row = np.zeros(N_STATES)
    row[X.th] = 1.0
    row[X.phi] = -1.0
    if not model.tyre_dynamics:
        row[X.F] = -model.tyre_pitch_rad_per_n * KN / MRAD
    row[X.pe] = -1.0
    return row


def torque_balance_rows(model: VehicleModel) -> list[np.ndarray]:
    """
    Rows r with r . x = 0: the quasi-static torque balance of the axles (kN m).

    4x4 (one rigid shaft, no centre differential, Section 3.2): per axle
    tau_f M_f = M_f' + M_brk,f and tau_r M_r = M_brk,r + M_d - G M_f' (the front hub
    input turns G times faster than the rear one, so the driveline draws G M_f' from the
    rear). Eliminating the unmeasured M_f' leaves one row,
    G tau_f M_f + tau_r M_r - G M_bf - M_br - M_d = 0 (hub or body front brakes both
    act on the front hub input). 4x2: the axles are independent, tau_f R_f B_f = M_bf and
    tau_r R_r B_r = M_br + M_d. Wheel inertia is left to the measurement noise.
    """
    tau_r = model.tau_r_rear_m / model.rear_radius_m
    front = model.front_hub_ratio * model.front_wheel_torque_row()
    front[X.Mbf] = -1.0
    rear = tau_r * model.rear_wheel_torque_row()
    rear[X.Mbr] = -1.0
    rear[X.Md] = -1.0
    if model.four_by_four:
        return [model.gear_ratio * front + rear]
    return [front, rear]


def _add_zero_row(rows: Rows, x: Sequence[float], row: tuple[tuple[int, ...], list[float]],
                  variance: float) -> None:
    idx, jac = row
    rows.add(idx, jac, -sum(j * x[i] for i, j in zip(idx, jac)), variance)


class PseudoMeasurements:
    """The pitch relation (with an IMU sample) and the torque balance (with brake torque)."""

    def __init__(self, vehicle: VehicleModel, settings: EstimatorSettings) -> None:
        """Evaluate the rows once (they are linear in the state)."""
        self.settings = settings
        self._tyre_dynamics = vehicle.tyre_dynamics
        self._pitch_row = sparse(pitch_relation_row(vehicle))
        self._balance_rows = [sparse(row) for row in torque_balance_rows(vehicle)]
        # A 4x2's front axle is not driven: its balance (the first row) holds up to bearing
        # and rolling losses, not the driveline's model error.
        noise = [settings.torque_balance_noise_nm] * len(self._balance_rows)
        if not vehicle.four_by_four:
            noise[0] = settings.free_axle_balance_noise_nm
        self._balance_noise_kn = [n / KN for n in noise]

    def add_rows(self, x: Sequence[float], tick_dt_s: float, imu_ok: bool, brake_seen: bool,
                 rows: Rows) -> None:
        """
        Add the rows that apply at the prior ``x`` (ungated, group ``''``).

        The torque balance needs rolling wheels: at a standstill the brake torque reading is
        the brakes' holding capacity, which the wheels need not transmit (it would pass for
        an engine torque and a brake gain error that outlive the stop). For the same reason
        the pitch relation is loose at a standstill with the tyres in the pitch dynamics
        (``standstill_pitch_noise_rad``): the held brakes keep forces the stop left, which
        the model does not know, and the tyre model would carry that error into the next
        pull-away.
        """
        s = self.settings
        if imu_ok:
            noise = s.pitch_noise_rad
            if self._tyre_dynamics and abs(x[X.v]) < s.standstill_speed_m_s:
                noise = s.standstill_pitch_noise_rad
            _add_zero_row(rows, x, self._pitch_row, (noise / MRAD) ** 2)
        if not brake_seen or abs(x[X.v]) < s.standstill_speed_m_s:
            return
        per_update = s.model_error_time_s / max(tick_dt_s, 1e-4)
        transient = s.transient_torque_s * abs(x[X.Fd]) / KN
        for row, noise in zip(self._balance_rows, self._balance_noise_kn):
            _add_zero_row(rows, x, row, (noise + transient) ** 2 * per_update)
