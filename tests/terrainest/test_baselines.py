"""Seed A's SD (eqs. 7-8) and metrology (eqs. 9-13) baselines against hand computations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from terrainest.models.baselines import (UNKNOWN, MetrologyClassifier, StdDevClassifier, coverage_factor,
                                         welch_satterthwaite)


def panel(means, length=10, n_channels=2):
    """Windows whose channel 0 is constant at each given mean (channel 1 is a decoy)."""
    X = np.zeros((len(means), n_channels, length))
    X[:, 0, :] = np.asarray(means, dtype=float)[:, None]
    X[:, 1, :] = 100.0
    return X


# a: means 1, 2, 3 -> y = 2, SD = 1;  b: 5, 6, 7 -> y = 6, SD = 1;  c: 2.5, 3, 3.5 -> y = 3, SD = 0.5
TRAIN_MEANS = [1, 2, 3, 5, 6, 7, 2.5, 3, 3.5]
TRAIN_Y = np.array(["a"] * 3 + ["b"] * 3 + ["c"] * 3)


def test_sd_intervals_by_hand():
    clf = StdDevClassifier().fit(panel(TRAIN_MEANS), TRAIN_Y)
    np.testing.assert_allclose(clf.means_, [2, 6, 3])
    np.testing.assert_allclose(clf.stds_, [1, 1, 0.5])  # eq. 8 with n - 1
    np.testing.assert_allclose(clf.half_widths_, [1, 1, 0.5])
    # 1.5: only a's [1, 3];  2.8: a and c -> unknown;  4: none -> unknown;  6.9: b;  3.4: c only? no,
    # 3.4 is outside a (> 3) and inside c's [2.5, 3.5] -> c
    got = clf.predict(panel([1.5, 2.8, 4.0, 6.9, 3.4]))
    assert got.tolist() == ["a", UNKNOWN, UNKNOWN, "b", "c"]
    # NaN samples are ignored in a window's mean; an all-NaN window is unknown
    X = panel([1.5, 6.0])
    X[0, 0, :5] = np.nan
    X[1, 0, :] = np.nan
    assert clf.predict(X).tolist() == ["a", UNKNOWN]


def test_welch_satterthwaite_and_coverage_by_hand():
    # two components: u = (1, 2), dof = (4, 9) -> (1 + 4)^2 / (1/4 + 16/9)
    assert welch_satterthwaite([1.0, 2.0], [4, 9]) == pytest.approx(25 / (0.25 + 16 / 9), rel=1e-14)
    # a type B component with infinite dof adds to u_c but not to the denominator
    assert welch_satterthwaite([1.0, 1.0], [3, np.inf]) == pytest.approx(4 / (1 / 3), rel=1e-14)
    assert welch_satterthwaite([0.0, 1.0], [5, np.inf]) == np.inf
    for nu in (1, 2.5, 10, 60):
        assert coverage_factor(nu) == pytest.approx(stats.t.ppf(0.975, nu), rel=1e-14)
    assert coverage_factor(np.inf) == pytest.approx(1.959963984540054, rel=1e-12)
    assert coverage_factor(3, 0.99) == pytest.approx(stats.t.ppf(0.995, 3), rel=1e-14)
    with pytest.raises(ValueError, match="equal length"):
        welch_satterthwaite([1.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="confidence"):
        coverage_factor(3, 1.5)


def test_metrology_expanded_uncertainty_by_hand():
    clf = MetrologyClassifier().fit(panel(TRAIN_MEANS), TRAIN_Y)
    # terrain a: n = 3, SD = 1: u_A = 1/sqrt(3) (eq. 13); repeatability of one window SD = 1;
    # u_c = sqrt(1/3 + 1) (eq. 12); nu_eff = u_c^4 / ((1/3)^2 / 2 + 1 / 2) = (16/9) / (10/18) = 3.2
    np.testing.assert_allclose(clf.type_a_[0], 1 / np.sqrt(3))
    np.testing.assert_allclose(clf.combined_uncertainty_[0], np.sqrt(4 / 3))
    np.testing.assert_allclose(clf.effective_dof_, [3.2, 3.2, 3.2])
    k = stats.t.ppf(0.975, 3.2)
    np.testing.assert_allclose(clf.coverage_factors_, k)
    np.testing.assert_allclose(clf.half_widths_, k * np.sqrt(4 / 3) * np.array([1, 1, 0.5]))  # U = k u_c
    U = clf.half_widths_
    got = clf.predict(panel([2 - 0.99 * U[0], 6 + 0.99 * U[1], 3.0, 6 - 1.01 * U[1]]))
    # 3.0 lies inside both a's and c's intervals -> unknown; just outside b's -> inside none? it
    # is 6 - 1.01 U_b = 6 - 3.3 = 2.7, which lies in a's and c's intervals -> unknown as well
    assert got.tolist() == ["a", "b", UNKNOWN, UNKNOWN]


def test_metrology_type_b_component():
    a = MetrologyClassifier().fit(panel(TRAIN_MEANS), TRAIN_Y)
    b = MetrologyClassifier(type_b=1.0).fit(panel(TRAIN_MEANS), TRAIN_Y)
    assert np.all(b.combined_uncertainty_ > a.combined_uncertainty_)
    assert np.all(b.effective_dof_ > a.effective_dof_)  # an exactly known part adds dof
    # terrain a with u_B = 1 (infinite dof): nu = (1/3 + 1 + 1)^2 / ((1/3)^2/2 + 1/2) = 9.8, and
    # U = t(9.8) sqrt(7/3), which is *smaller* than without u_B (t(3.2) sqrt(4/3)): with so few
    # windows the coverage factor falls faster than u_c grows.
    assert b.effective_dof_[0] == pytest.approx((7 / 3) ** 2 / (1 / 18 + 1 / 2))
    assert b.half_widths_[0] == pytest.approx(stats.t.ppf(0.975, 9.8) * np.sqrt(7 / 3))
    assert b.half_widths_[0] < a.half_widths_[0]


def test_channel_selection_and_errors():
    X = panel(TRAIN_MEANS)
    X = X[:, ::-1]  # force now in channel 1
    clf = StdDevClassifier(channel=1).fit(X, TRAIN_Y)
    np.testing.assert_allclose(clf.means_, [2, 6, 3])
    with pytest.raises(ValueError, match="channel"):
        StdDevClassifier(channel=2).fit(X, TRAIN_Y)
    with pytest.raises(ValueError, match="at least 2"):
        StdDevClassifier().fit(panel([1, 2, 3]), np.array(["a", "a", "b"]))
    Xn = panel(TRAIN_MEANS)
    Xn[0, 0] = np.nan
    with pytest.raises(ValueError, match="no valid sample"):
        MetrologyClassifier().fit(Xn, TRAIN_Y)
    with pytest.raises(ValueError, match="dimension"):
        StdDevClassifier().fit(panel(TRAIN_MEANS)[:, 0], TRAIN_Y)
    with pytest.raises(ValueError, match="confidence"):
        MetrologyClassifier(confidence=1.0).fit(panel(TRAIN_MEANS), TRAIN_Y)
    with pytest.raises(ValueError, match="type_b"):
        MetrologyClassifier(type_b=-1.0).fit(panel(TRAIN_MEANS), TRAIN_Y)
    with pytest.raises(ValueError, match="n_sd"):
        StdDevClassifier(n_sd=np.nan).fit(panel(TRAIN_MEANS), TRAIN_Y)
    with pytest.raises(ValueError, match="not fitted"):
        StdDevClassifier().predict(panel([1.0]))
    fitted = StdDevClassifier().fit(panel(TRAIN_MEANS), TRAIN_Y)
    with pytest.raises(ValueError, match="channel"):
        fitted.predict(panel([1.0], n_channels=3))
    with pytest.raises(ValueError, match="reserved"):
        StdDevClassifier().fit(panel(TRAIN_MEANS), np.array(["unknown"] * 3 + ["b"] * 6))


def test_noisy_data_overlap_gives_unknown():
    # Two terrains with overlapping window means: some windows must come out "unknown".
    rng = np.random.default_rng(0)
    means = np.concatenate([rng.normal(1.0, 0.3, 40), rng.normal(1.4, 0.3, 40), rng.normal(3.0, 0.3, 40)])
    y = np.repeat(["p", "q", "r"], 40)
    X = panel(means) + 0.05 * rng.normal(size=(120, 2, 10))
    for clf in (StdDevClassifier(), MetrologyClassifier()):
        pred = clf.fit(X, y).predict(X)
        assert np.mean(pred == UNKNOWN) > 0.1
        assert np.mean(pred[y == "r"] == "r") > 0.6  # the isolated terrain is mostly recognised
        assert not np.any((pred != UNKNOWN) & (pred != y) & (y == "r"))
