"""The 10x overload's schedule: ten times the messages, each with a new distinct stamp."""

import struct

import numpy as np
import pytest

from tractor_pitch_ros.nodes import fault_injection
from tractor_pitch_ros.nodes.overload import _schedule

NS = fault_injection.NS
PERIODS_NS = {'imu': 2_000_000, 'wheel_torque': 5_000_000, 'ground_speed': 20_000_000}


def _messages(span_s: float) -> list[tuple[int, str, bytes]]:
    out = []
    for role, period in PERIODS_NS.items():
        for stamp in range(0, int(span_s * NS), period):
            raw = b'\x00\x01\x00\x00' + struct.pack('<iI', *divmod(stamp, NS)) + b'payload'
            out.append((stamp, role, raw))
    return sorted(out, key=lambda m: m[0])


def _stamp_ns(raw: bytes) -> int:
    sec, nanosec = struct.unpack_from('<iI', raw, 4)
    return sec * NS + nanosec


@pytest.mark.parametrize('factor', [2, 10])
@pytest.mark.parametrize('role', list(PERIODS_NS))
def test_each_message_is_sent_factor_times_with_stamps_period_over_factor_apart(role, factor):
    messages = _messages(2.0)
    span_ns = messages[-1][0] - messages[0][0] + 2_000_000
    # A window that crosses the end of the first loop of the bag into the second.
    plan = {'t0': 100.0, 'wall0_ns': 5 * NS, 'span_ns': span_ns, 'start_s': 1.5,
            'end_s': 2.5, 'factor': factor}
    out = [(due, _stamp_ns(raw)) for due, r, raw in _schedule(messages, (role,), plan)]
    assert len(out) == round(1.0 * NS / PERIODS_NS[role]) * factor
    due = np.array([d for d, _ in out])
    stamps = np.array([s for _, s in out])
    assert ((due >= 101.5) & (due < 102.5 + PERIODS_NS[role] * 1e-9)).all()
    assert (np.diff(due) > 0).all()
    steps = np.diff(stamps)
    # Within a loop every stamp is new, period / factor after the one before; at the
    # loop's end the stamps go back, as the in-process injector's do (Injector.run).
    assert set(steps[steps > 0]) == {PERIODS_NS[role] // factor}
    assert (steps < 0).sum() == 1
    assert len(set(stamps)) == len(stamps)
