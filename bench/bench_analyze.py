"""
``tractor-pitch analyze`` speed against real time (issue 4 target: at least 30x).

A simulated 4x4 -0.5 g braking bag at the standard profile's rates (IMU 500 Hz, brake torque
and wheel speeds 200 Hz, radar and wheel slip 50 Hz; production sensors, and the
instrumented set with 500 Hz hub torque) is analyzed in process as the CLI does it: bag
reading, contract decoding, the estimator and the CSV rows (the CSV file itself is written
once at the end and included). Printed: bag seconds per wall second, and where the time
goes (reading and decoding alone, the estimator alone).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from tractor_pitch_ros.bag.writer import write_bag, write_truth_csv
from tractor_pitch_ros.cli.analyze import _columns, analyze_bag, bag_samples
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.estimator import PitchEstimator
from tractor_pitch_ros.sim.run import run_scenario

TARGET = 30.0


def main() -> int:
    params = load_params()
    with tempfile.TemporaryDirectory() as tmp:
        for sensors in ('production', 'instrumented'):
            bag = Path(tmp) / sensors
            result = run_scenario(params, 'brake', -0.5, sensor_set=sensors, seed=0)
            count = write_bag(bag, result.sensors)
            duration = float(result.truth['time_s'][-1])
            list(bag_samples(bag))                      # warm the typestore once
            start = time.perf_counter()
            samples = list(bag_samples(bag))
            read = time.perf_counter() - start
            estimator = PitchEstimator(params)
            start = time.perf_counter()
            for sample in samples:
                estimator.process(sample)
            filt = time.perf_counter() - start
            start = time.perf_counter()
            rows, _ = analyze_bag(bag, PitchEstimator(params))
            write_truth_csv(Path(tmp) / 'out.csv', _columns(rows))
            total = time.perf_counter() - start
            print(f'{sensors:12s}: {duration:.2f} s of bag, {count} messages, analyzed in '
                  f'{total:.2f} s = {duration / total:5.1f}x real time (target >= '
                  f'{TARGET:.0f}x: {"met" if duration / total >= TARGET else "NOT met"}); '
                  f'reading + decoding alone {duration / read:5.1f}x '
                  f'({read / count * 1e6:.1f} us/message), estimator alone '
                  f'{duration / filt:5.1f}x')
    return 0


if __name__ == '__main__':
    sys.exit(main())
