"""
Online estimator of the force split B_f/B_r, alpha and the 100 % anti-dive line.

An extended Kalman filter (filterpy's Van Loan discretisation, one gated vector update a tick)
over the state of :mod:`tractor_pitch_ros.core.estimator_models`. It fuses whatever arrives:

- ``imu``: specific force (total force, with the gravity component of the pitch) and pitch
  rate (suspension pitch dynamics of Eq. 25 plus tyre pitch of Eq. 39);
- ``brake_torque``: the service brake torques (with an unknown gain per axle);
- ``wheel_torque``: hub torque transducers (effort) and/or wheel spin (velocity);
- ``wheel_slip``: slip ratio per wheel (slip-force relation with load transfer);
- ``ground_speed``: radar (with an unknown scale error);

and, at every tick, the quasi-static torque balance of the axles through the hub reductions
and the rigid 4x4 driveline (Section 3.2). Outputs go through the physics core
(:func:`~tractor_pitch_ros.core.antidive.anti_dive_line`, Eqs. 20-28; pitch of Eqs. 25, 39),
with standard deviations from the filter covariance through the Jacobian of those functions.

Determinism: the filter is driven by the IMU tick. Other samples are buffered; an IMU sample
with stamp t predicts the mean to t and emits the estimate for t; every
``covariance_ticks``-th IMU tick first assimilates every buffered sample with stamp < t (stamp
order, ties in :data:`ROLE_ORDER`) and the IMU samples of the light ticks before it.
Without any IMU since the last reset, the ``wheel_torque`` samples tick instead (hub
transducer set without an IMU). The output depends only on the set of messages.
"""

from __future__ import annotations

import dataclasses
import math
import operator
from dataclasses import dataclass
from typing import Any, NamedTuple, Optional, Sequence

import numpy as np
from scipy.linalg.lapack import dgesv as _gesv
from scipy.stats import chi2

from tractor_pitch_ros.core import estimator_models as em
from tractor_pitch_ros.core.antidive import AxleForces, anti_dive_line, beta_from_alpha, \
    line_quantities
from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.fields import num, validate
from tractor_pitch_ros.core.measurements import (
    BrakeTorqueSample, GroundSpeedSample, ImuSample, Sample, WheelSlipSample,
    WheelTorqueSample)
from tractor_pitch_ros.core.params import GRAVITY_M_S2, TractorParams
from tractor_pitch_ros.core.pitch import cancelling_front_force_n, pitch_moment_nm, \
    predicted_pitch_rad

JACOBIAN_TICKS = 10
"""The output Jacobian is re-evaluated every this many ticks (or when the regime changes)."""

_FORCE_IDX = [em.F, em.BF, em.MBF]
_RADAR_IDX = (em.V, em.SR, em.F)

ROLE_ORDER = ('wheel_torque', 'brake_torque', 'wheel_slip', 'ground_speed', 'imu')
"""Input roles; buffered samples with equal stamps are assimilated in this order."""

_ROLE_OF = {WheelTorqueSample: 'wheel_torque', BrakeTorqueSample: 'brake_torque',
            WheelSlipSample: 'wheel_slip', GroundSpeedSample: 'ground_speed',
            ImuSample: 'imu'}

CSV_COLUMNS = ('time_s', 'bf_share', 'bf_over_br', 'alpha', 'gamma_deg', 'h0_m', 'hsf_100_m',
               'anti_dive_pct', 'pitch_pred_deg')
"""Shared CSV columns (DESIGN-NOTES section 5); each but ``time_s`` also has ``_std``."""

EXTRA_COLUMNS = {'pitch_deg': 'pitch_deg', 'B_f_n': 'braking_front_n', 'B_r_n': 'braking_rear_n',
                 'mf_prime_nm': 'front_driveline_torque_nm', 'beta': 'beta',
                 'pitch_moment_nm': 'pitch_moment_nm',
                 'feedforward_front_force_n': 'feedforward_front_force_n'}
"""Further columns of :meth:`Estimate.as_row` (each with ``_std``) and their fields; the
forces are named as in ``truth.csv``."""


