"""save_model / load_model for every estimator: a round trip predicts identically."""

from __future__ import annotations

import numpy as np
import pytest

import terrainest
from terrainest.persistence import load_model, save_model


def panel(n_per_class=24, channels=3, length=100, classes=("floor", "sand", "grass", "brick"), seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(length) / 100.0
    X, y = [], []
    for k, name in enumerate(classes):
        for _ in range(n_per_class):
            base = np.sin(2 * np.pi * (3 + 4 * k) * t + rng.uniform(0, 6))
            mix = rng.normal(size=(channels, 1)) * (0.5 + 0.3 * k)
            X.append(mix * base + rng.normal(scale=0.3, size=(channels, length)) + k)
            y.append(name)
    return np.array(X), np.array(y)


CASES = [
    ("EchoStateClassifier", lambda: terrainest.EchoStateClassifier(readout="onehot", random_state=0), 1),
    ("EchoStateClassifier-level", lambda: terrainest.EchoStateClassifier(random_state=0), 1),
    ("EigenFeatureClassifier", lambda: terrainest.EigenFeatureClassifier(), 3),
    ("NoveltyDetector", lambda: terrainest.NoveltyDetector(m_disc=4.0, rule="distance"), 3),
    ("StdDevClassifier", lambda: terrainest.StdDevClassifier(), 1),
    ("MetrologyClassifier", lambda: terrainest.MetrologyClassifier(), 1),
    ("SpectralFeatureClassifier", lambda: terrainest.SpectralFeatureClassifier(n_bands=8), 2),
    ("ForwardModelDetector", lambda: terrainest.ForwardModelDetector(random_state=0), 2),
]


@pytest.mark.parametrize("name, make, channels", CASES, ids=[c[0] for c in CASES])
def test_round_trip_predicts_identically(tmp_path, name, make, channels):
    X, y = panel(channels=channels)
    model = make().fit(X, y)
    back = load_model(save_model(model, tmp_path / f"{name}.npz"))
    assert type(back) is type(model)
    Xt, _ = panel(channels=channels, seed=1, n_per_class=5)
    np.testing.assert_array_equal(back.predict(Xt), model.predict(Xt))
    for method in ("predict_proba", "score_samples", "log_likelihoods", "decision_function"):
        if hasattr(model, method):
            np.testing.assert_array_equal(getattr(back, method)(Xt), getattr(model, method)(Xt))


def test_semi_supervised_buffer_survives(tmp_path):
    X, y = panel(classes=("floor", "sand", "grass"))
    model = terrainest.SemiSupervisedTerrainClassifier(m_disc=4.0, rule="distance", random_state=0).fit(X, y)
    Xn, _ = panel(classes=("brick",), seed=3, n_per_class=12)
    model.partial_fit(Xn)  # buffered, not yet a class
    back = load_model(save_model(model, tmp_path / "semi.npz"))
    Xt, _ = panel(classes=("floor", "brick"), seed=4, n_per_class=5)
    np.testing.assert_array_equal(back.predict(Xt), model.predict(Xt))
    # continuing the stream gives the same classes either way
    more, _ = panel(classes=("brick",), seed=5, n_per_class=30)
    model.partial_fit(more)
    back.partial_fit(more)
    assert list(back.classes_) == list(model.classes_)
    np.testing.assert_array_equal(back.predict(Xt), model.predict(Xt))


def test_fitted_terrain_estimator_with_created_class(tmp_path):
    from terrainest import Recording
    from terrainest.estimator import TerrainEstimator

    freq = {"a": 4.0, "b": 9.0, "c": 16.0, "d": 27.0}

    def synth(course, seed):
        rng = np.random.default_rng(seed)
        sig, labels = [], []
        for name, seconds in course:
            n = int(seconds * 100)
            tt = np.arange(n) / 100.0
            ph = np.repeat(rng.uniform(0, 6, size=(int(seconds) + 1, 2)), 100, axis=0)[:n]
            sig.append(np.sin(2 * np.pi * freq[name] * tt[:, None] + ph) + rng.normal(size=(n, 2)))
            labels += [name] * n
        sig = np.concatenate(sig)
        return Recording(np.arange(len(sig)) / 100.0, sig, ("x", "y"), labels, sample_rate=100.0)

    est = TerrainEstimator(sensors={"s": terrainest.SpectralFeatureClassifier(n_bands=8)}, window=1.0,
                           min_new_windows=10, retrain_every=5, random_state=0)
    est.fit({"s": [synth([(k, 90.0)], i) for i, k in enumerate("abc")]})
    est.run({"s": synth([("a", 5.0), ("d", 30.0)], 7)})
    assert "new_1" in est.classes_
    back = load_model(save_model(est, tmp_path / "est.npz"))
    course = {"s": synth([("d", 10.0), ("b", 10.0)], 9)}
    np.testing.assert_array_equal(back.run(course).probs, est.run(course).probs)
    assert back.classes_ == est.classes_ and back.class_properties_.keys() == est.class_properties_.keys()
