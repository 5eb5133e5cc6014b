"""The closed loop in one process (``sim/loop.py``): deterministic, and it closes."""

import json

import numpy as np
import pytest

from tractor_pitch_ros.cli import main
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.control import ControllerSettings
from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.sim.loop import run_loop

BODY_4X2 = load_params().replace(driveline='4x2', brake_location='body')


def steady_and_peak(run):
    t, pitch = run.truth['time_s'], run.truth['pitch_deg']
    steady = (t >= 3.0) & (t <= t[-1] - 0.3)
    started = pitch[t >= 2.0]
    return float(np.mean(pitch[steady])), float(started[np.argmax(np.abs(started))])


@pytest.fixture(scope='module')
def runs():
    return {mode: run_loop(BODY_4X2, ControllerSettings(mode=mode), seed=3)
            for mode in ('passive', 'both')}


def test_the_same_run_twice_is_the_same_to_the_last_bit(runs):
    again = run_loop(BODY_4X2, ControllerSettings(mode='both'), seed=3)
    for key, column in runs['both'].truth.items():
        np.testing.assert_array_equal(again.truth[key], column, err_msg=key)
    assert [e.bf_share for e in again.estimates] == [e.bf_share for e in runs['both'].estimates]


def test_the_loop_closes_the_actuator_holds_the_body_level(runs):
    passive_steady, passive_peak = steady_and_peak(runs['passive'])
    both_steady, both_peak = steady_and_peak(runs['both'])
    assert passive_steady > 0.9          # 4x2, brakes on the body: the body dives ~1 deg
    assert abs(both_steady) <= 0.1 * passive_steady
    assert abs(both_peak) <= 0.4 * passive_peak
    assert np.all(runs['passive'].truth['actuator_force_n'] == 0.0)
    assert np.max(runs['both'].truth['actuator_force_n']) > 1000.0


def test_every_imu_sample_is_answered_the_next_step(runs):
    run = runs['both']
    imu = [e.stamp_s for e in run.estimates]
    assert len(run.commands) == len(imu)
    assert run.latency_ms == pytest.approx(1.0)
    assert np.isfinite([c[1] for c in run.commands]).all()


def test_a_latency_below_one_step_is_refused():
    with pytest.raises(ParameterError, match='latency_steps 0'):
        run_loop(BODY_4X2, ControllerSettings(), latency_steps=0)


def test_the_cli_runs_it_in_process(tmp_path, capsys):
    assert main(['closed-loop', '--in-process', '--driveline', '4x2', '--brakes', 'body',
                 '--controller', 'feedback', '--out', str(tmp_path), '--json']) == 0
    summary = json.loads(capsys.readouterr().out)     # strict JSON: no NaN
    assert summary['controller'] == 'feedback'
    assert summary['loop_latency_p99_ms'] == 1.0 and summary['wall_latency_p99_ms'] is None
    assert abs(summary['steady_pitch_deg']) < 0.2
    assert {'truth.csv', 'latency.csv', 'estimate.csv', 'run.json'} <= {
        p.name for p in tmp_path.iterdir()}
