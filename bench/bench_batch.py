"""
``tractor-pitch batch`` at scale (issue 16): throughput against workers, memory over 1,000.

1. Throughput: ``RECORDINGS`` copies of a simulated 4x4 -0.5 g braking bag (5 s, standard
   profile, hard links: the same bytes, distinct recordings) analysed on a local cluster of
   1 and then 2 worker processes in this one run, each into a fresh output folder. Timed:
   the tasks, from the first submission to the last result (the cluster's start is printed
   apart). Printed: recordings per second, the speed-up against 1 worker (target at
   2 workers: at least 1.8x), and the cores the workers actually got (their CPU seconds per
   wall second: on a machine shared with other jobs, the ceiling of the speed-up).
2. Memory: 1,000 short recordings (a 1.5 s braking manoeuvre) on a cluster started as an
   existing one is (``dask scheduler`` and ``dask worker`` processes on loopback, the batch
   connecting through the scheduler file, as ``--scheduler FILE`` does). Printed after 100,
   250, 500, 750 and 1,000 recordings: the resident memory of the client (this process) and
   of the scheduler process, and the scheduler's count of tasks; flat means the last row is
   within a few MB of the first.

Run: ``python bench/bench_batch.py [throughput] [memory]`` (both by default; about 3 minutes
on 2 idle cores).
"""

from __future__ import annotations

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - as the CLI runs; before numpy
import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Iterator

import psutil

from tractor_pitch_ros.cli import main as cli_main
from tractor_pitch_ros.fleet.cluster import open_client, run_tasks
from tractor_pitch_ros.fleet.inputs import find_recordings

RECORDINGS = 24
MEMORY_RECORDINGS = 1000
CHECKPOINTS = (100, 250, 500, 750, 1000)
SHORT_MANOEUVRE = """name: short_stop
initial_speed_m_s: 10.0
duration_s: 1.5
stop_speed_m_s: 0.0
profile:
  time_s:         [0.0, 0.5, 0.8, 1.5]
  front_brake_nm: [0, 0, 600, 600]
  rear_brake_nm:  [0, 0, 1200, 1200]
"""


def _fleet(source: Path, root: Path, count: int) -> Path:
    """``count`` recordings rec_NNNN/bag, hard links of one simulated bag."""
    for k in range(count):
        folder = root / f'rec_{k:04d}' / 'bag'
        folder.mkdir(parents=True)
        for item in (source / 'bag').iterdir():
            os.link(item, folder / item.name)
    return root


def _rss_mb(pid: int | None = None) -> float:
    return psutil.Process(pid).memory_info().rss / 2**20


def _cpu_s() -> float:
    times = psutil.Process().cpu_times()
    return times.user + times.system


def _workers_cpu_s(client) -> float:
    """CPU seconds the worker processes have used so far (all of them)."""
    return sum(client.run(_cpu_s).values())


def throughput(work: Path, source: Path) -> None:
    """Part 1: the same recordings on 1 and 2 local worker processes."""
    fleet = _fleet(source, work / 'fleet', RECORDINGS)
    recordings = find_recordings([fleet])
    print(f'throughput: {RECORDINGS} recordings of a 5 s braking bag, local cluster of '
          f'worker processes (1 thread each); load average {os.getloadavg()[0]:.2f}')
    print('| workers | cluster start [s] | tasks [s] | recordings/s | speed-up | cores the '
          'workers got |')
    print('|---|---|---|---|---|---|')
    floor = None
    for workers in (1, 2):
        out = work / f'out_{workers}'
        started = time.perf_counter()
        with open_client(None, workers) as client:
            cpu_before = _workers_cpu_s(client)
            ready = time.perf_counter()
            failures = sum(o.error is not None for o in run_tasks(client, recordings, out))
            elapsed = time.perf_counter() - ready
            cores = (_workers_cpu_s(client) - cpu_before) / elapsed
        assert failures == 0, f'{failures} recordings failed'
        rate = RECORDINGS / elapsed
        floor = floor or rate
        print(f'| {workers} | {ready - started:.1f} | {elapsed:.2f} | {rate:.2f} | '
              f'{rate / floor:.2f}x | {cores:.2f} |')


