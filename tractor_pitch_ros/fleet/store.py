"""
The batch's output folder, written so that a kill never leaves a half-written file.

Layout of ``DIR``::

    runs/<name>/          one folder per analysed recording: analyze's outputs and
                          batch.json (the marker: recording, config_sha256, events count)
    events.parquet        every event of every analysed recording (:func:`write_events`)
    failures.csv          one row per recording that failed, with the reason
    summary.md, plots/    the fleet summary (:mod:`tractor_pitch_ros.fleet.summary`)

A recording's folder is filled under a temporary name and renamed into place with
``os.replace`` once complete, marker included; every other file is written to a temporary
file beside it and renamed the same way. A folder ``runs/<name>`` with a marker is thus a
complete analysis, and what a kill leaves behind is only ``runs/.<name>.partial-*`` (removed
by the next batch).
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import uuid
from pathlib import Path
from typing import Any, Callable, Iterable, Optional, Sequence

from tractor_pitch_ros.core.errors import TractorPitchError
from tractor_pitch_ros.fleet.analyze_adapter import EVENT_COLUMNS, column_type, read_events
from tractor_pitch_ros.fleet.inputs import Recording

RUNS = 'runs'
MARKER = 'batch.json'
EVENTS_PARQUET = 'events.parquet'
FAILURES_CSV = 'failures.csv'
FAILURE_COLUMNS = ('recording', 'error', 'reason', 'config_sha256')
_PARTIAL = '.partial-'

BATCH_COLUMNS: dict[str, type] = {'recording': str, 'config_sha256': str}
"""Columns the batch adds to analyze's events table (``start_stamp_ns`` is analyze's)."""

DATASET_COLUMNS: dict[str, type] = {**BATCH_COLUMNS,
                                    **{name: column_type(name) for name in EVENT_COLUMNS}}
"""Columns of ``events.parquet``, in order."""


class OutputError(TractorPitchError, OSError):
    """The batch's output folder cannot be written."""


def _temporary(path: Path) -> Path:
    return path.with_name(f'.{path.name}{_PARTIAL}{uuid.uuid4().hex[:12]}')


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(temporary path)``, then rename the temporary file onto ``path``."""
    tmp = _temporary(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as err:
        raise OutputError(f'cannot write {path}: {err.strerror or err}') from err
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_text(path: Path, text: str) -> None:
    """Write a text file atomically."""
    atomic_write(path, lambda tmp: tmp.write_text(text, encoding='utf-8'))


def run_dir(out: Path, recording: Recording) -> Path:
    """Folder of a recording's results."""
    return out / RUNS / recording.name


def partial_run_dir(out: Path, recording: Recording) -> Path:
    """Return a fresh temporary folder beside the recording's results folder."""
    return _temporary(run_dir(out, recording))


def commit_run(out: Path, recording: Recording, filled: Path, marker: dict[str, Any]) -> Path:
    """Write the marker into the filled temporary folder and rename it into place."""
    (filled / MARKER).write_text(json.dumps(marker, indent=1) + '\n', encoding='utf-8')
    final = run_dir(out, recording)
    old = None
    if final.exists():  # --force: the old results go aside first, then away
        old = _temporary(final)
        os.replace(final, old)
    os.replace(filled, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return final


def completed_rows(out: Path, recording: Recording) -> Optional[list[dict[str, Any]]]:
    """
    Return the dataset rows of a recording analysed before with the same config, or None.

    Complete means: its folder has a marker naming the same recording and config hash.
    """
    folder = run_dir(out, recording)
    try:
        marker = json.loads((folder / MARKER).read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    if (marker.get('recording') != recording.relative
            or marker.get('config_sha256') != recording.config_sha256):
        return None
    try:
        return dataset_rows(folder, recording)
    except TractorPitchError:
        return None


def dataset_rows(folder: Path, recording: Recording) -> list[dict[str, Any]]:
    """Return the events of an analysed recording with the batch's columns in front."""
    extra = {'recording': recording.relative, 'config_sha256': recording.config_sha256}
    return [{**extra, **row} for row in read_events(folder)]


def remove_partials(out: Path) -> int:
    """Delete what interrupted batches left (temporary folders and files); their count."""
    removed = 0
    for folder in (out, out / RUNS):
        if not folder.is_dir():
            continue
        for path in folder.iterdir():
            if _PARTIAL in path.name and path.name.startswith('.'):
                if path.is_dir():
                    shutil.rmtree(path, ignore_errors=True)
                else:
                    path.unlink(missing_ok=True)
                removed += 1
    return removed


def _arrow_type(kind: type) -> Any:
    import pyarrow as pa
    return {str: pa.string(), int: pa.int64(), float: pa.float64()}[kind]


def write_events(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """``events.parquet``: one row per event, columns :data:`DATASET_COLUMNS`."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    schema = pa.schema([(name, _arrow_type(kind)) for name, kind in DATASET_COLUMNS.items()])
    table = pa.Table.from_pylist(list(rows), schema=schema)
    atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def read_events_dataset(path: Path) -> dict[str, list[Any]]:
    """``events.parquet`` back as columns of Python values."""
    import pyarrow.parquet as pq
    return pq.read_table(path).to_pydict()


def write_failures(path: Path, failures: Iterable[dict[str, str]]) -> None:
    """``failures.csv``: one row per failed recording (header only when none failed)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=FAILURE_COLUMNS, lineterminator='\n')
    writer.writeheader()
    writer.writerows(failures)
    atomic_text(path, buffer.getvalue())
