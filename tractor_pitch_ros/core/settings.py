"""
Settings of the pitch estimator: tuning, gating, staleness and priors, each with its unit.

Frozen and validated (:func:`~tractor_pitch_ros.core.fields.validate`); the node declares
each field as a ROS parameter and ``analyze`` reads them from the ``--config`` YAML.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.fields import num, validate


UNKNOWN_TYRES_RATIO_SD = 0.4
"""Relative sd of the front/rear slip stiffness ratio of an unknown pair of tyres (the
default of ``slip_stiffness_ratio_sd``)."""


@dataclass(frozen=True)
class EstimatorSettings:
    """
    Filter tuning, gating, staleness and priors; every field has a unit, doc and range.

    The white-noise and prior values default to the standard sensor error profile
    (DESIGN-NOTES section 7); the process noises are the filter's model of how fast the
    physical quantities may change (see ``docs/estimator.md``).
    """

    # Tyre behaviour the filter assumes beyond TractorParams.
    rolling_radius_deflection_share: float = num(
        1.0 / 3.0, '1', 'share of a tyre\'s extra radial deflection by which its effective '
        'rolling radius shrinks (Pacejka 2002, Section 8.2)', 0.0, 1.0)
    tyre_dynamics: int = num(
        0, '1', '1: the tyres\' radial springs (k_tf, k_tr of TractorParams) in the pitch '
        'dynamics, body pitch and heave on the suspension in series with the front tyres and '
        'on the rear tyres; 0: rigid tyres (Eq. 25) with the tyre pitch of Eq. (39) added '
        'quasi-statically', 0, 1)
    tyre_damping_n_s_m: float = num(3000.0, 'N s/m', 'radial damping of one tyre in those '
                                    'dynamics (TractorParams declares the stiffnesses only)',
                                    0.0, 1.0e7)
    # Measurement noise (1 sigma per sample).
    accel_noise_m_s2: float = num(0.03, 'm/s^2', 'accelerometer x white noise plus '
                                  'unmodelled vibration', 1e-5, 10.0)
    gyro_noise_rad_s: float = num(0.002, 'rad/s', 'gyro y white noise', 1e-6, 1.0)
    orientation_noise_rad: float = num(5e-4, 'rad', 'noise of the IMU\'s orientation pitch '
                                       '(where its covariance marks it valid)', 1e-7, 1.0)
    orientation_error_time_s: float = num(0.02, 's', 'correlation time of that noise (an '
                                          'AHRS filters its output): each sample counts for '
                                          'its interval of it, whatever the IMU rate',
                                          1e-4, 10.0)
    radar_noise_m_s: float = num(0.02, 'm/s', 'radar ground speed white noise', 1e-5, 10.0)
    brake_noise_rel: float = num(0.01, '1', 'brake torque noise, share of the reading',
                                 0.0, 1.0)
    brake_noise_nm: float = num(5.0, 'N m', 'brake torque noise floor per wheel', 0.01, 1e4)
    hub_torque_noise_rel: float = num(0.005, '1', 'hub torque transducer noise, share of '
                                      'the reading', 0.0, 1.0)
    hub_torque_noise_nm: float = num(5.0, 'N m', 'hub torque noise floor per wheel',
                                     0.01, 1e4)
    slip_noise: float = num(0.004, '1', 'slip ratio noise per wheel (speed noise and '
                            'tyre model error)', 1e-6, 1.0)
    hub_model_error_nm: float = num(1.5, 'N m', 'error of the hub torque model (axle '
                                    'total) at steady state', 0.0, 1e5)
    transient_wheel_torque_s: float = num(10.0, 'N m/(kN/s)', 'further hub torque model '
                                          'error while the forces change, times |dF/dt|',
                                          0.0, 1e5)
    slip_model_error_rel: float = num(0.12, '1', 'error of the linear slip-force relation, '
                                      'share of the slip (nonlinear tyre curve)', 0.0, 10.0)
    slip_model_error: float = num(5e-4, '1', 'error of the slip-force relation, constant '
                                  'part', 0.0, 1.0)
    wheel_speed_noise_rad_s: float = num(0.05, 'rad/s', 'wheel spin noise per wheel '
                                         '(encoder quantisation)', 1e-5, 100.0)
    wheel_speed_window: float = num(0.0, '1', 'span of each wheel speed sample\'s mean, as a '
                                    'share of the interval since the previous sample (0: '
                                    'one pulse interval, about an instant; 1: the pulses '
                                    'counted over the whole interval, as bus ECUs report '
                                    'it): the sample is dated back by half its span',
                                    0.0, 1.0)
    torque_balance_noise_nm: float = num(30.0, 'N m', 'model error of the axle torque '
                                         'balance at the hub input (wheel inertia, losses)',
                                         0.01, 1e5)
    free_axle_balance_noise_nm: float = num(3.0, 'N m', 'model error of the torque balance '
                                            'of a 4x2\'s undriven front axle at its brakes '
                                            '(bearing and rolling losses): that axle carries '
                                            'only its braking force', 0.01, 1e5)
    standstill_speed_m_s: float = num(0.3, 'm/s', 'below this speed the brake torque is a '
                                      'holding capacity, not the torque the wheels '
                                      'transmit: the torque balance is not applied',
                                      0.0, 100.0)
    pitch_model_error_rad: float = num(1.2e-3, 'rad', 'prior of the error of the pitch '
                                       'model (Eqs. 25, 39) against the body pitch',
                                       1e-7, 1.0)
    pitch_model_drift_rad_s: float = num(3e-5, 'rad/sqrt(s)', 'random walk of that error '
                                         'at steady state', 0.0, 1.0)
    pitch_noise_rad: float = num(5e-5, 'rad', 'white noise of the pitch relation per tick',
                                 1e-8, 1.0)
    standstill_pitch_noise_rad: float = num(
        5e-3, 'rad', 'that noise at a standstill with tyre_dynamics (the held brakes keep '
        'forces the pitch model does not know)', 1e-8, 1.0)
    transient_pitch_s: float = num(3e-4, 'rad/(kN/s)', 'further pitch model error while the '
                                   'forces change, times |dF/dt| (tyre relaxation, heave '
                                   'and wheel dynamics the filter does not model)', 0.0, 1.0)
    transient_torque_s: float = num(2.0, 'N m/(kN/s)', 'further torque balance error while '
                                    'the forces change, times |dF/dt| (slip build-up spins '
                                    'the wheels down)', 0.0, 1e4)
    model_error_time_s: float = num(0.5, 's', 'correlation time of the model errors of the '
                                    'pseudo-measurements (applied at every tick, so their '
                                    'variance per tick is error^2 times this over the tick '
                                    'interval)', 1e-4, 100.0)
    # Process noise (power spectral densities of the random walks).
    force_jerk_psd: float = num(3.0e5, 'kN^2/s^3', 'white jerk of the total braking '
                                'force while a manoeuvre changes it', 1e-6, 1e12)
    force_jerk_quiet_psd: float = num(30.0, 'kN^2/s^3', 'white jerk of the total braking '
                                      'force at steady state', 1e-9, 1e12)
    manoeuvre_hold_s: float = num(0.3, 's', 'a detected force change keeps the manoeuvre '
                                  'noise on this long', 0.0, 100.0)
    manoeuvre_nis_time_s: float = num(0.008963, 's', 'time constant of the running mean of '
                                      'the accelerometer NIS (weighted by the intervals '
                                      'between its samples)', 1e-4, 10.0)
    manoeuvre_nis: float = num(4.0, '1', 'running mean of the accelerometer NIS (or one '
                               'brake torque NIS / 2.25) above this detects a manoeuvre',
                               0.5, 1e6)
    front_force_psd: float = num(0.2, 'kN^2/s', 'random walk of B_f beside the nominal '
                                 'split', 1e-9, 1e9)
    front_share_change_sd: float = num(0.15, '1', 'uncertainty of the share of a change of '
                                       'the total force that goes to the front axle, '
                                       'outside a manoeuvre (per covariance period)',
                                       0.0, 2.0)
    front_share_build_up_sd: float = num(0.05, '1', 'uncertainty of the front share of the '
                                         'force a manoeuvre builds up: while the manoeuvre '
                                         'detection holds, B_f\'s variance grows by 2 sd^2 '
                                         '|F F\'| dt, so a build-up from 0 to F leaves it '
                                         'uncertain by sd F however long it takes',
                                         0.0, 2.0)
    brake_torque_psd: float = num(2.0, '(kN m)^2/s', 'random walk of the true brake '
                                  'torques', 1e-9, 1e9)
    accel_bias_psd: float = num(1e-6, '(m/s^2)^2/s', 'accelerometer bias drift', 0.0, 1.0)
    gyro_bias_psd: float = num(1e-10, '(rad/s)^2/s', 'gyro bias drift', 0.0, 1.0)
    compliance_psd: float = num(1e-3, '1/s', 'random walk of the slip compliances 1/C '
                                '(slowly varying slip stiffness)', 0.0, 1.0)
    compliance_difference_psd: float = num(1e-5, '1/s', 'random walk of the difference '
                                           'of the front and rear compliances', 0.0, 1.0)
    constant_psd: float = num(1e-12, '1/s', 'tiny drift of the per-run constant errors '
                              '(gains, scale, radii) that keeps them adaptable', 0.0, 1.0)
    drive_torque_psd: float = num(0.05, '(kN m)^2/s', 'random walk of the engine torque at '
                                  'the rear axle input while not braking', 0.0, 1e9)
    drive_torque_braking_psd: float = num(1e-6, '(kN m)^2/s', 'random walk of the engine '
                                          'torque while braking (clutch or idle)', 0.0, 1e9)
    # Priors (1 sigma), the per-run constant errors of the standard profile.
    accel_bias_prior_m_s2: float = num(0.05, 'm/s^2', 'accelerometer bias prior', 1e-6, 10.0)
    gyro_bias_prior_rad_s: float = num(0.001, 'rad/s', 'gyro bias prior', 1e-8, 1.0)
    orientation_bias_prior_rad: float = num(1.75e-3, 'rad', 'prior of the bias of the IMU\'s '
                                            'orientation pitch (mounting and alignment)',
                                            1e-7, 1.0)
    radar_scale_prior: float = num(0.005, '1', 'radar scale error prior', 1e-6, 0.5)
    brake_gain_prior: float = num(0.03, '1', 'brake torque gain error prior per axle',
                                  1e-6, 0.5)
    hub_gain_prior: float = num(0.01, '1', 'hub torque gain error prior per axle',
                                1e-6, 0.5)
    radius_prior: float = num(0.003, '1', 'rolling radius error prior per axle', 1e-6, 0.5)
    compliance_mean: float = num(0.1, '1', 'prior mean of the slip compliance 1/C '
                                 '(C: slip stiffness per unit load)', 1e-4, 10.0)
    compliance_prior: float = num(0.06, '1', 'prior of the slip compliance', 1e-6, 10.0)
    slip_stiffness_ratio: float = num(1.0, '1', 'front/rear tyre slip stiffness ratio '
                                      'C_f/C_r (per unit load) as declared for the tyres '
                                      'fitted: the prior compliances are in the inverse '
                                      'ratio', 0.05, 20.0)
    slip_stiffness_ratio_sd: float = num(UNKNOWN_TYRES_RATIO_SD, '1', 'uncertainty (1 sigma, '
                                         'relative) of the declared slip stiffness ratio, '
                                         'which the 4x4 split without hub transducers rests '
                                         'on; the outputs\' std carry it in full (0.4: an '
                                         'unknown pair of tyres; 0.2 from a datasheet; 0.1 '
                                         'measured on the tractor)', 0.0, 10.0)
    slip_load_exponent_front: float = num(1.0, '1', 'p_f: the front tyres\' slip stiffness '
                                          'grows with their load as F_z^p_f (per unit load '
                                          'as (F_z/F_z0)^(p_f - 1), F_z0 the static load, at '
                                          'which slip_stiffness_ratio is declared); 1: in '
                                          'proportion to the load', 0.0, 2.0)
    slip_load_exponent_rear: float = num(1.0, '1', 'p_r: the rear tyres\' slip stiffness '
                                         'grows with their load as F_z^p_r', 0.0, 2.0)
    pitch_stiffness_sd: float = num(0.1, '1', 'uncertainty (1 sigma, relative) of the pitch '
                                    'stiffnesses of the suspension (k_f l^2, Eq. 25) and the '
                                    'tyres (Eq. 39): the pitch outputs\' std carry it in full '
                                    '(spring and tyre rates, tyre pressure)', 0.0, 10.0)
    compliance_ratio_prior: float = num(0.1, '1', 'prior of the front/rear compliance ratio '
                                        'relative to the declared one, within which the '
                                        'filter learns it (the slips and the pitch mislead '
                                        'it beyond: slip_stiffness_ratio_sd covers that)',
                                        1e-4, 10.0)
    drive_torque_prior_nm: float = num(50.0, 'N m', 'prior of the engine torque at the '
                                       'rear axle input', 0.0, 1e5)
    force_prior_g: float = num(0.6, 'g', 'prior of the total and front force, in units of '
                               'the weight', 1e-3, 5.0)
    # Gating, validity and staleness.
    covariance_period_s: float = num(0.01, 's', 'the covariance is propagated and updated '
                                     'at the first tick this long after its last update '
                                     '(with every sample since); the mean and the estimate '
                                     'at every tick', 0.0, 1.0)
    gate_probability: float = num(0.99999, '1', 'innovation gate: a measurement whose NIS '
                                  'exceeds this chi-square quantile is rejected',
                                  0.5, 1.0 - 1e-12)
    gate_max_consecutive: int = num(10, '1', 'after this many consecutive gated samples of '
                                    'one input the next is accepted (re-synchronise)',
                                    1, 1e6)
    max_accel_m_s2: float = num(30.0, 'm/s^2', 'accelerations beyond this are out of range',
                                0.1, 1e3)
    max_rate_rad_s: float = num(3.0, 'rad/s', 'pitch rates beyond this are out of range',
                                0.01, 100.0)
    max_torque_nm: float = num(5.0e4, 'N m', 'wheel or brake torques beyond this are out '
                               'of range', 1.0, 1e7)
    max_speed_m_s: float = num(60.0, 'm/s', 'speeds beyond this are out of range', 0.1, 1e3)
    max_slip: float = num(1.0, '1', 'slip ratios beyond this are out of range', 0.01, 100.0)
    min_slip_speed_m_s: float = num(3.0, 'm/s', 'below this speed slip and wheel spin are '
                                    'not used (the slip ratio is singular at rest; below '
                                    'it a pull-away\'s slips would set the slip offsets of '
                                    'the day)', 0.0, 100.0)
    stale_imu_s: float = num(0.05, 's', 'IMU silent this long: stale', 1e-3, 100.0)
    stale_brake_s: float = num(0.1, 's', 'brake torque silent this long: stale',
                               1e-3, 100.0)
    stale_wheel_s: float = num(0.1, 's', 'wheel torque/speed silent this long: stale',
                               1e-3, 100.0)
    stale_slip_s: float = num(0.1, 's', 'wheel slip silent this long: stale', 1e-3, 100.0)
    stale_speed_s: float = num(0.25, 's', 'ground speed silent this long: stale',
                               1e-3, 100.0)
    late_limit_s: float = num(0.2, 's', 'a sample older than the last tick by more is '
                              'rejected as stale; younger ones are assimilated late',
                              0.0, 100.0)
    max_step_s: float = num(1.0, 's', 'a gap between ticks longer than this resets the '
                            'filter', 1e-3, 1e4)
    braking_threshold_g: float = num(0.02, 'g', 'total force below this (and within 3 '
                                     'sigma of 0) counts as coasting', 0.0, 1.0)
    weak_share_std: float = num(0.03, '1', 'a front share std above this is reported in '
                                'the health as weakly observable, with its cause', 0.0, 1.0)
    brake_on_nm: float = num(10.0, 'N m', 'front hub brake torque from which alpha is '
                             'defined (Eq. 21 divides by it)', 0.0, 1e5)

    def __post_init__(self) -> None:
        """Validate every field against its range."""
        validate(self)

    def replace(self, **changes: Any) -> EstimatorSettings:
        """Return a validated copy with ``changes``; unknown names raise."""
        unknown = sorted(set(changes) - set(SETTING_NAMES))
        if unknown:
            raise ParameterError(f'unknown estimator setting(s): {", ".join(unknown)}')
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_mapping(cls, values: dict[str, Any], *, strict: bool = False
                     ) -> EstimatorSettings:
        """Build settings from a mapping (e.g. ``ros__parameters``); other keys are ignored."""
        known = {}
        for spec in dataclasses.fields(cls):
            if spec.name in values:
                value = values[spec.name]
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ParameterError(f'{spec.name} must be a number, got {value!r}')
                if spec.type not in ('int', int):
                    known[spec.name] = float(value)
                elif math.isfinite(value) and value == int(value):
                    known[spec.name] = int(value)
                else:
                    raise ParameterError(f'{spec.name} must be an integer, got {value!r}')
        unknown = sorted(set(values) - set(known))
        if strict and unknown:
            raise ParameterError(f'unknown estimator setting(s): {", ".join(unknown)}')
        return cls(**known)


SETTING_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(EstimatorSettings))
