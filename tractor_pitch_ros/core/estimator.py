"""
Online estimator of the force split B_f/B_r, alpha and the 100 % anti-dive line.

:class:`PitchEstimator` is the scheduler: it buffers the samples, ticks, resets and keeps the
inputs' health, over these parts (see ``docs/estimator.md``):

- :mod:`~tractor_pitch_ros.core.state`: the named state (names, units, priors, noise);
- :mod:`~tractor_pitch_ros.core.vehicle`: the tractor's constants and the process model;
- :mod:`~tractor_pitch_ros.core.ekf`: the generic gated EKF (Van Loan discretisation, one
  gated vector update per covariance update);
- :mod:`~tractor_pitch_ros.core.models`: one measurement model per input role (``imu``:
  accelerometer and strapdown gyro; ``brake_torque``; ``wheel_torque``: hub torque
  transducers and wheel spin; ``wheel_slip``; ``ground_speed``: radar) and the
  pseudo-measurements (the pitch relation of Eqs. 25 and 39, the quasi-static torque balance
  of the axles of Section 3.2);
- :mod:`~tractor_pitch_ros.core.outputs`: the line quantities (Eqs. 20-28), the pitch, their
  standard deviations.

Determinism: the filter is driven by the IMU tick. Other samples are buffered; an IMU sample
with stamp t predicts the mean to t and emits the estimate for t; the first IMU tick at least
``covariance_period_s`` after the last covariance update (a time, so the same at every IMU
rate) first assimilates every buffered sample with stamp < t (stamp order, ties in
:data:`ROLE_ORDER`) and the IMU samples of the light ticks before it. The actuator's force
(``front_suspension_force``), an input of the mean and not a row, drives every tick's mean
prediction instead, each sample from its stamp to the next one's; one that arrives after
the tick that covered its stamp acts from the next tick on.
At most :data:`BACKLOG_LIMIT` samples wait for a tick (beyond, the oldest of the input with
most waiting is dropped as ``thinned``). Order, duplicates and staleness compare the stamps
as integer nanoseconds (``stamp_ns`` of the samples).
Without any IMU since the last reset, the ``wheel_torque`` samples tick instead (hub
transducer set without an IMU), unless :attr:`PitchEstimator.wheel_torque_ticks` is False
(``analyze`` sets it for a recording that carries an IMU). The output depends only on the
set of messages.

Rejection reasons are snake_case, as ``/diagnostics`` shows them beside the contract's.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from tractor_pitch_ros.core import models
from tractor_pitch_ros.core.ekf import Discretiser, GatedEKF, Rows, Transition, dynamic_rows
from tractor_pitch_ros.core.measurements import ImuSample, Sample
from tractor_pitch_ros.core.models import ROLE_ORDER, InputModel
from tractor_pitch_ros.core.models.base import Prior, SensorFacts
from tractor_pitch_ros.core.models.imu import ImuModel, strapdown_rate
from tractor_pitch_ros.core.models.pseudo import PseudoMeasurements
from tractor_pitch_ros.core.models.suspension_force import SuspensionForceModel, \
    SuspensionForceSample
from tractor_pitch_ros.core.outputs import (  # noqa: F401 - the estimator's public names
    CSV_COLUMNS, EXTRA_COLUMNS, JACOBIAN_TICKS, Estimate, Outputs)
from tractor_pitch_ros.core.params import TractorParams
from tractor_pitch_ros.core.settings import (  # noqa: F401
    SETTING_NAMES, UNKNOWN_TYRES_RATIO_SD, EstimatorSettings)
from tractor_pitch_ros.core.state import (
    KN, MRAD, STATE_NAMES, X, prior_covariance, prior_mean, prior_variance,
    process_psd)
from tractor_pitch_ros.core.vehicle import PITCH_BLOCK, VehicleModel

_FD, _TH, _MBR, _DPHI = X.Fd, X.th, X.Mbr, X.dphi
_BLOCK = list(PITCH_BLOCK)
PASSIVE_PITCH_MODEL = 'passive suspension assumed (no front_suspension_force)'
"""``FilterHealth.pitch_model`` while no actuator force drives the pitch model."""

BACKLOG_LIMIT = 64
"""
Most samples buffered for one tick (the standard profile buffers about 20 between covariance
updates); beyond, :meth:`PitchEstimator._thin_backlog` drops the oldest of the fullest input.
"""

__all__ = ['CSV_COLUMNS', 'EXTRA_COLUMNS', 'JACOBIAN_TICKS', 'ROLE_ORDER', 'SETTING_NAMES',
           'Estimate', 'EstimatorSettings', 'FilterHealth', 'InputHealth', 'PitchEstimator']


@dataclass(frozen=True)
class InputHealth:
    """
    Counters of one input role.

    ``accepted`` counts the samples that passed the checks and entered an update;
    ``rejected`` counts by reason the samples refused before it and, under
    ``innovation_gate`` (or ``numerical``), the rows of accepted samples that the update's
    gate then dropped.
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
    pitch_model: str = PASSIVE_PITCH_MODEL
    """What the pitch path assumes of the front suspension: passive, or the actuator's
    force (``front_suspension_force``) in Eq. (25)."""
    weakly_observable: tuple[str, ...] = ()
    """Outputs the inputs determine too loosely for their targets, each with its cause (the
    std says how loosely; ``ok`` is not affected)."""

    @property
    def ok(self) -> bool:
        """Tell whether the filter ticks and nothing is unobservable."""
        return self.ticks > 0 and not self.unobservable


