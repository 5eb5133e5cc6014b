"""
What a Dask worker runs for one recording: analyse it into ``DIR/runs/<name>/``.

:func:`analyze_task` never raises for a bad recording: its :class:`Outcome` carries either
the recording's dataset rows or the reason it failed, so one damaged bag does not stop the
others. The task's argument and result are small (paths, a few rows per recording), so
a batch of thousands of recordings moves little data through the scheduler.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - before numpy's first import
from tractor_pitch_ros.fleet import store
from tractor_pitch_ros.fleet.analyze_adapter import analyze_into
from tractor_pitch_ros.fleet.inputs import Recording


@dataclass(frozen=True)
class Outcome:
    """The result of one recording's task."""

    recording: Recording
    rows: list[dict[str, Any]] = field(default_factory=list)
    """Its events with the batch's columns (empty when it failed or had no event)."""
    error: Optional[str] = None
    """Kind of failure (the exception's class name), None when it succeeded."""
    reason: str = ''
    """One line saying why it failed."""

    def failure_row(self) -> dict[str, str]:
        """Its row of ``failures.csv``."""
        return {'recording': self.recording.relative, 'error': self.error or '',
                'reason': self.reason, 'config_sha256': self.recording.config_sha256}


def failed(recording: Recording, err: BaseException) -> Outcome:
    """Return the outcome of a recording whose analysis raised ``err``."""
    reason = ' '.join(str(err).split()) or type(err).__name__
    return Outcome(recording, error=type(err).__name__, reason=reason)


def analyze_task(recording: Recording, out: Path) -> Outcome:
    """Analyse one recording into ``out/runs/<name>/`` atomically; rows or reason."""
    partial = store.partial_run_dir(out, recording)
    try:
        partial.mkdir(parents=True)
        analyze_into(recording.path, partial, recording.config)
        rows = store.dataset_rows(partial, recording)
        store.commit_run(out, recording, partial, {
            'recording': recording.relative, 'path': str(recording.path),
            'config': str(recording.config) if recording.config else None,
            'config_sha256': recording.config_sha256, 'events': len(rows)})
    except Exception as err:  # noqa: B902 - the suite's errors, and whatever a damaged
        return failed(recording, err)  # file makes a library raise: one row, not a crash
    finally:
        if partial.exists():
            shutil.rmtree(partial, ignore_errors=True)
    return Outcome(recording, rows)
