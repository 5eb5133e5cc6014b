"""
The one place where the batch calls ``tractor-pitch analyze``: one recording into one folder.

:func:`analyze_into` analyses a recording as ``tractor-pitch analyze`` does and leaves its
outputs in a folder: the estimates CSV (:data:`ESTIMATES_CSV`) and the events table
(:data:`EVENTS_CSV`, columns :data:`EVENT_COLUMNS`, one row per braking or traction event).
:func:`read_events` reads the events table back; the batch reads every recording's events
through it, so the file's name and columns are defined here only.

PROVISIONAL (until analyze's events table is merged): today's analyze writes no events
table, so :func:`analyze_into` runs analyze's :func:`~tractor_pitch_ros.cli.analyze.
analyze_bag` and detects the events itself (:func:`_provisional_events`). The merge replaces
the body of :func:`analyze_into` by the call of analyze's own function, deletes
:func:`_provisional_events`, and sets :data:`EVENTS_CSV` and :data:`EVENT_COLUMNS` to the
names analyze writes.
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

EVENTS_CSV = 'events.csv'
"""Analyze's events table, one row per braking or traction event."""

EVENT_COLUMNS: Mapping[str, type] = {
    'kind': str,                # 'braking' or 'traction'
    'start_s': float,           # event start, s (analyze's time_s: the header stamp)
    'end_s': float,             # event end, s
    'start_stamp_ns': int,      # event start, absolute stamp, ns
    'accel_mean_g': float,      # mean longitudinal acceleration over the event, g (< 0 braking)
    'bf_share_mean': float,     # front share B_f/(B_f+B_r) of the steady phase, mean
    'bf_share_std': float,      # ... and its standard deviation over the steady phase
    'alpha_mean': float,        # driveline torque ratio alpha (Eq. 21), steady-phase mean
    'hsf_100_m': float,         # h_sf for 100 % anti-dive/anti-lift (Eq. 28), steady mean, m
    'anti_dive_pct': float,     # anti-dive (braking) / anti-lift (traction) % of actual pole
    'peak_pitch_deg': float,    # pitch of largest magnitude over the event, deg, + nose down
    'steady_pitch_deg': float,  # steady-phase mean pitch, deg
}
"""Columns of the events table and their types (the batch's dataset keeps them all)."""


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
    return [{k: (kind(row[k]) if row.get(k) not in (None, '') else
                 (None if kind is not float else float('nan')))
             for k, kind in EVENT_COLUMNS.items()} for row in rows]


_EVENT_THRESHOLD_G = 0.05
_MIN_EVENT_S = 0.3
_STEADY_FRACTION = 0.8


def _mean_std(values: np.ndarray) -> tuple[float, float]:
    """Mean and std of the finite values; NaN when there is none (alpha before braking)."""
    finite = values[np.isfinite(values)]
    if not finite.size:
        return float('nan'), float('nan')
    return float(np.mean(finite)), float(np.std(finite))


def _provisional_events(columns: Mapping[str, np.ndarray], mass_kg: float
                        ) -> list[dict[str, Any]]:
    """
    Braking and traction events of the estimates: PROVISIONAL, see the module docstring.

    The acceleration is -(B_f + B_r)/(m g) from the estimated axle forces; an event is a run
    of at least 0.3 s beyond 0.05 g of one sign; its steady phase the samples within 80 % of
    the event's largest acceleration.
    """
    t = columns['time_s']
    accel = -(columns['B_f_n'] + columns['B_r_n']) / (mass_kg * GRAVITY_M_S2)
    sign = np.where(accel <= -_EVENT_THRESHOLD_G, -1,
                    np.where(accel >= _EVENT_THRESHOLD_G, 1, 0))
    edges = np.flatnonzero(np.diff(sign)) + 1
    bounds = np.concatenate(([0], edges, [sign.size]))
    events = []
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        if sign[lo] == 0 or t[hi - 1] - t[lo] < _MIN_EVENT_S:
            continue
        a = accel[lo:hi]
        steady = np.flatnonzero(np.abs(a) >= _STEADY_FRACTION * np.nanmax(np.abs(a))) + lo
        pitch = columns['pitch_deg'][lo:hi]
        share_mean, share_std = _mean_std(columns['bf_share'][steady])
        events.append({
            'kind': 'braking' if sign[lo] < 0 else 'traction',
            'start_s': float(t[lo]), 'end_s': float(t[hi - 1]),
            'start_stamp_ns': int(round(t[lo] * 1e9)),
            'accel_mean_g': float(np.mean(a)),
            'bf_share_mean': share_mean, 'bf_share_std': share_std,
            'alpha_mean': _mean_std(columns['alpha'][steady])[0],
            'hsf_100_m': _mean_std(columns['hsf_100_m'][steady])[0],
            'anti_dive_pct': _mean_std(columns['anti_dive_pct'][steady])[0],
            'peak_pitch_deg': float(pitch[np.nanargmax(np.abs(pitch))]),
            'steady_pitch_deg': _mean_std(columns['pitch_deg'][steady])[0],
        })
    return events
