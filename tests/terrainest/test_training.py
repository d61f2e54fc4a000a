"""What `TerrainEstimator.fit` learns, tested as functions (terrainest.training)."""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin

from terrainest.recording import Recording
from terrainest.training import fit_observers


def _rec(signals, terrain):
    n = signals.shape[0]
    return Recording(t=np.arange(n) / 10.0, signals=signals, labels=np.full(n, terrain),
                     sample_rate=10.0, channels=tuple(f"c{j}" for j in range(signals.shape[1])))


def test_a_terrain_whose_recordings_hold_a_channel_constant_is_judged_by_the_pooled_observer():
    """BorealTC's SANDY_LOAM/02 holds its wheel speeds at one value for the whole run (its
    standard deviation is rounding, 2e-17): that terrain has no dynamics to learn there, and
    the fit must not fail on it."""
    rng = np.random.default_rng(0)
    moving = [_rec(np.column_stack([rng.normal(size=400), 0.3 + 0.05 * rng.normal(size=400)]), "a")
              for _ in range(2)]
    held = _rec(np.column_stack([rng.normal(size=400), np.full(400, -0.05511811)]), "b")
    assert np.std(held.signals[:, 1]) < 1e-15
    observers = fit_observers(moving + [held])
    assert set(observers) == {"", "a"}
    assert np.isfinite(observers[""].process_var_).all()


def test_fit_warns_about_too_little_training_data():
    """Ten seconds per terrain (12 windows) and one recording each: the novelty law and the
    classifier cannot be learnt from that, and fit says so per sensor and terrain."""
    import pytest

    from terrainest.estimator import TerrainEstimator
    from terrainest.models.spectral import SpectralFeatureClassifier
    from terrainest.training import TrainingDataWarning

    rng = np.random.default_rng(1)
    recs = [_rec(rng.normal(scale=scale, size=(100, 2)), k) for k, scale in (("a", 1.0), ("b", 3.0))]
    est = TerrainEstimator(sensors={"x": SpectralFeatureClassifier(n_bands=4)}, disturbance=False,
                           excise=False, random_state=0)
    with pytest.warns(TrainingDataWarning) as caught:
        est.fit({"x": recs})
    text = [str(w.message) for w in caught]
    assert any("'a'" in t and "12 training windows" in t and "100" in t for t in text)
    assert any("one recording of terrain 'b'" in t for t in text)


class _Counting(ClassifierMixin, BaseEstimator):
    """A classifier that remembers how many windows of each class every fit saw."""

    seen: list = []

    def fit(self, X, y):
        self.classes_ = np.unique(y)
        _Counting.seen.append(np.unique(y, return_counts=True)[1].max())
        return self

    def predict_proba(self, X):
        return np.full((len(X), self.classes_.size), 1.0 / self.classes_.size)


def test_held_out_models_are_fitted_on_as_many_windows_as_the_deployed_one():
    """The fusion weights are learnt from held-out models: each must be fitted as the deployed
    model is, on at most `max_per_class` windows of every class (`balanced`), or the weights
    describe another model (and the folds cost far more)."""
    from terrainest.training import _out_of_fold

    rng = np.random.default_rng(0)
    n_rec, per = 8, 30
    X = rng.normal(size=(2 * n_rec * per, 2, 16))
    y = np.repeat(["a", "b"], n_rec * per)
    keys = np.column_stack([np.repeat(np.arange(2 * n_rec), per),
                            np.tile(np.arange(per) * 750, 2 * n_rec)])
    _Counting.seen = []
    oof, labels, kinds = _out_of_fold({"s": _Counting()}, {"s": (X, y, keys)}, ("a", "b"),
                                      "auto", 50, np.random.default_rng(1))
    assert kinds == {"recordings"} and len(_Counting.seen) == 8
    assert max(_Counting.seen) == 50  # 7 recordings x 30 windows of each class held in
    assert len(oof["s"]) == len(y)
    # "b" recorded once: its run is cut into time blocks, "a"'s runs stay whole
    keep = (y == "a") | (keys[:, 0] == n_rec)
    oof, labels, kinds = _out_of_fold({"s": _Counting()}, {"s": (X[keep], y[keep], keys[keep])},
                                      ("a", "b"), "auto", 50, np.random.default_rng(1))
    assert kinds == {"recordings and time blocks"} and len(oof["s"]) == keep.sum()
