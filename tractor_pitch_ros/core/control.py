"""
Reference controller of an active front suspension (issue #14).

Feedforward from the estimator plus pitch feedback, with saturation, anti-windup and a
smooth fade of a stale feedforward.

The command (N, positive lifts the body's front, like the actuator force F_a) is::

    u = w (F_ff + T_lead dF_ff/dt) + k_p phi + k_d phi' + I,    I' = k_i phi (not winding up)
    u_cmd = clip(u, -F_max, F_max)

with F_ff the estimator's front force that holds the body level (``pitch_feedforward``
``force.z``: Q/l of Eq. 25 plus the tyres' part of Eq. 39), phi the estimated body pitch
(rad, nose down positive), phi' the IMU pitch rate (rad/s) and w in [0, 1] the weight of the
feedforward. A nose-down pitch asks for a lifting force, so the gains are positive.

Lead: holding the body level takes F_a = F_ff at every instant (Eq. 25 with phi = 0), but
the force reaches the body late: the actuator's first-order lag (1 / (2 pi 8 Hz) = 20 ms),
its 2 ms delay, the loop's 1-2 ms and the estimator's lag of the forces in a build-up (12 ms
in the simulated -0.5 g runs). ``feedforward_lead_s`` T_lead advances F_ff by its rate
(the difference of consecutive feedforwards over their stamps, low-passed over
``feedforward_rate_time_s``); it acts only while the forces change.

Anti-windup: the integral stops growing while the command is saturated in the direction it
pushes (conditional integration), and is itself held within +-F_max. Fade: w rises to 1 and
falls to 0 linearly over ``fade_time_s``: it falls while the feedforward is older than
``stale_after_s`` or undefined (NaN), holding the last defined value, and rises again once a
fresh one arrives. A NaN input never reaches the command: a NaN pitch drops the P term and
holds the integral, a NaN rate drops the D term.

Confidence: an estimate whose std says it is not yet worth acting on (the filter converging
after a start or a reset) is treated as undefined: a body pitch with a std above
``max_pitch_std_rad``, or within it for less than ``pitch_settle_s`` yet, as a NaN pitch; a
feedforward with a std above ``max_feedforward_std_n`` as a NaN feedforward (it does not
fade in, or fades out).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from tractor_pitch_ros.core.fields import choice, num, validate

CONTROLLER_MODES = ('passive', 'feedback', 'feedforward', 'both')
"""passive: command 0; feedback: PD(+I) only; feedforward: F_ff only; both: the sum."""


@dataclass(frozen=True)
class ControllerSettings:
    """Gains and limits of the reference controller (SI units)."""

    mode: str = choice('both', 'what the command contains: passive (0), feedback, '
                       'feedforward or both', CONTROLLER_MODES)
    pitch_gain_n_rad: float = num(3.0e5, 'N/rad', 'k_p: command per rad of estimated body '
                                  'pitch', 0.0, 1.0e9)
    pitch_rate_gain_n_s_rad: float = num(2.0e4, 'N s/rad', 'k_d: command per rad/s of IMU '
                                         'pitch rate', 0.0, 1.0e9)
    pitch_integral_gain_n_rad_s: float = num(6.0e5, 'N/(rad s)', 'k_i: integral of the '
                                             'estimated body pitch', 0.0, 1.0e10)
    feedforward_gain: float = num(1.0, '1', 'weight of the estimator\'s feedforward force',
                                  0.0, 2.0)
    force_limit_n: float = num(15000.0, 'N', 'saturation of the command either way',
                               0.0, 1.0e7, low_open=True)
    stale_after_s: float = num(0.1, 's', 'a feedforward older than this fades out',
                               0.0, 60.0, low_open=True)
    fade_time_s: float = num(0.3, 's', 'time the feedforward takes to fade fully in or out',
                             0.0, 60.0, low_open=True)
    feedforward_lead_s: float = num(0.03, 's', 'T_lead: the feedforward is advanced by its '
                                    'rate times this (the lags between estimate and body)',
                                    0.0, 1.0)
    feedforward_rate_time_s: float = num(0.005, 's', 'time constant of the low-pass of the '
                                         'feedforward\'s rate', 0.0, 1.0, low_open=True)
    max_pitch_std_rad: float = num(0.005, 'rad', 'the estimated body pitch is used (P and I '
                                   'terms) only while its std is at most this', 0.0, 10.0,
                                   low_open=True)
    pitch_settle_s: float = num(0.2, 's', 'the estimated body pitch is used only once its std '
                                'has been within max_pitch_std_rad this long', 0.0, 60.0)
    max_feedforward_std_n: float = num(1000.0, 'N', 'the feedforward is taken only while its '
                                       'std is at most this', 0.0, 1.0e7, low_open=True)

    def __post_init__(self) -> None:
        """Validate every field (ParameterError naming it)."""
        validate(self, qualify=True)


CONTROLLER_FIELD_NAMES: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(ControllerSettings))
"""The parameters of ``suspension_controller`` (its gains and limits)."""


class SuspensionController:
    """The controller's state: integral, feedforward weight, last feedforward and its time."""

    def __init__(self, settings: ControllerSettings) -> None:
        """Start at rest: no integral, no feedforward (weight 0)."""
        self.settings = settings
        self.integral_n = 0.0
        self.weight = 0.0
        self.feedforward_n = 0.0
        self.feedforward_rate_n_s = 0.0
        self._ff_time_s = -math.inf
        self._pitch_good_since_s = math.inf
        self._last_s: float | None = None
        self._feedback = settings.mode in ('feedback', 'both')
        self._feedforward = settings.mode in ('feedforward', 'both')

    def set_feedforward(self, t_s: float, force_n: float, std_n: float = 0.0) -> None:
        """Take the estimator's feedforward force at ``t_s``; NaN or too uncertain: ignored."""
        s = self.settings
        if not (math.isfinite(force_n) and std_n <= s.max_feedforward_std_n):
            return
        dt = t_s - self._ff_time_s
        if 0.0 < dt <= s.stale_after_s:
            share = dt / (s.feedforward_rate_time_s + dt)
            rate = (force_n - self.feedforward_n) / dt
            self.feedforward_rate_n_s += share * (rate - self.feedforward_rate_n_s)
        elif dt > s.stale_after_s:
            self.feedforward_rate_n_s = 0.0       # after a gap: no rate to lead with
        self.feedforward_n = force_n
        self._ff_time_s = t_s

    def update(self, t_s: float, pitch_rad: float, pitch_rate_rad_s: float,
               pitch_std_rad: float = 0.0) -> float:
        """Return the command at ``t_s`` (always finite, within the force limit), N."""
        s = self.settings
        if not (math.isfinite(pitch_rad) and pitch_std_rad <= s.max_pitch_std_rad):
            self._pitch_good_since_s = math.inf           # nan std: not known to be good
        elif self._pitch_good_since_s == math.inf:
            self._pitch_good_since_s = t_s
        if not t_s - self._pitch_good_since_s >= s.pitch_settle_s:
            pitch_rad = math.nan
        dt = 0.0 if self._last_s is None else max(0.0, t_s - self._last_s)
        self._last_s = t_s
        if s.mode == 'passive':
            return 0.0
        fresh = t_s - self._ff_time_s <= s.stale_after_s
        rate = dt / s.fade_time_s
        self.weight = min(1.0, self.weight + rate) if fresh else max(0.0, self.weight - rate)
        u = 0.0
        if self._feedforward:
            lead = s.feedforward_lead_s * self.feedforward_rate_n_s if fresh else 0.0
            u = s.feedforward_gain * self.weight * (self.feedforward_n + lead)
        pitch_ok = math.isfinite(pitch_rad)
        if self._feedback:
            if pitch_ok:
                u += s.pitch_gain_n_rad * pitch_rad
            if math.isfinite(pitch_rate_rad_s):
                u += s.pitch_rate_gain_n_s_rad * pitch_rate_rad_s
            u += self.integral_n
        limit = s.force_limit_n
        command = min(limit, max(-limit, u))
        if self._feedback and pitch_ok:
            step = s.pitch_integral_gain_n_rad_s * pitch_rad * dt
            winding = (u > limit and step > 0.0) or (u < -limit and step < 0.0)
            if not winding:
                self.integral_n = min(limit, max(-limit, self.integral_n + step))
        return command
