"""
The tractor as the pitch estimator models it: constants from the parameters, the process model.

:class:`VehicleModel` holds the constants of the models, derived once from
:class:`~tractor_pitch_ros.core.params.TractorParams`, and the rows that express the axle
torques, the driveline torque and the pitch moment Q about O as linear functions of the
state (:mod:`tractor_pitch_ros.core.state`). The process model (:meth:`VehicleModel.continuous`)
is linear and time invariant; the generic filter (:mod:`tractor_pitch_ros.core.ekf`)
discretises it exactly.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.linalg import expm

from tractor_pitch_ros.core.antidive import AxleForces
from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.params import GRAVITY_M_S2, TractorParams
from tractor_pitch_ros.core.pitch import pitch_moment_nm, pitch_stiffness_nm_per_rad, \
    tyre_pitch_rad
from tractor_pitch_ros.core.state import KN, MM, MRAD, N_STATES, X

PITCH_BLOCK = (X.phi, X.dphi, X.zr, X.dzr, X.zf)
"""The states of the pitch dynamics (:meth:`VehicleModel.pitch_block`), in its order."""
_BLOCK_SCALE = np.array([MRAD, MRAD, MM, MM, MM])
"""SI units per internal unit of the pitch block's states."""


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
    body_inertia_kg_m2: float
    cg_to_front_axle_m: float
    cg_to_rear_axle_m: float
    pole_height_m: float
    front_tyre_stiffness_n_m: float
    rear_tyre_stiffness_n_m: float
    front_tyre_damping_n_s_m: float
    rear_tyre_damping_n_s_m: float
    tyre_dynamics: bool
    """The tyres' radial springs in the pitch dynamics (:meth:`pitch_block`); else rigid."""
    slip_load_exponent_front: float = 1.0
    """p_f: the front slip stiffness grows as F_zf^p_f (:func:`slip_load_factor`)."""
    slip_load_exponent_rear: float = 1.0
    """p_r: the rear slip stiffness grows as F_zr^p_r."""

    @classmethod
    def from_params(cls, params: TractorParams, radius_deflection_share: float = 0.0,
                    tyre_dynamics: bool = False, tyre_damping_n_s_m: float = 3000.0
                    ) -> VehicleModel:
        """
        Constants of ``params`` (its wheel spin inertias are per wheel, two per axle).

        ``tyre_dynamics``: the tyres' radial springs (and ``tyre_damping_n_s_m`` per tyre) in
        the pitch dynamics; else rigid tyres (Eq. 25). The massless front wheel node needs
        damping between tyre and suspension (either of the two dampers).
        """
        if (tyre_dynamics and tyre_damping_n_s_m == 0.0
                and params.front_suspension_damping_n_s_m == 0.0):
            raise ParameterError('tyre_dynamics needs tyre_damping_n_s_m > 0 or '
                                 'front_suspension_damping_n_s_m > 0 (the front wheel centre '
                                 'is a massless node between tyre and suspension)')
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
            body_inertia_kg_m2=body.pitch_inertia_kg_m2,
            cg_to_front_axle_m=body.cg_to_front_axle_m,
            cg_to_rear_axle_m=body.cg_to_rear_axle_m,
            pole_height_m=params.pole_height_m,
            front_tyre_stiffness_n_m=2.0 * params.front_tyre_stiffness_n_m,
            rear_tyre_stiffness_n_m=2.0 * params.rear_tyre_stiffness_n_m,
            front_tyre_damping_n_s_m=2.0 * tyre_damping_n_s_m,
            rear_tyre_damping_n_s_m=2.0 * tyre_damping_n_s_m,
            tyre_dynamics=bool(tyre_dynamics),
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
        row[X.Bf] = self.front_radius_m
        row[X.F] = -self.front_wheel_inertia_kg_m2 * self.front_spin_per_force
        return row

    def rear_wheel_torque_row(self) -> np.ndarray:
        """Row r with M_r = r . x (kN m): M_r = R_r B_r - I_r w_r'."""
        row = np.zeros(N_STATES)
        row[X.F] = self.rear_radius_m - self.rear_wheel_inertia_kg_m2 * self.rear_spin_per_force
        row[X.Bf] = -self.rear_radius_m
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
                row[X.Mbf] = -1.0
        elif self.body_brakes:
            row[X.Mbf] = 1.0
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
        row[X.F] += self.q_rear_m
        row[X.Bf] += self.q_front_m - self.q_rear_m
        row[X.F] += (-self.rear_wheel_inertia_kg_m2 * self.rear_spin_per_force
                     + (self.wheelbase_m / self.pole_distance_m - 1.0)
                     * self.front_wheel_inertia_kg_m2 * self.front_spin_per_force)
        return row

    def front_arm_force_row(self) -> np.ndarray:
        """
        Row r with F_zf = r . x (kN), the vertical force of the front arm at the pole A.

        The arm's moment balance about the front wheel centre (Eqs. 5, 15 with the wheel's
        spin inertia): F_zf = (h_sf B_f - M_pitch - I_f w_f') / l_sf, M_pitch the driveline
        reaction that pitches the body (M_f' for independent suspensions, 0 for a suspended
        rigid axle: the share of M_f' in Q, ``q_driveline``, is l / l_sf or 0).
        """
        row = -self.q_driveline * self.pole_distance_m / self.wheelbase_m \
            * self.driveline_torque_row()
        row[X.Bf] += self.pole_height_m
        row[X.F] -= self.front_wheel_inertia_kg_m2 * self.front_spin_per_force
        return row / self.pole_distance_m

    def _compliant_rhs(self, y: Sequence[float], actuator_n: float, arm_n: float,
                       moment_nm: float) -> list[float]:
        """
        Return the derivative of the pitch block y = (phi, phi', z_r, z_r', z_f), SI.

        Compliant tyres, as the simulator's body (``sim/tractor.py``): the body (mass m,
        inertia J about G) pitches by phi and heaves on the rear tyres (both: stiffness
        k_tr, damping c_tr; compression z_r, the rear axle O moving down) and on the front
        suspension (k_f, r_f, actuator force F_a), which acts on the front wheel centre, a
        massless node on the front tyres (k_tf, c_tf; compression z_f)::

            s = z_r + l phi - z_f                            suspension compression
            (r_f + c_tf) z_f' = r_f (z_r' + l phi') + k_f s + F_a + F_zf - k_tf z_f
            F_f = k_f s + r_f s' + F_a,   dZ_r = k_tr z_r + c_tr z_r'
            J phi'' = P_G + l_r dZ_r - l_f F_f
            m (z_r'' + l_r phi'') = -(dZ_r + F_f + F_zf)

        with F_zf the arm's vertical force (:meth:`front_arm_force_row`, ``arm_n``) and
        P_G = Q + l_r F_zf the braking forces' moment about G (``moment_nm``, N m; Q of
        Eq. 25 with wheel inertia, :meth:`pitch_moment_row`). With rigid tyres (z = 0) the
        two balances give J_O phi'' + r_f l^2 phi' + k_f l^2 phi = Q - l F_a (Eq. 25); the
        steady state is phi = (Q - l F_a) / (k_f l^2) + (z_f - z_r) / l with the static
        load transfer dZ_f = -dZ_r = Q / l + F_zf on the tyres: the tyre pitch
        dZ_f (1/k_tf + 1/k_tr) / l, which is Eq. (39)'s where l_f = l k_tr / (k_tf + k_tr)
        (the shipped tractor, ``config/paper_tractor.yaml``).
        """
        phi, dphi, z_r, dz_r, z_f = y
        k, c, l_len = self.pitch_stiffness_nm_rad / self.wheelbase_m ** 2, \
            self.pitch_damping_nms_rad / self.wheelbase_m ** 2, self.wheelbase_m
        l_f, l_r = self.cg_to_front_axle_m, self.cg_to_rear_axle_m
        squeeze = z_r + l_len * phi - z_f
        dz_f = ((c * (dz_r + l_len * dphi) + k * squeeze + actuator_n + arm_n
                 - self.front_tyre_stiffness_n_m * z_f)
                / (c + self.front_tyre_damping_n_s_m))
        spring = k * squeeze + c * (dz_r + l_len * dphi - dz_f) + actuator_n
        rear = self.rear_tyre_stiffness_n_m * z_r + self.rear_tyre_damping_n_s_m * dz_r
        phi_dd = (moment_nm + l_r * rear - l_f * spring) / self.body_inertia_kg_m2
        z_r_dd = -(rear + spring + arm_n) / self.mass_kg - l_r * phi_dd
        return [dphi, phi_dd, dz_r, z_r_dd, dz_f]

    def _compliant_inputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the block's SI rate per N of F_a, per N of F_zf and per N m of P_G."""
        rhs, zero = self._compliant_rhs, (0.0,) * 5
        return (np.array(rhs(zero, 1.0, 0.0, 0.0)), np.array(rhs(zero, 0.0, 1.0, 0.0)),
                np.array(rhs(zero, 0.0, 0.0, 1.0)))

    def pitch_block(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return (A, B_x, b_a) of the pitch block, internal units: y' = A y + B_x x + b_a F_a.

        y = x[PITCH_BLOCK] (mrad, mrad/s, mm, mm/s, mm); B_x (5 x N_STATES) the braking
        forces' drive (zero on the block's own columns), b_a per newton of actuator force.
        Compliant tyres: :meth:`_compliant_rhs` (linear, so its columns are its values at
        the unit vectors). Rigid tyres: Eq. (25) about O, J_O phi'' + r_f l^2 phi' +
        k_f l^2 phi = Q - l F_a; the tyre rows are zero (the deflections stay constant).
        """
        scale = _BLOCK_SCALE
        q_row = self.pitch_moment_row() * KN                # N m per internal unit of x
        if self.tyre_dynamics:
            rhs = self._compliant_rhs
            a = np.array([rhs(unit, 0.0, 0.0, 0.0) for unit in np.eye(5)]).T
            b_a, arm, moment = self._compliant_inputs()
            arm_row = self.front_arm_force_row() * KN
            b_x = (np.outer(arm, arm_row)
                   + np.outer(moment, q_row + self.cg_to_rear_axle_m * arm_row))
        else:
            j = self.inertia_kg_m2
            a = np.zeros((5, 5))
            a[0, 1] = 1.0
            a[1, 0] = -self.pitch_stiffness_nm_rad / j
            a[1, 1] = -self.pitch_damping_nms_rad / j
            b_a = np.array([0.0, -self.wheelbase_m / j, 0.0, 0.0, 0.0])
            b_x = np.outer([0.0, 1.0 / j, 0.0, 0.0, 0.0], q_row)
        a = a * scale[None, :] / scale[:, None]
        return a, b_x / scale[:, None], b_a / scale

    def spin_reaction_drive(self) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the pitch block's rate per rad/s^2 of extra front and of extra rear wheel spin.

        Internal units per s per rad/s^2. The block's drive takes the wheels' spin
        accelerations as rolling ones, w' = v'/R (in ``pitch_moment_row`` and
        ``front_arm_force_row``); while the slip builds up the wheels decelerate faster by
        dw' = v kappa' / R, and their reaction adds dQ = -I_r dw_r' + (l/l_sf - 1) I_f dw_f'
        + q_d dM_f' to Q and dF_zf = -(I_f dw_f' + q_d l_sf / l dM_f') / l_sf to the arm's
        force (P_G = Q + l_r F_zf), dM_f' = -tau_f I_f dw_f' the driveline's share in 4x4
        (Eq. 20 with wheel inertia; q_d = ``q_driveline``).
        Zero with rigid tyres (that path leaves it to the pitch model's error).
        """
        if not self.tyre_dynamics:
            return np.zeros(5), np.zeros(5)
        _, arm, moment = (column / _BLOCK_SCALE for column in self._compliant_inputs())
        inertia_f = self.front_wheel_inertia_kg_m2
        d_mf = -self.front_hub_ratio * inertia_f if self.four_by_four else 0.0
        d_arm_f = -(inertia_f + self.q_driveline * self.pole_distance_m / self.wheelbase_m
                    * d_mf) / self.pole_distance_m
        d_q_f = ((self.wheelbase_m / self.pole_distance_m - 1.0) * inertia_f
                 + self.q_driveline * d_mf)
        front = arm * d_arm_f + moment * (d_q_f + self.cg_to_rear_axle_m * d_arm_f)
        rear = moment * -self.rear_wheel_inertia_kg_m2
        return front, rear

    def spin_reaction_rates(self, x: Sequence[float]) -> tuple[float, float]:
        """
        Return the extra spin accelerations (dw_f', dw_r') of a slip build-up, rad/s^2.

        dw' = v kappa' / R with the linear slip-force relation kappa = -c g B / F_z (g the load
        factor, :func:`slip_load_factor`, held at the current load) and B' from
        F' = ``x[Fd]``: in 4x4 the geared wheels share one slip change, kappa' = -F' /
        (F_zf / c_f + F_zr / c_r), and dw_f' = c dw_r' (c the kinematic coupling); in 4x2
        each axle takes its share of F' (the nominal split s_0): kappa_f' = -c_f s_0 F' / F_zf.
        """
        load_f, load_r = axle_loads_n(self, x[X.F])
        c_f = max(x[X.cf], 0.0) * slip_load_factor(self, True, load_f)
        c_r = max(x[X.cr], 0.0) * slip_load_factor(self, False, load_r)
        rate = x[X.Fd] * KN
        speed = max(x[X.v], 0.0)
        if self.four_by_four:
            stiffness = (load_f / c_f if c_f > 0.0 else math.inf) + (
                load_r / c_r if c_r > 0.0 else math.inf)
            rear = -speed * rate / stiffness / self.rear_radius_m
            return self.front_spin_per_force / self.rear_spin_per_force * rear, rear
        share = self.nominal_front_share
        return (-speed * c_f * share * rate / load_f / self.front_radius_m,
                -speed * c_r * (1.0 - share) * rate / load_r / self.rear_radius_m)

    def change_front_share(self, x: Sequence[float]) -> tuple[float, float, float]:
        """
        Return the front share s = dB_f/dF of a change of the total force, ds/dc_f, ds/dc_r.

        4x2: the nominal (brake) split s_0, which the compliances do not move. 4x4: the
        geared wheels keep their slip difference, d(u_f B_f) = d(u_r B_r), with u = c g / F_z
        the slip per newton of an axle's force (kappa = -u B; g the load factor of
        :func:`slip_load_factor`) and the load transfer T = dF_zf/dF = -dF_zr/dF, which
        changes u by du/dF_z = -p u / F_z:

            s = (u_r (1 + a_r) + u_f a_f) / (u_f + u_r),  a_f = p_f T B_f / F_zf,
                                                          a_r = p_r T B_r / F_zr

        ds/dc_f = u_r (a_f - 1 - a_r) / (u_f + u_r)^2 u_f / c_f, ds/dc_r = u_f (1 + a_r -
        a_f) / (u_f + u_r)^2 u_r / c_r (the loads held). The paper tractor with tyres of
        ratio 1.5 growing as F_z^0.8 / F_z^0.65: 0.55 at rest to 0.87 at -0.5 g, where the
        total's share is 0.71; the constant s_0 of 4x4 is 0.576.
        """
        if not self.four_by_four:
            return self.nominal_front_share, 0.0, 0.0
        load_f, load_r = axle_loads_n(self, x[X.F])
        c_f, c_r = max(x[X.cf], 1e-6), max(x[X.cr], 1e-6)
        u_f = c_f * slip_load_factor(self, True, load_f) / load_f
        u_r = c_r * slip_load_factor(self, False, load_r) / load_r
        b_f = x[X.Bf] * KN
        a_f = self.slip_load_exponent_front * self.load_transfer * b_f / load_f
        a_r = self.slip_load_exponent_rear * self.load_transfer * (x[X.F] * KN - b_f) / load_r
        total = u_f + u_r
        share = (u_r * (1.0 + a_r) + u_f * a_f) / total
        if not 0.0 <= share <= 1.0:
            return min(max(share, 0.0), 1.0), 0.0, 0.0
        return (share, u_r * (a_f - 1.0 - a_r) / total ** 2 * u_f / c_f,
                u_f * (1.0 + a_r - a_f) / total ** 2 * u_r / c_r)

    def spin_reaction_response(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the pitch block after ``dt_s`` from rest per rad/s^2 of held front, rear dw'.

        The zero-order hold of :meth:`spin_reaction_drive`: (int_0^dt exp(A s) ds) g.
        """
        a, _, _ = self.pitch_block()
        m = np.zeros((10, 10))
        m[:5, :5] = a
        m[:5, 5:] = np.eye(5)
        hold = expm(m * dt_s)[:5, 5:]
        front, rear = self.spin_reaction_drive()
        return hold @ front, hold @ rear

    def suspension_force_response(self, dt_s: float) -> np.ndarray:
        """
        Return the pitch block's response after ``dt_s`` from rest per N of actuator force.

        Internal units per N (mrad, mrad/s, mm, mm/s, mm): the zero-order-hold input response
        of :meth:`pitch_block`, the last column of exp([[A, b_a], [0, 0]] dt). Nothing else
        of the state depends on the block, so the block suffices.
        """
        a, _, b_a = self.pitch_block()
        m = np.zeros((6, 6))
        m[:5, :5] = a
        m[:5, 5] = b_a
        return expm(m * dt_s)[:5, 5]

    def continuous(self) -> np.ndarray:
        """
        Return A of x' = A x + w (w white noise of the filter's PSDs).

        v' = -F/m; F'' = white jerk; B_f' = share_0 F' + white (the front force follows the
        total at the nominal brake split plus a random walk; in 4x4 the estimator adds the
        rest of the share of :meth:`change_front_share` to the mean and to Phi); pitch: the
        block of
        :meth:`pitch_block` (the tyres' springs with the suspension, or Eq. 25 with rigid
        tyres), driven by the forces (an actuator's F_a enters as a known input,
        :meth:`suspension_force_response`); biases, gains and compliances are random walks.
        """
        a = np.zeros((N_STATES, N_STATES))
        a[X.v, X.F] = -KN / self.mass_kg
        a[X.F, X.Fd] = 1.0
        a[X.Bf, X.Fd] = self.nominal_front_share
        block, drive, _ = self.pitch_block()
        rows = list(PITCH_BLOCK)
        a[rows] += drive
        a[np.ix_(rows, rows)] += block
        # Strapdown pitch: th' = gyro - b_g (the gyro enters as the input, see gyro_input).
        a[X.th, X.bg] = -1.0
        return a


def slip_load_factor(model: VehicleModel, front: bool, load_n: float) -> float:
    """
    Factor g = (F_z / F_z0)^(1 - p) of an axle's slip compliance at the load ``load_n``.

    The slip stiffness C = F_z0 (F_z / F_z0)^p / c grows with the load as F_z^p (p = 1: in
    proportion; brush and Magic Formula tyres about 0.6-0.9, Pacejka 2002, Sections 3.2 and
    4.3.2), F_z0 the static axle load, c the compliance state at it: the slip is
    kappa = -c g B / F_z. d(g / F_z)/dF_z = -p g / F_z^2.
    """
    if front:
        exponent, static = model.slip_load_exponent_front, model.static_load_front_n
    else:
        exponent, static = model.slip_load_exponent_rear, model.static_load_rear_n
    return 1.0 if exponent == 1.0 else (load_n / static) ** (1.0 - exponent)


def axle_loads_n(model: VehicleModel, total_kn: float) -> tuple[float, float]:
    """
    Front and rear vertical axle loads with the longitudinal load transfer, N.

    The transfer is (F h + I_f |w_f'| + I_r |w_r'|) / l: the braking force at the centre of
    gravity height plus the reaction of the wheels' spin deceleration.
    """
    transfer = model.load_transfer * total_kn * KN
    return (max(model.static_load_front_n + transfer, 0.05 * model.static_load_front_n),
            max(model.static_load_rear_n - transfer, 0.05 * model.static_load_rear_n))