class _Input:
    """Mutable counters of one role."""

    def __init__(self) -> None:
        self.accepted = 0
        self.rejected: dict[str, int] = {}
        self.late = 0
        self.last_stamp_s = -math.inf

    def reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1


class PitchEstimator:
    """
    Extended Kalman filter of the force split, alpha and the 100 % anti-dive line.

    ``process(sample)`` consumes one decoded sample and returns an :class:`Estimate` for
    every tick (IMU sample, 500 Hz in the standard profile), otherwise ``None``. It never
    raises on bad data: NaN/Inf and out-of-range values, innovations outside the gate, and
    samples too old are rejected and counted (:meth:`health`). A tick older than the last
    one resets the filter (time went backwards, e.g. a bag replayed again).

    ``inputs`` are the measurement models (default :data:`~.models.INPUT_MODELS`, in the
    order samples with equal stamps are assimilated; the IMU model must be among them).
    """

    def __init__(self, params: TractorParams, settings: Optional[EstimatorSettings] = None,
                 inputs: Optional[Sequence[type[InputModel]]] = None) -> None:
        """Set up the models of ``params`` with ``settings`` (defaults: standard profile)."""
        inputs = models.INPUT_MODELS if inputs is None else inputs
        self.wheel_torque_ticks = True
        """
        Whether ``wheel_torque`` samples tick while no IMU has been seen since the last reset
        (a hub transducer set without an IMU). A caller that knows the recording carries an
        IMU sets it False before the first sample, so that a ``wheel_torque`` message that
        happens to come first does not tick (and the output does not depend on which topic
        arrives first).
        """
        self.params = params
        self.settings = settings or EstimatorSettings()
        s = self.settings
        self.model = dataclasses.replace(
            VehicleModel.from_params(params, s.rolling_radius_deflection_share,
                                     bool(s.tyre_dynamics), s.tyre_damping_n_s_m),
            slip_load_exponent_front=s.slip_load_exponent_front,
            slip_load_exponent_rear=s.slip_load_exponent_rear)
        self._models = {m.sample_type: m(self.model, s) for m in inputs}
        self._roles = tuple(m.role for m in inputs)
        self._order = {role: i for i, role in enumerate(self._roles)}
        self._role_of = {m.sample_type: m.role for m in inputs}
        self._stale_limit = {m.role: m.stale_limit_s for m in self._models.values()}
        self._late_limit_ns = round(s.late_limit_s * 1e9)
        self._max_step_ns = round(s.max_step_s * 1e9)
        self._imu: ImuModel = self._models[ImuModel.sample_type]  # type: ignore[assignment]
        self._pseudo = PseudoMeasurements(self.model, s)
        self._suspension: Optional[SuspensionForceModel] = self._models.get(  # type: ignore
            SuspensionForceModel.sample_type)
        self._force_role = self._suspension.role if self._suspension is not None else None
        self._force_responses: dict[int, np.ndarray] = {}
        self._spin_responses: dict[int, np.ndarray] = {}
        self.facts = SensorFacts()
        a = self.model.continuous()
        self._disc = Discretiser(a, process_psd(s, self.model), (X.Fd, X.Md))
        self._dyn_rows = dynamic_rows(a)
        self._prior_var = prior_variance(s, self.model)
        self._steps: dict[tuple[int, float, float], tuple[Transition, np.ndarray]] = {}
        self._inputs = {role: _Input() for role in self._roles}
        self._resets = 0
        self._last_reset_reason = 'start'
        self._ekf = GatedEKF(prior_mean(s, self.model), prior_covariance(s, self.model),
                             s.gate_probability, s.gate_max_consecutive, self._prior_var)
        self.outputs = Outputs(params, self.model, s, self._ekf, self.facts)
        self._outputs_at = self.outputs.estimate
        self._clear()

    @property
    def x(self) -> np.ndarray:
        """Return the state (internal units, :mod:`~tractor_pitch_ros.core.state`)."""
        return self._ekf.x

    @property
    def P(self) -> np.ndarray:  # noqa: N802 - the covariance's usual name
        """Return its covariance."""
        return self._ekf.P

    # ----------------------------------------------------------------- state handling
    def _clear(self) -> None:
        s = self.settings
        self._ekf.restart(prior_mean(s, self.model), prior_covariance(s, self.model))
        self._t: Optional[float] = None
        self._t_ns: Optional[int] = None  # the last tick's stamp, integer ns
        self._buffer: list[tuple[float, int, Sample]] = []
        self._imu_seen = False
        self._ticks = 0
        self.facts.clear()
        self._nis_sum = 0.0
        self._nis_count = 0
        self.outputs.clear()
        self._active_until = -math.inf
        self._accel_nis = 1.0
        self._gyro_prev = math.nan
        self._pending: list[ImuSample] = []
        self._cov_updates = 0
        self._t_cov: Optional[float] = None
        self._fd_sum = 0.0
        self._df_sum = 0.0
        self._share_extra = 0.0
        self._tick_period = 0.002
        self._gyro_rate = 0.0
        self._suspension_live = False
        # Actuator force samples (stamp ns, N) not yet reached by a tick, in stamp order;
        # the stamp up to which the mean has been predicted.
        self._force_queue: list[tuple[int, float]] = []
        self._mean_ns: Optional[int] = None
        self._last_estimate: Optional[Estimate] = None
        self._cov_due = -math.inf

    def reset(self, reason: str) -> None:
        """Forget the state (back to the priors) and the buffered samples; count the reset."""
        self._resets += 1
        self._last_reset_reason = reason
        self._clear()

    # ----------------------------------------------------------------- public API
    def process(self, sample: Sample) -> Optional[Estimate]:
        """Consume one sample; an :class:`Estimate` at each tick, else ``None``."""
        role = self._role_of.get(type(sample))
        if role is None:
            return None
        inp = self._inputs[role]
        stamp = sample.stamp_s
        if not isinstance(stamp, float) or not math.isfinite(stamp):
            inp.reject('bad_stamp')
            return None
        # Order, duplicates and staleness in integer nanoseconds: float seconds resolve only
        # about 240 ns at Unix-epoch times. A sample made without them: from its seconds.
        ns = getattr(sample, 'stamp_ns', -1)
        if ns < 0:
            ns = round(stamp * 1e9)
        last_ns = self._t_ns
        is_tick = role == 'imu' or (role == 'wheel_torque' and self.wheel_torque_ticks
                                    and not self._imu_seen)
        if role == 'imu':
            self._imu_seen = True
        if not is_tick:
            if last_ns is not None and ns < last_ns - self._late_limit_ns:
                inp.reject('stale')
                return None
            if last_ns is not None and ns < last_ns:
                inp.late += 1
            if role == self._force_role:
                self._queue_suspension_force(sample, ns)  # type: ignore[arg-type]
                return None
            self._buffer.append((stamp, self._order[role], sample))
            if len(self._buffer) > BACKLOG_LIMIT:
                self._thin_backlog()
            return None
        if last_ns is not None:
            if ns < last_ns:
                self.reset(f'time went backwards on {role}: {stamp:.6f} s after '
                           f'{self._t:.6f} s')
                self._imu_seen = role == 'imu'
            elif ns == last_ns:
                inp.reject('duplicate_stamp')
                return None
            elif ns - last_ns > self._max_step_ns:
                self.reset(f'gap of {(ns - last_ns) * 1e-9:.3f} s on {role}')
                self._imu_seen = role == 'imu'
        self._t_ns = ns
        return self._tick(role, sample)

    def _thin_backlog(self) -> None:
        """
        Bound the work of the next tick: drop the oldest buffered sample of the fullest role.

        Called when more than :data:`BACKLOG_LIMIT` samples wait for a tick (a burst, an
        overload, an IMU silent while the other inputs go on); the newest samples of each
        input are kept, and each dropped one is counted as ``thinned``.
        """
        counts: dict[int, int] = {}
        for _, order, _ in self._buffer:
            counts[order] = counts.get(order, 0) + 1
        fullest = max(counts, key=counts.__getitem__)
        oldest = min((i for i, b in enumerate(self._buffer) if b[1] == fullest),
                     key=lambda i: self._buffer[i][0])
        self._inputs[self._roles[fullest]].reject('thinned')
        del self._buffer[oldest]

    @property
    def last_nis(self) -> tuple[float, int]:
        """
        Normalised innovation squared of the last tick's update and its degrees of freedom.

        Pseudo-measurements are included; a consistent filter averages NIS/dof near 1.
        """
        return self._nis_sum, self._nis_count

    @property
    def covariance_updates(self) -> int:
        """Count the covariance updates since the last reset."""
        return self._cov_updates

    def health(self) -> FilterHealth:
        """Counters, staleness, the sensor set in use and the unobservable quantities."""
        t = self._t if self._t is not None else -math.inf
        inputs = {}
        for role, inp in self._inputs.items():
            inputs[role] = InputHealth(inp.accepted, dict(inp.rejected), inp.late,
                                       inp.last_stamp_s, self._stale(role, t))
        std = self._ekf.std()
        state = {name: (float(self.x[i]), float(std[i])) for i, name in enumerate(STATE_NAMES)}
        pitch_model = PASSIVE_PITCH_MODEL
        if self._suspension_live:
            pitch_model = (f'active suspension: front_suspension_force '
                           f'{self.facts.suspension_force_n:.0f} N in Eq. (25)')
        elif self._suspension is not None and self._inputs[self._suspension.role].accepted:
            pitch_model = 'passive suspension assumed (front_suspension_force stale)'
        return FilterHealth(inputs, self._ticks, self._resets, self._last_reset_reason, t,
                            self._sensor_set(t), self._unobservable(t), self._ekf.condition(),
                            state, pitch_model, self._weakly_observable(std))

    # ----------------------------------------------------------------- bookkeeping
    def _stale(self, role: str, t: float) -> bool:
        last = self._inputs[role].last_stamp_s
        return not math.isfinite(last) or t - last > self._stale_limit[role]

    def _active(self, t: float) -> set[str]:
        return {role for role in self._roles if not self._stale(role, t)}

    def _sensor_set(self, t: float) -> str:
        """Name the live inputs (wheel_torque by what it carries, the IMU with its orientation)."""
        active = self._active(t)
        facts = self.facts
        if 'wheel_torque' in active and facts.hub_torque_recent:
            return 'hub transducers' + (' + brake torque' if 'brake_torque' in active else '')
        names = {'wheel_torque': 'wheel speeds' if facts.wheel_speed_recent else '',
                 'imu': 'imu with orientation' if facts.orientation_recent else 'imu'}
        parts = [names.get(r, r) for r in self._roles if r in active]
        return ' + '.join(p for p in parts if p) or 'none'

    def _unobservable(self, t: float) -> tuple[str, ...]:
        """Quantities that currently rest on priors (their std grows with time)."""
        active = self._active(t)
        hub = 'wheel_torque' in active and self.facts.hub_torque_recent
        out = []
        if 'imu' not in active:
            # Without the IMU nothing measures the pitch (the gyro) or its gravity leak.
            out += ['pitch', 'accelerometer bias']
            if not hub:
                out += ['total force', 'front share']
        if self.model.hub_brakes and 'brake_torque' not in active:
            out.append('alpha (no brake torque)')
        if not ({'ground_speed', 'wheel_slip'} & active) and not (
                'wheel_torque' in active and self.facts.wheel_speed_recent):
            out.append('ground speed')
        return tuple(out)

    def _weakly_observable(self, std: np.ndarray) -> tuple[str, ...]:
        """
        Name the front share when its std exceeds ``weak_share_std``, with the likely cause.

        Without hub torque transducers the split rests on the slips: their common level on
        the radar scale, their difference on the front/rear slip stiffness ratio. The cause
        named is the radar scale while its std is above half its prior, else the ratio:
        unknown at the default uncertainty, else declared to ``slip_stiffness_ratio_sd``.
        """
        last = self._last_estimate
        s = self.settings
        if last is None or not last.bf_share_std > s.weak_share_std:
            return ()
        if std[X.s] > 0.5 * s.radar_scale_prior:
            cause = 'radar scale unknown'
        elif s.slip_stiffness_ratio_sd >= UNKNOWN_TYRES_RATIO_SD:
            cause = 'front/rear slip stiffness ratio unknown'
        else:
            cause = (f'front/rear slip stiffness ratio declared to only '
                     f'{100.0 * s.slip_stiffness_ratio_sd:.0f} %')
        return (f'front share weakly observable (std {last.bf_share_std:.3f}): {cause}',)

    # ----------------------------------------------------------------- prediction
    def _predict_mean(self, t: float) -> None:
        """Propagate the mean to ``t`` (every tick); the gyro rate drives the body pitch."""
        if self._t is None:
            self._t = self._t_cov = t
            self._mean_ns = self._t_ns
            self._suspension_force_step(self._t_ns)  # type: ignore[arg-type]
            return
        dt = t - self._t
        if dt <= 0.0:
            return
        ekf = self._ekf
        self._fd_sum += abs(ekf.x.item(_FD)) * dt
        spin = self.model.spin_reaction_rates(ekf.x.tolist()) if self.model.tyre_dynamics \
            else None
        total = ekf.x.item(X.F)
        ekf.predict_mean(self._disc(dt)[0])
        if self._share_extra:
            # The process model splits a change of F at s_0; the front takes s(x) of it
            # (s held from the last covariance update, :meth:`_with_change_share`).
            change = ekf.x.item(X.F) - total
            ekf.x[X.Bf] += self._share_extra * change
            self._df_sum += change
        if spin is not None:
            # The wheels' reaction while the slip builds up (held over the interval).
            ekf.x += self._spin_reaction_response(dt) @ spin
        if self._force_queue or self.facts.suspension_force_n:
            # The actuator's force, as sampled over the interval, drives the suspension pitch.
            ekf.x[_BLOCK] += self._suspension_force_step(self._t_ns)  # type: ignore[arg-type]
        self._mean_ns = self._t_ns
        # Strapdown: the gyro rate of this tick interval drives the body pitch.
        ekf.x[_TH] += self._gyro_rate * dt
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
        ekf = self._ekf
        # Manoeuvre detection: the total force may change fast only while the brake torque
        # or the accelerometer says it does; at steady state a quiet force model lets the
        # gyro bias and the pitch be told apart from a tyre pitch rate.
        manoeuvre = self._t <= self._active_until
        jerk = s.force_jerk_psd if manoeuvre else s.force_jerk_quiet_psd
        braking = self.facts.brake_front_nm + ekf.x.item(_MBR) * KN > s.brake_on_nm
        drive = s.drive_torque_braking_psd if braking else s.drive_torque_psd
        fd = self._fd_sum / dt
        self._fd_sum = 0.0
        step, q = self._process_step(dt, jerk, drive)
        if self.model.four_by_four:
            step, q = self._with_change_share(step, q)
        ekf.predict_covariance(step, q)
        ekf.add_noise(X.th, (s.gyro_noise_rad_s / MRAD) ** 2 * dt * self._tick_period)
        if self._suspension_live:
            ekf.add_noise(_DPHI, self._suspension.rate_psd(  # type: ignore[union-attr]
                self.facts.suspension_force_n) * dt)
        # The pitch model's error drifts slowly, fast only while the forces change.
        ekf.add_noise(X.pe, ((s.pitch_model_drift_rad_s / MRAD) ** 2
                             + (s.transient_pitch_s * fd / MRAD) ** 2
                             / s.model_error_time_s) * dt)
        # The split of a force change is uncertain: B_f' = (share_0 + e) F'. Over a
        # manoeuvre's build-up e holds (B_f's variance grows by d(sd^2 F^2) = 2 sd^2 |F F'|
        # dt: sd F after a build-up from 0 to F, however long it takes; an e drawn afresh
        # every period would leave sd F sqrt(period / duration), so a slow build-up would
        # pin B_f to share_0); outside, e ~ N(0, sd^2) per covariance period.
        if manoeuvre:
            ekf.add_noise(X.Bf, 2.0 * s.front_share_build_up_sd ** 2
                          * abs(ekf.x.item(X.F) * fd) * dt)
        else:
            ekf.add_noise(X.Bf, (s.front_share_change_sd * fd * dt) ** 2)
        ekf.cap()
        self._t_cov = self._t

    def _with_change_share(self, step: Transition, q: np.ndarray
                           ) -> tuple[Transition, np.ndarray]:
        """
        Phi and Q_d with the front share s(x) of a change of F instead of s_0 (4x4).

        B_f(t + dt) = B_f + s (F(t + dt) - F(t)) (:meth:`VehicleModel.change_front_share`):
        Phi's B_f row gains (s - s_0) (Phi_F - e_F) and dF ds/dc at the compliances (dF the
        mean's change since the last update, which took s - s_0 of it too), and the noise F
        takes reaches B_f by s - s_0 more. The new s holds for the mean until the next update.
        """
        extra = self._share_extra
        share, d_cf, d_cr = self.model.change_front_share(self._ekf.x.tolist())
        self._share_extra = share - self.model.nominal_front_share
        change, self._df_sum = self._df_sum, 0.0
        if not extra and not change:
            return step, q
        phi = step.phi.copy()
        phi[X.Bf] += extra * phi[X.F]
        phi[X.Bf, X.F] -= extra
        phi[X.Bf, X.cf] += change * d_cf
        phi[X.Bf, X.cr] += change * d_cr
        q = q.copy()
        q[X.Bf] += extra * q[X.F]
        q[:, X.Bf] += extra * q[:, X.F]
        return Transition.of(phi, step.dyn_rows), q

    def _queue_suspension_force(self, sample: SuspensionForceSample, ns: int) -> None:
        """Check an actuator force sample and queue it for the mean prediction of the ticks."""
        inp = self._inputs[self._force_role]  # type: ignore[index]
        reason = self._suspension.check(sample)  # type: ignore[union-attr]
        if reason is not None:
            inp.reject(reason)
            return
        inp.accepted += 1
        inp.last_stamp_s = max(inp.last_stamp_s, sample.stamp_s)
        bisect.insort(self._force_queue, (ns, sample.force_n))
        if len(self._force_queue) > BACKLOG_LIMIT:
            del self._force_queue[0]
            inp.reject('thinned')

    def _suspension_force_step(self, t_ns: int) -> np.ndarray:
        """
        Return what the actuator's force adds to the pitch block up to the tick ``t_ns``.

        Internal units (:data:`~tractor_pitch_ros.core.vehicle.PITCH_BLOCK`). Each sample
        holds its force from its stamp to the next sample's (the zero-order hold of the
        sampled force, as the truth applied it between the samples); the force held at the
        interval's start (0 while the input is stale) acts until the first sample inside the
        interval. A force f held over [a, b] adds f (G(t - a) - G(t - b)) at t, G the
        response to a force held from rest (:meth:`_suspension_force_response`). The samples
        up to ``t_ns`` are consumed; the last of them is the force measured now.
        """
        start_ns = self._mean_ns if self._mean_ns is not None else t_ns
        force = self.facts.suspension_force_n
        response = self._suspension_force_response
        delta = np.zeros(len(_BLOCK))
        held_from = start_ns
        used = 0
        for ns, value in self._force_queue:
            if ns > t_ns:
                break
            used += 1
            if ns > held_from:
                if force:
                    delta += force * (response((t_ns - held_from) * 1e-9)
                                      - response((t_ns - ns) * 1e-9))
                held_from = ns
            force = value
            self.facts.suspension_force_measured_n = value
        if used:
            del self._force_queue[:used]
        if force and held_from < t_ns:
            delta += force * response((t_ns - held_from) * 1e-9)
        return delta

    def _suspension_force_response(self, dt: float) -> np.ndarray:
        """Return the pitch block per N of actuator force held over ``dt`` (cached per us)."""
        key = int(round(dt * 1e6))
        response = self._force_responses.get(key)
        if response is None:
            response = self.model.suspension_force_response(dt)
            if len(self._force_responses) < 1024:
                self._force_responses[key] = response
        return response

    def _spin_reaction_response(self, dt: float) -> np.ndarray:
        """Return what a held extra spin (front, rear) adds over ``dt``, N x 2 per rad/s^2."""
        key = int(round(dt * 1e6))
        response = self._spin_responses.get(key)
        if response is None:
            response = np.zeros((len(self._ekf.x), 2))
            response[_BLOCK] = np.array(self.model.spin_reaction_response(dt)).T
            if len(self._spin_responses) < 1024:
                self._spin_responses[key] = response
        return response

    def _hold_suspension_force(self, t: float) -> None:
        """Set the actuator force of the outputs at ``t`` and the next interval (0 if stale)."""
        sus = self._suspension
        self._suspension_live = sus is not None and not self._stale(sus.role, t)
        self.facts.suspension_force_n = (self.facts.suspension_force_measured_n
                                         if self._suspension_live else 0.0)

    def _process_step(self, dt: float, jerk_psd: float, drive_psd: float
                      ) -> tuple[Transition, np.ndarray]:
        """
        Return Phi (by its dynamic rows) and Q_d over ``dt`` (cached).

        Q_d is for the given force jerk and engine torque intensities: Van Loan's Q_d is
        linear in them (:class:`~tractor_pitch_ros.core.ekf.Discretiser`). The front and
        rear compliances drift together (one tyre family, one surface).
        """
        key = (int(round(dt * 1e6)), jerk_psd, drive_psd)
        step = self._steps.get(key)
        if step is None:
            s = self.settings
            phi, base, (unit_fd, unit_md) = self._disc(dt)
            q = base + jerk_psd * unit_fd
            if drive_psd:
                q += drive_psd * unit_md
            # Each compliance's drift scales with its prior (state.py), the covariance with
            # the product of the two scales, which is 1: their ratio drifts only at
            # compliance_difference_psd, whatever ratio is declared.
            common = max(s.compliance_psd - 0.5 * s.compliance_difference_psd, 0.0) * dt
            q[X.cf, X.cr] += common
            q[X.cr, X.cf] += common
            step = (Transition.of(phi, self._dyn_rows), q)
            if len(self._steps) < 1024:
                self._steps[key] = step
        return step

    # ----------------------------------------------------------------- the tick
    def _tick(self, role: str, sample: Sample) -> Optional[Estimate]:
        t = sample.stamp_s
        self._nis_sum = 0.0
        self._nis_count = 0
        if self._t is not None:
            self._tick_period = t - self._t
        imu_ok = False
        if role == 'imu':
            reason = self._imu.check(sample)  # type: ignore[arg-type]
            imu_ok = reason is None
            if imu_ok:
                # A rejected sample holds the last rate.
                self._gyro_rate, self._gyro_prev = strapdown_rate(
                    sample.gyro_y_rad_s, self._gyro_prev)  # type: ignore[union-attr]
            else:
                self._inputs['imu'].reject(reason)  # type: ignore[arg-type]
        else:
            self._gyro_rate = 0.0
        self._predict_mean(t)
        if role == 'imu' and self._ticks and t < self._cov_due - 1e-6:
            # A light tick: the mean moves on; its IMU sample (and what is buffered) waits
            # for the next covariance update.
            if imu_ok:
                self._pending.append(sample)  # type: ignore[arg-type]
            self._ticks += 1
            return self._estimate(t)
        # The updates keep to a grid of covariance_period_s (the first tick at or after each
        # grid time), so they average that period at any IMU rate.
        period = self.settings.covariance_period_s
        self._cov_due = (self._cov_due + period if t < self._cov_due + period
                         else t + period)
        tick_dt = t - self._t_cov
        self._predict_cov()
        self._cov_updates += 1
        ekf = self._ekf
        # The rows are all linearised at this prior (x changes only in the update).
        prior = Prior(ekf.x.tolist(), ekf, self._ticks == 0, self._gyro_rate,
                      lambda r: not self._stale(r, t))
        rows = Rows()
        for pending in self._pending:
            self._assimilate('imu', pending, t - pending.stamp_s, prior, rows)
        self._pending = []
        if self._buffer:
            # Every buffered sample older than the tick, in stamp order (ties: ROLE_ORDER),
            # linearised at the tick; the models account for the sample's age.
            due = sorted((b for b in self._buffer if b[0] < t), key=lambda b: (b[0], b[1]))
            self._buffer = [b for b in self._buffer if b[0] >= t]
            for stamp, _, buffered in due:
                self._assimilate(self._role_of[type(buffered)], buffered, t - stamp, prior,
                                 rows)
        if role != 'imu' or imu_ok:
            self._assimilate(role, sample, 0.0, prior, rows)
        self._pseudo.add_rows(prior.x, tick_dt, imu_ok, self.facts.brake_seen, rows)
        self._update(rows, prior)
        if not ekf.symmetrise_and_check():
            self.reset('covariance lost positive definiteness')
            return None
        self._ticks += 1
        return self._estimate(t)

    def _assimilate(self, role: str, sample: Sample, age_s: float, prior: Prior, rows: Rows
                    ) -> None:
        inp = self._inputs[role]
        reason = self._models[type(sample)].assimilate(sample, age_s, prior, self.facts, rows)
        if reason is None:
            inp.accepted += 1
            inp.last_stamp_s = max(inp.last_stamp_s, sample.stamp_s)
        else:
            inp.reject(reason)

    def _update(self, rows: Rows, prior: Prior) -> None:
        """Update with every row of the tick; detect manoeuvres on the NIS."""
        if not len(rows):
            return
        result = self._ekf.update(rows)
        s = self.settings
        if prior.accel_rows or prior.brake_rows:
            values = result.nis
            # A running mean over manoeuvre_nis_time_s, whatever the IMU rate.
            weight = -math.expm1(-self._tick_period / s.manoeuvre_nis_time_s)
            for i in prior.accel_rows:
                self._accel_nis += weight * (min(values[i], 100.0) - self._accel_nis)
                if self._accel_nis > s.manoeuvre_nis:
                    self._active_until = self._t + s.manoeuvre_hold_s
            if any(values[i] > 2.25 * s.manoeuvre_nis for i in prior.brake_rows):
                self._active_until = self._t + s.manoeuvre_hold_s
        for group, reason in result.gated:
            self._inputs[group].reject(reason)
        if result.dof:
            self._nis_sum = result.nis_sum
            self._nis_count = result.dof

    def _estimate(self, t: float) -> Estimate:
        if self._suspension is not None:
            self._hold_suspension_force(t)
        self._last_estimate = self._outputs_at(t, self._ticks, self._cov_updates)
        return self._last_estimate
