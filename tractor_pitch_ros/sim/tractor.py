"""
In-plane truth model of a farm tractor with a suspended front axle.

The paper's Section 2 model (body pitching about the rear axle O, front suspension spring-
damper k_f, r_f of Eq. 6 acting between front wheel centre and body, virtual arm to the
longitudinal pole A at (l_sf, h_sf)) extended with what the paper's multibody model had
(Appendix 2): longitudinal dynamics, wheel spin with rotational inertias, a driveline without
centre differential, tyres with Magic-Formula force, relaxation and load (vertical load
transfer), and tyre radial compliance. Signs: B_f, B_r > 0 oppose the motion (paper); pitch
phi > 0 nose down; torques M at the brakes are braking-positive axle totals.

State ``y`` (SI)::

    0 x       distance travelled               7  B_r    rear axle braking force
    1 v       forward speed                    8  phi    body pitch (absolute)
    2 w_f     front wheel spin                 9  phi'   pitch rate
    3 w_r     rear wheel spin                  10 d_r    rear tyre compression (O down)
    4 th_f    front wheel angle                11 d_r'
    5 th_r    rear wheel angle                 12 d_f    front tyre compression
    6 B_f     front axle braking force

Driveline. 4x2: the front wheels roll free of the driveline, I_f w_f' = R_f B_f - (M_hub +
M_body)/tau_f, and the rear ones carry the rear brakes and the drive torque. 4x4 (no centre
differential, Section 3.2): the axles are rigidly geared, w_f = c w_r with
c = lead R_r / R_f (the kinematic lead of Table 1 is the ratio of the wheels' peripheral
speeds, equivalent to the front/rear gear ratio with the hub ratios), so one spin equation
with the inertia I_r + c^2 I_f holds for both axles and the driveline torque reaching the
front hub input follows from the front wheel's own balance (Eq. 20 with wheel inertia)::

    M_f' = tau_f (R_f B_f - M_hub / tau_f - I_f w_f')

A lossless rigid coupling is well posed here because the tyre forces are states (relaxation),
so no driveline compliance is needed. With
``SimParams.driveline_torsional_stiffness_n_m_rad`` k_t > 0 the axles are coupled by a
torsional spring-damper instead (k_t, d_t referred to the front wheels), each spin has its
own equation, and the driveline torque is that of the spring::

    T_c = k_t (th_f - c th_r) + d_t (w_f - c w_r),     M_f' = tau_f T_c (+ M_body)
    I_f w_f' = R_f B_f - M_hub / tau_f - T_c,           I_r w_r' = R_r B_r + ... + c T_c

(the rear gets c T_c: power balance); the steady twist carries the circulating torque of
the lead, and in a steady manoeuvre the twist is constant, so the split is the rigid one.
Front brakes sit on the hubs ahead of the planetary reduction (M_hub), on the body (M_body,
part of the driveline torque M_f'), or are absent (rear: the front braking reaches the front
wheels only through the driveline in 4x4).

Body (Newton-Euler about the centre of gravity G, linear geometry, variations from the static
equilibrium as in the paper). The massless front wheel and arm transmit to the body the
spring-damper force F_f at the wheel centre, the arm force (F_xf = -B_f, F_zf) at the pole
A and, for independent suspensions, the driveline reaction M_f' (a suspended rigid axle keeps
it: end of Section 5). The arm's moment balance about the wheel centre gives (Eqs. 5, 15
with wheel inertia)::

    F_zf = (h_sf B_f - M_body - I_f w_f') / l_sf,      M_body = M_f' (independent) or 0

and the body's pitch about G::

    J phi'' = (h - R_r) B_r + l_r dZ_r + M_r - l_f F_f - (h_sf - h) B_f - (l_f - l_sf) F_zf
              + M_body,                 M_r = R_r B_r - I_r w_r'   (rear wheel reaction)

With rigid tyres O stays on the ground and the vertical balance gives dZ_r = -m l_r phi'' -
F_f - F_zf, so (J + m l_r^2) phi'' + l F_f = Q - I_f w_f' - I_r w_r' + (l/l_sf) I_f w_f'
with Q the paper's pitch moment of Eqs. (9), (17), (25): massless wheels make it Eq. (25)
exactly. With compliant tyres (stiffness k_t and damping c_t per tyre, two per axle) the rear
tyres carry dZ_r = 2 (k_tr d_r + c_tr d_r'), the front wheel centre is a massless node between
tyre and suspension (suspension compression s = d_r + l phi - d_f), and the body heaves:
m (d_r'' + l_r phi'') = -(dZ_r + F_f + F_zf). Vertical loads are F_z = F_z,static + dZ.

Active front suspension (issue #14): an actuator force F_a (positive lifts the body's front)
in parallel with the spring-damper adds to F_f everywhere F_f acts (body, front wheel node),
so the rigid-tyre pitch equation above reads (J + m l_r^2) phi'' + l F_f = Q - l F_a - ...
with F_f the spring-damper's force: the pitch moment about O is Q - l F_a. The actuator's
own dynamics are :mod:`tractor_pitch_ros.sim.actuator`. F_a = 0 leaves every
output unchanged.

Longitudinal: m v' = -(B_f + B_r) (no rolling resistance or drag, as the paper's validation
model, Section 4). Tyres: slip k = (w R_e - v)/|v| with the true effective rolling radius
R_e, braking force relaxing to -2 F_x(k, F_z / 2) with time constant sigma/|v|, regular at
rest (:mod:`tractor_pitch_ros.sim.tyres`: the states B_f, B_r are the relaxing forces; the
forces on the road add the low-speed damping, ``B_f_n``, ``B_r_n`` of :data:`AUX_NAMES`).
The front tyres' slip stiffness per unit load is the rear ones' times
``SimParams.front_rear_slip_stiffness_ratio`` (1: one tyre model on both axles), and each
axle's may change with the load at its own rate, its p_k
(``SimParams.slip_stiffness_load_sensitivity``; default the surface preset's on both).
Brakes are dry friction with static friction (:func:`_brake_share`): the tractor stops and
stays at rest with its brakes on, and pulls away when they are released under drive torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.params import GRAVITY_M_S2, TractorParams
from tractor_pitch_ros.core.fields import num, validate
from tractor_pitch_ros.sim.tyres import (
    ASPHALT, ROLLING_RADIUS_DEFLECTION_SHARE, TyreParams, axle_braking_force_rate_n_s,
    effective_rolling_radius_m, low_speed_damping_n_s_m)

STATE_NAMES = ('x', 'v', 'w_f', 'w_r', 'th_f', 'th_r', 'B_f', 'B_r', 'phi', 'phi_rate',
               'd_r', 'd_r_rate', 'd_f')
"""Names of the state vector entries, in order."""

STANDSTILL_M_S = 0.1
"""Below this speed the tractor is at rest, m/s: its slip ratio (and line) are undefined."""

AUX_NAMES = ('mf_prime_nm', 'mbrk_nm', 'load_front_n', 'load_rear_n', 'slip_front',
             'slip_rear', 'accel_x_m_s2', 'accel_up_m_s2', 'front_wheel_torque_nm',
             'rear_wheel_torque_nm', 'w_f_rate', 'w_r_rate', 'B_f_n', 'B_r_n')
"""Signals the model evaluates alongside the derivatives (axle totals, braking-positive
torques on the wheels: ``front_wheel_torque_nm`` is M_f of Eq. 20)."""

# Brakes stick (static friction) while the spin is within this band, rad/s, and a held spin
# decays with this time constant, s (Karnopp's stick-slip model for fixed-step integration).
_STICK_RAD_S = 0.1
_STICK_TIME_S = 0.02


@dataclass(frozen=True)
class SimParams:
    """Simulator-only parameters (the vehicle itself is :class:`TractorParams`)."""

    front_tyre_damping_n_s_m: float = num(3000.0, 'N s/m', 'radial damping of one front tyre',
                                          0.0, 1.0e7)
    rear_tyre_damping_n_s_m: float = num(3000.0, 'N s/m', 'radial damping of one rear tyre',
                                         0.0, 1.0e7)
    front_rolling_radius_scale: float = num(1.0, '1', 'true effective rolling radius of the '
                                            'front tyres over the configured R_f', 0.5, 1.5)
    rear_rolling_radius_scale: float = num(1.0, '1', 'true effective rolling radius of the '
                                           'rear tyres over the configured R_r', 0.5, 1.5)
    slip_stiffness_variation: float = num(0.0, '1', 'relative amplitude (rms) of the slip '
                                          'stiffness variation along the path (field soil)',
                                          0.0, 0.5)
    front_rear_slip_stiffness_ratio: float = num(
        1.0, '1', 'slip stiffness per unit load of the front tyres over that of the rear '
        'tyres (the front tyres\' K_x/F_z is the surface preset\'s times this; 1: one tyre '
        'model on both axles)', 0.05, 20.0)
    slip_stiffness_wavelength_m: float = num(8.0, 'm', 'longest wavelength of the slip '
                                             'stiffness variation along the path', 0.0, 1.0e4,
                                             low_open=True)
    slip_stiffness_load_sensitivity: tuple[float, ...] = field(default=(), metadata={
        'unit': '1', 'doc': 'front and rear p_k, the relative change of K_x/F_z per unit '
        'relative load change (:class:`~tractor_pitch_ros.sim.tyres.TyreParams`); empty: '
        'the surface preset\'s on both axles'})
    rolling_radius_deflection_share: float = num(
        ROLLING_RADIUS_DEFLECTION_SHARE, '1', 'share of a tyre\'s extra radial deflection '
        'by which its effective rolling radius shrinks (Pacejka 2002, Section 8.2; 0: '
        'constant rolling radii, as the blind truth has them)', 0.0, 1.0)
    driveline_torsional_stiffness_n_m_rad: float = num(
        0.0, 'N m/rad', 'torsional stiffness of the 4x4 driveline between the axles, referred '
        'to the front wheels (0: the axles rigidly geared)', 0.0, 1.0e9)
    driveline_torsional_damping_n_m_s_rad: float = num(
        1500.0, 'N m s/rad', 'torsional damping of a compliant 4x4 driveline, referred to the '
        'front wheels', 0.0, 1.0e7)
    rigid_tyres: bool = field(default=False, metadata={
        'unit': '', 'doc': 'rigid tyres (the paper\'s Section 2 hypothesis) instead of '
        'radially compliant ones'})
    variation_phases_rad: tuple[float, ...] = field(default=(0.0, 2.1, 4.2), metadata={
        'unit': 'rad', 'doc': 'phases of the three harmonics of the slip stiffness variation '
        '(drawn per run from the seed)'})

    def __post_init__(self) -> None:
        """Validate the numeric fields; compliant tyres need some damping at the front node."""
        validate(self, qualify=True)
        if len(self.variation_phases_rad) != 3:
            raise ParameterError('SimParams.variation_phases_rad must hold 3 phases')
        if len(self.slip_stiffness_load_sensitivity) not in (0, 2):
            raise ParameterError('SimParams.slip_stiffness_load_sensitivity must hold the '
                                 'front and the rear p_k, or nothing (the preset\'s)')
        for p_k in self.slip_stiffness_load_sensitivity:
            try:
                replace(ASPHALT, slip_stiffness_load_sensitivity=p_k)
            except ParameterError as err:
                raise ParameterError(f'SimParams.slip_stiffness_load_sensitivity: {err}') \
                    from err


class TractorModel:
    """Right-hand side of the truth model for one tractor, driveline and tyre set."""

    def __init__(self, params: TractorParams, sim: SimParams | None = None,
                 tyre: TyreParams = ASPHALT) -> None:
        """Precompute the constants of ``params`` (body with any implement) and ``sim``."""
        sim = SimParams() if sim is None else sim
        if (not sim.rigid_tyres and sim.front_tyre_damping_n_s_m == 0.0
                and params.front_suspension_damping_n_s_m == 0.0):
            raise ParameterError('compliant tyres need front_tyre_damping_n_s_m > 0 or '
                                 'front_suspension_damping_n_s_m > 0 (the massless front wheel '
                                 'node between tyre and suspension)')
        for name in ('front_wheel_inertia_kg_m2', 'rear_wheel_inertia_kg_m2'):
            if getattr(params, name) <= 0.0:
                raise ParameterError(f'{name} = {getattr(params, name)}: the simulator '
                                     f'integrates the wheel spin and needs it > 0')
        body = params.body()
        self.params, self.sim, self.tyre = params, sim, tyre
        sensitivity = sim.slip_stiffness_load_sensitivity
        self.tyre_f, self.tyre_r = ((replace(tyre, slip_stiffness_load_sensitivity=p)
                                     for p in sensitivity) if sensitivity else (tyre, tyre))
        self.m, self.j, self.h = body.mass_kg, body.pitch_inertia_kg_m2, body.cg_height_m
        self.l_f, self.l_r = body.cg_to_front_axle_m, body.cg_to_rear_axle_m
        self.wheelbase = params.wheelbase_m
        self.r_f, self.r_r = params.front_wheel_radius_m, params.rear_wheel_radius_m
        self.re_f = self.r_f * sim.front_rolling_radius_scale
        self.re_r = self.r_r * sim.rear_rolling_radius_scale
        self.tau_f, self.tau_r = params.front_hub_ratio, params.rear_hub_ratio
        self.l_sf, self.h_sf = params.pole_distance_m, params.pole_height_m
        self.k_f = params.front_suspension_stiffness_n_m
        self.c_f = params.front_suspension_damping_n_s_m
        self.k_tf2 = 2.0 * params.front_tyre_stiffness_n_m
        self.k_tr2 = 2.0 * params.rear_tyre_stiffness_n_m
        self.c_tf2 = 2.0 * sim.front_tyre_damping_n_s_m
        self.c_tr2 = 2.0 * sim.rear_tyre_damping_n_s_m
        self.i_f = 2.0 * params.front_wheel_inertia_kg_m2
        self.i_r = 2.0 * params.rear_wheel_inertia_kg_m2
        self.four_wd = params.driveline == '4x4'
        self.k_twist = sim.driveline_torsional_stiffness_n_m_rad if self.four_wd else 0.0
        self.c_twist = sim.driveline_torsional_damping_n_m_s_rad
        self.coupling = params.front_wheel_lead * self.r_r / self.r_f
        self.i_eq = self.i_r + self.coupling ** 2 * self.i_f
        self.independent = params.suspension_type == 'independent'
        self.rigid = sim.rigid_tyres
        self.fz_f0 = self.m * GRAVITY_M_S2 * self.l_r / self.wheelbase
        self.fz_r0 = self.m * GRAVITY_M_S2 * self.l_f / self.wheelbase
        self.j_o = self.j + self.m * self.l_r ** 2
        self.variation = sim.slip_stiffness_variation
        lam = sim.slip_stiffness_wavelength_m
        self.wavenumbers = (2 * math.pi / lam, 2 * math.pi * 1.7 / lam, 2 * math.pi * 2.9 / lam)
        self.phases = sim.variation_phases_rad
        self.front_stiffness_ratio = sim.front_rear_slip_stiffness_ratio
        self.radius_share = sim.rolling_radius_deflection_share
        self.brake_location = params.brake_location
        self._const = self._constants()

    @property
    def effective_mass_kg(self) -> float:
        """Mass plus the wheels' spin inertia referred to the ground, kg (brake sizing)."""
        return self.m + self.i_f / self.r_f ** 2 + self.i_r / self.r_r ** 2

    def split_front_brake(self, front_nm: float) -> tuple[float, float]:
        """(M_hub, M_body) of a front brake torque for the configured brake location."""
        if self.brake_location == 'hub':
            return front_nm, 0.0
        if self.brake_location == 'body':
            return 0.0, front_nm
        return 0.0, 0.0

    def stiffness_scale(self, x_m: float) -> float:
        """Slip stiffness factor at distance ``x_m`` (1 on a uniform surface)."""
        if self.variation == 0.0:
            return 1.0
        k1, k2, k3 = self.wavenumbers
        p1, p2, p3 = self.phases
        wave = math.sin(k1 * x_m + p1) + math.sin(k2 * x_m + p2) + math.sin(k3 * x_m + p3)
        return max(0.2, 1.0 + self.variation * wave * math.sqrt(2.0 / 3.0))

    def _constants(self) -> tuple[float, ...]:
        """Every constant the right-hand side needs, in one tuple (one lookup per call)."""
        return (self.tau_f, self.tau_r, self.r_f, self.r_r, self.coupling, self.i_eq, self.i_f,
                self.i_r, self.wheelbase, self.l_sf, self.h, self.h_sf, self.k_f, self.c_f,
                self.k_tf2, self.k_tr2, self.c_tf2, self.c_tr2, self.j, self.j_o, self.m,
                self.l_f, self.l_r, self.fz_f0, self.fz_r0, self.re_f, self.re_r)

    def derivatives(self, y: Sequence[float], m_hub: float, m_body: float, m_rear: float,
                    m_drive: float, actuator_n: float = 0.0
                    ) -> tuple[list[float], tuple[float, ...]]:
        """
        State derivative and the auxiliary signals of :data:`AUX_NAMES`.

        ``m_hub``, ``m_body``: front brake torque at the hub inputs or on the body; ``m_rear``:
        rear brake torque; ``m_drive``: drive torque at the rear hub inputs (all axle totals,
        N m, at the brakes, ahead of the hub reductions). ``actuator_n``: force F_a of an
        active front suspension's actuator in parallel with the spring-damper, N, positive
        lifting the body's front (it adds to the suspension force F_f, so the pitch moment
        about O becomes Q - l F_a).
        """
        x, v, w_f, w_r, th_f, th_r, bs_f, bs_r, phi, dphi, d_r, dd_r, d_f = y
        (tau_f, tau_r, r_f, r_r, c, i_eq, i_f, i_r, wb, l_sf, h, h_sf, k_f, c_f, k_tf2, k_tr2,
         c_tf2, c_tr2, j, j_o, m, l_f, l_r, fz_f0, fz_r0, re_f, re_r) = self._const
        tyre = self.tyre
        share = self.radius_share
        slip_velocity_f = w_f * effective_rolling_radius_m(re_f, d_f, share) - v
        slip_velocity_r = w_r * effective_rolling_radius_m(re_r, d_r, share) - v
        # The braking forces on the road: the relaxing states plus the low-speed damping.
        b_f = bs_f - low_speed_damping_n_s_m(tyre, v, fz_f0) * slip_velocity_f
        b_r = bs_r - low_speed_damping_n_s_m(tyre, v, fz_r0) * slip_velocity_r
        drive = m_drive / tau_r
        if self.four_wd and not self.k_twist:
            ext = r_r * b_r + c * r_f * b_f + drive
            held = _brake_share(w_r, ext, m_rear / tau_r + c * (m_hub + m_body) / tau_f)
            wd_r = (ext - held[1]) / i_eq - held[2]
            wd_f = c * wd_r
            hub, onbody = m_hub * held[0], m_body * held[0]
            mf_prime = tau_f * (r_f * b_f - hub / tau_f - i_f * wd_f)
        else:
            # Two spins: 4x2, or 4x4 through the compliant driveline's coupling torque T_c.
            coupling_nm = (self.k_twist * (th_f - c * th_r) + self.c_twist * (w_f - c * w_r)
                           if self.k_twist else 0.0)
            ext_f, ext_r = r_f * b_f - coupling_nm, r_r * b_r + drive + c * coupling_nm
            held_f = _brake_share(w_f, ext_f, (m_hub + m_body) / tau_f)
            held_r = _brake_share(w_r, ext_r, m_rear / tau_r)
            wd_f = (ext_f - held_f[1]) / i_f - held_f[2]
            wd_r = (ext_r - held_r[1]) / i_r - held_r[2]
            hub, onbody = m_hub * held_f[0], m_body * held_f[0]
            mf_prime = tau_f * coupling_nm + onbody
        m_f = r_f * b_f - i_f * wd_f
        m_r = r_r * b_r - i_r * wd_r
        m_pitch = mf_prime if self.independent else 0.0
        f_zf = (h_sf * b_f - m_pitch - i_f * wd_f) / l_sf
        if self.rigid:
            f_f = k_f * wb * phi + c_f * wb * dphi + actuator_n
            phidd = (h * (b_f + b_r) - r_r * b_r - h_sf * b_f + m_r + m_pitch
                     - wb * f_f - (wb - l_sf) * f_zf) / j_o
            dz_f = f_f + f_zf
            dz_r = -m * l_r * phidd - dz_f
            dd_f = 0.0
            drdd = 0.0
            accel_up = -l_r * phidd
        else:
            s = d_r + wb * phi - d_f
            dd_f = ((c_f * (dd_r + wb * dphi) + k_f * s + actuator_n + f_zf - k_tf2 * d_f)
                    / (c_f + c_tf2))
            f_f = k_f * s + actuator_n + c_f * (dd_r + wb * dphi - dd_f)
            dz_r = k_tr2 * d_r + c_tr2 * dd_r
            dz_f = f_f + f_zf
            phidd = ((h - r_r) * b_r + l_r * dz_r + m_r - l_f * f_f
                     - (h_sf - h) * b_f - (l_f - l_sf) * f_zf + m_pitch) / j
            accel_up = (dz_r + dz_f) / m
            drdd = -accel_up - l_r * phidd
        fz_f = fz_f0 + dz_f
        fz_r = fz_r0 + dz_r
        scale = self.stiffness_scale(x) if self.variation else 1.0
        accel_x = -(b_f + b_r) / m
        deriv = [v, accel_x, wd_f, wd_r, w_f, w_r,
                 axle_braking_force_rate_n_s(self.tyre_f, bs_f, slip_velocity_f, v, fz_f, fz_f0,
                                             scale * self.front_stiffness_ratio),
                 axle_braking_force_rate_n_s(self.tyre_r, bs_r, slip_velocity_r, v, fz_r, fz_r0,
                                             scale),
                 dphi, phidd, dd_r, drdd, dd_f]
        speed = abs(v)
        slip_f, slip_r = ((slip_velocity_f / speed, slip_velocity_r / speed)
                          if speed >= STANDSTILL_M_S else (math.nan, math.nan))
        aux = (mf_prime, hub, fz_f, fz_r, slip_f, slip_r, accel_x, accel_up, m_f, m_r,
               wd_f, wd_r, b_f, b_r)
        return deriv, aux

    def rk4_step(self, y: list[float], k1: list[float], u_start: Sequence[float],
                 u_mid: Sequence[float], u_end: Sequence[float], step_s: float,
                 actuator_n: float = 0.0) -> list[float]:
        """
        One classical Runge-Kutta step of ``step_s`` from ``y`` (whose derivative is ``k1``).

        ``u_start``, ``u_mid``, ``u_end``: the torques of :meth:`derivatives` at the step's
        start, middle and end; the actuator force ``actuator_n`` is held over the step.
        """
        f = self.derivatives
        h2 = 0.5 * step_s
        k2, _ = f([a + h2 * b for a, b in zip(y, k1)], *u_mid, actuator_n)
        k3, _ = f([a + h2 * b for a, b in zip(y, k2)], *u_mid, actuator_n)
        k4, _ = f([a + step_s * b for a, b in zip(y, k3)], *u_end, actuator_n)
        h6 = step_s / 6.0
        return [a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)]


def _brake_share(spin_rad_s: float, other_nm: float, capacity_nm: float
                 ) -> tuple[float, float, float]:
    """
    Dry friction brakes on one spin equation, with static friction (Karnopp's model).

    ``other_nm`` is every other torque on the spin, ``capacity_nm`` (>= 0) the brakes' full
    torque, both referred to the spin. Returns the share of its full torque each brake gives
    (-1..1, + opposing forward spin), that torque on the spin, and an extra spin deceleration:
    a sliding brake gives its full torque against the spin; a wheel inside the sticking band
    whose other torques the brakes can hold stays held (the brakes give exactly those torques
    and the residual spin decays with ``_STICK_TIME_S``); otherwise the brakes slip against
    the other torques.
    """
    if spin_rad_s >= _STICK_RAD_S:
        return 1.0, capacity_nm, 0.0
    if spin_rad_s <= -_STICK_RAD_S:
        return -1.0, -capacity_nm, 0.0
    if capacity_nm <= 0.0:
        return 0.0, 0.0, 0.0
    if abs(other_nm) <= capacity_nm:
        return other_nm / capacity_nm, other_nm, spin_rad_s / _STICK_TIME_S
    share = math.copysign(1.0, other_nm)
    return share, share * capacity_nm, 0.0
