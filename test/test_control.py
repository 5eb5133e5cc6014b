"""The reference controller's logic: saturation, anti-windup, feedforward fade-out, NaN."""

import math

import numpy as np
import pytest

from tractor_pitch_ros.core.control import ControllerSettings, SuspensionController
from tractor_pitch_ros.core.errors import ParameterError

DT = 0.002


def run(controller, times, pitch, rate=0.0):
    return np.array([controller.update(t, pitch, rate) for t in times])


def test_passive_commands_nothing():
    ctl = SuspensionController(ControllerSettings(mode='passive'))
    ctl.set_feedforward(0.0, 5000.0)
    assert run(ctl, np.arange(1, 100) * DT, 0.01, 0.1).tolist() == [0.0] * 99


def test_pd_terms_add_up_below_saturation():
    s = ControllerSettings(mode='feedback', pitch_integral_gain_n_rad_s=0.0, pitch_settle_s=0.0)
    ctl = SuspensionController(s)
    u = ctl.update(0.0, 0.001, 0.01)
    assert u == pytest.approx(s.pitch_gain_n_rad * 0.001 + s.pitch_rate_gain_n_s_rad * 0.01)


@pytest.mark.parametrize('sign', [1.0, -1.0])
def test_saturation_and_anti_windup(sign):
    """A large pitch saturates the command; the integral does not wind up meanwhile."""
    s = ControllerSettings(mode='feedback', force_limit_n=5000.0)
    ctl = SuspensionController(s)
    times = np.arange(0, 2000) * DT
    u = run(ctl, times, sign * 0.05)
    assert np.all(np.abs(u) <= 5000.0)
    assert u[-1] == sign * 5000.0
    wound = ctl.integral_n
    # Saturated at once (k_p 0.05 = 40 kN > 5 kN): the integral never grew.
    assert wound == 0.0
    # Back at zero pitch, the command leaves saturation at once (no wound-up integral).
    assert ctl.update(times[-1] + DT, 0.0, 0.0) == pytest.approx(0.0)


def test_integral_removes_a_steady_error_and_is_limited():
    s = ControllerSettings(mode='feedback', pitch_gain_n_rad=0.0, pitch_rate_gain_n_s_rad=0.0,
                           pitch_integral_gain_n_rad_s=1e6, force_limit_n=1000.0,
                           pitch_settle_s=0.0)
    ctl = SuspensionController(s)
    u = run(ctl, np.arange(0, 101) * DT, 0.001)
    # The command uses the integral up to the previous tick: 99 ticks after 100 samples.
    assert u[-1] == pytest.approx(1e6 * 0.001 * 99 * DT, rel=1e-9)
    run(ctl, np.arange(101, 5000) * DT, 0.001)
    assert ctl.integral_n <= 1000.0


def test_feedforward_fades_in_then_out_when_stale():
    s = ControllerSettings(mode='feedforward', stale_after_s=0.1, fade_time_s=0.2)
    ctl = SuspensionController(s)
    times = np.arange(0, 400) * DT           # 0 .. 0.8 s
    out = []
    for t in times:
        if t < 0.3:
            ctl.set_feedforward(t, 2000.0)   # the estimator stops at 0.3 s
        out.append(ctl.update(t, math.nan, math.nan))
    out = np.array(out)
    # In: a linear ramp over 0.2 s.
    np.testing.assert_allclose(out[times <= 0.2], 2000.0 * times[times <= 0.2] / 0.2,
                               atol=1e-6)
    assert out[(times > 0.2) & (times < 0.39)] == pytest.approx(2000.0)
    # Stale after 0.4 s (0.3 + 0.1): out over 0.2 s, smoothly (no step larger than a tick's).
    assert np.max(np.abs(np.diff(out))) <= 2000.0 * DT / 0.2 + 1e-6
    assert out[-1] == 0.0
    assert out[np.searchsorted(times, 0.5)] == pytest.approx(1000.0, abs=50.0)


@pytest.mark.parametrize('mode', ['feedback', 'feedforward', 'both'])
def test_nan_never_reaches_the_command(mode):
    rng = np.random.default_rng(7)
    ctl = SuspensionController(ControllerSettings(mode=mode))
    for k in range(2000):
        t = k * DT
        if rng.uniform() < 0.5:
            ctl.set_feedforward(t, math.nan if rng.uniform() < 0.5 else rng.normal(0, 3000))
        pitch = math.nan if rng.uniform() < 0.3 else rng.normal(0.0, 0.01)
        rate = math.nan if rng.uniform() < 0.3 else rng.normal(0.0, 0.05)
        u = ctl.update(t, pitch, rate)
        assert math.isfinite(u) and abs(u) <= 15000.0


