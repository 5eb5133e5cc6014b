"""
The force actuator of an active front suspension, in parallel with the spring-damper.

The actuator turns a force command u (N, positive lifts the body's front) into the force F_a
it applies between the front wheel centre and the body (issue #14)::

    u_d(t) = clip(u(t - T_d), -F_max, F_max)                 transport delay, force limit
    F_a'   = clip(2 pi f_c (u_d - F_a), -R_max, R_max)       first-order lag, rate limit

with f_c the bandwidth, T_d the delay, F_max the force limit and R_max the rate limit (the
``front_actuator_*`` fields of :class:`~tractor_pitch_ros.core.params.TractorParams`). The
command is held between updates (zero-order hold). The lag is integrated exactly over each
sub-step (F_a relaxes towards u_d by the factor exp(-2 pi f_c dt)), then the change is
limited to R_max dt; sub-steps of at most :data:`SUB_STEP_S` resolve the delay. Without a
command the force stays exactly 0.
"""

from __future__ import annotations

import math
from collections import deque

from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.params import TractorParams

SUB_STEP_S = 0.0005
"""Longest internal step of the actuator, s (resolves the 2 ms delay to 0.5 ms)."""


class ForceActuator:
    """First-order, delayed, force- and rate-limited actuator; F_a in N."""

    def __init__(self, params: TractorParams) -> None:
        """Take the bandwidth, delay and limits from ``params`` (``front_actuator_*``)."""
        self.omega_rad_s = 2.0 * math.pi * params.front_actuator_bandwidth_hz
        self.delay_s = params.front_actuator_delay_s
        self.force_limit_n = params.front_actuator_force_limit_n
        self.rate_limit_n_s = params.front_actuator_rate_limit_n_s
        self.force_n = 0.0
        self.t_s = 0.0
        self._commands: deque[tuple[float, float]] = deque()
        self._delayed_n = 0.0

    def command(self, t_s: float, force_n: float) -> None:
        """Take the command ``force_n`` from time ``t_s`` on (it acts ``delay_s`` later)."""
        if not math.isfinite(force_n):
            raise ParameterError(f'actuator command {force_n!r} N at t = {t_s:.4f} s: the '
                                 f'command must be finite')
        self._commands.append((t_s + self.delay_s, force_n))

    def _delayed(self, t_s: float) -> float:
        """Return the delayed, force-limited command u_d at ``t_s`` (drops older commands)."""
        while self._commands and self._commands[0][0] <= t_s + 1e-12:
            self._delayed_n = self._commands.popleft()[1]
        limit = self.force_limit_n
        return min(limit, max(-limit, self._delayed_n))

    def advance(self, step_s: float) -> float:
        """Advance the force by ``step_s`` and return it, N."""
        steps = max(1, math.ceil(step_s / SUB_STEP_S - 1e-9))
        dt = step_s / steps
        relax = 1.0 - math.exp(-self.omega_rad_s * dt)
        max_change = self.rate_limit_n_s * dt
        force = self.force_n
        for i in range(steps):
            target = self._delayed(self.t_s + i * dt)
            change = min(max_change, max(-max_change, relax * (target - force)))
            force += change
        self.t_s += step_s
        self.force_n = force
        return force
