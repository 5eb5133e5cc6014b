"""The event detector of ``core/events.py`` and the plot summary of ``plots.Decimated``."""

import math

import numpy as np
import pytest

from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.events import (
    EVENT_COLUMNS, EventDetector, EventSettings, detect_events)
from tractor_pitch_ros.core.params import GRAVITY_M_S2
from tractor_pitch_ros.plots import Decimated

MASS_KG = 4000.0
RATE_HZ = 500.0


def _columns(accel_g: np.ndarray, rng: np.random.Generator, share: float = 0.6,
             t0_ns: int = 1_700_000_000_000_000_000) -> dict[str, np.ndarray]:
    """Rows of an analyze CSV whose forces give ``accel_g`` (g, negative braking)."""
    n = accel_g.size
    t = np.arange(n) / RATE_HZ
    total = -accel_g * MASS_KG * GRAVITY_M_S2
    defined = np.abs(accel_g) > 0.01
    noisy_share = np.where(defined, share + 0.01 * rng.standard_normal(n), np.nan)
    return {'time_s': t, 'stamp_ns': t0_ns + np.round(t * 1e9).astype(np.int64),
            'B_f_n': share * total, 'B_r_n': (1 - share) * total,
            'bf_share': noisy_share, 'alpha': np.where(accel_g < -0.01, 1.2, np.nan),
            'hsf_100_m': np.where(defined, 0.35, np.nan),
            'anti_dive_pct': np.where(defined, 80.0, np.nan),
            'pitch_deg': -accel_g * 1.0 + 0.001 * rng.standard_normal(n)}


def _trapezoid(level_g: float, ramp_s: float, hold_s: float) -> np.ndarray:
    ramp = np.linspace(0.0, level_g, int(ramp_s * RATE_HZ))
    return np.concatenate([ramp, np.full(int(hold_s * RATE_HZ), level_g), ramp[::-1]])


def _quiet(seconds: float) -> np.ndarray:
    return np.zeros(int(seconds * RATE_HZ))


def test_braking_and_traction_events_with_their_steady_phase():
    rng = np.random.default_rng(1)
    accel = np.concatenate([_quiet(1.0), _trapezoid(-0.3, 0.5, 3.0), _quiet(2.0),
                            _trapezoid(0.2, 0.4, 2.0), _quiet(1.0)])
    events = detect_events(_columns(accel, rng), MASS_KG)
    assert [e.kind for e in events] == ['braking', 'traction']
    brake, pull = events
    assert brake.event == 1 and pull.event == 2
    assert brake.steady_accel_g == pytest.approx(-0.3, abs=1e-9)
    assert pull.steady_accel_g == pytest.approx(0.2, abs=1e-9)
    # The event runs from |a| = end_g on the ramp up to end_g on the ramp down.
    ramp_time = 0.5 * 0.03 / 0.3
    assert brake.start_time_s == pytest.approx(1.0 + ramp_time, abs=2.5 / RATE_HZ)
    assert brake.duration_s == pytest.approx(0.5 + 3.0 + 0.5 - 2 * ramp_time, abs=0.01)
    assert brake.start_stamp_ns == 1_700_000_000_000_000_000 + round(brake.start_time_s * 1e9)
    # Steady phase: the hold and the ramps' last 10 %.
    assert brake.steady_duration_s == pytest.approx(3.0 + 2 * 0.05, abs=0.02)
    assert brake.bf_share_mean == pytest.approx(0.6, abs=0.002)
    assert brake.bf_share_std == pytest.approx(0.01, rel=0.1)
    assert brake.alpha_mean == pytest.approx(1.2) and brake.alpha_std == pytest.approx(0.0)
    assert math.isnan(pull.alpha_mean) and math.isnan(pull.alpha_std)
    assert brake.pitch_steady_deg == pytest.approx(0.3, abs=0.001)
    assert brake.pitch_peak_deg == pytest.approx(0.3, abs=0.005)
    assert pull.pitch_peak_deg == pytest.approx(-0.2, abs=0.005)
    assert brake.mean_accel_g == pytest.approx(-0.3 * 3.45 / 3.9, abs=0.01)
    assert list(brake.as_row()) == list(EVENT_COLUMNS)


