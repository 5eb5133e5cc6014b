"""
Time-domain truth of the blind model, integrated with fixed-step RK4 at 2 kHz.

States: speed, wheel spins, compliant driveline, tyre transient slips, brakes, engine,
driver and pitch (suspension and tyres).

Sign conventions (paper): braking forces B_f, B_r and braking torques positive when they
oppose motion; wheel forces ``Fx`` and the coupling torque ``Tc`` positive driving; pitch
positive nose down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tractor_pitch_ros.validation.blind_truth.vehicle import (
    GRAVITY, Scenario, Tyre, Vehicle, brush_force)

DT = 0.0005
"""Integration step, s (2 kHz; the fastest mode, the driveline, is ~30 Hz)."""

DRIVELINE_STIFFNESS = 4.0e5
"""Torsional stiffness between front and rear wheels, referred to the front wheels, N m/rad."""
DRIVELINE_DAMPING = 1.5e3
"""Torsional damping of the same, N m s/rad."""
BRAKE_DEAD_TIME = 0.045
"""Hydraulic dead time from pedal to calliper, s."""
BRAKE_LAG_FRONT = 0.13
"""First-order lag of the front brake circuit (longer line to the hubs), s."""
BRAKE_LAG_REAR = 0.09
"""First-order lag of the rear brake circuit, s."""
BRAKE_LOCK_RAD_S = 0.3
"""Wheel speed below which the brake friction torque fades with the spin (tanh), rad/s."""
ENGINE_LAG = 0.15
"""First-order lag of the engine torque, s."""
LOAD_TRANSFER_LAG = 0.02
"""Lag of the tyre load transfer behind the ground forces, s."""
TYRE_PITCH_DAMPING = 0.2
"""Damping ratio of the body's pitch mode on the tyres."""
CRUISE_S = 1.5
"""Cruise before the driver touches the brakes, s."""
RAMP_S = 0.45
"""Driver's demand ramp from 0 to the target deceleration, s."""
SETTLE_S = 1.3
"""Time from brake onset to the start of the 'steady' phase, s."""
RELEASE_S = 0.7
"""Release phase at the end, s."""
PREROLL_S = 1.0
"""Simulated before the recording starts, so that the circulating torque has settled, s."""


@dataclass(frozen=True)
class Timeline:
    """Phase boundaries of one manoeuvre, s since the recording's start."""

    v0: float
    brake_on: float
    steady_on: float
    steady_off: float
    end: float


def timeline(accel_g: float) -> Timeline:
    """
    Start speed and phase times: 1.5 s cruise, build-up, 3 s steady, release.

    The start speed leaves ~2.5 m/s at the end of the steady phase; it is capped at 20 m/s
    (a fast road tractor) and the steady phase shortens to fit (-0.5 g: 2.5 s, -0.6 g: 1.9 s).
    """
    a = abs(accel_g) * GRAVITY
    steady = 3.0
    if accel_g > 0.0:
        v0 = 3.0
    else:
        v0 = 2.5 + a * (SETTLE_S - RAMP_S / 2.0 + steady)
        if v0 > 20.0:
            steady = (20.0 - 2.5) / a - (SETTLE_S - RAMP_S / 2.0)
            v0 = 20.0
        v0 = max(v0, 9.0)
    on = CRUISE_S
    return Timeline(v0, on, on + SETTLE_S, on + SETTLE_S + steady,
                    on + SETTLE_S + steady + RELEASE_S)


