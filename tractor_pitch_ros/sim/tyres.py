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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tractor_pitch_ros.core.fields import num, validate


@dataclass(frozen=True)
class TyreParams:
    """
    Coefficients of one tyre's longitudinal Magic Formula (the same for all four tyres).

    The nominal load F_z0 of ``df_z`` is each tyre's static load, set by the simulator.
    """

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

    def __post_init__(self) -> None:
        """Validate every coefficient against its range (ParameterError naming it)."""
        validate(self, qualify=True)


ASPHALT = TyreParams()
"""Dry asphalt, the surface of the paper's validation runs (Section 4)."""

FIELD_SOIL = TyreParams(friction=0.65, slip_stiffness_per_load=4.0, shape_factor=1.35,
                        curvature_factor=-0.5, relaxation_length_m=0.5)
"""Firm, pre-compacted field soil (the multibody model's off-road surface, Appendix 2)."""

PRESETS = {'asphalt': ASPHALT, 'field-soil': FIELD_SOIL}
"""Surface presets by name."""

ROLLING_RADIUS_DEFLECTION_SHARE = 1.0 / 3.0
"""Share of a tyre's extra radial deflection by which its effective rolling radius shrinks
(Pacejka 2002, Section 8.2): load transfer makes the loaded wheels effectively slower."""


def effective_rolling_radius_m(unloaded_radius_m: float, extra_deflection_m: float) -> float:
    """Effective rolling radius R_e of a tyre compressed ``extra_deflection_m`` beyond static."""
    return unloaded_radius_m - ROLLING_RADIUS_DEFLECTION_SHARE * extra_deflection_m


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
    d = tyre.friction * (1.0 + tyre.friction_load_sensitivity * dfz) * load_n
    k = (tyre.slip_stiffness_per_load * (1.0 + tyre.slip_stiffness_load_sensitivity * dfz)
         * load_n * stiffness_scale)
    c = tyre.shape_factor
    b = k / (c * d)
    bk = b * slip
    e = tyre.curvature_factor
    return d * math.sin(c * math.atan(bk - e * (bk - math.atan(bk))))
