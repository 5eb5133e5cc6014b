"""
Median time of one estimator step (issue 4 target: <= 50 us).

A step is everything the filter does for one IMU tick: assimilating the samples buffered
since the previous tick (brake torque, wheel speeds, radar), predicting, the IMU update, the
pseudo-measurements and forming the :class:`~tractor_pitch_ros.core.estimator.Estimate` with
its propagated standard deviations. The samples come from a simulated 4x4 -0.5 g braking
bag (standard error profile, production and instrumented sensor sets), decoded beforehand
with the contract's decoders, so only the estimator is timed. Also printed: the step without
forming the estimate (the filter alone) and the CPU time per second of bag.
"""

from __future__ import annotations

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


def step_times(samples: list, with_estimate: bool) -> list[float]:
    """Wall time of each tick group (the samples up to and including an IMU sample), s."""
    estimator = PitchEstimator(load_params())
    if not with_estimate:
        estimator._estimate = lambda t: None          # time the filter alone
    times = []
    clock = time.perf_counter
    start = clock()
    for sample in samples:
        estimator.process(sample)
        if isinstance(sample, ImuSample):
            end = clock()
            times.append(end - start)
            start = end
        else:
            start = start if times else clock()
    return times


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        for sensor_set in ('production', 'instrumented'):
            samples = decoded_run(sensor_set, Path(tmp))
            duration = samples[-1].stamp_s - samples[0].stamp_s
            for with_estimate in (True, False):
                runs = [step_times(samples, with_estimate) for _ in range(3)]
                best = min(runs, key=sum)
                median_us = statistics.median(best) * 1e6
                label = 'step with estimate' if with_estimate else 'filter step only  '
                print(f'{sensor_set:12s} {label}: median {median_us:6.1f} us, '
                      f'p90 {sorted(best)[int(0.9 * len(best))] * 1e6:6.1f} us, '
                      f'{sum(best) / duration * 1e3:6.1f} ms CPU per s of bag '
                      f'({len(best)} ticks, {len(samples)} samples; target median '
                      f'<= {TARGET_US:.0f} us: '
                      f'{"met" if median_us <= TARGET_US else "NOT met"})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
