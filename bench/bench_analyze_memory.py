"""
Max RSS of ``tractor-pitch analyze`` against the recording's length (issue 11: constant).

Target: the max RSS on a 666 s recording within 15 % of that on a 67 s one, and flat up to
8 hours. Recordings: the paper's -0.5 g braking run repeated and re-stamped (``long_bag.py``,
Unix time), standard sensors. Each is analyzed as a user runs it, with the plot
(``--plot``, the bounded min/max summary) and the events table, in a subprocess; the
figure is the peak resident set of the analyze process and, with ``--jobs 2``, of its
reader process (``/proc/PID/status`` VmHWM, read just before each exits; with ``--jobs 1``
the one process).

``python bench/bench_analyze_memory.py [--seconds 67 666 3600] [--jobs 2 1]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_analyze import cli_command
from long_bag import long_bag

TOLERANCE = 0.15


def _hwm_kb(pid: int) -> int:
    try:
        with open(f'/proc/{pid}/status', encoding='ascii') as status:
            for line in status:
                if line.startswith('VmHWM:'):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def _children(pid: int) -> list[int]:
    try:
        with open(f'/proc/{pid}/task/{pid}/children', encoding='ascii') as handle:
            return [int(p) for p in handle.read().split()]
    except OSError:
        return []


def peak_rss_mb(bag: Path, out: Path, jobs: int) -> tuple[float, float, float]:
    """Peak RSS of the analyze process and of its reader (MB), and the wall time."""
    start = time.perf_counter()
    process = subprocess.Popen(cli_command() + [
        'analyze', str(bag), '--out', str(out), '--plot', str(out.with_suffix('.png')),
        '--no-progress', '--jobs', str(jobs)], stdout=subprocess.DEVNULL)
    main_kb = reader_kb = 0
    while process.poll() is None:
        main_kb = max(main_kb, _hwm_kb(process.pid))
        for child in _children(process.pid):
            reader_kb = max(reader_kb, _hwm_kb(child))
        time.sleep(0.05)
    if process.returncode != 0:
        raise RuntimeError(f'analyze {bag} exited {process.returncode}')
    return main_kb / 1024, reader_kb / 1024, time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, nargs='+', default=[67.0, 666.0])
    parser.add_argument('--jobs', type=int, nargs='+', default=[2, 1])
    args = parser.parse_args()
    print(f'analyze max RSS by recording length (load average {os.getloadavg()[0]:.1f} on '
          f'{os.cpu_count()} cores)')
    with tempfile.TemporaryDirectory() as tmp:
        first: dict[int, float] = {}
        for seconds in args.seconds:
            bag = Path(tmp) / f'bag{seconds:.0f}'
            count = long_bag(bag, seconds)
            for jobs in args.jobs:
                main_mb, reader_mb, wall = peak_rss_mb(bag, Path(tmp) / 'est.csv', jobs)
                first.setdefault(jobs, main_mb)
                growth = main_mb / first[jobs] - 1.0
                verdict = 'met' if growth <= TOLERANCE else 'NOT met'
                reader = f', reader process {reader_mb:5.0f} MB' if jobs > 1 else ''
                print(f'  {seconds:7.0f} s ({count:9d} messages) --jobs {jobs}: analyze '
                      f'{main_mb:5.0f} MB ({100 * growth:+5.1f} % against '
                      f'{args.seconds[0]:.0f} s, target <= {100 * TOLERANCE:.0f} %: '
                      f'{verdict}){reader}; {wall:.0f} s wall')
            for path in bag.iterdir():
                path.unlink()
    return 0


if __name__ == '__main__':
    sys.exit(main())
