"""
The pitch estimator's state, named: one table from which indices, names, units and priors derive.

Internal units keep the covariance well conditioned: forces in kN, torques in kN m, pitch in
mrad, tyre deflections in mm. Each entry names the state, its unit and meaning, its prior
(mean and 1 sigma) and its process noise (the PSD of its random walk; ``None`` where the
process model gives the state its dynamics or the scheduler switches the noise). Indices:
``X.<name>`` (``X.Bf`` is 3); the order of the table is the order of the state vector.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Optional

import numpy as np

from tractor_pitch_ros.core.params import GRAVITY_M_S2

if TYPE_CHECKING:
    from tractor_pitch_ros.core.vehicle import VehicleModel
    from tractor_pitch_ros.core.settings import EstimatorSettings

KN = 1000.0
"""Newtons per internal force unit (and N m per internal torque unit)."""
MRAD = 1.0e-3
"""Radians per internal pitch unit."""
MM = 1.0e-3
"""Metres per internal deflection unit."""

_Of = Callable[['EstimatorSettings', 'VehicleModel'], float]


def _weight_kn(m: VehicleModel) -> float:
    return m.mass_kg * GRAVITY_M_S2 / KN


def _const(value: float) -> _Of:
    return lambda s, m: value


@dataclass(frozen=True)
class StateSpec:
    """One state: name, unit, meaning, prior mean and 1 sigma, process noise PSD."""

    name: str
    unit: str
    meaning: str
    prior_sd: _Of
    psd: Optional[_Of] = None
    prior_mean: _Of = _const(0.0)


def _brake_torque_sd(s: EstimatorSettings, m: VehicleModel) -> float:
    """Twice the weight at the rear tyre radius through the rear hub reduction."""
    return 2.0 * _weight_kn(m) * m.tau_r_rear_m


def _compliance_scale(s: EstimatorSettings, axle: str) -> float:
    """
    Factor of one axle's compliance prior (mean and sd) for the declared stiffness ratio.

    With r = C_f / C_r (``slip_stiffness_ratio``) the prior compliances are c_f = c / sqrt(r)
    and c_r = c sqrt(r): their ratio is 1/r and their geometric mean ``compliance_mean``.
    """
    root = math.sqrt(s.slip_stiffness_ratio)
    return 1.0 / root if axle == 'front' else root


_CONSTANT = lambda s, m: s.constant_psd  # noqa: E731 - drift of the per-run constant errors

STATE: tuple[StateSpec, ...] = (
    StateSpec('v', 'm/s', 'ground speed', _const(30.0)),
    StateSpec('F', 'kN', 'total braking force B_f + B_r (Eqs. 16, 24: m x\'\' = -B_f - B_r)',
              lambda s, m: s.force_prior_g * _weight_kn(m)),
    StateSpec('Fd', 'kN/s', 'dF/dt (white jerk, switched by the manoeuvre detection)',
              lambda s, m: 10.0 * _weight_kn(m)),
    StateSpec('Bf', 'kN', 'front braking force B_f', lambda s, m: s.force_prior_g * _weight_kn(m),
              lambda s, m: s.front_force_psd),
    StateSpec('phi', 'mrad', 'pitch of the pitch model (+ nose down): the body on the '
              'suspension and the tyres\' springs (rigid tyres: the suspension pitch of '
              'Eq. 25)', _const(20.0)),
    StateSpec('dphi', 'mrad/s', 'its rate', _const(20.0)),
    StateSpec('ba', 'm/s^2', 'accelerometer bias', lambda s, m: s.accel_bias_prior_m_s2,
              lambda s, m: s.accel_bias_psd),
    StateSpec('bg', 'mrad/s', 'gyro bias', lambda s, m: s.gyro_bias_prior_rad_s / MRAD,
              lambda s, m: s.gyro_bias_psd / MRAD ** 2),
    StateSpec('s', '1', 'radar scale error (measured = (1 + s) v)',
              lambda s, m: s.radar_scale_prior, _CONSTANT),
    StateSpec('Mbf', 'kN m', 'true front service brake torque at the brakes (both wheels)',
              _brake_torque_sd, lambda s, m: s.brake_torque_psd),
    StateSpec('Mbr', 'kN m', 'true rear service brake torque at the brakes (both wheels)',
              _brake_torque_sd, lambda s, m: s.brake_torque_psd),
    StateSpec('gf', '1', 'front brake torque gain error (measured = (1 + gf) Mbf)',
              lambda s, m: s.brake_gain_prior, _CONSTANT),
    StateSpec('gr', '1', 'rear brake torque gain error', lambda s, m: s.brake_gain_prior,
              _CONSTANT),
    StateSpec('gwf', '1', 'front hub torque transducer gain error',
              lambda s, m: s.hub_gain_prior, _CONSTANT),
    StateSpec('gwr', '1', 'rear hub torque transducer gain error',
              lambda s, m: s.hub_gain_prior, _CONSTANT),
    StateSpec('cf', '1', 'front slip compliance 1/C_f at the static load: kappa_f = '
              '-cf g_f B_f / F_zf (g_f the load factor, vehicle.slip_load_factor)',
              lambda s, m: s.compliance_prior * _compliance_scale(s, 'front'),
              lambda s, m: s.compliance_psd * _compliance_scale(s, 'front') ** 2,
              lambda s, m: s.compliance_mean * _compliance_scale(s, 'front')),
    StateSpec('cr', '1', 'rear slip compliance 1/C_r at the static load',
              lambda s, m: s.compliance_prior * _compliance_scale(s, 'rear'),
              lambda s, m: s.compliance_psd * _compliance_scale(s, 'rear') ** 2,
              lambda s, m: s.compliance_mean * _compliance_scale(s, 'rear')),
    StateSpec('ef', '1', 'front rolling radius error: omega R_cfg = v (1 + kappa + ef)',
              lambda s, m: s.radius_prior, _CONSTANT),
    StateSpec('er', '1', 'rear rolling radius error', lambda s, m: s.radius_prior, _CONSTANT),
    StateSpec('Md', 'kN m', 'driveline input torque at the rear axle input (engine), braking '
              'positive (noise switched: braking or not)',
              lambda s, m: s.drive_torque_prior_nm / KN),
    StateSpec('th', 'mrad', 'body pitch (suspension plus tyres): the gyro integrated '
              '(strapdown)', _const(20.0)),
    StateSpec('pe', 'mrad', 'error of the pitch model (Eqs. 25, 39) against the body pitch',
              lambda s, m: s.pitch_model_error_rad / MRAD),
    StateSpec('bo', 'mrad', 'bias of the IMU\'s orientation pitch (measured = th + bo)',
              lambda s, m: s.orientation_bias_prior_rad / MRAD, _CONSTANT),
    StateSpec('zr', 'mm', 'compression of the rear tyres from the static load (the rear '
              'axle O moves down; 0 with rigid tyres)', _const(5.0)),
    StateSpec('dzr', 'mm/s', 'its rate', _const(20.0)),
    StateSpec('zf', 'mm', 'compression of the front tyres from the static load (the front '
              'wheel centre, a massless node between tyre and suspension)', _const(5.0)),
)
"""The state table (see the module docstring)."""

N_STATES = len(STATE)
STATE_NAMES: tuple[str, ...] = tuple(spec.name for spec in STATE)
STATE_UNITS: tuple[str, ...] = tuple(spec.unit for spec in STATE)
X: Any = namedtuple('StateIndex', STATE_NAMES)(*range(N_STATES))
"""Index of each state by name: ``X.F``, ``X.th``."""


def prior_mean(settings: EstimatorSettings, model: VehicleModel) -> np.ndarray:
    """Prior mean of the state."""
    return np.array([spec.prior_mean(settings, model) for spec in STATE])


def prior_variance(settings: EstimatorSettings, model: VehicleModel) -> np.ndarray:
    """Prior variance of each state (the diagonal of the prior covariance)."""
    return np.array([spec.prior_sd(settings, model) for spec in STATE]) ** 2


def prior_covariance(settings: EstimatorSettings, model: VehicleModel) -> np.ndarray:
    """
    Prior covariance: the table's variances; front and rear compliances correlated.

    The front/rear compliance ratio is the declared one (``slip_stiffness_ratio``) within
    ``compliance_ratio_prior`` (1 sigma, relative): c_f/m_f - c_r/m_r has that sd, m the
    prior means (the prior sd of each compliance where that is smaller).
    """
    p = np.diag(prior_variance(settings, model))
    s = settings
    sd_f, sd_r = math.sqrt(p[X.cf, X.cf]), math.sqrt(p[X.cr, X.cr])
    mean = prior_mean(settings, model)
    diff_f = min(s.compliance_ratio_prior * mean[X.cf], sd_f)
    diff_r = min(s.compliance_ratio_prior * mean[X.cr], sd_r)
    p[X.cf, X.cr] = p[X.cr, X.cf] = sd_f * sd_r - 0.5 * diff_f * diff_r
    return p


def process_psd(settings: EstimatorSettings, model: VehicleModel) -> np.ndarray:
    """PSD of each state's white noise (0 where the table gives none)."""
    return np.array([0.0 if spec.psd is None else spec.psd(settings, model) for spec in STATE])
