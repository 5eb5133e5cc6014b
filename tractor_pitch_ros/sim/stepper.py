"""
Step-wise integration of the truth model with an active front suspension, and live sensors.

:func:`~tractor_pitch_ros.sim.run.simulate` integrates a whole manoeuvre at once; a closed
loop needs the model one step at a time with the actuator force held over each step, the
actuator command taken between steps, and the sensor samples due at each step. The
:class:`Stepper` gives that: the same RK4 step (:meth:`TractorModel.rk4_step`), the same
initial state, torques sampled at the stage instants of the manoeuvre, and a
:class:`~tractor_pitch_ros.sim.actuator.ForceActuator` advanced with the model. With no
command its rows equal :func:`simulate`'s (``test/test_closed_loop_sim.py``).

:class:`LiveSensors` are the sensor models of :mod:`tractor_pitch_ros.sim.sensors` sample by
sample: the same profile, the same per-run errors (drawn by
:func:`~tractor_pitch_ros.sim.sensors.draw_errors`), the same IMU specific force, noise and
brake torque models, at the same rates. Two simplifications: the encoders are read as the
true spin plus white noise (no pulse timing), and ``wheel_slip`` uses the latest encoder
speeds as the batch model does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.params import TractorParams
from tractor_pitch_ros.sim.actuator import ForceActuator
from tractor_pitch_ros.sim.manoeuvres import Manoeuvre
from tractor_pitch_ros.sim.run import (
    _AUX, _IDX, DivergenceError, _actuators, _check_state, initial_state)
from tractor_pitch_ros.sim.sensors import (
    SLIP_MIN_SPEED_M_S, RunErrors, SensorProfile, imu_specific_force)
from tractor_pitch_ros.sim.tractor import TractorModel

LIVE_STEP_S = 0.001
"""Integration step of a live (closed-loop) run, s: commands act within 1 ms."""


class Stepper:
    """The truth model advanced one RK4 step at a time, with its actuator."""

    def __init__(self, model: TractorModel, manoeuvre: Manoeuvre,
                 step_s: float = LIVE_STEP_S) -> None:
        """Start from the steady rolling state of ``manoeuvre`` on ``model``."""
        if not 0.0 < step_s <= 0.01:
            raise ParameterError(f'integration step {step_s} s is out of range (0, 0.01] s')
        manoeuvre.check_for(model.params)
        self.model, self.manoeuvre, self.step_s = model, manoeuvre, step_s
        self.steps = int(math.floor(manoeuvre.duration_s / step_s + 1e-9))
        self._hub_body = model.split_front_brake(1.0)
        self.actuator = ForceActuator(model.params)
        self.index = 0
        self.torques = self._torques(0.0)
        self.y = initial_state(model, manoeuvre.initial_speed_m_s, tuple(self.torques))
        _check_state(0.0, self.y)
        self.k1, self.aux = model.derivatives(self.y, *self.torques, 0.0)

    def _torques(self, t_s: float) -> list[float]:
        return _actuators(self._hub_body, self.manoeuvre.torques(np.array([t_s])))[0].tolist()

    @property
    def t_s(self) -> float:
        """Time of the current state, s."""
        return self.index * self.step_s

    @property
    def finished(self) -> bool:
        """Whether the manoeuvre is over (its duration, or below its stop speed)."""
        stop = self.manoeuvre.stop_speed_m_s
        return self.index >= self.steps or (stop > 0.0 and self.y[1] <= stop)

    def command(self, force_n: float) -> None:
        """Command the actuator force from now on, N (positive lifts the body's front)."""
        self.actuator.command(self.t_s, force_n)

    def step(self) -> None:
        """Advance one step; the actuator force at the step's start is held over it."""
        h = self.step_s
        t = self.t_s
        force = self.actuator.force_n
        u_mid, u_end = self._torques(t + 0.5 * h), self._torques(t + h)
        try:
            self.y = self.model.rk4_step(self.y, self.k1, self.torques, u_mid, u_end, h, force)
        except (ArithmeticError, ValueError) as err:
            raise DivergenceError(f'the simulation diverged at t = {t:.3f} s ({err})') from err
        self.index += 1
        _check_state(self.t_s, self.y)
        self.actuator.advance(h)
        self.torques = u_end
        self.k1, self.aux = self.model.derivatives(self.y, *u_end, self.actuator.force_n)

    def state(self, name: str) -> float:
        """One entry of the current state by its name (``STATE_NAMES``)."""
        return self.y[_IDX[name]]

    def signal(self, name: str) -> float:
        """One auxiliary signal of the current state by its name (``AUX_NAMES``)."""
        return self.aux[_AUX[name]]


@dataclass(frozen=True)
class LiveSample:
    """One sensor sample: its input role, stamp (ns since the run's start) and values."""

    role: str
    stamp_ns: int
    values: tuple[float, ...]


class LiveSensors:
    """
    The sensor models of a run, sample by sample from a :class:`Stepper`'s state.

    Values per role: ``imu`` (f_x, f_z, gyro y, pitch or NaN), ``wheel_torque`` (four wheel
    speeds, front left first), ``brake_torque`` (four brake torques), ``ground_speed``
    (radar speed), ``wheel_slip`` (four slip ratios, NaN near rest). A sensor's rate must be a
    whole number of steps.
    """

    def __init__(self, params: TractorParams, profile: SensorProfile, errors: RunErrors,
                 rng: np.random.Generator, step_s: float, orientation: bool = False) -> None:
        """Use the run's ``errors`` (drawn once) and ``rng`` for the white noise."""
        self.params, self.profile, self.errors, self.rng = params, profile, errors, rng
        self.orientation = orientation
        self.every: dict[str, int] = {}
        for role, rate in (('imu', profile.imu_rate_hz), ('wheel_torque', profile.wheel_rate_hz),
                           ('brake_torque', profile.brake_rate_hz),
                           ('ground_speed', profile.radar_rate_hz)):
            steps = 1.0 / (rate * step_s)
            if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
                raise ParameterError(f'{role} rate {rate} Hz is not a whole number of '
                                     f'{step_s} s steps')
            self.every[role] = int(round(steps))
        self.radius = np.array([params.front_wheel_radius_m] * 2
                               + [params.rear_wheel_radius_m] * 2)
        self._speeds: Optional[np.ndarray] = None

    def samples(self, stepper: Stepper) -> list[LiveSample]:
        """Return the samples due at the stepper's current step (none at t = 0)."""
        k = stepper.index
        if k == 0:
            return []
        stamp = int(round(stepper.t_s * 1e9))
        p, e, rng = self.profile, self.errors, self.rng
        out = []
        if k % self.every['imu'] == 0:
            phi = stepper.state('phi')
            f_x, f_z = imu_specific_force(stepper.signal('accel_x_m_s2'),
                                          stepper.signal('accel_up_m_s2'), phi)
            noise = rng.standard_normal(6)
            gyro = stepper.state('phi_rate') + e.gyro_bias_rad_s + p.gyro_noise_rad_s * noise[4]
            pitch = (phi + e.orientation_bias_rad + p.orientation_noise_rad * rng.standard_normal()
                     if self.orientation else math.nan)
            out.append(LiveSample('imu', stamp, (
                f_x + e.accel_bias_m_s2 + p.accel_noise_m_s2 * noise[0],
                f_z + p.accel_noise_m_s2 * noise[2], gyro, pitch)))
        if k % self.every['wheel_torque'] == 0:
            spin = np.array([stepper.state('w_f')] * 2 + [stepper.state('w_r')] * 2)
            self._speeds = spin + p.wheel_noise_rad_s * rng.standard_normal(4)
            out.append(LiveSample('wheel_torque', stamp, tuple(self._speeds.tolist())))
        if k % self.every['brake_torque'] == 0:
            hub, body, rear, _ = stepper.torques
            front = 0.5 * (hub + body) * e.brake_gain[0]
            rear_each = 0.5 * rear * e.brake_gain[1]
            true = np.array([front, front, rear_each, rear_each])
            brake = np.maximum(0.0, true + (p.brake_noise_rel * np.abs(true) + p.brake_noise_nm)
                               * rng.standard_normal(4))
            if self.params.brake_location == 'rear':
                brake[:2] = 0.0
            out.append(LiveSample('brake_torque', stamp, tuple(brake.tolist())))
        if k % self.every['ground_speed'] == 0:
            radar = (stepper.state('v') * e.radar_scale
                     + p.radar_noise_m_s * rng.standard_normal())
            out.append(LiveSample('ground_speed', stamp, (radar,)))
            if self._speeds is not None and abs(radar) >= SLIP_MIN_SPEED_M_S:
                slip = (self._speeds * self.radius - radar) / abs(radar)
            else:
                slip = np.full(4, math.nan)
            out.append(LiveSample('wheel_slip', stamp, tuple(slip.tolist())))
        return out
