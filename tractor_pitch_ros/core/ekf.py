"""
A generic extended Kalman filter with per-row innovation gates; it knows nothing of tractors.

The process model is linear and time invariant, x' = A x + w with white noise w of power
spectral densities ``psd`` (diagonal), discretised exactly over each step (Van Loan's method,
filterpy)::

    x_k+1 = Phi x_k,   P_k+1 = Phi P_k Phi' + Q_d,   Phi = exp(A dt)

The measurement update takes a batch of scalar rows (:class:`Rows`): row i says that the
residual y_i = z_i - h_i(x_prior) is H_i dx plus white noise of variance R_ii. All rows
are linearised at the same prior, so one vector update

    S = H P H' + R,   K = P H' S^-1,   x += K y,   P -= K H P

equals the sequential scalar updates up to second-order terms. Each row is gated on its own
normalised innovation y_i^2 / S_ii against a chi-square quantile; the rows of one ``group``
(one input) that were gated ``max_consecutive`` times in a row are accepted again
(re-synchronisation). Rows of group ``''`` (pseudo-measurements) are never gated.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

import numpy as np
from filterpy.common import van_loan_discretization
from scipy.linalg.lapack import dgesv as _gesv
from scipy.stats import chi2


class Discretiser:
    """
    Van Loan discretisation of x' = A x + w, cached per time step (1 us grid).

    Van Loan's Q_d is linear in the noise intensities, so the noise of the ``switched``
    states is kept apart, per unit PSD: ``Q_d = base + sum_j psd_j unit_j`` lets the caller
    change those intensities without a new matrix exponential.
    """

    def __init__(self, a: np.ndarray, psd: np.ndarray, switched: tuple[int, ...] = ()) -> None:
        """Discretise ``a`` with the diagonal ``psd`` (the ``switched`` entries apart)."""
        self._a = a
        base = psd.copy()
        base[list(switched)] = 0.0
        self._base_g = np.diag(np.sqrt(base))
        self._switched = switched
        self._cache: dict[int, tuple[np.ndarray, np.ndarray, list[np.ndarray]]] = {}

    def __call__(self, dt_s: float) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        """(Phi, Q_base, [Q_d per unit PSD of each switched state]) for ``dt_s``."""
        key = int(round(dt_s * 1e6))
        hit = self._cache.get(key)
        if hit is None:
            dt = key * 1e-6
            phi, q = van_loan_discretization(self._a, self._base_g, dt)
            units = []
            for j in self._switched:
                g = np.zeros_like(self._a)
                g[j, j] = 1.0
                units.append(van_loan_discretization(self._a, g, dt)[1])
            hit = (np.ascontiguousarray(phi), 0.5 * (q + q.T),
                   [0.5 * (u + u.T) for u in units])
            if len(self._cache) < 256:
                self._cache[key] = hit
        return hit


class Transition(NamedTuple):
    """
    Phi of one step, by the rows that differ from the identity's (the states with dynamics).

    A state whose row of A is zero is a random walk: its row of Phi is the identity's, so
    Phi P Phi' needs two thin products instead of two full ones.
    """

    phi: np.ndarray
    dyn_rows: np.ndarray
    phi_dyn: np.ndarray
    phi_dyn_t: np.ndarray

    @classmethod
    def of(cls, phi: np.ndarray, dyn_rows: np.ndarray) -> Transition:
        """Wrap ``phi``, whose rows outside ``dyn_rows`` are the identity's."""
        phi_dyn = np.ascontiguousarray(phi[dyn_rows])
        return cls(phi, dyn_rows, phi_dyn, np.ascontiguousarray(phi_dyn.T))


def dynamic_rows(a: np.ndarray) -> np.ndarray:
    """Return the rows of A that are not zero (their rows of Phi are not the identity's)."""
    return np.flatnonzero(np.any(a != 0.0, axis=1))


class Rows:
    """
    The scalar rows of one update: H as scatter lists, residuals, variances, groups.

    ``add(indices, jacobian, residual, variance, group)`` appends one row; the Jacobian
    entries are d h / d x at ``indices`` (plain Python numbers: the filter assembles one update
    from many small rows, cheaper from lists than from arrays).
    """

    __slots__ = ('at_row', 'at_col', 'entries', 'resid', 'var', 'groups')

    def __init__(self) -> None:
        """Start an empty batch."""
        self.at_row: list[int] = []
        self.at_col: list[int] = []
        self.entries: list[float] = []
        self.resid: list[float] = []
        self.var: list[float] = []
        self.groups: list[str] = []

    def add(self, indices: tuple[int, ...] | list[int], jacobian: list[float], residual: float,
            variance: float, group: str = '') -> int:
        """Append one row; return its number in the batch."""
        i = len(self.resid)
        self.at_row += [i] * len(indices)
        self.at_col += indices
        self.entries += jacobian
        self.resid.append(residual)
        self.var.append(variance)
        self.groups.append(group)
        return i

    def __len__(self) -> int:
        """Return the number of rows."""
        return len(self.resid)


class Update(NamedTuple):
    """What one update did: each row's NIS (before gating), the rows dropped, the total NIS."""

    nis: list[float]
    gated: list[tuple[str, str]]
    nis_sum: float
    dof: int


_EMPTY = Update([], [], 0.0, 0)


