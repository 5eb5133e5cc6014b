"""
The actuator force of an active front suspension as an input of the pitch model (Eq. 25).

The input's terms (the suspension pitch's response to F_a, the predicted pitch) against
central differences of the pitch ODE and of the outputs; the levelling force's two parts; and
a synthetic run in which a known actuator force acts on the body: the estimator that reads it
keeps the force split of the passive run while its pitch follows the actuator, the one that
does not read it takes the actuator's work for a change of the split.
"""

import math

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from tractor_pitch_ros.bag import contract
from tractor_pitch_ros.bag.writer import write_bag
from tractor_pitch_ros.cli.analyze import bag_samples
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.antidive import AxleForces
from tractor_pitch_ros.core.errors import InputError
from tractor_pitch_ros.core.estimator import PASSIVE_PITCH_MODEL, EstimatorSettings, \
    PitchEstimator
from tractor_pitch_ros.core.measurements import ImuSample
from tractor_pitch_ros.core.models.suspension_force import SuspensionForceSample
from tractor_pitch_ros.core.outputs import tyre_levelling_force_n
from tractor_pitch_ros.core.params import GRAVITY_M_S2
from tractor_pitch_ros.core.pitch import cancelling_front_force_n, pitch_moment_nm, \
    steady_pitch_rad, tyre_pitch_rad
from tractor_pitch_ros.core.state import MRAD, X
from tractor_pitch_ros.core.vehicle import VehicleModel
from tractor_pitch_ros.sim.run import run_scenario

PARAMS = load_params()
MODEL = VehicleModel.from_params(PARAMS)
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def ode_pitch(force_n: float, dt_s: float, steps: int = 4000) -> tuple[float, float]:
    """Integrate J phi'' + c phi' + k phi = -l F from rest (RK4): (phi, phi') after dt_s."""
    return ode_pitch_piecewise([(force_n, dt_s)], sub_s=dt_s / steps)


@pytest.mark.parametrize('dt_s', [0.002, 0.01, 0.1, 1.0])
def test_the_pitch_response_to_the_actuator_force_matches_the_ode_by_central_differences(dt_s):
    step_n = 500.0
    hi, lo = ode_pitch(step_n, dt_s), ode_pitch(-step_n, dt_s)
    numeric = [(a - b) / (2.0 * step_n) / MRAD for a, b in zip(hi, lo)]   # mrad(/s) per N
    response = MODEL.suspension_force_response(dt_s)
    np.testing.assert_allclose(response[:2], numeric, rtol=1e-6)
    np.testing.assert_array_equal(response[2:], 0.0)      # rigid tyres: no deflection


def test_a_held_actuator_force_settles_at_minus_l_f_over_k_f_l_squared():
    phi, rate = MODEL.suspension_force_response(30.0)[:2]
    np.testing.assert_allclose(phi * MRAD, -MODEL.wheelbase_m / MODEL.pitch_stiffness_nm_rad,
                               rtol=1e-9)
    assert abs(rate) < 1e-12


def ode_pitch_piecewise(segments: list[tuple[float, float]], sub_s: float = 1e-5
                        ) -> tuple[float, float]:
    """(phi, phi') in rad from rest after the (force N, duration s) segments, RK4."""
    j, k, c, arm = (MODEL.inertia_kg_m2, MODEL.pitch_stiffness_nm_rad,
                    MODEL.pitch_damping_nms_rad, MODEL.wheelbase_m)
    y = np.zeros(2)
    for force_n, duration_s in segments:
        def f(state):
            return np.array([state[1], (-arm * force_n - c * state[1] - k * state[0]) / j])

        steps = round(duration_s / sub_s)
        h = duration_s / steps
        for _ in range(steps):
            k1 = f(y)
            k2 = f(y + 0.5 * h * k1)
            k3 = f(y + 0.5 * h * k2)
            k4 = f(y + h * k3)
            y = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return float(y[0]), float(y[1])