class Model:
    """The ODE right-hand side and its algebraic outputs for one vehicle and run."""

    def __init__(self, vehicle: Vehicle, front: Tyre, rear: Tyre, radius_error: tuple[
            float, float], soil_profile: object | None) -> None:
        """Take the vehicle, tyres, true/configured radius errors and a soil profile."""
        self.v = vehicle
        self.front, self.rear = front, rear
        self.Rf = vehicle.R_f * (1.0 + radius_error[0])     # true rolling radii
        self.Rr = vehicle.R_r * (1.0 + radius_error[1])
        # gear ratio wheel-speed front/rear, fixed by the gears: the lead with the
        # configured radii; the true lead changes with the true radii (tyre mismatch)
        self.n = vehicle.lead * vehicle.R_r / vehicle.R_f
        self.coupled = vehicle.driveline == '4x4'
        self.soil = soil_profile
        k_theta = vehicle.l ** 2 / (1.0 / (2.0 * vehicle.k_tf) + 1.0 / (2.0 * vehicle.k_tr))
        self.k_theta = k_theta
        self.w_tyre = math.sqrt(k_theta / vehicle.J)

    def soil_scales(self, x: float) -> tuple[float, float]:
        """Slip-stiffness scale of front and rear tyre at distance x (field soil)."""
        if self.soil is None:
            return 1.0, 1.0
        return self.soil(x), self.soil(x - self.v.l) * 1.08   # rear on the front's track

    def outputs(self, y: np.ndarray) -> dict[str, float]:
        """Return forces, torques and the pitch moment for state y."""
        veh = self.v
        (v, wf, wr, tw, kf, kr, pbf, pbr, te, phs, phs_d, pht, pht_d, dz, x,
         _thf, _thr, _af) = y
        sf, sr = self.soil_scales(x)
        fzf = veh.static_front_load + dz
        fzr = veh.static_rear_load - dz
        fxf = 2.0 * brush_force(self.front, kf, fzf / 2.0, sf)
        fxr = 2.0 * brush_force(self.rear, kr, fzr / 2.0, sr)
        if self.coupled:
            tc = -(DRIVELINE_STIFFNESS * tw + DRIVELINE_DAMPING * (wf - self.n * wr))
        else:
            tc = 0.0
        # brake torques at the brakes (pressure times gain); as friction they act against
        # the spin and cannot turn a locked wheel backwards (smoothed sign)
        cap_f = veh.brake_ratio * pbf if veh.brakes != 'rear' else 0.0
        m_brk_f = cap_f * math.tanh(wf / BRAKE_LOCK_RAD_S)
        m_brk_r = pbr * math.tanh(wr / BRAKE_LOCK_RAD_S)
        B_f, B_r = -fxf, -fxr
        # braking-positive torques (Eqs. 20-23): M_f on the front wheels, M_f' at the front
        # hub input (driveline, plus the front brakes where they sit on the body), M_brk the
        # front brakes ahead of the hub reduction, M_r on the rear wheels from the body
        M_f = m_brk_f / veh.tau_f - tc
        if veh.brakes == 'hub':
            M_fp, M_brk = -veh.tau_f * tc, m_brk_f
        else:
            M_fp, M_brk = m_brk_f - veh.tau_f * tc, 0.0
        M_r = m_brk_r / veh.tau_r - te + self.n * tc
        # body pitch moment about O from the equilibria of body (Eq. 14), arm (Eq. 15) and
        # wheels with their spin inertia; a rigid axle takes M_f' into its housing (Sec. 5)
        M_fp_body = 0.0 if veh.rigid_axle else M_fp
        M_fpp = M_f - M_fp_body
        F_zf = (M_fpp + B_f * (veh.h_sf - veh.R_f)) / veh.l_sf
        Q = ((B_f + B_r) * (veh.h - veh.R_r) - F_zf * (veh.l - veh.l_sf)
             - B_f * (veh.h_sf - veh.R_r) + M_r + M_fp_body)
        return dict(fxf=fxf, fxr=fxr, tc=tc, B_f=B_f, B_r=B_r, M_f=M_f, M_fp=M_fp,
                    M_brk=M_brk, m_brk_f=m_brk_f, m_brk_r=m_brk_r, M_r=M_r, Q=Q,
                    fzf=fzf, fzr=fzr)

    def deriv(self, y: np.ndarray, cmd_f: float, cmd_r: float, te_cmd: float) -> np.ndarray:
        """State derivative; the brake and engine commands are held over the step."""
        veh = self.v
        (v, wf, wr, tw, kf, kr, pbf, pbr, te, phs, phs_d, pht, pht_d, dz, x,
         _thf, _thr, af) = y
        o = self.outputs(y)
        dv = (o['fxf'] + o['fxr']) / veh.m
        dwf = (-o['m_brk_f'] / veh.tau_f + o['tc'] - self.Rf * o['fxf']) / (2.0 * veh.I_f)
        dwr = (-o['m_brk_r'] / veh.tau_r + te - self.n * o['tc']
               - self.Rr * o['fxr']) / (2.0 * veh.I_r)
        av = max(abs(v), 0.5)
        dkf = ((wf * self.Rf - v) - av * kf) / self.front.relax_m
        dkr = ((wr * self.Rr - v) - av * kr) / self.rear.relax_m
        # suspension pitch (Eq. 9 form): J phi'' + r_f l^2 phi' + k_f l^2 phi = Q
        phs_dd = (o['Q'] - veh.r_f * veh.l ** 2 * phs_d - veh.k_f * veh.l ** 2 * phs) / veh.J
        # pitch on the tyres: second-order mode towards the load-transfer pitch (Eq. 39's
        # exact form m|x''|h (1/2k_tf + 1/2k_tr)/l^2, here from the lagged transfer dz)
        pht_qs = dz * (1.0 / (2.0 * veh.k_tf) + 1.0 / (2.0 * veh.k_tr)) / veh.l
        pht_dd = (self.w_tyre ** 2 * (pht_qs - pht)
                  - 2.0 * TYRE_PITCH_DAMPING * self.w_tyre * pht_d)
        ddz = ((o['B_f'] + o['B_r']) * veh.h / veh.l - dz) / LOAD_TRANSFER_LAG
        return np.array([
            dv, dwf, dwr, wf - self.n * wr if self.coupled else 0.0, dkf, dkr,
            (cmd_f - pbf) / BRAKE_LAG_FRONT, (cmd_r - pbr) / BRAKE_LAG_REAR,
            (te_cmd - te) / ENGINE_LAG, phs_d, phs_dd, pht_d, pht_dd, ddz, v, wf, wr,
            (dv - af) / 0.08])


