"""
The estimator's outputs: the line quantities, the pitch, their Jacobians and standard deviations.

From the state's axle forces (B_f, B_r, M_f'), linear in z = (F, B_f, M_bf), the outputs go
through the physics core (:func:`~tractor_pitch_ros.core.antidive.line_quantities`, Eqs.
20-28; pitch of Eqs. 25, 39; alpha by its definition, Eq. 21), with standard deviations from
the filter covariance through the Jacobian of those functions (forward differences, reused
for :data:`JACOBIAN_TICKS` ticks).
"""

from __future__ import annotations

import dataclasses
import math
import operator
from typing import Any, NamedTuple, Optional

import numpy as np

from tractor_pitch_ros.core.antidive import AxleForces, anti_dive_line, beta_from_alpha, \
    line_quantities
from tractor_pitch_ros.core.ekf import GatedEKF
from tractor_pitch_ros.core.models.base import SensorFacts
from tractor_pitch_ros.core.params import GRAVITY_M_S2, TractorParams
from tractor_pitch_ros.core.pitch import cancelling_front_force_n, pitch_moment_nm, \
    pitch_stiffness_nm_per_rad, predicted_pitch_rad, tyre_pitch_rad
from tractor_pitch_ros.core.settings import EstimatorSettings
from tractor_pitch_ros.core.state import KN, MRAD, X
from tractor_pitch_ros.core.vehicle import VehicleModel, axle_loads_n, slip_load_factor

JACOBIAN_TICKS = 10
"""The output Jacobian is re-evaluated every this many ticks (or when the regime changes)."""

FORCE_IDX = [X.F, X.Bf, X.Mbf]
"""The states z the axle forces (B_f, B_r, M_f') are linear in."""
_F, _BF, _MBF, _TH, _PE, _CF, _CR = X.F, X.Bf, X.Mbf, X.th, X.pe, X.cf, X.cr

CSV_COLUMNS = ('time_s', 'bf_share', 'bf_over_br', 'alpha', 'gamma_deg', 'h0_m', 'hsf_100_m',
               'anti_dive_pct', 'pitch_pred_deg')
"""Shared CSV columns (DESIGN-NOTES section 5); each but ``time_s`` also has ``_std``."""

EXTRA_COLUMNS = {'pitch_deg': 'pitch_deg', 'B_f_n': 'braking_front_n', 'B_r_n': 'braking_rear_n',
                 'mf_prime_nm': 'front_driveline_torque_nm', 'beta': 'beta',
                 'pitch_moment_nm': 'pitch_moment_nm',
                 'feedforward_front_force_n': 'feedforward_front_force_n',
                 'feedforward_tyre_force_n': 'feedforward_tyre_force_n'}
"""Further columns of :meth:`Estimate.as_row` (each with ``_std``) and their fields; the
forces are named as in ``truth.csv``."""


class Estimate(NamedTuple):
    """
    One output of the estimator at ``stamp_s`` (paper signs, SI units).

    A named tuple: immutable, and built at every tick at a fraction of a frozen dataclass's
    cost.

    Quantities that are undefined in the current regime are ``nan`` (with ``nan`` std):
    before braking begins (coasting) the force split, alpha, gamma, h_0 and h_sf,100 are
    undefined (paper Fig. 10), and alpha needs hub brake torque (Eq. 21).
    """

    stamp_s: float
    regime: str
    alpha_defined: bool
    braking_front_n: float
    braking_front_n_std: float
    braking_rear_n: float
    braking_rear_n_std: float
    front_driveline_torque_nm: float
    front_driveline_torque_nm_std: float
    bf_share: float
    bf_share_std: float
    bf_over_br: float
    bf_over_br_std: float
    alpha: float
    alpha_std: float
    beta: float
    beta_std: float
    gamma_deg: float
    gamma_deg_std: float
    h0_m: float
    h0_m_std: float
    hsf_100_m: float
    hsf_100_m_std: float
    anti_dive_pct: float
    anti_dive_pct_std: float
    pitch_pred_deg: float
    pitch_pred_deg_std: float
    pitch_deg: float
    pitch_deg_std: float
    pitch_moment_nm: float
    pitch_moment_nm_std: float
    feedforward_front_force_n: float
    feedforward_front_force_n_std: float
    feedforward_tyre_force_n: float
    feedforward_tyre_force_n_std: float

    @property
    def level_front_force_n(self) -> float:
        """Return the front force that holds the body level: Q / l plus the tyres' part, N."""
        return self.feedforward_front_force_n + self.feedforward_tyre_force_n

    def as_row(self) -> dict[str, float]:
        """Return the CSV row: shared columns first, then the extra ones, each with ``_std``."""
        row = dict(zip(_ROW_COLUMNS, _ROW_VALUES(self)))
        row['alpha_defined'] = 1.0 if self.alpha_defined else 0.0
        return row


