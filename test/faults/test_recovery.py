"""The definition of "the output is live again" after a fault, and the due times it uses."""

import math

import numpy as np
import pytest

from tractor_pitch_ros.nodes import fault_injection
from tractor_pitch_ros.nodes.recorder import HOLD_S, LIVE_S, SEARCH_S, recovery_s

PERIOD_S = 0.002  # the IMU's standard 500 Hz
END_S = 10.0  # the fault's end


def _output(delay_s, keep=None, span=(8.0, 13.0), seed=0):
    """Return (due, arrival) of an estimate per IMU sample, ``delay_s(due)`` late (``keep``)."""
    rng = np.random.default_rng(seed)
    due = np.arange(span[0], span[1], PERIOD_S)
    if keep is not None:
        due = due[keep(due)]
    arrival = due + delay_s(due) + rng.uniform(0.0, 0.001, due.size)  # jitter under 1 ms
    return due, arrival


def _draining(until_s):
    """Return the delays of a backlog drained linearly: 0.2 s at the end, none ``until_s`` on."""
    return lambda due: np.clip(0.2 * (1.0 - (due - END_S) / until_s), 0.0005, 0.2)


@pytest.mark.parametrize('delay, keep, expected', [
    (lambda due: np.full(due.size, 0.001), None, 0.0),
    # A backlog drained by 0.3 s after the end: live from the first arrival within 20 ms.
    (_draining(0.3), None, 0.3 * (1.0 - LIVE_S / 0.2) + LIVE_S),
    # A stall: nothing published for 0.1 s, then the late samples at once.
    (lambda due: np.where((due > END_S + 0.1) & (due < END_S + 0.2),
                          END_S + 0.2 - due, 0.001), None, 0.2),
    # The samples due in the 0.1 s after the end lost: the rate is back from 0.1 s.
    (lambda due: np.full(due.size, 0.001),
     lambda due: (due < END_S) | (due >= END_S + 0.1), 0.1),
], ids=['on time', 'backlog drained', 'stall', 'samples lost'])
def test_the_output_is_live_from_the_first_instant_it_stays_on_time_at_the_imu_rate(
        delay, keep, expected):
    due, arrival = _output(delay, keep)
    found = recovery_s(due, arrival, END_S, PERIOD_S)
    # The instant is an arrival: within a sample period (and its jitter) of the expectation.
    assert found == pytest.approx(expected, abs=PERIOD_S + 0.001)


@pytest.mark.parametrize('delay, keep', [
    (lambda due: np.full(due.size, 0.05), None),  # always 50 ms late
    (lambda due: np.full(due.size, 0.001), lambda due: np.arange(due.size) % 2 == 0),  # 250 Hz
    (_draining(SEARCH_S + HOLD_S), None),  # still late when the search ends
    # On time, but a 30 ms hiccup every 0.4 s: never live for a whole hold.
    (lambda due: np.where(np.round(due / PERIOD_S) % 200 == 0, 0.03, 0.001), None),
], ids=['late', 'half the rate', 'drains too slowly', 'hiccups'])
def test_an_output_that_never_recovers_gives_inf(delay, keep):
    due, arrival = _output(delay, keep)
    assert math.isinf(recovery_s(due, arrival, END_S, PERIOD_S))


def test_the_pairs_may_come_in_any_order_and_the_record_must_cover_the_hold():
    due, arrival = _output(_draining(0.3))
    order = np.random.default_rng(1).permutation(due.size)
    assert recovery_s(due[order], arrival[order], END_S, PERIOD_S) == pytest.approx(
        recovery_s(due, arrival, END_S, PERIOD_S))
    short = arrival < END_S + 0.4  # the record ends before a hold from the recovery
    assert math.isinf(recovery_s(due[short], arrival[short], END_S, PERIOD_S))
    assert math.isinf(recovery_s([], [], END_S, PERIOD_S))


@pytest.mark.parametrize('loop', [0, 1, 3])
@pytest.mark.parametrize('delay_s', [0.0005, 0.4])
def test_the_due_time_undoes_the_injectors_loop_mapping(loop, delay_s):
    # Injector.run publishes bag time t of loop L at t + L span, stamped t - L span.
    span_s, t = 5.016, np.array([0.0, 1.25, 5.0])
    stamp, due = t - loop * span_s, t + loop * span_s
    found = fault_injection.due_times(stamp, due + delay_s, span_s)
    np.testing.assert_allclose(found, due, atol=1e-12)
