"""
Manoeuvres: brake and drive torque histories, the paper's runs and user YAML files.

A manoeuvre is piecewise linear in time (held constant outside its knots): the front brake
torque (hub or body brakes, whichever the tractor has), the rear brake torque, both axle
totals measured at the brakes, ahead of the hub reductions (as Table 1's brake ratio is), and
the drive torque delivered to the rear hub inputs. It starts at ``initial_speed_m_s`` in
steady rolling (0: at rest) and ends after ``duration_s`` or when the speed falls to
``stop_speed_m_s`` (0: never; the run goes through standstill and back). A working day
(:class:`WorkingDay`, :func:`working_day`) is a manoeuvre built from a few numbers: braking
and traction events with standstills.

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

or a day (every field optional, the defaults shown; a level may be one number or a list,
the i-th cycle taking the i-th entry, cycling)::

    name: field_day              # optional
    day:
      minutes: 3.0
      events: 10                 # braking plus traction events, even
      brake_g: [-0.3, -0.5, -0.2]
      traction_g: [0.15, 0.25]
      speed_m_s: [6.0, 10.0, 8.0]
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

MAX_DURATION_S = 8 * 3600.0
"""Longest manoeuvre, s: a working day."""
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
        _check_number('initial_speed_m_s', self.initial_speed_m_s, 0.0, 60.0)
        _check_number('duration_s', self.duration_s, 0.0, MAX_DURATION_S, low_open=True)
        _check_number('stop_speed_m_s', self.stop_speed_m_s, 0.0, self.initial_speed_m_s,
                      high_open=self.initial_speed_m_s > 0.0)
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


def drive_torque_for(params: TractorParams, effective_mass_kg: float, accel_g: float) -> float:
    """Drive torque at the rear hub inputs giving ``accel_g`` (> 0) on rigid wheels, N m."""
    return (effective_mass_kg * accel_g * GRAVITY_M_S2 * params.rear_hub_ratio
            * params.rear_wheel_radius_m)


def traction(params: TractorParams, effective_mass_kg: float, accel_g: float = 0.2, *,
             initial_speed_m_s: float = 3.0, duration_s: float = 6.0,
             build_up_s: float = BUILD_UP_S) -> Manoeuvre:
    """Build an acceleration run (anti-lift, Section 5): drive from t = 2 s for ``accel_g``."""
    if not accel_g > 0.0:
        raise ManoeuvreError(f'--accel-g = {accel_g}: a traction run needs a positive '
                             f'acceleration, e.g. 0.2')
    drive = drive_torque_for(params, effective_mass_kg, accel_g)
    times, shape = _ramp(PAPER_BRAKE_START_S, build_up_s, drive)
    times, shape = [0.0] + times + [duration_s], [0.0] + shape + [drive]
    zeros = tuple(0.0 for _ in times)
    return Manoeuvre(name=f'traction {accel_g:+.2f} g', initial_speed_m_s=initial_speed_m_s,
                     duration_s=duration_s, stop_speed_m_s=0.0, time_s=tuple(times),
                     front_brake_nm=zeros, rear_brake_nm=zeros, drive_nm=tuple(shape))


@dataclass(frozen=True)
class WorkingDay:
    """
    A stop-and-go day: ``events`` braking and traction events over ``minutes``, with stops.

    The day starts at rest with the brakes on and is a sequence of ``events / 2`` equal
    cycles: 1 s at rest, the brakes released while the drive torque builds up (pulling away:
    a traction event at ``traction_g`` up to about ``speed_m_s``), the drive released, 3 s of
    rolling, then the brakes applied for ``brake_g`` and held through the stop and the
    standstill until the cycle ends. The i-th cycle takes the i-th entry of each list
    (cycling through it). Torques are the rigid-wheel feedforward of :func:`brake_torque_for`
    and :func:`drive_torque_for`; the speeds reached are within a few per cent of the targets.
    """

    minutes: float = 3.0
    events: int = 10
    brake_g: tuple[float, ...] = (-0.3, -0.5, -0.2)
    traction_g: tuple[float, ...] = (0.15, 0.25)
    speed_m_s: tuple[float, ...] = (6.0, 10.0, 8.0)

    def __post_init__(self) -> None:
        """Validate the counts and levels; every message names the offending field."""
        _check_number('day.minutes', self.minutes, 0.0, MAX_DURATION_S / 60.0, low_open=True)
        if (isinstance(self.events, bool) or not isinstance(self.events, int)
                or self.events < 2 or self.events % 2):
            raise ManoeuvreError(f'day.events = {self.events!r}: an even number >= 2 (each '
                                 f'pull-away is followed by a stop)')
        for key, low, high in (('brake_g', -1.0, 0.0), ('traction_g', 0.0, 0.6),
                               ('speed_m_s', 0.0, 30.0)):
            values = getattr(self, key)
            if not values:
                raise ManoeuvreError(f'day.{key} needs at least one value')
            for value in values:
                _check_number(f'day.{key}', value, low, high, low_open=key != 'brake_g',
                              high_open=key == 'brake_g')


_DAY_KEYS = tuple(f.name for f in WorkingDay.__dataclass_fields__.values())
_REST_BEFORE_S = 1.0
_ROLL_S = 3.0
_MIN_STANDSTILL_S = 3.0


def working_day(params: TractorParams, effective_mass_kg: float,
                day: WorkingDay = WorkingDay()) -> Manoeuvre:
    """Build the torque histories of ``day`` for this tractor (see :class:`WorkingDay`)."""
    cycles = day.events // 2
    cycle_s = 60.0 * day.minutes / cycles
    held = brake_torque_for(params, effective_mass_kg, day.brake_g[0])
    times, front, rear, drive = [0.0], [held[0]], [held[1]], [0.0]

    def add(t_s: float, f_nm: float, r_nm: float, d_nm: float) -> None:
        times.append(t_s)
        front.append(f_nm)
        rear.append(r_nm)
        drive.append(d_nm)

    for i in range(cycles):
        start = i * cycle_s
        brake_g = day.brake_g[i % len(day.brake_g)]
        accel_g = day.traction_g[i % len(day.traction_g)]
        speed = day.speed_m_s[i % len(day.speed_m_s)]
        brake = brake_torque_for(params, effective_mass_kg, brake_g)
        torque = drive_torque_for(params, effective_mass_kg, accel_g)
        # The two half-cosine ramps of the drive torque add one build-up time at full torque.
        accel_s = max(0.0, speed / (accel_g * GRAVITY_M_S2) - BUILD_UP_S)
        need = (_REST_BEFORE_S + 3 * BUILD_UP_S + accel_s + _ROLL_S
                + speed / (-brake_g * GRAVITY_M_S2) + _MIN_STANDSTILL_S)
        if need > cycle_s:
            raise ManoeuvreError(
                f'day: cycle {i + 1} needs {need:.1f} s (pull away to {speed:g} m/s at '
                f'{accel_g:g} g, {_ROLL_S:g} s rolling, stop at {brake_g:g} g, '
                f'{_MIN_STANDSTILL_S:g} s at rest) but has {cycle_s:.1f} s of '
                f'{day.minutes:g} min / {cycles}; give more minutes or fewer events')
        t = start + _REST_BEFORE_S
        ramp_t, ramp = _ramp(t, BUILD_UP_S, 1.0)
        for tk, share in zip(ramp_t, ramp):   # brakes released as the drive builds up
            add(tk, held[0] * (1.0 - share), held[1] * (1.0 - share), torque * share)
        t = ramp_t[-1] + accel_s
        ramp_t, ramp = _ramp(t, BUILD_UP_S, 1.0)
        for tk, share in zip(ramp_t, ramp):
            add(tk, 0.0, 0.0, torque * (1.0 - share))
        t = ramp_t[-1] + _ROLL_S
        ramp_t, ramp = _ramp(t, BUILD_UP_S, 1.0)
        for tk, share in zip(ramp_t, ramp):
            add(tk, brake[0] * share, brake[1] * share, 0.0)
        held = brake
    duration = 60.0 * day.minutes
    add(duration, held[0], held[1], 0.0)
    return Manoeuvre(name=f'day {day.minutes:g} min, {day.events} events',
                     initial_speed_m_s=0.0, duration_s=duration, stop_speed_m_s=0.0,
                     time_s=tuple(times), front_brake_nm=tuple(front),
                     rear_brake_nm=tuple(rear), drive_nm=tuple(drive))


def _day_from_mapping(doc: Mapping[str, Any], where: str) -> WorkingDay:
    """Build a :class:`WorkingDay` from a file's ``day`` section (and optional ``name``)."""
    unknown = sorted(set(doc) - {'name', 'day'})
    if unknown:
        raise ManoeuvreError(f'{where}: unknown field(s) {", ".join(unknown)} beside day '
                             f'(a day file has name and day only)')
    section = doc['day']
    if not isinstance(section, Mapping):
        raise ManoeuvreError(f'{where}: day must be a mapping of {", ".join(_DAY_KEYS)}')
    unknown = sorted(set(section) - set(_DAY_KEYS))
    if unknown:
        raise ManoeuvreError(f'{where}: unknown field(s) day.{", day.".join(unknown)}; '
                             f'expected {", ".join(_DAY_KEYS)}')
    fields: dict[str, Any] = {}
    for key, value in section.items():
        if key in ('brake_g', 'traction_g', 'speed_m_s'):
            value = value if isinstance(value, list) else [value]
            fields[key] = tuple(value)
        else:
            fields[key] = value
    try:
        return WorkingDay(**fields)
    except ManoeuvreError as err:
        raise ManoeuvreError(f'{where}: {err}') from err


def manoeuvre_from_mapping(doc: Mapping[str, Any], where: str = 'manoeuvre'
                           ) -> Manoeuvre | WorkingDay:
    """Build a manoeuvre (or a working day) from the YAML structure of the module docstring."""
    if not isinstance(doc, Mapping):
        raise ManoeuvreError(f'{where}: the file must be a mapping with initial_speed_m_s, '
                             f'duration_s and profile, or with day')
    if 'day' in doc:
        return _day_from_mapping(doc, where)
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


def load_manoeuvre(path: str | Path) -> Manoeuvre | WorkingDay:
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
