"""Eigen-features (seed B eqs. 1-3) and the logistic readout (eqs. 4-5)."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.evaluation.seed_b import panel, synthetic_whisker_recordings
from terrainest.models.eigen import (
    EigenFeatureClassifier,
    eigen_features,
    n_eigen_features,
)
from terrainest.persistence import load_model, save_model

TERRAINS6 = ("cobblestone", "brick", "grass", "sand", "floor", "carpet")


def reference_features(window: np.ndarray) -> np.ndarray:
    """Independent computation: numpy.cov + general numpy.linalg.eig, same conventions."""
    C = np.cov(window)  # rows are variables, ddof=1
    vals, vecs = np.linalg.eig(C)
    vals, vecs = vals.real, vecs.real
    order = np.argsort(-vals)
    vals, vecs = vals[order], vecs[:, order]
    for k in range(vecs.shape[1]):
        v = vecs[:, k]
        j = int(np.argmax(np.abs(v)))
        if v[j] < 0:
            vecs[:, k] = -v
    return np.concatenate([vecs.T.ravel(), vals])


@pytest.fixture(scope="module")
def data():
    train = synthetic_whisker_recordings(TERRAINS6, duration=90.0, random_state=11)
    test = synthetic_whisker_recordings(TERRAINS6, duration=60.0, random_state=12)
    return panel(train), panel(test)


def test_matches_independent_computation():
    rng = np.random.default_rng(0)
    for _ in range(20):
        A = rng.standard_normal((3, 3))
        window = A @ rng.standard_normal((3, 150)) + rng.normal(2.5, 0.1, size=(3, 1))
        np.testing.assert_allclose(eigen_features(window), reference_features(window),
                                   rtol=1e-9, atol=1e-10)


def test_panel_equals_single_windows_and_reconstructs_covariance():
    rng = np.random.default_rng(1)
    X = rng.standard_normal((7, 3, 60)) * np.array([1.0, 2.0, 0.5])[None, :, None]
    F = eigen_features(X)
    assert F.shape == (7, 12)
    for k in range(7):
        np.testing.assert_array_equal(F[k], eigen_features(X[k]))
        V = F[k, :9].reshape(3, 3).T  # columns = eigenvectors
        np.testing.assert_allclose(V @ np.diag(F[k, 9:]) @ V.T, np.cov(X[k]), atol=1e-12)
        np.testing.assert_allclose(V.T @ V, np.eye(3), atol=1e-12)
        assert np.all(np.diff(F[k, 9:]) <= 0)


def test_offset_and_sign_of_signal_do_not_change_features():
    rng = np.random.default_rng(2)
    window = rng.standard_normal((3, 150))
    f = eigen_features(window)
    np.testing.assert_allclose(eigen_features(window + np.array([[2.5], [-1.0], [40.0]])), f,
                               rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(eigen_features(-window), f, rtol=1e-12, atol=1e-12)


def test_sign_rule_largest_component_positive():
    rng = np.random.default_rng(3)
    F = eigen_features(rng.standard_normal((50, 3, 40)))
    V = F[:, :9].reshape(50, 3, 3)  # (window, eigenvector, component)
    idx = np.argmax(np.abs(V), axis=2)
    assert np.all(np.take_along_axis(V, idx[..., None], axis=2) > 0)


def test_constant_window_is_finite_and_canonical():
    f = eigen_features(np.full((3, 150), 2.5))
    assert np.all(np.isfinite(f))
    np.testing.assert_array_equal(f[:9], np.eye(3).ravel())
    np.testing.assert_array_equal(f[9:], np.zeros(3))


@pytest.mark.parametrize("kind", ["rank1", "two_equal", "one_constant"])
def test_rank_deficient_windows_are_finite_and_deterministic(kind):
    rng = np.random.default_rng(4)
    s = rng.standard_normal(150)
    if kind == "rank1":
        window = np.stack([s, 2 * s, -0.5 * s])
    elif kind == "two_equal":
        window = np.stack([s, s, rng.standard_normal(150)])
    else:
        window = np.stack([s, rng.standard_normal(150), np.full(150, 1.0)])
    f = eigen_features(window)
    assert np.all(np.isfinite(f))
    V = f[:9].reshape(3, 3).T
    np.testing.assert_allclose(V.T @ V, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(V @ np.diag(f[9:]) @ V.T, np.cov(window), atol=1e-9)
    # the same window in a panel with others, and rotated-noise-free copies, give the same result
    X = np.stack([rng.standard_normal((3, 150)), window, window + 3.0])
    F = eigen_features(X)
    np.testing.assert_allclose(F[1], f, atol=1e-12)
    np.testing.assert_allclose(F[2], f, atol=1e-9)


def test_rank1_null_space_is_canonical():
    # For a rank-1 window with direction u, the null-space basis is Gram-Schmidt of the projected
    # unit vectors, whatever LAPACK returns.
    s = np.linspace(-1, 1, 100)
    u = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    f = eigen_features(np.outer(u, s))
    P = np.eye(3) - np.outer(u, u)
    b1 = P[:, 0] / np.linalg.norm(P[:, 0])
    v2 = P[:, 1] - (b1 @ P[:, 1]) * b1
    b2 = v2 / np.linalg.norm(v2)
    for got, want in ((f[3:6], b1), (f[6:9], b2)):
        want = want * np.sign(want[np.argmax(np.abs(want))])
        np.testing.assert_allclose(got, want, atol=1e-9)


def test_other_channel_counts():
    rng = np.random.default_rng(5)
    for c in (1, 2, 4):
        X = rng.standard_normal((3, c, 30))
        F = eigen_features(X)
        assert F.shape == (3, n_eigen_features(c)) == (3, c * c + c)
        np.testing.assert_allclose(F[0], reference_features(X[0].reshape(c, -1)) if c > 1
                                   else np.array([1.0, np.var(X[0, 0], ddof=1)]), atol=1e-10)


def test_nan_samples_are_omitted_and_all_nan_is_flagged():
    rng = np.random.default_rng(6)
    window = rng.standard_normal((3, 150))
    lossy = window.copy()
    lossy[1, 10:30] = np.nan
    keep = np.ones(150, bool)
    keep[10:30] = False
    np.testing.assert_allclose(eigen_features(lossy), eigen_features(window[:, keep]), atol=1e-12)
    assert np.all(np.isnan(eigen_features(np.full((3, 150), np.nan))))
    with pytest.raises(ValueError, match="NaN"):
        eigen_features(lossy, nan_policy="raise")


@pytest.mark.parametrize("bad, match", [
    (np.zeros(10), "dimension"),
    (np.zeros((2, 3, 4, 5)), "dimension"),
    (np.full((3, 5), np.inf), "infinite"),
    (np.zeros((0, 3, 5)), "empty"),
])
def test_bad_windows_raise(bad, match):
    with pytest.raises(ValueError, match=match):
        eigen_features(bad)


def test_bad_options_raise():
    with pytest.raises(ValueError, match="nan_policy"):
        eigen_features(np.zeros((3, 5)), nan_policy="ignore")
    with pytest.raises(ValueError, match="ddof"):
        eigen_features(np.zeros((3, 5)), ddof=-1)


def test_classifier_accuracy_and_probabilities(data):
    (X, y), (Xt, yt) = data
    clf = EigenFeatureClassifier(random_state=0).fit(X, y)
    assert clf.classes_.tolist() == sorted(TERRAINS6)
    assert clf.coef_.shape == (6, 12) and clf.intercept_.shape == (6,)
    acc = np.mean(clf.predict(Xt) == yt)
    assert acc > 0.9, acc
    P = clf.predict_proba(Xt)
    np.testing.assert_allclose(P.sum(axis=1), 1.0)
    np.testing.assert_array_equal(clf.classes_[P.argmax(axis=1)], clf.predict(Xt))
    # probabilities agree with scikit-learn's own predict_proba on the standardised features
    from sklearn.linear_model import LogisticRegression
    Z = (clf.transform(X) - clf.feature_mean_) / clf.feature_scale_
    ref = LogisticRegression(max_iter=1000).fit(Z, y)
    Zt = (clf.transform(Xt) - clf.feature_mean_) / clf.feature_scale_
    np.testing.assert_allclose(P, ref.predict_proba(Zt), atol=1e-6)


def test_binary_readout_is_the_sigmoid_of_eq4(data):
    (X, y), _ = data
    keep = np.isin(y, ["floor", "sand"])
    clf = EigenFeatureClassifier().fit(X[keep], y[keep])
    Z = (clf.transform(X[keep]) - clf.feature_mean_) / clf.feature_scale_
    alpha = Z @ (clf.coef_[1] - clf.coef_[0]) + (clf.intercept_[1] - clf.intercept_[0])
    np.testing.assert_allclose(clf.predict_proba(X[keep])[:, 1], 1 / (1 + np.exp(-alpha)), rtol=1e-10)


def test_classifier_model_file_round_trip(data, tmp_path):
    (X, y), (Xt, _) = data
    clf = EigenFeatureClassifier(C=0.5, log_eigenvalues=True).fit(X, y)
    clone = load_model(save_model(clf, tmp_path / "eigen.npz"))
    assert type(clone) is EigenFeatureClassifier and clone.get_params() == clf.get_params()
    np.testing.assert_array_equal(clone.classes_, clf.classes_)
    np.testing.assert_array_equal(clone.predict(Xt), clf.predict(Xt))
    np.testing.assert_array_equal(clone.predict_proba(Xt), clf.predict_proba(Xt))
    np.testing.assert_array_equal(clone.log_likelihoods(Xt), clf.log_likelihoods(Xt))


def test_classifier_bad_inputs(data):
    (X, y), _ = data
    with pytest.raises(ValueError, match="not fitted"):
        EigenFeatureClassifier().predict(X)
    with pytest.raises(ValueError, match="one label per window"):
        EigenFeatureClassifier().fit(X, y[:-1])
    with pytest.raises(ValueError, match="reserved"):
        EigenFeatureClassifier().fit(X, np.where(y == "floor", "new", y))
    with pytest.raises(ValueError, match="empty labels"):
        EigenFeatureClassifier().fit(X, np.where(y == "floor", "", y))
    with pytest.raises(ValueError, match="C must be"):
        EigenFeatureClassifier(C=0).fit(X, y)
    with pytest.raises(ValueError, match="at least two"):
        EigenFeatureClassifier().fit(X[y == "floor"], y[y == "floor"])
    clf = EigenFeatureClassifier().fit(X, y)
    with pytest.raises(ValueError, match="channel"):
        clf.predict(X[:, :2])
    with pytest.raises(ValueError, match="dimension"):
        clf.predict(X[0])
    lossy = X[:3].copy()
    lossy[1] = np.nan
    assert clf.predict(lossy)[1] == ""
    assert np.all(np.isnan(clf.predict_proba(lossy)[1]))


def test_same_seed_same_model(data):
    (X, y), _ = data
    a = EigenFeatureClassifier(random_state=3).fit(X, y)
    b = EigenFeatureClassifier(random_state=3).fit(X, y)
    np.testing.assert_array_equal(a.coef_, b.coef_)


def test_log_eigenvalues_option():
    rng = np.random.default_rng(7)
    X = rng.standard_normal((4, 3, 50))
    F = eigen_features(X)
    G = eigen_features(X, log_eigenvalues=True)
    np.testing.assert_array_equal(G[:, :9], F[:, :9])
    np.testing.assert_allclose(G[:, 9:], np.log(F[:, 9:] + 1e-12))
    assert np.all(np.isfinite(eigen_features(np.ones((3, 20)), log_eigenvalues=True)))
    with pytest.raises(ValueError, match="eigenvalue_floor"):
        eigen_features(X, log_eigenvalues=True, eigenvalue_floor=0.0)


def test_non_string_labels_and_bad_arrays_raise(data):
    (X, y), _ = data
    with pytest.raises(ValueError, match="terrain names"):
        EigenFeatureClassifier().fit(X, np.arange(X.shape[0]))
    with pytest.raises(ValueError, match="numeric"):
        eigen_features([[1.0, 2.0], [3.0]])
    with pytest.raises(TypeError):
        eigen_features("window")
    from sklearn.exceptions import NotFittedError
    with pytest.raises(NotFittedError):
        EigenFeatureClassifier().predict_proba(X)
