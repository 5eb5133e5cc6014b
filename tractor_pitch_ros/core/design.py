"""
Suspension design: the front pole A = (l_sf, h_sf) that best serves a duty cycle.

A duty cycle is a weighted list of operating points, each with its own forces B_f, B_r, M_f'
(paper signs, see :mod:`tractor_pitch_ros.core.antidive`) and vehicle (driveline, brakes,
implement). For a pole A the body pitch of point i is Eq. (25) solved for the steady state,
with the 100 % line's homogeneous coefficients (a_i, b_i, c_i) of
:attr:`~tractor_pitch_ros.core.antidive.AntiDiveLine.coefficients`::

    Q_i = (B_f + B_r) h - (l / l_sf)(B_f h_sf - M_f') = -(l / l_sf)(a_i h_sf + b_i l_sf + c_i)
    phi_i(l_sf, h_sf) = g_i Q_i / (k_f l^2) + phi_tyres,i                      (Eqs. 25, 39)

where g_i is 1 for the steady pitch, or the peak of the exact ODE J phi'' + r_f l^2 phi' +
k_f l^2 phi = Q over the steady value for the moment's build-up (:func:`peak_factor`), and
phi_tyres,i is Eq. (39) when the tyres count (0 otherwise). In the coordinates
u = 1/l_sf, v = h_sf/l_sf the pitch is affine::

    phi_i = p_i + q_i u + r_i v,   p_i = phi_tyres,i - g_i b_i/(k_f l),
                                   q_i = -g_i c_i/(k_f l),   r_i = -g_i a_i/(k_f l)

and the map (l_sf, h_sf) -> (u, v) is a perspective map for l_sf > 0: it takes straight lines
to straight lines and polygons to polygons. The objective, the weighted root mean square pitch
over the duty cycle (braking and traction together)::

    J(l_sf, h_sf) = sqrt(sum_i w_i phi_i^2 / sum_i w_i)

is therefore a convex quadratic form in (u, v), minimised exactly over a polygonal region by
:func:`optimal_pole` (the interior minimiser or the best point of an edge). Everything here is
vectorised over poles and points: :func:`pitch_map` and :func:`objective_map` evaluate the
whole pole plane at once. Angles are in rad, lengths in m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tractor_pitch_ros.core.antidive import AxleForces, anti_dive_line
from tractor_pitch_ros.core.errors import OperatingPointError, ParameterError
from tractor_pitch_ros.core.params import TractorParams
from tractor_pitch_ros.core.pitch import PitchDynamics, pitch_stiffness_nm_per_rad, tyre_pitch_rad

Array = NDArray[np.float64]

SENSITIVITY_FACTOR = 1.1
"""The sensitivity reports how far the pole may move for J <= 1.1 J_min (+10 %)."""


@dataclass(frozen=True)
class OperatingPoint:
    """
    One point of a duty cycle: its weight (e.g. hours or seconds spent there), vehicle, forces.

    ``params`` is the tractor as it runs at this point (driveline, brake location, implement);
    its pole is ignored, the design moves it. ``build_up_s`` is the time the pitch moment
    takes to build up (half-cosine), used by the transient objective only.
    """

    name: str
    weight: float
    accel_g: float
    params: TractorParams
    forces: AxleForces
    build_up_s: float = 0.3

    def __post_init__(self) -> None:
        """Refuse a weight that is not a finite number >= 0 and a negative build-up."""
        if not (math.isfinite(self.weight) and self.weight >= 0.0):
            raise OperatingPointError(f'operating point {self.name}: weight must be a finite '
                                      f'number >= 0, got {self.weight}')
        if not (math.isfinite(self.build_up_s) and self.build_up_s >= 0.0):
            raise OperatingPointError(f'operating point {self.name}: build_up_s must be '
                                      f'>= 0 s, got {self.build_up_s}')


@dataclass(frozen=True)
class PitchTerms:
    """
    The duty cycle's pitch in the pole plane: per point, the affine form in (1/l_sf, h_sf/l_sf).

    ``offset_rad``, ``inv_lsf_rad_m`` and ``hsf_over_lsf_rad`` are p_i, q_i (rad m) and r_i
    (rad) of the module docstring, shape (N,); ``weight`` sums to 1. ``line`` holds the
    homogeneous 100 % line coefficients (a_i, b_i, c_i), shape (N, 3), for Eq. (28);
    ``gain`` the factor g_i on each suspension pitch (1, or :func:`peak_factor`).
    """

    offset_rad: Array
    inv_lsf_rad_m: Array
    hsf_over_lsf_rad: Array
    weight: Array
    line: Array
    gain: Array

    def gram(self) -> Array:
        """M = sum_i w_i r_i r_i^T with r_i = (p_i, q_i, r_i): J^2 = x^T M x, x = (1, u, v)."""
        rows = np.stack([self.offset_rad, self.inv_lsf_rad_m, self.hsf_over_lsf_rad], axis=1)
        return (rows * self.weight[:, None]).T @ rows


@lru_cache(maxsize=256)
def _peak_factor(inertia: float, stiffness: float, damping: float, wheelbase: float,
                 build_up_s: float) -> float:
    params = TractorParams(pitch_inertia_kg_m2=inertia, front_suspension_stiffness_n_m=stiffness,
                           front_suspension_damping_n_s_m=damping, wheelbase_m=wheelbase)
    l2 = wheelbase ** 2
    omega = math.sqrt(stiffness * l2 / inertia)
    zeta = damping * l2 / (2.0 * inertia * omega)
    # Slowest decay rate of the pitch mode: the settling takes 12 of its time constants.
    decay = omega * (zeta - math.sqrt(zeta * zeta - 1.0)) if zeta >= 1.0 else zeta * omega
    settle_s = build_up_s + (12.0 / decay if decay > 0.0 else 40.0 * math.pi / omega)
    dt = max(min(2e-3, 0.05 / omega), settle_s / 100_000)
    t = np.arange(0.0, settle_s + dt, dt)
    shape = np.ones_like(t)
    if build_up_s > 0.0:
        ramp = t < build_up_s
        shape[ramp] = 0.5 * (1.0 - np.cos(np.pi * t[ramp] / build_up_s))
    else:
        shape[0] = 0.0
    phi, _ = PitchDynamics(params).simulate(t, shape)
    return float(np.max(phi) * pitch_stiffness_nm_per_rad(params))


def peak_factor(params: TractorParams, build_up_s: float) -> float:
    """
    Peak over steady pitch of J phi'' + r_f l^2 phi' + k_f l^2 phi = Q (Eq. 25), exact ODE.

    Q builds up from 0 to its steady value along a half-cosine of ``build_up_s`` (a step for
    0) and is then held; the factor is max(phi) k_f l^2 / Q, >= 1 for an underdamped pitch
    mode, 1 (reached asymptotically) for an overdamped one. J is the body's with any
    implement. Integrated with :class:`~tractor_pitch_ros.core.pitch.PitchDynamics`.
    """
    body = params.body()
    return _peak_factor(body.pitch_inertia_kg_m2, params.front_suspension_stiffness_n_m,
                        params.front_suspension_damping_n_s_m, params.wheelbase_m,
                        float(build_up_s))


def pitch_terms(points: Sequence[OperatingPoint], *, tyres: bool = False,
                transient: bool = False) -> PitchTerms:
    """
    Affine pitch terms of a duty cycle (module docstring), from the core's line and pitch.

    ``tyres`` adds Eq. (39); ``transient`` scales each point's suspension pitch by its
    :func:`peak_factor`. The points must share the suspension (k_f, l): the design moves
    only the pole.
    """
    if not points:
        raise OperatingPointError('the duty cycle has no operating points')
    total_weight = math.fsum(p.weight for p in points)
    if not total_weight > 0.0:
        raise OperatingPointError('the duty cycle\'s weights sum to 0: give at least one '
                                  'point a positive weight')
    ref = points[0].params
    for point in points:
        if (point.params.front_suspension_stiffness_n_m != ref.front_suspension_stiffness_n_m
                or point.params.wheelbase_m != ref.wheelbase_m):
            raise OperatingPointError(f'operating point {point.name}: every point must have '
                                      f'the same front suspension stiffness and wheelbase')
    # k_f l: Q / (k_f l^2) = -(a h_sf + b l_sf + c) / (k_f l l_sf).
    stiffness_arm = pitch_stiffness_nm_per_rad(ref) / ref.wheelbase_m
    line = np.array([anti_dive_line(p.params, p.forces).coefficients for p in points])
    gain = np.array([peak_factor(p.params, p.build_up_s) if transient else 1.0
                     for p in points])
    tyre = np.array([tyre_pitch_rad(p.params, p.forces.total_n) if tyres else 0.0
                     for p in points])
    scale = -gain / stiffness_arm
    return PitchTerms(offset_rad=tyre + scale * line[:, 1], inv_lsf_rad_m=scale * line[:, 2],
                      hsf_over_lsf_rad=scale * line[:, 0],
                      weight=np.array([p.weight for p in points]) / total_weight, line=line,
                      gain=gain)


def pitch_map(terms: PitchTerms, l_sf_m: ArrayLike, h_sf_m: ArrayLike) -> Array:
    """
    Pitch phi_i of every point at every pole, rad, shape (N,) + broadcast(l_sf, h_sf).shape.

    phi_i = p_i + q_i / l_sf + r_i h_sf / l_sf (module docstring); l_sf must be > 0.
    """
    u = 1.0 / np.asarray(l_sf_m, dtype=float)
    v = np.asarray(h_sf_m, dtype=float) * u
    extra = (1,) * np.broadcast(u, v).ndim
    return (terms.offset_rad.reshape(-1, *extra) + terms.inv_lsf_rad_m.reshape(-1, *extra) * u
            + terms.hsf_over_lsf_rad.reshape(-1, *extra) * v)


def objective_map(terms: PitchTerms, l_sf_m: ArrayLike, h_sf_m: ArrayLike) -> Array:
    """Weighted RMS pitch J = sqrt(sum_i w_i phi_i^2) (weights summing to 1) at every pole, rad."""
    phi = pitch_map(terms, l_sf_m, h_sf_m)
    w = terms.weight.reshape(-1, *(1,) * (phi.ndim - 1))
    return np.sqrt(np.einsum('i...,i...->...', w * phi, phi))


def hsf_100_m(terms: PitchTerms, l_sf_m: ArrayLike) -> Array:
    """
    h_sf on each point's 100 % line at ``l_sf_m`` (Eq. 28): -(b l_sf + c)/a, shape (N,) + l.

    +-inf where the line is vertical (B_f = 0, gamma = 90 deg) and NaN where it is undefined.
    """
    l_sf = np.asarray(l_sf_m, dtype=float)
    extra = (1,) * l_sf.ndim
    a, b, c = (terms.line[:, k].reshape(-1, *extra) for k in range(3))
    with np.errstate(divide='ignore', invalid='ignore'):
        return -(b * l_sf + c) / a


@dataclass(frozen=True)
class Region:
    """
    Where the pole may lie: a closed polygon in (l_sf, h_sf), m, vertices in order.

    A box with min = max in one coordinate is a segment, in both a point; l_sf > 0 throughout
    (the pole lies behind the front contact).
    """

    vertices: Array

    def __post_init__(self) -> None:
        """Validate: at least one vertex, finite, l_sf > 0, a simple (non-crossing) outline."""
        v = self.vertices
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 1:
            raise ParameterError('region: vertices must be [l_sf_m, h_sf_m] pairs')
        if not np.all(np.isfinite(v)):
            raise ParameterError('region: every coordinate must be a finite number')
        if np.any(v[:, 0] <= 0.0):
            raise ParameterError(f'region: l_sf_m must be > 0 everywhere (the pole lies behind '
                                 f'the front wheel centre), got {float(v[:, 0].min()):g} m')
        if _self_intersecting(v):
            raise ParameterError('region: the polygon crosses itself; give its vertices in '
                                 'order around the outline')

    @classmethod
    def box(cls, l_sf_m: tuple[float, float], h_sf_m: tuple[float, float]) -> Region:
        """Box [l_min, l_max] x [h_min, h_max]; min = max fixes that coordinate."""
        (l0, l1), (h0, h1) = l_sf_m, h_sf_m
        for name, (lo, hi) in (('l_sf_m', (l0, l1)), ('h_sf_m', (h0, h1))):
            if not lo <= hi:
                raise ParameterError(f'region: {name} must be [min, max] with min <= max, got '
                                     f'[{lo:g}, {hi:g}]')
        corners = [(l0, h0), (l1, h0), (l1, h1), (l0, h1)]
        unique = list(dict.fromkeys(corners))
        return cls(np.array(unique, dtype=float))

    @classmethod
    def polygon(cls, vertices: ArrayLike) -> Region:
        """Polygon of at least 3 vertices [[l_sf_m, h_sf_m], ...] in order."""
        v = np.asarray(vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
            raise ParameterError('region: polygon needs at least 3 [l_sf_m, h_sf_m] vertices')
        return cls(v)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(l_min, l_max, h_min, h_max), m."""
        v = self.vertices
        return (float(v[:, 0].min()), float(v[:, 0].max()), float(v[:, 1].min()),
                float(v[:, 1].max()))

    @property
    def area_m2(self) -> float:
        """Area enclosed (shoelace formula); 0 for a segment or a point."""
        x, y = self.vertices[:, 0], self.vertices[:, 1]
        return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))

    def edges(self) -> list[tuple[Array, Array]]:
        """Return the edges as (start, end) pairs: one for a segment, none for a point."""
        v = self.vertices
        if len(v) == 1:
            return []
        if len(v) == 2:
            return [(v[0], v[1])]
        return [(v[k], v[(k + 1) % len(v)]) for k in range(len(v))]

    def contains(self, l_sf_m: ArrayLike, h_sf_m: ArrayLike, *, tol_m: float = 1e-9
                 ) -> NDArray[np.bool_]:
        """Inside or on the outline (within ``tol_m``), vectorised (even-odd ray casting)."""
        x = np.asarray(l_sf_m, dtype=float)
        y = np.asarray(h_sf_m, dtype=float)
        x, y = np.broadcast_arrays(x, y)
        on_edge = np.zeros(x.shape, dtype=bool)
        for p0, p1 in self.edges() or [(self.vertices[0], self.vertices[0])]:
            on_edge |= _distance_to_segment(x, y, p0, p1) <= tol_m
        if self.area_m2 == 0.0:
            return on_edge
        inside = np.zeros(x.shape, dtype=bool)
        for (x0, y0), (x1, y1) in self.edges():
            crosses = (y0 > y) != (y1 > y)
            with np.errstate(divide='ignore', invalid='ignore'):
                x_cross = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
            inside ^= crosses & (x < x_cross)
        return inside | on_edge


