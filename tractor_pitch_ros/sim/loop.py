"""
The closed loop in one process: truth model, sensors, estimator and controller, deterministic.

``tractor-pitch closed-loop`` runs ``tractor_sim``, ``pitch_estimator`` and
``suspension_controller`` as three processes over DDS in real time; its figures depend on the
scheduling. This module runs the same parts in one process, step by step, as fast as the
machine goes and the same on every run (for tests, and for tuning a controller's gains
before taking it to the nodes):

- the truth model and its actuator (:class:`~tractor_pitch_ros.sim.stepper.Stepper`, 1 ms
  steps) and the live sensors (:class:`~tractor_pitch_ros.sim.stepper.LiveSensors`) of
  ``tractor_sim``, with the actuator's measured force sent with each IMU sample;
- the estimator (:class:`~tractor_pitch_ros.core.estimator.PitchEstimator`) taking every
  sample in the order ``tractor_sim`` publishes them;
- the controller (:class:`~tractor_pitch_ros.core.control.SuspensionController`) answering
  every IMU sample with the estimate of the IMU sample before it (its body pitch and
  ``level_front_force_n``, as ``pitch_feedforward`` carries it, with their std as the
  numeric output carries them): over DDS the estimate of a sample reaches the controller
  after the controller has answered that sample;
- the command applied ``latency_steps`` steps after the IMU sample it answers (1: the next
  step, the loop latency the nodes reach under ``SCHED_FIFO``).

What it leaves out is what the nodes add: DDS, serialisation, scheduling (the loop latency's
tail, lost samples).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Optional

import numpy as np

from tractor_pitch_ros.core.control import ControllerSettings, SuspensionController
from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.estimator import Estimate, PitchEstimator
from tractor_pitch_ros.core.measurements import (
    BrakeTorqueSample, GroundSpeedSample, ImuSample, Sample, WheelSlipSample,
    WheelTorqueSample)
from tractor_pitch_ros.core.models.suspension_force import SuspensionForceSample
from tractor_pitch_ros.core.params import TractorParams
from tractor_pitch_ros.core.settings import EstimatorSettings
from tractor_pitch_ros.sim.manoeuvres import paper_braking, traction
from tractor_pitch_ros.sim.run import Trajectory, build_model, truth_table
from tractor_pitch_ros.sim.sensors import PROFILES, draw_errors
from tractor_pitch_ros.sim.stepper import LIVE_STEP_S, LiveSample, LiveSensors, Stepper

MANOEUVRES = ('brake', 'traction')
LiveRow = tuple[list[float], tuple[float, ...], list[float], float, float]
"""One step of a live run: state, auxiliary signals, torques, actuator force and command."""


@dataclass(frozen=True)
class LoopRun:
    """A closed-loop run: the truth (with the actuator's force and command), the estimates."""

    name: str
    truth: dict[str, np.ndarray]
    estimates: list[Estimate]
    commands: list[tuple[int, float]]
    """(stamp of the IMU sample answered, ns; command, N), in order."""
    latency_ms: float
    """Sensor stamp to command applied, ms (``latency_steps`` steps)."""


def live_run(params: TractorParams, manoeuvre: str = 'brake', accel_g: float = 0.0,
             profile: str = 'standard', seed: int = 0, rigid_tyres: bool = False
             ) -> tuple[str, Stepper, LiveSensors]:
    """
    Build the stepper and live sensors of one run (``tractor_sim``'s too); return its name too.

    ``accel_g`` 0 takes the manoeuvre's default (-0.5 g braking, +0.2 g traction); the seed
    draws the sensors' constant errors and then their noise; ``rigid_tyres``: the truth's
    tyres rigid (the pitch dynamics the filter's Eq. 25 assumes).
    """
    if manoeuvre not in MANOEUVRES:
        raise ParameterError(f'manoeuvre {manoeuvre!r}: choose {", ".join(MANOEUVRES)}')
    sensor_profile = PROFILES.get(profile)
    if sensor_profile is None:
        raise ParameterError(f'profile {profile!r}: choose {", ".join(PROFILES)}')
    rng = np.random.default_rng(int(seed))
    errors = draw_errors(sensor_profile, rng)
    model = build_model(params, profile, errors, rigid_tyres=rigid_tyres)
    if manoeuvre == 'brake':
        run = paper_braking(params, model.effective_mass_kg, accel_g or -0.5)
    else:
        run = traction(params, model.effective_mass_kg, accel_g or 0.2)
    return (run.name, Stepper(model, run, LIVE_STEP_S),
            LiveSensors(params, sensor_profile, errors, rng, LIVE_STEP_S))


def core_sample(sample: LiveSample) -> Sample:
    """Convert a live sensor sample to the estimator's (what the contract decodes it to)."""
    t, v = sample.stamp_ns * 1e-9, sample.values
    role = sample.role
    if role == 'imu':
        return ImuSample(t, v[0], v[2], v[3], sample.stamp_ns)
    if role == 'wheel_torque':
        return WheelTorqueSample(t, np.full(4, math.nan), np.array(v), sample.stamp_ns)
    if role == 'brake_torque':
        return BrakeTorqueSample(t, np.array(v), sample.stamp_ns)
    if role == 'wheel_slip':
        return WheelSlipSample(t, np.array(v), sample.stamp_ns)
    return GroundSpeedSample(t, v[0], sample.stamp_ns)


def run_loop(params: TractorParams, controller: ControllerSettings, *,
             manoeuvre: str = 'brake', accel_g: float = 0.0, profile: str = 'standard',
             seed: int = 0, latency_steps: int = 1,
             estimator: Optional[EstimatorSettings] = None, rigid_tyres: bool = False,
             force_input: bool = True) -> LoopRun:
    """
    Run one manoeuvre in closed loop; see the module docstring.

    ``force_input``: whether the estimator reads the actuator's force
    (``front_suspension_force``); without it the pitch model assumes a passive suspension.
    """
    if latency_steps < 1:
        raise ParameterError(f'latency_steps {latency_steps}: must be at least 1')
    name, st, sensors = live_run(params, manoeuvre, accel_g, profile, seed, rigid_tyres)
    filt = PitchEstimator(params, estimator)
    ctl = SuspensionController(controller)
    due: deque[tuple[int, float]] = deque()
    last: Optional[Estimate] = None
    estimates: list[Estimate] = []
    commands: list[tuple[int, float]] = []
    rows: list[LiveRow] = []
    command = 0.0
    while True:
        while due and due[0][0] <= st.index:
            command = due.popleft()[1]
            st.command(command)
        rows.append((st.y, st.aux, st.torques, st.actuator.force_n, command))
        if st.finished:
            break
        st.step()
        for live in sensors.samples(st):
            sample = core_sample(live)
            if isinstance(sample, ImuSample):
                pitch = pitch_std = math.nan
                if last is not None:
                    pitch, pitch_std = math.radians(last.pitch_deg), math.radians(
                        last.pitch_deg_std)
                    ctl.set_feedforward(last.stamp_s, last.level_front_force_n,
                                        last.feedforward_front_force_n_std)
                answer = ctl.update(sample.stamp_s, pitch, sample.gyro_y_rad_s, pitch_std)
                due.append((st.index + latency_steps, answer))
                commands.append((live.stamp_ns, answer))
            estimate = filt.process(sample)
            if estimate is not None:
                estimates.append(estimate)
                last = estimate
            if force_input and isinstance(sample, ImuSample):
                filt.process(SuspensionForceSample(sample.stamp_s, st.actuator.force_n,
                                                   sample.stamp_ns))
    return LoopRun(name, live_truth(params, rows, st.step_s), estimates, commands,
                   latency_steps * st.step_s * 1e3)


def live_truth(params: TractorParams, rows: list[LiveRow], step_s: float
               ) -> dict[str, np.ndarray]:
    """Build the truth table of a live run's steps, with ``actuator_force_n`` and the command."""
    traj = Trajectory(t_s=np.arange(len(rows)) * step_s,
                      states=np.array([r[0] for r in rows]),
                      aux=np.array([r[1] for r in rows]),
                      torques=np.array([r[2] for r in rows]))
    truth = truth_table(params, traj)
    truth['actuator_force_n'] = np.array([r[3] for r in rows])
    truth['actuator_command_n'] = np.array([r[4] for r in rows])
    return truth
