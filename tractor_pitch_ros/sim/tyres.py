"""
Longitudinal tyre force: a Magic-Formula-type curve of slip and load, with relaxation.

Pure longitudinal slip after Pacejka's Magic Formula (Pacejka and Bakker 1991, the paper's
ref. [21]; Pacejka, *Tyre and Vehicle Dynamics*, 2002, Sections 4.3.1-4.3.2)::

    F_x = D sin(C arctan(B k - E (B k - arctan(B k))))
    D   = mu F_z,  mu = mu_0 (1 + p_mu df_z),  df_z = (F_z - F_z0) / F_z0
    B C D = K_x = k_x F_z (1 + p_k df_z)          (slip stiffness, N per unit slip)

with the slip ratio k = (omega R_e - v)/|v| (ISO 8855; negative in braking, so F_x < 0 there:
the paper's braking force is B = -F_x). The force builds up with the tyre's longitudinal
relaxation length sigma (Pacejka 2002, Section 7.2): dF/dt = (|v|/sigma)(F_ss - F).

Low speed. The slip ratio is singular at rest, and so is the relaxation written with it.
Written with the slip velocity V_sx = omega R_e - v, the build-up |v| F_ss(V_sx/|v|) is
-K_x V_sx in the linear range for any speed: the tyre is a longitudinal spring of stiffness
K_x/sigma between rim and road (Pacejka 2002, Section 7.2, the transient slip kappa' with
sigma dkappa'/dt + |v| kappa' = V_sx). Below the speed V_low (MF-Tyre's VXLOW) the slip inside
F_ss is taken at the floor V_low, so

    sigma dB/dt = max(|v|, V_low) B_ss(V_sx / max(|v|, V_low)) - |v| B

which is the model above at |v| >= V_low and the linear spring near rest; the force does not
grow beyond the friction limit D (the contact slides there). As Pacejka's low-speed
correction (Chapter 8, the damping k_Vlow that fades out with a half cosine up to V_low), a
damping force -k_Vlow V_sx acts below V_low, so that the tyre springs do not leave the body
and the wheels oscillating at rest. With the brakes holding the wheels (the simulator's
static friction brakes), the tractor comes to rest and stays there.

The presets are representative values, not a fit of the paper's tyre: the paper's
multibody model used tyres measured on dry asphalt with an instrumented hub (its refs. [14],
[15]), whose coefficients are not published. ``ASPHALT`` takes Pacejka's typical shape factor
C = 1.65 and E = 0 (a pronounced peak near 10-15 % slip); the friction 0.9 and the slip
stiffness 8 F_z are at the low end of car tyres, as befits large agricultural tyres with
soft lugs. ``FIELD_SOIL`` (firm, pre-compacted soil) has the flatter, monotone traction
curve typical of tractive tyres on soil (a smaller shape factor, peak only at large slip;
cf. Wong, *Terramechanics and off-road vehicle engineering*, 2010, the paper's ref. [10],
and Schreiber and Kutzbach, J. Terramechanics 44, 2007): friction 0.65, slip stiffness
4 F_z, relaxation length 0.5 m.

Brush model (``TyreParams.model = 'brush'``; Pacejka 2002, Section 3.2.2, parabolic
pressure distribution), the other tyre model a validation may want beside the Magic
Formula: with the theoretical slip sigma = k / (1 + k) and theta = K_x / (3 D),

    F_x = D (3 psi - 3 psi^2 + psi^3) sign(sigma),   psi = theta |sigma| < 1,
    F_x = D sign(sigma)                               (full sliding, psi >= 1)

the same slip stiffness K_x and friction limit D as above; the force softens towards the
limit far more than the Magic Formula's (at 58 % of the friction the secant stiffness is
0.77 K_x, the Magic Formula's with C = 1.65 0.89 K_x), and it has no peak. ``BRUSH``
takes a radial tyre on dry asphalt: friction 0.9, slip stiffness 10 F_z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tractor_pitch_ros.core.fields import choice, num, validate


@dataclass(frozen=True)
class TyreParams:
    """
    Coefficients of one tyre's longitudinal force (the same for all four tyres).

    The nominal load F_z0 of ``df_z`` is each tyre's static load, set by the simulator.
    """

    model: str = choice('magic-formula', 'longitudinal force model: the Magic Formula or the '
                        'brush model (module docstring; shape and curvature factor unused)',
                        ('magic-formula', 'brush'))
    friction: float = num(1.0, '1', 'peak friction coefficient mu_0 at the nominal load',
                          0.0, 3.0, low_open=True)
    friction_load_sensitivity: float = num(-0.1, '1', 'p_mu: relative change of mu per '
                                           'unit relative load change df_z', -0.9, 0.9)
    slip_stiffness_per_load: float = num(8.0, '1', 'k_x: longitudinal slip stiffness K_x '
                                         'divided by the load, at the nominal load',
                                         0.0, 100.0, low_open=True)
    slip_stiffness_load_sensitivity: float = num(-0.1, '1', 'p_k: relative change of K_x/F_z '
                                                 'per unit relative load change', -0.9, 0.9)
    shape_factor: float = num(1.65, '1', 'Magic Formula shape factor C', 1.0, 2.0,
                              low_open=True)
    curvature_factor: float = num(0.0, '1', 'Magic Formula curvature factor E', -10.0, 1.0)
    relaxation_length_m: float = num(0.3, 'm', 'longitudinal relaxation length sigma',
                                     0.0, 5.0, low_open=True)
    low_speed_m_s: float = num(1.0, 'm/s', 'V_low: below it the slip is taken at this speed '
                               'floor and the low-speed damping acts (MF-Tyre VXLOW)',
                               0.0, 5.0, low_open=True)
    low_speed_damping_s_m: float = num(1.5, 's/m', 'k_Vlow0 / F_z: low-speed damping at rest '
                                       'per unit static load (about half the critical '
                                       'damping of the body on the tyres)', 0.0, 10.0)

    def __post_init__(self) -> None:
        """Validate every coefficient against its range (ParameterError naming it)."""
        validate(self, qualify=True)


ASPHALT = TyreParams()
"""Dry asphalt, the surface of the paper's validation runs (Section 4)."""