@pytest.mark.parametrize('offsets_ms, forces_n', [
    ((0.0,), (1500.0,)),                            # with the IMU sample, after it
    ((0.0, 0.5, 1.2), (1500.0, -400.0, 2500.0)),    # a faster force sensor between ticks
    ((0.7, 1.9), (800.0, 3000.0)),                  # the force before the first: held
])
def test_each_force_sample_drives_the_pitch_from_its_stamp_to_the_next(offsets_ms, forces_n):
    """
    Over a tick without a covariance update the mean moves by the sampled force's response.

    Two filters see the same IMU samples and a 0 N force with each; one also sees the force
    samples after the tick t1 = a covariance update (as the simulator publishes each after
    its IMU sample). At the next tick t1 + 2 ms the difference of their suspension pitch is
    the response of Eq. (25) to the force held from each sample's stamp to the next one's.
    (The filter used to apply a sample only from the covariance update after it: up to
    12 ms behind the force that acted.)
    """
    rigid = EstimatorSettings(tyre_dynamics=0)            # Eq. (25), as ode_pitch integrates
    informed, passive = PitchEstimator(PARAMS, rigid), PitchEstimator(PARAMS, rigid)
    ns = 1_000_000_000
    while True:
        ns += 2_000_000
        updates = informed.covariance_updates
        for est in (informed, passive):
            est.process(ImuSample(ns * 1e-9, -0.3 * GRAVITY_M_S2, 0.0, math.nan, ns))
            est.process(SuspensionForceSample(ns * 1e-9, 0.0, ns))
        if informed.covariance_updates > updates and ns > 1_100_000_000:
            break
    for offset, force in zip(offsets_ms, forces_n):
        stamp = ns + round(offset * 1e6)
        informed.process(SuspensionForceSample(stamp * 1e-9, force, stamp))
    np.testing.assert_array_equal(informed.x, passive.x)
    ns += 2_000_000
    updates = informed.covariance_updates
    for est in (informed, passive):
        est.process(ImuSample(ns * 1e-9, -0.3 * GRAVITY_M_S2, 0.0, math.nan, ns))
    assert informed.covariance_updates == updates          # the mean only moved
    edges = [0.0, *offsets_ms, 2.0]
    held = [0.0, *forces_n]                                # 0 N held up to the first sample
    segments = [(f, (b - a) * 1e-3) for f, a, b in zip(held, edges, edges[1:]) if b > a]
    expected = np.array(ode_pitch_piecewise(segments)) / MRAD
    moved = (informed.x - passive.x)[[X.phi, X.dphi]]
    np.testing.assert_allclose(moved, expected, rtol=1e-6)
    others = np.delete(informed.x - passive.x, [X.phi, X.dphi])
    np.testing.assert_array_equal(others, 0.0)
    assert informed.facts.suspension_force_n == forces_n[-1]


@pytest.fixture
def braking_estimator():
    """Run an estimator a few ticks into a -0.3 g deceleration (IMU only)."""
    est = PitchEstimator(PARAMS)
    for k in range(1, 21):
        est.process(ImuSample(1.0 + 0.002 * k, -0.3 * GRAVITY_M_S2, 0.0, math.nan))
    return est


def test_the_predicted_pitch_follows_the_actuator_force_and_the_feedforward_does_not(
        braking_estimator):
    est = braking_estimator
    step_n = 200.0

    def outputs_at(force_n):
        est.facts.suspension_force_n = force_n
        return est.outputs.estimate(est.health().last_stamp_s, 20, est.covariance_updates)

    hi, lo, at0 = outputs_at(1000.0 + step_n), outputs_at(1000.0 - step_n), outputs_at(0.0)
    per_n = (hi.pitch_pred_deg - lo.pitch_pred_deg) / (2.0 * step_n)
    np.testing.assert_allclose(
        per_n, math.degrees(-MODEL.wheelbase_m / MODEL.pitch_stiffness_nm_rad), rtol=1e-6)
    for name in ('feedforward_front_force_n', 'feedforward_tyre_force_n', 'pitch_moment_nm',
                 'bf_share', 'pitch_deg'):
        assert getattr(hi, name) == getattr(lo, name) == getattr(at0, name), name


@pytest.mark.parametrize('pole_height_m', [0.35, 0.585, 0.70])
@pytest.mark.parametrize('front, rear', [(8000.0, 4000.0), (3000.0, 6000.0)])
def test_the_levelling_force_holds_the_body_level_with_the_tyres(pole_height_m, front, rear):
    params = PARAMS.replace(pole_height_m=pole_height_m)
    forces = AxleForces(front, rear, 0.0)
    level = cancelling_front_force_n(params, forces) + tyre_levelling_force_n(params, front + rear)
    arm = params.wheelbase_m
    k_l2 = params.front_suspension_stiffness_n_m * arm ** 2
    # Eq. (25) with the actuator, steady: phi = (Q - l F_a) / (k_f l^2); Eq. (39) adds.
    body = (pitch_moment_nm(params, forces) - arm * level) / k_l2 \
        + tyre_pitch_rad(params, front + rear)
    assert abs(body) < 1e-12
    # Q / l alone leaves the tyres' pitch.
    np.testing.assert_allclose(
        steady_pitch_rad(params, forces) - pitch_moment_nm(params, forces) / k_l2, 0.0,
        atol=1e-15)
    assert tyre_levelling_force_n(params, front + rear) > 0.0


