"""
The closed loop in one process: simulator, estimator and reference controller, deterministic.

``tractor-pitch closed-loop`` runs ``tractor_sim``, ``pitch_estimator`` and
``suspension_controller`` as three processes over DDS in real time, so each run's timing
differs a little. :func:`in_process_loop` runs the same parts in one process, faster than
real time and the same at every run: the :class:`~tractor_pitch_ros.sim.stepper.Stepper`
and :class:`~tractor_pitch_ros.sim.stepper.LiveSensors` of the simulator node, the
estimator fed each sample as the node decodes it (the actuator's force with each IMU
sample, after it, as ``tractor_sim`` publishes it), and the reference controller
(:class:`~tractor_pitch_ros.core.control.SuspensionController`) answering each IMU sample
with the estimator's body pitch and feedforward; its command acts from the next 1 ms step
(the live loop's best latency). ``bench/closed_loop_share.py`` uses it over seeds.
"""

from __future__ import annotations

import math
import numpy as np

from tractor_pitch_ros.core.control import ControllerSettings, SuspensionController
from tractor_pitch_ros.core.estimator import Estimate, EstimatorSettings, PitchEstimator
from tractor_pitch_ros.core.measurements import (
    BrakeTorqueSample, GroundSpeedSample, ImuSample, Sample, WheelSlipSample,
    WheelTorqueSample)
from tractor_pitch_ros.core.models.suspension_force import SuspensionForceSample
from tractor_pitch_ros.core.params import TractorParams
from tractor_pitch_ros.sim.manoeuvres import paper_braking, traction
from tractor_pitch_ros.sim.run import Trajectory, build_model, truth_table
from tractor_pitch_ros.sim.sensors import PROFILES, draw_errors
from tractor_pitch_ros.sim.stepper import LIVE_STEP_S, LiveSample, LiveSensors, Stepper

_NO_EFFORT = np.full(4, math.nan)
"""``wheel_torque`` without hub torque transducers: no effort, as the simulator publishes."""


def core_sample(live: LiveSample) -> Sample:
    """Return the estimator's sample of one simulator sample (what the node decodes)."""
    ns = live.stamp_ns
    t, v = ns * 1e-9, live.values
    if live.role == 'imu':
        return ImuSample(t, v[0], v[2], v[3], ns)
    if live.role == 'wheel_torque':
        return WheelTorqueSample(t, _NO_EFFORT, np.array(v), ns)
    if live.role == 'brake_torque':
        return BrakeTorqueSample(t, np.array(v), ns)
    if live.role == 'ground_speed':
        return GroundSpeedSample(t, v[0], ns)
    return WheelSlipSample(t, np.array(v), ns)


def in_process_loop(params: TractorParams, controller: str, manoeuvre: str, accel_g: float,
                    seed: int, rigid_tyres: bool = False, force_input: bool = True
                    ) -> tuple[dict[str, np.ndarray], list[Estimate]]:
    """
    Run the loop in this process; return the truth table and the estimates.

    ``controller``: a :data:`~tractor_pitch_ros.core.control.CONTROLLER_MODES` at the default
    gains; ``manoeuvre``: brake or traction at ``accel_g``; ``seed`` draws the standard
    profile's sensor errors and noise, as ``tractor_sim``'s; ``rigid_tyres``: the truth's
    tyres rigid (the pitch dynamics of the filter's Eq. 25); ``force_input``: whether the
    estimator reads the actuator's force (``front_suspension_force``). The truth table is the
    simulator's ``truth.csv`` columns at 1 ms plus ``actuator_force_n``.
    """
    profile = PROFILES['standard']
    rng = np.random.default_rng(seed)
    errors = draw_errors(profile, rng)
    model = build_model(params, 'standard', errors, rigid_tyres=rigid_tyres)
    make = paper_braking if manoeuvre == 'brake' else traction
    stepper = Stepper(model, make(params, model.effective_mass_kg, accel_g), LIVE_STEP_S)
    sensors = LiveSensors(params, profile, errors, rng, LIVE_STEP_S)
    estimator = PitchEstimator(params, EstimatorSettings())
    estimator.wheel_torque_ticks = False
    control = SuspensionController(ControllerSettings(mode=controller))
    rows, estimates = [], []
    while True:
        rows.append((stepper.y, stepper.aux, stepper.torques, stepper.actuator.force_n))
        if stepper.finished:
            break
        stepper.step()
        for live in sensors.samples(stepper):
            estimate = estimator.process(core_sample(live))
            if live.role != 'imu':
                continue
            if force_input:
                estimator.process(SuspensionForceSample(
                    live.stamp_ns * 1e-9, stepper.actuator.force_n, live.stamp_ns))
            if estimate is not None:
                estimates.append(estimate)
                control.set_feedforward(estimate.stamp_s, estimate.level_front_force_n)
                stepper.command(control.update(estimate.stamp_s,
                                               math.radians(estimate.pitch_deg),
                                               live.values[2]))
    traj = Trajectory(t_s=np.arange(len(rows)) * stepper.step_s,
                      states=np.array([r[0] for r in rows]),
                      aux=np.array([r[1] for r in rows]),
                      torques=np.array([r[2] for r in rows]))
    truth = truth_table(params, traj)
    truth['actuator_force_n'] = np.array([r[3] for r in rows])
    return truth, estimates