class GatedEKF:
    """
    The state x, its covariance P and the gated vector update (see the module docstring).

    ``gate_probability`` is the chi-square (1 dof) quantile of the per-row gate;
    ``max_consecutive`` the number of gated rows of one group after which the next is taken.
    """

    def __init__(self, x: np.ndarray, p: np.ndarray, gate_probability: float,
                 max_consecutive: int, variance_cap: Optional[np.ndarray] = None) -> None:
        """Start at the prior (``x``, ``p``); :meth:`cap` holds variances at ``variance_cap``."""
        self.x = x
        self.P = p
        self.gate = float(chi2.ppf(gate_probability, 1))
        self.max_consecutive = max_consecutive
        self.gated_run: dict[str, int] = {}
        self._cap = variance_cap
        self._cap_limit = None if variance_cap is None else 1.01 * variance_cap

    # ----------------------------------------------------------------- predict
    def predict_mean(self, phi: np.ndarray) -> None:
        """Propagate the mean: x = Phi x."""
        self.x = phi @ self.x

    def predict_covariance(self, step: Transition, q: np.ndarray) -> None:
        """P = Phi P Phi' + Q_d (Phi by its dynamic rows)."""
        dyn = step.dyn_rows
        p = self.P.copy()
        p[dyn] = step.phi_dyn @ self.P
        p[:, dyn] = p @ step.phi_dyn_t
        p += q
        self.P = p

    def add_noise(self, index: int, variance: float) -> None:
        """Add ``variance`` to the diagonal entry ``index`` of P (state-dependent noise)."""
        self.P[index, index] += variance

    def cap(self) -> None:
        """
        Scale the states whose variance exceeds 1.01 ``variance_cap`` back to it.

        Unobservable states then do not grow without bound (their std stays at the prior).
        """
        cap = self._cap
        if cap is None:
            return
        diag = self.P.diagonal()
        over = diag > self._cap_limit
        if over.any():
            scale = np.ones(diag.size)
            scale[over] = np.sqrt(cap[over] / diag[over])
            self.P *= np.outer(scale, scale)

    # ----------------------------------------------------------------- update
    def resync(self, group: str) -> None:
        """Accept the next row of ``group`` whatever its innovation (e.g. a first fix)."""
        self.gated_run[group] = self.max_consecutive

    def update(self, rows: Rows) -> Update:
        """
        One update with every row, each gated on its own innovation.

        A row whose normalised innovation y_i^2 / S_ii exceeds the gate (or is not finite)
        is dropped, reported in ``gated`` as (group, ``'innovation_gate'`` or
        ``'numerical'``), unless its group has been gated ``max_consecutive`` times in a row.
        """
        n_rows = len(rows.resid)
        if not n_rows:
            return _EMPTY
        # H in one scatter (a fancy assignment per row would cost as much as the algebra).
        h = np.zeros((n_rows, self.x.size))
        h[rows.at_row, rows.at_col] = rows.entries
        y = np.array(rows.resid)
        pht = self.P @ h.T
        smat = h @ pht
        smat.flat[::n_rows + 1] += rows.var
        nis = y * y / smat.diagonal()
        groups = rows.groups
        gated: list[tuple[str, str]] = []
        # Nan compares false: a non-finite NIS fails the gate test too.
        if (nis <= self.gate).all():
            for group in set(groups) - {''}:
                self.gated_run[group] = 0
        else:
            keep = self._gate_rows(groups, nis.tolist(), gated)
            if not any(keep):
                return Update(nis.tolist(), gated, 0.0, 0)
            if not all(keep):
                mask = np.array(keep)
                pht = pht[:, mask]
                smat = smat[mask][:, mask]
                y = y[mask]
        # LAPACK's gesv directly, as np.linalg.solve calls it, without its wrapper's
        # checks and dispatch (three times the factorisation's cost at these sizes).
        z, info = _gesv(smat, np.concatenate((pht.T, y[:, None]), axis=1))[2:]
        if info:
            raise np.linalg.LinAlgError('Singular matrix')
        self.x += pht @ z[:, -1]
        self.P -= pht @ z[:, :-1]
        return Update(nis.tolist(), gated, float(y @ z[:, -1]), int(y.size))

    def _gate_rows(self, groups: list[str], nis: list[float], gated: list[tuple[str, str]]
                   ) -> list[bool]:
        """Which rows to keep, in row order, counting the gated ones per group."""
        keep = [True] * len(groups)
        runs = self.gated_run
        for i, group in enumerate(groups):
            if not group:
                continue              # pseudo-measurements are not gated
            value = nis[i]
            if not math.isfinite(value):
                keep[i] = False
                gated.append((group, 'numerical'))
            elif value > self.gate:
                runs[group] = runs.get(group, 0) + 1
                if runs[group] <= self.max_consecutive:
                    keep[i] = False
                    gated.append((group, 'innovation_gate'))
            else:
                runs[group] = 0
        return keep

    # ----------------------------------------------------------------- health
    def symmetrise_and_check(self) -> bool:
        """Symmetrise P; tell whether x is finite and P's diagonal positive."""
        p = self.P
        p += p.T
        p *= 0.5
        # A nan or inf anywhere in x makes its sum non-finite; a nan diagonal fails the min.
        return math.isfinite(self.x.sum()) and p.diagonal().min() > 0.0

    def condition(self) -> float:
        """Condition number of P (inf when it cannot be computed)."""
        try:
            return float(np.linalg.cond(self.P))
        except np.linalg.LinAlgError:
            return math.inf

    def std(self) -> np.ndarray:
        """Return the standard deviations of the state."""
        return np.sqrt(np.maximum(np.diag(self.P), 0.0))

    def restart(self, x: np.ndarray, p: np.ndarray) -> None:
        """Restart at (``x``, ``p``); the gate counters of the groups carry on."""
        self.x = x
        self.P = p
