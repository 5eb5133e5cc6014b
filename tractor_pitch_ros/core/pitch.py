"""
Pitch of the body: the moment about the rear axle, steady state, transient and tyres.

With the front suspension spring-damper of Eq. (6) and the body rotating about the rear axle
centre O (Eq. 1), Eqs. (9), (17), (25) and (35) are all one equation::

    J phi'' + r_f l^2 phi' + k_f l^2 phi = Q
    Q = (B_f + B_r) h - (l / l_sf) (B_f h_sf - M_f')

phi is positive nose down (braking dive); B_f, B_r, M_f' carry the paper's braking-positive
signs (see :mod:`tractor_pitch_ros.core.antidive`); M_f' counts 0 for a suspended rigid axle.
The steady pitch is Q / (k_f l^2). Tyre compliance adds, by superposition (Section 6, Eq. 39),

    phi_tyres = (B_f + B_r) h / (2 k_tf l_f^2 + 2 k_tr l_r^2)

(= m |x''| h / (...) nose down in braking), as Table 4 adds its columns.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from tractor_pitch_ros.core.antidive import AxleForces, pitching_driveline_torque
from tractor_pitch_ros.core.errors import OperatingPointError
from tractor_pitch_ros.core.params import TractorParams


def pitch_moment_nm(params: TractorParams, forces: AxleForces, *,
                    pole_height_m: Optional[float] = None) -> float:
    """
    Pitch moment Q about the rear axle O driving Eq. (25), N m (positive nose down).

    ``pole_height_m`` overrides the configured actual pole height h_sf.
    """
    body = params.body()
    h_sf = params.pole_height_m if pole_height_m is None else pole_height_m
    m_f_prime = pitching_driveline_torque(params, forces)
    return (forces.total_n * body.cg_height_m - params.wheelbase_m / params.pole_distance_m
            * (forces.braking_front_n * h_sf - m_f_prime))


def pitch_stiffness_nm_per_rad(params: TractorParams) -> float:
    """k_f l^2, the pitch stiffness of the front suspension about O (Eqs. 6, 9), N m/rad."""
    return params.front_suspension_stiffness_n_m * params.wheelbase_m ** 2


def steady_pitch_rad(params: TractorParams, forces: AxleForces, *,
                     pole_height_m: Optional[float] = None) -> float:
    """Steady suspension pitch Q/(k_f l^2) of Eqs. (9), (17), (25), (35), rad."""
    return (pitch_moment_nm(params, forces, pole_height_m=pole_height_m)
            / pitch_stiffness_nm_per_rad(params))


def tyre_pitch_rad(params: TractorParams, total_braking_n: float) -> float:
    """Body pitch from the tyres' radial deflection, Eq. (39), rad (+ nose down in braking)."""
    body = params.body()
    stiffness = 2.0 * (params.front_tyre_stiffness_n_m * body.cg_to_front_axle_m ** 2
                       + params.rear_tyre_stiffness_n_m * body.cg_to_rear_axle_m ** 2)
    return total_braking_n * body.cg_height_m / stiffness


def predicted_pitch_rad(params: TractorParams, forces: AxleForces) -> float:
    """Steady total pitch: suspension (Eq. 25) plus tyres (Eq. 39), as in Table 4, rad."""
    return steady_pitch_rad(params, forces) + tyre_pitch_rad(params, forces.total_n)


def cancelling_front_force_n(params: TractorParams, forces: AxleForces) -> float:
    """
    Front suspension force that cancels Q: Q / l, N (positive lifts the body's front).

    An actuator between the front wheel centre and the body acts with the arm l about O, as
    the spring-damper force F_f does in Eq. (2); this is the feedforward of an active
    suspension that holds the body level.
    """
    return pitch_moment_nm(params, forces) / params.wheelbase_m


