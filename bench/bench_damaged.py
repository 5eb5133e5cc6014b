"""
Messages recovered from recordings cut short, in both storage plugins (issue 11, item 3).

``tractor-pitch simulate`` writes one bag per storage; copies of its storage file cut at
10, 50, 90 and 99 % of its size, and a copy of the folder without metadata.yaml, are read
through :func:`tractor_pitch_ros.bag.reader.open_bag`. The messages that lie wholly before
each cut are counted independently of the reader's scanners, on the intact file:

- mcap (uncompressed chunks, as simulate writes): each message's CDR bytes, as rosbags
  reads them from the intact bag, are found in the file in order; a message lies before
  the cut if its record ends there;
- sqlite3: SQLite's own page accounting (the ``dbstat`` table) gives the cells of every
  leaf page of the ``messages`` table; a page lies before the cut if it ends there.

Target: at least 99 % of those recovered. Times: opening and reading the damaged copy, and
for comparison rosbags reading the intact file (same run).
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rosbags.rosbag2 import Reader

from tractor_pitch_ros.bag.reader import open_bag

CUTS = (0.10, 0.50, 0.90, 0.99)


def message_ends_mcap(path: Path) -> list[int]:
    """File offset where each message's bytes end, from rosbags' reading of the intact file."""
    data = path.read_bytes()
    ends, pos = [], 0
    with Reader(path) as reader:
        for _conn, _t, raw in reader.messages():
            at = data.find(raw, pos)
            if at < 0:
                at = data.find(raw)
            ends.append(at + len(raw))
            pos = at + 1
    return ends


def message_ends_sqlite(path: Path) -> list[int]:
    """File offset where the page of each message ends, from SQLite's dbstat."""
    with sqlite3.connect(f'file:{path}?mode=ro&immutable=1', uri=True) as db:
        page_size = db.execute('PRAGMA page_size').fetchone()[0]
        rows = db.execute("SELECT pageno, ncell FROM dbstat WHERE name = 'messages' "
                          "AND pagetype = 'leaf'").fetchall()
    return [pageno * page_size for pageno, ncell in rows for _ in range(ncell)]


def read_all(path: Path) -> tuple[int, float]:
    """Messages read through open_bag and the time that took."""
    started = time.perf_counter()
    with open_bag(path) as bag:
        count = sum(1 for _ in bag.messages())
    return count, time.perf_counter() - started


def rosbags_time(path: Path) -> float:
    """Time rosbags needs to open and read every message of the intact file."""
    started = time.perf_counter()
    with Reader(path) as reader:
        for _ in reader.messages():
            pass
    return time.perf_counter() - started


def main() -> int:
    """Print one row per storage and cut."""
    print(f'{"storage":8} {"cut":>6} {"bytes":>10} {"expected":>9} {"recovered":>9} '
          f'{"ratio":>7} {"time s":>7}')
    worst = 1.0
    with tempfile.TemporaryDirectory() as tmp:
        for storage, suffix, ends_of in (('mcap', '.mcap', message_ends_mcap),
                                         ('sqlite3', '.db3', message_ends_sqlite)):
            out = Path(tmp) / storage
            subprocess.run([sys.executable, '-m', 'tractor_pitch_ros.cli', 'simulate',
                            '--out', str(out), '--storage', storage], check=True,
                           stdout=subprocess.DEVNULL)
            intact = next((out / 'bag').glob(f'*{suffix}'))
            data = intact.read_bytes()
            ends = ends_of(intact)
            floor = rosbags_time(intact)
            for cut in CUTS:
                size = int(len(data) * cut)
                copy = Path(tmp) / f'{storage}_{int(cut * 100)}{suffix}'
                copy.write_bytes(data[:size])
                expected = sum(1 for end in ends if end <= size)
                recovered, elapsed = read_all(copy)
                worst = min(worst, recovered / expected)
                print(f'{storage:8} {cut:6.0%} {size:10d} {expected:9d} {recovered:9d} '
                      f'{recovered / expected:7.2%} {elapsed:7.3f}')
            folder = Path(tmp) / f'{storage}_no_metadata'
            shutil.copytree(out / 'bag', folder)
            (folder / 'metadata.yaml').unlink()
            recovered, elapsed = read_all(folder)
            worst = min(worst, recovered / len(ends))
            print(f'{storage:8} {"no metadata.yaml":>17} {len(ends):9d} {recovered:9d} '
                  f'{recovered / len(ends):7.2%} {elapsed:7.3f}')
            print(f'{storage:8} rosbags reading the intact file: {floor:.3f} s')
    print(f'worst ratio {worst:.2%} (target >= 99 %); load average {os.getloadavg()[0]:.2f} '
          f'on {os.cpu_count()} CPUs')
    return 0


if __name__ == '__main__':
    sys.exit(main())
