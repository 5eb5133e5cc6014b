"""
One blind-truth run: simulate, sample the sensors, write ``DIR/bag`` and ``DIR/truth.csv``.

Also ``DIR/config.yaml`` (the vehicle configuration the run used, for the estimator) and
``DIR/errors.json`` (the drawn constant sensor errors, which the estimator must not see).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import yaml
from rosbags.interfaces import (
    Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from tractor_pitch_ros.validation.blind_truth import dynamics, sensors
from tractor_pitch_ros.validation.blind_truth.vehicle import (
    GRAVITY, BlindTruthError, Scenario, Vehicle, apply_overrides, load_parameters,
    tyres_for, vehicle_from)

JOINTS = ('front_left_wheel_joint', 'front_right_wheel_joint', 'rear_left_wheel_joint',
          'rear_right_wheel_joint')
TOPICS = {
    '/imu': 'sensor_msgs/msg/Imu',
    '/wheel_torque': 'sensor_msgs/msg/JointState',
    '/brake_torque': 'sensor_msgs/msg/JointState',
    '/wheel_slip': 'sensor_msgs/msg/JointState',
    '/ground_speed': 'geometry_msgs/msg/TwistStamped',
}
TRUTH_RATE_HZ = 500.0
START_EPOCH_S = 1_700_000_000
TRUTH_COLUMNS = ('time_s', 'stamp_ns', 'phase', 'bf_share', 'bf_over_br', 'alpha',
                 'gamma_deg', 'h0_m', 'hsf_100_m', 'anti_dive_pct', 'pitch_deg', 'B_f_n',
                 'B_r_n', 'mf_prime_nm', 'accel_g', 'speed_m_s', 'pitch_susp_deg',
                 'pitch_tyre_deg', 'm_brk_front_nm', 'm_brk_rear_nm', 'kappa_f', 'kappa_r')


def soil_profile(rng: np.random.Generator):
    """Field soil: slip-stiffness scale along the distance x, 1 +- ~15 % (three waves)."""
    k = rng.uniform(2 * math.pi / 25.0, 2 * math.pi / 6.0, 3)
    ph = rng.uniform(0.0, 2 * math.pi, 3)
    amp = np.array([0.09, 0.06, 0.04])

    def scale(x: float) -> float:
        return 1.0 + float(np.sum(amp * np.sin(k * x + ph)))
    return scale


def generate(config: Path, out: Path, scenario: Scenario) -> dict[str, float]:
    """Write one run; return a few steady-phase truth figures."""
    if scenario.rates not in sensors.RATES_HZ:
        raise BlindTruthError(f'--rates {scenario.rates}: one of standard, bus, iso')
    if not -0.7 <= scenario.accel_g <= 0.35 or abs(scenario.accel_g) < 0.05:
        raise BlindTruthError(f'--accel-g {scenario.accel_g}: allowed -0.7..-0.05 (braking) '
                              'or 0.05..0.35 (traction)')
    bag_dir = out / 'bag'
    if bag_dir.exists():
        raise BlindTruthError(f'--out {out}: {bag_dir} exists already')
    doc = apply_overrides(load_parameters(config), scenario.overrides)
    veh = vehicle_from(doc)
    rng = np.random.default_rng(scenario.seed)
    errors = sensors.draw_errors(rng, scenario.corner, scenario.soil == 'field')
    front, rear = tyres_for(veh, scenario)
    soil = soil_profile(rng) if scenario.soil == 'field' else None
    rec, tl = dynamics.simulate(veh, front, rear, scenario,
                                (errors.radius_front, errors.radius_rear), soil)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'config.yaml', 'w', encoding='utf-8') as stream:
        yaml.safe_dump(doc, stream, sort_keys=False)
    t0_ns = (START_EPOCH_S + 86_400 * (scenario.seed % 365)) * 10 ** 9 + 123_456_789
    messages = sensor_messages(rec, veh, scenario, errors, rng, t0_ns)
    write_bag(bag_dir, messages, scenario.storage)
    rows = truth_rows(rec, veh, tl, t0_ns, scenario.accel_g > 0.0)
    with open(out / 'truth.csv', 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        writer.writerow(TRUTH_COLUMNS)
        writer.writerows(rows)
    meta = dict(dataclasses.asdict(errors), scenario=dataclasses.asdict(scenario),
                v0_m_s=tl.v0, steady_s=[tl.steady_on, tl.steady_off])
    (out / 'errors.json').write_text(json.dumps(meta, indent=1) + '\n', encoding='utf-8')
    return steady_summary(rows)


def sensor_messages(rec: dict[str, np.ndarray], veh: Vehicle, scenario: Scenario,
                    errors: sensors.Errors, rng: np.random.Generator, t0_ns: int
                    ) -> list[tuple[int, str, object]]:
    """Every message as (log time ns, topic, message), sampled from the 2 kHz truth."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    rates = sensors.RATES_HZ[scenario.rates]
    tg, end = rec['t'], rec['t'][-1]
    out: list[tuple[int, str, object]] = []

    def header(t: float, frame: str):
        ns = t0_ns + int(round(t * 1e9))
        return T['std_msgs/msg/Header'](
            stamp=T['builtin_interfaces/msg/Time'](sec=ns // 10 ** 9, nanosec=ns % 10 ** 9),
            frame_id=frame), ns

    def push(ns: int, topic: str, msg: object) -> None:
        out.append((ns + int(rng.uniform(0.3e6, 2.0e6)), topic, msg))

    def at(key: str, t: np.ndarray) -> np.ndarray:
        return np.interp(t, tg, rec[key])

    vec3, quat = T['geometry_msgs/msg/Vector3'], T['geometry_msgs/msg/Quaternion']
    empty = np.zeros(0, dtype=np.float64)
    # IMU: specific force on the pitched body, pitch rate, optional measured pitch
    t_imu = sensors.sample_times(rates['imu'], end, rng)
    phi = at('phi_s', t_imu) + at('phi_t', t_imu)
    fx = sensors.specific_force_x(at('a', t_imu), phi, at('phi_dd', t_imu))
    fx += errors.accel_bias + rng.normal(0.0, 0.02, t_imu.size)
    fz = sensors.specific_force_z(at('a', t_imu), phi) + rng.normal(0.0, 0.02, t_imu.size)
    fy = rng.normal(0.0, 0.02, t_imu.size)
    gy = at('phi_d', t_imu) + errors.gyro_bias + rng.normal(0.0, 0.002, t_imu.size)
    gx, gz = rng.normal(0.0, 0.002, (2, t_imu.size))
    phi_meas = phi + errors.orientation_bias + rng.normal(0.0, math.radians(0.03), t_imu.size)
    o_var = math.radians(0.1) ** 2 + math.radians(0.03) ** 2   # the AHRS's stated error
    acc_cov = np.diag([0.02 ** 2] * 3).ravel()
    gyr_cov = np.diag([0.002 ** 2] * 3).ravel()
    for k, t in enumerate(t_imu):
        hdr, ns = header(t, 'imu_link')
        if scenario.imu_orientation:
            q = quat(x=0.0, y=math.sin(phi_meas[k] / 2), z=0.0, w=math.cos(phi_meas[k] / 2))
            o_cov = np.diag([o_var] * 3).ravel()
        else:
            q = quat(x=0.0, y=0.0, z=0.0, w=1.0)
            o_cov = np.zeros(9)
            o_cov[0] = -1.0
        push(ns, '/imu', T['sensor_msgs/msg/Imu'](
            header=hdr, orientation=q, orientation_covariance=o_cov,
            angular_velocity=vec3(x=float(gx[k]), y=float(gy[k]), z=float(gz[k])),
            angular_velocity_covariance=gyr_cov,
            linear_acceleration=vec3(x=float(fx[k]), y=float(fy[k]), z=float(fz[k])),
            linear_acceleration_covariance=acc_cov))
    # brake torque from pressure, at the brake, per wheel (half the axle's)
    t_b = sensors.sample_times(rates['brake'], end, rng)
    bf, br = at('m_brk_f', t_b) / 2.0, at('m_brk_r', t_b) / 2.0
    per_wheel = []
    for x, g in ((bf, errors.brake_gain_front), (bf, errors.brake_gain_front),
                 (br, errors.brake_gain_rear), (br, errors.brake_gain_rear)):
        per_wheel.append(np.maximum(x * (1.0 + g) + sensors.rel_noise(rng, x, 0.01, 5.0),
                                    0.0))
    brake = np.array(per_wheel).T
    for k, t in enumerate(t_b):
        hdr, ns = header(t, 'base_link')
        push(ns, '/brake_torque', T['sensor_msgs/msg/JointState'](
            header=hdr, name=list(JOINTS), position=empty, velocity=empty,
            effort=brake[k].astype(np.float64)))
    # wheel speeds (encoder) and, instrumented, hub torque transducers; one message per
    # instant, carrying what was sampled then (an empty array: not carried)
    t_w = sensors.sample_times(rates['wheel'], end, rng)
    speeds = np.array([sensors.encoder_speed(tg, rec[key], t_w, 1.0 / rates['wheel'], rng)
                       for key in ('thf', 'thf', 'thr', 'thr')]).T
    events: dict[int, dict[str, np.ndarray]] = {}
    for k, t in enumerate(t_w):
        events.setdefault(int(round(t * 1e6)), {})['velocity'] = speeds[k]
    if scenario.sensors == 'instrumented':
        t_h = sensors.sample_times(rates['hub'], end, rng)
        wf_t = -at('M_f', t_h) / 2.0
        wr_t = -at('M_r', t_h) / 2.0
        hub = np.array([x * (1.0 + g) + sensors.rel_noise(rng, x, 0.005, 5.0)
                        for x, g in zip((wf_t, wf_t, wr_t, wr_t), errors.hub_gain)]).T
        for k, t in enumerate(t_h):
            events.setdefault(int(round(t * 1e6)), {})['effort'] = hub[k]
    elif scenario.sensors != 'production':
        raise BlindTruthError(f'--sensors {scenario.sensors}: production or instrumented')
    for t_us in sorted(events):
        hdr, ns = header(t_us * 1e-6, 'base_link')
        ev = events[t_us]
        push(ns, '/wheel_torque', T['sensor_msgs/msg/JointState'](
            header=hdr, name=list(JOINTS), position=empty,
            velocity=ev.get('velocity', empty).astype(np.float64),
            effort=ev.get('effort', empty).astype(np.float64)))
    # radar ground speed, and the slip a production ECU derives from it and the latest
    # wheel speeds with the configured radii
    t_r = sensors.sample_times(rates['radar'], end, rng)
    v_true = at('v', t_r)
    v_r = v_true * (1.0 + errors.radar_scale) + rng.normal(0.0, errors.radar_noise, t_r.size)
    radii = np.array([veh.R_f, veh.R_f, veh.R_r, veh.R_r])
    idx = np.searchsorted(t_w, t_r, side='right') - 1
    for k, t in enumerate(t_r):
        hdr, ns = header(t, 'radar_link')
        twist = T['geometry_msgs/msg/Twist'](linear=vec3(x=float(v_r[k]), y=0.0, z=0.0),
                                             angular=vec3(x=0.0, y=0.0, z=0.0))
        push(ns, '/ground_speed',
             T['geometry_msgs/msg/TwistStamped'](header=hdr, twist=twist))
        if idx[k] >= 0 and abs(v_r[k]) > 0.3:
            slip = (speeds[idx[k]] * radii - v_r[k]) / abs(v_r[k])
            hdr2, ns2 = header(t, 'base_link')
            push(ns2, '/wheel_slip', T['sensor_msgs/msg/JointState'](
                header=hdr2, name=list(JOINTS), position=slip.astype(np.float64),
                velocity=empty, effort=empty))
    out.sort(key=lambda item: item[0])
    return out


def write_bag(path: Path, messages: list[tuple[int, str, object]], storage: str) -> None:
    """Write the messages in arrival order with rosbags' Writer (format version 9)."""
    plugins = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
    if storage not in plugins:
        raise BlindTruthError(f'--storage {storage}: mcap or sqlite3')
    ts = get_typestore(Stores.ROS2_JAZZY)
    zero = QosTime(sec=0, nsec=0)
    # what ros2 bag record stores for a sensor-data publisher (best effort, keep last 5)
    qos = [Qos(QosHistory.KEEP_LAST, 5, QosReliability.BEST_EFFORT, QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)]
    with Writer(path, version=9, storage_plugin=plugins[storage]) as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=ts,
                                              offered_qos_profiles=qos)
                 for topic, msgtype in TOPICS.items()}
        for ns, topic, msg in messages:
            writer.write(conns[topic], ns, ts.serialize_cdr(msg, TOPICS[topic]))


