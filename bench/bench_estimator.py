"""
Median time of one estimator step (issue 4 target: <= 50 us).

A step is everything the filter does for one IMU tick: propagating the mean, forming the
:class:`~tractor_pitch_ros.core.estimator.Estimate` with its standard deviations and, every
``covariance_period_s`` (0.01 s), the covariance update with the samples since the last one
(IMU, brake torque, wheel speeds, radar, the pseudo-measurements). CPU time per tick. The
samples come from a simulated 4x4 -0.5 g braking bag (standard error profile, production
and instrumented sensor sets), decoded beforehand with the contract's decoders, so only the
estimator is timed. Also printed: the step without forming the estimate (the filter alone)
and the CPU time per second of bag.
"""

from __future__ import annotations

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - as the CLI runs; before numpy
import statistics
import sys
import tempfile
import time
from pathlib import Path

from tractor_pitch_ros.bag.writer import write_bag
from tractor_pitch_ros.cli.analyze import bag_samples
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.estimator import PitchEstimator
from tractor_pitch_ros.core.measurements import ImuSample
from tractor_pitch_ros.sim.run import run_scenario

TARGET_US = 50.0


def decoded_run(sensor_set: str, folder: Path) -> list:
    """Simulate one braking bag and decode its samples as analyze and the node do."""
    result = run_scenario(load_params(), 'brake', -0.5, sensor_set=sensor_set, seed=0)
    write_bag(folder / sensor_set, result.sensors)
    return list(bag_samples(folder / sensor_set))


def step_times(samples: list, with_estimate: bool) -> tuple[list[float], list[bool]]:
    """
    CPU time of each tick group (the samples up to and including an IMU sample), s.

    Also whether the tick updated the covariance (one per ``covariance_period_s`` does;
    the others propagate the mean and form the estimate).
    """
    estimator = PitchEstimator(load_params())
    if not with_estimate:
        estimator._estimate = lambda t: None          # time the filter alone
    times, heavy = [], []
    clock = time.process_time
    start = clock()
    updates = estimator.covariance_updates
    for sample in samples:
        estimator.process(sample)
        if isinstance(sample, ImuSample):
            end = clock()
            times.append(end - start)
            heavy.append(estimator.covariance_updates != updates)
            updates = estimator.covariance_updates
            start = end
    return times, heavy


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        for sensor_set in ('production', 'instrumented'):
            samples = decoded_run(sensor_set, Path(tmp))
            duration = samples[-1].stamp_s - samples[0].stamp_s
            for with_estimate in (True, False):
                runs = [step_times(samples, with_estimate) for _ in range(3)]
                times, heavy = min(runs, key=lambda r: sum(r[0]))
                median_us = statistics.median(times) * 1e6
                mean_us = statistics.fmean(times) * 1e6
                full = statistics.median([t for t, h in zip(times, heavy) if h]) * 1e6
                light = statistics.median([t for t, h in zip(times, heavy) if not h]) * 1e6
                label = 'step with estimate' if with_estimate else 'filter step only  '
                print(f'{sensor_set:12s} {label}: median {median_us:6.1f} us, mean '
                      f'{mean_us:6.1f} us (ticks with the covariance update {full:6.1f} us, '
                      f'the others {light:6.1f} us), {sum(times) / duration * 1e3:6.1f} ms '
                      f'CPU per s of bag ({len(times)} ticks; target median <= '
                      f'{TARGET_US:.0f} us: {"met" if median_us <= TARGET_US else "NOT met"})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
