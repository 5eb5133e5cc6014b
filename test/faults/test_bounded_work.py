"""
The estimator's bounded work per tick and its integer-nanosecond stamps (issue #15).

A backlog of samples waiting for a tick is thinned by rule (the oldest of the fullest input
dropped, the newest kept, each counted as ``thinned``); stamps 100 ns apart at Unix-epoch
times are distinct ticks, where float seconds (about 240 ns apart there) could not tell them.
"""

import math

import numpy as np
import pytest

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.estimator import BACKLOG_LIMIT, PitchEstimator
from tractor_pitch_ros.core.measurements import BrakeTorqueSample, GroundSpeedSample, ImuSample

EPOCH_NS = 1_797_000_000_000_000_000  # 2026, where a float second resolves about 240 ns


def imu(ns: int) -> ImuSample:
    return ImuSample(ns * 1e-9, 0.0, 0.0, math.nan, ns)


@pytest.mark.parametrize('count', [BACKLOG_LIMIT + 1, 1000])
def test_a_backlog_is_thinned_to_the_limit_newest_kept_and_counted(count):
    estimator = PitchEstimator(load_params())
    estimator.process(imu(EPOCH_NS))
    torque = np.full(4, 100.0)
    for k in range(1, count + 1):
        estimator.process(BrakeTorqueSample((EPOCH_NS + k * 1000) * 1e-9, torque,
                                            EPOCH_NS + k * 1000))
    kept = estimator._buffer  # noqa: SLF001 - the backlog itself is what is bounded
    assert len(kept) == BACKLOG_LIMIT
    assert kept[-1][2].stamp_ns == EPOCH_NS + count * 1000
    assert kept[0][2].stamp_ns == EPOCH_NS + (count - BACKLOG_LIMIT + 1) * 1000
    assert estimator.health().inputs['brake_torque'].rejected['thinned'] == count - BACKLOG_LIMIT


def test_the_fullest_input_is_thinned_first():
    estimator = PitchEstimator(load_params())
    estimator.process(imu(EPOCH_NS))
    estimator.process(GroundSpeedSample((EPOCH_NS + 1) * 1e-9, 10.0, EPOCH_NS + 1))
    for k in range(2, BACKLOG_LIMIT + 10):
        estimator.process(BrakeTorqueSample((EPOCH_NS + k) * 1e-9, np.zeros(4), EPOCH_NS + k))
    health = estimator.health().inputs
    assert 'thinned' not in health['ground_speed'].rejected
    assert health['brake_torque'].rejected['thinned'] == 9


def test_imu_stamps_100_ns_apart_at_epoch_times_are_distinct_ticks():
    assert (EPOCH_NS + 100) * 1e-9 - EPOCH_NS * 1e-9 != pytest.approx(100e-9, rel=0.1)
    estimator = PitchEstimator(load_params())
    ticks = [estimator.process(imu(EPOCH_NS + 100 * k)) for k in range(3)]
    assert all(t is not None for t in ticks)
    assert 'duplicate_stamp' not in estimator.health().inputs['imu'].rejected


def test_the_same_stamp_again_is_a_duplicate():
    estimator = PitchEstimator(load_params())
    assert estimator.process(imu(EPOCH_NS)) is not None
    assert estimator.process(imu(EPOCH_NS)) is None
    assert estimator.health().inputs['imu'].rejected['duplicate_stamp'] == 1
