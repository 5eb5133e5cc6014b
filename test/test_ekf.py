"""The generic gated EKF on a two-state toy model, against a closed-form Kalman filter."""

import numpy as np
import pytest

from tractor_pitch_ros.core.ekf import Discretiser, GatedEKF, Rows, Transition, dynamic_rows

Q_ACCEL = 0.3
"""PSD of the toy's white acceleration, (m/s^2)^2/s."""
R_POS = 0.05 ** 2
"""Variance of its position measurement, m^2."""


def toy_model() -> tuple[np.ndarray, np.ndarray]:
    """Constant velocity: x = (position, velocity), x' = A x + (0, w)."""
    return np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([0.0, Q_ACCEL])


def closed_form_step(x, p, dt, z):
    """One predict (exact discretisation written out) and one scalar update, by hand."""
    phi = np.array([[1.0, dt], [0.0, 1.0]])
    q = Q_ACCEL * np.array([[dt ** 3 / 3.0, dt ** 2 / 2.0], [dt ** 2 / 2.0, dt]])
    x = phi @ x
    p = phi @ p @ phi.T + q
    h = np.array([1.0, 0.0])
    s = h @ p @ h + R_POS
    k = p @ h / s
    x = x + k * (z - h @ x)
    p = (np.eye(2) - np.outer(k, h)) @ p
    return x, p


def make_filter(**kwargs) -> tuple[GatedEKF, Discretiser, np.ndarray]:
    a, psd = toy_model()
    ekf = GatedEKF(np.zeros(2), np.diag([1.0, 1.0]), 0.99999, 3, **kwargs)
    return ekf, Discretiser(a, psd), dynamic_rows(a)


def ekf_step(ekf, disc, dyn, dt, z):
    phi, q, _ = disc(dt)
    ekf.predict_mean(phi)
    ekf.predict_covariance(Transition.of(phi, dyn), q)
    rows = Rows()
    rows.add((0,), [1.0], z - ekf.x[0], R_POS, 'position')
    return ekf.update(rows)


@pytest.mark.parametrize('dt', [0.002, 0.01, 0.1])
def test_matches_the_closed_form_kalman_filter(dt):
    rng = np.random.default_rng(3)
    ekf, disc, dyn = make_filter()
    x, p = np.zeros(2), np.diag([1.0, 1.0])
    truth = np.array([0.0, 2.0])
    for _ in range(200):
        truth = truth + dt * np.array([truth[1], 0.0])
        z = truth[0] + rng.normal(0.0, R_POS ** 0.5)
        ekf_step(ekf, disc, dyn, dt, z)
        x, p = closed_form_step(x, p, dt, z)
    np.testing.assert_allclose(ekf.x, x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ekf.P, p, rtol=1e-9, atol=1e-15)
    assert ekf.symmetrise_and_check()


def test_vector_update_equals_sequential_scalar_updates_for_linear_rows():
    ekf, disc, dyn = make_filter()
    seq, _, _ = make_filter()
    phi, q, _ = disc(0.5)
    for f in (ekf, seq):          # a correlated prior
        f.predict_covariance(Transition.of(phi, dyn), q)
    assert abs(ekf.P[0, 1]) > 0.1
    measured = ((0, 0.3, R_POS), (1, -0.2, 0.01))
    both = Rows()
    for i, z, var in measured:
        both.add((i,), [1.0], z - ekf.x[i], var, 'row')
    ekf.update(both)
    for i, z, var in measured:
        one = Rows()
        one.add((i,), [1.0], z - seq.x[i], var, 'row')
        seq.update(one)
    np.testing.assert_allclose(ekf.x, seq.x, rtol=1e-12)
    np.testing.assert_allclose(ekf.P, seq.P, rtol=1e-10, atol=1e-15)


def test_gate_drops_an_outlier_then_resynchronises():
    ekf, disc, dyn = make_filter()
    for _ in range(50):
        ekf_step(ekf, disc, dyn, 0.01, 0.0)
    results = [ekf_step(ekf, disc, dyn, 0.01, 10.0) for _ in range(4)]
    assert [r.gated for r in results[:3]] == [[('position', 'innovation_gate')]] * 3
    assert all(r.dof == 0 for r in results[:3])
    # The fourth consecutive outlier is accepted: a real jump re-synchronises the filter.
    assert results[3].gated == [] and results[3].dof == 1
    assert ekf.x[0] > 1.0


def test_pseudo_measurements_are_never_gated_and_resync_takes_the_next_row():
    ekf, _, _ = make_filter()
    rows = Rows()
    rows.add((0,), [1.0], 1e3, 1e-6)               # group '': a pseudo-measurement
    assert ekf.update(rows).gated == []
    ekf.resync('position')
    rows = Rows()
    rows.add((0,), [1.0], -1e3, R_POS, 'position')
    assert ekf.update(rows).dof == 1


def test_non_finite_innovation_is_dropped_as_numerical():
    ekf, _, _ = make_filter()
    rows = Rows()
    rows.add((0,), [1.0], float('nan'), R_POS, 'position')
    rows.add((1,), [1.0], 0.1, R_POS, 'velocity')
    result = ekf.update(rows)
    assert result.gated == [('position', 'numerical')] and result.dof == 1
    assert np.isfinite(ekf.x).all()


def test_cap_holds_unobserved_variances_at_the_cap():
    ekf, disc, dyn = make_filter(variance_cap=np.array([4.0, 4.0]))
    phi, q, _ = disc(1.0)
    for _ in range(20):
        ekf.predict_covariance(Transition.of(phi, dyn), q)
        ekf.cap()
    np.testing.assert_allclose(ekf.P.diagonal(), [4.0, 4.0], rtol=0.0101)
    assert ekf.symmetrise_and_check()
    ekf.x[0] = np.nan
    assert not ekf.symmetrise_and_check()
