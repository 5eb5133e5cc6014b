"""
Sensor models of every input topic, with the suite's error profiles, seeded.

The standard profile is the suite's reference (DESIGN-NOTES, "The standard sensor error
profile"): constant errors are drawn once per run from the seed and are unknown to the
estimator; white noise is drawn per sample at the topic's rate.

=======================  ======  ===============================  ==========================
signal                   rate    white noise (1 sigma)            constant per run (1 sigma)
=======================  ======  ===============================  ==========================
IMU accel x              500 Hz  0.02 m/s^2                       bias 0.05 m/s^2
IMU gyro y               500 Hz  0.002 rad/s                      bias 0.001 rad/s
brake torque (pressure)  200 Hz  1 % of reading + 5 N m           gain 3 % per axle
hub torque transducer    500 Hz  0.5 % of reading + 5 N m         gain 1 % per wheel
wheel speed (encoder)    200 Hz  0.01 rad/s, 100 pulses/rev       none
radar ground speed        50 Hz  0.02 m/s                         scale 0.5 %
rolling radius           -       -                                0.3 % per axle (true vs
                                                                  configured)
=======================  ======  ===============================  ==========================

Models. The IMU sits at the centre of gravity and measures specific force along the pitched
body x axis, f_x = x'' cos(phi) - (z'' + g) sin(phi) (phi nose down: gravity leaks in
negatively while braking), and the pitch rate. The encoders time their pulse edges (1 us
timer): each 200 Hz sample is the mean speed over the last pulse interval, which is how
"quantised to the encoder" shows at speed. ``wheel_slip`` is what a tractor controller
computes from the encoders and the radar with the configured radii,
(omega R - v)/|v| at the radar's rate: it carries no information beyond those two and shares
their errors. Brake torque from brake pressure is the torque at each brake, >= 0; a wheel
without a service brake (rear-only brakes) reads exactly 0. The production set carries no
hub torque (``wheel_torque`` has wheel speeds only); the instrumented set adds hub torque
transducers; ``ahrs`` is the production set with an IMU that reports its orientation (an
AHRS or an aided INS): the body pitch with a per-run bias (mounting and alignment, 0.1 deg
1 sigma) and 0.03 deg white noise.

The noise-free profile has no noise, no constant error and ideal encoders. The field-soil
profile (with the field-soil tyres and a slip stiffness varying along the path, chosen by
the run) has a poorer radar (0.05 m/s, scale 2 %) and larger radius errors (1 %).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any, Optional, Sequence

import numpy as np

from tractor_pitch_ros.core.params import GRAVITY_M_S2, TractorParams
from tractor_pitch_ros.core.fields import num, validate

SLIP_MIN_SPEED_M_S = 0.1
"""Below this radar speed ``wheel_slip`` carries NaN (the slip ratio is singular at rest)."""

SENSOR_SETS = ('production', 'instrumented', 'ahrs')
"""Production tractor sensors, those plus hub torque transducers, or those plus an IMU that
reports its orientation (an AHRS)."""


@dataclass(frozen=True)
class SensorProfile:
    """Rates, white noise and per-run constant errors of every sensor."""

    imu_rate_hz: float = num(500.0, 'Hz', 'IMU sample rate', 1.0, 5000.0)
    accel_noise_m_s2: float = num(0.02, 'm/s^2', 'IMU accel x white noise', 0.0, 10.0)
    accel_bias_m_s2: float = num(0.05, 'm/s^2', 'IMU accel x bias (1 sigma per run)', 0.0, 10.0)
    gyro_noise_rad_s: float = num(0.002, 'rad/s', 'IMU gyro y white noise', 0.0, 1.0)
    gyro_bias_rad_s: float = num(0.001, 'rad/s', 'IMU gyro y bias (1 sigma per run)', 0.0, 1.0)
    orientation_noise_rad: float = num(0.0005, 'rad', 'IMU orientation pitch white noise',
                                       0.0, 1.0)
    orientation_bias_rad: float = num(0.00175, 'rad', 'IMU orientation pitch bias (mounting '
                                      'and alignment, 1 sigma per run)', 0.0, 1.0)
    brake_rate_hz: float = num(200.0, 'Hz', 'brake torque sample rate', 1.0, 5000.0)
    brake_noise_rel: float = num(0.01, '1', 'brake torque white noise, share of reading',
                                 0.0, 1.0)
    brake_noise_nm: float = num(5.0, 'N m', 'brake torque white noise, constant part',
                                0.0, 1.0e4)
    brake_gain_error: float = num(0.03, '1', 'brake torque gain error per axle (1 sigma)',
                                  0.0, 0.5)
    hub_rate_hz: float = num(500.0, 'Hz', 'hub torque transducer sample rate', 1.0, 5000.0)
    hub_noise_rel: float = num(0.005, '1', 'hub torque white noise, share of reading',
                               0.0, 1.0)
    hub_noise_nm: float = num(5.0, 'N m', 'hub torque white noise, constant part', 0.0, 1.0e4)
    hub_gain_error: float = num(0.01, '1', 'hub torque gain error per wheel (1 sigma)',
                                0.0, 0.5)
    wheel_rate_hz: float = num(200.0, 'Hz', 'wheel speed sample rate', 1.0, 5000.0)
    wheel_noise_rad_s: float = num(0.01, 'rad/s', 'wheel speed white noise', 0.0, 10.0)
    encoder_pulses: float = num(100.0, '1', 'encoder pulses per wheel revolution (0: ideal)',
                                0.0, 1.0e5)
    encoder_window: float = num(0.0, '1', 'span over which a wheel speed sample counts the '
                                'pulses, as a share of the sample interval (0: the last '
                                'pulse interval; 1: every pulse since the previous sample, '
                                'as a bus ECU reports it)', 0.0, 1.0)
    radar_rate_hz: float = num(50.0, 'Hz', 'radar ground speed rate (and wheel_slip rate)',
                               1.0, 5000.0)
    radar_noise_m_s: float = num(0.02, 'm/s', 'radar white noise', 0.0, 10.0)
    radar_scale_error: float = num(0.005, '1', 'radar scale error (1 sigma per run)', 0.0, 0.5)
    radius_error: float = num(0.003, '1', 'true over configured effective rolling radius, '
                              'relative error per axle (1 sigma per run)', 0.0, 0.2)

    def __post_init__(self) -> None:
        """Validate every field (ParameterError naming it)."""
        validate(self, qualify=True)


STANDARD = SensorProfile()
NOISE_FREE = SensorProfile(
    accel_noise_m_s2=0.0, accel_bias_m_s2=0.0, gyro_noise_rad_s=0.0, gyro_bias_rad_s=0.0,
    orientation_noise_rad=0.0, orientation_bias_rad=0.0, brake_noise_rel=0.0,
    brake_noise_nm=0.0, brake_gain_error=0.0,
    hub_noise_rel=0.0, hub_noise_nm=0.0, hub_gain_error=0.0, wheel_noise_rad_s=0.0,
    encoder_pulses=0.0, radar_noise_m_s=0.0, radar_scale_error=0.0, radius_error=0.0)
FIELD_SOIL = replace(STANDARD, radar_noise_m_s=0.05, radar_scale_error=0.02, radius_error=0.01)
PROFILES = {'standard': STANDARD, 'noise-free': NOISE_FREE, 'field-soil': FIELD_SOIL}
"""Sensor profiles by their CLI name."""


@dataclass(frozen=True)
class RunErrors:
    """The constant errors of one run, drawn from the seed (kept for the record)."""

    accel_bias_m_s2: float
    gyro_bias_rad_s: float
    brake_gain: tuple[float, float]
    hub_gain: tuple[float, float, float, float]
    radar_scale: float
    radius_scale: tuple[float, float]
    encoder_phase: tuple[float, float, float, float]
    orientation_bias_rad: float = 0.0


def draw_errors(profile: SensorProfile, rng: np.random.Generator) -> RunErrors:
    """Draw the per-run constants (always the same number of draws, for reproducibility)."""
    z = rng.standard_normal(12)
    return RunErrors(
        accel_bias_m_s2=profile.accel_bias_m_s2 * z[0],
        gyro_bias_rad_s=profile.gyro_bias_rad_s * z[1],
        brake_gain=(1.0 + profile.brake_gain_error * z[2],
                    1.0 + profile.brake_gain_error * z[3]),
        hub_gain=tuple(1.0 + profile.hub_gain_error * z[4:8]),
        radar_scale=1.0 + profile.radar_scale_error * z[8],
        radius_scale=(1.0 + profile.radius_error * z[9], 1.0 + profile.radius_error * z[10]),
        encoder_phase=tuple(rng.uniform(0.0, 1.0, 4)),
        orientation_bias_rad=profile.orientation_bias_rad * z[11],
    )


@dataclass(frozen=True)
class JointStream:
    """
    A JointState topic: stamps and per-wheel columns (WHEEL_ORDER); None = not carried.

    ``*_present`` masks mark the messages that carry the field (a merged topic such as
    ``wheel_torque`` has speed-only, torque-only and combined messages).
    """

    stamp_ns: np.ndarray
    position: Optional[np.ndarray] = None
    velocity: Optional[np.ndarray] = None
    effort: Optional[np.ndarray] = None
    velocity_present: Optional[np.ndarray] = None
    effort_present: Optional[np.ndarray] = None


@dataclass(frozen=True)
class ImuStream:
    """The ``imu`` topic: specific force and angular rate (N, 3), pitch (N,) or None."""

    stamp_ns: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    pitch_rad: Optional[np.ndarray]
    accel_var: float
    gyro_var: float
    pitch_var: float


@dataclass(frozen=True)
class SpeedStream:
    """The ``ground_speed`` topic: radar speed along body x."""

    stamp_ns: np.ndarray
    speed_m_s: np.ndarray


@dataclass(frozen=True)
class SensorData:
    """Every simulated topic of one run."""

    wheel_torque: JointStream
    brake_torque: JointStream
    wheel_slip: JointStream
    ground_speed: SpeedStream
    imu: ImuStream

    def message_count(self) -> int:
        """Total number of messages over all topics."""
        streams = (self.wheel_torque, self.brake_torque, self.wheel_slip, self.ground_speed,
                   self.imu)
        return sum(s.stamp_ns.size for s in streams)


def sample_times(end_s: float, rate_hz: float, after_s: float = 0.0) -> np.ndarray:
    """Sample instants k / rate in (``after_s``, ``end_s``] (no stamp at zero), s."""
    first = int(np.floor(after_s * rate_hz + 1e-9)) + 1
    count = int(np.floor(end_s * rate_hz + 1e-9))
    return np.arange(first, count + 1) / rate_hz


def _to_ns(t_s: np.ndarray) -> np.ndarray:
    return np.round(t_s * 1e9).astype(np.int64)


def _noisy_torque(rng: np.random.Generator, true: np.ndarray, rel: float, abs_nm: float
                  ) -> np.ndarray:
    sigma = rel * np.abs(true) + abs_nm
    return true + sigma * rng.standard_normal(true.shape)


@dataclass
class _EncoderTrack:
    """
    The unwound angle history of one axle that the encoder model still needs, rad.

    ``mono`` is the angle made non-decreasing (its running maximum ``peak`` plus 1e-12 rad a
    truth row, so that it can be inverted) from the run's first row; ``start`` is its first
    value, the origin of the pulse count. Between slices only the rows within three pulse
    pitches of the latest angle are kept: the edges a later sample can still look up.
    """

    t: np.ndarray = field(default_factory=lambda: np.empty(0))
    mono: np.ndarray = field(default_factory=lambda: np.empty(0))
    start: float = 0.0
    peak: float = -np.inf
    rows: int = 0

    def extend(self, t: np.ndarray, angle: np.ndarray) -> None:
        """Append the truth rows of the next slice."""
        running = np.maximum.accumulate(np.maximum(angle, self.peak))
        mono = running + np.arange(self.rows, self.rows + angle.size) * 1e-12
        if self.rows == 0:
            self.start = float(mono[0])
        self.peak, self.rows = float(running[-1]), self.rows + angle.size
        self.t, self.mono = np.concatenate([self.t, t]), np.concatenate([self.mono, mono])

    def trim(self, pitch: float, window_s: float = 0.0) -> None:
        """Drop the rows no later edge lookup reaches (``pitch`` 0: ideal encoder)."""
        if pitch == 0.0:
            keep = self.mono.size - 1
        else:
            keep = max(0, int(np.searchsorted(self.mono, self.mono[-1] - 3.0 * pitch)) - 1)
            if window_s > 0.0:
                keep = min(keep, max(0, int(np.searchsorted(
                    self.t, self.t[-1] - window_s)) - 1))
        self.t, self.mono = self.t[keep:], self.mono[keep:]


def _encoder_speed(t: np.ndarray, track: _EncoderTrack, spin: np.ndarray,
                   t_samples: np.ndarray, pulses: float, phase: float,
                   window_s: float = 0.0) -> np.ndarray:
    """
    Mean speed over the pulses of each sample's window (edge timing).

    ``window_s`` 0: the last full pulse interval before the sample; else the pulses whose
    edges fall within the ``window_s`` before it, over the time between the first and the
    last of them (the last pulse interval where fewer than two). Edge instants come from the
    wheel angle, interpolated linearly between truth rows (at 4 ms and 30 rad/s the timing
    error is below 1 us, the timer's resolution).
    """
    true = np.interp(t_samples, t, spin)
    if pulses == 0.0:
        return true
    pitch = 2.0 * np.pi / pulses
    mono, t_mono, start = track.mono, track.t, track.start

    def count_at(times: np.ndarray) -> np.ndarray:
        return np.floor((np.interp(times, t_mono, mono) - start) / pitch - phase)

    def edge_of(count: np.ndarray) -> np.ndarray:
        return np.round(np.interp(start + (count + phase) * pitch, mono, t_mono) * 1e6) * 1e-6

    counts = count_at(t_samples)
    first = counts - 1.0
    if window_s > 0.0:
        first = np.minimum(first, count_at(t_samples - window_s) + 1.0)
    edge, before = edge_of(counts), edge_of(first)
    with np.errstate(divide='ignore', invalid='ignore'):
        speed = np.where((first >= 0.0) & (edge > before),
                         (counts - first) * pitch / (edge - before), true)
    # No edge for a long time means the wheel (nearly) stands still.
    return np.where(t_samples - edge > 0.25, 0.0, speed)


def imu_specific_force(accel_x: Any, accel_up: Any, phi: Any) -> tuple[Any, Any]:
    """
    Specific force (f_x, f_z) along the pitched body axes at the centre of gravity, m/s^2.

    ``accel_x``, ``accel_up``: the body's acceleration forward and up; ``phi``: pitch, rad,
    nose down (floats or arrays).
    """
    f_x = accel_x * np.cos(phi) - (accel_up + GRAVITY_M_S2) * np.sin(phi)
    f_z = accel_x * np.sin(phi) + (accel_up + GRAVITY_M_S2) * np.cos(phi)
    return f_x, f_z


class SensorSlicer:
    """
    Every topic from the truth, slice by slice in time: memory bounded by one slice.

    Feed :meth:`next` consecutive slices of the truth columns (``run.TRUTH_COLUMNS``) and
    the wheel angles; each call returns the samples stamped after the previous slice's last
    truth row up to this slice's last row. The slices carry over what the models need from
    the past (the last truth row for interpolation, the encoders' recent angles, the latest
    wheel speed for the slip). The noise is drawn slice by slice in a fixed order (IMU,
    encoders, hub torque, brake torque, radar), so the streams depend on the seed and on the
    slicing: one slice for the whole run gives the draws of :func:`simulate_sensors`.
    """

    def __init__(self, params: TractorParams, profile: SensorProfile, errors: RunErrors,
                 sensor_set: str, rng: np.random.Generator) -> None:
        """Hold the run's constants; no slice seen yet."""
        self.params, self.profile, self.errors, self.rng = params, profile, errors, rng
        self.instrumented = sensor_set == 'instrumented'
        self.orientation = sensor_set == 'ahrs'
        self._last: dict[str, np.ndarray] = {}
        self._tracks = [_EncoderTrack(), _EncoderTrack()]
        self._last_speed = (np.empty(0), np.empty((0, 4)))

    def next(self, truth: dict[str, np.ndarray], angles: np.ndarray) -> SensorData:
        """
        Return the topics of the next slice of the truth and the wheel angles.

        ``angles`` is (N, 2): front and rear wheel angle at the truth instants, rad.
        """
        profile, errors, rng = self.profile, self.errors, self.rng
        after = float(self._last['time_s'][0]) if self._last else 0.0
        # The previous slice's last row brackets the first samples of this one.
        ext = {key: np.concatenate([self._last[key], col]) if self._last else col
               for key, col in truth.items()}
        t = ext['time_s']
        end = float(t[-1])
        self._last = {key: col[-1:] for key, col in truth.items()}

        def at(ts: np.ndarray, key: str) -> np.ndarray:
            return np.interp(ts, t, ext[key])

        # IMU at the centre of gravity.
        t_imu = sample_times(end, profile.imu_rate_hz, after)
        phi = np.radians(at(t_imu, 'pitch_deg'))
        ax = at(t_imu, 'accel_x_m_s2')
        az = at(t_imu, 'accel_up_m_s2')
        f_x, f_z = imu_specific_force(ax, az, phi)
        n = t_imu.size
        accel = np.stack([f_x + errors.accel_bias_m_s2, np.zeros(n), f_z], axis=1)
        accel += profile.accel_noise_m_s2 * rng.standard_normal((n, 3))
        gyro = np.zeros((n, 3))
        gyro[:, 1] = np.radians(at(t_imu, 'pitch_rate_deg_s')) + errors.gyro_bias_rad_s
        gyro += profile.gyro_noise_rad_s * rng.standard_normal((n, 3))
        pitch = (phi + errors.orientation_bias_rad
                 + profile.orientation_noise_rad * rng.standard_normal(n))
        imu = ImuStream(_to_ns(t_imu), accel, gyro, pitch if self.orientation else None,
                        profile.accel_noise_m_s2 ** 2, profile.gyro_noise_rad_s ** 2,
                        profile.orientation_noise_rad ** 2)

        # Wheel encoders (200 Hz) and, instrumented, hub torque (500 Hz) on one topic.
        t_wheel = sample_times(end, profile.wheel_rate_hz, after)
        speeds = np.empty((t_wheel.size, 4))
        spins = (ext['wheel_speed_front_rad_s'], ext['wheel_speed_rear_rad_s'])
        pitch_rad = 2.0 * np.pi / profile.encoder_pulses if profile.encoder_pulses else 0.0
        for axle, track in enumerate(self._tracks):
            track.extend(truth['time_s'], angles[:, axle])
        window_s = profile.encoder_window / profile.wheel_rate_hz
        for i in range(4):
            axle = 0 if i < 2 else 1
            speeds[:, i] = _encoder_speed(t, self._tracks[axle], spins[axle], t_wheel,
                                          profile.encoder_pulses, errors.encoder_phase[i],
                                          window_s)
        for track in self._tracks:
            track.trim(pitch_rad, window_s)
        speeds += profile.wheel_noise_rad_s * rng.standard_normal(speeds.shape)
        if self.instrumented:
            t_hub = sample_times(end, profile.hub_rate_hz, after)
            hub_true = np.stack([-0.5 * at(t_hub, 'front_wheel_torque_nm')] * 2
                                + [-0.5 * at(t_hub, 'rear_wheel_torque_nm')] * 2, axis=1)
            hub = _noisy_torque(rng, hub_true * np.asarray(errors.hub_gain),
                                profile.hub_noise_rel, profile.hub_noise_nm)
            wheel_ns = np.union1d(_to_ns(t_wheel), _to_ns(t_hub))
            vel_present = np.isin(wheel_ns, _to_ns(t_wheel))
            eff_present = np.isin(wheel_ns, _to_ns(t_hub))
            velocity = np.full((wheel_ns.size, 4), np.nan)
            velocity[vel_present] = speeds
            effort = np.full((wheel_ns.size, 4), np.nan)
            effort[eff_present] = hub
            wheel = JointStream(wheel_ns, velocity=velocity, effort=effort,
                                velocity_present=vel_present, effort_present=eff_present)
        else:
            wheel = JointStream(_to_ns(t_wheel), velocity=speeds)

        # Brake torque from brake pressure, at each brake.
        t_brake = sample_times(end, profile.brake_rate_hz, after)
        front = 0.5 * at(t_brake, 'front_brake_nm') * errors.brake_gain[0]
        rear = 0.5 * at(t_brake, 'rear_brake_nm') * errors.brake_gain[1]
        brake_true = np.stack([front, front, rear, rear], axis=1)
        brake = np.maximum(0.0, _noisy_torque(rng, brake_true, profile.brake_noise_rel,
                                              profile.brake_noise_nm))
        if self.params.brake_location == 'rear':
            brake[:, :2] = 0.0
        brake_stream = JointStream(_to_ns(t_brake), effort=brake)

        # Radar, and the slip a controller derives from it and the latest encoder sample.
        t_radar = sample_times(end, profile.radar_rate_hz, after)
        v = at(t_radar, 'speed_m_s')
        radar = v * errors.radar_scale + profile.radar_noise_m_s * rng.standard_normal(v.size)
        t_known = np.concatenate([self._last_speed[0], t_wheel])
        known = np.concatenate([self._last_speed[1], speeds])
        latest = np.clip(np.searchsorted(t_known, t_radar + 1e-9) - 1, 0, t_known.size - 1)
        radius = np.array([self.params.front_wheel_radius_m] * 2
                          + [self.params.rear_wheel_radius_m] * 2)
        with np.errstate(divide='ignore', invalid='ignore'):
            slip = (known[latest] * radius - radar[:, None]) / np.abs(radar)[:, None]
        # A controller reports no slip near rest, where the ratio is singular (NaN: not
        # measured).
        slip[~np.isfinite(slip) | (np.abs(radar) < SLIP_MIN_SPEED_M_S)[:, None]] = np.nan
        if t_wheel.size:
            self._last_speed = (t_wheel[-1:], speeds[-1:])
        slip_stream = JointStream(_to_ns(t_radar), position=slip)
        return SensorData(wheel, brake_stream, slip_stream,
                          SpeedStream(_to_ns(t_radar), radar), imu)


def simulate_sensors(params: TractorParams, truth: dict[str, np.ndarray], angles: np.ndarray,
                     profile: SensorProfile, errors: RunErrors, sensor_set: str,
                     rng: np.random.Generator) -> SensorData:
    """
    Every topic of a whole run from its truth columns (``run.TRUTH_COLUMNS``) at once.

    ``angles`` is (N, 2): front and rear wheel angle at the truth instants, rad.
    """
    return SensorSlicer(params, profile, errors, sensor_set, rng).next(truth, angles)


def concatenate_sensors(parts: Sequence[SensorData]) -> SensorData:
    """Join consecutive slices of :class:`SensorSlicer` into the topics of the whole run."""
    def join(streams: Sequence[Any]) -> Any:
        first = streams[0]
        values = {}
        for item in fields(first):
            value = getattr(first, item.name)
            values[item.name] = (np.concatenate([getattr(s, item.name) for s in streams])
                                 if isinstance(value, np.ndarray) else value)
        return type(first)(**values)
    return SensorData(*(join([getattr(p, f.name) for p in parts]) for f in fields(SensorData)))