FIELD_SOIL = TyreParams(friction=0.65, slip_stiffness_per_load=4.0, shape_factor=1.35,
                        curvature_factor=-0.5, relaxation_length_m=0.5)
"""Firm, pre-compacted field soil (the multibody model's off-road surface, Appendix 2)."""

BRUSH = TyreParams(model='brush', friction=0.9, slip_stiffness_per_load=10.0)
"""A radial tyre on dry asphalt, brush model (module docstring)."""

PRESETS = {'asphalt': ASPHALT, 'field-soil': FIELD_SOIL, 'asphalt-brush': BRUSH}
"""Surface presets by name."""

ROLLING_RADIUS_DEFLECTION_SHARE = 1.0 / 3.0
"""Share of a tyre's extra radial deflection by which its effective rolling radius shrinks
(Pacejka 2002, Section 8.2): load transfer makes the loaded wheels effectively slower."""


def effective_rolling_radius_m(unloaded_radius_m: float, extra_deflection_m: float,
                               share: float = ROLLING_RADIUS_DEFLECTION_SHARE) -> float:
    """
    Effective rolling radius R_e of a tyre compressed ``extra_deflection_m`` beyond static.

    ``share`` of the extra deflection comes off the radius (0: a constant rolling radius).
    """
    return unloaded_radius_m - share * extra_deflection_m


