"""Safe model files: ``.npz`` (``allow_pickle=False``) plus a JSON description, no pickle.

A model file has an explicit schema: every class a file can hold declares the attributes it
saves, so private helpers and caches are not file format.

- terrainest's classes declare them in a class attribute ``_SAVED: tuple[str, ...]`` (on the
  class itself: a subclass declares its own). Derived caches are left out and rebuilt on load
  by the class's ``_restore()`` method, when it has one.
- the scikit-learn and filterpy classes terrainest uses (`ALLOWED_CLASSES`) have their fields
  in `FOREIGN_FIELDS` (for scikit-learn estimators: their parameters, as scikit-learn lists
  them, plus the fitted attributes given there).
- named tuples save their fields, frozen dataclasses (such as `Terrain`) their fields too, and
  are rebuilt by their validating constructor.

`save_model` stores numeric and text arrays in the archive and everything else (parameters,
class lists, nested estimators) as JSON; an attribute of the schema that an object does not
have (an unfitted estimator's learned attributes) is left out. `load_model` rebuilds the
objects from that description: only classes on the allow-list (terrainest's own and
`ALLOWED_CLASSES`) and only their declared attributes are accepted, and rebuilding runs no
code from the file: an object is created with ``cls.__new__``, its declared attributes are
set, then its ``_restore()`` runs. A format version (`MODEL_VERSION`) and a SHA-256 digest over
the description and every array make a truncated, edited, foreign or outdated file fail with
a ValueError.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from terrainest.recording import atomic_savez, read_npz

__all__ = ["save_model", "load_model", "saved_fields", "MODEL_FORMAT", "MODEL_VERSION",
           "ALLOWED_CLASSES", "FOREIGN_FIELDS"]

MODEL_FORMAT = "terrainest.model"
#: Version 2: every class declares its saved attributes (version 1 saved each object's whole
#: attribute dictionary). Version 3: the novelty model holds its run excess.
MODEL_VERSION = 3

_SKLEARN_COMMON = ("n_features_in_", "feature_names_in_")

#: The attributes saved for the classes outside terrainest that a model file may contain
#: (``module:qualified name``). For scikit-learn estimators these are the fitted attributes;
#: their parameters (``_get_param_names()``, scikit-learn's own list) are saved as well.
FOREIGN_FIELDS: dict[str, tuple[str, ...]] = {
    "sklearn.linear_model._logistic:LogisticRegression":
        ("classes_", "coef_", "intercept_", "n_iter_") + _SKLEARN_COMMON,
    "sklearn.linear_model._ridge:Ridge":
        ("coef_", "intercept_", "n_iter_", "solver_") + _SKLEARN_COMMON,
    "sklearn.preprocessing._data:StandardScaler":
        ("mean_", "var_", "scale_", "n_samples_seen_") + _SKLEARN_COMMON,
    "sklearn.covariance._shrunk_covariance:LedoitWolf":
        ("location_", "covariance_", "precision_", "shrinkage_") + _SKLEARN_COMMON,
    "sklearn.covariance._empirical_covariance:EmpiricalCovariance":
        ("location_", "covariance_", "precision_") + _SKLEARN_COMMON,
    "sklearn.discriminant_analysis:LinearDiscriminantAnalysis":
        ("classes_", "priors_", "means_", "covariance_", "explained_variance_ratio_", "scalings_",
         "xbar_", "coef_", "intercept_", "_max_components", "_n_features_out") + _SKLEARN_COMMON,
    "filterpy.kalman.kalman_filter:KalmanFilter":
        ("dim_x", "dim_z", "dim_u", "x", "P", "Q", "B", "F", "H", "R", "M", "z", "K", "y", "S",
         "SI", "_I", "_alpha_sq", "x_prior", "P_prior", "x_post", "P_post", "_log_likelihood",
         "_likelihood", "_mahalanobis"),
}

#: Classes outside terrainest that a model file may contain (module, qualified name).
ALLOWED_CLASSES: frozenset[str] = frozenset(FOREIGN_FIELDS)

_MARK = "__tn__"

#: Attributes that hold functions (not data) in allowed foreign classes: dropped on save and
#: set back to the same well-known function on load.
_FUNCTION_ATTRS: dict[str, dict[str, Any]] = {
    "filterpy.kalman.kalman_filter:KalmanFilter": {"inv": np.linalg.inv},
}


def _class_key(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _allowed(key: str) -> bool:
    module = key.split(":", 1)[0]
    return key in ALLOWED_CLASSES or module == "terrainest" or module.startswith("terrainest.")


def saved_fields(cls: type) -> tuple[str, ...]:
    """The attributes a model file holds for an object of class `cls`.

    Its own ``_SAVED`` for a terrainest class; the parameters plus `FOREIGN_FIELDS` for an
    allowed scikit-learn class; `FOREIGN_FIELDS` for filterpy's KalmanFilter.

    Raises
    ------
    ValueError
        If `cls` declares no ``_SAVED`` of its own (inheriting a base class's would drop the
        subclass's attributes silently) or declares something other than a tuple of names.
    """
    key = _class_key(cls)
    if key in FOREIGN_FIELDS:
        params = tuple(cls._get_param_names()) if hasattr(cls, "_get_param_names") else ()
        return params + FOREIGN_FIELDS[key]
    fields = cls.__dict__.get("_SAVED")
    if fields is None:
        raise ValueError(f"class {key} declares no _SAVED (the attributes its model files hold); "
                         f"add `_SAVED = (...)` to the class to make it savable")
    if not isinstance(fields, tuple) or not all(isinstance(f, str) for f in fields):
        raise ValueError(f"{key}._SAVED must be a tuple of attribute names, got {fields!r}")
    return fields


class _Encoder:
    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}

    def array(self, a: np.ndarray) -> dict:
        if a.dtype == object:
            items = a.ravel().tolist()
            if not all(isinstance(v, (str, int, float, bool)) or v is None for v in items):
                raise TypeError("cannot save an object array holding non-plain values")
            return {_MARK: "objarray", "shape": list(a.shape), "items": items}
        if a.dtype.kind not in "biufcUS":
            raise TypeError(f"cannot save an array of dtype {a.dtype}")
        key = f"a{len(self.arrays)}"
        # keep the memory layout: BLAS results can depend on it in the last bit
        self.arrays[key] = a if (a.flags.c_contiguous or a.flags.f_contiguous) else np.ascontiguousarray(a)
        return {_MARK: "array", "key": key}

    def encode(self, obj: Any, where: str) -> Any:
        if obj is None or isinstance(obj, (bool, str)):
            return obj
        if isinstance(obj, (int, float)) and not isinstance(obj, bool):
            return obj if isinstance(obj, int) else float(obj)
        if isinstance(obj, np.ndarray):
            return self.array(obj)
        if isinstance(obj, np.generic):
            return {_MARK: "scalar", "dtype": obj.dtype.str, "value": obj.item()} \
                if obj.dtype.kind in "biufUS" else self.encode(obj.item(), where)
        if isinstance(obj, tuple) and hasattr(type(obj), "_fields"):
            key = _class_key(type(obj))
            if not _allowed(key):
                raise TypeError(f"cannot save {where}: named tuple {key} is not on terrainest's allow-list")
            return {_MARK: "namedtuple", "class": key,
                    "fields": {f: self.encode(getattr(obj, f), f"{where}.{f}") for f in obj._fields}}
        if isinstance(obj, (list, tuple)):
            return {_MARK: "tuple" if isinstance(obj, tuple) else "list",
                    "items": [self.encode(v, f"{where}[{k}]") for k, v in enumerate(obj)]}
        if isinstance(obj, dict):
            if all(isinstance(k, str) for k in obj) and _MARK not in obj:
                return {k: self.encode(v, f"{where}.{k}") for k, v in obj.items()}
            return {_MARK: "items", "items": [[self.encode(k, where), self.encode(v, f"{where}[{k!r}]")]
                                              for k, v in obj.items()]}
        if isinstance(obj, (set, frozenset)):
            return {_MARK: "set", "items": [self.encode(v, where) for v in sorted(obj, key=repr)]}
        if isinstance(obj, np.random.Generator):
            return {_MARK: "generator", "bit_generator": type(obj.bit_generator).__name__,
                    "state": self.encode(obj.bit_generator.state, where)}
        if isinstance(obj, np.dtype):
            return {_MARK: "dtype", "str": obj.str}
        cls = type(obj)
        key = _class_key(cls)
        if not _allowed(key):
            raise TypeError(
                f"cannot save {where}: objects of class {key} are not on terrainest's allow-list"
            )
        if dataclasses.is_dataclass(obj) and getattr(cls, "__dataclass_params__").frozen:
            fields = {f.name: self.encode(getattr(obj, f.name), f"{where}.{f.name}")
                      for f in dataclasses.fields(obj)}
            return {_MARK: "frozen", "class": key, "fields": fields}
        try:
            fields = saved_fields(cls)
        except ValueError as exc:
            raise ValueError(f"cannot save {where}: {exc}") from None
        if not hasattr(obj, "__dict__"):
            raise TypeError(f"cannot save {where}: {key} has no attribute dictionary")
        attrs = vars(obj)
        state = {k: attrs[k] for k in fields if k in attrs}
        return {_MARK: "object", "class": key,
                "state": {k: self.encode(v, f"{where}.{k}") for k, v in state.items()}}


class _Decoder:
    def __init__(self, arrays: dict[str, np.ndarray]) -> None:
        self.arrays = arrays

    def decode(self, node: Any) -> Any:
        if isinstance(node, list):
            raise ValueError("malformed model description (bare list)")
        if not isinstance(node, dict):
            return node
        kind = node.get(_MARK)
        if kind is None:
            return {k: self.decode(v) for k, v in node.items()}
        if kind == "array":
            try:
                return np.array(self.arrays[node["key"]], copy=True, order="K")
            except KeyError:
                raise ValueError(f"model file lacks array {node.get('key')!r}") from None
        if kind == "objarray":
            out = np.empty(len(node["items"]), dtype=object)
            out[:] = node["items"]
            return out.reshape(node["shape"])
        if kind == "scalar":
            return np.array(node["value"], dtype=np.dtype(node["dtype"]))[()]
        if kind == "list":
            return [self.decode(v) for v in node["items"]]
        if kind == "tuple":
            return tuple(self.decode(v) for v in node["items"])
        if kind == "set":
            return {self.decode(v) for v in node["items"]}
        if kind == "items":
            return {self.decode(k): self.decode(v) for k, v in node["items"]}
        if kind == "dtype":
            return np.dtype(node["str"])
        if kind == "generator":
            if node["bit_generator"] != "PCG64":
                raise ValueError(f"unsupported bit generator {node['bit_generator']!r} in model file")
            bg = np.random.PCG64()
            bg.state = self.decode(node["state"])
            return np.random.Generator(bg)
        if kind == "namedtuple":
            cls = self._resolve(node["class"])
            if not (issubclass(cls, tuple) and hasattr(cls, "_fields")):
                raise ValueError(f"model file names {node['class']!r} as a named tuple, which it is not")
            return cls(**{k: self.decode(v) for k, v in node["fields"].items()})
        if kind == "frozen":
            cls = self._resolve(node["class"])
            if not (dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen):
                raise ValueError(f"model file names {node['class']!r} as a frozen dataclass, "
                                 "which it is not")
            return cls(**{k: self.decode(v) for k, v in node["fields"].items()})
        if kind == "object":
            return self._object(node)
        raise ValueError(f"unknown entry kind {kind!r} in model file")

    def _object(self, node: dict) -> Any:
        """An object of an allowed class from its declared attributes, then its ``_restore()``."""
        cls = self._resolve(node["class"])
        try:
            fields = set(saved_fields(cls))
        except ValueError as exc:
            raise ValueError(f"model file holds an object terrainest does not load: {exc}") from None
        unknown = sorted(set(node["state"]) - fields)
        if unknown:
            raise ValueError(f"model file gives {node['class']} attributes {unknown} that the class "
                             "does not save; the file was not written by this terrainest")
        obj = cls.__new__(cls)
        obj.__dict__.update({k: self.decode(v) for k, v in node["state"].items()})
        obj.__dict__.update(_FUNCTION_ATTRS.get(node["class"], {}))
        restore = getattr(cls, "_restore", None)
        if callable(restore):
            obj._restore()
        return obj

    @staticmethod
    def _resolve(key: str) -> type:
        if not isinstance(key, str) or ":" not in key or not _allowed(key):
            raise ValueError(f"model file names class {key!r}, which terrainest does not load")
        module, qualname = key.split(":", 1)
        try:
            obj: Any = importlib.import_module(module)
            for part in qualname.split("."):
                obj = getattr(obj, part)
        except (ImportError, AttributeError):
            raise ValueError(f"model file names class {key!r}, which this terrainest lacks") from None
        if not isinstance(obj, type):
            raise ValueError(f"model file names {key!r}, which is not a class")
        return obj


def _digest(tree_text: str, arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256(tree_text.encode())
    for key in sorted(arrays):
        a = np.ascontiguousarray(arrays[key])
        h.update(key.encode())
        h.update(a.dtype.str.encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_model(model: Any, path: "str | os.PathLike") -> Path:
    """Write a (fitted) estimator to `path` (``.npz`` added when missing), atomically.

    Raises
    ------
    TypeError
        If the model holds an object that cannot be stored safely (the message says where).
    ValueError
        If the model holds an object of a terrainest class that declares no ``_SAVED``.
    """
    enc = _Encoder()
    tree = enc.encode(model, "model")
    tree_text = json.dumps(tree, sort_keys=True)
    header = {"format": MODEL_FORMAT, "version": MODEL_VERSION,
              "class": _class_key(type(model)), "sha256": _digest(tree_text, enc.arrays)}
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    arrays = dict(enc.arrays)
    arrays["__model__"] = np.array(tree_text)
    arrays["__header__"] = np.array(json.dumps(header))
    atomic_savez(path, arrays)
    return path


def load_model(path: "str | os.PathLike") -> Any:
    """Read a model written by `save_model`.

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    ValueError
        If the file is not a terrainest model, is truncated or corrupted, was edited (digest
        mismatch), has another format version (a file of an older terrainest must be refitted
        and saved again), names a class terrainest does not load, or gives a class
        attributes it does not declare.
    """
    path = Path(path)
    data = read_npz(path, "model file")
    if "__header__" not in data or "__model__" not in data:
        raise ValueError(f"{path} is not a terrainest model file (no model description)")
    try:
        header = json.loads(str(data["__header__"][()]))
    except (json.JSONDecodeError, ValueError):
        raise ValueError(f"{path} is not a terrainest model file or is corrupted (header)") from None
    tree_text = str(data["__model__"][()])
    arrays = {k: v for k, v in data.items() if k not in ("__header__", "__model__")}
    if not isinstance(header, dict) or header.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path} is not a terrainest model file (foreign format)")
    version = header.get("version")
    if isinstance(version, int) and not isinstance(version, bool) and version < MODEL_VERSION:
        raise ValueError(f"{path} was written by an older terrainest (model format version "
                         f"{version}; this one reads version {MODEL_VERSION}): refit the model "
                         "and save it again")
    if version != MODEL_VERSION:
        raise ValueError(f"{path} has model format version {version!r}; this terrainest reads "
                         f"version {MODEL_VERSION} (a newer terrainest may have written it)")
    if header.get("sha256") != _digest(tree_text, arrays):
        raise ValueError(f"{path} failed its integrity check: the file was changed or damaged")
    try:
        tree = json.loads(tree_text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} has a corrupted model description: {exc}") from None
    return _Decoder(arrays).decode(tree)
