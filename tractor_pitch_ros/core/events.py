"""
Braking and traction events of a recording, detected from the estimator's rows (streaming).

An engineer reads a day in the field as a list of events: each braking (anti-dive) or
traction (anti-lift) phase with its mean acceleration and, over its steady phase, the force
split, alpha, the 100 % line and the anti-dive percentage of the actual pole, and the pitch.
This module turns the estimates into that list, row by row, in constant memory per event;
it is pure (numpy only) and knows nothing of bags, CSV files or ROS.

API (stable; ``tractor-pitch analyze`` writes the events table with it, fleet tools reuse
it)::

    from tractor_pitch_ros.core.events import EVENT_COLUMNS, EventDetector, detect_events

    detector = EventDetector(mass_kg)            # settings: EventSettings(...)
    for row in rows:                              # mappings with the analyze CSV columns
        event = detector.feed(row)                # an Event when one closes, else None
    last = detector.finish()                      # the event open at the end, if any
    event.as_row()                                # {column: value} in EVENT_COLUMNS order

    detect_events(columns, mass_kg)               # the same over whole columns (a CSV read)

A row needs ``time_s`` (s since the recording's first message), ``stamp_ns`` (absolute, ns),
``B_f_n``, ``B_r_n`` (braking forces, N, paper signs: positive opposes the motion),
``bf_share``, ``alpha``, ``hsf_100_m``, ``anti_dive_pct`` and ``pitch_deg``; undefined values
are nan.

Detection. The longitudinal acceleration is a = -(B_f + B_r)/(m g) in g (negative braking,
the paper's sign). An event opens when ``|a|`` reaches ``start_g`` and runs from the row where
``|a|`` last rose through ``end_g`` (same sign) to the last row before it falls below
``end_g`` again (hysteresis); shorter than ``min_duration_s`` it is dropped. Time going
backwards (a new recording, or a reset) closes the open event. The plateau is the median
acceleration of the rows at or above half the event's peak ``|a|``; the steady phase is the
rows within ``steady_band`` (relative, at least ``steady_band_min_g``) of the plateau.

Columns of :data:`EVENT_COLUMNS` (units in the names; ``*_mean``/``*_std`` are the mean and
the standard deviation over the steady phase, of the estimates, not the estimator's std):

===================== =====================================================================
event                 1, 2, ... in the order the events close
kind                  ``braking`` (anti-dive) or ``traction`` (anti-lift)
start_time_s          first row of the event, s since the recording's first message
end_time_s            last row of the event
start_stamp_ns        absolute stamps of those rows, integer ns
end_stamp_ns
duration_s            end_time_s - start_time_s
mean_accel_g          mean acceleration over the event, g (negative braking)
steady_accel_g        plateau acceleration (median, see above), g
steady_start_time_s   first and last row of the steady phase
steady_end_time_s
steady_duration_s     time covered by the steady rows (count times the median row spacing)
bf_share_mean         front share B_f/(B_f + B_r)
bf_share_std
alpha_mean            driveline torque ratio alpha (Eq. 21), nan where undefined
alpha_std
hsf_100_m_mean        h_sf for 100 % anti-dive/anti-lift at the configured l_sf, m (Eq. 28)
hsf_100_m_std
anti_dive_pct_mean    anti-dive (braking) or anti-lift (traction) % of the actual pole
anti_dive_pct_std
pitch_peak_deg        body pitch of largest magnitude over the event, deg (+ nose down)
pitch_steady_deg      mean body pitch over the steady phase, deg
===================== =====================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator, Mapping, NamedTuple, Optional

import numpy as np

from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.params import GRAVITY_M_S2

STEADY_QUANTITIES = ('bf_share', 'alpha', 'hsf_100_m', 'anti_dive_pct')
"""Row columns summarised over the steady phase (mean and std)."""

_BUFFERED = ('time_s', 'accel_g') + STEADY_QUANTITIES + ('pitch_deg',)
_MAX_ROWS = 1 << 16
"""Rows kept per open event; beyond, every other row is dropped (the stride doubles)."""


class Event(NamedTuple):
    """One braking or traction event; the fields are :data:`EVENT_COLUMNS`."""

    event: int
    kind: str
    start_time_s: float
    end_time_s: float
    start_stamp_ns: int
    end_stamp_ns: int
    duration_s: float
    mean_accel_g: float
    steady_accel_g: float
    steady_start_time_s: float
    steady_end_time_s: float
    steady_duration_s: float
    bf_share_mean: float
    bf_share_std: float
    alpha_mean: float
    alpha_std: float
    hsf_100_m_mean: float
    hsf_100_m_std: float
    anti_dive_pct_mean: float
    anti_dive_pct_std: float
    pitch_peak_deg: float
    pitch_steady_deg: float

    def as_row(self) -> dict[str, object]:
        """Return the table row: :data:`EVENT_COLUMNS` to values (nan where undefined)."""
        return dict(zip(EVENT_COLUMNS, self))


EVENT_COLUMNS: tuple[str, ...] = Event._fields
"""Column names of the events table, in order (stable: fleet tables build on them)."""


@dataclass(frozen=True)
class EventSettings:
    """Thresholds of the event detection (accelerations in g, magnitudes)."""

    start_g: float = 0.05
    end_g: float = 0.03
    min_duration_s: float = 0.5
    steady_band: float = 0.1
    steady_band_min_g: float = 0.02

    def __post_init__(self) -> None:
        if not 0.0 < self.end_g <= self.start_g:
            raise ParameterError(f'event thresholds: need 0 < end_g <= start_g, got end_g = '
                                 f'{self.end_g}, start_g = {self.start_g}')
        if not (self.min_duration_s >= 0.0 and self.steady_band > 0.0
                and self.steady_band_min_g > 0.0):
            raise ParameterError('event settings: min_duration_s must be >= 0 and the steady '
                                 'bands > 0')


def _nanstats(values: np.ndarray) -> tuple[float, float]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return math.nan, math.nan
    return float(finite.mean()), float(finite.std())


class EventDetector:
    """Streaming detector: :meth:`feed` one row at a time, :meth:`finish` at the end."""

    def __init__(self, mass_kg: float, settings: Optional[EventSettings] = None) -> None:
        if not mass_kg > 0.0:
            raise ParameterError(f'event detection needs a positive mass, got {mass_kg} kg')
        self.settings = settings or EventSettings()
        self._to_g = -1.0 / (mass_kg * GRAVITY_M_S2)
        self._count = 0
        self._last_time = -math.inf
        self._clear()

    def _clear(self) -> None:
        self._sign = 0.0          # -1 braking, +1 traction, 0 no candidate
        self._confirmed = False
        self._rows: list[list[float]] = [[] for _ in _BUFFERED]
        self._stride = 1
        self._seen = 0
        self._start: tuple[float, int] = (math.nan, 0)
        self._end: tuple[float, int] = (math.nan, 0)
        self._accel_sum = 0.0
        self._accel_n = 0
        self._peak_pitch = math.nan

    def feed(self, row: Mapping[str, float]) -> Optional[Event]:
        """Take the next row (see the module docstring); return the event it closes, if any."""
        t = float(row['time_s'])
        closed = None
        if t < self._last_time:
            closed = self._close()
        self._last_time = t
        accel = (float(row['B_f_n']) + float(row['B_r_n'])) * self._to_g
        if not math.isfinite(accel):
            return closed
        s = self.settings
        if self._sign != 0.0 and accel * self._sign < s.end_g:
            closed = self._close() or closed
        if self._sign == 0.0:
            if abs(accel) < s.end_g:
                return closed
            self._sign = 1.0 if accel > 0.0 else -1.0
            self._start = (t, int(row['stamp_ns']))
        if not self._confirmed and accel * self._sign >= s.start_g:
            self._confirmed = True
        self._end = (t, int(row['stamp_ns']))
        self._accel_sum += accel
        self._accel_n += 1
        pitch = float(row['pitch_deg'])
        if abs(pitch) > abs(self._peak_pitch) or self._peak_pitch != self._peak_pitch:
            self._peak_pitch = pitch  # the first value replaces nan; nan replaces nothing
        self._seen += 1
        if self._seen % self._stride == 0:
            self._keep(t, accel, row, pitch)
        return closed

    def _keep(self, t: float, accel: float, row: Mapping[str, float], pitch: float) -> None:
        columns = self._rows
        columns[0].append(t)
        columns[1].append(accel)
        for k, name in enumerate(STEADY_QUANTITIES, 2):
            columns[k].append(float(row[name]))
        columns[-1].append(pitch)
        if len(columns[0]) >= _MAX_ROWS:
            for k, values in enumerate(columns):
                columns[k] = values[::2]
            self._stride *= 2

    def finish(self) -> Optional[Event]:
        """Close the event still open at the end of the rows (or on an interrupt)."""
        return self._close()

    def _close(self) -> Optional[Event]:
        s = self.settings
        sign, confirmed = self._sign, self._confirmed
        start, end = self._start, self._end
        rows = [np.array(values, dtype=float) for values in self._rows]
        mean_accel = self._accel_sum / max(self._accel_n, 1)
        peak_pitch = self._peak_pitch
        self._clear()
        if sign == 0.0 or not confirmed or end[0] - start[0] < s.min_duration_s:
            return None
        time_s, accel_g = rows[0], rows[1]
        strong = sign * accel_g >= 0.5 * float(np.max(sign * accel_g))
        plateau = float(np.median(accel_g[strong]))
        band = max(s.steady_band * abs(plateau), s.steady_band_min_g)
        steady = np.abs(accel_g - plateau) <= band
        steady_t = time_s[steady]
        spacing = float(np.median(np.diff(time_s))) if time_s.size > 1 else 0.0
        stats = [v for k in range(2, 2 + len(STEADY_QUANTITIES))
                 for v in _nanstats(rows[k][steady])]
        pitch_steady, _ = _nanstats(rows[-1][steady])
        self._count += 1
        return Event(self._count, 'braking' if sign < 0.0 else 'traction', start[0], end[0],
                     start[1], end[1], end[0] - start[0], mean_accel, plateau,
                     float(steady_t[0]), float(steady_t[-1]), steady_t.size * spacing,
                     *stats, peak_pitch, pitch_steady)


def detect_events(columns: Mapping[str, np.ndarray], mass_kg: float,
                  settings: Optional[EventSettings] = None) -> list[Event]:
    """Detect the events of whole columns (e.g. an ``analyze`` CSV read back)."""
    detector = EventDetector(mass_kg, settings)
    names = ('time_s', 'stamp_ns', 'B_f_n', 'B_r_n', 'pitch_deg') + STEADY_QUANTITIES
    events = [e for e in map(detector.feed, _rows(columns, names)) if e is not None]
    last = detector.finish()
    return events + ([last] if last is not None else [])


def _rows(columns: Mapping[str, np.ndarray], names: tuple[str, ...]
          ) -> Iterator[dict[str, float]]:
    arrays = [np.asarray(columns[name]).tolist() for name in names]
    for values in zip(*arrays):
        yield dict(zip(names, values))
