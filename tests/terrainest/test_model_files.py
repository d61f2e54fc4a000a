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


# Derived caches that a class leaves out of its model file and rebuilds in `_restore`.
DERIVED = {"EchoStateClassifier": {"_params"}, "ForwardModelDetector": {"_params"}}


@pytest.mark.parametrize("name, make, channels", CASES, ids=[c[0] for c in CASES])
def test_saved_fields_are_the_fitted_state(name, make, channels):
    """`_SAVED` names exactly what fit leaves on the model, except the derived caches."""
    X, y = panel(channels=channels)
    model = make().fit(X, y)
    saved = set(type(model)._SAVED)
    assert saved - set(vars(model)) == set()  # no misspelt or stale name
    assert set(vars(model)) - saved == DERIVED.get(type(model).__name__, set())


def test_online_training_continues_identically_after_a_round_trip(tmp_path):
    X, y = panel(channels=1)
    model = terrainest.EchoStateClassifier(readout="onehot", random_state=0).fit(X, y)
    back = load_model(save_model(model, tmp_path / "esn.npz"))
    more, ym = panel(channels=1, seed=2, n_per_class=6)
    model.partial_fit(more, ym)
    back.partial_fit(more, ym)
    Xt, _ = panel(channels=1, seed=3, n_per_class=5)
    np.testing.assert_array_equal(back.predict_proba(Xt), model.predict_proba(Xt))
    np.testing.assert_array_equal(back.readout_weights_, model.readout_weights_)


def test_sensor_model_round_trip(tmp_path):
    from terrainest.measurement import SensorModel

    X, y = panel(channels=3, n_per_class=40)
    model = SensorModel(terrainest.EigenFeatureClassifier(log_eigenvalues=True),
                        novelty_calibration_windows=100, random_state=0).fit(X, y)
    back = load_model(save_model(model, tmp_path / "sensor.npz"))
    Xt, _ = panel(channels=3, seed=1, n_per_class=5, classes=("floor", "sand", "carpet"))
    Xt[::3, :, 10:40] = np.nan
    for look_alike in (None, 0.0):
        a, b = model.log_likelihoods(Xt, look_alike=look_alike), back.log_likelihoods(Xt, look_alike=look_alike)
        np.testing.assert_array_equal(b[0], a[0])
        np.testing.assert_array_equal(b[1], a[1])


def _undeclared(cls) -> bool:
    return "_SAVED" not in vars(cls)


def test_semi_supervised_buffer_survives(tmp_path):
    X, y = panel(classes=("floor", "sand", "grass"))
    model = terrainest.SemiSupervisedTerrainClassifier(m_disc=4.0, rule="distance", agree_distance=100.0,
                                                       random_state=0).fit(X, y)
    Xn, _ = panel(classes=("brick",), seed=3, n_per_class=12)
    model.partial_fit(Xn)  # buffered, not yet a class
    assert model.buffer_.shape[0] == 12 and list(model.classes_) == ["floor", "grass", "sand", "new"]
    derived = {"catalogue", "pooled_precision_", "new_log_level_", "m_trust_"}
    assert set(type(model)._SAVED) - set(vars(model)) == set()
    assert set(vars(model)) - set(type(model)._SAVED) == derived
    back = load_model(save_model(model, tmp_path / "semi.npz"))
    np.testing.assert_array_equal(back.buffer_, model.buffer_)
    np.testing.assert_array_equal(back.pending_, model.pending_)
    assert back.pending_buffered_ == model.pending_buffered_
    for name in derived - {"catalogue"}:
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    Xt, _ = panel(classes=("floor", "brick"), seed=4, n_per_class=5)
    np.testing.assert_array_equal(back.predict(Xt), model.predict(Xt))
    np.testing.assert_array_equal(back.predict_proba(Xt), model.predict_proba(Xt))
    np.testing.assert_array_equal(back.distances(Xt), model.distances(Xt))
    # continuing the stream gives the same classes either way
    more, _ = panel(classes=("brick",), seed=5, n_per_class=30)
    model.partial_fit(more)
    back.partial_fit(more)
    assert list(back.classes_) == list(model.classes_) == ["floor", "grass", "sand", "new_1", "new"]
    assert back.events_ == model.events_ and back.properties_ == model.properties_
    np.testing.assert_array_equal(back.predict(Xt), model.predict(Xt))
    np.testing.assert_array_equal(back.predict_proba(Xt), model.predict_proba(Xt))


@pytest.mark.xfail(_undeclared(terrainest.TerrainEstimator), raises=ValueError,
                   reason="TerrainEstimator does not declare _SAVED yet")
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
    est.adopt(est.run({"s": synth([("a", 5.0), ("d", 30.0)], 7)}))
    assert "new_1" in est.classes_
    back = load_model(save_model(est, tmp_path / "est.npz"))
    course = {"s": synth([("d", 10.0), ("b", 10.0)], 9)}
    np.testing.assert_array_equal(back.run(course).probs, est.run(course).probs)
    assert back.classes_ == est.classes_ and back.class_properties_.keys() == est.class_properties_.keys()


@pytest.mark.parametrize("kind", ["observer", "excursion"])
def test_front_end_models_round_trip(tmp_path, kind):
    from terrainest.filters.disturbance import DisturbanceObserver
    from terrainest.filters.excursion import ExcursionDetector

    rng = np.random.default_rng(0)
    t = np.arange(3000) / 100.0
    clean = np.stack([np.sin(2 * np.pi * 2 * t), np.cos(2 * np.pi * 5 * t)], axis=1)
    clean += 0.1 * rng.normal(size=clean.shape)
    if kind == "observer":
        model = DisturbanceObserver(engine="scalar", ml_fit=False).fit(clean)
    else:
        model = ExcursionDetector().fit(clean)
    assert set(vars(model)) - set(type(model)._SAVED) == set()
    back = load_model(save_model(model, tmp_path / f"{kind}.npz"))
    test = clean.copy()
    test[500:520] += 5.0
    test[900:950] = np.nan
    a, b = model.flags(test), back.flags(test)
    for x, z in (zip(a, b) if kind == "observer" else [(a, b)]):  # DisturbanceFlags fields
        np.testing.assert_array_equal(z, x)