@contextlib.contextmanager
def existing_cluster(work: Path, workers: int) -> Iterator[tuple[Path, int]]:
    """
    Start a scheduler and ``workers`` worker processes, as ``dask`` does, on loopback only.

    ``--host`` binds their Dask ports, ``--dashboard-address`` their HTTP servers (which run
    without the dashboard too) to 127.0.0.1.
    """
    dask = [sys.executable, '-m', 'distributed.cli.dask_scheduler']
    scheduler_file = work / 'scheduler.json'
    env = {**os.environ, 'OPENBLAS_NUM_THREADS': '1'}
    loopback = ['--host', '127.0.0.1', '--no-dashboard', '--dashboard-address', '127.0.0.1:0']
    procs = [subprocess.Popen(dask + loopback + ['--port', '0', '--scheduler-file',
                                                 str(scheduler_file)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        procs.append(subprocess.Popen(
            [sys.executable, '-m', 'distributed.cli.dask_worker', '--scheduler-file',
             str(scheduler_file), '--nworkers', str(workers), '--nthreads', '1'] + loopback,
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        yield scheduler_file, procs[0].pid
    finally:
        for proc in reversed(procs):
            proc.terminate()
            proc.wait(timeout=30)


def memory(work: Path, source: Path) -> None:
    """Part 2: 1,000 short recordings; client and scheduler memory along the batch."""
    fleet = _fleet(source, work / 'fleet1000', MEMORY_RECORDINGS)
    recordings = find_recordings([fleet])
    with existing_cluster(work, 2) as (scheduler_file, scheduler_pid):
        with open_client(str(scheduler_file), 2) as client:  # as --scheduler FILE does
            print(f'\nmemory: {MEMORY_RECORDINGS} recordings of a 1.5 s braking bag on '
                  f'`dask scheduler` + 2 `dask worker` processes at {client.scheduler.address}'
                  f'; load average {os.getloadavg()[0]:.2f}')
            print('| recordings done | client RSS [MB] | scheduler RSS [MB] | scheduler '
                  'tasks | worker RSS [MB] | events held |')
            print('|---|---|---|---|---|---|')
            started = time.perf_counter()
            rows = 0
            first = None
            for done, outcome in enumerate(run_tasks(client, recordings, work / 'out1000'), 1):
                assert outcome.error is None, outcome.reason
                rows += len(outcome.rows)
                if done in CHECKPOINTS:
                    tasks = client.run_on_scheduler(lambda dask_scheduler: len(
                        dask_scheduler.tasks))
                    worker_rss = max(client.run(lambda: psutil.Process().memory_info().rss)
                                     .values()) / 2**20
                    figures = (_rss_mb(), _rss_mb(scheduler_pid))
                    first = first or figures
                    print(f'| {done} | {figures[0]:.1f} | {figures[1]:.1f} | {tasks} | '
                          f'{worker_rss:.1f} | {rows} |')
            elapsed = time.perf_counter() - started
    print(f'client {figures[0] - first[0]:+.1f} MB and scheduler {figures[1] - first[1]:+.1f} '
          f'MB from {CHECKPOINTS[0]} to {CHECKPOINTS[-1]} recordings; '
          f'{MEMORY_RECORDINGS / elapsed:.1f} recordings/s')


def main() -> None:
    """Run both parts (or the one named on the command line) in a temporary folder."""
    parts = sys.argv[1:] or ['throughput', 'memory']
    with tempfile.TemporaryDirectory(prefix='bench_batch_') as tmp:
        work = Path(tmp)
        with contextlib.redirect_stdout(open(os.devnull, 'w')):
            cli_main(['simulate', '--out', str(work / 'long'), '--seed', '0'])
            (work / 'short.yaml').write_text(SHORT_MANOEUVRE)
            cli_main(['simulate', '--out', str(work / 'short'), '--seed', '0',
                      '--manoeuvre', str(work / 'short.yaml')])
        if 'throughput' in parts:
            throughput(work, work / 'long')
        if 'memory' in parts:
            memory(work, work / 'short')
        shutil.rmtree(work, ignore_errors=True)


if __name__ == '__main__':
    main()