_ROW_FIELDS = [('time_s', 'stamp_s')] + [
    (column + suffix, name + suffix)
    for column, name in [(c, c) for c in CSV_COLUMNS[1:]] + list(EXTRA_COLUMNS.items())
    for suffix in ('', '_std')]
_ROW_COLUMNS = tuple(column for column, _ in _ROW_FIELDS)
_ROW_VALUES = operator.itemgetter(*(Estimate._fields.index(name) for _, name in _ROW_FIELDS))


# Line outputs the estimate takes from the physics core (alpha and beta come from Eq. 21
# with the brake torque instead, see Outputs.estimate).
_LINE_OUTPUTS = ('bf_share', 'bf_over_br', 'gamma_deg', 'h0_m', 'hsf_100_m', 'anti_dive_pct')
_NAN_LINE = [math.nan] * len(_LINE_OUTPUTS)
"""Every line output is undefined while no longitudinal force acts (paper Fig. 10)."""


def tyre_levelling_force_n(params: TractorParams, total_braking_n: float) -> float:
    """
    Front force that extends the suspension by the front's drop from the tyres, N.

    The body pitch is the suspension's plus the tyres' (Section 6: the tyre pitch adds by
    superposition, Table 4): theta = phi + phi_tyres, with phi_tyres = F h / (2 k_tf l_f^2
    + 2 k_tr l_r^2) of Eq. (39), F = B_f + B_r. The tyres lower the body's front, against the
    rear axle O, by l phi_tyres. With an actuator force F_a the steady suspension pitch is
    phi = (Q - l F_a) / (k_f l^2) (Eq. 25 with the actuator's moment about O); the body is
    level, theta = 0, when phi = -phi_tyres, i.e. F_a = Q / l + k_f l phi_tyres: Q / l
    (:func:`~tractor_pitch_ros.core.pitch.cancelling_front_force_n`) cancels the suspension
    pitch, and k_f l phi_tyres, the suspension stiffness k_f times the front's drop
    l phi_tyres, extends the suspension by that drop. The actuator's force is internal to
    body and axle: the tyre loads and phi_tyres do not depend on it. Without this part a
    pole on the 100 % line (Q = 0) still leaves the body pitched by the tyres.
    """
    return (pitch_stiffness_nm_per_rad(params) / params.wheelbase_m
            * tyre_pitch_rad(params, total_braking_n))


