"""
``tractor-pitch analyze`` speed against real time (issue 4 target: at least 30x).

A simulated 4x4 -0.5 g braking bag at the standard profile's rates (IMU 500 Hz, brake torque
and wheel speeds 200 Hz, radar and wheel slip 50 Hz; production sensors, and the
instrumented set with 500 Hz hub torque) is analyzed as a user runs it: the CLI's own entry
point, ``tractor-pitch analyze BAG --out FILE.csv``, in this process (config, bag opening,
reading, decoding, the estimator, the rows and the CSV file), median of ``REPEATS`` runs
after one warm-up. Printed: bag seconds per wall second, and where the time goes:

- reading + decoding: ``bag_samples`` alone (bag opening included), per message;
- the estimator alone: ``process`` over the decoded samples (construction included), per
  IMU tick;
- everything but the estimator: the run's own functions (``analyze_bag``, then the CSV
  writer) with the estimator replaced by a stub that hands back the estimates a real one
  computed beforehand: reading, decoding, rows and CSV, per message.

Interpreter start and imports are timed once with the console script in a subprocess; they
do not grow with the bag.
"""

from __future__ import annotations

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - as the CLI runs; before numpy
import contextlib
import io
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from tractor_pitch_ros.bag.writer import write_bag, write_truth_csv
from tractor_pitch_ros.cli import main as cli_main
from tractor_pitch_ros.cli.analyze import analyze_bag, bag_samples
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.estimator import PitchEstimator
from tractor_pitch_ros.sim.run import run_scenario

TARGET = 30.0
REPEATS = 5


CPU: dict[str, float] = {}
"""
Median process CPU time of the last :func:`_median_s` run by label.

The machine is shared: wall time includes waiting for a core, CPU time does not; but CPU
time counts every thread, and numpy's BLAS may run the estimator's products on two.
"""


def _median_s(label: str, run: Callable[[], Any]) -> float:
    """Median wall time of ``REPEATS`` calls of ``run`` (CPU time kept in ``CPU[label]``)."""
    times, cpu = [], []
    for _ in range(REPEATS):
        start, start_cpu = time.perf_counter(), time.process_time()
        run()
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    CPU[label] = statistics.median(cpu)
    return statistics.median(times)


class _Replayed:
    """Stands in for the estimator: returns the estimates a real one gave, in order."""

    def __init__(self, estimates: list[Any]) -> None:
        self._next = iter(estimates).__next__

    def process(self, _sample: Any) -> Any:
        return self._next()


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
                          capture_output=True, text=True, check=True)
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
            total = _median_s('total', lambda: _cli(bag, out))
            read = _median_s('read', lambda: list(bag_samples(bag)))
            samples = list(bag_samples(bag))

            def estimate() -> None:
                process = PitchEstimator(params).process
                for sample in samples:
                    process(sample)
            filt = _median_s('filt', estimate)
            process = PitchEstimator(params).process
            estimates = [process(sample) for sample in samples]
            ticks = sum(e is not None for e in estimates)

            def around() -> None:
                columns, _ = analyze_bag(bag, _Replayed(estimates))  # type: ignore[arg-type]
                write_truth_csv(out, columns)
            rest = _median_s('rest', around)
            print(f'{sensors:12s}: {duration:.2f} s of bag, {count} messages, analyzed in '
                  f'{total:.3f} s = {duration / total:5.1f}x real time (target >= '
                  f'{TARGET:.0f}x: {"met" if duration / total >= TARGET else "NOT met"}; '
                  f'CPU time {CPU["total"] * 1e3:.0f} ms = {duration / CPU["total"]:.1f}x)\n'
                  f'{"":14s}reading + decoding {read * 1e3:6.1f} ms = {duration / read:6.1f}x '
                  f'({read / count * 1e6:5.1f} us/message; CPU {CPU["read"] / count * 1e6:5.1f})\n'
                  f'{"":14s}estimator alone    {filt * 1e3:6.1f} ms = {duration / filt:6.1f}x '
                  f'({filt / ticks * 1e6:5.1f} us/IMU tick; '
                  f'CPU {CPU["filt"] / ticks * 1e6:5.1f})\n'
                  f'{"":14s}all but estimator  {rest * 1e3:6.1f} ms = {duration / rest:6.1f}x '
                  f'({rest / count * 1e6:5.1f} us/message; CPU {CPU["rest"] / count * 1e6:5.1f}: '
                  f'read, decode, rows, CSV)')
        print(f'process start and imports (once per run, not per message): '
              f'{_startup_s(bag, out):.2f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
