"""PropertyFilter: NEES/NIS consistency over Monte Carlo runs, partial updates, switch handling."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.filters.consistency import assert_nees_consistent, check_nees, nees
from terrainest.filters.properties import PropertyFilter, gaussian_mixture_moments

NAMES = ("log_stiffness", "damping", "roughness")
Q_STD = np.array([0.05, 0.02, 0.1])
R_TRUE = np.array([[0.04, 0.01, 0.0], [0.01, 0.09, 0.0], [0.0, 0.0, 0.25]])


def _monte_carlo(R_filter, n_runs=60, T=40, seed=0):
    rng = np.random.default_rng(seed)
    dt = 1.5
    m0, s0 = np.array([8.0, 0.3, 1.0]), np.array([0.5, 0.2, 0.4])
    Lr = np.linalg.cholesky(R_TRUE)
    nees_v = np.empty((n_runs, T))
    nis_v = np.empty((n_runs, T))
    for r in range(n_runs):
        f = PropertyFilter(NAMES, process_std=Q_STD, dt=dt, initial_mean=m0, initial_std=s0)
        x = m0 + s0 * rng.standard_normal(3)
        for t in range(T):
            x = x + Q_STD * np.sqrt(dt) * rng.standard_normal(3)
            z = x + Lr @ rng.standard_normal(3)
            f.step(z, R_filter)
            nees_v[r, t] = nees(x - f.mean, f.cov)
            nis_v[r, t] = f.last_nis
    return nees_v, nis_v


def test_nees_and_nis_inside_chi2_bands_with_correct_noise():
    nees_v, nis_v = _monte_carlo(R_TRUE)
    res = assert_nees_consistent(nees_v, 3, min_fraction=0.85)
    assert res.overall_mean == pytest.approx(3.0, rel=0.1)
    assert_nees_consistent(nis_v, 3, min_fraction=0.85)


def test_misspecified_measurement_noise_is_detected():
    nees_v, _ = _monte_carlo(R_TRUE / 10.0, n_runs=30, T=20, seed=1)
    res = check_nees(nees_v, 3)
    assert not res.passed and res.overall_mean > 3.0


def test_partial_measurement_equals_reduced_kalman_update():
    f = PropertyFilter(NAMES, initial_mean=[1.0, 2.0, 3.0], initial_std=[1.0, 2.0, 0.5])
    P = np.array([[1.0, 0.3, 0.1], [0.3, 4.0, 0.2], [0.1, 0.2, 0.25]])
    f.reset([1.0, 2.0, 3.0], P)
    z = np.array([1.5, np.nan, 2.0])
    R = np.diag([0.5, 9.0, 0.1])
    f.update(z, R)
    H = np.array([[1.0, 0, 0], [0, 0, 1.0]])
    Rm = np.diag([0.5, 0.1])
    S = H @ P @ H.T + Rm
    K = P @ H.T @ np.linalg.inv(S)
    m = np.array([1.0, 2.0, 3.0]) + K @ (z[[0, 2]] - H @ [1.0, 2.0, 3.0])
    np.testing.assert_allclose(f.mean, m, atol=1e-12)
    np.testing.assert_allclose(f.cov, (np.eye(3) - K @ H) @ P, atol=1e-12)
    assert f.last_dof == 2
    before = f.mean
    f.update([np.nan] * 3, R)
    np.testing.assert_array_equal(f.mean, before)


def test_switch_reset_inflate_and_mix():
    f = PropertyFilter(("a", "b"), process_std=0.0, initial_std=1.0)
    for _ in range(5):
        f.step([1.0, -1.0], 0.1)
    small = f.std.copy()
    f.inflate(4.0)
    np.testing.assert_allclose(f.std, 2 * small)
    f.reset([5.0, 5.0], np.eye(2) * 2.0)
    np.testing.assert_allclose(f.mean, [5.0, 5.0])
    np.testing.assert_allclose(f.std, np.sqrt(2.0))
    m, P = gaussian_mixture_moments([0.25, 0.75], [[0.0, 0.0], [4.0, 0.0]], [np.eye(2), np.eye(2)])
    np.testing.assert_allclose(m, [3.0, 0.0])
    np.testing.assert_allclose(P, [[1.0 + 0.25 * 9 + 0.75 * 1, 0.0], [0.0, 1.0]])
    f.mix([0.25, 0.75], [[0.0, 0.0], [4.0, 0.0]], [np.eye(2), np.eye(2)])
    np.testing.assert_allclose(f.mean, m)
    assert f.as_dict()["a"][0] == pytest.approx(3.0)


def test_property_filter_errors():
    with pytest.raises(ValueError, match="names"):
        PropertyFilter(["a", "a"])
    with pytest.raises(ValueError, match="process_std"):
        PropertyFilter(["a"], process_std=-1.0)
    f = PropertyFilter(["a", "b"])
    with pytest.raises(ValueError, match="one value per property"):
        f.update([1.0], 1.0)
    with pytest.raises(ValueError, match="positive definite"):
        f.update([1.0, 2.0], [[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(ValueError, match="R"):
        f.step([1.0, 2.0])
    with pytest.raises(ValueError, match="factor"):
        f.inflate(0.5)
