"""
The 100 % anti-dive (and anti-lift) line of the front suspension pole, every case of the paper.

Signs are the paper's: braking forces B_f, B_r at the front and rear contact patches are
positive when they oppose the motion; traction is a negative braking force (T = -B, Section 5).
M_f' is the driveline torque reaching the front hub input (before the planetary reduction tau),
in the same braking-positive sense (Eqs. 20-22)::

    M_f = B_f R_f                      total torque on the front wheels (Eq. 3)
    M_f = (M_f' + M_brk) / tau         driveline plus front hub brakes (Eq. 20)
    alpha = M_f' / M_brk               (Eq. 21)
    beta  = alpha / (1 + alpha) = M_f' / (tau R_f B_f)        (Eq. 22)

The 100 % line is the locus of poles A = (l_sf, h_sf) (distance behind, height above the front
contact) for which the pitch moment vanishes. Eqs. (10), (18), (26), (36)-(38) are all the
slope/offset form h_sf = tan(gamma) l_sf + h_0 with tan(gamma) = (h/l)(B_f + B_r)/B_f (Eq. 27)
and h_0 = M_f'/B_f = tau beta R_f. Multiplied by B_f it becomes the homogeneous form::

    B_f h_sf - (h/l)(B_f + B_r) l_sf - M_f' = 0

which stays finite at every singular point: B_f -> 0 (gamma = 90 deg, alpha = -1 and the
rear-wheel-drive limit of Eq. 37), no front hub brakes (alpha -> inf, Eq. 19), and the alpha < 0
regimes of Section 3.2. For a suspended rigid axle the driveline reaction does not pitch the
body, so M_f' enters as 0 (h_0 = 0, end of Section 5). The slope/offset view is derived from
the homogeneous form; infinite values are reported as signed ``math.inf`` and quantities that
are 0/0 (no force at all) as ``None``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Optional

from tractor_pitch_ros.core.errors import OperatingPointError
from tractor_pitch_ros.core.params import GRAVITY_M_S2, TractorParams


@dataclass(frozen=True)
class AxleForces:
    """
    Longitudinal forces of one operating point, paper signs (braking positive).

    ``braking_front_n`` is B_f and ``braking_rear_n`` B_r, N, at the contact patches;
    ``front_driveline_torque_nm`` is M_f', N m, the driveline torque at the front hub input.
    """

    braking_front_n: float
    braking_rear_n: float
    front_driveline_torque_nm: float = 0.0

    def __post_init__(self) -> None:
        """Reject non-finite forces: an operating point is always a real state."""
        for name in ('braking_front_n', 'braking_rear_n', 'front_driveline_torque_nm'):
            if not math.isfinite(getattr(self, name)):
                raise OperatingPointError(f'{name} must be finite, got {getattr(self, name)}')

    @property
    def total_n(self) -> float:
        """B_f + B_r = -m x'' (first of Eqs. 7, 16, 24; Eq. 34 for traction), N."""
        return self.braking_front_n + self.braking_rear_n


def pitching_driveline_torque(params: TractorParams, forces: AxleForces) -> float:
    """M_f' as it acts on the body: zero for a suspended rigid axle (end of Section 5)."""
    if params.suspension_type == 'rigid_axle':
        return 0.0
    return forces.front_driveline_torque_nm


def beta_from_alpha(alpha: float) -> float:
    """alpha/(1 + alpha), bounded form of Eq. (22); 1 for alpha = inf, +-inf at alpha = -1."""
    if math.isinf(alpha):
        return 1.0
    if alpha == -1.0:
        return -math.inf
    return alpha / (1.0 + alpha)


def alpha_from_beta(beta: float) -> float:
    """Inverse of :func:`beta_from_alpha`: alpha = beta/(1 - beta); inf at beta = 1."""
    if math.isinf(beta):
        return -1.0
    if beta == 1.0:
        return math.inf
    return beta / (1.0 - beta)