def _wrench(force_z: float):
    msg = TYPESTORE.types
    vec = msg['geometry_msgs/msg/Vector3']
    return msg['geometry_msgs/msg/WrenchStamped'](
        header=msg['std_msgs/msg/Header'](
            stamp=msg['builtin_interfaces/msg/Time'](sec=3, nanosec=250_000_000),
            frame_id='front_axle'),
        wrench=msg['geometry_msgs/msg/Wrench'](force=vec(x=1.0, y=2.0, z=force_z),
                                               torque=vec(x=0.0, y=0.0, z=0.0)))


def test_the_contract_decodes_force_z_and_refuses_an_infinite_one():
    sample = contract.decoder('front_suspension_force')(_wrench(-1234.5))
    assert sample == SuspensionForceSample(3.25, -1234.5, 3_250_000_000)
    with pytest.raises(InputError, match='front_suspension_force: wrench.force.z is infinite'):
        contract.decoder('front_suspension_force')(_wrench(math.inf))


# --- a known actuator force on a simulated run ----------------------------------------------

BRAKE_ON_S = 2.0


def actuator_force_n(t_s: np.ndarray) -> np.ndarray:
    """Ramp to 1 kN with the brake torque (2.0-2.3 s), plus 300 N at 1.5 Hz."""
    t = np.asarray(t_s, dtype=float) - BRAKE_ON_S
    ramp = np.clip(t / 0.3, 0.0, 1.0)
    return np.where(t > 0.0, 1000.0 * ramp * ramp * (3.0 - 2.0 * ramp)
                    + 300.0 * np.sin(2.0 * np.pi * 1.5 * t), 0.0)


