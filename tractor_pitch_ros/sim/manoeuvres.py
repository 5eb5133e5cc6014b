"""
Manoeuvres: brake and drive torque histories, the paper's runs and user YAML files.

A manoeuvre is piecewise linear in time (held constant outside its knots): the front brake
torque (hub or body brakes, whichever the tractor has), the rear brake torque, both axle
totals measured at the brakes, ahead of the hub reductions (as Table 1's brake ratio is), and
the drive torque delivered to the rear hub inputs. It starts at ``initial_speed_m_s`` in
steady rolling and ends after ``duration_s`` or when the speed falls to ``stop_speed_m_s``.

The paper's braking runs (Section 4, Fig. 5): 15 m/s, braking from t = 2 s with a quick
build-up to a constant torque that gives -0.3 g or -0.5 g, front/rear ratio 0.5 at the
brakes. The torque level is the feedforward of the rigid-wheel balance
m_eff a = M_r (rho / (tau_f R_f) + 1 / (tau_r R_r)), with m_eff counting the wheels' spin
inertia, so the steady deceleration lands within a few per cent of the target (slip and the
driveline's circulating power make up the rest; the run reports what it reached).

YAML file::

    name: gentle_stop            # optional
    initial_speed_m_s: 12.0
    duration_s: 8.0
    stop_speed_m_s: 1.0          # optional, default 1.0 (0: run the full duration)
    profile:
      time_s:         [0.0, 2.0, 2.5, 8.0]
      front_brake_nm: [0, 0, 300, 300]      # optional, default zeros
      rear_brake_nm:  [0, 0, 600, 600]      # optional, default zeros
      drive_nm:       [0, 0, 0, 0]          # optional, default zeros
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from tractor_pitch_ros.core.errors import ManoeuvreError
from tractor_pitch_ros.core.params import GRAVITY_M_S2, TractorParams

PAPER_SPEED_M_S = 15.0
"""Initial speed of the paper's braking runs (Section 4)."""

PAPER_BRAKE_START_S = 2.0
"""Start of braking in the paper's runs (Fig. 10: the plots start at 2 s)."""

BUILD_UP_S = 0.3
"""Duration of the brake torque build-up (half-cosine), s; quick, as in Fig. 5."""

MAX_DURATION_S = 600.0
_PROFILE_KEYS = ('time_s', 'front_brake_nm', 'rear_brake_nm', 'drive_nm')
_TOP_KEYS = ('name', 'initial_speed_m_s', 'duration_s', 'stop_speed_m_s', 'profile')


@dataclass(frozen=True)
class Manoeuvre:
    """Torque histories (N m, axle totals at the brakes / rear hub inputs) and run limits."""

    name: str
    initial_speed_m_s: float
    duration_s: float
    stop_speed_m_s: float
    time_s: tuple[float, ...]
    front_brake_nm: tuple[float, ...]
    rear_brake_nm: tuple[float, ...]
    drive_nm: tuple[float, ...]

    def __post_init__(self) -> None:
        """Validate limits and knots; every message names the offending field."""
        _check_number('initial_speed_m_s', self.initial_speed_m_s, 0.5, 60.0)
        _check_number('duration_s', self.duration_s, 0.0, MAX_DURATION_S, low_open=True)
        _check_number('stop_speed_m_s', self.stop_speed_m_s, 0.0, self.initial_speed_m_s,
                      high_open=True)
        n = len(self.time_s)
        if n < 1:
            raise ManoeuvreError('profile.time_s needs at least one knot')
        for key in _PROFILE_KEYS:
            values = getattr(self, key)
            if len(values) != n:
                raise ManoeuvreError(f'profile.{key} has {len(values)} values for {n} '
                                     f'time_s knots')
            if not all(math.isfinite(v) for v in values):
                raise ManoeuvreError(f'profile.{key} contains a non-finite value')
        if any(b <= a for a, b in zip(self.time_s, self.time_s[1:])):
            raise ManoeuvreError('profile.time_s must be strictly increasing')
        if self.time_s[0] < 0.0:
            raise ManoeuvreError(f'profile.time_s starts at {self.time_s[0]} s; it must be '
                                 f'>= 0')
        for key in ('front_brake_nm', 'rear_brake_nm'):
            if min(getattr(self, key)) < 0.0:
                raise ManoeuvreError(f'profile.{key} must be >= 0 N m (a brake only brakes)')

    def torques(self, t_s: np.ndarray) -> np.ndarray:
        """(front brake, rear brake, drive) at the instants ``t_s``, shape (N, 3), N m."""
        knots = np.asarray(self.time_s)
        return np.stack([np.interp(t_s, knots, np.asarray(getattr(self, key)))
                         for key in _PROFILE_KEYS[1:]], axis=1)

    def check_for(self, params: TractorParams) -> None:
        """Refuse torques the configured tractor has no actuator for."""
        if params.brake_location == 'rear' and max(self.front_brake_nm) > 0.0:
            raise ManoeuvreError('profile.front_brake_nm must be zero: the tractor has rear '
                                 'brakes only (brake_location: rear)')