def _distance_to_segment(x: Array, y: Array, p0: Array, p1: Array) -> Array:
    d = p1 - p0
    length2 = float(d @ d)
    t = (np.zeros_like(x) if length2 == 0.0
         else np.clip(((x - p0[0]) * d[0] + (y - p0[1]) * d[1]) / length2, 0.0, 1.0))
    return np.hypot(x - (p0[0] + t * d[0]), y - (p0[1] + t * d[1]))


def _self_intersecting(v: Array) -> bool:
    """Tell whether two non-adjacent edges of the closed outline cross."""
    n = len(v)
    if n < 4:
        return False

    def orient(a: Array, b: Array, c: Array) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    for i in range(n):
        a, b = v[i], v[(i + 1) % n]
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            c, d = v[j], v[(j + 1) % n]
            if (orient(a, b, c) * orient(a, b, d) < 0.0
                    and orient(c, d, a) * orient(c, d, b) < 0.0):
                return True
    return False


def default_region(params: TractorParams) -> Region:
    """Box l_sf in [0.1 m, l], h_sf in [0, 2 h]: behind the front axle, ahead of the rear one."""
    return Region.box((0.1, params.wheelbase_m), (0.0, 2.0 * params.body().cg_height_m))


def _quadratic_on_segment(gram: Array, x0: Array, x1: Array) -> tuple[float, float, float]:
    """J^2(t) = alpha t^2 + beta t + gamma along x(t) = x0 + t (x1 - x0), x = (1, u, v)."""
    d = x1 - x0
    return float(d @ gram @ d), float(2.0 * x0 @ gram @ d), float(x0 @ gram @ x0)