def _fmt(x: float) -> str:
    if math.isnan(x):
        return ''
    if math.isinf(x):
        return 'inf' if x > 0 else '-inf'
    return f'{x:.6g}'


def truth_rows(rec: dict[str, np.ndarray], veh: Vehicle, tl: dynamics.Timeline,
               t0_ns: int, traction: bool) -> list[list[object]]:
    """
    Return the shared truth columns at 500 Hz from the paper's definitions.

    bf_share = B_f/(B_f+B_r); alpha = M_f'/M_brk (Eq. 21); gamma, h_0 (Eq. 27, h_0 =
    M_f'/B_f); the 100 % pole height from the homogeneous line B_f h_sf - (h/l)(B_f+B_r)
    l_sf - M_f' = 0; the anti-dive percentage of the actual pole, 100 (l/l_sf)(B_f h_sf -
    M_f') / ((B_f+B_r) h), which is 100 where the pitch moment Q vanishes.
    """
    step = int(round(1.0 / (TRUTH_RATE_HZ * dynamics.DT)))
    rows = []
    hl = veh.h / veh.l
    for i in range(0, rec['t'].size, step):
        t = float(rec['t'][i])
        B_f, B_r = float(rec['B_f'][i]), float(rec['B_r'][i])
        m_fp = 0.0 if veh.rigid_axle else float(rec['M_fp'][i])
        m_brk = float(rec['M_brk'][i])
        total = B_f + B_r
        defined = abs(total) > 0.02 * veh.m * GRAVITY
        share = B_f / total if defined else math.nan
        ratio = B_f / B_r if defined and abs(B_r) > 1.0 else math.nan
        brakes_act = float(rec['m_brk_r'][i] + rec['m_brk_f'][i]) > 20.0 and not traction
        if not brakes_act:
            alpha = math.nan
        elif m_brk > 5.0:
            alpha = float(rec['M_fp'][i]) / m_brk
        else:
            alpha = math.inf        # no front hub brake torque: Eq. (21) limit
        if abs(B_f) > 1.0 and defined:
            gamma = math.degrees(math.atan(hl * total / B_f))
            h0 = m_fp / B_f
            hsf = (hl * total * veh.l_sf + m_fp) / B_f
        else:
            gamma = h0 = hsf = math.nan
        pct = (100.0 * (veh.l / veh.l_sf) * (B_f * veh.h_sf - m_fp) / (total * veh.h)
               if defined else math.nan)
        if t < tl.brake_on:
            phase = 'cruise'
        elif t < tl.steady_on:
            phase = 'buildup'
        elif t < tl.steady_off:
            phase = 'steady'
        else:
            phase = 'release'
        phi_s, phi_t = float(rec['phi_s'][i]), float(rec['phi_t'][i])
        rows.append([_fmt(t), t0_ns + int(round(t * 1e9)), phase, _fmt(share), _fmt(ratio),
                     _fmt(alpha), _fmt(gamma), _fmt(h0), _fmt(hsf), _fmt(pct),
                     _fmt(math.degrees(phi_s + phi_t)), _fmt(B_f), _fmt(B_r), _fmt(m_fp),
                     _fmt(float(rec['a'][i]) / GRAVITY), _fmt(float(rec['v'][i])),
                     _fmt(math.degrees(phi_s)), _fmt(math.degrees(phi_t)),
                     _fmt(float(rec['m_brk_f'][i])), _fmt(float(rec['m_brk_r'][i])),
                     _fmt(float(rec['kappa_f'][i])), _fmt(float(rec['kappa_r'][i]))])
    return rows


def steady_summary(rows: list[list[object]]) -> dict[str, float]:
    """Median of a few truth columns over the steady phase."""
    cols = {c: i for i, c in enumerate(TRUTH_COLUMNS)}
    steady = [r for r in rows if r[cols['phase']] == 'steady']
    out = {}
    for c in ('bf_share', 'alpha', 'hsf_100_m', 'pitch_deg', 'accel_g'):
        vals = [float(r[cols[c]]) for r in steady if r[cols[c]] not in ('',)]
        out[c] = float(np.median(vals)) if vals else math.nan
    return out
