"""
The one place where the batch calls ``tractor-pitch analyze``: one recording into one folder.

:func:`analyze_into` analyses a recording with analyze's own pipeline
(:func:`~tractor_pitch_ros.cli.analyze.analyze_bag` into its
:class:`~tractor_pitch_ros.cli.analyze.Outputs`) and leaves its outputs in a folder: the
estimates CSV (:data:`ESTIMATES_CSV`) and the events table beside it (:data:`EVENTS_CSV`,
columns :data:`~tractor_pitch_ros.core.events.EVENT_COLUMNS`, one row per braking or traction
event). :func:`read_events` reads the events table back; the batch reads every recording's
events through it. The recording is read in the worker's own process: Dask's worker
processes are daemonic and cannot fork analyze's reader process.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Optional

from tractor_pitch_ros.cli.analyze import Outputs, analyze_bag
from tractor_pitch_ros.cli.analyze_outputs import events_path_for
from tractor_pitch_ros.config import load_params, load_ros_parameters, shipped_config_path
from tractor_pitch_ros.core.errors import BagError
from tractor_pitch_ros.core.estimator import EstimatorSettings, PitchEstimator
from tractor_pitch_ros.core.events import EVENT_COLUMNS

ESTIMATES_CSV = 'estimates.csv'
"""Analyze's CSV of the estimates, one row per estimate."""

EVENTS_CSV = events_path_for(Path(ESTIMATES_CSV)).name
"""Analyze's events table beside its CSV (``<csv stem>.events.csv``), one row per event."""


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
    outputs = Outputs(out_dir / ESTIMATES_CSV, params.body().mass_kg)
    try:
        analysis = analyze_bag(bag, lambda: PitchEstimator(params, settings), outputs)
    finally:
        outputs.close()
    if not analysis.estimates:
        raise BagError(f'{bag}: no estimate: the bag carries no usable imu (or wheel_torque) '
                       f'sample')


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