class Outputs:
    """
    The outputs of the state at each tick, with their caches (Jacobian, standard deviations).

    The standard deviations change with the covariance only, so they are cached per
    covariance update (and re-evaluated when the regime changes); the values are always fresh.
    """

    def __init__(self, params: TractorParams, vehicle: VehicleModel,
                 settings: EstimatorSettings, ekf: GatedEKF, facts: SensorFacts) -> None:
        """Evaluate the constant maps of ``params`` once; read the state from ``ekf``."""
        self.settings = settings
        self.model = vehicle
        self._ekf = ekf
        self._facts = facts
        self._rigid_axle = params.suspension_type == 'rigid_axle'
        line0 = anti_dive_line(params, AxleForces(0.0, 0.0, 0.0))
        self._line_constants = tuple(getattr(line0, f.name) for f in
                                     dataclasses.fields(line0))[3:]
        self._coasting_n = settings.braking_threshold_g * vehicle.mass_kg * GRAVITY_M_S2
        # (B_f, B_r, M_f') = force_map @ (F, Bf, Mbf), in N, N, N m.
        mf_row = vehicle.driveline_torque_row()
        self._force_rows = (KN * np.array([
            [0.0, 1.0, 0.0], [1.0, -1.0, 0.0], mf_row[FORCE_IDX]])).tolist()
        # Pitch moment about O and the feedforward force are linear in (B_f, B_r, M_f'):
        # their coefficients come from the core's functions once (Eq. 25; Q / l).
        unit = [AxleForces(1.0, 0.0, 0.0), AxleForces(0.0, 1.0, 0.0), AxleForces(0.0, 0.0, 1.0)]
        self._q_coef = [pitch_moment_nm(params, f) for f in unit]
        self._ff_coef = [cancelling_front_force_n(params, f) for f in unit]
        self._pred_coef = [predicted_pitch_rad(params, f) for f in unit]
        self._tyre_pitch_per_n = tyre_pitch_rad(params, 1.0)
        self._tyre_ff_coef = [tyre_levelling_force_n(params, f.total_n) for f in unit]
        # Steady suspension pitch per newton of actuator force: -l / (k_f l^2) (Eq. 25).
        self._pred_per_actuator_n = -params.wheelbase_m / pitch_stiffness_nm_per_rad(params)
        self.clear()

    def clear(self) -> None:
        """Forget the caches (at a reset)."""
        self._jac: Optional[list[list[float]]] = None
        self._jac_tick = 0
        self._regime = ''
        self._std_cache: Optional[tuple[Any, ...]] = None

    def _line(self, forces: list[float]) -> list[float]:
        """:data:`_LINE_OUTPUTS` at (B_f, B_r, M_f') through the core (Eqs. 21-28), None as nan."""
        q = line_quantities(forces[0], forces[1], 0.0 if self._rigid_axle else forces[2],
                            *self._line_constants)
        return [math.nan if v is None else v
                for v in (q.front_share, q.bf_over_br, q.gamma_deg, q.h0_m, q.hsf_100_m,
                          q.anti_dive_pct)]

    def _line_jacobian(self, mean: list[float], cov: list[list[float]],
                       values: list[float], ticks: int) -> list[list[float]]:
        """
        d(line outputs)/d(B_f, B_r, M_f') by forward differences of the core's functions.

        The outputs are smooth rational functions of the forces, so the Jacobian is reused
        for ``JACOBIAN_TICKS`` ticks (the forces change little in 20 ms); values are always
        evaluated afresh.
        """
        if self._jac and ticks - self._jac_tick < JACOBIAN_TICKS:
            return self._jac
        columns = []
        for j in range(3):
            step = math.sqrt(max(cov[j][j], 1e-6)) * 1e-3
            hi = list(mean)
            hi[j] += step
            columns.append([(a - b) / step if math.isfinite(a - b) else math.nan
                            for a, b in zip(self._line(hi), values)])
        self._jac = [list(row) for row in zip(*columns)]
        self._jac_tick = ticks
        return self._jac

    def _output_stds(self, mean: list[float], values: list[float], coasting: bool,
                     p: np.ndarray, ticks: int, cov_updates: int) -> tuple[Any, ...]:
        """
        Return the outputs' standard deviations, through the Jacobian of the core's functions.

        They change with the covariance only, so they are cached per covariance update
        (and re-evaluated when the regime changes); the values are always fresh.
        """
        cache = self._std_cache
        zi = FORCE_IDX
        amat = self._force_rows
        ratio_var = self._ratio_variance_kn2()
        if cache is not None and cache[0] == cov_updates:
            sub, cov = cache[1], cache[2]
        else:
            # (B_f, B_r, M_f') = A z with z = (F, Bf, Mbf): covariance A S A'.
            sub = [[p.item(i, j) for j in zi] for i in zi]
            sub[1][1] += ratio_var
            s0, s1, s2 = sub
            asub = [[a0 * s0[j] + a1 * s1[j] + a2 * s2[j] for j in range(3)]
                    for a0, a1, a2 in amat]
            cov = [[_dot(arow, brow) for brow in amat] for arow in asub]
        if coasting:
            self._jac = []        # not None: these stds are reused until a change
            line_std = _NAN_LINE
        else:
            jac = self._line_jacobian(mean, cov, values, ticks)
            line_std = [_quad_sd(row, cov) for row in jac]
        self._std_cache = (
            cov_updates, sub, cov, line_std,
            math.sqrt(max(cov[0][0], 0.0)), math.sqrt(max(cov[1][1], 0.0)),
            math.sqrt(max(cov[2][2], 0.0)),
            # The body pitch leans on B_f through the pitch model: the ratio's B_f variance
            # reaches it along their posterior regression P_th,Bf / P_Bf,Bf (consider term).
            math.degrees(math.sqrt(max(p.item(_TH, _TH), 0.0) + ratio_var * (
                p.item(_TH, _BF) / p.item(_BF, _BF)) ** 2) * MRAD),
            # The prediction's error against the body pitch: its forces' and the pitch
            # model's own (the state p_e).
            math.degrees(math.hypot(_quad_sd(self._pred_coef, cov),
                                    math.sqrt(max(p.item(_PE, _PE), 0.0)) * MRAD)),
            _quad_sd(self._q_coef, cov), _quad_sd(self._ff_coef, cov),
            _quad_sd(self._tyre_ff_coef, cov))
        return self._std_cache

    def _ratio_variance_kn2(self) -> float:
        """
        Variance of B_f (kN^2) that the front/rear slip stiffness ratio adds: a consider term.

        Without hub torque transducers the 4x4 split rests on the slips under the rigid
        coupling, c_f g_f B_f / F_zf - c_r g_r B_r / F_zr = D, i.e. on the ratio of the
        compliances (docs/estimator.md, "Observability"). A relative change d of that ratio
        moves B_f by -(a B_f + b B_r) / (2 (a + b)) d, with a = c_f g_f / F_zf and
        b = c_r g_r / F_zr (g the load factors, :func:`slip_load_factor`). The filter
        learns the ratio only within ``compliance_ratio_prior`` of the declared one: the
        slip level and the pitch that inform it carry model errors (the tyre curve, its
        load sensitivity, the pitch model's error absorbing the build-up) that mislead it
        (on the simulator at a true ratio of 0.6, with the ratio left free, its posterior
        stayed 2.8 of its own sigma off). So the declared ratio's uncertainty
        (``slip_stiffness_ratio_sd``) is carried to the outputs in full, as a Schmidt-Kalman
        consider parameter: conservative where the ratio is the declared one, honest where
        it is not. Zero with hub transducers (the split is measured) and in 4x2 (the brakes
        split it).
        """
        if not self.model.four_by_four or self._facts.hub_torque_recent:
            return 0.0
        x = self._ekf.x
        total = x.item(_F)
        front_n, rear_n = axle_loads_n(self.model, total)
        a = max(x.item(_CF), 0.0) * slip_load_factor(self.model, True, front_n) / front_n
        b = max(x.item(_CR), 0.0) * slip_load_factor(self.model, False, rear_n) / rear_n
        if a + b <= 0.0:
            return 0.0
        b_f = x.item(_BF)
        gain = (a * b_f + b * (total - b_f)) / (2.0 * (a + b))
        return (gain * self.settings.slip_stiffness_ratio_sd) ** 2

    def estimate(self, t: float, ticks: int, cov_updates: int) -> Estimate:
        """
        Form the outputs of the filter's state at ``t``.

        ``ticks`` and ``cov_updates`` count the filter's ticks and covariance updates (the
        caches' keys). Plain floats: the 3x3 algebra is cheaper than numpy calls.
        """
        s = self.settings
        m = self.model
        x = self._ekf.x
        p = self._ekf.P
        facts = self._facts
        # (B_f, B_r, M_f') in N, N, N m are linear in z = (F, Bf, Mbf).
        z0, z1, z2 = x.item(_F), x.item(_BF), x.item(_MBF)
        mean = [row[0] * z0 + row[1] * z1 + row[2] * z2 for row in self._force_rows]
        b_f, b_r, m_f = mean
        total = b_f + b_r
        total_sd = math.sqrt(max(p.item(_F, _F), 0.0)) * KN
        if abs(total) <= max(self._coasting_n, 3.0 * total_sd):
            regime = 'coasting'
        else:
            regime = 'braking' if total > 0 else 'traction'
        if regime != self._regime:
            self._jac = None
            self._regime = regime
        coasting = regime == 'coasting'
        # Every line output is undefined while coasting: the line is not evaluated.
        values = _NAN_LINE if coasting else self._line(mean)
        stds = self._std_cache
        if stds is None or stds[0] != cov_updates or self._jac is None:
            stds = self._output_stds(mean, values, coasting, p, ticks, cov_updates)
        (_, sub, _, line_std, bf_sd, br_sd, mf_sd, pitch_sd, pred_sd, q_sd, ff_sd,
         tyre_ff_sd) = stds
        # alpha by its definition, Eq. (21): M_f'/M_brk with the true hub brake torque (the
        # line's own alpha assumes massless wheels, M_brk = tau R_f B_f - M_f'). Before the
        # brakes act (and in traction) alpha is undefined (Fig. 10).
        brake_front = z2 * KN if m.hub_brakes else 0.0
        alpha_defined = (regime == 'braking' and facts.brake_seen and (
            not m.hub_brakes or (facts.brake_front_nm > s.brake_on_nm
                                 and brake_front > s.brake_on_nm)))
        if not alpha_defined:
            alpha = alpha_sd = beta = beta_sd = math.nan
        elif m.hub_brakes and m.four_by_four:
            alpha = m_f / brake_front
            row = self._force_rows[2]
            grad = [row[0] / brake_front, row[1] / brake_front,
                    (row[2] - alpha * KN) / brake_front]
            alpha_sd = _quad_sd(grad, sub)
            beta = beta_from_alpha(alpha)
            beta_sd = alpha_sd / (1.0 + alpha) ** 2 if alpha != -1.0 else math.inf
        else:
            # 4x2 with hub brakes: nothing reaches the front through a driveline (alpha = 0,
            # Section 3.1); brakes on the body or none in front: M_brk = 0, alpha = inf.
            alpha = 0.0 if m.hub_brakes else math.inf
            alpha_sd = beta_sd = 0.0
            beta = beta_from_alpha(alpha)
        share, ratio, gamma, h0, hsf, pct = values
        share_sd, ratio_sd, gamma_sd, h0_sd, hsf_sd, pct_sd = line_std
        # Predicted pitch (steady suspension plus tyres of the estimated forces, Eqs. 25, 39,
        # Table 4; with an actuator's force F_a the suspension's is (Q - l F_a) / (k_f l^2)),
        # the pitch moment and the feedforward forces: linear in (B_f, B_r, M_f').
        pred = _dot(self._pred_coef, mean) + self._pred_per_actuator_n * facts.suspension_force_n
        # The pitch stiffnesses' uncertainty, carried in full (a consider term) into the
        # prediction and the body pitch: the filter's body pitch leans on the pitch model
        # (its p_e prior covers the model's form, not its stiffnesses), and so does the
        # bias of an IMU orientation it learns through it.
        tyre = self._tyre_pitch_per_n * total
        stiffness_sd = math.degrees(s.pitch_stiffness_sd * math.hypot(pred - tyre, tyre))
        pred_sd = math.hypot(pred_sd, stiffness_sd)
        pitch_sd = math.hypot(pitch_sd, stiffness_sd)
        # The body pitch now: the model's (Eqs. 25 and 39, with its dynamics) fused with the
        # strapdown gyro pitch; named as the true pitch of truth.csv.
        return Estimate(
            t, regime, bool(alpha_defined), b_f, bf_sd, b_r, br_sd, m_f, mf_sd,
            share, share_sd, ratio, ratio_sd, alpha, alpha_sd, beta, beta_sd, gamma, gamma_sd,
            h0, h0_sd, hsf, hsf_sd, pct, pct_sd,
            math.degrees(pred), pred_sd,
            math.degrees(x.item(_TH) * MRAD), pitch_sd,
            _dot(self._q_coef, mean), q_sd, _dot(self._ff_coef, mean), ff_sd,
            _dot(self._tyre_ff_coef, mean), tyre_ff_sd)


def _dot(a: list[float], b: list[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _quad_sd(g: list[float], cov: list[list[float]]) -> float:
    """sqrt(g' C g) for a 3-vector g and a 3x3 covariance C (nan if g has a nan)."""
    var = 0.0
    for i in range(3):
        gi = g[i]
        row = cov[i]
        var += gi * (row[0] * g[0] + row[1] * g[1] + row[2] * g[2])
    return math.sqrt(var) if var > 0.0 else (0.0 if var == 0.0 else math.nan)
