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
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from tractor_pitch_ros.core.antidive import AxleForces
from tractor_pitch_ros.core.params import GRAVITY_M_S2, TractorParams
from tractor_pitch_ros.core.pitch import pitch_moment_nm, pitch_stiffness_nm_per_rad, \
    tyre_pitch_rad
from tractor_pitch_ros.core.state import KN, MRAD, N_STATES, X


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

    def suspension_force_response(self, dt_s: float) -> tuple[float, float]:
        """
        (phi, phi') after ``dt_s`` from rest per newton of actuator force F_a held over it.

        mrad and mrad/s per N: the zero-order-hold input response of J phi'' + r_f l^2 phi'
        + k_f l^2 phi = Q - l F_a (Eq. 25 with an active suspension, J about O), the matrix
        exponential of [[A, b], [0, 0]] dt with A the pitch block of :meth:`continuous` and
        b = (0, -l / J). Nothing else of the state depends on phi, so the block suffices.
        """
        j = self.inertia_kg_m2
        m = np.zeros((3, 3))
        m[0, 1] = 1.0
        m[1, 0] = -self.pitch_stiffness_nm_rad / j
        m[1, 1] = -self.pitch_damping_nms_rad / j
        m[1, 2] = -self.wheelbase_m / j / MRAD
        e = expm(m * dt_s)
        return float(e[0, 2]), float(e[1, 2])

    def continuous(self) -> np.ndarray:
        """
        Return A of x' = A x + w (w white noise of the filter's PSDs).

        v' = -F/m; F'' = white jerk; B_f' = share_0 F' + white (the front force follows the
        total at the nominal brake split plus a random walk); pitch: J phi'' + r_f l^2 phi' +
        k_f l^2 phi = Q (Eq. 25; an actuator's - l F_a enters as a known input,
        :meth:`suspension_force_response`); biases, gains and compliances are random walks.
        """
        a = np.zeros((N_STATES, N_STATES))
        a[X.v, X.F] = -KN / self.mass_kg
        a[X.F, X.Fd] = 1.0
        a[X.Bf, X.Fd] = self.nominal_front_share
        a[X.phi, X.dphi] = 1.0
        a[X.dphi, X.phi] = -self.pitch_stiffness_nm_rad / self.inertia_kg_m2
        a[X.dphi, X.dphi] = -self.pitch_damping_nms_rad / self.inertia_kg_m2
        # Q in kN m -> N m, divided by J, in mrad/s^2.
        a[X.dphi] += self.pitch_moment_row() * KN / self.inertia_kg_m2 / MRAD
        # Strapdown pitch: th' = gyro - b_g (the gyro enters as the input, see gyro_input).
        a[X.th, X.bg] = -1.0
        return a


def axle_loads_n(model: VehicleModel, total_kn: float) -> tuple[float, float]:
    """
    Front and rear vertical axle loads with the longitudinal load transfer, N.

    The transfer is (F h + I_f |w_f'| + I_r |w_r'|) / l: the braking force at the centre of
    gravity height plus the reaction of the wheels' spin deceleration.
    """
    transfer = model.load_transfer * total_kn * KN
    return (max(model.static_load_front_n + transfer, 0.05 * model.static_load_front_n),
            max(model.static_load_rear_n - transfer, 0.05 * model.static_load_rear_n))