def _check_number(name: str, value: Any, low: float, high: float, *, low_open: bool = False,
                  high_open: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value):
        raise ManoeuvreError(f'{name} must be a finite number, got {value!r}')
    if value < low or (low_open and value == low) or value > high or (
            high_open and value == high):
        left, right = ('(' if low_open else '['), (')' if high_open else ']')
        raise ManoeuvreError(f'{name} = {value} is out of range {left}{low:g}, {high:g}{right}')


def brake_torque_for(params: TractorParams, effective_mass_kg: float,
                     accel_g: float) -> tuple[float, float]:
    """
    (front, rear) brake torque at the brakes giving ``accel_g`` (< 0) on rigid wheels, N m.

    The front/rear ratio is ``brake_ratio_front_rear`` (0 for rear brakes only).
    """
    rho = 0.0 if params.brake_location == 'rear' else params.brake_ratio_front_rear
    per_rear_nm = (rho / (params.front_hub_ratio * params.front_wheel_radius_m)
                   + 1.0 / (params.rear_hub_ratio * params.rear_wheel_radius_m))
    rear = effective_mass_kg * (-accel_g) * GRAVITY_M_S2 / per_rear_nm
    return rho * rear, rear


def _ramp(start_s: float, build_up_s: float, level: float, points: int = 9
          ) -> tuple[list[float], list[float]]:
    """Knots of a half-cosine build-up from 0 to ``level`` (smooth, like Fig. 5)."""
    times = [start_s + build_up_s * i / (points - 1) for i in range(points)]
    values = [level * 0.5 * (1.0 - math.cos(math.pi * i / (points - 1)))
              for i in range(points)]
    return times, values


def paper_braking(params: TractorParams, effective_mass_kg: float, accel_g: float = -0.5,
                  *, build_up_s: float = BUILD_UP_S, stop_speed_m_s: float = 1.0,
                  initial_speed_m_s: float = PAPER_SPEED_M_S) -> Manoeuvre:
    """Build the paper's braking run at ``accel_g`` (-0.3 or -0.5 in Section 4)."""
    if not accel_g < 0.0:
        raise ManoeuvreError(f'--accel-g = {accel_g}: a braking run needs a negative '
                             f'acceleration, e.g. -0.5')
    front, rear = brake_torque_for(params, effective_mass_kg, accel_g)
    times, shape = _ramp(PAPER_BRAKE_START_S, build_up_s, 1.0)
    end = PAPER_BRAKE_START_S + build_up_s + initial_speed_m_s / (-accel_g * GRAVITY_M_S2) + 2
    times = [0.0] + times + [end]
    shape = [0.0] + shape + [1.0]
    return Manoeuvre(
        name=f'brake {accel_g:+.2f} g', initial_speed_m_s=initial_speed_m_s, duration_s=end,
        stop_speed_m_s=stop_speed_m_s, time_s=tuple(times),
        front_brake_nm=tuple(front * s for s in shape),
        rear_brake_nm=tuple(rear * s for s in shape), drive_nm=tuple(0.0 for _ in shape))


