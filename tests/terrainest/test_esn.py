"""Reservoir construction and the EchoStateClassifier on synthetic force-like signals."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone

from terrainest.models.esn import EchoStateClassifier, fill_missing, lowpass_filter
from terrainest.models.reservoir import (Reservoir, make_reservoir, reservoir_step, run_reservoir,
                                         spectral_radius)
from terrainest.models.rls import weighted_lstsq

AMPS = (1.0, 1.3, 1.6, 1.9)
SHARP = (1, 2, 1, 3)


def walk(n_per, *, length=200, seed=0, amps=AMPS, sharp=SHARP):
    """Stance-phase force pulses (1 s gait at 100 Hz) whose amplitude and shape differ per terrain,
    with gait jitter, step-to-step amplitude variation and sensor noise. Channels: force, motor."""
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
def data():
    Xtr, ytr = walk(30, seed=1)
    Xte, yte = walk(30, seed=2)
    return Xtr[:, :1], ytr, Xte[:, :1], yte


# --------------------------------------------------------------------------- reservoir
def test_sparsity_fractions_are_the_fraction_of_zeros():
    p = make_reservoir(50, 4, input_sparsity=0.2, internal_sparsity=0.5, random_state=0)
    assert np.mean(p.input_weights == 0) == pytest.approx(0.2)  # 80 % of W_in non-zero
    assert np.mean(p.reservoir_weights == 0) == pytest.approx(0.5)  # half of W non-zero
    assert p.input_weights.shape == (50, 4) and p.reservoir_weights.shape == (50, 50)
    assert np.all(np.abs(p.input_weights) <= 1.0)


@pytest.mark.parametrize("rho", [0.5, 0.9, 1.2])
def test_spectral_radius_is_the_true_max_abs_eigenvalue(rho):
    p = make_reservoir(50, 1, spectral_radius=rho, random_state=1)
    W = p.reservoir_weights
    assert not np.allclose(W, W.T)  # non-symmetric, so eigenvalues are complex in general
    assert spectral_radius(W) == pytest.approx(rho, rel=1e-10)
    # independent check by power iteration on W^k
    v = np.ones(50)
    for _ in range(400):
        v = W @ v
        v /= np.linalg.norm(v)
    growth = np.linalg.norm(np.linalg.matrix_power(W, 200) @ v) ** (1 / 200)
    assert growth == pytest.approx(rho, rel=0.05)


def test_reservoir_is_deterministic_and_seed_dependent():
    a = make_reservoir(random_state=7)
    b = make_reservoir(random_state=7)
    c = make_reservoir(random_state=8)
    np.testing.assert_array_equal(a.reservoir_weights, b.reservoir_weights)
    np.testing.assert_array_equal(a.input_weights, b.input_weights)
    assert not np.array_equal(a.reservoir_weights, c.reservoir_weights)


def test_vectorised_run_equals_pure_steps_and_eq1_by_hand():
    p = make_reservoir(20, 2, random_state=0)
    rng = np.random.default_rng(0)
    U = rng.normal(size=(3, 30, 2))
    S = run_reservoir(p, U)
    for i in range(3):
        x = np.zeros(20)
        for t in range(30):
            x = reservoir_step(p, x, U[i, t])
            np.testing.assert_allclose(S[i, t], x, atol=1e-14)
    # eq. 1 by hand for the first step from x = 0: x(1) = lr tanh(W_in u + b0)
    np.testing.assert_allclose(S[0, 0], 0.9 * np.tanh(p.input_weights @ U[0, 0] + 0.001), atol=1e-15)
    holder = Reservoir(p)
    np.testing.assert_allclose(holder.run(U[0]), S[0], atol=1e-14)
    holder.reset()
    assert not holder.state.any()


@pytest.mark.parametrize(
    "kwargs, word",
    [({"spectral_radius": 0.0}, "spectral_radius"), ({"spectral_radius": np.nan}, "spectral_radius"),
     ({"input_sparsity": 1.0}, "input_sparsity"), ({"internal_sparsity": -0.1}, "internal_sparsity"),
     ({"leak_rate": 0.0}, "leak_rate"), ({"bias": np.inf}, "bias"), ({"n_reservoir": 0}, "n_reservoir")],
)
def test_make_reservoir_rejects_bad_parameters(kwargs, word):
    with pytest.raises(ValueError, match=word):
        make_reservoir(**kwargs)


# --------------------------------------------------------------------------- helpers
def test_lowpass_neuron_is_seed_a_recursion():
    Y = np.random.default_rng(0).normal(size=(2, 50, 1))
    out = lowpass_filter(Y, (0.05, 0.95))
    z = Y[:, 0].copy()
    for t in range(1, 50):
        z = 0.95 * z + 0.05 * Y[:, t]
        np.testing.assert_allclose(out[:, t], z, atol=1e-14)


def test_fill_missing_holds_last_value():
    X = np.array([[[np.nan, 1.0, np.nan, np.nan, 4.0], [np.nan] * 5]])
    out = fill_missing(X, np.array([0.0, 7.0]))
    np.testing.assert_array_equal(out[0, 0], [1.0, 1.0, 1.0, 1.0, 4.0])
    np.testing.assert_array_equal(out[0, 1], [7.0] * 5)


# --------------------------------------------------------------------------- classifier
def test_defaults_are_seed_a_table_1_but_readout_and_forgetting():
    p = EchoStateClassifier().get_params()
    assert (p["n_reservoir"], p["leak_rate"], p["bias"], p["input_sparsity"], p["internal_sparsity"],
            p["beta"], tuple(p["lowpass"]), p["solver"]) == (
        50, 0.9, 0.001, 0.2, 0.5, 1e-4, (0.05, 0.95), "rls")
    # one output per terrain and the whole training set (docs/defaults.md)
    assert (p["readout"], p["forgetting"]) == ("onehot", 1.0)


def test_learned_attributes_and_shapes(data):
    Xtr, ytr, Xte, _ = data
    clf = EchoStateClassifier(readout="level", random_state=0).fit(Xtr, ytr)
    assert clf.input_weights_.shape == (50, 1)
    assert clf.reservoir_weights_.shape == (50, 50)
    assert clf.readout_weights_.shape == (1, 50)
    assert clf.classes_.tolist() == sorted(set(ytr))
    # levels evenly spaced in [-1, 1], ordered by the terrains' mean force (AMPS/SHARP order here)
    np.testing.assert_allclose(np.sort(clf.levels_), np.linspace(-1, 1, 4))
    means = [Xtr[ytr == c].mean() for c in clf.classes_]
    assert np.all(np.diff(clf.levels_[np.argsort(means)]) > 0)
    oh = EchoStateClassifier(random_state=0).fit(Xtr, ytr)  # the default readout
    assert oh.readout_weights_.shape == (4, 50)
    P = oh.predict_proba(Xte)
    assert P.shape == (len(Xte), 4)
    np.testing.assert_allclose(P.sum(axis=1), 1.0)
    assert np.array_equal(oh.predict(Xte), oh.classes_[P.argmax(axis=1)])


@pytest.mark.parametrize("readout, solver, floor", [("onehot", "rls", 0.85), ("onehot", "ridge", 0.85),
                                                    ("level", "rls", 0.33), ("level", "ridge", 0.33)])
def test_classifies_synthetic_terrains_above_chance(data, readout, solver, floor):
    Xtr, ytr, Xte, yte = data  # 4 terrains: chance is 0.25
    clf = EchoStateClassifier(readout=readout, solver=solver, random_state=0).fit(Xtr, ytr)
    acc = np.mean(clf.predict(Xte) == yte)
    assert acc >= floor
    proba_acc = np.mean(clf.classes_[clf.predict_proba(Xte).argmax(axis=1)] == yte)
    assert proba_acc > 0.4


def test_ridge_equals_rls_without_forgetting(data):
    Xtr, ytr, _, _ = data
    rls = EchoStateClassifier(readout="level", solver="rls", shuffle=False, random_state=0).fit(Xtr, ytr)
    ridge = EchoStateClassifier(readout="level", solver="ridge", random_state=0).fit(Xtr, ytr)
    np.testing.assert_array_equal(rls.reservoir_weights_, ridge.reservoir_weights_)
    np.testing.assert_allclose(rls.readout_weights_, ridge.readout_weights_, rtol=0,
                               atol=1e-6 * np.abs(ridge.readout_weights_).max())
    # and the batch solution is the closed form on the post-warm-up states
    S = run_reservoir(ridge._params, ((Xtr - ridge.input_mean_[:, None]) / ridge.input_scale_[:, None])
                      .transpose(0, 2, 1))[:, 50:]
    D = np.repeat(ridge.levels_[np.searchsorted(ridge.classes_, ytr)], S.shape[1])[:, None]
    ref = weighted_lstsq(S.reshape(-1, 50), D, beta=1e-4)
    # the states are strongly collinear (condition number ~1e9), hence a tolerance relative to |W|
    np.testing.assert_allclose(ridge.readout_weights_, ref, rtol=0, atol=1e-7 * np.abs(ref).max())


def test_default_readout_weights_the_whole_training_set_equally(data):
    # forgetting 1: the order the samples are presented in does not matter; seed A's 0.99
    # weights the last ~100 samples, so the order changes the readout
    Xtr, ytr, _, _ = data
    def weights(**kw):
        return EchoStateClassifier(random_state=0, **kw).fit(Xtr, ytr).readout_weights_
    W = weights()
    np.testing.assert_allclose(weights(shuffle=False), W, rtol=0, atol=1e-6 * np.abs(W).max())
    W99 = weights(forgetting=0.99)
    assert np.abs(weights(forgetting=0.99, shuffle=False) - W99).max() > 0.1 * np.abs(W99).max()


def test_same_random_state_gives_identical_weights(data):
    Xtr, ytr, Xte, _ = data
    a = EchoStateClassifier(random_state=5).fit(Xtr, ytr)
    b = EchoStateClassifier(random_state=5).fit(Xtr, ytr)
    c = EchoStateClassifier(random_state=6).fit(Xtr, ytr)
    for name in ("input_weights_", "reservoir_weights_", "readout_weights_"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.predict_proba(Xte), b.predict_proba(Xte))
    assert not np.array_equal(a.readout_weights_, c.readout_weights_)
    # refitting the same instance starts afresh
    np.testing.assert_array_equal(a.fit(Xtr, ytr).readout_weights_, b.readout_weights_)
    d = clone(a)
    assert d.get_params() == a.get_params() and not hasattr(d, "classes_")


def test_partial_fit_is_online_and_needs_classes(data):
    Xtr, ytr, Xte, yte = data
    with pytest.raises(ValueError, match="classes"):
        EchoStateClassifier(random_state=0).partial_fit(Xtr, ytr)
    clf = EchoStateClassifier(readout="onehot", random_state=0)
    order = np.random.default_rng(0).permutation(len(ytr))
    for chunk in np.array_split(order, 4):
        clf.partial_fit(Xtr[chunk], ytr[chunk], classes=np.unique(ytr))
    assert np.mean(clf.predict(Xte) == yte) > 0.6
    with pytest.raises(ValueError, match="not in classes"):
        clf.partial_fit(Xtr[:2], np.array(["mud", "mud"]))


def test_keeps_classifying_through_lost_feedback(data):
    Xtr, ytr, Xte, yte = data
    clf = EchoStateClassifier(readout="onehot", random_state=0).fit(Xtr, ytr)
    clean = np.mean(clf.predict(Xte) == yte)
    rng = np.random.default_rng(9)
    Xd = Xte.copy()
    for i in range(len(Xd)):  # one lost stretch of 20 samples (10 %) per window
        s = rng.integers(0, 180)
        Xd[i, 0, s : s + 20] = np.nan
    pred = clf.predict(Xd)
    assert pred.shape == yte.shape and set(pred) <= set(clf.classes_)
    assert np.mean(pred == yte) >= clean - 0.10
    assert np.all(np.isfinite(clf.predict_proba(Xd)))
    # a window with no valid sample carries no measurement: prior, all-NaN likelihood row
    Xd[0] = np.nan
    np.testing.assert_allclose(clf.predict_proba(Xd[:1])[0], clf.class_prior_)
    assert np.all(np.isnan(clf.log_likelihoods(Xd[:2])[0]))
    assert np.all(np.isfinite(clf.log_likelihoods(Xd[:2])[1]))
    assert clf.predict(Xd[:1])[0] == "unknown"


def test_stream_keeps_its_classification_through_a_long_loss_of_feedback(data):
    # Seed A Fig. 4: one continuous stream of terrain_2, feedback lost for 4 whole windows.
    Xtr, ytr, _, _ = data
    clf = EchoStateClassifier(readout="onehot", random_state=0).fit(Xtr, ytr)
    Xs, _ = walk(1, length=2000, seed=11)
    stream = Xs[2][:1].T.copy()  # terrain_2, (2000, 1)
    labels, proba = clf.classify_stream(stream, 200)
    assert labels.shape == (10,) and proba.shape == (10, 4)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    assert np.mean(labels == "terrain_2") >= 0.8
    lost = stream.copy()
    lost[1000:1800] = np.nan  # windows 5-8 wholly lost
    labels_lost, _ = clf.classify_stream(lost, 200)
    assert np.all(labels_lost[5:9] == labels_lost[4])  # the last classification persists
    # per-window prediction, by contrast, has nothing to go on in those windows
    y_raw, y_lp = clf.transform_stream(lost)
    assert y_raw.shape == (2000, 4) and np.all(np.isfinite(y_lp))
    assert np.all(y_lp[1000:1840] == y_lp[999])  # the low-pass neuron holds through the gap
    assert not np.all(y_lp[1840:] == y_lp[999])
    # a stream that starts without feedback has no output until the first observed sample
    y_raw, y_lp = clf.transform_stream(np.where(np.arange(400)[:, None] % 100 < 10, np.nan, 1.0))
    assert np.all(np.isnan(y_lp[:50])) and np.all(np.isfinite(y_lp[50:]))
    late = stream.copy()
    late[:450] = np.nan
    labels_late, proba_late = clf.classify_stream(late, 200)
    assert labels_late[:2].tolist() == ["unknown", "unknown"]
    np.testing.assert_allclose(proba_late[0], clf.class_prior_)
    with pytest.raises(ValueError, match="length"):
        clf.classify_stream(stream, 0)
    with pytest.raises(ValueError, match="signals"):
        clf.classify_stream(stream[:, 0], 200)


def test_fit_rejects_window_without_valid_sample(data):
    Xtr, ytr, _, _ = data
    X = Xtr.copy()
    X[3] = np.nan
    with pytest.raises(ValueError, match="no valid sample"):
        EchoStateClassifier().fit(X, ytr)
    X = Xtr.copy()
    X[3, 0, :150] = np.nan  # partly lost: fine
    EchoStateClassifier(random_state=0).fit(X, ytr)


@pytest.mark.parametrize(
    "kwargs, word",
    [({"readout": "levels"}, "readout"), ({"solver": "sgd"}, "solver"),
     ({"spectral_radius": np.nan}, "spectral_radius"), ({"forgetting": np.inf}, "forgetting"),
     ({"forgetting": 1.2}, "forgetting"), ({"beta": -1.0}, "beta"), ({"leak_rate": np.nan}, "leak_rate"),
     ({"warmup": 1.0}, "warmup"), ({"lowpass": (0.05, 1.5)}, "lowpass"), ({"lowpass": 3}, "lowpass"),
     ({"bias": "x"}, "bias")],
)
def test_bad_parameters_raise_in_fit(data, kwargs, word):
    Xtr, ytr, _, _ = data
    clf = EchoStateClassifier(**kwargs)  # __init__ only stores
    with pytest.raises(ValueError, match=word):
        clf.fit(Xtr, ytr)


def test_bad_inputs(data):
    Xtr, ytr, Xte, _ = data
    with pytest.raises(ValueError, match="dimension"):
        EchoStateClassifier().fit(Xtr[:, 0], ytr)
    with pytest.raises(ValueError, match="not fitted"):
        EchoStateClassifier().predict(Xte)
    clf = EchoStateClassifier(random_state=0).fit(Xtr, ytr)
    with pytest.raises(ValueError, match="channel"):
        clf.predict(np.concatenate([Xte, Xte], axis=1))
    with pytest.raises(ValueError, match="infinite"):
        clf.predict(np.full_like(Xte, np.inf))
    with pytest.raises(ValueError, match="y"):
        EchoStateClassifier().fit(Xtr, ytr[:-1])
    with pytest.raises(ValueError, match="reserved"):
        EchoStateClassifier().fit(Xtr, np.where(ytr == "terrain_0", "unknown", ytr))
    with pytest.raises(ValueError, match="two terrains"):
        EchoStateClassifier().fit(Xtr[:5], ytr[:5])


def test_decision_leaves_out_outputs_driven_by_held_input():
    from terrainest.models.esn import _stale

    m = np.zeros((1, 12), dtype=bool)
    m[0, 5] = True
    np.testing.assert_array_equal(np.flatnonzero(_stale(m, 2)[0]), [5, 6, 7])
    assert EchoStateClassifier()._recovery() == 40


@pytest.mark.slow
def test_seed_a_study_on_hexapod_leg_data():
    # Seed A's claim on simulated data from other seeds than training, with 60 s of training
    # per terrain and 2 s windows: the default ESN gets every terrain right >= 70 % of the
    # time, beats both baselines, and loses at most 10 points to transient feedback loss.
    leg_mod = pytest.importorskip("terrainest.physics.leg")
    from terrainest.models.baselines import MetrologyClassifier, StdDevClassifier
    from terrainest.physics.sensors import inject_faults
    from terrainest.physics.terrain import SEED_A_TERRAINS

    leg = leg_mod.HexapodLeg()

    def panels(seed0, faults=False):
        Xs, ys = [], []
        for i, name in enumerate(SEED_A_TERRAINS):
            rec = leg.simulate(name, duration=60.0, random_state=seed0 + i)
            if faults:
                rec = inject_faults(rec, dropout=0.1, random_state=seed0 + i)
            X, y = rec.select(["foot_force"]).windows(200, 100)
            Xs.append(X)
            ys.append(y)
        return np.concatenate(Xs), np.concatenate(ys)

    Xtr, ytr = panels(100)
    Xte, yte = panels(200)
    Xf, yf = panels(200, faults=True)
    esn = EchoStateClassifier(random_state=0).fit(Xtr, ytr)
    pred = esn.predict(Xte)
    per_terrain = {c: np.mean(pred[yte == c] == c) for c in SEED_A_TERRAINS}
    assert min(per_terrain.values()) >= 0.7, per_terrain
    acc = np.mean(pred == yte)
    for base in (StdDevClassifier(), MetrologyClassifier()):
        assert acc > np.mean(base.fit(Xtr, ytr).predict(Xte) == yte)
    assert np.mean(esn.predict(Xf) == yf) >= acc - 0.10
