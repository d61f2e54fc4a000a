"""save_model / load_model: exact round trips, and refusal of foreign, edited or unsafe files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.linear_model import LogisticRegression
from sklearn.preprocessing import StandardScaler

from terrainest.persistence import load_model, save_model
from terrainest.physics import TERRAINS


def fitted_lr(seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(120, 4))
    y = np.where(X[:, 0] + 0.5 * X[:, 1] > 0, "sand", "floor")
    y[:10] = "grass"
    return LogisticRegression(max_iter=500).fit(X, y), X


def test_sklearn_round_trip_predicts_identically(tmp_path):
    model, X = fitted_lr()
    path = save_model(model, tmp_path / "lr")
    assert path.suffix == ".npz"
    back = load_model(path)
    assert type(back) is LogisticRegression
    np.testing.assert_array_equal(back.predict_proba(X), model.predict_proba(X))
    assert back.classes_.tolist() == model.classes_.tolist()
    assert back.get_params() == model.get_params()


def test_nested_containers_generators_and_terrains(tmp_path):
    scaler = StandardScaler().fit(np.arange(12.0).reshape(6, 2))
    rng = np.random.default_rng(5)
    rng.normal(size=3)
    obj = {"scaler": scaler, "terrain": TERRAINS["foam_b"], "rng": rng, "t": (1, 2.5, "x"),
           "int_keys": {1: "a", 2: "b"}, "labels": np.array(["floor", "sand"]),
           "obj": np.array(["a", None], dtype=object), "s": np.float32(1.5), "inf": float("inf")}
    back = load_model(save_model(obj, tmp_path / "m.npz"))
    np.testing.assert_array_equal(back["scaler"].transform([[1.0, 2.0]]), scaler.transform([[1.0, 2.0]]))
    assert back["terrain"] == TERRAINS["foam_b"]
    assert back["rng"].normal() == rng.normal()
    assert back["t"] == (1, 2.5, "x") and back["int_keys"] == {1: "a", 2: "b"}
    assert back["labels"].tolist() == ["floor", "sand"] and back["obj"].tolist() == ["a", None]
    assert back["s"].dtype == np.float32 and back["inf"] == float("inf")


def test_unsafe_objects_are_refused_at_save(tmp_path):
    class Custom:
        pass

    with pytest.raises(TypeError, match="allow-list"):
        save_model({"x": Custom()}, tmp_path / "m.npz")
    with pytest.raises(TypeError):
        save_model({"f": lambda x: x}, tmp_path / "m.npz")
    assert not list(tmp_path.iterdir())  # nothing written half-way


def _rewrite(path, out, edit):
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    edit(arrays)
    np.savez(out, **arrays)
    return out


def test_tampered_truncated_foreign_and_malicious_files(tmp_path):
    model, _ = fitted_lr()
    good = save_model(model, tmp_path / "good.npz")

    def bump(arrays):
        key = next(k for k in arrays if k.startswith("a") and arrays[k].dtype.kind == "f")
        arrays[key] = arrays[key] + 1.0

    with pytest.raises(ValueError, match="integrity"):
        load_model(_rewrite(good, tmp_path / "t.npz", bump))
    data = good.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) - 100])
    with pytest.raises(ValueError, match="corrupted|not a terrainest model"):
        load_model(tmp_path / "trunc.npz")
    np.savez(tmp_path / "foreign.npz", weights=np.zeros(3))
    with pytest.raises(ValueError, match="not a terrainest model"):
        load_model(tmp_path / "foreign.npz")
    (tmp_path / "text.npz").write_text("garbage")
    with pytest.raises(ValueError, match="not a terrainest model"):
        load_model(tmp_path / "text.npz")

    # A crafted file naming a dangerous callable, with a correct digest: refused by the allow-list.
    from terrainest import persistence

    tree = json.dumps({"__tn__": "object", "class": "os:system", "state": {}}, sort_keys=True)
    header = {"format": "terrainest.model", "version": persistence.MODEL_VERSION, "class": "os:system",
              "sha256": persistence._digest(tree, {})}
    np.savez(tmp_path / "evil.npz", __model__=np.array(tree), __header__=np.array(json.dumps(header)))
    with pytest.raises(ValueError, match="does not load"):
        load_model(tmp_path / "evil.npz")

    def version(arrays):
        h = json.loads(str(arrays["__header__"][()]))
        h["version"] = 7
        arrays["__header__"] = np.array(json.dumps(h))

    with pytest.raises(ValueError, match="version"):
        load_model(_rewrite(good, tmp_path / "v.npz", version))
    with pytest.raises(FileNotFoundError):
        load_model(tmp_path / "absent.npz")


def test_named_tuples_keep_their_class(tmp_path):
    from terrainest.filters.consistency import ConsistencyResult  # a terrainest NamedTuple

    fields = {f: (1.0 if f != "passed" else True) for f in ConsistencyResult._fields}
    value = ConsistencyResult(**fields)
    back = load_model(save_model({"r": value}, tmp_path / "nt.npz"))["r"]
    assert type(back) is ConsistencyResult and back == value


def _crafted(path, tree, arrays=None):
    """A model file with a correct digest around a hand-written description."""
    from terrainest import persistence

    arrays = arrays or {}
    text = json.dumps(tree, sort_keys=True)
    header = {"format": "terrainest.model", "version": persistence.MODEL_VERSION,
              "class": tree.get("class", ""), "sha256": persistence._digest(text, arrays)}
    np.savez(path, __model__=np.array(text), __header__=np.array(json.dumps(header)), **arrays)
    return path


def test_files_of_format_version_1_must_be_refitted(tmp_path):
    model, _ = fitted_lr()
    good = save_model(model, tmp_path / "good.npz")

    def version_1(arrays):
        h = json.loads(str(arrays["__header__"][()]))
        h["version"] = 1
        arrays["__header__"] = np.array(json.dumps(h))

    with pytest.raises(ValueError, match="older terrainest.*refit the model and save it again"):
        load_model(_rewrite(good, tmp_path / "v1.npz", version_1))


def test_a_class_without_its_own_saved_fields_is_refused(tmp_path):
    from terrainest.models.eigen import EigenFeatureClassifier
    from terrainest.persistence import saved_fields

    undeclared = type("Undeclared", (), {"__module__": "terrainest.testing"})
    with pytest.raises(ValueError, match=r"terrainest.testing:Undeclared declares no _SAVED"):
        save_model({"m": undeclared()}, tmp_path / "m.npz")
    # a subclass does not inherit its base's schema: it would drop its own attributes
    sub = type("Sub", (EigenFeatureClassifier,), {"__module__": "terrainest.testing"})
    with pytest.raises(ValueError, match="Sub declares no _SAVED"):
        save_model(sub(), tmp_path / "m.npz")
    assert not list(tmp_path.iterdir())
    bad = type("Bad", (), {"__module__": "terrainest.testing", "_SAVED": ["a"]})
    with pytest.raises(ValueError, match="tuple of attribute names"):
        saved_fields(bad)
    # on load, a class without a schema is refused too
    tree = {"__tn__": "object", "class": "terrainest.persistence:_Encoder", "state": {}}
    with pytest.raises(ValueError, match="declares no _SAVED"):
        load_model(_crafted(tmp_path / "e.npz", tree))


def test_only_declared_attributes_are_saved_and_loaded(tmp_path):
    from terrainest.models.eigen import EigenFeatureClassifier

    rng = np.random.default_rng(0)
    X = rng.normal(size=(30, 2, 40))
    y = np.array(["a", "b"] * 15)
    X[y == "b"] *= 3.0
    model = EigenFeatureClassifier().fit(X, y)
    model._scratch = np.zeros(3)  # an undeclared attribute is not file format
    path = save_model(model, tmp_path / "m.npz")
    back = load_model(path)
    assert not hasattr(back, "_scratch")
    np.testing.assert_array_equal(back.predict_proba(X), model.predict_proba(X))
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k not in ("__model__", "__header__")}
        tree = json.loads(str(z["__model__"][()]))
    assert set(tree["state"]) == set(EigenFeatureClassifier._SAVED) & set(vars(model))
    tree["state"]["__class__"] = "builtins:int"  # an attribute the class does not declare
    with pytest.raises(ValueError, match=r"attributes \['__class__'\] that the class does not save"):
        load_model(_crafted(tmp_path / "x.npz", tree, arrays))


def test_unfitted_estimators_keep_only_their_parameters(tmp_path):
    from terrainest.models.esn import EchoStateClassifier

    back = load_model(save_model(EchoStateClassifier(n_reservoir=20, readout="onehot"), tmp_path / "u"))
    assert back.get_params() == EchoStateClassifier(n_reservoir=20, readout="onehot").get_params()
    assert not hasattr(back, "classes_") and not hasattr(back, "_params")


def test_a_crafted_frozen_entry_must_name_a_frozen_dataclass(tmp_path):
    tree = {"__tn__": "frozen", "class": "terrainest.models.eigen:EigenFeatureClassifier",
            "fields": {"C": 2.0}}
    with pytest.raises(ValueError, match="frozen dataclass"):
        load_model(_crafted(tmp_path / "f.npz", tree))


@pytest.mark.parametrize("make", [
    lambda X, y: LogisticRegression(max_iter=500).fit(X, y),
    lambda X, y: StandardScaler().fit(X),
    lambda X, y: __import__("sklearn.linear_model", fromlist=["Ridge"]).Ridge().fit(X, X[:, 0]),
    lambda X, y: __import__("sklearn.covariance", fromlist=["LedoitWolf"]).LedoitWolf().fit(X),
    lambda X, y: __import__("sklearn.covariance", fromlist=["x"]).EmpiricalCovariance().fit(X),
    lambda X, y: __import__("sklearn.discriminant_analysis", fromlist=["x"])
    .LinearDiscriminantAnalysis().fit(X, y),
], ids=["logistic", "scaler", "ridge", "ledoit_wolf", "empirical", "lda"])
def test_foreign_field_tables_cover_the_fitted_state(tmp_path, make):
    """Every attribute a fitted foreign estimator has is in its table (a scikit-learn that adds
    one fails here rather than losing it silently), and a round trip predicts identically."""
    from terrainest.persistence import saved_fields

    _, X = fitted_lr()
    y = np.where(X[:, 0] > 0, "sand", "floor")
    model = make(X, y)
    assert set(vars(model)) <= set(saved_fields(type(model)))
    back = load_model(save_model(model, tmp_path / "f.npz"))
    for method in ("predict_proba", "transform", "predict", "mahalanobis"):
        if hasattr(model, method):
            np.testing.assert_array_equal(getattr(back, method)(X), getattr(model, method)(X))


def test_kalman_filter_round_trip(tmp_path):
    from filterpy.kalman import KalmanFilter

    from terrainest.persistence import saved_fields

    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.F = np.array([[1.0, 1.0], [0.0, 1.0]])
    kf.H = np.array([[1.0, 0.0]])
    kf.predict()
    kf.update(np.array([[0.5]]))
    assert set(vars(kf)) - {"inv"} <= set(saved_fields(KalmanFilter))
    back = load_model(save_model(kf, tmp_path / "kf"))
    for f in (kf, back):
        f.predict()
        f.update(np.array([[0.7]]))
    np.testing.assert_array_equal(back.x, kf.x)
    np.testing.assert_array_equal(back.P, kf.P)
