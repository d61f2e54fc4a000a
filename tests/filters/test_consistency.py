"""Consistency checks: hand-computed values and scikit-learn references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn import metrics

from terrainest.filters.consistency import (
    assert_distribution,
    assert_nees_consistent,
    brier_score,
    check_nees,
    chi2_band,
    expected_calibration_error,
    log_loss,
    nees,
    nis,
)


def test_nees_and_nis_hand_values():
    e = np.array([[1.0, 2.0], [0.0, -3.0]])
    P = np.array([np.diag([1.0, 4.0]), [[2.0, 1.0], [1.0, 2.0]]])
    # row 1: [0, -3] inv([[2,1],[1,2]]) = (1/3)[[2,-1],[-1,2]] -> 9 * 2/3 = 6
    np.testing.assert_allclose(nees(e, P), [2.0, 6.0])
    np.testing.assert_allclose(nis(e, np.eye(2)), [5.0, 9.0])
    assert nees([3.0], [[9.0]]) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="covs"):
        nees(e, np.eye(3))
    with pytest.raises(ValueError, match="non-singular"):
        nees(e, np.zeros((2, 2)))


def test_chi2_band_values():
    lo, hi = chi2_band(1, 1, 0.05)
    assert lo == pytest.approx(0.000982069, rel=1e-5) and hi == pytest.approx(5.023886, rel=1e-6)
    # Bar-Shalom, Li & Kirubarajan (2001), sec. 5.4.2: n = 2, N = 50 runs -> [1.5, 2.6]
    lo, hi = chi2_band(2, 50, 0.05)
    assert lo == pytest.approx(1.5, abs=0.02) and hi == pytest.approx(2.6, abs=0.02)
    with pytest.raises(ValueError, match="alpha"):
        chi2_band(2, 10, 1.5)


def test_check_nees_passes_chi2_and_fails_scaled():
    rng = np.random.default_rng(0)
    v = rng.chisquare(2, size=(40, 200))
    res = check_nees(v, 2)
    assert res.passed and 0.9 <= res.fraction_inside <= 1.0
    assert res.overall_mean == pytest.approx(2.0, abs=0.05)
    assert_nees_consistent(v, 2)
    with pytest.raises(AssertionError, match="overconfident"):
        assert_nees_consistent(2.0 * v, 2)
    with pytest.raises(AssertionError, match="underconfident"):
        assert_nees_consistent(0.5 * v, 2)


def test_expected_calibration_error_hand_example():
    probs = np.array([[0.9, 0.1], [0.8, 0.2], [0.3, 0.7], [0.45, 0.55]])
    y = np.array([0, 1, 1, 0])
    # 10 bins: conf .9 (bin 8, acc 1), .8 (bin 7, acc 0), .7 (bin 6, acc 1), .55 (bin 5, acc 0)
    expected = 0.25 * (abs(1 - 0.9) + abs(0 - 0.8) + abs(1 - 0.7) + abs(0 - 0.55))
    assert expected_calibration_error(probs, y, n_bins=10) == pytest.approx(expected)
    # two bins: (0.5, 1] holds all four: acc 0.5, conf 0.7375
    assert expected_calibration_error(probs, y, n_bins=2) == pytest.approx(abs(0.5 - 0.7375))
    # perfectly calibrated in the limit: sample labels from the probabilities
    rng = np.random.default_rng(1)
    p1 = rng.uniform(0, 1, 20000)
    P = np.column_stack([1 - p1, p1])
    yy = (rng.random(20000) < p1).astype(int)
    assert expected_calibration_error(P, yy) < 0.02


def test_brier_and_log_loss_against_sklearn():
    rng = np.random.default_rng(2)
    P = rng.dirichlet(np.ones(4), size=300)
    y = rng.integers(0, 4, 300)
    assert log_loss(P, y) == pytest.approx(metrics.log_loss(y, P, labels=range(4)), rel=1e-12)
    onehot = np.eye(4)[y]
    assert brier_score(P, y) == pytest.approx(np.mean(np.sum((P - onehot) ** 2, axis=1)))
    P2 = rng.dirichlet(np.ones(2), size=300)
    y2 = rng.integers(0, 2, 300)
    assert brier_score(P2, y2) == pytest.approx(2 * metrics.brier_score_loss(y2, P2[:, 1]), rel=1e-12)
    assert log_loss([[1.0, 0.0]], [1]) == pytest.approx(-math.log(1e-15))
    with pytest.raises(ValueError, match="y_true"):
        brier_score(P, y.astype(float))
    with pytest.raises(ValueError, match="index"):
        log_loss(P, y + 4)


def test_assert_distribution():
    assert_distribution([[0.2, 0.8], [1.0, 0.0]])
    assert_distribution([0.5, 0.5])
    with pytest.raises(AssertionError, match="not finite"):
        assert_distribution([[np.nan, 1.0]])
    with pytest.raises(AssertionError, match="negative"):
        assert_distribution([[1.1, -0.1]])
    with pytest.raises(AssertionError, match="sums to"):
        assert_distribution([[0.5, 0.4]])
    assert_distribution([[0.5, 0.4999]], atol=1e-3)
