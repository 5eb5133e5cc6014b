"""
Vehicle, tyres and scenario of the blind truth, read from the ROS parameter YAML.

The YAML is the project's ``config/paper_tractor.yaml`` format (``/**: ros__parameters:``),
read here with ``yaml`` alone: the blind truth does not import the project's core. The
tyre curves, driveline compliance, brake hydraulics and driver are the blind truth's own
choices (docs/validation.md) and are not in the YAML.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

GRAVITY = 9.80665
"""Standard gravity, m/s^2."""

VEHICLE_KEYS = (
    'mass_kg', 'pitch_inertia_kg_m2', 'wheelbase_m', 'cg_height_m', 'cg_to_front_axle_m',
    'front_wheel_radius_m', 'rear_wheel_radius_m', 'front_tyre_stiffness_n_m',
    'rear_tyre_stiffness_n_m', 'front_wheel_inertia_kg_m2', 'rear_wheel_inertia_kg_m2',
    'front_suspension_stiffness_n_m', 'front_suspension_damping_n_s_m', 'pole_distance_m',
    'pole_height_m', 'suspension_type', 'driveline', 'front_hub_ratio', 'rear_hub_ratio',
    'front_wheel_lead', 'brake_location', 'brake_ratio_front_rear', 'implement_mass_kg',
    'implement_x_m', 'implement_height_m', 'implement_pitch_inertia_kg_m2')


class BlindTruthError(ValueError):
    """Bad input to the blind truth (configuration or option), one line naming it."""


@dataclass(frozen=True)
class Vehicle:
    """Tractor as the blind truth needs it; lengths in m, masses in kg, SI throughout."""

    m: float            # body mass incl. implement, kg
    J: float            # pitch inertia about the combined CG, kg m^2
    l: float            # wheelbase
    h: float            # CG height
    l_r: float          # CG ahead of the rear axle (combined)
    R_f: float          # configured front rolling radius
    R_r: float          # configured rear rolling radius = h_sr
    k_tf: float         # one front tyre, radial, N/m
    k_tr: float
    I_f: float          # one front wheel spin inertia, kg m^2
    I_r: float
    k_f: float          # front suspension, axle value (Eq. 6), N/m
    r_f: float          # N s/m
    l_sf: float         # pole distance behind the front wheel centre
    h_sf: float         # actual pole height
    rigid_axle: bool
    driveline: str      # '4x4' | '4x2'
    tau_f: float        # front hub ratio (output/input speed)
    tau_r: float
    lead: float         # front/rear peripheral speed ratio (configured radii)
    brakes: str         # 'hub' | 'body' | 'rear'
    brake_ratio: float  # front/rear torque at the brakes

    @property
    def static_front_load(self) -> float:
        """Return the static front axle load, N."""
        return self.m * GRAVITY * self.l_r / self.l

    @property
    def static_rear_load(self) -> float:
        """Return the static rear axle load, N."""
        return self.m * GRAVITY - self.static_front_load


@dataclass(frozen=True)
class Tyre:
    """
    Brush tyre (parabolic contact pressure), one tyre.

    Slip stiffness C(Fz) = c_slip * Fz_nom * (Fz/Fz_nom)**p_load (N per unit slip), friction
    mu(Fz) = mu0 * (1 - mu_load * (Fz/Fz_nom - 1)), relaxation length ``relax_m``.
    """

    c_slip: float
    p_load: float
    mu0: float
    mu_load: float
    relax_m: float
    fz_nom: float


@dataclass(frozen=True)
class Scenario:
    """One manoeuvre with its options (the command line's)."""

    accel_g: float = -0.5
    rates: str = 'standard'
    storage: str = 'mcap'
    sensors: str = 'production'
    slip_stiffness_ratio: float = 1.5
    soil: str = 'road'
    corner: str = ''
    imu_orientation: bool = False
    seed: int = 0
    overrides: dict[str, Any] = field(default_factory=dict)


RATES = ('standard', 'bus', 'iso')
SENSOR_SETS = ('production', 'instrumented')
SOILS = ('road', 'field')
DEFAULT_SLIP_STIFFNESS_RATIO = 1.5
"""Front over rear per-load slip stiffness coefficient of the blind truth's tyres."""


def load_parameters(path: Path) -> dict[str, Any]:
    """Return the whole YAML mapping and check it has the vehicle keys."""
    try:
        with open(path, encoding='utf-8') as stream:
            doc = yaml.safe_load(stream)
    except OSError as err:
        raise BlindTruthError(f'--config {path}: {err.strerror}') from err
    except yaml.YAMLError as err:
        raise BlindTruthError(f'--config {path}: not YAML ({err})') from err
    params = ros_parameters(doc)
    if params is None:
        raise BlindTruthError(f'--config {path}: no "ros__parameters" section')
    missing = [k for k in VEHICLE_KEYS if k not in params]
    if missing:
        raise BlindTruthError(f'--config {path}: missing {", ".join(missing)}')
    return doc


def ros_parameters(doc: Any) -> dict[str, Any] | None:
    """Return the first node's ``ros__parameters`` mapping of a YAML document, or None."""
    if not isinstance(doc, dict):
        return None
    for node in doc.values():
        if isinstance(node, dict) and isinstance(node.get('ros__parameters'), dict):
            return node['ros__parameters']
    return None


def apply_overrides(doc: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Return a copy of the YAML document with vehicle keys replaced (driveline, mass...)."""
    out = yaml.safe_load(yaml.safe_dump(doc, sort_keys=False))
    params = ros_parameters(out)
    for key, value in overrides.items():
        if key not in VEHICLE_KEYS:
            raise BlindTruthError(f'unknown vehicle parameter override: {key}')
        params[key] = value
    return out


def vehicle_from(doc: dict[str, Any]) -> Vehicle:
    """
    Build the vehicle from the YAML's ``ros__parameters``.

    An implement rigidly attached (Section 2) moves the CG and adds its inertia about the
    combined CG (parallel-axis theorem).
    """
    p = ros_parameters(doc)
    m0, mi = float(p['mass_kg']), float(p['implement_mass_kg'])
    wheelbase = float(p['wheelbase_m'])
    x0, z0 = wheelbase - float(p['cg_to_front_axle_m']), float(p['cg_height_m'])
    xi, zi = float(p['implement_x_m']), float(p['implement_height_m'])
    m = m0 + mi
    x = (m0 * x0 + mi * xi) / m
    z = (m0 * z0 + mi * zi) / m
    J = (float(p['pitch_inertia_kg_m2']) + m0 * ((x0 - x) ** 2 + (z0 - z) ** 2)
         + float(p['implement_pitch_inertia_kg_m2']) + mi * ((xi - x) ** 2 + (zi - z) ** 2))
    if not 0.0 < x < wheelbase:
        raise BlindTruthError(f'combined CG {x:.3f} m ahead of the rear axle lies outside '
                              f'the wheelbase {wheelbase} m')
    if p['driveline'] not in ('4x4', '4x2'):
        raise BlindTruthError(f'driveline must be 4x4 or 4x2, got {p["driveline"]!r}')
    if p['brake_location'] not in ('hub', 'body', 'rear'):
        raise BlindTruthError(f'brake_location must be hub, body or rear, got '
                              f'{p["brake_location"]!r}')
    return Vehicle(
        m=m, J=J, l=wheelbase, h=z, l_r=x,
        R_f=float(p['front_wheel_radius_m']), R_r=float(p['rear_wheel_radius_m']),
        k_tf=float(p['front_tyre_stiffness_n_m']), k_tr=float(p['rear_tyre_stiffness_n_m']),
        I_f=max(float(p['front_wheel_inertia_kg_m2']), 1.0),
        I_r=max(float(p['rear_wheel_inertia_kg_m2']), 3.0),
        k_f=float(p['front_suspension_stiffness_n_m']),
        r_f=float(p['front_suspension_damping_n_s_m']),
        l_sf=float(p['pole_distance_m']), h_sf=float(p['pole_height_m']),
        rigid_axle=p['suspension_type'] == 'rigid_axle', driveline=p['driveline'],
        tau_f=float(p['front_hub_ratio']), tau_r=float(p['rear_hub_ratio']),
        lead=float(p['front_wheel_lead']), brakes=p['brake_location'],
        brake_ratio=float(p['brake_ratio_front_rear']))


def tyres_for(vehicle: Vehicle, scenario: Scenario) -> tuple[Tyre, Tyre]:
    """
    Front and rear tyre of the blind truth.

    Front: a stiffer-carcass steer tyre, degressive slip stiffness (p = 0.8), short
    relaxation length; rear: a large lugged drive tyre, p = 0.65, longer relaxation.
    ``slip_stiffness_ratio`` scales the front per-load coefficient against the rear one.
    On field soil both lose stiffness and friction (and vary along the run, see dynamics).
    """
    if not 0.3 <= scenario.slip_stiffness_ratio <= 3.0:
        raise BlindTruthError(f'--slip-stiffness-ratio {scenario.slip_stiffness_ratio}: '
                              'allowed 0.3 to 3.0')
    c_rear = 10.0
    soil = scenario.soil == 'field'
    c_scale, mu_scale = (0.55, 0.7) if soil else (1.0, 1.0)
    front = Tyre(c_slip=c_rear * scenario.slip_stiffness_ratio * c_scale, p_load=0.8,
                 mu0=0.95 * mu_scale, mu_load=0.10, relax_m=0.30,
                 fz_nom=vehicle.static_front_load / 2.0)
    rear = Tyre(c_slip=c_rear * c_scale, p_load=0.65, mu0=0.88 * mu_scale, mu_load=0.12,
                relax_m=0.45, fz_nom=vehicle.static_rear_load / 2.0)
    return front, rear


def brush_force(tyre: Tyre, kappa: float, fz: float, stiffness_scale: float = 1.0) -> float:
    """
    Return the longitudinal force of one brush tyre, N, positive driving.

    Pacejka, Tyre and Vehicle Dynamics, ch. 3: parabolic pressure, equal stiffness in
    adhesion; pure longitudinal slip (straight running: the combined-slip form reduces to it).

    kappa is the (transient) practical slip, sigma = kappa/(1+kappa) the theoretical one.
    """
    if fz <= 0.0:
        return 0.0
    ratio = fz / tyre.fz_nom
    c = tyre.c_slip * stiffness_scale * tyre.fz_nom * ratio ** tyre.p_load
    mu = tyre.mu0 * max(0.3, 1.0 - tyre.mu_load * (ratio - 1.0))
    sigma = kappa / max(1.0 + kappa, 1e-3)
    psi = c * abs(sigma) / (3.0 * mu * fz)
    if psi >= 1.0:
        mag = mu * fz
    else:
        mag = mu * fz * (3.0 * psi - 3.0 * psi * psi + psi ** 3)
    return math.copysign(mag, sigma)