def actuator_pitch(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body pitch and rate the force adds (rad, rad/s): Eq. (25) with -l F_a, RK4 at 0.1 ms."""
    j, k, c, arm = (MODEL.inertia_kg_m2, MODEL.pitch_stiffness_nm_rad,
                    MODEL.pitch_damping_nms_rad, MODEL.wheelbase_m)
    h = t_s[1] - t_s[0]
    y = np.zeros((t_s.size, 2))
    for i in range(1, t_s.size):
        f0, fm, f1 = actuator_force_n(np.array([t_s[i - 1], t_s[i - 1] + 0.5 * h, t_s[i]]))

        def f(state, force):
            return np.array([state[1], (-arm * force - c * state[1] - k * state[0]) / j])

        s = y[i - 1]
        k1 = f(s, f0)
        k2 = f(s + 0.5 * h * k1, fm)
        k3 = f(s + 0.5 * h * k2, fm)
        k4 = f(s + h * k3, f1)
        y[i] = s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return y[:, 0], y[:, 1]


@pytest.fixture(scope='module')
def actuated_runs(tmp_path_factory):
    """Run the passive run, and the same run with the actuator acting: read and ignored."""
    result = run_scenario(PARAMS, 'brake', -0.5, sensor_set='production', seed=3)
    bag = tmp_path_factory.mktemp('actuated') / 'bag'
    write_bag(bag, result.sensors)
    passive = list(bag_samples(bag))
    end_s = passive[-1].stamp_s
    grid = np.arange(0.0, end_s + 0.01, 1e-4)
    d_pitch, d_rate = actuator_pitch(grid)
    # The actuator's pitch adds to the body's (a linear system): the gyro sees its rate, the
    # accelerometer its gravity leak; wheels and brakes do not see it (tyre loads unchanged).
    acted = [ImuSample(s.stamp_s, s.accel_x_m_s2 - GRAVITY_M_S2 * math.sin(
                 np.interp(s.stamp_s, grid, d_pitch)),
                 s.gyro_y_rad_s + np.interp(s.stamp_s, grid, d_rate), s.pitch_rad)
             if isinstance(s, ImuSample) else s for s in passive]
    stamps = np.arange(0.005, end_s, 0.01)      # 100 Hz, between the IMU stamps
    forces = [SuspensionForceSample(float(t), float(f))
              for t, f in zip(stamps, actuator_force_n(stamps))]
    informed = sorted(acted + forces, key=lambda s: s.stamp_s)

    def run(samples):
        est = PitchEstimator(PARAMS)
        estimates = [e for e in map(est.process, samples) if e is not None]
        return est, estimates

    runs = {name: run(samples) for name, samples in
            (('passive', passive), ('informed', informed), ('ignored', acted))}
    truth = result.truth
    t_est = np.array([e.stamp_s for e in runs['passive'][1]])
    steady = (t_est > BRAKE_ON_S + 0.8) & (np.interp(t_est, truth['time_s'],
                                                     truth['speed_m_s']) > 3.0)
    passive_body = np.interp(t_est, truth['time_s'], truth['pitch_deg'])
    return runs | {'steady': steady, 't': t_est, 'passive_body_deg': passive_body,
                   'force_stamps': stamps,
                   'share': np.interp(t_est, truth['time_s'], truth['bf_share']),
                   'body_deg': passive_body + np.degrees(np.interp(t_est, grid, d_pitch))}


def _column(run, name):
    return np.array([getattr(e, name) for e in run[1]])


def test_the_split_estimate_is_unaffected_by_a_known_actuator_force(actuated_runs):
    steady = actuated_runs['steady']
    assert steady.sum() > 500
    e95 = {k: np.percentile(np.abs(_column(actuated_runs[k], 'bf_share')[steady]
                                   - actuated_runs['share'][steady]), 95)
           for k in ('passive', 'informed', 'ignored')}
    # The bound: with the actuator acting, at most 1.2 times the passive error.
    assert e95['informed'] <= 1.2 * e95['passive']
    # Read as a passive suspension, the actuator's work moves the split: the test can fail.
    assert e95['ignored'] > 1.6 * e95['passive']


def test_the_pitch_prediction_follows_the_actuator_force(actuated_runs):
    steady, t = actuated_runs['steady'], actuated_runs['t']
    informed = actuated_runs['informed']
    # The prediction less the passive one of its own forces, Q / (k_f l^2) plus the tyres'.
    total_n = _column(informed, 'braking_front_n') + _column(informed, 'braking_rear_n')
    passive_part = np.degrees(_column(informed, 'pitch_moment_nm') / MODEL.pitch_stiffness_nm_rad
                              + MODEL.tyre_pitch_rad_per_n * total_n)
    shift = (_column(informed, 'pitch_pred_deg') - passive_part)[steady]
    # The steady pitch of the held force, -l F_a / (k_f l^2): the force of the last of the
    # 100 Hz samples at or before the tick (not one held until a covariance update).
    per_n = math.degrees(-MODEL.wheelbase_m / MODEL.pitch_stiffness_nm_rad)
    samples = actuated_runs['force_stamps']
    for when, value in zip(t[steady], shift):
        last = samples[samples <= when][-1:]
        np.testing.assert_allclose(per_n * actuator_force_n(last), value, rtol=0, atol=1e-9)
    assert np.ptp(shift) > 0.15                    # the 600 N swing: 0.17 deg
    # The body pitch of the filter tracks the actuated body as well as the passive one.
    err = {k: np.percentile(np.abs(_column(actuated_runs[k], 'pitch_deg')[steady]
                                   - actuated_runs[body][steady]), 95)
           for k, body in (('informed', 'body_deg'), ('passive', 'passive_body_deg'))}
    assert err['informed'] < 1.5 * err['passive'] + 0.01


def test_health_says_which_pitch_model_the_filter_assumes(actuated_runs):
    assert actuated_runs['passive'][0].health().pitch_model == PASSIVE_PITCH_MODEL
    informed = actuated_runs['informed'][0]
    assert informed.health().inputs['front_suspension_force'].accepted > 400
    # The run ends with the input stale (its last sample is 5 ms before the last IMU
    # tick, well inside the limit): the force is still in use.
    assert informed.health().pitch_model.startswith('active suspension')
    informed.process(ImuSample(actuated_runs['t'][-1] + 0.2, -1.0, 0.0, math.nan))
    assert informed.health().pitch_model == (
        'passive suspension assumed (front_suspension_force stale)')
    assert informed.facts.suspension_force_n == 0.0