class PitchDynamics:
    r"""
    Transient suspension pitch, exactly discretised (not Euler).

    State x = [phi, phi'] of J phi'' + r_f l^2 phi' + k_f l^2 phi = Q (Eq. 25)::

        x' = A x + B Q,   A = [[0, 1], [-k_f l^2 / J, -r_f l^2 / J]],   B = [0, 1/J]

    Between samples Q is taken piecewise linear (first-order hold), which the matrix
    exponential of the augmented system [[A, B, 0], [0, 0, 1], [0, 0, 0]] integrates exactly:
    for a Q history sampled densely enough the result is the ODE's solution, and a constant Q
    reaches Q/(k_f l^2) with the damped natural frequency of the suspension.
    """

    def __init__(self, params: TractorParams) -> None:
        """Set up the continuous model of ``params`` (body inertia with any implement)."""
        inertia = params.body().pitch_inertia_kg_m2
        l2 = params.wheelbase_m ** 2
        self._a = np.array([[0.0, 1.0],
                            [-params.front_suspension_stiffness_n_m * l2 / inertia,
                             -params.front_suspension_damping_n_s_m * l2 / inertia]])
        self._b = np.array([0.0, 1.0 / inertia])
        self._cache: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.state = np.zeros(2)
        self._last_q: Optional[float] = None

    def discretise(self, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Phi, Gamma_0, Gamma_1): x_{k+1} = Phi x_k + Gamma_0 Q_k + Gamma_1 (Q_{k+1} - Q_k)."""
        if not dt_s > 0.0 or not math.isfinite(dt_s):
            raise OperatingPointError(f'time step must be positive and finite, got {dt_s} s')
        key = round(dt_s, 12)
        cached = self._cache.get(key)
        if cached is None:
            # Imported here: scipy.linalg costs 0.17 s, more than ``tractor-pitch line`` may.
            from scipy.linalg import expm
            m = np.zeros((4, 4))
            m[:2, :2] = self._a * dt_s
            m[:2, 2] = self._b * dt_s
            m[2, 3] = 1.0
            e = expm(m)
            cached = (e[:2, :2], e[:2, 2], e[:2, 3])
            if len(self._cache) < 64:
                self._cache[key] = cached
        return cached

    def reset(self, phi_rad: float = 0.0, phi_rate_rad_s: float = 0.0,
              q_nm: Optional[float] = None) -> None:
        """
        Restart from ``phi_rad``, ``phi_rate_rad_s``.

        ``q_nm`` is the moment at that instant (None: the first step holds its own moment).
        """
        self.state = np.array([phi_rad, phi_rate_rad_s])
        self._last_q = q_nm

    def step(self, q_nm: float, dt_s: float) -> float:
        """Advance by ``dt_s`` to the moment ``q_nm`` (linear from the previous one); phi, rad."""
        q_prev = q_nm if self._last_q is None else self._last_q
        phi, gamma0, gamma1 = self.discretise(dt_s)
        self.state = phi @ self.state + gamma0 * q_prev + gamma1 * (q_nm - q_prev)
        self._last_q = q_nm
        return float(self.state[0])

    def simulate(self, t_s: ArrayLike, q_nm: ArrayLike, *, phi0_rad: float = 0.0,
                 rate0_rad_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Pitch and pitch rate at the instants ``t_s`` for the moment history ``q_nm``."""
        t = np.asarray(t_s, dtype=float)
        q = np.asarray(q_nm, dtype=float)
        if t.ndim != 1 or t.shape != q.shape:
            raise OperatingPointError(f't_s and q_nm must be 1-D of equal length, got shapes '
                                      f'{t.shape} and {q.shape}')
        if t.size > 1 and not np.all(np.diff(t) > 0.0):
            raise OperatingPointError('t_s must be strictly increasing')
        if not np.all(np.isfinite(q)):
            raise OperatingPointError('q_nm must be finite')
        out = np.empty((t.size, 2))
        if t.size == 0:
            return out[:, 0], out[:, 1]
        self.reset(phi0_rad, rate0_rad_s, float(q[0]))
        out[0] = self.state
        for k in range(1, t.size):
            self.step(float(q[k]), float(t[k] - t[k - 1]))
            out[k] = self.state
        return out[:, 0], out[:, 1]