def _to_uv(l_sf: float, h_sf: float) -> Array:
    return np.array([1.0, 1.0 / l_sf, h_sf / l_sf])


def _to_lh(x: Array) -> tuple[float, float]:
    return 1.0 / float(x[1]), float(x[2]) / float(x[1])


def _nearest_on_segment(p0: Array, p1: Array, target: Array) -> Array:
    d = p1 - p0
    length2 = float(d @ d)
    t = 0.0 if length2 == 0.0 else min(1.0, max(0.0, float((target - p0) @ d) / length2))
    return p0 + t * d


def optimal_pole(terms: PitchTerms, region: Region, near: tuple[float, float]
                 ) -> tuple[float, float]:
    """
    Return the pole of ``region`` minimising J exactly; ties go to the one nearest ``near``.

    J^2 = x^T M x is a convex quadratic in x = (1, 1/l_sf, h_sf/l_sf) (module docstring) and
    region edges are segments in those coordinates too, so the minimum is the unconstrained
    minimiser if it lies inside, else the best point of an edge (a quadratic in the edge
    parameter). Where the minimisers form a line (one point, or all points' lines the same)
    or J does not depend on the pole at all, the candidate nearest ``near`` (the configured
    pole) in (l_sf, h_sf) wins.
    """
    gram = terms.gram()
    target = np.asarray(near, dtype=float)
    candidates: list[Array] = [_to_uv(*vertex) for vertex in region.vertices]
    for p0, p1 in region.edges():
        x0, x1 = _to_uv(*p0), _to_uv(*p1)
        alpha, beta, _ = _quadratic_on_segment(gram, x0, x1)
        if alpha > 1e-12 * (abs(beta) + float(np.trace(gram)) + 1e-300):
            t = min(1.0, max(0.0, -beta / (2.0 * alpha)))
            candidates.append(x0 + t * (x1 - x0))
        # A flat edge (or a flat stretch): also its point nearest the configured pole.
        candidates.append(_to_uv(*_nearest_on_segment(p0, p1, target)))
    if region.area_m2 > 0.0:
        candidates.extend(_interior_minimisers(gram, target))
    values = np.array([float(x @ gram @ x) for x in candidates])
    lh = np.array([_to_lh(x) for x in candidates])
    feasible = region.contains(lh[:, 0], lh[:, 1], tol_m=1e-7)
    values = np.where(feasible, values, np.inf)
    best = float(values.min())
    ties = values <= best + 1e-9 * max(best, float(np.max(np.abs(gram))) * 1e-6)
    distance = np.where(ties, np.hypot(lh[:, 0] - target[0], lh[:, 1] - target[1]), np.inf)
    pick = int(np.argmin(distance))
    return float(lh[pick, 0]), float(lh[pick, 1])


