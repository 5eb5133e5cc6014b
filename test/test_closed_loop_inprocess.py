"""
The closed loop in one process (``sim/loop.py``): the actuator's force as an input.

Where the filter's pitch model is the truth's own (rigid tyres in both: Eq. 25 with
Q - l F_a; compliant tyres in both: ``tyre_dynamics``), the actuator acting must leave the
estimator's front share as accurate as passive (issue #14: at most 1.2x); read as a passive
suspension, the actuator's work moves the split. Over 8 seeds: ``bench/closed_loop_share.py``,
``docs/closed_loop.md``.
"""

import numpy as np
import pytest

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.control import ControllerSettings
from tractor_pitch_ros.core.estimator import EstimatorSettings
from tractor_pitch_ros.sim.loop import run_loop

PARAMS = load_params().replace(driveline='4x4', brake_location='hub', pole_height_m=0.35)


def in_process_loop(controller, rigid, *, force_input=True):
    """Run the 4x4 -0.5 g loop in one process; the filter's tyres as the truth's."""
    run = run_loop(PARAMS, ControllerSettings(mode=controller), rigid_tyres=rigid,
                   estimator=EstimatorSettings(tyre_dynamics=0 if rigid else 1),
                   force_input=force_input)
    return run.truth, run.estimates


def share_errors(truth, estimates):
    """Front share errors from 3 s to 0.3 s before the stop (the closed loop's window)."""
    t_est = np.array([e.stamp_s for e in estimates])
    t = truth['time_s']
    steady = (t_est >= 3.0) & (t_est <= t[-1] - 0.3)
    err = (np.array([e.bf_share for e in estimates])
           - np.interp(t_est, t, truth['bf_share']))[steady]
    return err[np.isfinite(err)]


def share_p95(truth, estimates):
    """p95 |front share error| over the closed loop's window."""
    return np.percentile(np.abs(share_errors(truth, estimates)), 95)


@pytest.fixture(scope='module', params=[True, False], ids=['rigid', 'compliant'])
def runs(request):
    """Passive, both, and both with the force unread: 4x4 hub brakes, -0.5 g."""
    rigid = request.param
    return rigid, {name: in_process_loop(controller, rigid, force_input=read)
                   for name, controller, read in (('passive', 'passive', True),
                                                  ('both', 'both', True),
                                                  ('unread', 'both', False))}


def test_the_share_error_with_the_actuator_acting_is_within_1_2_times_passive(runs):
    rigid, runs = runs
    # The actuator acts (1.7 kN in the build-up: with the pole at 350 mm the passive body's
    # suspension pitches by 0.05 deg only).
    assert runs['both'][0]['actuator_force_n'].max() > 1000.0
    passive, both = share_p95(*runs['passive']), share_p95(*runs['both'])
    assert both <= 1.2 * passive
    # Without the force input the pitch relation reads the actuator's work as a split
    # change (the test can fail): seed 0, the steady mean error moves from the passive
    # run's by -0.050 (rigid tyres) / +0.018 (compliant) unread, by +0.003 / +0.005 read.
    passive_mean = np.mean(share_errors(*runs['passive']))
    shift = {name: np.mean(share_errors(*runs[name])) - passive_mean
             for name in ('both', 'unread')}
    assert abs(shift['unread']) > max(0.015, 2.0 * abs(shift['both']))