@dataclass(frozen=True)
class EstimatorSettings:
    """
    Filter tuning, gating, staleness and priors; every field has a unit, doc and range.

    The white-noise and prior values default to the standard sensor error profile
    (DESIGN-NOTES section 7); the process noises are the filter's model of how fast the
    physical quantities may change (see ``docs/estimator.md``).
    """

    # Tyre behaviour the filter assumes beyond TractorParams.
    rolling_radius_deflection_share: float = num(
        1.0 / 3.0, '1', 'share of a tyre\'s extra radial deflection by which its effective '
        'rolling radius shrinks (Pacejka 2002, Section 8.2)', 0.0, 1.0)
    # Measurement noise (1 sigma per sample).
    accel_noise_m_s2: float = num(0.03, 'm/s^2', 'accelerometer x white noise plus '
                                  'unmodelled vibration', 1e-5, 10.0)
    gyro_noise_rad_s: float = num(0.002, 'rad/s', 'gyro y white noise', 1e-6, 1.0)
    radar_noise_m_s: float = num(0.02, 'm/s', 'radar ground speed white noise', 1e-5, 10.0)
    brake_noise_rel: float = num(0.01, '1', 'brake torque noise, share of the reading',
                                 0.0, 1.0)
    brake_noise_nm: float = num(5.0, 'N m', 'brake torque noise floor per wheel', 0.01, 1e4)
    hub_torque_noise_rel: float = num(0.005, '1', 'hub torque transducer noise, share of '
                                      'the reading', 0.0, 1.0)
    hub_torque_noise_nm: float = num(5.0, 'N m', 'hub torque noise floor per wheel',
                                     0.01, 1e4)
    slip_noise: float = num(0.004, '1', 'slip ratio noise per wheel (speed noise and '
                            'tyre model error)', 1e-6, 1.0)
    hub_model_error_nm: float = num(1.5, 'N m', 'error of the hub torque model (axle '
                                    'total) at steady state', 0.0, 1e5)
    transient_wheel_torque_s: float = num(10.0, 'N m/(kN/s)', 'further hub torque model '
                                          'error while the forces change, times |dF/dt|',
                                          0.0, 1e5)
    slip_model_error_rel: float = num(0.12, '1', 'error of the linear slip-force relation, '
                                      'share of the slip (nonlinear tyre curve)', 0.0, 10.0)
    slip_model_error: float = num(5e-4, '1', 'error of the slip-force relation, constant '
                                  'part', 0.0, 1.0)
    wheel_speed_noise_rad_s: float = num(0.05, 'rad/s', 'wheel spin noise per wheel '
                                         '(encoder quantisation)', 1e-5, 100.0)
    torque_balance_noise_nm: float = num(30.0, 'N m', 'model error of the axle torque '
                                         'balance at the hub input (wheel inertia, losses)',
                                         0.01, 1e5)
    pitch_model_error_rad: float = num(1.2e-3, 'rad', 'prior of the error of the pitch '
                                       'model (Eqs. 25, 39) against the body pitch',
                                       1e-7, 1.0)
    pitch_model_drift_rad_s: float = num(3e-5, 'rad/sqrt(s)', 'random walk of that error '
                                         'at steady state', 0.0, 1.0)
    pitch_noise_rad: float = num(5e-5, 'rad', 'white noise of the pitch relation per tick',
                                 1e-8, 1.0)
    transient_pitch_s: float = num(3e-4, 'rad/(kN/s)', 'further pitch model error while the '
                                   'forces change, times |dF/dt| (tyre relaxation, heave '
                                   'and wheel dynamics the filter does not model)', 0.0, 1.0)
    transient_torque_s: float = num(2.0, 'N m/(kN/s)', 'further torque balance error while '
                                    'the forces change, times |dF/dt| (slip build-up spins '
                                    'the wheels down)', 0.0, 1e4)
    model_error_time_s: float = num(0.5, 's', 'correlation time of the model errors of the '
                                    'pseudo-measurements (applied at every tick, so their '
                                    'variance per tick is error^2 times this over the tick '
                                    'interval)', 1e-4, 100.0)
    # Process noise (power spectral densities of the random walks).
    force_jerk_psd: float = num(3.0e5, 'kN^2/s^3', 'white jerk of the total braking '
                                'force while a manoeuvre changes it', 1e-6, 1e12)
    force_jerk_quiet_psd: float = num(30.0, 'kN^2/s^3', 'white jerk of the total braking '
                                      'force at steady state', 1e-9, 1e12)
    manoeuvre_hold_s: float = num(0.3, 's', 'a detected force change keeps the manoeuvre '
                                  'noise on this long', 0.0, 100.0)
    manoeuvre_nis: float = num(4.0, '1', 'running mean of the accelerometer NIS (or one '
                               'brake torque NIS / 2.25) above this detects a manoeuvre',
                               0.5, 1e6)
    front_force_psd: float = num(0.2, 'kN^2/s', 'random walk of B_f beside the nominal '
                                 'split', 1e-9, 1e9)
    front_share_change_sd: float = num(0.15, '1', 'uncertainty of the share of a change of '
                                       'the total force that goes to the front axle',
                                       0.0, 2.0)
    brake_torque_psd: float = num(2.0, '(kN m)^2/s', 'random walk of the true brake '
                                  'torques', 1e-9, 1e9)
    accel_bias_psd: float = num(1e-6, '(m/s^2)^2/s', 'accelerometer bias drift', 0.0, 1.0)
    gyro_bias_psd: float = num(1e-10, '(rad/s)^2/s', 'gyro bias drift', 0.0, 1.0)
    compliance_psd: float = num(1e-3, '1/s', 'random walk of the slip compliances 1/C '
                                '(slowly varying slip stiffness)', 0.0, 1.0)
    compliance_difference_psd: float = num(1e-5, '1/s', 'random walk of the difference '
                                           'of the front and rear compliances', 0.0, 1.0)
    constant_psd: float = num(1e-12, '1/s', 'tiny drift of the per-run constant errors '
                              '(gains, scale, radii) that keeps them adaptable', 0.0, 1.0)
    drive_torque_psd: float = num(0.05, '(kN m)^2/s', 'random walk of the engine torque at '
                                  'the rear axle input while not braking', 0.0, 1e9)
    drive_torque_braking_psd: float = num(1e-6, '(kN m)^2/s', 'random walk of the engine '
                                          'torque while braking (clutch or idle)', 0.0, 1e9)
    # Priors (1 sigma), the per-run constant errors of the standard profile.
    accel_bias_prior_m_s2: float = num(0.05, 'm/s^2', 'accelerometer bias prior', 1e-6, 10.0)
    gyro_bias_prior_rad_s: float = num(0.001, 'rad/s', 'gyro bias prior', 1e-8, 1.0)
    radar_scale_prior: float = num(0.005, '1', 'radar scale error prior', 1e-6, 0.5)
    brake_gain_prior: float = num(0.03, '1', 'brake torque gain error prior per axle',
                                  1e-6, 0.5)
    hub_gain_prior: float = num(0.01, '1', 'hub torque gain error prior per axle',
                                1e-6, 0.5)
    radius_prior: float = num(0.003, '1', 'rolling radius error prior per axle', 1e-6, 0.5)
    compliance_mean: float = num(0.1, '1', 'prior mean of the slip compliance 1/C '
                                 '(C: slip stiffness per unit load)', 1e-4, 10.0)
    compliance_prior: float = num(0.06, '1', 'prior of the slip compliance', 1e-6, 10.0)
    compliance_ratio_prior: float = num(0.1, '1', 'prior of the front/rear compliance '
                                        'difference relative to the mean (same tyre family '
                                        'front and rear)', 1e-4, 10.0)
    drive_torque_prior_nm: float = num(50.0, 'N m', 'prior of the engine torque at the '
                                       'rear axle input', 0.0, 1e5)
    force_prior_g: float = num(0.6, 'g', 'prior of the total and front force, in units of '
                               'the weight', 1e-3, 5.0)
    # Gating, validity and staleness.
    covariance_ticks: int = num(5, '1', 'the covariance is propagated and updated every '
                                'this many IMU ticks (their samples together); the mean and '
                                'the estimate at every tick', 1, 50)
    gate_probability: float = num(0.99999, '1', 'innovation gate: a measurement whose NIS '
                                  'exceeds this chi-square quantile is rejected',
                                  0.5, 1.0 - 1e-12)
    gate_max_consecutive: int = num(10, '1', 'after this many consecutive gated samples of '
                                    'one input the next is accepted (re-synchronise)',
                                    1, 1e6)
    max_accel_m_s2: float = num(30.0, 'm/s^2', 'accelerations beyond this are out of range',
                                0.1, 1e3)
    max_rate_rad_s: float = num(3.0, 'rad/s', 'pitch rates beyond this are out of range',
                                0.01, 100.0)
    max_torque_nm: float = num(5.0e4, 'N m', 'wheel or brake torques beyond this are out '
                               'of range', 1.0, 1e7)
    max_speed_m_s: float = num(60.0, 'm/s', 'speeds beyond this are out of range', 0.1, 1e3)
    max_slip: float = num(1.0, '1', 'slip ratios beyond this are out of range', 0.01, 100.0)
    min_slip_speed_m_s: float = num(1.0, 'm/s', 'below this speed slip and wheel spin are '
                                    'not used (the slip ratio is singular at rest)',
                                    0.0, 100.0)
    stale_imu_s: float = num(0.05, 's', 'IMU silent this long: stale', 1e-3, 100.0)
    stale_brake_s: float = num(0.1, 's', 'brake torque silent this long: stale',
                               1e-3, 100.0)
    stale_wheel_s: float = num(0.1, 's', 'wheel torque/speed silent this long: stale',
                               1e-3, 100.0)
    stale_slip_s: float = num(0.1, 's', 'wheel slip silent this long: stale', 1e-3, 100.0)
    stale_speed_s: float = num(0.25, 's', 'ground speed silent this long: stale',
                               1e-3, 100.0)
    late_limit_s: float = num(0.2, 's', 'a sample older than the last tick by more is '
                              'rejected as stale; younger ones are assimilated late',
                              0.0, 100.0)
    max_step_s: float = num(1.0, 's', 'a gap between ticks longer than this resets the '
                            'filter', 1e-3, 1e4)
    braking_threshold_g: float = num(0.02, 'g', 'total force below this (and within 3 '
                                     'sigma of 0) counts as coasting', 0.0, 1.0)
    brake_on_nm: float = num(10.0, 'N m', 'front hub brake torque from which alpha is '
                             'defined (Eq. 21 divides by it)', 0.0, 1e5)

    def __post_init__(self) -> None:
        """Validate every field against its range."""
        validate(self)

    def replace(self, **changes: Any) -> EstimatorSettings:
        """Return a validated copy with ``changes``; unknown names raise."""
        unknown = sorted(set(changes) - set(SETTING_NAMES))
        if unknown:
            raise ParameterError(f'unknown estimator setting(s): {", ".join(unknown)}')
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_mapping(cls, values: dict[str, Any], *, strict: bool = False
                     ) -> EstimatorSettings:
        """Build settings from a mapping (e.g. ``ros__parameters``); other keys are ignored."""
        known = {}
        for spec in dataclasses.fields(cls):
            if spec.name in values:
                value = values[spec.name]
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ParameterError(f'{spec.name} must be a number, got {value!r}')
                known[spec.name] = (int(value) if spec.type in ('int', int)
                                    else float(value))
        unknown = sorted(set(values) - set(known))
        if strict and unknown:
            raise ParameterError(f'unknown estimator setting(s): {", ".join(unknown)}')
        return cls(**known)


