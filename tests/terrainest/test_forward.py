"""Forward-model reading of seed A: CTr motor command -> expected foot force, per terrain."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.models.forward import ForwardModelDetector
from terrainest.models.reservoir import run_reservoir


def walk(n_per, *, length=200, seed=0, amps=(1.0, 1.3, 1.6, 1.9), sharp=(1, 2, 1, 3)):
    """Synthetic leg: a CPG-like motor command and the stance force it produces on each terrain
    (amplitude and pulse shape per terrain, gait jitter, sensor noise). Channels: force, motor."""
    rng = np.random.default_rng(seed)
    X, y = [], []
    t = np.arange(length) / 100.0
    for k, (a, s) in enumerate(zip(amps, sharp)):
        for _ in range(n_per):
            motor = np.sin(2 * np.pi * t / (1.0 + 0.03 * rng.normal()) + rng.uniform(0, 2 * np.pi))
            force = a * (1 + 0.05 * rng.normal()) * np.clip(motor, 0, None) ** s
            force = force + 0.05 * rng.normal(size=length)
            X.append(np.stack([force, motor + 0.01 * rng.normal(size=length)]))
            y.append(f"terrain_{k}")
    return np.array(X), np.array(y)


@pytest.fixture(scope="module")
def fitted():
    Xtr, ytr = walk(25, seed=1)
    X = Xtr[:, ::-1]  # channels: ctr_motor, foot_force (the documented default order)
    return ForwardModelDetector(random_state=0).fit(X, ytr), X, ytr


def test_classifies_known_terrains(fitted):
    model, _, _ = fitted
    Xte, yte = walk(25, seed=2)
    Xte = Xte[:, ::-1]
    assert np.mean(model.predict(Xte) == yte) >= 0.9
    ll = model.log_likelihoods(Xte)
    assert ll.shape == (len(Xte), 4) and np.all(np.isfinite(ll))
    P = model.predict_proba(Xte)
    np.testing.assert_allclose(P.sum(axis=1), 1.0)
    assert np.array_equal(model.predict(Xte), model.classes_[P.argmax(axis=1)])


def test_residual_variance_is_training_mean_square_residual(fitted):
    model, X, y = fitted
    # independent recomputation from the learned weights
    u = (X[:, [0]] - model.input_mean_) / model.input_scale_
    S = run_reservoir(model._params, u.transpose(0, 2, 1))[:, 50:]
    f = ((X[:, 1] - model.target_mean_) / model.target_scale_)[:, 50:]
    for k, c in enumerate(model.classes_):
        r = f[y == c] - S[y == c] @ model.readout_weights_[k]
        assert model.residual_variance_[k] == pytest.approx(np.mean(r**2), rel=1e-10)
    # and the log-likelihood is the Gaussian one by hand for the first window
    r = f[0] - S[0] @ model.readout_weights_[0]
    var = model.residual_variance_[0]
    ll = -0.5 * np.sum(r**2 / var + np.log(2 * np.pi * var))
    assert model.log_likelihoods(X[:1])[0, 0] == pytest.approx(ll, rel=1e-10)


def test_new_terrain_scores_on_an_absolute_scale(fitted):
    model, _, _ = fitted
    Xte, _ = walk(10, seed=3)
    Xnew, _ = walk(10, seed=4, amps=(2.8,), sharp=(1,))  # stiffer than anything in training
    known = model.novelty_score(Xte[:, ::-1])
    new = model.novelty_score(Xnew[:, ::-1])
    assert 0.5 < np.median(known) < 2.0  # about 1 on a known terrain
    assert np.median(new) > 5 * np.median(known)
    assert np.mean(model.is_new(Xnew[:, ::-1])) > 0.9
    assert np.mean(model.is_new(Xte[:, ::-1])) < 0.1


def test_lost_samples(fitted):
    model, X, _ = fitted
    Xd = X[:4].copy()
    Xd[0, 1, 100:150] = np.nan  # lost force: fewer residuals
    Xd[1, 0, 100:150] = np.nan  # lost motor command: held
    Xd[2, 1, :] = np.nan  # no force at all: no measurement
    ll = model.log_likelihoods(Xd)
    assert np.all(np.isfinite(ll[[0, 1, 3]]))
    assert np.all(np.isnan(ll[2]))
    assert np.isnan(model.novelty_score(Xd)[2]) and not model.is_new(Xd)[2]
    assert model.predict(Xd)[2] == "unknown" and model.predict(Xd)[0] in model.classes_
    np.testing.assert_allclose(model.predict_proba(Xd)[2], model.class_prior_)
    bad = X.copy()
    bad[0, 1] = np.nan
    with pytest.raises(ValueError, match="no valid"):
        ForwardModelDetector().fit(bad, fitted[2])


def test_deterministic(fitted):
    model, X, y = fitted
    again = ForwardModelDetector(random_state=0).fit(X, y)
    np.testing.assert_array_equal(model.readout_weights_, again.readout_weights_)
    np.testing.assert_array_equal(model.input_weights_, again.input_weights_)


@pytest.mark.parametrize(
    "kwargs, word",
    [({"input_channel": 1, "target_channel": 1}, "differ"), ({"target_channel": 5}, "target_channel"),
     ({"input_channel": -1}, "input_channel"), ({"forgetting": 0.0}, "forgetting"),
     ({"novelty_quantile": 1.0}, "novelty_quantile"), ({"warmup": np.nan}, "warmup"),
     ({"spectral_radius": np.inf}, "spectral_radius"), ({"beta": True}, "beta must be a finite number")],
)
def test_bad_parameters(fitted, kwargs, word):
    _, X, y = fitted
    with pytest.raises(ValueError, match=word):
        ForwardModelDetector(**kwargs).fit(X, y)


def test_bad_inputs(fitted):
    model, X, y = fitted
    with pytest.raises(ValueError, match="not fitted"):
        ForwardModelDetector().log_likelihoods(X)
    with pytest.raises(ValueError, match="channel"):
        model.predict(X[:, :1])
    with pytest.raises(ValueError, match="dimension"):
        model.novelty_score(X[0])
