"""
Integrate the truth model over a manoeuvre and derive the ground truth at every step.

Fixed-step classical Runge-Kutta (RK4) on the compact 13-entry state of
:mod:`tractor_pitch_ros.sim.tractor`; torques are sampled at the stage instants. The default
step of 4 ms keeps omega dt below 0.4 for the fastest mode (the wheel-tyre longitudinal mode
near 10-15 Hz) and gives 250 Hz truth rows; halving it changes no output by more than 1 %
(``test/test_sim_model.py``), and the sensors interpolate the states between rows. The run
starts from the steady rolling state at the initial speed (solved, so a 4x4 with lead starts
with its circulating torque already built up, Fig. 8), and stops after the manoeuvre's
duration or below its stop speed (with a stop speed of 0 it runs the whole duration, through
standstill). A non-finite or runaway state raises :class:`DivergenceError`.

The 100 % line quantities of the truth are computed from the true forces with the core's
own functions (:func:`~tractor_pitch_ros.core.antidive.anti_dive_line`,
:func:`~tractor_pitch_ros.core.pitch.steady_pitch_rad`,
:func:`~tractor_pitch_ros.core.pitch.tyre_pitch_rad`), in :func:`line_truth` only.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, fields
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
from scipy.optimize import fsolve

from tractor_pitch_ros.core.antidive import AxleForces, anti_dive_line
from tractor_pitch_ros.core.errors import ManoeuvreError, ParameterError
from tractor_pitch_ros.core.params import GRAVITY_M_S2, TractorParams
from tractor_pitch_ros.core.pitch import steady_pitch_rad, tyre_pitch_rad
from tractor_pitch_ros.sim.manoeuvres import (
    BUILD_UP_S, Manoeuvre, WorkingDay, paper_braking, traction, working_day)
from tractor_pitch_ros.sim.sensors import (
    PROFILES, SENSOR_SETS, RunErrors, SensorData, SensorProfile, SensorSlicer,
    concatenate_sensors, draw_errors)
from tractor_pitch_ros.sim.tractor import (
    AUX_NAMES, STANDSTILL_M_S, STATE_NAMES, SimParams, TractorModel)
from tractor_pitch_ros.sim.tyres import PRESETS as TYRE_PRESETS

DEFAULT_STEP_S = 0.004
"""Integration step, s: 250 Hz truth rows; the 500 Hz sensors interpolate between them."""

_IDX = {name: i for i, name in enumerate(STATE_NAMES)}
_AUX = {name: i for i, name in enumerate(AUX_NAMES)}


class DivergenceError(ManoeuvreError):
    """The integration left the physical range: a non-finite or runaway state."""


@dataclass(frozen=True)
class Trajectory:
    """States, auxiliary signals and applied torques at the instants ``t_s``."""

    t_s: np.ndarray
    states: np.ndarray
    aux: np.ndarray
    torques: np.ndarray
    """(front hub, front body, rear brake, drive) at the brakes, N m."""

    def state(self, name: str) -> np.ndarray:
        """One state history by its name in :data:`~tractor_pitch_ros.sim.tractor.STATE_NAMES`."""
        return self.states[:, _IDX[name]]

    def signal(self, name: str) -> np.ndarray:
        """One auxiliary signal by its name in :data:`~tractor_pitch_ros.sim.tractor.AUX_NAMES`."""
        return self.aux[:, _AUX[name]]


def _actuators(hub_body: tuple[float, float], torques: np.ndarray) -> np.ndarray:
    """(front, rear, drive) -> (hub, body, rear, drive); ``hub_body``: the front split."""
    front = torques[:, :1] * np.array([hub_body])
    return np.hstack([front, torques[:, 1:]])


def initial_state(model: TractorModel, speed_m_s: float, u0: tuple[float, ...]) -> list[float]:
    """
    Steady rolling at ``speed_m_s`` under the torques ``u0``: spin, forces, pitch, tyres.

    The derivatives of everything but position, speed and the wheel angles are driven to zero
    (with lead, the speed then decays only through the tyres' slip losses).
    """
    y = [0.0] * len(STATE_NAMES)
    y[_IDX['v']] = speed_m_s
    unknown = ['w_r', 'B_f', 'B_r', 'phi']
    if not model.four_wd:
        unknown.insert(0, 'w_f')
    if not model.rigid:
        unknown += ['d_r', 'd_f']
    if model.k_twist:
        unknown.append('th_f')      # the driveline's twist carrying the circulating torque
    rates = {'w_f': 'w_f', 'w_r': 'w_r', 'B_f': 'B_f', 'B_r': 'B_r', 'phi': 'phi_rate',
             'd_r': 'd_r_rate', 'd_f': 'd_f', 'th_f': 'w_f'}
    scale = np.array([1.0 if n in ('w_f', 'w_r', 'phi') else 1e3 if n[0] == 'B' else 1e-3
                      for n in unknown])

    def fill(z: np.ndarray) -> list[float]:
        full = list(y)
        for name, value in zip(unknown, z * scale):
            full[_IDX[name]] = float(value)
        if model.four_wd:
            full[_IDX['w_f']] = model.coupling * full[_IDX['w_r']]
        return full

    def residual(z: np.ndarray) -> list[float]:
        deriv, _ = model.derivatives(fill(z), *u0)
        return [deriv[_IDX[rates[n]]] / s for n, s in zip(unknown, scale)]

    guess = np.zeros(len(unknown))
    guess[unknown.index('w_r')] = speed_m_s / model.re_r
    if 'w_f' in unknown:
        guess[unknown.index('w_f')] = speed_m_s / model.re_f
    if model.k_twist:
        # From the rigid coupling's state, the spring twisted by its driveline torque.
        rigid = copy.copy(model)
        rigid.k_twist = 0.0
        start = initial_state(rigid, speed_m_s, u0)
        start[_IDX['th_f']] = (rigid.derivatives(start, *u0)[1][_AUX['mf_prime_nm']]
                               / (model.tau_f * model.k_twist))
        guess = np.array([start[_IDX[n]] for n in unknown]) / scale
    solution, _, status, message = fsolve(residual, guess, full_output=True, xtol=1e-12)
    if status != 1:
        raise ParameterError(f'no steady rolling state at {speed_m_s} m/s: {message}')
    return fill(solution)


# A state beyond these magnitudes is a diverged (runaway) run, whatever the manoeuvre:
# ten times the fastest tractor, wheel spin of 100 m/s, forces of ten times the weight of a
# 50 t vehicle, 30 degrees of pitch, 0.5 m of tyre compression.
_RUNAWAY = {'v': 100.0, 'w_f': 250.0, 'w_r': 250.0, 'B_f': 5.0e6, 'B_r': 5.0e6, 'phi': 0.5,
            'phi_rate': 20.0, 'd_r': 0.5, 'd_r_rate': 50.0, 'd_f': 0.5}
_CHECKED = [(i, name, _RUNAWAY[name]) for i, name in enumerate(STATE_NAMES) if name in _RUNAWAY]
_BLOCK_STEPS = 2500


def _check_state(t_s: float, y: list[float]) -> None:
    """Refuse a non-finite or runaway state, naming the time and the state entry."""
    for i, name, limit in _CHECKED:
        if not -limit < y[i] < limit:   # also False for NaN
            raise DivergenceError(f'the simulation diverged at t = {t_s:.3f} s: state {name} '
                                  f'= {y[i]:.6g} (limit {limit:g}); no output written')


def integrate(model: TractorModel, manoeuvre: Manoeuvre,
              step_s: float = DEFAULT_STEP_S) -> Iterator[Trajectory]:
    """
    Integrate ``manoeuvre`` on ``model`` with RK4, in blocks of 10 s of consecutive rows.

    One row per step (and the initial one); the blocks joined are :func:`simulate`'s
    trajectory. Raises :class:`DivergenceError` at the first non-finite or runaway state.
    """
    if not 0.0 < step_s <= 0.01:
        raise ParameterError(f'integration step {step_s} s is out of range (0, 0.01] s')
    manoeuvre.check_for(model.params)
    steps = int(math.floor(manoeuvre.duration_s / step_s + 1e-9))
    hub_body = model.split_front_brake(1.0)
    y = initial_state(model, manoeuvre.initial_speed_m_s,
                      tuple(_actuators(hub_body, manoeuvre.torques(np.zeros(1)))[0].tolist()))
    _check_state(0.0, y)
    f, step = model.derivatives, model.rk4_step
    stop = manoeuvre.stop_speed_m_s
    h = step_s
    done = False
    for first in range(0, steps + 1, _BLOCK_STEPS):
        last = min(first + _BLOCK_STEPS, steps + 1)
        u_half = _actuators(hub_body, manoeuvre.torques(
            np.arange(2 * first, 2 * last + 1) * (0.5 * step_s)))
        u_list = u_half.tolist()
        states: list[list[float]] = []
        aux: list[tuple[float, ...]] = []
        for k in range(last - first):
            k1, a1 = f(y, *u_list[2 * k])
            states.append(y)
            aux.append(a1)
            if first + k == steps or (stop > 0.0 and y[1] <= stop):
                done = True
                break
            try:
                y = step(y, k1, u_list[2 * k], u_list[2 * k + 1], u_list[2 * k + 2], h)
            except (ArithmeticError, ValueError) as err:   # math domain errors, overflow
                raise DivergenceError(f'the simulation diverged at t = {(first + k) * h:.3f} s '
                                      f'({err}); no output written') from err
            _check_state((first + k + 1) * h, y)
        n = len(states)
        yield Trajectory(t_s=(first + np.arange(n)) * step_s, states=np.array(states),
                         aux=np.array(aux), torques=u_half[:2 * n:2])
        if done:
            break


def join_trajectories(parts: Sequence[Trajectory]) -> Trajectory:
    """Consecutive blocks of one trajectory joined."""
    if len(parts) == 1:
        return parts[0]
    return Trajectory(*(np.concatenate([getattr(p, f.name) for p in parts])
                        for f in fields(Trajectory)))


def simulate(model: TractorModel, manoeuvre: Manoeuvre,
             step_s: float = DEFAULT_STEP_S) -> Trajectory:
    """
    Integrate ``manoeuvre`` on ``model`` with RK4; one row per step (and the initial one).

    Raises :class:`DivergenceError` at the first non-finite or runaway state.
    """
    return join_trajectories(list(integrate(model, manoeuvre, step_s)))


def _cell(value: float | None) -> float:
    """Core result -> CSV number: None (0/0, undefined) becomes NaN (an empty cell)."""
    return math.nan if value is None else float(value)


def _alpha(m_f_prime: float, m_brk: float) -> float:
    """Eq. (21) with signed inf for M_brk = 0 and NaN for 0/0."""
    if m_brk != 0.0:
        return m_f_prime / m_brk
    return math.nan if m_f_prime == 0.0 else math.copysign(math.inf, m_f_prime)


def line_truth(params: TractorParams, b_f: np.ndarray, b_r: np.ndarray,
               mf_prime: np.ndarray, m_brk: np.ndarray,
               braking: np.ndarray) -> dict[str, np.ndarray]:
    """
    Compute the 100 % line and predicted pitch of the true forces with the core.

    alpha is its definition, Eq. (21), M_f'/M_brk of the true torques (inf where braking
    without front hub brakes); the core's alpha from the forces assumes massless wheels
    (M_f = R_f B_f), which the truth does not. ``braking`` marks the rows where any brake
    torque is applied; alpha is undefined (NaN) elsewhere, as in Fig. 10 before 2 s.
    """
    keys = ('bf_share', 'bf_over_br', 'alpha', 'gamma_deg', 'h0_m', 'hsf_100_m',
            'anti_dive_pct', 'pitch_pred_deg', 'pitch_ss_deg', 'pitch_tyre_deg')
    out = {key: np.empty(b_f.size) for key in keys}
    rows = zip(b_f.tolist(), b_r.tolist(), mf_prime.tolist(), m_brk.tolist(), braking.tolist())
    for i, (bf, br, mfp, mbrk, brk) in enumerate(rows):
        forces = AxleForces(bf, br, mfp)
        line = anti_dive_line(params, forces)
        ss = math.degrees(steady_pitch_rad(params, forces))
        tyre = math.degrees(tyre_pitch_rad(params, forces.total_n))
        out['bf_share'][i] = _cell(line.front_share)
        out['bf_over_br'][i] = _cell(line.bf_over_br)
        out['alpha'][i] = _alpha(mfp, mbrk) if brk else math.nan
        out['gamma_deg'][i] = _cell(line.gamma_deg)
        out['h0_m'][i] = _cell(line.h0_m)
        out['hsf_100_m'][i] = _cell(line.hsf_100_m)
        out['anti_dive_pct'][i] = _cell(line.anti_dive_pct)
        out['pitch_ss_deg'][i] = ss
        out['pitch_tyre_deg'][i] = tyre
        out['pitch_pred_deg'][i] = ss + tyre
    return out


TRUTH_COLUMNS = (
    'time_s', 'bf_share', 'bf_over_br', 'alpha', 'gamma_deg', 'h0_m', 'hsf_100_m',
    'anti_dive_pct', 'pitch_pred_deg', 'pitch_deg', 'pitch_ss_deg', 'pitch_tyre_deg',
    'pitch_rate_deg_s', 'B_f_n', 'B_r_n', 'mf_prime_nm', 'mbrk_nm', 'front_brake_nm',
    'rear_brake_nm', 'drive_nm', 'front_wheel_torque_nm', 'rear_wheel_torque_nm',
    'slip_front', 'slip_rear', 'load_front_n', 'load_rear_n', 'speed_m_s', 'accel_x_m_s2',
    'accel_up_m_s2', 'decel_g', 'distance_m', 'wheel_speed_front_rad_s', 'wheel_speed_rear_rad_s')
"""Columns of ``truth.csv``: the shared ones first (DESIGN-NOTES, CSV files), then the rest.
Forces and torques are axle totals in the paper's braking-positive sense; brake torques at the
brakes; slips ISO 8855 (negative braking); ``decel_g`` = -accel/g."""


LINE_COLUMNS = ('bf_share', 'bf_over_br', 'alpha', 'gamma_deg', 'h0_m', 'hsf_100_m',
                'anti_dive_pct')
"""Truth columns of the 100 % line, empty at rest (the pitch columns stay: a 4x4 at rest
with its brakes on keeps the driveline's wind-up forces and the pitch they give)."""


def truth_table(params: TractorParams, traj: Trajectory) -> dict[str, np.ndarray]:
    """Every column of :data:`TRUTH_COLUMNS` for the trajectory ``traj`` (line empty at rest)."""
    b_f, b_r = traj.signal('B_f_n'), traj.signal('B_r_n')
    mf_prime = traj.signal('mf_prime_nm')
    front_brake = traj.torques[:, 0] + traj.torques[:, 1]
    braking = (front_brake + traj.torques[:, 2]) > 0.0
    table = {'time_s': traj.t_s}
    table.update(line_truth(params, b_f, b_r, mf_prime, traj.signal('mbrk_nm'), braking))
    at_rest = np.abs(traj.state('v')) < STANDSTILL_M_S
    for key in LINE_COLUMNS:
        table[key][at_rest] = math.nan
    accel = traj.signal('accel_x_m_s2')
    table.update({
        'pitch_deg': np.degrees(traj.state('phi')),
        'pitch_rate_deg_s': np.degrees(traj.state('phi_rate')),
        'B_f_n': b_f, 'B_r_n': b_r, 'mf_prime_nm': mf_prime,
        'mbrk_nm': traj.signal('mbrk_nm'), 'front_brake_nm': front_brake,
        'rear_brake_nm': traj.torques[:, 2], 'drive_nm': traj.torques[:, 3],
        'front_wheel_torque_nm': traj.signal('front_wheel_torque_nm'),
        'rear_wheel_torque_nm': traj.signal('rear_wheel_torque_nm'),
        'slip_front': traj.signal('slip_front'), 'slip_rear': traj.signal('slip_rear'),
        'load_front_n': traj.signal('load_front_n'), 'load_rear_n': traj.signal('load_rear_n'),
        'speed_m_s': traj.state('v'), 'accel_x_m_s2': accel,
        'accel_up_m_s2': traj.signal('accel_up_m_s2'), 'decel_g': -accel / GRAVITY_M_S2,
        'distance_m': traj.state('x'), 'wheel_speed_front_rad_s': traj.state('w_f'),
        'wheel_speed_rear_rad_s': traj.state('w_r'),
    })
    return {key: table[key] for key in TRUTH_COLUMNS}


SURFACES = {'standard': 'asphalt', 'noise-free': 'asphalt', 'field-soil': 'field-soil'}
"""Tyre/surface preset of each run profile."""

FIELD_SOIL_STIFFNESS_VARIATION = 0.15
"""Relative rms variation of the slip stiffness along the path in the field-soil profile."""


@dataclass(frozen=True)
class RunResult:
    """One simulated run: its trajectory, truth columns, sensor topics and drawn errors."""

    params: TractorParams
    manoeuvre: Manoeuvre
    trajectory: Trajectory
    truth: dict[str, np.ndarray]
    sensors: SensorData
    errors: RunErrors


@dataclass(frozen=True)
class RunSlice:
    """A time slice of a run: consecutive trajectory rows, their truth, the sensor samples."""

    trajectory: Trajectory
    truth: dict[str, np.ndarray]
    sensors: SensorData


SLICE_S = 60.0
"""Simulated time of one slice, s (six integration blocks): a run that ends within it (every
braking or traction run) is one slice; a long day is produced and written slice by slice."""


@dataclass(frozen=True)
class Scenario:
    """A run set up and not yet integrated: the chosen manoeuvre, the drawn errors, the rng."""

    params: TractorParams
    manoeuvre: Manoeuvre
    model: TractorModel
    errors: RunErrors
    sensor_profile: SensorProfile
    sensor_set: str
    rng: np.random.Generator
    step_s: float

    def slices(self, slice_s: float = SLICE_S) -> Iterator[RunSlice]:
        """
        Integrate and derive truth and sensors slice by slice, ``slice_s`` of time each.

        Memory is that of one slice whatever the run's length. The noise is drawn from a
        copy of the scenario's generator: every iteration gives the same run.
        """
        sensors = SensorSlicer(self.params, self.sensor_profile, self.errors,
                               self.sensor_set, copy.deepcopy(self.rng))
        per_slice = max(1, int(round(slice_s / (_BLOCK_STEPS * self.step_s))))
        blocks: list[Trajectory] = []
        for block in integrate(self.model, self.manoeuvre, self.step_s):
            blocks.append(block)
            if len(blocks) == per_slice:
                yield self._slice(blocks, sensors)
                blocks = []
        if blocks:
            yield self._slice(blocks, sensors)

    def _slice(self, blocks: list[Trajectory], sensors: SensorSlicer) -> RunSlice:
        traj = join_trajectories(blocks)
        truth = truth_table(self.params, traj)
        angles = np.stack([traj.state('th_f'), traj.state('th_r')], axis=1)
        return RunSlice(traj, truth, sensors.next(truth, angles))


def build_model(params: TractorParams, profile: str = 'standard',
                errors: RunErrors | None = None, rigid_tyres: bool = False,
                phases: tuple[float, float, float] = (0.0, 2.1, 4.2),
                slip_stiffness_ratio: float = 1.0,
                sim_options: Mapping[str, Any] | None = None) -> TractorModel:
    """
    Build the truth model of a run profile: its surface and the true rolling radii.

    ``slip_stiffness_ratio``: the front tyres' slip stiffness per unit load over the rear
    tyres' (:attr:`SimParams.front_rear_slip_stiffness_ratio`); ``sim_options``: other
    :class:`SimParams` fields by name (``slip_stiffness_load_sensitivity``,
    ``rolling_radius_deflection_share``).
    """
    if profile not in PROFILES:
        raise ParameterError(f'unknown profile {profile!r}: choose {", ".join(PROFILES)}')
    radius = (1.0, 1.0) if errors is None else errors.radius_scale
    sim = SimParams(front_rolling_radius_scale=radius[0], rear_rolling_radius_scale=radius[1],
                    slip_stiffness_variation=(FIELD_SOIL_STIFFNESS_VARIATION
                                              if profile == 'field-soil' else 0.0),
                    rigid_tyres=rigid_tyres, variation_phases_rad=phases,
                    front_rear_slip_stiffness_ratio=slip_stiffness_ratio,
                    **dict(sim_options or {}))
    return TractorModel(params, sim, TYRE_PRESETS[SURFACES[profile]])


def prepare_scenario(params: TractorParams,
                     manoeuvre: str | Manoeuvre | WorkingDay = 'brake',
                     accel_g: float | None = None, *, profile: str = 'standard',
                     sensor_set: str = 'production', seed: int = 0, rigid_tyres: bool = False,
                     step_s: float = DEFAULT_STEP_S,
                     slip_stiffness_ratio: float = 1.0,
                     sim_options: Mapping[str, Any] | None = None,
                     build_up_s: float = BUILD_UP_S) -> Scenario:
    """
    Set one run up: draw the errors and the surface, build the model, choose the manoeuvre.

    ``manoeuvre`` is ``'brake'`` (the paper's run, ``accel_g`` default -0.5), ``'traction'``
    (``accel_g`` default 0.2), ``'day'`` (the default :class:`WorkingDay`), a
    :class:`WorkingDay` or a :class:`Manoeuvre`. ``slip_stiffness_ratio``: the front tyres'
    slip stiffness per unit load over the rear tyres' (1: the surface preset on both axles);
    ``sim_options``: other :class:`SimParams` fields (:func:`build_model`); ``build_up_s``:
    the brake (drive) torque's build-up time of ``'brake'`` (``'traction'``), s.
    """
    if sensor_set not in SENSOR_SETS:
        raise ParameterError(f'unknown sensor set {sensor_set!r}: choose '
                             f'{", ".join(SENSOR_SETS)}')
    if not (math.isfinite(build_up_s) and build_up_s > 0.0):
        raise ManoeuvreError(f'build_up_s = {build_up_s}: the build-up needs a positive '
                             f'duration, e.g. 0.3 s')
    rng = np.random.default_rng(seed)
    sensor_profile = PROFILES.get(profile)
    if sensor_profile is None:
        raise ParameterError(f'unknown profile {profile!r}: choose {", ".join(PROFILES)}')
    errors = draw_errors(sensor_profile, rng)
    phases = tuple(float(p) for p in rng.uniform(0.0, 2.0 * math.pi, 3))
    model = build_model(params, profile, errors, rigid_tyres,
                        phases, slip_stiffness_ratio,  # type: ignore[arg-type]
                        sim_options)
    if manoeuvre == 'brake':
        chosen = paper_braking(params, model.effective_mass_kg,
                               -0.5 if accel_g is None else accel_g, build_up_s=build_up_s)
    elif manoeuvre == 'traction':
        chosen = traction(params, model.effective_mass_kg, 0.2 if accel_g is None else accel_g,
                          build_up_s=build_up_s)
    elif manoeuvre == 'day' or isinstance(manoeuvre, WorkingDay):
        day = manoeuvre if isinstance(manoeuvre, WorkingDay) else WorkingDay()
        chosen = working_day(params, model.effective_mass_kg, day)
    elif isinstance(manoeuvre, Manoeuvre):
        chosen = manoeuvre
    else:
        raise ManoeuvreError(f'unknown manoeuvre {manoeuvre!r}: brake, traction, day or a '
                             f'file')
    chosen.check_for(params)
    return Scenario(params, chosen, model, errors, sensor_profile, sensor_set, rng, step_s)


def run_scenario(params: TractorParams, manoeuvre: str | Manoeuvre | WorkingDay = 'brake',
                 accel_g: float | None = None, *, profile: str = 'standard',
                 sensor_set: str = 'production', seed: int = 0, rigid_tyres: bool = False,
                 step_s: float = DEFAULT_STEP_S, slip_stiffness_ratio: float = 1.0,
                 sim_options: Mapping[str, Any] | None = None,
                 build_up_s: float = BUILD_UP_S) -> RunResult:
    """
    Simulate one run end to end and hold it whole: :func:`prepare_scenario`, every slice.

    The same trajectory, truth and sensors as the slices of :meth:`Scenario.slices` joined
    (``tractor-pitch simulate`` writes those one by one).
    """
    scenario = prepare_scenario(params, manoeuvre, accel_g, profile=profile,
                                sensor_set=sensor_set, seed=seed, rigid_tyres=rigid_tyres,
                                step_s=step_s, slip_stiffness_ratio=slip_stiffness_ratio,
                                sim_options=sim_options, build_up_s=build_up_s)
    parts = list(scenario.slices())
    truth = {key: np.concatenate([p.truth[key] for p in parts]) for key in TRUTH_COLUMNS}
    return RunResult(params, scenario.manoeuvre, join_trajectories([p.trajectory for p in parts]),
                     truth, concatenate_sensors([p.sensors for p in parts]), scenario.errors)
