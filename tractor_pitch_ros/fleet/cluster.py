"""
Dask for the batch: the client (a local cluster or a scheduler's address) and the window.

:func:`open_client` starts a :class:`~distributed.LocalCluster` of worker processes on
loopback (one thread each: the estimator is pure Python and holds the GIL) with no
dashboard, or connects to a running scheduler (``tcp://host:8786``). :func:`run_tasks`
submits one task per recording but keeps at most ``window`` of them in flight: a future is
released as soon as its result is taken, so the client's and the scheduler's memory do not
grow with the number of recordings.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import os
import sys
import time
import uuid
import warnings
from pathlib import Path
from typing import Any, Iterator, Optional, Sequence

from tractor_pitch_ros.core.errors import TractorPitchError
from tractor_pitch_ros.fleet.inputs import Recording
from tractor_pitch_ros.fleet.task import Outcome, analyze_task, failed

_RESIZE_EVERY = 16

CONNECT_TIMEOUT_S = 30.0
"""How long to wait for a scheduler to answer (and for --workers to join it)."""


class ClusterError(TractorPitchError, ConnectionError):
    """Dask is missing, or the scheduler cannot be reached."""


def _distributed() -> Any:
    try:
        import distributed
        import pyarrow  # noqa: F401 - for events.parquet, checked before any work is done
    except ImportError as err:
        raise ClusterError(f'tractor-pitch batch needs dask.distributed and pyarrow ('
                           f'{err.name} is missing): pip install "dask[distributed]" pyarrow '
                           f'(docs/batch.md)') from err
    return distributed


def check_installed() -> None:
    """Raise :class:`ClusterError` (one line saying what to install) without Dask or pyarrow."""
    _distributed()


@contextlib.contextmanager
def open_client(scheduler: Optional[str], workers: Optional[int]) -> Iterator[Any]:
    """
    Yield a connected :class:`distributed.Client`, closed (with its local cluster) on exit.

    Without ``scheduler``: a local cluster of ``workers`` processes (default: one per CPU).
    With it: the scheduler at that address (or named in that scheduler file); ``workers``
    then waits until that many workers have joined.
    """
    distributed = _distributed()
    if scheduler is None:
        with warnings.catch_warnings():  # its HTTP server's port taken: it picks another
            warnings.filterwarnings('ignore', message='Port .* is already in use')
            cluster = distributed.LocalCluster(
                n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                processes=True, host='127.0.0.1', dashboard_address=None,
                silence_logs=logging.ERROR)
        with cluster, distributed.Client(cluster) as client:
            yield client
        return
    try:
        if Path(scheduler).is_file():  # a scheduler file (dask scheduler --scheduler-file)
            client = distributed.Client(scheduler_file=scheduler, timeout=CONNECT_TIMEOUT_S)
        else:
            client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as err:
        raise ClusterError(f'--scheduler {scheduler}: cannot connect: {err}') from err
    with client:
        if workers:
            try:
                client.wait_for_workers(workers, timeout=CONNECT_TIMEOUT_S)
            except TimeoutError as err:
                raise ClusterError(f'--scheduler {scheduler}: fewer than {workers} workers '
                                   f'after {CONNECT_TIMEOUT_S:.0f} s') from err
        yield client


def default_window(client: Any) -> int:
    """Tasks in flight: two per worker thread, so no worker waits for the next one."""
    return max(2, 2 * sum(client.nthreads().values()))


def run_tasks(client: Any, recordings: Sequence[Recording], out: Path,
              window: Optional[int] = None) -> Iterator[Outcome]:
    """
    Analyse each recording on the cluster; yield the outcomes as they complete.

    A task lost with its worker (killed, out of memory: Dask gives up after its allowed
    failures) is an outcome with its reason too. At most ``window`` tasks are in flight
    (default: :func:`default_window`, looked at again every ``_RESIZE_EVERY`` results, so
    workers that join a running cluster get work).
    """
    distributed = _distributed()
    pending = iter(recordings)
    by_key: dict[str, Recording] = {}
    running = distributed.as_completed()
    batch, counter = uuid.uuid4().hex[:8], itertools.count()

    def top_up(limit: int) -> None:
        for recording in itertools.islice(pending, max(limit - len(by_key), 0)):
            future = client.submit(analyze_task, recording, out, pure=False,
                                   key=f'analyze-{batch}-{next(counter)}')
            by_key[future.key] = recording
            running.add(future)

    limit = window or default_window(client)
    top_up(limit)
    for done, future in enumerate(running, 1):
        recording = by_key.pop(future.key)
        try:
            outcome = future.result()
        except Exception as err:  # noqa: B902 - KilledWorker, a worker's unpicklable error
            outcome = failed(recording, err)
        future.release()
        del future
        if window is None and done % _RESIZE_EVERY == 0:
            limit = default_window(client)
        top_up(limit)
        yield outcome


class Progress:
    """A one-line progress bar over recordings on stderr, only on a terminal."""

    def __init__(self, total: int, enabled: bool = True) -> None:
        self.total = max(total, 1)
        self.enabled = enabled and sys.stderr.isatty()
        self._start = time.perf_counter()
        self._drawn = 0.0

    def update(self, done: int, failures: int) -> None:
        """Redraw (at most every 0.1 s, and at the end)."""
        now = time.perf_counter()
        if not self.enabled or (now - self._drawn < 0.1 and done < self.total):
            return
        self._drawn = now
        frac = min(done / self.total, 1.0)
        rate = done / max(now - self._start, 1e-9)
        sys.stderr.write(f'\rbatch [{"#" * int(30 * frac):<30}] {done}/{self.total} '
                         f'recordings, {failures} failed, {rate:.1f}/s')
        sys.stderr.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled:
            sys.stderr.write('\n')