def longitudinal_force_n(tyre: TyreParams, slip: float, load_n: float, nominal_load_n: float,
                         stiffness_scale: float = 1.0) -> float:
    """
    Steady-state F_x of one tyre (N, + propels) at slip ratio ``slip`` and load ``load_n``.

    ``stiffness_scale`` multiplies the slip stiffness (spatially varying soil). No load, no
    force: a tyre that lifts off carries nothing.
    """
    if load_n <= 0.0:
        return 0.0
    dfz = (load_n - nominal_load_n) / nominal_load_n
    d = peak_force_n(tyre, load_n, nominal_load_n)
    k = (tyre.slip_stiffness_per_load * (1.0 + tyre.slip_stiffness_load_sensitivity * dfz)
         * load_n * stiffness_scale)
    if tyre.model == 'brush':
        return _brush_force_n(slip, k, d)
    c = tyre.shape_factor
    b = k / (c * d)
    bk = b * slip
    e = tyre.curvature_factor
    return d * math.sin(c * math.atan(bk - e * (bk - math.atan(bk))))


def _brush_force_n(slip: float, stiffness_n: float, peak_n: float) -> float:
    """Brush model F_x at slip ratio ``slip``, slip stiffness and friction limit in N."""
    if peak_n <= 0.0:
        return 0.0
    if slip <= -1.0:    # a locked wheel slides
        return -peak_n
    sigma = slip / (1.0 + slip)
    psi = stiffness_n * abs(sigma) / (3.0 * peak_n)
    force = peak_n if psi >= 1.0 else peak_n * psi * (3.0 - psi * (3.0 - psi))
    return math.copysign(force, sigma)


def axle_braking_force_rate_n_s(tyre: TyreParams, force_n: float, slip_velocity_m_s: float,
                                speed_m_s: float, load_n: float, nominal_load_n: float,
                                stiffness_scale: float = 1.0) -> float:
    """
    dB/dt of one axle's relaxing braking force ``force_n`` (two tyres, B = -2 F_x), N/s.

    ``slip_velocity_m_s`` is V_sx = omega R_e - v, ``load_n`` and ``nominal_load_n`` the axle's.
    At |v| >= V_low this is (|v|/sigma)(B_ss(kappa) - B); below it the low-speed form of the
    module docstring, regular at rest.
    """
    speed = abs(speed_m_s)
    inv_sigma = 1.0 / tyre.relaxation_length_m
    if speed >= tyre.low_speed_m_s:
        target = -2.0 * longitudinal_force_n(tyre, slip_velocity_m_s / speed, 0.5 * load_n,
                                             0.5 * nominal_load_n, stiffness_scale)
        return speed * inv_sigma * (target - force_n)
    floor = tyre.low_speed_m_s
    target = -2.0 * longitudinal_force_n(tyre, slip_velocity_m_s / floor, 0.5 * load_n,
                                         0.5 * nominal_load_n, stiffness_scale)
    rate = (floor * target - speed * force_n) * inv_sigma
    if rate * force_n > 0.0 and abs(force_n) >= peak_force_n(tyre, load_n, nominal_load_n):
        return 0.0
    return rate


def peak_force_n(tyre: TyreParams, load_n: float, nominal_load_n: float) -> float:
    """Friction limit D = mu F_z of a load ``load_n`` (any number of tyres sharing it), N."""
    if load_n <= 0.0:
        return 0.0
    dfz = (load_n - nominal_load_n) / nominal_load_n
    return tyre.friction * (1.0 + tyre.friction_load_sensitivity * dfz) * load_n


def low_speed_damping_n_s_m(tyre: TyreParams, speed_m_s: float, static_load_n: float) -> float:
    """
    k_Vlow of an axle at ``speed_m_s``: the damping of its slip velocity below V_low, N s/m.

    k_Vlow = k_Vlow0 (1 + cos(pi |v| / V_low)) / 2 (Pacejka 2002, Chapter 8), zero above V_low;
    k_Vlow0 is ``low_speed_damping_s_m`` times the static load.
    """
    speed = abs(speed_m_s)
    if speed >= tyre.low_speed_m_s:
        return 0.0
    return (0.5 * tyre.low_speed_damping_s_m * static_load_n
            * (1.0 + math.cos(math.pi * speed / tyre.low_speed_m_s)))
