"""Process and measurement models of the pitch estimator (see ``docs/estimator.md``).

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

The process model is linear and time invariant (exactly discretised with Van Loan's method,
filterpy); the only nonlinear models are the measurements (gain times torque, compliance times
force over load, scale times speed), linearised about the prior (extended Kalman filter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.common import van_loan_discretization

from tractor_pitch_ros.core.antidive import AxleForces
from tractor_pitch_ros.core.params import GRAVITY_M_S2, TractorParams
from tractor_pitch_ros.core.pitch import pitch_moment_nm, pitch_stiffness_nm_per_rad, \
    tyre_pitch_rad

V, F, FD, BF, PHI, DPHI, BA, BG, SR, MBF, MBR, GF, GR, GWF, GWR, CF, CR, EF, ER, MD = range(20)
N_STATES = 20

STATE_NAMES = ('v', 'F', 'Fd', 'Bf', 'phi', 'dphi', 'ba', 'bg', 's', 'Mbf', 'Mbr', 'gf', 'gr',
               'gwf', 'gwr', 'cf', 'cr', 'ef', 'er', 'Md')
STATE_UNITS = ('m/s', 'kN', 'kN/s', 'kN', 'mrad', 'mrad/s', 'm/s^2', 'mrad/s', '1', 'kN m',
               'kN m', '1', '1', '1', '1', '1', '1', '1', '1', 'kN m')

KN = 1000.0
"""Newtons per internal force unit (and N m per internal torque unit)."""
MRAD = 1.0e-3
"""Radians per internal pitch unit."""


@dataclass(frozen=True)
class VehicleModel:
    """Constants of the models, derived once from :class:`TractorParams`.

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
    front_brakes: bool
    nominal_front_share: float

    @classmethod
    def from_params(cls, params: TractorParams) -> VehicleModel:
        body = params.body()
        weight = body.mass_kg * GRAVITY_M_S2
        l_len = params.wheelbase_m
        ratio = params.front_to_rear_force_ratio_4x2
        return cls(
            mass_kg=body.mass_kg,
            inertia_kg_m2=body.pitch_inertia_kg_m2,
            pitch_stiffness_nm_rad=pitch_stiffness_nm_per_rad(params),
            pitch_damping_nms_rad=params.front_suspension_damping_n_s_m * l_len ** 2,
            q_front_m=pitch_moment_nm(params, AxleForces(1.0, 0.0, 0.0)),
            q_rear_m=pitch_moment_nm(params, AxleForces(0.0, 1.0, 0.0)),
            q_driveline=pitch_moment_nm(params, AxleForces(0.0, 0.0, 1.0)),
            tyre_pitch_rad_per_n=tyre_pitch_rad(params, 1.0),
            static_load_front_n=weight * body.cg_to_rear_axle_m / l_len,
            static_load_rear_n=weight * body.cg_to_front_axle_m / l_len,
            load_transfer=body.cg_height_m / l_len,
            tau_r_front_m=params.front_hub_ratio * params.front_wheel_radius_m,
            tau_r_rear_m=params.rear_hub_ratio * params.rear_wheel_radius_m,
            gear_ratio=params.front_rear_gear_ratio,
            front_radius_m=params.front_wheel_radius_m,
            rear_radius_m=params.rear_wheel_radius_m,
            four_by_four=params.driveline == '4x4',
            hub_brakes=params.brake_location == 'hub',
            front_brakes=params.brake_location != 'rear',
            nominal_front_share=ratio / (1.0 + ratio),
        )

    def driveline_torque_row(self) -> np.ndarray:
        """Row r with M_f' = r . x (kN m): M_f' = tau R_f B_f - M_brk (Eqs. 20-22).

        With the front brakes on the hubs M_brk is the front brake torque; with body brakes
        (or none) the whole front wheel torque arrives through the driveline, M_brk = 0.
        """
        row = np.zeros(N_STATES)
        row[BF] = self.tau_r_front_m
        if self.hub_brakes:
            row[MBF] = -1.0
        return row

    def pitch_moment_row(self) -> np.ndarray:
        """Row r with Q = r . x (kN m), Q of Eq. (25) with B_r = F - B_f."""
        row = self.q_driveline * self.driveline_torque_row()
        row[F] += self.q_rear_m
        row[BF] += self.q_front_m - self.q_rear_m
        return row

    def continuous(self, settings_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (A, G) of x' = A x + G w, w unit white noise; ``settings_q`` holds the PSDs.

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
        g = np.diag(np.sqrt(settings_q))
        return a, g


class Discretiser:
    """Van Loan discretisation of the linear process model, cached per time step."""

    def __init__(self, a: np.ndarray, g: np.ndarray) -> None:
        self._a = a
        self._g = g
        self._cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def __call__(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(Phi, Q_d) for a step of ``dt_s`` seconds (cached at 1 us resolution)."""
        key = int(round(dt_s * 1e6))
        hit = self._cache.get(key)
        if hit is None:
            phi, q = van_loan_discretization(self._a, self._g, key * 1e-6)
            q = 0.5 * (q + q.T)
            hit = (phi, q)
            if len(self._cache) < 256:
                self._cache[key] = hit
        return hit


def axle_loads_n(model: VehicleModel, total_kn: float) -> tuple[float, float]:
    """Front and rear vertical axle loads with the longitudinal load transfer F h / l, N."""
    transfer = model.load_transfer * total_kn * KN
    return (max(model.static_load_front_n + transfer, 0.05 * model.static_load_front_n),
            max(model.static_load_rear_n - transfer, 0.05 * model.static_load_rear_n))


def accel_model(model: VehicleModel, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Accelerometer x: f_x = x'' cos(theta) - g sin(theta) + b_a, theta = phi + phi_tyres.

    Returns (h(x), indices, Jacobian entries). The body pitch theta is the suspension pitch
    plus the tyre pitch of Eq. (39) (nose down positive tilts the x axis downwards, so
    gravity adds -g sin theta to the specific force).
    """
    theta = x[PHI] * MRAD + model.tyre_pitch_rad_per_n * x[F] * KN
    accel = -x[F] * KN / model.mass_kg
    c, s = math.cos(theta), math.sin(theta)
    value = accel * c - GRAVITY_M_S2 * s + x[BA]
    dtheta = -accel * s - GRAVITY_M_S2 * c
    jac = np.array([-KN / model.mass_kg * c + dtheta * model.tyre_pitch_rad_per_n * KN,
                    dtheta * MRAD, 1.0])
    return value, ACCEL_IDX, jac


ACCEL_IDX = np.array([F, PHI, BA])
GYRO_IDX = np.array([DPHI, FD, BG])
RADAR_IDX = np.array([V, SR])


def gyro_jacobian(model: VehicleModel) -> np.ndarray:
    """Gyro y (mrad/s) = phi' + d(phi_tyres)/dt + b_g, linear in (dphi, Fd, bg)."""
    return np.array([1.0, model.tyre_pitch_rad_per_n * KN / MRAD, 1.0])


def torque_balance_rows(model: VehicleModel) -> list[np.ndarray]:
    """Rows r with r . x = 0: the quasi-static torque balance of the axles (kN m).

    4x4 (one rigid shaft, no centre differential, Section 3.2): per axle
    tau_f R_f B_f = M_f' + M_brk,f and tau_r R_r B_r = M_brk,r + M_d - G M_f' (the front hub
    input turns G times faster than the rear one, so the driveline draws G M_f' from the
    rear). Eliminating the unmeasured M_f' leaves one row,
    G tau_f R_f B_f + tau_r R_r B_r - G M_bf - M_br - M_d = 0 (hub or body front brakes both
    act on the front hub input). 4x2: the axles are independent, tau_f R_f B_f = M_bf and
    tau_r R_r B_r = M_br + M_d. Wheel inertia is left to the measurement noise.
    """
    if model.four_by_four:
        row = np.zeros(N_STATES)
        row[BF] = model.gear_ratio * model.tau_r_front_m - model.tau_r_rear_m
        row[F] = model.tau_r_rear_m
        row[MBF] = -model.gear_ratio
        row[MBR] = -1.0
        row[MD] = -1.0
        return [row]
    front = np.zeros(N_STATES)
    front[BF] = model.tau_r_front_m
    front[MBF] = -1.0
    rear = np.zeros(N_STATES)
    rear[BF] = -model.tau_r_rear_m
    rear[F] = model.tau_r_rear_m
    rear[MBR] = -1.0
    rear[MD] = -1.0
    return [front, rear]


def slip_model(model: VehicleModel, x: np.ndarray, front: bool
               ) -> tuple[float, np.ndarray, np.ndarray]:
    """Mean measured slip of one axle: kappa_m = -c B / F_z + e - s.

    Slip-force relation B = C F_z (-kappa) with the compliance c = 1/C, the load F_z with the
    longitudinal transfer F h/l; a rolling radius error e adds e, a radar scale error s
    subtracts s (kappa_m = omega R_cfg / v_m - 1).
    """
    load_f, load_r = axle_loads_n(model, x[F])
    if front:
        force, comp, load, sign = x[BF], x[CF], load_f, 1.0
        idx = SLIP_FRONT_IDX
        d_force = np.array([0.0, -comp * KN / load])
    else:
        force, comp, load, sign = x[F] - x[BF], x[CR], load_r, -1.0
        idx = SLIP_REAR_IDX
        d_force = np.array([-comp * KN / load, comp * KN / load])
    value = -comp * force * KN / load + x[EF if front else ER] - x[SR]
    # d/dF through the load: -c B (-1/F_z^2) dF_z/dF, dF_z/dF = +-h/l * KN.
    d_load = comp * force * KN / load ** 2 * sign * model.load_transfer * KN
    jac = np.array([d_force[0] + d_load, d_force[1], -force * KN / load, 1.0, -1.0])
    return value, idx, jac


SLIP_FRONT_IDX = np.array([F, BF, CF, EF, SR])
SLIP_REAR_IDX = np.array([F, BF, CR, ER, SR])


def wheel_speed_model(model: VehicleModel, x: np.ndarray, front: bool
                      ) -> tuple[float, np.ndarray, np.ndarray]:
    """Mean wheel spin of one axle, rad/s: omega = v (1 + kappa + e) / R_cfg."""
    radius = model.front_radius_m if front else model.rear_radius_m
    kappa, idx, jac_k = slip_model(model, x, front)
    rel = 1.0 + kappa + x[SR]           # the slip model's -s belongs to the radar only
    value = x[V] * rel / radius
    jac = np.concatenate(([rel / radius], x[V] / radius * jac_k[:4]))
    return value, np.concatenate(([V], idx[:4])), jac