SETTING_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(EstimatorSettings))


@dataclass(frozen=True)
class InputHealth:
    """
    Counters of one input role.

    ``accepted`` counts the samples that passed the checks and entered an update;
    ``rejected`` counts by reason the samples refused before it and, under ``innovation
    gate``, the rows of accepted samples that the update's gate then dropped.
    """

    accepted: int
    rejected: dict[str, int]
    late: int
    last_stamp_s: float
    stale: bool


@dataclass(frozen=True)
class FilterHealth:
    """State of the filter for diagnostics (the node publishes it)."""

    inputs: dict[str, InputHealth]
    ticks: int
    resets: int
    last_reset_reason: str
    last_stamp_s: float
    sensor_set: str
    unobservable: tuple[str, ...]
    covariance_condition: float
    state: dict[str, tuple[float, float]]

    @property
    def ok(self) -> bool:
        """Tell whether the filter ticks and nothing is unobservable."""
        return self.ticks > 0 and not self.unobservable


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
# with the brake torque instead, see PitchEstimator._estimate).
_LINE_OUTPUTS = ('bf_share', 'bf_over_br', 'gamma_deg', 'h0_m', 'hsf_100_m', 'anti_dive_pct')
_NAN_LINE = [math.nan] * len(_LINE_OUTPUTS)
"""Every line output is undefined while no longitudinal force acts (paper Fig. 10)."""


def _line_values(*line: float) -> list[float]:
    """:data:`_LINE_OUTPUTS` of :func:`line_quantities` (same arguments), None as nan."""
    q = line_quantities(*line)
    return [math.nan if v is None else v
            for v in (q.front_share, q.bf_over_br, q.gamma_deg, q.h0_m, q.hsf_100_m,
                      q.anti_dive_pct)]


_SAMPLE_RATE_HZ = {'hub_torque': 500.0, 'wheel_speed': 200.0, 'wheel_slip': 50.0}
"""Standard-profile rates of the signals with correlated model errors (:meth:`_per_sample`)."""


def _sparse(row: np.ndarray) -> tuple[tuple[int, ...], list[float]]:
    """Return (indices, entries) of the non-zero entries of a model row."""
    idx = np.flatnonzero(row)
    return tuple(idx.tolist()), row[idx].tolist()


def _four(values: Any) -> Optional[list[float]]:
    """Return the four wheel values as floats, or None unless there are exactly four."""
    arr = np.asarray(values, dtype=float)
    return arr.tolist() if arr.shape == (4,) else None


def _any_inf(values: list[float]) -> bool:
    return any(map(math.isinf, values))


def _any_above(values: list[float], limit: float) -> bool:
    """Whether a finite value exceeds ``limit`` in magnitude (nan compares false)."""
    return any(abs(v) > limit for v in values)


def _both_nan(pair: list[float]) -> bool:
    return pair[0] != pair[0] and pair[1] != pair[1]


def _mean2(pair: list[float]) -> float:
    """Mean of the finite entries of a wheel pair (one may be nan, not both)."""
    a, b = float(pair[0]), float(pair[1])
    if a != a:
        return b
    if b != b:
        return a
    return 0.5 * (a + b)


class _Input:
    """Mutable counters of one role."""

    def __init__(self) -> None:
        self.accepted = 0
        self.rejected: dict[str, int] = {}
        self.late = 0
        self.last_stamp_s = -math.inf
        self.gated_run = 0

    def reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1


class _Batch:
    """The rows of one update: H as scatter lists, residuals, variances, their inputs."""

    def __init__(self) -> None:
        self.at_row: list[int] = []
        self.at_col: list[int] = []
        self.entries: list[float] = []
        self.resid: list[float] = []
        self.var: list[float] = []
        self.roles: list[str] = []
        self.accel: list[int] = []
        self.brake: list[int] = []


