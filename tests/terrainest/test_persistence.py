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
    header = {"format": "terrainest.model", "version": 1, "class": "os:system",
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
