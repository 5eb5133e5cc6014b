"""
What every measurement model shares: the linearisation point, the sensor facts, the base class.

A model turns one sample into scalar rows of the filter's update
(:class:`~tractor_pitch_ros.core.ekf.Rows`: indices, Jacobian entries, residual, variance),
as a function of the prior state and of the sample's age (the time from its stamp to the
tick the state is at), or refuses it with a reason (snake_case, as ``/diagnostics`` shows
it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Optional

import numpy as np

from tractor_pitch_ros.core.ekf import GatedEKF, Rows
from tractor_pitch_ros.core.settings import EstimatorSettings
from tractor_pitch_ros.core.vehicle import VehicleModel


@dataclass
class SensorFacts:
    """What one model's samples tell the others, the process noise and the outputs."""

    brake_seen: bool = False
    """A brake torque sample was accepted since the last reset."""
    brake_front_nm: float = 0.0
    """The last measured front service brake torque (both wheels), N m."""
    hub_torque_recent: bool = False
    """The last ``wheel_torque`` sample carried a hub torque."""
    wheel_speed_recent: bool = False
    """The last ``wheel_torque`` sample carried a wheel speed."""
    orientation_recent: bool = False
    """The last assimilated ``imu`` sample carried an orientation that was used."""
    suspension_force_measured_n: float = math.nan
    """The last accepted ``front_suspension_force``, N (nan: none since the last reset)."""
    suspension_force_n: float = 0.0
    """The actuator force F_a the pitch model applies now, N (0 without a live input)."""

    def clear(self) -> None:
        """Forget every fact (at a reset)."""
        self.__init__()  # type: ignore[misc]


class Prior:
    """
    The linearisation point of one covariance update, as the models read it.

    ``x`` is the state predicted to the tick as plain floats (cheaper to index and compute
    with than numpy scalars); every row of the update is linearised there. ``live(role)``
    tells whether an input role is not stale at the tick; ``cache`` keeps rows a model
    evaluates once per update however many samples use them; the rows listed in
    ``accel_rows`` and ``brake_rows`` feed the manoeuvre detection with their NIS.
    """

    __slots__ = ('x', 'ekf', 'first_update', 'gyro_rate_mrad_s', 'live', 'cache',
                 'accel_rows', 'brake_rows')

    def __init__(self, x: list[float], ekf: GatedEKF, first_update: bool,
                 gyro_rate_mrad_s: float, live: Callable[[str], bool]) -> None:
        """Linearise at ``x`` (the state predicted to the tick)."""
        self.x = x
        self.ekf = ekf
        self.first_update = first_update
        self.gyro_rate_mrad_s = gyro_rate_mrad_s
        self.live = live
        self.cache: dict[Any, Any] = {}
        self.accel_rows: list[int] = []
        self.brake_rows: list[int] = []


class InputModel:
    """
    The model of one input role: its sample type, checks, rows and staleness limit.

    Subclasses set :attr:`role`, :attr:`sample_type` and :attr:`stale_setting` (the
    :class:`EstimatorSettings` field of the staleness limit) and implement
    :meth:`assimilate`.
    """

    role: ClassVar[str]
    sample_type: ClassVar[type]
    stale_setting: ClassVar[str]

    def __init__(self, vehicle: VehicleModel, settings: EstimatorSettings) -> None:
        """Bind the vehicle's constants and the settings."""
        self.vehicle = vehicle
        self.settings = settings
        self.stale_limit_s: float = getattr(settings, self.stale_setting)

    def assimilate(self, sample: Any, age_s: float, prior: Prior, facts: SensorFacts,
                   rows: Rows) -> Optional[str]:
        """Check ``sample``, add its rows; return ``None`` or the reason it is refused."""
        raise NotImplementedError


class SampleInterval:
    """
    The interval a sample of one input stands for: its stamp minus its predecessor's, s.

    A model error correlated over ``model_error_time_s`` enters each sample with its variance
    times ``model_error_time_s / interval`` (:meth:`factor`), so that the information per
    second is the error's whatever the input's rate. The first sample, one out of stamp order
    (or after a replay's restart) and one after a gap longer than the correlation time take
    ``nominal_s``.
    """

    __slots__ = ('correlation_s', 'nominal_s', 'last_s')

    def __init__(self, correlation_s: float, nominal_rate_hz: float) -> None:
        """Correlation time of the model error and the input's nominal rate."""
        self.correlation_s = correlation_s
        self.nominal_s = min(1.0 / nominal_rate_hz, correlation_s)
        self.last_s = -math.inf

    def advance(self, stamp_s: float) -> float:
        """Take the sample stamped ``stamp_s``; return the interval it stands for, s."""
        interval = stamp_s - self.last_s
        self.last_s = stamp_s           # time going backwards (a replay) starts afresh
        if not 1e-5 <= interval <= self.correlation_s:
            interval = self.nominal_s
        return interval

    def factor(self, stamp_s: float) -> float:
        """Correlation factor of a sample stamped ``stamp_s``: correlation / interval >= 1."""
        return self.correlation_s / self.advance(stamp_s)


def four(values: Any) -> Optional[list[float]]:
    """Return the four wheel values as floats, or None unless there are exactly four."""
    arr = np.asarray(values, dtype=float)
    return arr.tolist() if arr.shape == (4,) else None


def any_inf(values: list[float]) -> bool:
    """Whether a value is infinite."""
    return any(map(math.isinf, values))


def any_above(values: list[float], limit: float) -> bool:
    """Whether a finite value exceeds ``limit`` in magnitude (nan compares false)."""
    return any(abs(v) > limit for v in values)


def both_nan(pair: list[float]) -> bool:
    """Whether both wheels of a pair are unmeasured."""
    return pair[0] != pair[0] and pair[1] != pair[1]


def mean2(pair: list[float]) -> float:
    """Mean of the finite entries of a wheel pair (one may be nan, not both)."""
    a, b = float(pair[0]), float(pair[1])
    if a != a:
        return b
    if b != b:
        return a
    return 0.5 * (a + b)


def sparse(row: np.ndarray) -> tuple[tuple[int, ...], list[float]]:
    """Return (indices, entries) of the non-zero entries of a model row."""
    idx = np.flatnonzero(row)
    return tuple(idx.tolist()), row[idx].tolist()