class PitchEstimator:
    """
    Extended Kalman filter of the force split, alpha and the 100 % anti-dive line.

    ``process(sample)`` consumes one decoded sample and returns an :class:`Estimate` for
    every tick (IMU sample, 500 Hz in the standard profile), otherwise ``None``. It never
    raises on bad data: NaN/Inf and out-of-range values, innovations outside the gate, and
    samples too old are rejected and counted (:meth:`health`). A tick older than the last
    one resets the filter (time went backwards, e.g. a bag replayed again).
    """

    def __init__(self, params: TractorParams, settings: Optional[EstimatorSettings] = None
                 ) -> None:
        """Set up the models of ``params`` with ``settings`` (defaults: standard profile)."""
        self.params = params
        self.settings = settings or EstimatorSettings()
        s = self.settings
        self.model = em.VehicleModel.from_params(params, s.rolling_radius_deflection_share)
        psd = np.zeros(em.N_STATES)
        psd[em.BF] = s.front_force_psd
        psd[em.BA] = s.accel_bias_psd
        psd[em.BG] = s.gyro_bias_psd / em.MRAD ** 2
        psd[[em.SR, em.GF, em.GR, em.GWF, em.GWR, em.EF, em.ER]] = s.constant_psd
        psd[[em.CF, em.CR]] = s.compliance_psd
        psd[[em.MBF, em.MBR]] = s.brake_torque_psd
        a = self.model.continuous()
        self._disc = em.Discretiser(a, psd, (em.FD, em.MD))
        # The rows of the filter as (indices, entries) of plain Python numbers: the filter
        # assembles one update from many small rows, cheaper from lists than from arrays.
        # A state whose row of A is zero is a random walk: its row of Phi is the identity's.
        self._dyn_rows = np.flatnonzero(np.any(a != 0.0, axis=1))
        self._wheel_rows = [_sparse(row) + (gain,) for row, gain in (
            (self.model.front_wheel_torque_row(), em.GWF),
            (self.model.rear_wheel_torque_row(), em.GWR))]
        self._tb_rows = [_sparse(row) for row in em.torque_balance_rows(self.model)]
        self._mf_row = self.model.driveline_torque_row()
        self._pc_row = _sparse(em.pitch_consistency_row(self.model))
        self._rigid_axle = params.suspension_type == 'rigid_axle'
        line0 = anti_dive_line(params, AxleForces(0.0, 0.0, 0.0))
        self._line_constants = tuple(getattr(line0, f.name) for f in
                                     dataclasses.fields(line0))[3:]
        self._coasting_n = self.settings.braking_threshold_g * self.model.mass_kg * GRAVITY_M_S2
        # (B_f, B_r, M_f') = force_map @ (F, Bf, Mbf), in N, N, N m.
        self._force_rows = (em.KN * np.array([
            [0.0, 1.0, 0.0], [1.0, -1.0, 0.0], self._mf_row[_FORCE_IDX]])).tolist()
        # Pitch moment about O and the feedforward force are linear in (B_f, B_r, M_f'):
        # their coefficients come from the core's functions once (Eq. 25; Q / l).
        unit = [AxleForces(1.0, 0.0, 0.0), AxleForces(0.0, 1.0, 0.0), AxleForces(0.0, 0.0, 1.0)]
        self._q_coef = [pitch_moment_nm(params, f) for f in unit]
        self._ff_coef = [cancelling_front_force_n(params, f) for f in unit]
        self._pred_coef = [predicted_pitch_rad(params, f) for f in unit]
        self._gate = float(chi2.ppf(s.gate_probability, 1))
        self._prior_var = self._prior_variances()
        self._prior_cap = 1.01 * self._prior_var
        self._steps: dict[tuple[int, float, float], tuple[np.ndarray, ...]] = {}
        self._inputs = {role: _Input() for role in ROLE_ORDER}
        self._resets = 0
        self._last_reset_reason = 'start'
        self._clear()

    # ----------------------------------------------------------------- state handling
    def _prior_variances(self) -> np.ndarray:
        s = self.settings
        weight_kn = self.model.mass_kg * GRAVITY_M_S2 / em.KN
        sd = np.zeros(em.N_STATES)
        sd[em.V] = 30.0
        sd[em.F] = s.force_prior_g * weight_kn
        sd[em.FD] = 10.0 * weight_kn
        sd[em.BF] = s.force_prior_g * weight_kn
        sd[em.PHI] = 20.0
        sd[em.DPHI] = 20.0
        sd[em.BA] = s.accel_bias_prior_m_s2
        sd[em.BG] = s.gyro_bias_prior_rad_s / em.MRAD
        sd[em.SR] = s.radar_scale_prior
        sd[em.MBF] = sd[em.MBR] = 2.0 * weight_kn * self.model.tau_r_rear_m
        sd[em.GF] = sd[em.GR] = s.brake_gain_prior
        sd[em.GWF] = sd[em.GWR] = s.hub_gain_prior
        sd[em.CF] = sd[em.CR] = s.compliance_prior
        sd[em.EF] = sd[em.ER] = s.radius_prior
        sd[em.MD] = s.drive_torque_prior_nm / em.KN
        sd[em.TH] = 20.0
        sd[em.PE] = s.pitch_model_error_rad / em.MRAD
        return sd ** 2

    def _clear(self) -> None:
        self.x = np.zeros(em.N_STATES)
        s = self.settings
        self.x[[em.CF, em.CR]] = s.compliance_mean
        self.P = np.diag(self._prior_var)
        # Front and rear tyres of one family: their compliances are strongly correlated.
        diff = min(s.compliance_ratio_prior * s.compliance_mean, s.compliance_prior)
        self.P[em.CF, em.CR] = self.P[em.CR, em.CF] = s.compliance_prior ** 2 - 0.5 * diff ** 2
        self._t: Optional[float] = None
        self._buffer: list[tuple[float, int, Sample]] = []
        self._imu_seen = False
        self._ticks = 0
        self._brake_seen = False
        self._brake_front_nm = 0.0
        self._nis_sum = 0.0
        self._nis_count = 0
        self._jac: Optional[list[list[float]]] = None
        self._jac_tick = 0
        self._regime = ''
        self._active_until = -math.inf
        self._accel_nis = 1.0
        self._gyro_prev = math.nan
        self._pending: list[ImuSample] = []
        self._cov_updates = 0
        self._std_cache: Optional[tuple[Any, ...]] = None
        self._t_cov: Optional[float] = None
        self._fd_sum = 0.0
        self._tick_period = 0.002
        self._batch = _Batch()
        self._lag = 0.0
        self._gyro_rate = 0.0
        self._tick_dt = 0.002
        self._xl: list[float] = self.x.tolist()
        self._rows_at_prior: dict[tuple[str, bool], tuple[Any, ...]] = {}

    def reset(self, reason: str) -> None:
        """Forget the state (back to the priors) and the buffered samples; count the reset."""
        self._resets += 1
        self._last_reset_reason = reason
        self._clear()

    # ----------------------------------------------------------------- public API
    def process(self, sample: Sample) -> Optional[Estimate]:
        """Consume one sample; an :class:`Estimate` at each tick, else ``None``."""
        role = _ROLE_OF.get(type(sample))
        if role is None:
            return None
        inp = self._inputs[role]
        stamp = sample.stamp_s
        if not isinstance(stamp, float) or not math.isfinite(stamp):
            inp.reject('bad stamp')
            return None
        is_tick = role == 'imu' or (role == 'wheel_torque' and not self._imu_seen)
        if role == 'imu':
            self._imu_seen = True
        if not is_tick:
            if self._t is not None and stamp < self._t - self.settings.late_limit_s:
                inp.reject('stale')
                return None
            if self._t is not None and stamp < self._t:
                inp.late += 1
            self._buffer.append((stamp, ROLE_ORDER.index(role), sample))
            return None
        if self._t is not None:
            if stamp < self._t:
                self.reset(f'time went backwards on {role}: {stamp:.6f} s after '
                           f'{self._t:.6f} s')
                self._imu_seen = role == 'imu'
            elif stamp == self._t:
                inp.reject('duplicate stamp')
                return None
            elif stamp - self._t > self.settings.max_step_s:
                self.reset(f'gap of {stamp - self._t:.3f} s on {role}')
                self._imu_seen = role == 'imu'
        return self._tick(role, sample)

    @property
    def last_nis(self) -> tuple[float, int]:
        """
        Normalised innovation squared of the last tick's update and its degrees of freedom.

        Pseudo-measurements are included; a consistent filter averages NIS/dof near 1.
        """
        return self._nis_sum, self._nis_count

    def health(self) -> FilterHealth:
        """Counters, staleness, the sensor set in use and the unobservable quantities."""
        t = self._t if self._t is not None else -math.inf
        inputs = {}
        for role, inp in self._inputs.items():
            inputs[role] = InputHealth(inp.accepted, dict(inp.rejected), inp.late,
                                       inp.last_stamp_s, self._stale(role, t))
        try:
            cond = float(np.linalg.cond(self.P))
        except np.linalg.LinAlgError:
            cond = math.inf
        std = np.sqrt(np.maximum(np.diag(self.P), 0.0))
        state = {name: (float(self.x[i]), float(std[i]))
                 for i, name in enumerate(em.STATE_NAMES)}
        return FilterHealth(inputs, self._ticks, self._resets, self._last_reset_reason, t,
                            self._sensor_set(t), self._unobservable(t), cond, state)

    # ----------------------------------------------------------------- bookkeeping
    def _stale_limit(self, role: str) -> float:
        s = self.settings
        return {'imu': s.stale_imu_s, 'brake_torque': s.stale_brake_s,
                'wheel_torque': s.stale_wheel_s, 'wheel_slip': s.stale_slip_s,
                'ground_speed': s.stale_speed_s}[role]

    def _stale(self, role: str, t: float) -> bool:
        last = self._inputs[role].last_stamp_s
        return not math.isfinite(last) or t - last > self._stale_limit(role)

    def _active(self, t: float) -> set[str]:
        return {role for role in ROLE_ORDER if not self._stale(role, t)}

    def _sensor_set(self, t: float) -> str:
        active = self._active(t)
        if 'wheel_torque' in active and self._hub_torque_recent:
            return 'hub transducers' + (' + brake torque' if 'brake_torque' in active else '')
        parts = [r for r in ('brake_torque', 'wheel_slip', 'ground_speed', 'imu')
                 if r in active]
        return ' + '.join(parts) if parts else 'none'

    def _unobservable(self, t: float) -> tuple[str, ...]:
        """Quantities that currently rest on priors (their std grows with time)."""
        active = self._active(t)
        hub = 'wheel_torque' in active and self._hub_torque_recent
        out = []
        if 'imu' not in active:
            # Without the IMU nothing measures the pitch (the gyro) or its gravity leak.
            out += ['pitch', 'accelerometer bias']
            if not hub:
                out += ['total force', 'front share']
        if self.model.hub_brakes and 'brake_torque' not in active:
            out.append('alpha (no brake torque)')
        if not ({'ground_speed', 'wheel_slip'} & active) and not (
                'wheel_torque' in active and self._wheel_speed_recent):
            out.append('ground speed')
        return tuple(out)

    # ----------------------------------------------------------------- filter core
    def _predict_mean(self, t: float) -> None:
        """Propagate the mean to ``t`` (every tick); the gyro rate drives the body pitch."""
        if self._t is None:
            self._t = self._t_cov = t
            return
        dt = t - self._t
        if dt <= 0.0:
            return
        phi = self._disc(dt)[0]
        self._fd_sum += abs(self.x.item(em.FD)) * dt
        self.x = phi @ self.x
        # Strapdown: the gyro rate of this tick interval drives the body pitch.
        self.x[em.TH] += self._gyro_rate * dt
        self._t = t

    def _predict_cov(self) -> None:
        """
        Propagate the covariance from its last update to the mean's time.

        The process model is linear and time invariant, so one step over the whole interval
        equals the steps of the mean (Phi(a) Phi(b) = Phi(a + b)); the state-dependent
        noise terms use the interval's mean |F'|.
        """
        dt = self._t - self._t_cov
        if dt <= 0.0:
            return
        s = self.settings
        # Manoeuvre detection: the total force may change fast only while the brake torque
        # or the accelerometer says it does; at steady state a quiet force model lets the
        # gyro bias and the pitch be told apart from a tyre pitch rate.
        jerk = s.force_jerk_psd if self._t <= self._active_until else s.force_jerk_quiet_psd
        braking = self._brake_front_nm + self.x.item(em.MBR) * em.KN > s.brake_on_nm
        drive = s.drive_torque_braking_psd if braking else s.drive_torque_psd
        fd = self._fd_sum / dt
        self._fd_sum = 0.0
        phi_dyn, phi_dyn_t, q = self._process_step(dt, jerk, drive)
        # Phi differs from the identity in a few rows only (the states with dynamics): the
        # others carry P over, so Phi P Phi' needs two thin products instead of two full.
        dyn = self._dyn_rows
        p = self.P.copy()
        p[dyn] = phi_dyn @ self.P
        p[:, dyn] = p @ phi_dyn_t
        p += q
        p[em.TH, em.TH] += (s.gyro_noise_rad_s / em.MRAD) ** 2 * dt * self._tick_period
        # The pitch model's error drifts slowly, fast only while the forces change.
        p[em.PE, em.PE] += ((s.pitch_model_drift_rad_s / em.MRAD) ** 2
                            + (s.transient_pitch_s * fd / em.MRAD) ** 2
                            / s.model_error_time_s) * dt
        # The split of a force change is uncertain: B_f' = (share_0 + e) F', e ~ N(0, sd^2).
        p[em.BF, em.BF] += (s.front_share_change_sd * fd * dt) ** 2
        self.P = p
        # Unobservable states must not grow without bound: cap at the prior.
        diag = p.diagonal()
        over = diag > self._prior_cap
        if over.any():
            scale = np.ones(em.N_STATES)
            scale[over] = np.sqrt(self._prior_var[over] / diag[over])
            self.P *= np.outer(scale, scale)
        self._t_cov = self._t

    def _process_step(self, dt: float, jerk_psd: float, drive_psd: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return the dynamic rows of Phi, their transpose and Q_d over ``dt`` (cached).

        Q_d is for the given force jerk and engine torque intensities: Van Loan's Q_d is
        linear in them (:class:`~.estimator_models.Discretiser`). The front and rear
        compliances drift together (one tyre family, one surface).
        """
        key = (int(round(dt * 1e6)), jerk_psd, drive_psd)
        step = self._steps.get(key)
        if step is None:
            s = self.settings
            phi, base, (unit_fd, unit_md) = self._disc(dt)
            q = base + jerk_psd * unit_fd
            if drive_psd:
                q += drive_psd * unit_md
            common = max(s.compliance_psd - 0.5 * s.compliance_difference_psd, 0.0) * dt
            q[em.CF, em.CR] += common
            q[em.CR, em.CF] += common
            phi_dyn = np.ascontiguousarray(phi[self._dyn_rows])
            step = (phi_dyn, np.ascontiguousarray(phi_dyn.T), q)
            if len(self._steps) < 1024:
                self._steps[key] = step
        return step

    def _update(self, role: str, idx: Sequence[int], jac: Sequence[float], resid: float,
                var: float, detect: str = '') -> None:
        """
        Queue one scalar measurement row for the tick's update (see :meth:`_flush`).

        The row is gated there, on its own innovation. ``role`` '' marks an ungated
        pseudo-measurement; ``detect`` 'accel' or 'brake' feeds its NIS to the manoeuvre
        detection.
        """
        batch = self._batch
        i = len(batch.resid)
        batch.at_row += [i] * len(idx)
        batch.at_col += idx
        batch.entries += jac
        batch.resid.append(resid)
        batch.var.append(var)
        batch.roles.append(role)
        if detect:
            (batch.accel if detect == 'accel' else batch.brake).append(i)

    def _flush(self) -> None:
        """
        One EKF update with every row of the tick, each gated on its own innovation.

        All rows are linearised at the same prior (the state predicted to the tick), so one
        vector update equals the sequential scalar ones up to second-order terms and costs a
        fraction of them. A row whose normalised innovation y^2/S_ii exceeds the gate is
        dropped (counted as ``innovation gate`` of its input) unless its input has been
        gated ``gate_max_consecutive`` times in a row (then it re-synchronises the filter).
        """
        batch = self._batch
        n_rows = len(batch.resid)
        if not n_rows:
            return
        self._batch = _Batch()
        # H in one scatter (a fancy assignment per row would cost as much as the algebra).
        h = np.zeros((n_rows, em.N_STATES))
        h[batch.at_row, batch.at_col] = batch.entries
        y = np.array(batch.resid)
        pht = self.P @ h.T
        smat = h @ pht
        smat.flat[::n_rows + 1] += batch.var
        nis = y * y / smat.diagonal()
        s = self.settings
        if batch.accel or batch.brake:
            values = nis.tolist()
            for i in batch.accel:
                self._accel_nis += 0.2 * (min(values[i], 100.0) - self._accel_nis)
                if self._accel_nis > s.manoeuvre_nis:
                    self._active_until = self._t + s.manoeuvre_hold_s
            if any(values[i] > 2.25 * s.manoeuvre_nis for i in batch.brake):
                self._active_until = self._t + s.manoeuvre_hold_s
        roles = batch.roles
        # Nan compares false: a non-finite NIS fails the gate test too.
        if (nis <= self._gate).all():
            for role in set(roles) - {''}:
                self._inputs[role].gated_run = 0
        else:
            keep = self._gate_rows(roles, nis.tolist())
            if not any(keep):
                return
            if not all(keep):
                mask = np.array(keep)
                pht = pht[:, mask]
                smat = smat[mask][:, mask]
                y = y[mask]
        # LAPACK's gesv directly, as np.linalg.solve calls it, without its wrapper's
        # checks and dispatch (three times the factorisation's cost at these sizes).
        z, info = _gesv(smat, np.concatenate((pht.T, y[:, None]), axis=1))[2:]
        if info:
            raise np.linalg.LinAlgError('Singular matrix')
        self.x += pht @ z[:, -1]
        self.P -= pht @ z[:, :-1]
        self._nis_sum = float(y @ z[:, -1])
        self._nis_count = int(y.size)

    def _gate_rows(self, roles: list[str], nis: list[float]) -> list[bool]:
        """Which rows to keep, in row order, counting the gated ones per input."""
        keep = [True] * len(roles)
        limit = self.settings.gate_max_consecutive
        for i, role in enumerate(roles):
            if not role:
                continue              # pseudo-measurements are not gated
            inp = self._inputs[role]
            value = nis[i]
            if not math.isfinite(value):
                keep[i] = False
                inp.reject('numerical')
            elif value > self._gate:
                inp.gated_run += 1
                if inp.gated_run <= limit:
                    keep[i] = False
                    inp.reject('innovation gate')
            else:
                inp.gated_run = 0
        return keep

    def _tick(self, role: str, sample: Sample) -> Optional[Estimate]:
        t = sample.stamp_s
        self._nis_sum = 0.0
        self._nis_count = 0
        if self._t is not None:
            self._tick_period = t - self._t
        imu_ok = False
        if role == 'imu':
            reason = self._imu_valid(sample)
            imu_ok = reason is None
            if imu_ok:
                gyro = sample.gyro_y_rad_s / em.MRAD
                # Trapezoid over the tick interval; a rejected sample holds the last rate.
                prev = gyro if self._gyro_prev != self._gyro_prev else self._gyro_prev
                self._gyro_rate = 0.5 * (prev + gyro)
                self._gyro_prev = gyro
            else:
                self._inputs['imu'].reject(reason)
        else:
            self._gyro_rate = 0.0
        self._predict_mean(t)
        if role == 'imu' and self._ticks % self.settings.covariance_ticks:
            # A light tick: the mean moves on; its IMU sample (and what is buffered) waits
            # for the next covariance update.
            if imu_ok:
                self._pending.append(sample)
            self._ticks += 1
            return self._estimate(t)
        self._tick_dt = t - self._t_cov
        self._predict_cov()
        self._cov_updates += 1
        # The rows are all linearised at this prior (x changes only in _flush): the models
        # read it as plain floats, cheaper to index and to compute with than numpy scalars.
        self._xl = self.x.tolist()
        self._rows_at_prior = {}
        for pending in self._pending:
            self._lag = t - pending.stamp_s
            self._assimilate('imu', pending)
        self._pending = []
        if self._buffer:
            # Every buffered sample older than the tick, in stamp order (ties: ROLE_ORDER),
            # linearised at the tick; the models account for the sample's age.
            due = sorted((b for b in self._buffer if b[0] < t), key=lambda b: (b[0], b[1]))
            self._buffer = [b for b in self._buffer if b[0] >= t]
            for stamp, _, buffered in due:
                self._lag = t - stamp
                self._assimilate(_ROLE_OF[type(buffered)], buffered)
        self._lag = 0.0
        if role != 'imu' or imu_ok:
            self._assimilate(role, sample)
        self._pseudo_measurements(imu_ok)
        self._flush()
        p = self.P
        p += p.T
        p *= 0.5
        # A nan or inf anywhere in x makes its sum non-finite; a nan diagonal fails the min.
        if not math.isfinite(self.x.sum()) or not p.diagonal().min() > 0.0:
            self.reset('covariance lost positive definiteness')
            return None
        self._ticks += 1
        return self._estimate(t)

    def _pseudo_measurements(self, imu_ok: bool) -> None:
        """
        Apply the model relations as zero-valued pseudo-measurements, once per tick.

        The pitch model against the strapdown pitch and the axle torque balance; their model
        errors are correlated over ``model_error_time_s``, so the variance per tick is the
        error squared times that time over the tick interval (the information per second is
        then that of the error, not of 500 independent samples).
        """
        s = self.settings
        x = self._xl
        fd = abs(x[em.FD])
        per_tick = s.model_error_time_s / max(self._tick_dt, 1e-4)
        if imu_ok:
            idx, jac = self._pc_row
            self._update('', idx, jac, -sum(j * x[i] for i, j in zip(idx, jac)),
                         (s.pitch_noise_rad / em.MRAD) ** 2)
        if not self._brake_seen:
            return
        var = ((s.torque_balance_noise_nm + s.transient_torque_s * fd) / em.KN) ** 2 * per_tick
        for idx, jac in self._tb_rows:
            self._update('', idx, jac, -sum(j * x[i] for i, j in zip(idx, jac)), var)

    # ----------------------------------------------------------------- measurements
    def _assimilate(self, role: str, sample: Sample) -> None:
        inp = self._inputs[role]
        handler = getattr(self, '_meas_' + role)
        reason = handler(sample)
        if reason is None:
            inp.accepted += 1
            inp.last_stamp_s = max(inp.last_stamp_s, sample.stamp_s)
        else:
            inp.reject(reason)

    _hub_torque_recent = False
    _wheel_speed_recent = False

    def _meas_imu(self, sample: ImuSample) -> Optional[str]:
        """Accelerometer update; the gyro was the input of the prediction to this tick."""
        s = self.settings
        acc = sample.accel_x_m_s2
        value, idx, jac = em.accel_model(self.model, self._xl, self._lag, self._gyro_rate)
        self._update('imu', idx, jac, acc - value, s.accel_noise_m_s2 ** 2, 'accel')
        return None

    def _imu_valid(self, sample: ImuSample) -> Optional[str]:
        s = self.settings
        acc, gyro = sample.accel_x_m_s2, sample.gyro_y_rad_s
        if not (math.isfinite(acc) and math.isfinite(gyro)):
            return 'not finite'
        if abs(acc) > s.max_accel_m_s2 or abs(gyro) > s.max_rate_rad_s:
            return 'out of range'
        return None

    def _meas_brake_torque(self, sample: BrakeTorqueSample) -> Optional[str]:
        s = self.settings
        tq = _four(sample.torque_nm)
        if tq is None or _any_inf(tq):
            return 'not finite'
        if _any_above(tq, s.max_torque_nm) or any(v < 0.0 for v in tq):
            return 'out of range'
        if _both_nan(tq[:2]) and _both_nan(tq[2:]):
            return 'no value'
        for axle, (gain, state) in enumerate(((em.GF, em.MBF), (em.GR, em.MBR))):
            pair = tq[2 * axle:2 * axle + 2]
            if _both_nan(pair):
                continue
            # One wheel missing: the brake circuit gives both wheels of an axle equal torque.
            total = 2.0 * _mean2(pair) / em.KN
            sd = math.sqrt(2.0) * (s.brake_noise_rel * total * em.KN / 2 + s.brake_noise_nm)
            idx = (state, gain)
            jac = [1.0 + self._xl[gain], self._xl[state]]
            resid = total - (1.0 + self._xl[gain]) * self._xl[state]
            self._update('brake_torque', idx, jac, resid, (sd / em.KN) ** 2, 'brake')
            if axle == 0:
                self._brake_front_nm = total * em.KN
        if not self.model.front_brakes:
            self._brake_front_nm = 0.0
        self._brake_seen = True
        return None

    def _meas_wheel_torque(self, sample: WheelTorqueSample) -> Optional[str]:
        s = self.settings
        eff = _four(sample.effort_nm)
        vel = _four(sample.velocity_rad_s)
        if eff is None or vel is None or _any_inf(eff) or _any_inf(vel):
            return 'not finite'
        if _any_above(eff, s.max_torque_nm) or _any_above(vel, s.max_speed_m_s / 0.1):
            return 'out of range'
        fd = abs(self._xl[em.FD])
        self._hub_torque_recent = not _both_nan(eff[:2]) or not _both_nan(eff[2:])
        for axle, (row_idx, row, gain) in enumerate(self._wheel_rows):
            pair = eff[2 * axle:2 * axle + 2]
            if _both_nan(pair):
                continue
            # Transducers give the torque the axle applies to the wheel (+ drives): -M_f.
            total = 2.0 * _mean2(pair) / em.KN
            sd = math.sqrt(2.0) * (s.hub_torque_noise_rel * abs(total) * em.KN / 2
                                   + s.hub_torque_noise_nm)
            torque = sum(r * self._xl[i] for i, r in zip(row_idx, row))
            one_g = 1.0 + self._xl[gain]
            idx = row_idx + (gain,)
            jac = [-one_g * r for r in row] + [-torque]
            # Model error: the wheels' spin acceleration is taken as v'/R, which the slip
            # build-up violates while the forces change (correlated, see model_error_time_s).
            model = (s.hub_model_error_nm + s.transient_wheel_torque_s * fd) / em.KN
            self._update('wheel_torque', idx, jac, total + one_g * torque,
                         (sd / em.KN) ** 2 + model * model * self._per_sample('hub_torque'))
        self._wheel_speed_recent = not _both_nan(vel[:2]) or not _both_nan(vel[2:])
        if not self._wheel_speed_recent:
            return None if self._hub_torque_recent else 'no value'
        if self._xl[em.V] <= s.min_slip_speed_m_s:
            # The hub torques (if any) are used; the wheel speeds need a rolling wheel.
            return None if self._hub_torque_recent else 'below minimum speed'
        for axle, front in ((0, True), (1, False)):
            pair = vel[2 * axle:2 * axle + 2]
            if _both_nan(pair):
                continue
            value, idx, jac, model = self._row_at_prior('wheel_speed', front)
            if self._lag:
                # The sample is older than the state by the lag: the speed was higher
                # by F/m lag then (to first order; idx is (v, F, ...), d/dv = rel/R).
                back = em.KN / self.model.mass_kg * self._lag
                value += back * self._xl[em.F] * jac[0]
                jac = [jac[0], jac[1] + back * jac[0]] + jac[2:]
            n = 2 - (pair[0] != pair[0]) - (pair[1] != pair[1])
            self._update('wheel_torque', idx, jac, _mean2(pair) - value,
                         s.wheel_speed_noise_rad_s ** 2 / n
                         + model * self._per_sample('wheel_speed'))
        return None

    def _row_at_prior(self, kind: str, front: bool) -> tuple[Any, ...]:
        """
        (h(x), indices, Jacobian, model error variance) of one axle's wheel speed or slip.

        Every sample of a covariance update is linearised at the same prior, so the row is
        evaluated once per update and axle however many samples use it.
        """
        key = (kind, front)
        row = self._rows_at_prior.get(key)
        if row is None:
            m = self.model
            if kind == 'slip':
                row = em.slip_model(m, self._xl, front) + (self._slip_model_var(front),)
            else:
                radius = m.front_radius_m if front else m.rear_radius_m
                row = em.wheel_speed_model(m, self._xl, front) + (
                    self._slip_model_var(front) * (self._xl[em.V] / radius) ** 2,)
            self._rows_at_prior[key] = row
        return row

    def _slip_model_var(self, front: bool) -> float:
        """Variance of the slip-force relation's error (nonlinear tyre, load sensitivity)."""
        s = self.settings
        load_f, load_r = em.axle_loads_n(self.model, self._xl[em.F])
        if front:
            kappa = self._xl[em.CF] * self._xl[em.BF] * em.KN / load_f
        else:
            kappa = self._xl[em.CR] * (self._xl[em.F] - self._xl[em.BF]) * em.KN / load_r
        return (s.slip_model_error_rel * abs(kappa) + s.slip_model_error) ** 2

    def _per_sample(self, signal: str) -> float:
        """Correlation factor of a model error for one sample of ``signal``."""
        return self.settings.model_error_time_s * _SAMPLE_RATE_HZ[signal]

    def _meas_wheel_slip(self, sample: WheelSlipSample) -> Optional[str]:
        s = self.settings
        slip = _four(sample.slip)
        if slip is None or _any_inf(slip) or (_both_nan(slip[:2]) and _both_nan(slip[2:])):
            return 'not finite'
        if _any_above(slip, s.max_slip):
            return 'out of range'
        if self._xl[em.V] < s.min_slip_speed_m_s:
            return 'below minimum speed'
        if self._wheel_speed_recent and self._t is not None and not self._stale(
                'wheel_torque', self._t):
            # wheel_slip is computed from the wheel speeds and the radar the filter already
            # has: using it too would count the same information twice.
            return 'redundant with wheel speed and ground speed'
        for axle, front in ((0, True), (1, False)):
            pair = slip[2 * axle:2 * axle + 2]
            if _both_nan(pair):
                continue
            value, idx, jac, model = self._row_at_prior('slip', front)
            n = 2 - (pair[0] != pair[0]) - (pair[1] != pair[1])
            self._update('wheel_slip', idx, jac, _mean2(pair) - value,
                         s.slip_noise ** 2 / n + model * self._per_sample('wheel_slip'))
        return None

    def _meas_ground_speed(self, sample: GroundSpeedSample) -> Optional[str]:
        s = self.settings
        v = sample.speed_m_s
        if not math.isfinite(v):
            return 'not finite'
        if abs(v) > s.max_speed_m_s:
            return 'out of range'
        # The state is at the tick, the sample self._lag earlier: v(t_s) = v + F/m lag.
        back = em.KN / self.model.mass_kg * self._lag
        speed = self._xl[em.V] + back * self._xl[em.F]
        one_s = 1.0 + self._xl[em.SR]
        jac = [one_s, speed, one_s * back]
        pred = one_s * speed
        if self._ticks == 0 or self.P[em.V, em.V] > 4.0:
            # First fix: take the speed directly rather than gating against the prior.
            self._inputs['ground_speed'].gated_run = self.settings.gate_max_consecutive
        self._update('ground_speed', _RADAR_IDX, jac, v - pred, s.radar_noise_m_s ** 2)
        return None

    # ----------------------------------------------------------------- outputs
    def _line(self, forces: list[float]) -> list[float]:
        """Line outputs at (B_f, B_r, M_f') through the core (Eqs. 21-28)."""
        m_f = 0.0 if self._rigid_axle else forces[2]
        return _line_values(forces[0], forces[1], m_f, *self._line_constants)

    def _line_jacobian(self, mean: list[float], cov: list[list[float]],
                       values: list[float]) -> list[list[float]]:
        """
        d(line outputs)/d(B_f, B_r, M_f') by forward differences of the core's functions.

        The outputs are smooth rational functions of the forces, so the Jacobian is reused
        for ``JACOBIAN_TICKS`` ticks (the forces change little in 20 ms); values are always
        evaluated afresh.
        """
        if self._jac and self._ticks - self._jac_tick < JACOBIAN_TICKS:
            return self._jac
        columns = []
        for j in range(3):
            step = math.sqrt(max(cov[j][j], 1e-6)) * 1e-3
            hi = list(mean)
            hi[j] += step
            columns.append([(a - b) / step if math.isfinite(a - b) else math.nan
                            for a, b in zip(self._line(hi), values)])
        self._jac = [list(row) for row in zip(*columns)]
        self._jac_tick = self._ticks
        return self._jac

    def _output_stds(self, mean: list[float], values: list[float], coasting: bool
                     ) -> tuple[Any, ...]:
        """
        Return the outputs' standard deviations, through the Jacobian of the core's functions.

        They change with the covariance only, so they are cached per covariance update
        (and re-evaluated when the regime changes); the values are always fresh.
        """
        cache = self._std_cache
        if cache is not None and cache[0] == self._cov_updates and self._jac is not None:
            return cache
        p = self.P
        zi = _FORCE_IDX
        amat = self._force_rows
        if cache is not None and cache[0] == self._cov_updates:
            sub, cov = cache[1], cache[2]
        else:
            # (B_f, B_r, M_f') = A z with z = (F, Bf, Mbf): covariance A S A'.
            sub = [[p.item(i, j) for j in zi] for i in zi]
            s0, s1, s2 = sub
            asub = [[a0 * s0[j] + a1 * s1[j] + a2 * s2[j] for j in range(3)]
                    for a0, a1, a2 in amat]
            cov = [[_dot(arow, brow) for brow in amat] for arow in asub]
        if coasting:
            self._jac = []        # not None: these stds are reused until a change
            line_std = _NAN_LINE
        else:
            jac = self._line_jacobian(mean, cov, values)
            line_std = [_quad_sd(row, cov) for row in jac]
        self._std_cache = (
            self._cov_updates, sub, cov, line_std,
            math.sqrt(max(cov[0][0], 0.0)), math.sqrt(max(cov[1][1], 0.0)),
            math.sqrt(max(cov[2][2], 0.0)),
            math.degrees(math.sqrt(max(p.item(em.TH, em.TH), 0.0)) * em.MRAD),
            # The prediction's error against the body pitch: its forces' and the pitch
            # model's own (the state p_e).
            math.degrees(math.hypot(_quad_sd(self._pred_coef, cov),
                                    math.sqrt(max(p.item(em.PE, em.PE), 0.0)) * em.MRAD)),
            _quad_sd(self._q_coef, cov), _quad_sd(self._ff_coef, cov))
        return self._std_cache

    def _estimate(self, t: float) -> Estimate:
        """Form the outputs; plain floats (the 3x3 algebra is cheaper than numpy calls)."""
        s = self.settings
        m = self.model
        x = self.x
        # (B_f, B_r, M_f') in N, N, N m are linear in z = (F, Bf, Mbf).
        z0, z1, z2 = x.item(em.F), x.item(em.BF), x.item(em.MBF)
        mean = [row[0] * z0 + row[1] * z1 + row[2] * z2 for row in self._force_rows]
        b_f, b_r, m_f = mean
        total = b_f + b_r
        total_sd = math.sqrt(max(self.P.item(em.F, em.F), 0.0)) * em.KN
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
        (_, sub, _, line_std, bf_sd, br_sd, mf_sd, pitch_sd, pred_sd, q_sd,
         ff_sd) = self._output_stds(mean, values, coasting)
        # alpha by its definition, Eq. (21): M_f'/M_brk with the true hub brake torque (the
        # line's own alpha assumes massless wheels, M_brk = tau R_f B_f - M_f'). Before the
        # brakes act (and in traction) alpha is undefined (Fig. 10).
        brake_front = z2 * em.KN if m.hub_brakes else 0.0
        alpha_defined = (regime == 'braking' and self._brake_seen and (
            not m.hub_brakes or (self._brake_front_nm > s.brake_on_nm
                                 and brake_front > s.brake_on_nm)))
        if not alpha_defined:
            alpha = alpha_sd = beta = beta_sd = math.nan
        elif m.hub_brakes and m.four_by_four:
            alpha = m_f / brake_front
            row = self._force_rows[2]
            grad = [row[0] / brake_front, row[1] / brake_front,
                    (row[2] - alpha * em.KN) / brake_front]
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
        # Table 4), the pitch moment and the feedforward force: linear in (B_f, B_r, M_f').
        # The body pitch now: the model's (Eqs. 25 and 39, with its dynamics) fused with the
        # strapdown gyro pitch; named as the true pitch of truth.csv.
        return Estimate(
            t, regime, bool(alpha_defined), b_f, bf_sd, b_r, br_sd, m_f, mf_sd,
            share, share_sd, ratio, ratio_sd, alpha, alpha_sd, beta, beta_sd, gamma, gamma_sd,
            h0, h0_sd, hsf, hsf_sd, pct, pct_sd,
            math.degrees(_dot(self._pred_coef, mean)), pred_sd,
            math.degrees(x.item(em.TH) * em.MRAD), pitch_sd,
            _dot(self._q_coef, mean), q_sd, _dot(self._ff_coef, mean), ff_sd)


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
