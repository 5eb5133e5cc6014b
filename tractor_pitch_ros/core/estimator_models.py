"""
Process and measurement models of the pitch estimator (see ``docs/estimator.md``).

The filter state, in internal units chosen so that the covariance stays well conditioned
(forces in kN, torques in kN m, pitch in mrad)::

    0  v      ground speed, m/s
    1  F      total braking force B_f + B_r, kN (first of Eqs. 16, 24: m x'' = -B_f - B_r)
    2  Fd     dF/dt, kN/s
    3  Bf     front braking force B_f, kN
    4  phi    suspension pitch, mrad (+ nose down)
    5  dphi   suspension pitch rate, mrad/s
    6  ba     accelerometer bias, m/s^2
    7  bg     gyro bias, mrad/s
    8  s      radar scale error (measured = (1 + s) v)
    9  Mbf    true front service brake torque at the brakes (both wheels), kN m
    10 Mbr    true rear service brake torque at the brakes (both wheels), kN m
    11 gf     front brake torque gain error (measured = (1 + gf) Mbf)
    12 gr     rear brake torque gain error
    13 gwf    front hub torque transducer gain error
    14 gwr    rear hub torque transducer gain error
    15 cf     front slip compliance 1/C_f: kappa_f = -cf B_f / F_zf
    16 cr     rear slip compliance 1/C_r
    17 ef     front rolling radius error: omega R_cfg = v (1 + kappa + ef)
    18 er     rear rolling radius error
    19 Md     driveline input torque at the rear axle input (engine), braking positive, kN m
    20 th     body pitch (suspension plus tyres), mrad: the gyro integrated (strapdown)
    21 pe     error of the pitch model (Eqs. 25, 39) against the body pitch, mrad

The process model is linear and time invariant (exactly discretised with Van Loan's method,
filterpy); the only nonlinear models are the measurements (gain times torque, compliance times
force over load, scale times speed), linearised about the prior (extended Kalman filter).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from filterpy.common import van_loan_discretization

from tractor_pitch_ros.core.antidive import AxleForces
from tractor_pitch_ros.core.params import GRAVITY_M_S2, TractorParams
from tractor_pitch_ros.core.pitch import pitch_moment_nm, pitch_stiffness_nm_per_rad, \
    tyre_pitch_rad

(V, F, FD, BF, PHI, DPHI, BA, BG, SR, MBF, MBR, GF, GR, GWF, GWR, CF, CR, EF, ER, MD,
 TH, PE) = range(22)
N_STATES = 22

STATE_NAMES = ('v', 'F', 'Fd', 'Bf', 'phi', 'dphi', 'ba', 'bg', 's', 'Mbf', 'Mbr', 'gf', 'gr',
               'gwf', 'gwr', 'cf', 'cr', 'ef', 'er', 'Md', 'th', 'pe')
STATE_UNITS = ('m/s', 'kN', 'kN/s', 'kN', 'mrad', 'mrad/s', 'm/s^2', 'mrad/s', '1', 'kN m',
               'kN m', '1', '1', '1', '1', '1', '1', '1', '1', 'kN m', 'mrad', 'mrad')

KN = 1000.0
"""Newtons per internal force unit (and N m per internal torque unit)."""
MRAD = 1.0e-3
"""Radians per internal pitch unit."""


@dataclass(frozen=True)
class VehicleModel:
    """
    Constants of the models, derived once from :class:`TractorParams`.

    The pitch moment Q about O is linear in (B_f, B_r, M_f'); its coefficients are taken from
    :func:`tractor_pitch_ros.core.pitch.pitch_moment_nm` with unit forces (Eq. 25), and the
    tyre pitch per newton of total force from :func:`tyre_pitch_rad` (Eq. 39), so the filter
    uses the physics core's equations, not a copy of them.
    """

    mass_kg: float
    inertia_kg_m2: float
    pitch_stiffness_nm_rad: float
    pitch_damping_nms_rad: float
    q_front_m: float
    q_rear_m: float
    q_driveline: float
    tyre_pitch_rad_per_n: float
    static_load_front_n: float
    static_load_rear_n: float
    load_transfer: float
    tau_r_front_m: float
    tau_r_rear_m: float
    gear_ratio: float
    front_radius_m: float
    rear_radius_m: float
    four_by_four: bool
    hub_brakes: bool
    body_brakes: bool
    front_brakes: bool
    nominal_front_share: float
    front_wheel_inertia_kg_m2: float
    rear_wheel_inertia_kg_m2: float
    front_spin_per_force: float
    rear_spin_per_force: float
    pole_distance_m: float
    wheelbase_m: float
    radius_shrink_front: float
    radius_shrink_rear: float

    @classmethod
    def from_params(cls, params: TractorParams, radius_deflection_share: float = 0.0
                    ) -> VehicleModel:
        """Constants of ``params`` (its wheel spin inertias are per wheel, two per axle)."""
        front_wheel_inertia_kg_m2 = params.front_wheel_inertia_kg_m2
        rear_wheel_inertia_kg_m2 = params.rear_wheel_inertia_kg_m2
        body = params.body()
        four = params.driveline == '4x4'
        coupling = params.front_wheel_lead * params.rear_wheel_radius_m \
            / params.front_wheel_radius_m
        weight = body.mass_kg * GRAVITY_M_S2
        l_len = params.wheelbase_m
        ratio = params.front_to_rear_force_ratio_4x2
        return cls(
            mass_kg=body.mass_kg,
            # The body pitches about the rear axle O (Eq. 1), so its inertia about O counts.
            inertia_kg_m2=body.pitch_inertia_kg_m2 + body.mass_kg * body.cg_to_rear_axle_m ** 2,
            pitch_stiffness_nm_rad=pitch_stiffness_nm_per_rad(params),
            pitch_damping_nms_rad=params.front_suspension_damping_n_s_m * l_len ** 2,
            q_front_m=pitch_moment_nm(params, AxleForces(1.0, 0.0, 0.0)),
            q_rear_m=pitch_moment_nm(params, AxleForces(0.0, 1.0, 0.0)),
            q_driveline=pitch_moment_nm(params, AxleForces(0.0, 0.0, 1.0)),
            tyre_pitch_rad_per_n=tyre_pitch_rad(params, 1.0),
            static_load_front_n=weight * body.cg_to_rear_axle_m / l_len,
            static_load_rear_n=weight * body.cg_to_front_axle_m / l_len,
            load_transfer=(body.cg_height_m + 2.0 * front_wheel_inertia_kg_m2 * (
                coupling / (body.mass_kg * params.rear_wheel_radius_m) if four else
                1.0 / (body.mass_kg * params.front_wheel_radius_m))
                + 2.0 * rear_wheel_inertia_kg_m2 / (body.mass_kg * params.rear_wheel_radius_m))
            / l_len,
            tau_r_front_m=params.front_hub_ratio * params.front_wheel_radius_m,
            tau_r_rear_m=params.rear_hub_ratio * params.rear_wheel_radius_m,
            gear_ratio=params.front_rear_gear_ratio,
            front_radius_m=params.front_wheel_radius_m,
            rear_radius_m=params.rear_wheel_radius_m,
            four_by_four=four,
            hub_brakes=params.brake_location == 'hub',
            body_brakes=params.brake_location == 'body',
            front_brakes=params.brake_location != 'rear',
            # How a change of the total force splits: in 4x2 by the brake ratio (Section 3.1);
            # in 4x4 the rigid driveline makes the axles share it roughly like their loads
            # (equal slips), taken at 0.3 g of load transfer.
            nominal_front_share=((body.cg_to_rear_axle_m + 0.3 * body.cg_height_m) / l_len
                                 if four else ratio / (1.0 + ratio)),
            front_wheel_inertia_kg_m2=2.0 * front_wheel_inertia_kg_m2,
            rear_wheel_inertia_kg_m2=2.0 * rear_wheel_inertia_kg_m2,
            # Wheel spin acceleration per newton of total braking force (rolling, v' = -F/m);
            # in 4x4 the front wheels are geared to the rear ones (w_f = c w_r).
            front_spin_per_force=(-coupling / (body.mass_kg * params.rear_wheel_radius_m)
                                  if four else
                                  -1.0 / (body.mass_kg * params.front_wheel_radius_m)),
            rear_spin_per_force=-1.0 / (body.mass_kg * params.rear_wheel_radius_m),
            pole_distance_m=params.pole_distance_m,
            wheelbase_m=params.wheelbase_m,
            # Relative rolling radius change per kN of total force (slip units): the load
            # transfer deflects the two tyres of an axle, the radius loses a share of it.
            radius_shrink_front=0.0,
            radius_shrink_rear=0.0,
        )._with_radius(params, radius_deflection_share)

    def _with_radius(self, params: TractorParams, share: float) -> VehicleModel:
        transfer = self.load_transfer * KN          # N of axle load per kN of F
        front = share * transfer / (2.0 * params.front_tyre_stiffness_n_m * self.front_radius_m)
        rear = -share * transfer / (2.0 * params.rear_tyre_stiffness_n_m * self.rear_radius_m)
        return dataclasses.replace(self, radius_shrink_front=front, radius_shrink_rear=rear)

    def front_wheel_torque_row(self) -> np.ndarray:
        """
        Row r with M_f = r . x (kN m), the axle's torque on the front wheels (Eq. 20).

        M_f = R_f B_f - I_f w_f': the wheels' spin inertia takes its share.
        """
        row = np.zeros(N_STATES)
        row[BF] = self.front_radius_m
        row[F] = -self.front_wheel_inertia_kg_m2 * self.front_spin_per_force
        return row

    def rear_wheel_torque_row(self) -> np.ndarray:
        """Row r with M_r = r . x (kN m): M_r = R_r B_r - I_r w_r'."""
        row = np.zeros(N_STATES)
        row[F] = self.rear_radius_m - self.rear_wheel_inertia_kg_m2 * self.rear_spin_per_force
        row[BF] = -self.rear_radius_m
        return row

    def driveline_torque_row(self) -> np.ndarray:
        """
        Row r with M_f' = r . x (kN m), the driveline torque at the front hub input.

        4x4: M_f' = tau M_f - M_brk (Eq. 20 with M_f the wheel torque): with the front brakes
        on the hubs M_brk is the front brake torque; with body brakes (or none) the whole
        front wheel torque arrives through the driveline, M_brk = 0. 4x2: no driveline to the
        front; only brakes on the body reach the hub input that way (M_f' = M_body).
        """
        row = np.zeros(N_STATES)
        if self.four_by_four:
            row = self.front_hub_ratio * self.front_wheel_torque_row()
            if self.hub_brakes:
                row[MBF] = -1.0
        elif self.body_brakes:
            row[MBF] = 1.0
        return row

    @property
    def front_hub_ratio(self) -> float:
        """tau_f."""
        return self.tau_r_front_m / self.front_radius_m

    def pitch_moment_row(self) -> np.ndarray:
        """
        Row r with Q = r . x (kN m): Q of Eq. (25) with B_r = F - B_f and wheel inertia.

        The reaction of the wheels' spin inertia, -I_r w_r' + (l/l_sf - 1) I_f w_f', acts on
        the body through the rear hub and the front arm.
        """
        row = self.q_driveline * self.driveline_torque_row()
        row[F] += self.q_rear_m
        row[BF] += self.q_front_m - self.q_rear_m
        row[F] += (-self.rear_wheel_inertia_kg_m2 * self.rear_spin_per_force
                   + (self.wheelbase_m / self.pole_distance_m - 1.0)
                   * self.front_wheel_inertia_kg_m2 * self.front_spin_per_force)
        return row

    def continuous(self) -> np.ndarray:
        """
        Return A of x' = A x + w (w white noise of the filter's PSDs).

        v' = -F/m; F'' = white jerk; B_f' = share_0 F' + white (the front force follows the
        total at the nominal brake split plus a random walk); pitch: J phi'' + r_f l^2 phi' +
        k_f l^2 phi = Q (Eq. 25); biases, gains and compliances are random walks.
        """
        a = np.zeros((N_STATES, N_STATES))
        a[V, F] = -KN / self.mass_kg
        a[F, FD] = 1.0
        a[BF, FD] = self.nominal_front_share
        a[PHI, DPHI] = 1.0
        a[DPHI, PHI] = -self.pitch_stiffness_nm_rad / self.inertia_kg_m2
        a[DPHI, DPHI] = -self.pitch_damping_nms_rad / self.inertia_kg_m2
        # Q in kN m -> N m, divided by J, in mrad/s^2.
        a[DPHI] += self.pitch_moment_row() * KN / self.inertia_kg_m2 / MRAD
        # Strapdown pitch: th' = gyro - b_g (the gyro enters as the input, see gyro_input).
        a[TH, BG] = -1.0
        return a


class Discretiser:
    """
    Van Loan discretisation of the linear process model, cached per time step.

    Van Loan's Q_d is linear in the noise intensities, so the noise of the ``switched``
    states is kept apart, per unit PSD: ``Q_d = base + sum_j psd_j unit_j`` lets the filter
    change those intensities (manoeuvre detection, braking or not) without a new matrix
    exponential.
    """

    def __init__(self, a: np.ndarray, psd: np.ndarray, switched: tuple[int, ...]) -> None:
        self._a = a
        base = psd.copy()
        base[list(switched)] = 0.0
        self._base_g = np.diag(np.sqrt(base))
        self._switched = switched
        self._cache: dict[int, tuple[np.ndarray, np.ndarray, list[np.ndarray]]] = {}

    def __call__(self, dt_s: float) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        """(Phi, Q_base, [Q per unit PSD of each switched state]) for ``dt_s`` (1 us grid)."""
        key = int(round(dt_s * 1e6))
        hit = self._cache.get(key)
        if hit is None:
            dt = key * 1e-6
            phi, q = van_loan_discretization(self._a, self._base_g, dt)
            units = []
            for j in self._switched:
                g = np.zeros_like(self._a)
                g[j, j] = 1.0
                units.append(van_loan_discretization(self._a, g, dt)[1])
            hit = (np.ascontiguousarray(phi), 0.5 * (q + q.T),
                   [0.5 * (u + u.T) for u in units])
            if len(self._cache) < 256:
                self._cache[key] = hit
        return hit


def axle_loads_n(model: VehicleModel, total_kn: float) -> tuple[float, float]:
    """
    Front and rear vertical axle loads with the longitudinal load transfer, N.

    The transfer is (F h + I_f |w_f'| + I_r |w_r'|) / l: the braking force at the centre of
    gravity height plus the reaction of the wheels' spin deceleration.
    """
    transfer = model.load_transfer * total_kn * KN
    return (max(model.static_load_front_n + transfer, 0.05 * model.static_load_front_n),
            max(model.static_load_rear_n - transfer, 0.05 * model.static_load_rear_n))


def accel_model(model: VehicleModel, x: Sequence[float], lag_s: float = 0.0,
                rate_mrad_s: float = 0.0) -> tuple[float, tuple[int, ...], list[float]]:
    """
    Accelerometer x: f_x = x'' cos(theta) - g sin(theta) + b_a, theta the body pitch.

    Returns (h(x), indices, Jacobian entries) for a sample ``lag_s`` older than the state
    (F and theta moved back along F' and the gyro rate). Nose down positive tilts the x
    axis downwards, so gravity adds -g sin theta to the specific force; the heave
    acceleration is neglected (it is small against g).
    """
    theta = (x[TH] - rate_mrad_s * lag_s) * MRAD
    force = x[F] - x[FD] * lag_s
    accel = -force * KN / model.mass_kg
    c, s = math.cos(theta), math.sin(theta)
    value = accel * c - GRAVITY_M_S2 * s + x[BA]
    d_force = -KN / model.mass_kg * c
    jac = [d_force, (-accel * s - GRAVITY_M_S2 * c) * MRAD, 1.0, -lag_s * d_force]
    return value, ACCEL_IDX, jac


ACCEL_IDX = (F, TH, BA, FD)


def pitch_consistency_row(model: VehicleModel) -> np.ndarray:
    """
    Row r with r . x = th - phi - phi_tyres - pe (mrad), a pseudo-measurement.

    The strapdown pitch equals the suspension pitch of Eq. (25) plus the tyre pitch of
    Eq. (39) up to the model error pe, a slowly varying state: a constant model error then
    cannot pass for a gyro bias.
    """
    row = np.zeros(N_STATES)
    row[TH] = 1.0
    row[PHI] = -1.0
    row[F] = -model.tyre_pitch_rad_per_n * KN / MRAD
    row[PE] = -1.0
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
    front[MBF] = -1.0
    rear = tau_r * model.rear_wheel_torque_row()
    rear[MBR] = -1.0
    rear[MD] = -1.0
    if model.four_by_four:
        return [model.gear_ratio * front + rear]
    return [front, rear]


def slip_model(model: VehicleModel, x: Sequence[float], front: bool
               ) -> tuple[float, tuple[int, ...], list[float]]:
    """
    Mean measured slip of one axle: kappa_m = -c B / F_z + e - s.

    Slip-force relation B = C F_z (-kappa) with the compliance c = 1/C, the load F_z with the
    longitudinal transfer F h/l; a rolling radius error e adds e, a radar scale error s
    subtracts s (kappa_m = omega R_cfg / v_m - 1). Returns (h(x), indices, Jacobian
    entries) as plain Python numbers: the filter builds its rows from many such small ones.
    """
    load_f, load_r = axle_loads_n(model, x[F])
    if front:
        force, comp, load, sign = x[BF], x[CF], load_f, 1.0
        idx = SLIP_FRONT_IDX
        d_force = (0.0, -comp * KN / load)
    else:
        force, comp, load, sign = x[F] - x[BF], x[CR], load_r, -1.0
        idx = SLIP_REAR_IDX
        d_force = (-comp * KN / load, comp * KN / load)
    # The loaded tyre rolls on a smaller effective radius (a share of its extra deflection,
    # Pacejka 2002, Section 8.2): the load transfer slows the front wheels, speeds the rear.
    shrink = model.radius_shrink_front if front else model.radius_shrink_rear
    value = (-comp * force * KN / load + x[EF if front else ER] - x[SR] + shrink * x[F])
    # d/dF through the load: -c B (-1/F_z^2) dF_z/dF, dF_z/dF = +-h/l * KN.
    d_load = comp * force * KN / load ** 2 * sign * model.load_transfer * KN
    jac = [d_force[0] + d_load + shrink, d_force[1], -force * KN / load, 1.0, -1.0]
    return value, idx, jac


SLIP_FRONT_IDX = (F, BF, CF, EF, SR)
SLIP_REAR_IDX = (F, BF, CR, ER, SR)


def wheel_speed_model(model: VehicleModel, x: Sequence[float], front: bool
                      ) -> tuple[float, tuple[int, ...], list[float]]:
    """Mean wheel spin of one axle, rad/s: omega = v (1 + kappa + e) / R_cfg."""
    radius = model.front_radius_m if front else model.rear_radius_m
    kappa, _, jac_k = slip_model(model, x, front)
    rel = 1.0 + kappa + x[SR]           # the slip model's -s belongs to the radar only
    value = x[V] * rel / radius
    scale = x[V] / radius
    jac = [rel / radius, scale * jac_k[0], scale * jac_k[1], scale * jac_k[2],
           scale * jac_k[3]]
    return value, WHEEL_FRONT_IDX if front else WHEEL_REAR_IDX, jac


WHEEL_FRONT_IDX = (V, F, BF, CF, EF)
WHEEL_REAR_IDX = (V, F, BF, CR, ER)
