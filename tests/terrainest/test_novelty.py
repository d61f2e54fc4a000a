"""Mahalanobis novelty detection (seed B eqs. 6-7, section V-A)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from terrainest.evaluation.seed_b import panel, synthetic_whisker_recordings
from terrainest.models.eigen import eigen_features
from terrainest.models.novelty import (
    TRUST_FACTOR,
    NoveltyDetector,
    class_gaussians,
    mahalanobis,
    new_log_level,
    novelty_decision,
    novelty_score,
    regularised_covariance,
    trust_bound,
)
from terrainest.persistence import load_model, save_model

KNOWN = ("brick", "grass", "sand", "floor", "carpet")
NEW = "cobblestone"


@pytest.fixture(scope="module")
def data():
    train = synthetic_whisker_recordings(KNOWN + (NEW,), duration=120.0, random_state=21)
    test = synthetic_whisker_recordings(KNOWN + (NEW,), duration=90.0, random_state=22)
    X, y = panel(train, KNOWN)
    Xk, yk = panel(test, KNOWN)
    Xn, _ = panel(test, [NEW])
    return X, y, Xk, yk, Xn


@pytest.fixture(scope="module")
def detector(data):
    X, y, *_ = data
    return NoveltyDetector(m_disc=8.0, rule="distance", distance="mahalanobis", random_state=0).fit(X, y)


def test_held_out_class_detected_and_known_accepted(detector, data):
    _, _, Xk, yk, Xn = data
    new_rate = np.mean(detector.predict(Xn) == -1)
    known_rate = np.mean(detector.predict(Xk) == 1)
    assert new_rate > 0.8, new_rate
    assert known_rate > 0.9, known_rate
    terr = detector.predict_terrain(Xk)
    assert np.mean(terr == yk) > 0.85


def test_decision_function_sign_matches_predict(detector, data):
    _, _, Xk, _, Xn = data
    X = np.concatenate([Xk, Xn])
    value = detector.decision_function(X)
    np.testing.assert_array_equal(detector.predict(X), np.where(value < 0, -1, 1))
    np.testing.assert_allclose(value, detector.score_samples(X) - detector.offset_)
    assert detector.offset_ == -8.0


def test_distances_match_independent_computation(detector, data):
    X, y, Xk, *_ = data
    F = eigen_features(X, log_eigenvalues=True)
    Z = (F - F.mean(axis=0)) / F.std(axis=0)
    Zt = (eigen_features(Xk[:20], log_eigenvalues=True) - F.mean(axis=0)) / F.std(axis=0)
    D = detector.distances(Xk[:20])
    for k, c in enumerate(detector.classes_):
        cov = regularised_covariance(Z[y == c], ridge=detector.ridge)
        diff = Zt - Z[y == c].mean(axis=0)
        ref = np.sqrt(np.einsum("ni,ij,nj->n", diff, np.linalg.inv(cov), diff))
        np.testing.assert_allclose(D[:, k], ref, rtol=1e-6)
    np.testing.assert_allclose(detector.score_samples(Xk[:20]), -D.min(axis=1))
    squared = NoveltyDetector(m_disc=64.0, rule="distance", random_state=0).fit(X, y)
    np.testing.assert_allclose(squared.distances(Xk[:20]), D)  # eq. 6 either way
    np.testing.assert_allclose(squared.score_samples(Xk[:20]), -D.min(axis=1) ** 2)


def test_squared_scale_is_the_mahalanobis_scale_squared(detector, data):
    X, y, Xk, _, Xn = data
    Xa = np.concatenate([Xk, Xn])
    for rule in ("distance", "seed"):
        a = NoveltyDetector(m_disc=8.0, m_trust=10.0, rule=rule, distance="mahalanobis",
                            random_state=0).fit(X, y)
        b = NoveltyDetector(m_disc=64.0, m_trust=100.0, rule=rule, random_state=0).fit(X, y)
        np.testing.assert_array_equal(a.predict(Xa), b.predict(Xa))
        np.testing.assert_array_equal(a.predict_terrain(Xa), b.predict_terrain(Xa))
        np.testing.assert_allclose(a.log_likelihoods(Xa), b.log_likelihoods(Xa))
        assert a.radius_ == b.radius_ == 8.0
        assert a.new_tail_probability_ == b.new_tail_probability_
    assert NoveltyDetector().fit(X, y).m_trust_ == pytest.approx(TRUST_FACTOR * 17.0)
    np.testing.assert_array_equal(novelty_score([2.0, 3.0]), [4.0, 9.0])
    np.testing.assert_array_equal(novelty_score([2.0, 3.0], "mahalanobis"), [2.0, 3.0])


def test_raw_eigenvalue_option(data):
    X, y, Xk, _, _ = data
    det = NoveltyDetector(log_eigenvalues=False).fit(X, y)
    np.testing.assert_array_equal(det.features(Xk[:4]), eigen_features(Xk[:4]))
    np.testing.assert_allclose(NoveltyDetector().fit(X, y).features(Xk[:4])[:, 9:],
                               np.log(eigen_features(Xk[:4])[:, 9:] + 1e-12))


def test_seed_rule_trusts_a_confident_readout():
    value = novelty_decision(np.array([0.9, 0.5, 0.9, 0.5]), np.array([30.0, 30.0, 5.0, 5.0]),
                             m_disc=17.0, p_disc=0.7)
    np.testing.assert_array_equal(value, [0.0, -13.0, 12.0, 12.0])
    value = novelty_decision(np.array([0.9]), np.array([30.0]), m_disc=17.0, p_disc=0.7,
                             rule="distance")
    np.testing.assert_array_equal(value, [-13.0])
    # a confident readout is trusted only up to the trust bound, continuously
    value = novelty_decision(np.full(5, 0.9), np.array([10.0, 17.0, 20.0, 25.0, 30.0]),
                             m_disc=17.0, p_disc=0.7, m_trust=25.0)
    np.testing.assert_array_equal(value, [7.0, 0.0, 0.0, 0.0, -5.0])
    value = novelty_decision(np.full(2, 0.5), np.array([20.0, 30.0]), m_disc=17.0, p_disc=0.7,
                             m_trust=25.0)
    np.testing.assert_array_equal(value, [-3.0, -13.0])
    assert trust_bound(17.0) == pytest.approx(21.25) and trust_bound(17.0, np.inf) == np.inf
    with pytest.raises(ValueError, match="m_trust"):
        trust_bound(17.0, 10.0)


def test_seed_rule_trusts_confident_windows_up_to_the_trust_bound(data):
    X, y, Xk, _, Xn = data
    Xa = np.concatenate([Xk, Xn])
    literal = NoveltyDetector(m_disc=16.0, m_trust=np.inf, random_state=0).fit(X, y)
    confident = literal.readout_.predict_proba(Xa).max(axis=1) > literal.p_disc
    score = literal.distances(Xa).min(axis=1) ** 2
    pred = literal.predict(Xa)
    assert np.all(pred[confident] == 1)  # seed B's literal section V-A
    np.testing.assert_array_equal(pred[~confident], np.where(score[~confident] > 16.0, -1, 1))
    bounded = NoveltyDetector(m_disc=16.0, m_trust=40.0, random_state=0).fit(X, y)
    pred = bounded.predict(Xa)
    np.testing.assert_array_equal(pred[confident], np.where(score[confident] > 40.0, -1, 1))
    np.testing.assert_array_equal(pred[~confident], np.where(score[~confident] > 16.0, -1, 1))
    assert np.any(confident & (score > 40.0))  # the bound matters on this data


def test_regularised_covariance():
    rng = np.random.default_rng(0)
    F = rng.standard_normal((50, 4)) @ np.diag([1.0, 10.0, 0.1, 1.0])
    np.testing.assert_allclose(regularised_covariance(F, shrinkage=0.0, ridge=0.0),
                               np.cov(F, rowvar=False, ddof=0), atol=1e-12)
    full = regularised_covariance(F, shrinkage=1.0, ridge=0.0)
    np.testing.assert_allclose(full, np.diag(F.var(axis=0)), atol=1e-12)
    F[:, 2] = 3.0  # a constant feature stays invertible through the ridge
    cov = regularised_covariance(F)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    with pytest.raises(ValueError, match="shrinkage"):
        regularised_covariance(F, shrinkage=1.5)
    with pytest.raises(ValueError, match="at least 2"):
        regularised_covariance(F[:1])


def test_log_likelihoods_are_gaussian_densities_of_the_raw_features(detector, data):
    _, _, Xk, _, Xn = data
    Xs = np.concatenate([Xk[:5], Xn[:5]])
    L = detector.hypothesis_log_likelihoods(Xs)
    assert L.shape == (10, len(detector.classes_) + 1)
    assert detector.hypotheses[-1] == "new"
    np.testing.assert_array_equal(detector.log_likelihoods(Xs), L[:, :-1])
    F = eigen_features(Xs, log_eigenvalues=True)
    mu, s = detector.readout_.feature_mean_, detector.readout_.feature_scale_
    g = detector.gaussians_
    for k in range(len(detector.classes_)):
        cov = g.covariances[k] * np.outer(s, s)  # the Gaussian in raw feature units
        diff = F - (mu + s * g.means[k])
        _, logdet = np.linalg.slogdet(cov)
        ref = -0.5 * (np.einsum("ni,ni->n", diff, np.linalg.solve(cov, diff.T).T) + logdet
                      + F.shape[1] * np.log(2 * np.pi))
        np.testing.assert_allclose(L[:, k], ref, rtol=1e-8)
    np.testing.assert_allclose(L[:, -1], detector.new_log_level_)
    # the "new" level is the class density at distance m_disc when all classes have equal volume
    eq = class_gaussians(np.random.default_rng(1).standard_normal((40, 3)), np.array(["a"] * 40),
                         np.array(["a"]))
    ref = multivariate_normal(np.zeros(3), eq.covariances[0]).logpdf(
        np.linalg.cholesky(eq.covariances[0]) @ np.array([5.0, 0.0, 0.0]))
    assert new_log_level(eq, 5.0) == pytest.approx(ref)


def test_mahalanobis_helper():
    prec = np.diag([1.0, 0.25])
    np.testing.assert_allclose(mahalanobis(np.array([[3.0, 4.0]]), np.zeros(2), prec), [np.sqrt(13.0)])


def test_unusable_window(detector, data):
    _, _, Xk, _, _ = data
    X = Xk[:3].copy()
    X[1] = np.nan
    assert np.isnan(detector.decision_function(X)[1])
    assert detector.predict(X)[1] == 1
    assert np.all(np.isnan(detector.log_likelihoods(X)[1]))
    assert np.all(np.isnan(detector.hypothesis_log_likelihoods(X)[1]))
    assert np.all(np.isnan(detector.predict_proba(X)[1]))
    assert detector.predict_terrain(X)[1] == ""


def test_model_file_round_trip(detector, data, tmp_path):
    _, _, Xk, _, Xn = data
    clone = load_model(save_model(detector, tmp_path / "novelty.npz"))
    assert type(clone) is NoveltyDetector and clone.get_params() == detector.get_params()
    Xa = np.concatenate([Xk, Xn])
    Xa[::7] = np.nan  # unusable windows
    np.testing.assert_array_equal(clone.decision_function(Xa), detector.decision_function(Xa))
    np.testing.assert_array_equal(clone.predict_terrain(Xa), detector.predict_terrain(Xa))
    np.testing.assert_array_equal(clone.log_likelihoods(Xa), detector.log_likelihoods(Xa))
    np.testing.assert_array_equal(clone.hypothesis_log_likelihoods(Xa),
                                  detector.hypothesis_log_likelihoods(Xa))


@pytest.mark.parametrize("params, match", [
    ({"m_disc": 0.0}, "m_disc"), ({"m_disc": -1.0}, "m_disc"), ({"m_disc": np.inf}, "m_disc"),
    ({"p_disc": 0.0}, "p_disc"), ({"p_disc": 1.0}, "p_disc"), ({"p_disc": 1.5}, "p_disc"),
    ({"rule": "vote"}, "rule"), ({"shrinkage": "oas"}, "shrinkage"), ({"ridge": 0.0}, "ridge"),
    ({"m_disc": "far"}, "m_disc"), ({"p_disc": None}, "p_disc"), ({"shrinkage": 2}, "shrinkage"),
    ({"distance": "cosine"}, "distance"), ({"m_trust": 5.0}, "m_trust"), ({"m_trust": "x"}, "m_trust"),
])
def test_bad_parameters_raise(data, params, match):
    X, y, *_ = data
    with pytest.raises(ValueError, match=match):
        NoveltyDetector(**params).fit(X, y)


def test_bad_inputs_raise(detector, data):
    X, y, *_ = data
    with pytest.raises(ValueError, match="not fitted"):
        NoveltyDetector().predict(X)
    with pytest.raises(ValueError, match="channel"):
        detector.predict(X[:, :2])
    with pytest.raises(ValueError, match="dimension"):
        detector.decision_function(X[0])
    with pytest.raises(ValueError, match="one label per window"):
        NoveltyDetector().fit(X, y[:3])
    lost = X.copy()
    lost[3] = np.nan
    with pytest.raises(ValueError, match="too few complete samples"):
        NoveltyDetector().fit(lost, y)
    one = np.concatenate([np.flatnonzero(y == "floor")[:1], np.flatnonzero(y != "floor")])
    with pytest.raises(ValueError, match="at least 2"):
        NoveltyDetector().fit(X[one], y[one])


def test_m_disc_for_acceptance_is_the_chi_quantile(detector, data):
    from scipy.stats import chi2

    from terrainest.models.novelty import m_disc_for_acceptance
    assert m_disc_for_acceptance(0.99, 12) == pytest.approx(chi2.ppf(0.99, 12))
    assert m_disc_for_acceptance(0.99, 12, distance="mahalanobis") == pytest.approx(
        np.sqrt(chi2.ppf(0.99, 12)))
    rng = np.random.default_rng(3)
    d = np.linalg.norm(rng.standard_normal((20000, 12)), axis=1)
    assert np.mean(d <= m_disc_for_acceptance(0.9, distance="mahalanobis")) == pytest.approx(0.9, abs=0.01)
    assert np.mean(d**2 <= m_disc_for_acceptance(0.9)) == pytest.approx(0.9, abs=0.01)
    # seed B's grid on the squared scale: the 0.85 / 0.97 / 0.996 quantiles of chi-square(12)
    np.testing.assert_allclose(chi2.cdf([17.0, 23.0, 29.0], 12), [0.850, 0.972, 0.996], atol=1e-3)
    with pytest.raises(ValueError, match="acceptance"):
        m_disc_for_acceptance(1.0)
    with pytest.raises(ValueError, match="n_features"):
        m_disc_for_acceptance(0.9, 0)
    with pytest.raises(ValueError, match="distance"):
        m_disc_for_acceptance(0.9, distance="d2")


@pytest.mark.slow
def test_issue_criterion_on_whisker_rig_at_m_disc_17():
    """Issue 6: carpet held out, M_disc = 17: >= 80% of carpet new, <= 20% of known flagged.

    Data as `terrainest.evaluation.seed_b.run(seed=2)`: 300 s per terrain for training and
    150 s for testing, from independent child seeds (seed 0 was used to choose the defaults).
    """
    pytest.importorskip("terrainest.physics.whisker")
    from terrainest._rng import as_generator
    from terrainest.evaluation.seed_b import _simulate
    from terrainest.physics.terrain import SEED_B_TERRAINS
    from terrainest.physics.whisker import WhiskerRig

    g_train, g_test, _, _ = as_generator(2).spawn(4)
    rig = WhiskerRig(speed=0.2)
    train = _simulate(rig, SEED_B_TERRAINS, 300.0, g_train, 1)
    test = _simulate(rig, SEED_B_TERRAINS, 150.0, g_test, 1)
    known = [t for t in train if t != "carpet"]
    det = NoveltyDetector(m_disc=17.0, p_disc=0.7, random_state=0).fit(*panel(train, known))
    assert np.mean(det.predict(panel(test, ["carpet"])[0]) == -1) >= 0.8
    assert np.mean(det.predict(panel(test, known)[0]) == -1) <= 0.2