def test_undefined_feedforward_fades_like_a_stale_one():
    ctl = SuspensionController(ControllerSettings(mode='feedforward', fade_time_s=0.1))
    for k in range(100):
        ctl.set_feedforward(k * DT, 1000.0)
        ctl.update(k * DT, 0.0, 0.0)
    u = [ctl.update(t, 0.0, 0.0) for t in 0.2 + np.arange(200) * DT
         if ctl.set_feedforward(t, math.nan) is None]
    assert u[0] == pytest.approx(1000.0, abs=30.0)
    assert u[-1] == 0.0


@pytest.mark.parametrize('field, value', [('pitch_gain_n_rad', -1.0), ('force_limit_n', 0.0),
                                          ('fade_time_s', 0.0), ('mode', 'pid')])
def test_settings_are_validated(field, value):
    with pytest.raises(ParameterError, match=field):
        ControllerSettings(**{field: value})


@pytest.mark.parametrize('std, acts', [(0.001, True), (0.004, True), (0.02, False),
                                       (math.nan, False)])
def test_a_pitch_too_uncertain_to_act_on_drops_the_p_and_i_terms(std, acts):
    # A converging filter (after a start or a reset) reports its pitch with a large std.
    s = ControllerSettings(mode='feedback', max_pitch_std_rad=0.005, pitch_settle_s=0.0)
    ctl = SuspensionController(s)
    u = [ctl.update(k * DT, 0.01, 0.02, std) for k in range(10)]
    rate_only = s.pitch_rate_gain_n_s_rad * 0.02
    if acts:
        assert u[0] == pytest.approx(s.pitch_gain_n_rad * 0.01 + rate_only)
        assert ctl.integral_n > 0.0
    else:
        assert u == pytest.approx([rate_only] * 10)
        assert ctl.integral_n == 0.0


def test_a_feedforward_too_uncertain_does_not_fade_in():
    s = ControllerSettings(mode='feedforward', max_feedforward_std_n=1000.0, fade_time_s=0.1)
    ctl = SuspensionController(s)
    for k in range(100):
        ctl.set_feedforward(k * DT, 3000.0, std_n=2500.0)
        assert ctl.update(k * DT, 0.0, 0.0) == 0.0
    for k in range(100, 200):
        ctl.set_feedforward(k * DT, 3000.0, std_n=300.0)
        u = ctl.update(k * DT, 0.0, 0.0)
    assert u == pytest.approx(3000.0)


@pytest.mark.parametrize('lead_s', [0.0, 0.03])
def test_the_feedforward_leads_by_its_rate_while_it_changes(lead_s):
    s = ControllerSettings(mode='feedforward', feedforward_lead_s=lead_s, fade_time_s=0.01)
    ctl = SuspensionController(s)
    slope = 20000.0                                   # N/s: a braking build-up
    for k in range(200):
        ctl.set_feedforward(k * DT, 1000.0 + slope * k * DT)
        u = ctl.update(k * DT, 0.0, 0.0)
    assert u == pytest.approx(1000.0 + slope * 199 * DT + lead_s * slope, rel=1e-6)
    for k in range(200, 400):                         # then steady: no lead left
        ctl.set_feedforward(k * DT, 5000.0)
        u = ctl.update(k * DT, 0.0, 0.0)
    assert u == pytest.approx(5000.0, abs=1e-6)


def test_the_pitch_is_acted_on_only_once_it_has_settled():
    # After a start or a reset the filter's pitch converges: its std falls through the limit
    # before the estimate is right. The P term waits pitch_settle_s; a std above the limit
    # starts the wait again.
    s = ControllerSettings(mode='feedback', pitch_rate_gain_n_s_rad=0.0,
                           pitch_integral_gain_n_rad_s=0.0, pitch_settle_s=0.2)
    ctl = SuspensionController(s)
    u = [ctl.update(k * DT, 0.01, 0.0, 0.001) for k in range(150)]      # 0 - 0.298 s
    first = next(k for k, v in enumerate(u) if v)
    assert first * DT == pytest.approx(0.2)
    assert u[-1] == pytest.approx(s.pitch_gain_n_rad * 0.01)
    assert ctl.update(150 * DT, 0.01, 0.0, 0.02) == 0.0                  # too uncertain
    assert ctl.update(151 * DT, 0.01, 0.0, 0.001) == 0.0                 # waits again
