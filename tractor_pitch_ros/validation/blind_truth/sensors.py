"""
Sensors of the blind truth.

The standard error profile (DESIGN-NOTES section 7), its rates and the blind truth's own
signal processing (encoder edge timing, slip from radar).

Every per-run constant error is drawn once from the seed; a named corner case sets one of
them to +-2 sigma.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tractor_pitch_ros.validation.blind_truth.vehicle import GRAVITY, BlindTruthError

RATES_HZ = {
    # imu, brake pressure, wheel speed, radar (and slip from it), hub torque
    'standard': dict(imu=500.0, brake=200.0, wheel=200.0, radar=50.0, hub=500.0),
    'bus': dict(imu=100.0, brake=50.0, wheel=50.0, radar=20.0, hub=100.0),
    'iso': dict(imu=100.0, brake=50.0, wheel=10.0, radar=10.0, hub=100.0),
}
ONE_SIGMA = dict(accel_bias=0.05, gyro_bias=0.001, brake_gain_front=0.03,
                 brake_gain_rear=0.03, hub_gain=0.01, radar_scale=0.005,
                 radius_front=0.003, radius_rear=0.003, orientation_bias=math.radians(0.1))
"""Per-run constant errors, 1 sigma (orientation bias only where orientation is given)."""
CORNERS = tuple(f'{k}_{s}' for k in ONE_SIGMA if k not in ('hub_gain', 'orientation_bias')
                for s in ('plus', 'minus'))
ENCODER_PULSES = 100
"""Pulses per wheel revolution."""
IMU_LEVER_M = 0.45
"""IMU height above the rear axle centre O, m (pitch acceleration adds phi'' * this)."""


@dataclass(frozen=True)
class Errors:
    """Constant sensor errors of one run (relative where a gain or scale)."""

    accel_bias: float
    gyro_bias: float
    brake_gain_front: float
    brake_gain_rear: float
    hub_gain: tuple[float, float, float, float]
    radar_scale: float
    radius_front: float
    radius_rear: float
    orientation_bias: float
    radar_noise: float
    field: bool


def draw_errors(rng: np.random.Generator, corner: str, field: bool) -> Errors:
    """Draw the constant errors; ``corner`` (e.g. radar_scale_plus) pins one at 2 sigma."""
    sig = dict(ONE_SIGMA)
    if field:
        sig['radar_scale'] = 0.015
    vals = {k: float(rng.normal(0.0, s)) for k, s in sig.items() if k != 'hub_gain'}
    hub = tuple(float(g) for g in rng.normal(0.0, sig['hub_gain'], 4))
    if corner:
        if corner not in CORNERS:
            raise BlindTruthError(f'--corner {corner}: unknown; one of {", ".join(CORNERS)}')
        name, sign = corner.rsplit('_', 1)
        vals[name] = (2.0 if sign == 'plus' else -2.0) * ONE_SIGMA[name]
    return Errors(hub_gain=hub, radar_noise=0.06 if field else 0.02, field=field, **vals)


def sample_times(rate: float, end: float, rng: np.random.Generator) -> np.ndarray:
    """Sample instants of a free-running sensor: nominal period, small clock drift, phase."""
    period = 1.0 / rate * (1.0 + rng.normal(0.0, 2e-5))
    phase = 0.0 if rate >= 500.0 else float(rng.uniform(0.0, period))
    return np.arange(phase, end, period)


def encoder_speed(t_grid: np.ndarray, angle: np.ndarray, t_s: np.ndarray, window: float,
                  rng: np.random.Generator) -> np.ndarray:
    """
    Return the wheel speed from a 100-pulse encoder, rad/s.

    Pulses counted over the last sample window, divided by the time between the first and
    last edge in it (edge times on a 1 us timer).
    With fewer than two edges in the window the last two edges are used.
    """
    step = 2.0 * math.pi / ENCODER_PULSES
    offset = float(rng.uniform(0.0, step))
    first = math.ceil((angle[0] - offset) / step)
    last = math.floor((angle[-1] - offset) / step)
    edge_angles = offset + step * np.arange(first, last + 1)
    edges = np.round(np.interp(edge_angles, angle, t_grid) * 1e6) / 1e6
    i_last = np.searchsorted(edges, t_s, side='right') - 1
    i_first = np.searchsorted(edges, t_s - window, side='left')
    i_first = np.minimum(i_first, i_last - 1)
    ok = i_first >= 0
    out = np.zeros_like(t_s)
    span = edges[i_last[ok]] - edges[i_first[ok]]
    out[ok] = (i_last[ok] - i_first[ok]) * step / span
    return out + rng.normal(0.0, 0.01, t_s.size)


def rel_noise(rng: np.random.Generator, x: np.ndarray, rel: float, absolute: float
              ) -> np.ndarray:
    """White noise of ``rel`` of the reading plus ``absolute`` (1 sigma, root-sum-square)."""
    return rng.normal(0.0, 1.0, x.shape) * np.sqrt((rel * x) ** 2 + absolute ** 2)


def specific_force_x(accel: np.ndarray, pitch: np.ndarray, pitch_acc: np.ndarray
                     ) -> np.ndarray:
    """
    Accelerometer x on the pitched body, m/s^2: a cos(phi) - g sin(phi) + phi'' z_imu.

    Nose-down pitch phi tilts body x towards the ground, so gravity adds -g sin(phi).
    """
    return accel * np.cos(pitch) - GRAVITY * np.sin(pitch) + pitch_acc * IMU_LEVER_M


def specific_force_z(accel: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Accelerometer z on the pitched body, m/s^2."""
    return accel * np.sin(pitch) + GRAVITY * np.cos(pitch)
