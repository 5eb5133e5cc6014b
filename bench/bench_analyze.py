"""
``tractor-pitch analyze`` speed against real time (issue 4 target: at least 30x).

A simulated 4x4 -0.5 g braking bag at the standard profile's rates (IMU 500 Hz, brake torque
and wheel speeds 200 Hz, radar and wheel slip 50 Hz; production sensors, and the
instrumented set with 500 Hz hub torque) is analyzed as a user runs it: the CLI's own entry
point, ``tractor-pitch analyze BAG --out FILE.csv``, in this process (config, bag opening,
reading, decoding, the estimator, the rows and the CSV file), median of ``REPEATS`` runs
after one warm-up. Printed: bag seconds per wall second, and where the time goes: reading
and decoding alone (bag open included), the estimator alone (``process`` over the decoded
samples), and the rest of the run (rows, CSV, config). Interpreter start and imports are
timed once with the console script in a subprocess; they do not grow with the bag.
"""

from __future__ import annotations

import contextlib
import io
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from tractor_pitch_ros.bag.writer import write_bag
from tractor_pitch_ros.cli import main as cli_main
from tractor_pitch_ros.cli.analyze import bag_samples
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.estimator import PitchEstimator
from tractor_pitch_ros.sim.run import run_scenario

TARGET = 30.0
REPEATS = 5


def _median_s(run: Callable[[], Any]) -> float:
    """Median wall time of ``REPEATS`` calls of ``run``."""
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _cli(bag: Path, out: Path) -> None:
    with contextlib.redirect_stdout(io.StringIO()):
        code = cli_main(['analyze', str(bag), '--out', str(out), '--no-progress'])
    if code != 0:
        raise RuntimeError(f'tractor-pitch analyze {bag} exited {code}')


def _startup_s(bag: Path, out: Path) -> float:
    """Wall time of the console script minus its own analysis (printed in its summary)."""
    script = Path(sys.executable).with_name('tractor-pitch')
    command = [str(script)] if script.exists() else [sys.executable, '-m',
                                                     'tractor_pitch_ros.cli']
    start = time.perf_counter()
    done = subprocess.run(command + ['analyze', str(bag), '--out', str(out), '--no-progress'],
                          capture_output=True, text=True, check=True, env=dict(os.environ))
    total = time.perf_counter() - start
    analysis = float(done.stdout.split(' s of bag in ')[1].split(' s ')[0])
    return total - analysis


def main() -> int:
    params = load_params()
    with tempfile.TemporaryDirectory() as tmp:
        for sensors in ('production', 'instrumented'):
            bag, out = Path(tmp) / sensors, Path(tmp) / f'{sensors}.csv'
            result = run_scenario(params, 'brake', -0.5, sensor_set=sensors, seed=0)
            count = write_bag(bag, result.sensors)
            duration = float(result.truth['time_s'][-1])
            _cli(bag, out)                                   # warm-up
            total = _median_s(lambda: _cli(bag, out))
            read = _median_s(lambda: list(bag_samples(bag)))
            samples = list(bag_samples(bag))

            def estimate() -> None:
                process = PitchEstimator(params).process
                for sample in samples:
                    process(sample)
            filt = _median_s(estimate)
            rest = total - read - filt
            print(f'{sensors:12s}: {duration:.2f} s of bag, {count} messages, analyzed in '
                  f'{total:.3f} s = {duration / total:5.1f}x real time (target >= '
                  f'{TARGET:.0f}x: {"met" if duration / total >= TARGET else "NOT met"})\n'
                  f'{"":14s}reading + decoding {read * 1e3:6.1f} ms = {duration / read:5.1f}x '
                  f'({read / count * 1e6:.1f} us/message); estimator alone '
                  f'{filt * 1e3:6.1f} ms = {duration / filt:5.1f}x '
                  f'({filt / len(result.truth["time_s"]) * 1e6:.0f} us/IMU tick); rows, CSV '
                  f'and set-up {rest * 1e3:5.1f} ms; everything but the estimator '
                  f'{(total - filt) / count * 1e6:.1f} us/message')
        print(f'process start and imports (once per run, not per message): '
              f'{_startup_s(bag, out):.2f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