def test_hysteresis_keeps_one_event_and_short_blips_are_dropped():
    rng = np.random.default_rng(2)
    # A braking plateau at 0.045 g +- 0.01 g (crossing start_g but never end_g), and a
    # 0.2 s blip of 0.4 g.
    wobble = -0.045 + 0.01 * np.sin(np.arange(int(4 * RATE_HZ)) / 20.0)
    accel = np.concatenate([_quiet(1.0), wobble, _quiet(1.0), np.full(100, -0.4),
                            _quiet(1.0)])
    events = detect_events(_columns(accel, rng), MASS_KG)
    assert len(events) == 1
    assert events[0].duration_s == pytest.approx(4.0, abs=0.01)


def test_rows_fed_one_by_one_give_events_as_they_close_and_finish_closes_the_last():
    rng = np.random.default_rng(3)
    accel = np.concatenate([_quiet(0.5), _trapezoid(-0.5, 0.2, 1.0), _quiet(0.5),
                            np.linspace(0.0, -0.3, 100), np.full(2500, -0.3)])
    columns = _columns(accel, rng)
    detector = EventDetector(MASS_KG)
    closed_at = []
    for i in range(accel.size):
        if detector.feed({k: v[i] for k, v in columns.items()}) is not None:
            closed_at.append(i)
    assert len(closed_at) == 1 and columns['time_s'][closed_at[0]] < 2.0
    last = detector.finish()
    assert last is not None and last.event == 2 and last.steady_accel_g == pytest.approx(-0.3)
    assert detector.finish() is None


def test_time_going_backwards_closes_the_open_event():
    rng = np.random.default_rng(4)
    first = _columns(np.concatenate([_quiet(0.5), np.full(1000, -0.3)]), rng)
    detector = EventDetector(MASS_KG)
    for i in range(first['time_s'].size):
        assert detector.feed({k: v[i] for k, v in first.items()}) is None
    event = detector.feed({k: v[0] for k, v in first.items()})
    assert event is not None and event.duration_s == pytest.approx(1000 / RATE_HZ, abs=0.01)


def test_long_events_keep_bounded_rows():
    rng = np.random.default_rng(5)
    accel = np.concatenate([_quiet(0.5), np.full(300_000, -0.2), _quiet(0.5)])
    events = detect_events(_columns(accel, rng), MASS_KG)
    assert len(events) == 1
    assert events[0].steady_duration_s == pytest.approx(600.0, rel=0.01)
    assert events[0].bf_share_mean == pytest.approx(0.6, abs=0.001)


@pytest.mark.parametrize('settings', [dict(start_g=0.02, end_g=0.05), dict(end_g=0.0),
                                      dict(steady_band=0.0), dict(min_duration_s=-1.0)])
def test_bad_settings_are_refused(settings):
    with pytest.raises(ParameterError, match='event'):
        EventSettings(**settings)


def test_decimated_summary_keeps_every_extreme_within_bounded_bins():
    rng = np.random.default_rng(6)
    n = 2_000_000  # 4000 s at 500 Hz
    t = np.arange(n) / RATE_HZ
    y = 0.01 * rng.standard_normal(n)
    spikes = rng.choice(n, size=20, replace=False)
    y[spikes] = 1.0 + rng.random(20)
    summary = Decimated(['y'], bins=1024)
    for start in range(0, n, 4096):
        chunk = slice(start, start + 4096)
        summary.add(t[chunk], {'y': y[chunk], 'y_std': np.full(t[chunk].size, 0.1)})
    out = summary.summary()
    assert 512 <= out['time_s'].size <= 1024
    assert np.nanmax(out['y_max']) == y.max()
    width = summary.width_s
    for k in spikes:
        column = int(t[k] // width)
        at = np.flatnonzero(np.isclose(out['time_s'], (column + 0.5) * width))
        assert at.size == 1 and out['y_max'][at[0]] >= y[k]
        assert out['y_high'][at[0]] >= y[k] + 0.1 - 1e-12
    np.testing.assert_allclose(np.nanmean(out['y']), y.mean(), atol=0.01)
    assert summary.rows == n