def _interior_minimisers(gram: Array, target: Array) -> list[Array]:
    """Return the unconstrained minimiser (u > 0), or of a line of minimisers the nearest one."""
    h, g = gram[1:, 1:], gram[1:, 0]
    eigval, eigvec = np.linalg.eigh(h)
    scale = max(float(eigval[-1]), 1e-300)
    rank = int(np.sum(eigval > 1e-10 * scale)) if eigval[-1] > 0.0 else 0
    if rank == 2:
        uv = np.linalg.solve(h, -g)
        return [np.array([1.0, uv[0], uv[1]])] if uv[0] > 0.0 else []
    if rank == 0:
        return [_to_uv(*target)]
    # rank 1: J depends on s = n . (u, v) only; minimisers are the line n . (u, v) = s*.
    n = eigvec[:, 1]
    s_star = -float(n @ g) / float(eigval[1])
    # In (l, h): n_u / l + n_v h / l = s*  <=>  n_v h - s* l + n_u = 0, a line in the plane.
    coeff = np.array([-s_star, n[1]])
    norm2 = float(coeff @ coeff)
    if norm2 == 0.0:
        return []
    foot = target - (float(coeff @ target) + n[0]) / norm2 * coeff
    return [_to_uv(*foot)] if foot[0] > 0.0 else []