def traction(params: TractorParams, effective_mass_kg: float, accel_g: float = 0.2, *,
             initial_speed_m_s: float = 3.0, duration_s: float = 6.0,
             build_up_s: float = BUILD_UP_S) -> Manoeuvre:
    """Build an acceleration run (anti-lift, Section 5): drive from t = 2 s for ``accel_g``."""
    if not accel_g > 0.0:
        raise ManoeuvreError(f'--accel-g = {accel_g}: a traction run needs a positive '
                             f'acceleration, e.g. 0.2')
    drive = (effective_mass_kg * accel_g * GRAVITY_M_S2 * params.rear_hub_ratio
             * params.rear_wheel_radius_m)
    times, shape = _ramp(PAPER_BRAKE_START_S, build_up_s, drive)
    times, shape = [0.0] + times + [duration_s], [0.0] + shape + [drive]
    zeros = tuple(0.0 for _ in times)
    return Manoeuvre(name=f'traction {accel_g:+.2f} g', initial_speed_m_s=initial_speed_m_s,
                     duration_s=duration_s, stop_speed_m_s=0.0, time_s=tuple(times),
                     front_brake_nm=zeros, rear_brake_nm=zeros, drive_nm=tuple(shape))


def manoeuvre_from_mapping(doc: Mapping[str, Any], where: str = 'manoeuvre') -> Manoeuvre:
    """Build a manoeuvre from the YAML structure of the module docstring."""
    if not isinstance(doc, Mapping):
        raise ManoeuvreError(f'{where}: the file must be a mapping with initial_speed_m_s, '
                             f'duration_s and profile')
    unknown = sorted(set(doc) - set(_TOP_KEYS))
    if unknown:
        raise ManoeuvreError(f'{where}: unknown field(s) {", ".join(unknown)}; expected '
                             f'{", ".join(_TOP_KEYS)}')
    for key in ('initial_speed_m_s', 'duration_s', 'profile'):
        if key not in doc:
            raise ManoeuvreError(f'{where}: missing field {key}')
    profile = doc['profile']
    if not isinstance(profile, Mapping):
        raise ManoeuvreError(f'{where}: profile must be a mapping of lists '
                             f'({", ".join(_PROFILE_KEYS)})')
    unknown = sorted(set(profile) - set(_PROFILE_KEYS))
    if unknown:
        raise ManoeuvreError(f'{where}: unknown field(s) profile.{", profile.".join(unknown)}')
    if 'time_s' not in profile:
        raise ManoeuvreError(f'{where}: missing field profile.time_s')
    lists: dict[str, tuple[float, ...]] = {}
    for key in _PROFILE_KEYS:
        raw = profile.get(key)
        if raw is None and key != 'time_s':
            raw = [0.0] * len(lists['time_s'])
        if not isinstance(raw, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in raw):
            raise ManoeuvreError(f'{where}: profile.{key} must be a list of numbers, '
                                 f'got {raw!r}')
        lists[key] = tuple(float(v) for v in raw)
    try:
        return Manoeuvre(name=str(doc.get('name', where)),
                         initial_speed_m_s=doc['initial_speed_m_s'],
                         duration_s=doc['duration_s'],
                         stop_speed_m_s=doc.get('stop_speed_m_s', 1.0), **lists)
    except ManoeuvreError as err:
        raise ManoeuvreError(f'{where}: {err}') from err


def load_manoeuvre(path: str | Path) -> Manoeuvre:
    """Read a manoeuvre YAML file (see the module docstring)."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as err:
        raise ManoeuvreError(f'cannot read manoeuvre file {path}: {err.strerror}') from err
    except yaml.YAMLError as err:
        raise ManoeuvreError(f'manoeuvre file {path} is not valid YAML: '
                             f'{str(err).splitlines()[0]}') from err
    return manoeuvre_from_mapping(doc, where=f'manoeuvre file {path}')