def forces_from_ratio(params: TractorParams, total_braking_n: float, bf_over_br: float,
                      alpha: float) -> AxleForces:
    """
    Operating point from B_f + B_r, the ratio B_f/B_r (may be inf) and alpha (may be inf).

    alpha = -1 means M_f' = -M_brk, hence tau M_f = 0 and B_f = 0 (Section 3.2); the ratio must
    then be 0. At that point M_f' is not fixed by alpha and the ratio alone, so it is set to
    0 (the limit of alpha -> -1 with M_brk -> 0).
    """
    if math.isnan(total_braking_n) or math.isnan(bf_over_br) or math.isnan(alpha):
        raise OperatingPointError('total force, B_f/B_r and alpha must be numbers, not NaN')
    if math.isinf(bf_over_br):
        b_f, b_r = total_braking_n, 0.0
    elif bf_over_br == -1.0:
        raise OperatingPointError('B_f/B_r = -1 means B_f + B_r = 0: no deceleration to '
                                  'split; give the forces instead')
    else:
        b_f = total_braking_n * bf_over_br / (1.0 + bf_over_br)
        b_r = total_braking_n - b_f
    beta = beta_from_alpha(alpha)
    if math.isinf(beta):
        if b_f != 0.0:
            raise OperatingPointError(
                f'alpha = -1 requires B_f = 0 (Section 3.2: M_f\' = -M_brk leaves no front '
                f'force), got B_f/B_r = {bf_over_br}')
        return AxleForces(0.0, b_r, 0.0)
    m_f_prime = params.front_hub_ratio * params.front_wheel_radius_m * beta * b_f
    return AxleForces(b_f, b_r, m_f_prime)


def forces_4x2(params: TractorParams, total_braking_n: float) -> AxleForces:
    """
    Statically determined force split of a 4x2 tractor (Section 3.1).

    B_f/B_r follows the brake torque ratio (``front_to_rear_force_ratio_4x2``); brakes on the
    hubs give alpha = 0 (Eq. 10), brakes on the body alpha -> inf (Eq. 18), rear brakes only
    B_f = 0. In traction only the rear axle drives, T_f = 0 (Eq. 37).
    """
    if total_braking_n < 0.0 or params.brake_location == 'rear':
        return AxleForces(0.0, total_braking_n, 0.0)
    ratio = params.front_to_rear_force_ratio_4x2
    alpha = math.inf if params.brake_location == 'body' else 0.0
    return forces_from_ratio(params, total_braking_n, ratio, alpha)


def total_force_from_decel(params: TractorParams, accel_g: float) -> float:
    """B_f + B_r = -m x'' for a longitudinal acceleration given in g (negative braking)."""
    return -params.body().mass_kg * accel_g * GRAVITY_M_S2


@dataclass(frozen=True)
class AntiDiveLine:
    """
    The 100 % line at one operating point, in homogeneous and slope/offset form.

    The line is ``a h_sf + b l_sf + c = 0`` with ``a = B_f``, ``b = -(h/l)(B_f + B_r)`` and
    ``c = -M_f'`` (M_f' as it pitches the body). Derived quantities, evaluated at the
    configured pole distance l_sf and actual pole height h_sf:

    - ``gamma_deg``: slope angle of Eq. (27), in (-90, 90], 90 where B_f = 0.
    - ``h0_m``: vertical shift of Eq. (27), +-inf where B_f = 0 and M_f' != 0.
    - ``hsf_100_m``: pole height for 100 % at l_sf (Eqs. 10, 18, 26, 28, 36), +-inf where the
      line is vertical elsewhere.
    - ``anti_dive_pct``: share of the pitch moment (B_f + B_r) h that the suspension reaction
      cancels, 100 (B_f h_sf - M_f') l / ((B_f + B_r) h l_sf); 100 on the line, 0 for a pole
      at height h_0, > 100 above the 100 % line in braking. The steady pitch is
      (1 - pct/100) (B_f + B_r) h / (k_f l^2).
      Also the anti-lift percentage in traction (same formula, Eq. 35).
    """

    braking_front_n: float
    braking_rear_n: float
    pitching_driveline_torque_nm: float
    cg_height_m: float
    wheelbase_m: float
    pole_distance_m: float
    pole_height_m: float
    hub_ratio_times_radius_m: float

    @property
    def coefficients(self) -> tuple[float, float, float]:
        """Return (a, b, c) of ``a h_sf + b l_sf + c = 0``."""
        b_total = self.braking_front_n + self.braking_rear_n
        return (self.braking_front_n, -self.cg_height_m / self.wheelbase_m * b_total,
                -self.pitching_driveline_torque_nm)

    def residual_nm(self, pole_distance_m: float, pole_height_m: float) -> float:
        """``B_f h_sf - (h/l)(B_f + B_r) l_sf - M_f'``: zero on the line, N m."""
        a, b, c = self.coefficients
        return a * pole_height_m + b * pole_distance_m + c

    def quantities(self) -> LineQuantities:
        """Every derived quantity in one pass (:func:`line_quantities`)."""
        return line_quantities(self.braking_front_n, self.braking_rear_n,
                               self.pitching_driveline_torque_nm, self.cg_height_m,
                               self.wheelbase_m, self.pole_distance_m, self.pole_height_m,
                               self.hub_ratio_times_radius_m)

    @property
    def front_share(self) -> Optional[float]:
        """B_f/(B_f + B_r); None without any longitudinal force."""
        return self.quantities().front_share

    @property
    def bf_over_br(self) -> Optional[float]:
        """B_f/B_r; signed inf when B_r = 0, None when both vanish."""
        return self.quantities().bf_over_br

    @property
    def beta(self) -> Optional[float]:
        """alpha/(1 + alpha) = M_f'/(tau R_f B_f) = h_0/(tau R_f) (Eq. 22)."""
        return self.quantities().beta

    @property
    def alpha(self) -> Optional[float]:
        """Driveline torque ratio alpha = M_f'/M_brk of Eq. (21); inf without hub braking."""
        return self.quantities().alpha

    @property
    def gamma_deg(self) -> Optional[float]:
        """Slope angle gamma of Eq. (27), deg; None when there is no force at all."""
        return self.quantities().gamma_deg

    @property
    def h0_m(self) -> Optional[float]:
        """Vertical shift h_0 = M_f'/B_f of Eq. (27), m."""
        return self.quantities().h0_m

    @property
    def hsf_100_m(self) -> Optional[float]:
        """h_sf on the 100 % line at the configured l_sf (Eq. 28), m."""
        return self.quantities().hsf_100_m

    @property
    def anti_dive_pct(self) -> Optional[float]:
        """Anti-dive (braking) or anti-lift (traction) percentage of the actual pole."""
        return self.quantities().anti_dive_pct


