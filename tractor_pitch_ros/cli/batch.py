"""
``tractor-pitch batch``: ``analyze`` over many recordings on Dask, one events dataset.

Every recording (bag folders with metadata.yaml, .mcap or .db3 files; folders are searched
recursively; a text file lists inputs one per line) is analysed as ``analyze`` does, into
``DIR/runs/<name>/``, as one Dask task. A ``config.yaml`` in a bag folder or beside the
recording wins over ``--config``. Then:

- ``DIR/events.parquet``: one row per braking or traction event of every recording, the
  events table's columns with ``recording`` (its path relative to the input) and
  ``config_sha256`` (of the parameter file used) in front;
- ``DIR/failures.csv``: one row per recording that could not be analysed, with the reason;
- ``DIR/summary.md`` and ``DIR/plots/``: the fleet's h_sf for 100 %, anti-dive/anti-lift
  percentage and force split against acceleration, and the worst events.

A batch started again skips the recordings already analysed with the same config (unless
``--force``); every file is written atomically. Without ``--scheduler`` the tasks run on a
local cluster of ``--workers`` processes (default: one per CPU); with it, on the cluster of
that scheduler (its workers need this package installed and the inputs and DIR at the same
paths: docs/batch.md).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from tractor_pitch_ros.cli.arguments import non_negative_int
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.errors import TractorPitchError
from tractor_pitch_ros.fleet import store
from tractor_pitch_ros.fleet.cluster import Progress, check_installed, open_client, run_tasks
from tractor_pitch_ros.fleet.inputs import Recording, find_recordings
from tractor_pitch_ros.fleet.summary import write_summary


def _positive(text: str) -> int:
    value = non_negative_int(text)
    if value == 0:
        raise argparse.ArgumentTypeError('must be >= 1')
    return value


def register(subparsers: Any) -> None:
    """Add the ``batch`` subcommand."""
    parser = subparsers.add_parser(
        'batch', help='analyze many recordings on Dask: events.parquet, failures.csv, '
        'summary.md', description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('inputs', type=Path, nargs='+', metavar='INPUT',
                        help='recording, folder searched recursively, or text file listing '
                        'them')
    parser.add_argument('--out', type=Path, required=True, metavar='DIR',
                        help='output folder (runs/, events.parquet, failures.csv, summary.md)')
    parser.add_argument('--config', type=Path, default=None, metavar='FILE',
                        help='ROS parameter YAML for recordings without a config.yaml beside '
                        'them (default: the paper tractor)')
    parser.add_argument('--scheduler', default=None, metavar='ADDRESS',
                        help='address of a running Dask scheduler (e.g. tcp://host:8786) or '
                        'its scheduler file (JSON); default: a local cluster')
    parser.add_argument('--workers', type=_positive, default=None, metavar='N',
                        help='local cluster: N worker processes (default: one per CPU); '
                        'with --scheduler: wait until N workers have joined')
    parser.add_argument('--force', action='store_true',
                        help='analyse again the recordings a previous batch completed')
    parser.add_argument('--no-progress', action='store_true',
                        help='no progress bar (it is shown only on a terminal anyway)')
    parser.set_defaults(handler=run)


def _poles(recordings: list[Recording]) -> dict[str, tuple[str, float]]:
    """Per config hash: a label and the actual pole height h_sf, m (NaN if unreadable)."""
    poles: dict[str, tuple[str, float]] = {}
    for rec in recordings:
        if rec.config_sha256 in poles:
            continue
        label = (f'{rec.config.parent.name}/{rec.config.name}' if rec.config is not None
                 else 'paper tractor')
        try:
            height = load_params(rec.config).pole_height_m
        except TractorPitchError:
            height = float('nan')
        poles[rec.config_sha256] = (f'{label} {rec.config_sha256[:8]}', height)
    return poles


def run(args: argparse.Namespace) -> int:
    """Run the batch, write the dataset, the failures and the summary, print one line."""
    started = time.perf_counter()
    check_installed()
    out: Path = args.out
    recordings = find_recordings(args.inputs, args.config, exclude=out)
    try:
        (out / store.RUNS).mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise store.OutputError(f'cannot create output folder {out}: {err.strerror}') from err
    store.remove_partials(out)
    rows: list[dict[str, Any]] = []
    todo: list[Recording] = []
    for rec in recordings:
        done = None if args.force else store.completed_rows(out, rec)
        if done is None:
            todo.append(rec)
        else:
            rows.extend(done)
    skipped = len(recordings) - len(todo)
    failures: list[dict[str, str]] = []
    if todo:
        bar = Progress(len(todo), enabled=not args.no_progress)
        with open_client(args.scheduler, args.workers) as client:
            for count, outcome in enumerate(run_tasks(client, todo, out), 1):
                if outcome.error is None:
                    rows.extend(outcome.rows)
                else:
                    failures.append(outcome.failure_row())
                bar.update(count, len(failures))
        bar.close()
    rows.sort(key=lambda r: (r['recording'], r['start_stamp_ns']))
    failures.sort(key=lambda f: f['recording'])
    store.write_events(out / store.EVENTS_PARQUET, rows)
    store.write_failures(out / store.FAILURES_CSV, failures)
    summary = write_summary(out, rows, failures, {
        'recordings': len(recordings), 'analysed': len(todo) - len(failures),
        'skipped': skipped}, _poles(recordings))
    print(f'batch: {len(recordings)} recordings ({len(todo) - len(failures)} analysed, '
          f'{skipped} already complete, {len(failures)} failed) -> {len(rows)} events in '
          f'{out / store.EVENTS_PARQUET}; failures -> {out / store.FAILURES_CSV}; summary -> '
          f'{summary} ({time.perf_counter() - started:.1f} s)')
    return 0