def _roots_at_level(alpha: float, beta: float, gamma: float, level: float
                    ) -> tuple[float, float]:
    """Roots of alpha t^2 + beta t + gamma = level (alpha >= 0), -inf/+inf when unbounded."""
    if alpha <= 0.0:
        return -math.inf, math.inf
    disc = max(beta * beta - 4.0 * alpha * (gamma - level), 0.0)
    root = math.sqrt(disc)
    return (-beta - root) / (2.0 * alpha), (-beta + root) / (2.0 * alpha)


def sensitivity(terms: PitchTerms, l_sf_m: float, h_sf_m: float,
                factor: float = SENSITIVITY_FACTOR) -> dict[str, tuple[float, float]]:
    """
    How far the pole may move from (l_sf, h_sf) before J exceeds ``factor`` J(l_sf, h_sf).

    Returns the intervals of h_sf at this l_sf and of l_sf at this h_sf, m, on which
    J <= factor J: along either axis J^2 is a quadratic (in h_sf at fixed u = 1/l_sf, in u at
    fixed h_sf), so the interval ends are its roots at the level factor^2 J^2; +-inf where J
    does not grow that way. At J = 0 (a single point's 100 % line) both collapse to the pole.
    """
    gram = terms.gram()
    x = _to_uv(l_sf_m, h_sf_m)
    level = factor ** 2 * float(x @ gram @ x)
    u = 1.0 / l_sf_m
    # Along h_sf: x(t) = (1, u, u h_sf) + t (0, 0, u) with t the change of h_sf.
    alpha, beta, gamma = _quadratic_on_segment(gram, x, x + np.array([0.0, 0.0, u]))
    lo, hi = _roots_at_level(alpha, beta, gamma, level)
    h_range = (h_sf_m + lo, h_sf_m + hi)
    # Along l_sf: x(t) = (1, u, u h_sf) + t (0, 1, h_sf) with t the change of u = 1/l_sf.
    alpha, beta, gamma = _quadratic_on_segment(gram, x, x + np.array([0.0, 1.0, h_sf_m]))
    lo, hi = _roots_at_level(alpha, beta, gamma, level)
    u_lo, u_hi = u + lo, u + hi   # u lies between them, so u_hi > 0
    l_range = (1.0 / u_hi, 1.0 / u_lo if u_lo > 0.0 else math.inf)
    return {'h_sf_m': h_range, 'l_sf_m': l_range}


def grid(region: Region, extra: Sequence[tuple[float, float]] = (), n: int = 200,
         margin: float = 0.15) -> tuple[Array, Array]:
    """Return an n x n grid of poles covering ``region`` and the ``extra`` poles, with a margin."""
    l_min, l_max, h_min, h_max = region.bounds
    pts = np.array([(l_min, h_min), (l_max, h_max), *extra], dtype=float)
    l_lo, l_hi = float(pts[:, 0].min()), float(pts[:, 0].max())
    h_lo, h_hi = float(pts[:, 1].min()), float(pts[:, 1].max())
    dl = max(l_hi - l_lo, 0.2) * margin
    dh = max(h_hi - h_lo, 0.2) * margin
    l_axis = np.linspace(max(l_lo - dl, 0.02), l_hi + dl, n)
    h_axis = np.linspace(h_lo - dh, h_hi + dh, n)
    return np.meshgrid(l_axis, h_axis)