class LineQuantities(NamedTuple):
    """The derived quantities of an :class:`AntiDiveLine` (None: 0/0, see its docstring)."""

    front_share: Optional[float]
    bf_over_br: Optional[float]
    alpha: Optional[float]
    beta: Optional[float]
    gamma_deg: Optional[float]
    h0_m: Optional[float]
    hsf_100_m: Optional[float]
    anti_dive_pct: Optional[float]


def line_quantities(braking_front_n: float, braking_rear_n: float,
                    pitching_driveline_torque_nm: float, cg_height_m: float,
                    wheelbase_m: float, pole_distance_m: float, pole_height_m: float,
                    hub_ratio_times_radius_m: float) -> LineQuantities:
    """
    Return the derived quantities of the 100 % line (arguments: :class:`AntiDiveLine`'s fields).

    B_f/(B_f + B_r); B_f/B_r; alpha = M_f'/M_brk (Eq. 21) through beta = M_f'/(tau R_f B_f)
    (Eq. 22); gamma and h_0 of Eq. (27); h_sf on the 100 % line at l_sf (Eqs. 10, 18, 26,
    28, 36); the anti-dive percentage of the actual pole. Positional and free of objects, as
    the estimator evaluates it at every tick.
    """
    b_f = braking_front_n
    total = b_f + braking_rear_n
    # The homogeneous line a h_sf + b l_sf + c = 0 with a = B_f, c = -M_f'.
    b = -cg_height_m / wheelbase_m * total
    m_f = pitching_driveline_torque_nm
    beta = _ratio(m_f, hub_ratio_times_radius_m * b_f)
    if b_f != 0.0:
        gamma: Optional[float] = math.degrees(math.atan(-b / b_f))
    else:
        gamma = None if b == 0.0 else 90.0
    return LineQuantities(
        front_share=None if total == 0.0 else b_f / total,
        bf_over_br=_ratio(b_f, braking_rear_n),
        alpha=None if beta is None else alpha_from_beta(beta),
        beta=beta,
        gamma_deg=gamma,
        h0_m=_ratio(m_f, b_f),
        hsf_100_m=_ratio(-(b * pole_distance_m - m_f), b_f),
        anti_dive_pct=_ratio(100.0 * (b_f * pole_height_m - m_f), -b * pole_distance_m))


def _ratio(num: float, den: float) -> Optional[float]:
    """num/den with signed inf for x/0 and None for 0/0."""
    if den != 0.0:
        return num / den
    if num == 0.0:
        return None
    return math.copysign(math.inf, num)


def anti_dive_line(params: TractorParams, forces: AxleForces, *,
                   pole_height_m: Optional[float] = None) -> AntiDiveLine:
    """
    Compute the 100 % line of ``forces`` for ``params`` (Eqs. 10-11, 18-19, 26-28, 36-38).

    ``pole_height_m`` overrides the configured actual pole height for ``anti_dive_pct``.
    """
    body = params.body()
    return AntiDiveLine(
        braking_front_n=forces.braking_front_n,
        braking_rear_n=forces.braking_rear_n,
        pitching_driveline_torque_nm=pitching_driveline_torque(params, forces),
        cg_height_m=body.cg_height_m,
        wheelbase_m=params.wheelbase_m,
        pole_distance_m=params.pole_distance_m,
        pole_height_m=params.pole_height_m if pole_height_m is None else pole_height_m,
        hub_ratio_times_radius_m=params.front_hub_ratio * params.front_wheel_radius_m,
    )
