"""
Vehicle parameters: one frozen, validated dataclass and its YAML form.

Symbols follow the paper's list of symbols (Section 2, Table 1). All values are SI. Every
field carries its unit, description and allowed range in its metadata (``core.fields``)
so that the ROS node declares its parameters from the same source (descriptors and ranges)
and the YAML loader (``tractor_pitch_ros.config``) validates the same way.

Body frame (REP-103): x forward, z up; the pitch angle phi is positive nose down (braking
dive), rotation about the rear axle centre O (Eq. 1).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping

from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.fields import check, choice, num

GRAVITY_M_S2 = 9.80665
"""Standard gravity, m/s^2 (decelerations given in g use this)."""

DRIVELINES = ('4x4', '4x2')
BRAKE_LOCATIONS = ('hub', 'body', 'rear')
SUSPENSION_TYPES = ('independent', 'rigid_axle')


@dataclass(frozen=True)
class RigidBody:
    """
    Mass properties of the sprung body (tractor plus rigidly attached implement, Section 2).

    ``cg_to_front_axle_m`` is the paper's l_f, ``cg_to_rear_axle_m`` its l_r, with
    l_f + l_r = l.
    """

    mass_kg: float
    pitch_inertia_kg_m2: float
    cg_height_m: float
    cg_to_front_axle_m: float
    cg_to_rear_axle_m: float


@dataclass(frozen=True)
class TractorParams:
    """
    Parameters of a farm tractor with a suspended front axle (paper Table 1 by default).

    The defaults are the paper's tractor under the readings documented in
    ``config/paper_tractor.yaml``: the front suspension stiffness and damping of Table 1 are
    per wheel station, so the axle values k_f, r_f of Eqs. (6)-(9) are twice them, and the
    front/rear brake ratio 0.5 is the torque at the brakes, ahead of the hub reductions.
    """

    mass_kg: float = num(2500.0, 'kg', 'tractor body mass m (Table 1)', 0.0, 1.0e6,
                         low_open=True)
    pitch_inertia_kg_m2: float = num(2000.0, 'kg m^2', 'body pitch moment of inertia J '
                                     '(Table 1)', 0.0, 1.0e8, low_open=True)
    wheelbase_m: float = num(2.08, 'm', 'wheelbase l (Table 1)', 0.0, 20.0, low_open=True)
    cg_height_m: float = num(0.84, 'm', 'height h of the centre of gravity above ground '
                             '(Table 1)', 0.0, 10.0, low_open=True)
    cg_to_front_axle_m: float = num(1.1345, 'm', 'longitudinal distance l_f of the centre of '
                                    'gravity behind the front axle (not in Table 1)',
                                    0.0, 20.0, low_open=True, high_open=True)
    front_wheel_radius_m: float = num(0.45, 'm', 'front wheel radius R_f (Table 1)',
                                      0.0, 5.0, low_open=True)
    rear_wheel_radius_m: float = num(0.66, 'm', 'rear wheel radius R_r = h_sr (Table 1)',
                                     0.0, 5.0, low_open=True)
    front_suspension_stiffness_n_m: float = num(
        100000.0, 'N/m', 'front axle suspension stiffness k_f of Eq. (6), both wheel stations '
        'together', 0.0, 1.0e9, low_open=True)
    front_suspension_damping_n_s_m: float = num(
        20000.0, 'N s/m', 'front axle suspension damping r_f of Eq. (6), both wheel stations '
        'together', 0.0, 1.0e9)
    pole_distance_m: float = num(0.5, 'm', 'distance l_sf of the front suspension '
                                 'longitudinal pole A behind the front wheel centre',
                                 0.0, 20.0, low_open=True)
    pole_height_m: float = num(0.45, 'm', 'height h_sf of the actual pole A above ground',
                               -20.0, 20.0)
    suspension_type: str = choice('independent', 'front suspension: independent wheels '
                                  '(driveline reaction pitches the body) or a suspended '
                                  'rigid axle (h_0 = 0, end of Section 5)', SUSPENSION_TYPES)
    front_hub_ratio: float = num(13.0 / 63.0, '1', 'front planetary hub ratio tau '
                                 '(output/input speed, Table 1)', 0.0, 1.0, low_open=True)
    rear_hub_ratio: float = num(12.0 / 81.0, '1', 'rear planetary hub ratio (output/input '
                                'speed, Table 1)', 0.0, 1.0, low_open=True)
    front_rear_gear_ratio: float = num(1.0624, '1', 'front axle to rear axle gear ratio of '
                                       'the 4x4 driveline (Table 1)', 0.0, 10.0,
                                       low_open=True)
    front_wheel_lead: float = num(1.009, '1', 'kinematic ratio of front to rear wheel '
                                  'peripheral speed in 4x4 (Table 1)', 0.5, 2.0)
    driveline: str = choice('4x4', 'driveline: 4x4 (axles rigidly coupled, no centre '
                            'differential) or 4x2 (rear wheel drive)', DRIVELINES)
    brake_location: str = choice('hub', 'front service brakes on the front hubs ahead of '
                                 'the planetary reduction, on the body, or rear brakes only',
                                 BRAKE_LOCATIONS)
    brake_ratio_front_rear: float = num(0.5, '1', 'front/rear service brake torque ratio, '
                                        'measured at the brakes (Section 4)', 0.0, 100.0)
    front_tyre_stiffness_n_m: float = num(250000.0, 'N/m', 'radial stiffness k_tf of one '
                                          'front tyre (Table 4)', 0.0, 1.0e10, low_open=True)
    rear_tyre_stiffness_n_m: float = num(300000.0, 'N/m', 'radial stiffness k_tr of one '
                                         'rear tyre (Table 4)', 0.0, 1.0e10, low_open=True)
    front_wheel_inertia_kg_m2: float = num(6.0, 'kg m^2', 'spin inertia of one front wheel '
                                           'with tyre, hub gear and hub brake, referred to '
                                           'the wheel (not in the paper, which takes the '
                                           'wheels massless: 0)', 0.0, 1.0e4)
    rear_wheel_inertia_kg_m2: float = num(25.0, 'kg m^2', 'spin inertia of one rear wheel '
                                          'with tyre and the rear driveline, referred to the '
                                          'wheel (not in the paper: 0 is massless)', 0.0, 1.0e4)
    implement_mass_kg: float = num(0.0, 'kg', 'mass of a rigidly attached implement '
                                   '(Section 2); 0 for none', 0.0, 1.0e6)
    implement_x_m: float = num(-1.0, 'm', 'implement centre of gravity, forward of the rear '
                               'axle (negative behind it)', -50.0, 50.0)
    implement_height_m: float = num(0.8, 'm', 'implement centre of gravity height above '
                                    'ground', -5.0, 20.0)
    implement_pitch_inertia_kg_m2: float = num(0.0, 'kg m^2', 'implement pitch moment of '
                                               'inertia about its own centre of gravity',
                                               0.0, 1.0e8)
    front_actuator_bandwidth_hz: float = num(
        8.0, 'Hz', 'active front suspension: first-order bandwidth of the force actuator in '
        'parallel with the spring-damper', 0.0, 1000.0, low_open=True)
    front_actuator_delay_s: float = num(0.002, 's', 'active front suspension: transport '
                                        'delay from command to force', 0.0, 1.0)
    front_actuator_force_limit_n: float = num(15000.0, 'N', 'active front suspension: largest '
                                              'actuator force either way', 0.0, 1.0e7)
    front_actuator_rate_limit_n_s: float = num(100000.0, 'N/s', 'active front suspension: '
                                               'largest rate of change of the actuator force',
                                               0.0, 1.0e10, low_open=True)

    def __post_init__(self) -> None:
        """Validate every field and the combinations (e.g. the CG inside the wheelbase)."""
        for spec in dataclasses.fields(self):
            validate_field(spec.name, getattr(self, spec.name))
        if self.cg_to_front_axle_m >= self.wheelbase_m:
            raise ParameterError(
                f'cg_to_front_axle_m = {self.cg_to_front_axle_m} m puts the centre of gravity '
                f'outside the wheelbase: allowed range (0, wheelbase_m = {self.wheelbase_m})')
        x_rel_rear = self.body().cg_to_rear_axle_m
        if not 0.0 < x_rel_rear < self.wheelbase_m:
            raise ParameterError(
                f'implement_mass_kg = {self.implement_mass_kg} kg at implement_x_m = '
                f'{self.implement_x_m} m moves the combined centre of gravity to '
                f'{x_rel_rear:.3f} m ahead of the rear axle, outside the wheelbase (0, '
                f'{self.wheelbase_m})')

    @property
    def cg_to_rear_axle_m(self) -> float:
        """Distance l_r of the tractor's own centre of gravity ahead of the rear axle, m."""
        return self.wheelbase_m - self.cg_to_front_axle_m

    def body(self) -> RigidBody:
        """
        Return the mass properties of tractor plus implement.

        Section 2: an implement rigidly attached moves the centre of gravity and the pitch
        inertia (parallel-axis theorem).
        """
        m0, mi = self.mass_kg, self.implement_mass_kg
        x0, z0 = self.cg_to_rear_axle_m, self.cg_height_m
        if mi == 0.0:
            return RigidBody(m0, self.pitch_inertia_kg_m2, z0, self.cg_to_front_axle_m, x0)
        xi, zi = self.implement_x_m, self.implement_height_m
        m = m0 + mi
        x = (m0 * x0 + mi * xi) / m
        z = (m0 * z0 + mi * zi) / m
        inertia = (self.pitch_inertia_kg_m2 + m0 * ((x0 - x) ** 2 + (z0 - z) ** 2)
                   + self.implement_pitch_inertia_kg_m2 + mi * ((xi - x) ** 2 + (zi - z) ** 2))
        return RigidBody(m, inertia, z, self.wheelbase_m - x, x)

    @property
    def front_to_rear_force_ratio_4x2(self) -> float:
        """
        B_f/B_r set by the brake torque ratio when the axles are not coupled (Section 3.1).

        The ratio of Table 1 is taken at the brakes, ahead of the hub reductions, so the force
        ratio is ratio * (tau_r / tau_f) * (R_r / R_f) (0.5265 for the paper's tractor). For
        rear-only brakes it is 0.
        """
        if self.brake_location == 'rear':
            return 0.0
        return (self.brake_ratio_front_rear * (self.rear_hub_ratio / self.front_hub_ratio)
                * (self.rear_wheel_radius_m / self.front_wheel_radius_m))

    def replace(self, **changes: Any) -> TractorParams:
        """Return a validated copy with ``changes`` applied."""
        unknown = sorted(set(changes) - set(FIELD_NAMES))
        if unknown:
            raise ParameterError(f'unknown vehicle parameter(s): {", ".join(unknown)}')
        return dataclasses.replace(self, **changes)

    def to_mapping(self) -> dict[str, Any]:
        """Plain mapping of every field, as in the ``ros__parameters`` YAML section."""
        return dataclasses.asdict(self)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], *, strict: bool = True) -> TractorParams:
        """Build from a mapping of field names; unknown keys raise unless ``strict`` is off."""
        known = {k: v for k, v in values.items() if k in FIELD_NAMES}
        unknown = sorted(set(values) - set(known))
        if unknown and strict:
            raise ParameterError(f'unknown vehicle parameter(s): {", ".join(unknown)}')
        coerced = {k: coerce_field(k, v) for k, v in known.items()}
        return cls(**coerced)


FIELD_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(TractorParams))


def field_metadata(name: str) -> Mapping[str, Any]:
    """Return the unit, description and range (or choices) of one field."""
    for spec in dataclasses.fields(TractorParams):
        if spec.name == name:
            return spec.metadata
    raise ParameterError(f'unknown vehicle parameter: {name}')


def coerce_field(name: str, value: Any) -> Any:
    """Convert a YAML/ROS value to the field's type, or raise naming the field."""
    meta = field_metadata(name)
    if 'choices' in meta:
        if not isinstance(value, str):
            raise ParameterError(f'{name} must be one of {", ".join(meta["choices"])}, '
                                 f'got {value!r}')
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'{name} must be a number in {meta["unit"] or "1"}, got {value!r}')
    return float(value)


def validate_field(name: str, value: Any) -> None:
    """Raise :class:`ParameterError` naming the field, value and allowed range."""
    check(name, value, field_metadata(name))
