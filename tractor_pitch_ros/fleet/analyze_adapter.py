"""
The one place where the batch calls ``tractor-pitch analyze``: one recording into one folder.

:func:`analyze_into` analyses a recording as ``tractor-pitch analyze`` does and leaves its
outputs in a folder: the estimates CSV (:data:`ESTIMATES_CSV`) and the events table
(:data:`EVENTS_CSV`, columns :data:`EVENT_COLUMNS`, one row per braking or traction event).
:func:`read_events` reads the events table back; the batch reads every recording's events
through it, so the file's name and columns are defined here only.

PROVISIONAL (until analyze's events table is merged): the analyze of this branch writes no
events table, so :func:`analyze_into` runs its :func:`~tractor_pitch_ros.cli.analyze.
analyze_bag` and detects the events itself (:func:`_provisional_events`), into the file and
columns that analyze's events work defines (``<csv stem>.events.csv``, the columns of its
``core/events.py``). The merge replaces the body of :func:`analyze_into` by the call of
analyze's own function, deletes :func:`_provisional_events`, and imports
:data:`EVENT_COLUMNS` from ``tractor_pitch_ros.core.events``.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np

from tractor_pitch_ros.bag.writer import write_truth_csv
from tractor_pitch_ros.cli.analyze import analyze_bag
from tractor_pitch_ros.config import load_params, load_ros_parameters, shipped_config_path
from tractor_pitch_ros.core.errors import BagError
from tractor_pitch_ros.core.estimator import EstimatorSettings, PitchEstimator
from tractor_pitch_ros.core.params import GRAVITY_M_S2

ESTIMATES_CSV = 'estimates.csv'
"""Analyze's CSV of the estimates, one row per estimate."""

EVENTS_CSV = 'estimates.events.csv'
"""Analyze's events table beside its CSV (``<csv stem>.events.csv``), one row per event."""

EVENT_COLUMNS: tuple[str, ...] = (
    'event', 'kind', 'start_time_s', 'end_time_s', 'start_stamp_ns', 'end_stamp_ns',
    'duration_s', 'mean_accel_g', 'steady_accel_g', 'steady_start_time_s',
    'steady_end_time_s', 'steady_duration_s', 'bf_share_mean', 'bf_share_std', 'alpha_mean',
    'alpha_std', 'hsf_100_m_mean', 'hsf_100_m_std', 'anti_dive_pct_mean', 'anti_dive_pct_std',
    'pitch_peak_deg', 'pitch_steady_deg')
"""Columns of analyze's events table, in its order (the batch's dataset keeps them all)."""


def column_type(name: str) -> type:
    """Python type of an events column: ``kind`` text, the counter and stamps int, else float."""
    if name == 'kind':
        return str
    return int if name == 'event' or name.endswith('_ns') else float


def analyze_into(bag: Path, out_dir: Path, config: Optional[Path]) -> None:
    """
    Analyse ``bag`` with ``config`` (None: the paper tractor) into the folder ``out_dir``.

    Raises the suite's errors (:class:`BagError` for a damaged recording, unknown types or
    none of the input topics) as ``tractor-pitch analyze`` does.
    """
    params = load_params(config)
    settings = EstimatorSettings.from_mapping(
        load_ros_parameters(config if config is not None else shipped_config_path()))
    columns, _ = analyze_bag(bag, PitchEstimator(params, settings))
    if not columns:
        raise BagError(f'{bag}: no estimate: the bag carries no usable imu (or wheel_torque) '
                       f'sample')
    write_truth_csv(out_dir / ESTIMATES_CSV, columns)
    events = _provisional_events(columns, params.body().mass_kg)
    with open(out_dir / EVENTS_CSV, 'w', encoding='utf-8', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=list(EVENT_COLUMNS))
        writer.writeheader()
        writer.writerows(events)


def read_events(out_dir: Path) -> list[dict[str, Any]]:
    """Read the events table of a folder :func:`analyze_into` filled, typed by EVENT_COLUMNS."""
    path = out_dir / EVENTS_CSV
    try:
        with open(path, encoding='utf-8', newline='') as stream:
            rows = list(csv.DictReader(stream))
    except OSError as err:
        raise BagError(f'cannot read {path}: {err.strerror}') from err
    types = {name: column_type(name) for name in EVENT_COLUMNS}
    try:
        return [{k: types[k](row[k]) if row[k] else float('nan') for k in EVENT_COLUMNS}
                for row in rows]
    except (KeyError, TypeError, ValueError) as err:
        raise BagError(f'{path}: not an events table of {", ".join(EVENT_COLUMNS)}: '
                       f'{err}') from err


_EVENT_THRESHOLD_G = 0.05
_MIN_EVENT_S = 0.3
_STEADY_FRACTION = 0.8


def _mean_std(values: np.ndarray) -> list[float]:
    """Mean and std of the finite values; NaN when there is none (alpha before braking)."""
    finite = values[np.isfinite(values)]
    if not finite.size:
        return [float('nan'), float('nan')]
    return [float(np.mean(finite)), float(np.std(finite))]


def _provisional_events(columns: Mapping[str, np.ndarray], mass_kg: float
                        ) -> list[dict[str, Any]]:
    """
    Braking and traction events of the estimates: PROVISIONAL, see the module docstring.

    The acceleration is -(B_f + B_r)/(m g) from the estimated axle forces; an event is a run
    of at least 0.3 s beyond 0.05 g of one sign; its steady phase the rows within 80 % of
    the event's largest acceleration.
    """
    t = columns['time_s']
    accel = -(columns['B_f_n'] + columns['B_r_n']) / (mass_kg * GRAVITY_M_S2)
    sign = np.where(accel <= -_EVENT_THRESHOLD_G, -1,
                    np.where(accel >= _EVENT_THRESHOLD_G, 1, 0))
    bounds = np.concatenate(([0], np.flatnonzero(np.diff(sign)) + 1, [sign.size]))
    events: list[dict[str, Any]] = []
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        if sign[lo] == 0 or t[hi - 1] - t[lo] < _MIN_EVENT_S:
            continue
        a = accel[lo:hi]
        steady = np.flatnonzero(np.abs(a) >= _STEADY_FRACTION * np.nanmax(np.abs(a))) + lo
        pitch = columns['pitch_deg'][lo:hi]
        values = [len(events) + 1, 'braking' if sign[lo] < 0 else 'traction',
                  float(t[lo]), float(t[hi - 1]), round(t[lo] * 1e9), round(t[hi - 1] * 1e9),
                  float(t[hi - 1] - t[lo]), float(np.mean(a)), float(np.median(accel[steady])),
                  float(t[steady[0]]), float(t[steady[-1]]), float(t[steady[-1]] - t[steady[0]])]
        for name in ('bf_share', 'alpha', 'hsf_100_m', 'anti_dive_pct'):
            values += _mean_std(columns[name][steady])
        values += [float(pitch[np.nanargmax(np.abs(pitch))]),
                   _mean_std(columns['pitch_deg'][steady])[0]]
        events.append(dict(zip(EVENT_COLUMNS, values)))
    return events
