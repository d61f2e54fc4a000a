"""The measurement-model contract: every shipped model passes it, and the check can fail."""

from __future__ import annotations

import numpy as np
import pytest

import terrainest
from terrainest.models.contract import MeasurementModel, check_measurement_model
from terrainest.models.eigen import EigenFeatureClassifier


def panel(channels, n_per_class=20, length=100, classes=("brick", "floor", "grass", "sand"), seed=0):
    """Windows of classes that differ in frequency, amplitude and offset."""
    rng = np.random.default_rng(seed)
    t = np.arange(length) / 100.0
    X, y = [], []
    for k, name in enumerate(classes):
        for _ in range(n_per_class):
            base = np.sin(2 * np.pi * (3 + 4 * k) * t + rng.uniform(0, 6))
            mix = (1.0 + 0.2 * rng.normal(size=(channels, 1))) * (0.5 + 0.6 * k)
            X.append(mix * base + rng.normal(scale=0.3, size=(channels, length)) + k)
            y.append(name)
    return np.array(X), np.array(y)


def walk(n_per=15, length=200, seed=0):
    """Motor command (channel 0) and the foot force it produces on each terrain (channel 1)."""
    rng = np.random.default_rng(seed)
    t = np.arange(length) / 100.0
    X, y = [], []
    for k, (a, s) in enumerate(zip((1.0, 1.3, 1.6, 1.9), (1, 2, 1, 3))):
        for _ in range(n_per):
            motor = np.sin(2 * np.pi * t + rng.uniform(0, 2 * np.pi))
            force = a * np.clip(motor, 0, None) ** s + 0.05 * rng.normal(size=length)
            X.append(np.stack([motor, force]))
            y.append(f"terrain_{k}")
    return np.array(X), np.array(y)


MODELS = {
    "esn_onehot": (lambda: terrainest.EchoStateClassifier(readout="onehot", n_reservoir=30,
                                                          random_state=0), lambda: panel(1)),
    "esn_level": (lambda: terrainest.EchoStateClassifier(n_reservoir=30, random_state=0),
                  lambda: panel(1)),
    "eigen": (lambda: terrainest.EigenFeatureClassifier(), lambda: panel(3)),
    "eigen_log": (lambda: terrainest.EigenFeatureClassifier(log_eigenvalues=True, C=10.0),
                  lambda: panel(3)),
    "stddev": (lambda: terrainest.StdDevClassifier(), lambda: panel(1)),
    "metrology": (lambda: terrainest.MetrologyClassifier(), lambda: panel(1)),
    "forward": (lambda: terrainest.ForwardModelDetector(n_reservoir=30, random_state=0), walk),
    "novelty": (lambda: terrainest.NoveltyDetector(), lambda: panel(3)),
    "spectral": (lambda: terrainest.SpectralFeatureClassifier(n_bands=8), lambda: panel(2)),
    "convolution": (lambda: terrainest.ConvolutionFeatureClassifier(n_features=300),
                    lambda: panel(2)),
}


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_shipped_model_keeps_the_contract(name):
    make, data = MODELS[name]
    X, y = data()
    model = make()
    fitted = check_measurement_model(model, X, y)
    assert isinstance(fitted, MeasurementModel)
    assert not hasattr(model, "classes_")  # a clone was fitted


def test_log_likelihoods_are_natural_logs_consistent_with_the_posteriors():
    """For the models whose posterior is Bayes' rule on their likelihoods, softmax(ll + log
    prior) is predict_proba: the likelihoods are natural logs in classes_ order."""
    for name in ("eigen", "stddev", "metrology", "forward", "spectral", "convolution",
                 "esn_onehot"):
        make, data = MODELS[name]
        X, y = data()
        model = make().fit(X, y)
        prior = getattr(model, "class_prior_", None)
        if prior is None:
            prior = model.counts_ / model.counts_.sum()
        lp = model.log_likelihoods(X) + np.log(prior)
        P = np.exp(lp - lp.max(axis=1, keepdims=True))
        np.testing.assert_allclose(P / P.sum(axis=1, keepdims=True), model.predict_proba(X),
                                   atol=1e-9, err_msg=name)


def test_interval_rules_are_the_central_intervals_of_their_densities():
    from scipy import stats

    X, y = panel(1)
    model = terrainest.MetrologyClassifier(confidence=0.9).fit(X, y)
    edge = model.means_[0] + model.half_widths_[0]
    window = np.full((1, 1, 10), edge)
    u, nu = model.combined_uncertainty_[0], model.effective_dof_[0]
    assert stats.t.cdf(model.half_widths_[0] / u, nu) == pytest.approx(0.95)
    assert model.log_likelihoods(window)[0, 0] == pytest.approx(
        stats.t.logpdf(model.half_widths_[0] / u, nu) - np.log(u))
    sd = terrainest.StdDevClassifier().fit(X, y)
    at_mean = np.full((1, 1, 10), sd.means_[2])
    assert sd.log_likelihoods(at_mean)[0, 2] == pytest.approx(-np.log(sd.stds_[2] * np.sqrt(2 * np.pi)))
    assert sd.predict(at_mean)[0] == sd.classes_[2]


# -- the check fails where the contract is broken ----------------------------------------------
class ZeroRows(EigenFeatureClassifier):
    """Says "missing" with a row of zeros."""

    def log_likelihoods(self, X):
        out = super().log_likelihoods(X)
        return np.where(np.isnan(out), 0.0, out)


class Swapped(EigenFeatureClassifier):
    """Columns in reverse order."""

    def log_likelihoods(self, X):
        return super().log_likelihoods(X)[:, ::-1]


class WithNew(EigenFeatureClassifier):
    """An extra "new" column."""

    def log_likelihoods(self, X):
        out = super().log_likelihoods(X)
        return np.concatenate([out, np.zeros((out.shape[0], 1))], axis=1)


class Unnormalised(EigenFeatureClassifier):
    def predict_proba(self, X):
        return 2.0 * super().predict_proba(X)


class NoLikelihoods(terrainest.StdDevClassifier):
    log_likelihoods = None


@pytest.mark.parametrize("cls, match", [
    (ZeroRows, "all-NaN rows.*row of zeros"), (Swapped, "not in classes_ order"),
    (WithNew, r"shape \(80, 5\)"), (Unnormalised, "sum to one"),
])
def test_the_check_reports_a_broken_contract(cls, match):
    X, y = panel(3)
    with pytest.raises(AssertionError, match=match):
        check_measurement_model(cls(), X, y)


def test_the_check_needs_the_protocol_names_and_enough_windows():
    X, y = panel(1)
    with pytest.raises(AssertionError, match="lacks log_likelihoods"):
        check_measurement_model(NoLikelihoods(), X, y)
    with pytest.raises(ValueError, match="at least 4 windows"):
        check_measurement_model(terrainest.StdDevClassifier(), X[:3], y[:3])