def simulate(vehicle: Vehicle, front: Tyre, rear: Tyre, scenario: Scenario,
             radius_error: tuple[float, float], soil_profile: object | None
             ) -> tuple[dict[str, np.ndarray], Timeline]:
    """
    Run the manoeuvre; return the truth on the 2 kHz grid (t = 0 at the recording start).

    Driver: in cruise a PI on speed holds v0 with engine torque at the rear axle; braking: a
    feedforward on the demanded deceleration (ramped over RAMP_S) plus a PI on the felt
    deceleration (filtered 0.08 s) sets the pedal, which commands the brake pressure of both
    circuits (front/rear torque ratio fixed at the brakes). Traction: the same PI on engine
    torque, brakes off.
    """
    veh = vehicle
    tl = timeline(scenario.accel_g)
    model = Model(veh, front, rear, radius_error, soil_profile)
    traction = scenario.accel_g > 0.0
    a_target = scenario.accel_g * GRAVITY
    # brake pressure unit: rear torque at the brake, N m; force per unit (4x2 split)
    force_per_p = (veh.brake_ratio / (veh.tau_f * veh.R_f) if veh.brakes != 'rear' else 0.0)
    force_per_p += 1.0 / (veh.tau_r * veh.R_r)
    y = np.zeros(18)
    y[0] = tl.v0
    y[1] = tl.v0 / model.Rf
    y[2] = tl.v0 / model.Rr
    n_pre = int(round(PREROLL_S / DT))
    n_run = int(round(tl.end / DT)) + 1
    delay = int(round(BRAKE_DEAD_TIME / DT))
    cmd_hist = [0.0] * (delay + 1)
    integ = p_held = 0.0
    names = ('t', 'v', 'wf', 'wr', 'tw', 'kf', 'kr', 'thf', 'thr', 'a', 'B_f', 'B_r',
             'M_f', 'M_fp', 'M_brk', 'm_brk_f', 'm_brk_r', 'M_r', 'tc', 'te', 'Q',
             'phi_s', 'phi_t', 'phi_d', 'phi_dd', 'fzf', 'fzr', 'kappa_f', 'kappa_r', 'x')
    rec = {k: np.empty(n_run) for k in names}
    te_cmd = 0.0
    for i in range(-n_pre, n_run):
        t = i * DT
        v, af = y[0], y[17]
        # driver
        if traction:
            if t < tl.brake_on:
                a_ref = 0.0
            elif t < tl.steady_off:
                a_ref = a_target * min(1.0, (t - tl.brake_on) / RAMP_S)
            else:
                a_ref = a_target * max(0.0, 1.0 - (t - tl.steady_off) / 0.4)
            if t >= tl.brake_on:
                integ += (a_ref - af) * DT
            te_cmd = max(0.0, veh.m * (a_ref + 0.6 * (a_ref - af) + 2.0 * integ) * veh.R_r
                         + _hold_speed(v, tl.v0, t < tl.brake_on))
            p_cmd = 0.0
        else:
            if t < tl.brake_on:
                d_ref, p_cmd = 0.0, 0.0
                te_cmd = _hold_speed(v, tl.v0, True)
            elif t < tl.steady_off:
                d_ref = -a_target * min(1.0, (t - tl.brake_on) / RAMP_S)
                integ += (d_ref + af) * DT
                demand = veh.m * (d_ref + 0.4 * (d_ref + af) + 1.0 * integ)
                p_cmd = p_held = max(demand, 0.0) / force_per_p
                te_cmd = 0.0
            else:
                p_cmd = p_held * max(0.0, 1.0 - (t - tl.steady_off) / 0.35)
                te_cmd = 0.0
        cmd_hist.append(p_cmd)
        cmd = cmd_hist.pop(0)
        cf = cmd if veh.brakes != 'rear' else 0.0
        k1 = model.deriv(y, cf, cmd, te_cmd)
        if i >= 0:
            o, d = model.outputs(y), k1
            for key, val in (('t', t), ('v', y[0]), ('wf', y[1]), ('wr', y[2]),
                             ('tw', y[3]), ('kf', y[4]), ('kr', y[5]), ('thf', y[15]),
                             ('thr', y[16]), ('a', d[0]), ('te', y[8]), ('x', y[14]),
                             ('phi_s', y[9]), ('phi_t', y[11]), ('phi_d', y[10] + y[12]),
                             ('phi_dd', d[10] + d[12]),
                             ('kappa_f', (y[1] * model.Rf - y[0]) / abs(y[0])),
                             ('kappa_r', (y[2] * model.Rr - y[0]) / abs(y[0]))):
                rec[key][i] = val
            for key in ('B_f', 'B_r', 'M_f', 'M_fp', 'M_brk', 'm_brk_f', 'm_brk_r', 'M_r',
                        'tc', 'Q', 'fzf', 'fzr'):
                rec[key][i] = o[key]
        k2 = model.deriv(y + 0.5 * DT * k1, cf, cmd, te_cmd)
        k3 = model.deriv(y + 0.5 * DT * k2, cf, cmd, te_cmd)
        k4 = model.deriv(y + DT * k3, cf, cmd, te_cmd)
        y = y + DT / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        if i == -1:
            y[14] = 0.0     # distance from the recording start
    return rec, tl


def _hold_speed(v: float, v_ref: float, active: bool) -> float:
    """Cruise: engine torque (rear wheels) of a P speed hold, N m; 0 when inactive."""
    return 4000.0 * (v_ref - v) if active else 0.0
