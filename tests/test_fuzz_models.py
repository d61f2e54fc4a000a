"""Property-based fuzzing of every classifier's fit / predict / partial_fit.

Each classifier is fitted once per module on a small synthetic panel; hypothesis then feeds it
windows of any amplitude (within the range of physical sensor values), lost samples, constant
and empty windows, wrong shapes, wrong channel counts, infinities, bad labels and absurd
parameters. A valid input gives a valid output (shapes, finite distributions, known labels); an
invalid one a ValueError/TypeError whose message names the problem. Bounded, derandomised.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from fuzzing import fuzz_examples, fuzz_settings
from terrainest import (
    EchoStateClassifier,
    EigenFeatureClassifier,
    ConvolutionFeatureClassifier,
    ForwardModelDetector,
    MetrologyClassifier,
    NoveltyDetector,
    SemiSupervisedTerrainClassifier,
    SpectralFeatureClassifier,
    StdDevClassifier,
)

FUZZ = fuzz_settings(30)

C, L = 3, 40  # channels and window length of the training panels

FACTORIES = {
    "esn": lambda: EchoStateClassifier(n_reservoir=20, readout="onehot", random_state=0),
    "esn_level": lambda: EchoStateClassifier(n_reservoir=20, random_state=0),
    "eigen": lambda: EigenFeatureClassifier(random_state=0),
    "stddev": lambda: StdDevClassifier(),
    "metrology": lambda: MetrologyClassifier(),
    "novelty": lambda: NoveltyDetector(random_state=0),
    "semisupervised": lambda: SemiSupervisedTerrainClassifier(random_state=0),
    "spectral": lambda: SpectralFeatureClassifier(n_bands=6),
    "convolution": lambda: ConvolutionFeatureClassifier(n_features=200),
    "forward": lambda: ForwardModelDetector(n_reservoir=20, random_state=0),
}
NAMES = sorted(FACTORIES)
PROBA = {"esn", "esn_level", "eigen", "semisupervised", "spectral", "convolution", "forward"}
#: Models that score a window with no valid sample by filling it (their tests skip such windows).
FILLED = ("spectral", "convolution")
UNDECIDED = {"", "unknown", "new"}


def training_panel(n_per_class=12, seed=0):
    """Three terrains that differ in level, roughness and frequency (all models separate them)."""
    rng = np.random.default_rng(seed)
    y = np.repeat(["floor", "sand", "grass"], n_per_class)
    k = np.searchsorted(["floor", "grass", "sand"], y)  # 0, 2, 1
    s = np.arange(L)
    X = rng.normal(size=(y.size, C, L)) * (0.2 + 0.4 * k)[:, None, None]
    X += np.sin(2 * np.pi * (0.05 + 0.08 * k)[:, None, None] * s) + 2.0 * k[:, None, None]
    X[:, 1] = 0.5 * X[:, 0] + 0.1 * rng.normal(size=(y.size, L))  # a driven second channel
    return X, y


@pytest.fixture(scope="module")
def fitted():
    X, y = training_panel()
    return {name: FACTORIES[name]().fit(X, y) for name in NAMES}, X, y


@st.composite
def panels(draw, n_channels=C, length=L, allow_empty_windows=True, max_exp=30):
    """Windows of any amplitude in 10**[-max_exp, max_exp], with lost samples and odd windows."""
    n = draw(st.integers(1, 6))
    base = draw(hnp.arrays(float, (n, n_channels, length), elements=st.floats(-1.0, 1.0)))
    scale = 10.0 ** draw(st.integers(-max_exp, max_exp))
    offset = draw(st.floats(-1e3, 1e3))
    X = base * scale + offset
    for k in range(n):
        kind = draw(st.sampled_from(["plain", "plain", "constant", "lost", "gappy"]
                                    + (["empty", "dead_channel"] if allow_empty_windows else [])))
        if kind == "constant":
            X[k] = offset
        elif kind == "lost":
            mask = draw(hnp.arrays(bool, (n_channels, length)))
            mask[:, 0] = False
            X[k][mask] = np.nan
        elif kind == "gappy":
            a = draw(st.integers(0, length - 2))
            X[k, :, a:a + draw(st.integers(1, length // 2))] = np.nan
        elif kind == "empty":
            X[k] = np.nan
        elif kind == "dead_channel":
            X[k, draw(st.integers(0, n_channels - 1))] = np.nan
    return X


def check_output(name, model, X, classes):
    n = X.shape[0]
    labels = np.asarray(model.predict(X))
    assert labels.shape == (n,)
    if name == "novelty":
        assert set(labels.tolist()) <= {-1, 1}
        d = model.decision_function(X)
        assert d.shape == (n,)
        usable = ~np.isnan(X).all(axis=(1, 2))
        assert np.all(np.isfinite(d[usable]) | np.isnan(X[usable]).any(axis=(1, 2)))
        return
    assert set(labels.tolist()) <= set(classes) | UNDECIDED, labels
    if name in PROBA:
        P = model.predict_proba(X)
        K = len(model.classes_)
        assert P.shape == (n, K)
        for k, row in enumerate(P):
            if np.isnan(row).all():
                assert np.isnan(X[k]).any(), "a NaN row for a window without lost samples"
                continue
            assert np.all(np.isfinite(row)) and np.all(row >= 0), row
            assert abs(row.sum() - 1.0) < 1e-9


@pytest.mark.parametrize("name", NAMES)
def test_fitted_models_separate_the_training_terrains(fitted, name):
    models, X, y = fitted
    pred = np.asarray(models[name].predict(X))
    if name == "novelty":
        assert np.mean(pred == 1) > 0.8  # the training windows are known
    else:
        assert np.mean(pred == y) > 0.6, (name, pred)


@pytest.mark.parametrize("name", [n for n in NAMES if n not in FILLED])
@FUZZ
@given(X=panels())
def test_predict_on_any_windows_is_valid(fitted, name, X):
    models, _, y = fitted
    check_output(name, models[name], X, np.unique(y))


@pytest.mark.parametrize("name", FILLED)
@FUZZ
@given(X=panels(allow_empty_windows=False))
def test_filling_models_predict_on_any_windows_is_valid(fitted, name, X):
    models, _, y = fitted
    check_output(name, models[name], X, np.unique(y))


@pytest.mark.parametrize("name", NAMES)
@FUZZ
@given(shape=st.sampled_from([(), (L,), (C, L), (2, C, L, 1), (1, 1, C, L)]), data=st.data())
def test_wrong_number_of_dimensions_is_refused(fitted, name, shape, data):
    models, X, y = fitted
    bad = np.zeros(shape)
    with pytest.raises(ValueError, match=r"shape \(n_windows, n_channels, length\)"):
        models[name].predict(bad)
    with pytest.raises(ValueError, match=r"shape \(n_windows, n_channels, length\)"):
        FACTORIES[name]().fit(bad, y[: bad.shape[0]] if bad.ndim else y[:1])


@pytest.mark.parametrize("name", NAMES)
@FUZZ
@given(c=st.integers(1, 6).filter(lambda c: c != C), n=st.integers(1, 4))
def test_wrong_channel_count_at_predict_is_refused(fitted, name, c, n):
    models, _, _ = fitted
    with pytest.raises(ValueError, match=rf"{c} channel\(s\) but the model was fitted on {C}"):
        models[name].predict(np.zeros((n, c, L)))


@pytest.mark.parametrize("name", NAMES)
@FUZZ
@given(data=st.data())
def test_infinities_empty_panels_and_non_numbers_are_refused(fitted, name, data):
    models, X, y = fitted
    bad = X[:4].copy()
    bad[data.draw(st.integers(0, 3)), data.draw(st.integers(0, C - 1)), data.draw(st.integers(0, L - 1))] = \
        data.draw(st.sampled_from([math.inf, -math.inf]))
    with pytest.raises(ValueError, match="infinite"):
        models[name].predict(bad)
    with pytest.raises(ValueError, match="infinite"):
        FACTORIES[name]().fit(np.concatenate([bad, X[4:]]), y)
    with pytest.raises(ValueError, match="empty"):
        models[name].predict(np.zeros((0, C, L)))
    with pytest.raises(ValueError, match="empty"):
        FACTORIES[name]().fit(np.zeros((0, C, L)), y[:0])
    with pytest.raises((TypeError, ValueError), match="numeric array|must be an array"):
        models[name].predict(data.draw(st.sampled_from(["windows", None, [[["a"]]]])))


@pytest.mark.parametrize("name", NAMES)
@FUZZ
@given(problem=st.sampled_from(["length", "empty_label", "reserved", "numeric", "none", "2d"]))
def test_bad_labels_are_refused(fitted, name, problem):
    _, X, y = fitted
    labels: object
    if problem == "length":
        labels, match = y[:-1], r"y must have shape"
    elif problem == "empty_label":
        labels, match = np.where(np.arange(y.size) == 3, "", y), "empty labels"
    elif problem == "reserved":
        labels, match = np.where(np.arange(y.size) == 3, "new", y), "reserved label 'new'"
    elif problem == "numeric":
        labels, match = np.arange(y.size), "strings"
    elif problem == "none":
        labels, match = None, "y is required"
    else:
        labels, match = y[:, None], r"y must have shape"
    with pytest.raises(ValueError, match=match):
        FACTORIES[name]().fit(X, labels)


@pytest.mark.parametrize("name", NAMES)
def test_windows_without_any_valid_sample_are_refused_in_fit(fitted, name):
    _, X, y = fitted
    bad = X.copy()
    bad[5] = np.nan
    with pytest.raises(ValueError, match="window|valid sample|complete samples"):
        FACTORIES[name]().fit(bad, y)


@pytest.mark.parametrize("name", [n for n in NAMES if n not in ("stddev", "metrology", "forward")])
def test_a_single_terrain_is_refused(fitted, name):
    _, X, y = fitted
    with pytest.raises(ValueError, match="at least two|two terrains"):
        FACTORIES[name]().fit(X[y == "floor"], y[y == "floor"])


ABSURD = {
    "esn": [("n_reservoir", 0), ("spectral_radius", math.nan), ("leak_rate", math.inf),
            ("forgetting", 0.0), ("forgetting", 1.5), ("beta", -1.0), ("warmup", 1.0),
            ("readout", "softmax"), ("solver", "magic"), ("lowpass", (1.0, 1.0)),
            ("input_scaling", "big")],
    "eigen": [("C", 0.0), ("C", math.nan), ("C", -1.0), ("max_iter", 0), ("max_iter", 2.5)],
    "stddev": [("n_sd", 0.0), ("n_sd", math.inf), ("n_sd", -1.0), ("channel", 7), ("channel", 1.5)],
    "metrology": [("confidence", 1.0), ("confidence", 0.0), ("confidence", math.nan),
                  ("type_b", -1.0), ("type_b", math.inf), ("channel", -9)],
    "novelty": [("m_disc", -1.0), ("m_disc", math.nan), ("p_disc", 1.5), ("ridge", -1.0),
                ("shrinkage", "magic"), ("rule", "vote"), ("C", 0.0)],
    "semisupervised": [("m_disc", 0.0), ("p_disc", -0.1), ("buffer_size", 0), ("retrain_every", 0),
                       ("n_per_class", 1), ("agree_distance", -1.0), ("distance", "manhattan"),
                       ("ridge", math.inf)],
    "spectral": [("C", 0.0), ("C", math.nan), ("n_bands", 0), ("n_bands", 2.5)],
    "convolution": [("C", 0.0), ("C", math.inf), ("n_features", 0), ("n_features", 2.5),
                    ("n_features", True)],
    "forward": [("input_channel", 1), ("target_channel", 7), ("forgetting", 0.0),
                ("warmup", -0.1), ("novelty_quantile", 1.0), ("beta", math.nan)],
}
ABSURD["esn_level"] = ABSURD["esn"][:3]


@pytest.mark.parametrize("name, param, value",
                         [(n, p, v) for n in NAMES for p, v in ABSURD[n]])
def test_absurd_parameters_are_refused_naming_the_parameter(fitted, name, param, value):
    _, X, y = fitted
    model = FACTORIES[name]().set_params(**{param: value})
    if name == "forward" and param == "input_channel":
        model.set_params(target_channel=1)  # equal channels: the message names both
        param = "input_channel and target_channel"
    with pytest.raises((ValueError, TypeError), match=param):
        model.fit(X, y)


# -- partial_fit ------------------------------------------------------------------------------------
@FUZZ
@given(X=panels(allow_empty_windows=False, max_exp=3), data=st.data())
def test_esn_partial_fit_validates_and_stays_valid(fitted, X, data):
    _, X0, y0 = fitted
    model = EchoStateClassifier(n_reservoir=20, readout="onehot", random_state=0)
    with pytest.raises(ValueError, match="classes is required"):
        model.partial_fit(X0, y0)
    model.partial_fit(X0, y0, classes=["floor", "grass", "sand"])
    labels = np.array(data.draw(st.lists(st.sampled_from(["floor", "grass", "sand"]),
                                         min_size=X.shape[0], max_size=X.shape[0])))
    model.partial_fit(X, labels)
    check_output("esn", model, X0[:5], ["floor", "grass", "sand"])
    with pytest.raises(ValueError, match=r"mud.*not in classes"):
        model.partial_fit(X, np.where(np.arange(X.shape[0]) == 0, "mud", labels))
    with pytest.raises(ValueError, match="channel"):
        model.partial_fit(X[:, :2], labels)
    with pytest.raises(ValueError, match="no valid sample"):
        model.partial_fit(np.full_like(X, np.nan), labels)


@FUZZ
@given(X=panels(max_exp=3))
def test_semisupervised_partial_fit_streams_any_windows(fitted, X):
    _, X0, y0 = fitted
    model = SemiSupervisedTerrainClassifier(buffer_size=3, retrain_every=2, random_state=0).fit(X0, y0)
    model.partial_fit(X)
    P = model.predict_proba(X0[:4])
    assert P.shape == (4, len(model.classes_))
    assert np.all(np.isfinite(P)) and np.allclose(P.sum(axis=1), 1.0)
    assert set(model.predict(X0[:4]).tolist()) <= set(model.classes_.tolist()) | UNDECIDED
    with pytest.raises(ValueError, match="channel"):
        model.partial_fit(X[:, :1])
    with pytest.raises(ValueError, match="reserved label 'new'"):
        model.partial_fit(X0[:2], ["new", "floor"])


# -- persistence --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def reloaded(fitted, tmp_path_factory):
    from terrainest import load_model, save_model

    models, _, _ = fitted
    folder = tmp_path_factory.mktemp("models")
    # a class without its file schema (`_SAVED`) is refused by save_model; its test is xfail
    return {name: load_model(save_model(m, folder / name)) for name, m in models.items()
            if "_SAVED" in vars(type(m))}


@pytest.mark.parametrize("name", [n for n in NAMES if n not in FILLED])
@settings(FUZZ, max_examples=fuzz_examples(10))
@given(X=panels(max_exp=6))
def test_saved_models_predict_identically(fitted, reloaded, name, X):
    if name not in reloaded:
        pytest.xfail(f"{type(fitted[0][name]).__name__} does not declare _SAVED yet")
    a, b = fitted[0][name], reloaded[name]
    assert type(b) is type(a)
    np.testing.assert_array_equal(np.asarray(b.predict(X)), np.asarray(a.predict(X)))
    if name in PROBA:
        np.testing.assert_array_equal(b.predict_proba(X), a.predict_proba(X))


@pytest.mark.parametrize("name", FILLED)
@settings(FUZZ, max_examples=fuzz_examples(10))
@given(X=panels(max_exp=6, allow_empty_windows=False))
def test_saved_filling_models_predict_identically(fitted, reloaded, name, X):
    a, b = fitted[0][name], reloaded[name]
    np.testing.assert_array_equal(b.predict_proba(X), a.predict_proba(X))


# -- bugs found by fuzzing, fixed: these keep them fixed ---------------------------------------
HUGE = 1e200  # finite input; the computations overflow


@pytest.mark.parametrize("name", ["eigen", "novelty", "semisupervised", "spectral", "forward"])
def test_huge_finite_amplitudes(fitted, name):
    models, X, _ = fitted
    try:
        P = models[name].decision_function(X[:3] * HUGE) if name == "novelty" else \
            models[name].predict_proba(X[:3] * HUGE)
    except ValueError as exc:
        assert "too large" in str(exc) or "magnitude" in str(exc), str(exc)
    else:
        assert np.all(np.isfinite(P))


def test_spectral_on_a_dead_channel(fitted):
    models, X, _ = fitted
    bad = X[:2].copy()
    bad[0, 1] = np.nan
    P = models["spectral"].predict_proba(bad)
    assert np.all(np.isfinite(P))


def test_spectral_on_short_windows(fitted):
    models, X, _ = fitted
    with pytest.raises(ValueError, match="length"):
        models["spectral"].predict(X[:2, :, :2])


@pytest.mark.parametrize("name", ["eigen", "novelty", "semisupervised"])
@pytest.mark.parametrize("ddof", [-1, 2.5, L])
def test_absurd_ddof_is_refused_naming_it(fitted, name, ddof):
    _, X, y = fitted
    with pytest.raises(ValueError, match="ddof"):
        FACTORIES[name]().set_params(ddof=ddof).fit(X, y)
