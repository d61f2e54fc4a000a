"""Physical properties of terrain classes, as the user gives them.

A *catalogue* maps a class name to its physical properties `PROPERTY_NAMES`. It comes from the
user (a mapping passed to a model) or from the training recordings (the simulator writes the
properties of every terrain of a course into ``Recording.meta["terrain_properties"]``); it is
never looked up in the simulator's terrain table by class name, so a real robot's class called
"floor" gets no simulated floor's stiffness. Classes without properties have none: property
estimates that need them are not available.

This module imports only numpy, the standard library and `terrainest.recording`, so models and
filters may use it without importing physics.
"""

from __future__ import annotations

import math
import reprlib
from typing import Any, Iterable, Mapping

import numpy as np

from terrainest.recording import Recording

__all__ = [
    "PROPERTY_NAMES",
    "PROPERTY_UNITS",
    "META_KEY",
    "check_catalogue",
    "properties_from_recordings",
    "as_catalogue",
    "plain_catalogue",
]

PROPERTY_NAMES: tuple[str, ...] = ("log10_stiffness", "damping", "roughness_rms")
"""The properties of a class, in this order: log10 of the surface's Young's modulus (log10 Pa),
Hunt-Crossley damping factor (s/m) and RMS height of the surface texture (m)."""

PROPERTY_UNITS: Mapping[str, str] = {"log10_stiffness": "log10(Pa)", "damping": "s/m",
                                     "roughness_rms": "m"}
"""Unit of each of `PROPERTY_NAMES`."""

META_KEY = "terrain_properties"
"""Key of ``Recording.meta`` under which a recording carries its terrains' properties."""


def _entry(name: str, entry: Any) -> np.ndarray:
    """One class's properties as a finite float array of shape (3,), or ValueError."""
    if isinstance(entry, Mapping):
        unknown = sorted(set(map(str, entry)) - set(PROPERTY_NAMES))
        if unknown:
            raise ValueError(f"catalogue[{name!r}] has unknown properties {unknown}; the properties "
                             f"are {list(PROPERTY_NAMES)}")
        missing = [p for p in PROPERTY_NAMES if p not in entry]
        if missing:
            raise ValueError(f"catalogue[{name!r}] lacks {missing}; give all of {list(PROPERTY_NAMES)}")
        values = [entry[p] for p in PROPERTY_NAMES]
    elif isinstance(entry, (str, bytes)):
        raise ValueError(f"catalogue[{name!r}] must be a mapping of {list(PROPERTY_NAMES)} to "
                         f"numbers or an array of shape (3,), got {entry!r}")
    else:
        values = entry
    try:
        arr = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"catalogue[{name!r}] must hold numbers, got {reprlib.repr(entry)} (for a "
                         "simulator Terrain use terrainest.physics.terrain.terrain_properties)") from None
    if arr.shape != (len(PROPERTY_NAMES),):
        raise ValueError(f"catalogue[{name!r}] must have shape ({len(PROPERTY_NAMES)},) in the order "
                         f"{list(PROPERTY_NAMES)}, got shape {arr.shape}")
    bad = [p for p, v in zip(PROPERTY_NAMES, arr) if not math.isfinite(v)]
    if bad:
        raise ValueError(f"catalogue[{name!r}] has non-finite {bad}: {arr.tolist()}; leave a class "
                         "out of the catalogue when its properties are not known")
    return arr


def check_catalogue(catalogue: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Validate a user catalogue of class properties.

    Parameters
    ----------
    catalogue : mapping of str -> (mapping of str -> float, or array_like of shape (3,))
        Class name -> its properties: a mapping with exactly the keys `PROPERTY_NAMES`, or
        three numbers in that order. Units as in `PROPERTY_NAMES`.

    Returns
    -------
    dict of str -> ndarray, shape (3,)
        Class name -> properties in the order of `PROPERTY_NAMES` (new arrays).

    Raises
    ------
    ValueError
        If `catalogue` is not a mapping, a class name is not a non-empty string, or an entry
        has unknown or missing property names, a wrong shape, non-numbers, NaN or infinity.
    """
    if not isinstance(catalogue, Mapping):
        raise ValueError(f"catalogue must be a mapping of class name -> properties, got "
                         f"{type(catalogue).__name__}")
    out: dict[str, np.ndarray] = {}
    for name, entry in catalogue.items():
        if not isinstance(name, str) or not name:
            raise ValueError(f"catalogue class names must be non-empty strings, got {name!r}")
        out[name] = _entry(name, entry)
    return out


def _recordings(recordings: Any) -> list[Recording]:
    """Flatten a Recording, an iterable of them, or a mapping of those, into a list."""
    if isinstance(recordings, Recording):
        return [recordings]
    if isinstance(recordings, Mapping):
        return [r for value in recordings.values() for r in _recordings(value)]
    if isinstance(recordings, (str, bytes)) or not isinstance(recordings, Iterable):
        raise ValueError("recordings must be a Recording, a list of Recordings or a mapping of "
                         f"those, got {type(recordings).__name__}")
    out = []
    for r in recordings:
        if not isinstance(r, Recording):
            raise ValueError(f"recordings must hold Recordings, got a {type(r).__name__}")
        out.append(r)
    return out


def properties_from_recordings(recordings: Any) -> dict[str, np.ndarray]:
    """The class properties that recordings carry in ``meta["terrain_properties"]``.

    Parameters
    ----------
    recordings : Recording, iterable of Recording, or mapping of those
        For example the training recordings of an estimator (sensor -> list of Recordings) or
        a dataset (terrain -> list of Recordings). Recordings without the key (real logs,
        files written before it existed) contribute nothing.

    Returns
    -------
    dict of str -> ndarray, shape (3,)
        Terrain name -> properties in the order of `PROPERTY_NAMES`, for every terrain some
        recording describes (empty when none does).

    Raises
    ------
    ValueError
        If a recording's entry is not a valid catalogue (`check_catalogue`), or two recordings
        give different properties to one terrain name.
    """
    out: dict[str, np.ndarray] = {}
    for k, rec in enumerate(_recordings(recordings)):
        meta = rec.meta
        if META_KEY not in meta:
            continue
        try:
            found = check_catalogue(meta[META_KEY])
        except ValueError as exc:
            raise ValueError(f"recording {k}: meta[{META_KEY!r}] is not a valid catalogue: {exc}") from None
        for name, props in found.items():
            if name in out and not np.array_equal(out[name], props):
                raise ValueError(
                    f"recordings give terrain {name!r} two different properties, "
                    f"{out[name].tolist()} and {props.tolist()} (recording {k}); give each terrain "
                    "its own name, or pass a catalogue explicitly")
            out[name] = props
    return out


def as_catalogue(source: Any) -> dict[str, np.ndarray] | None:
    """A catalogue from what a user may pass: None, a catalogue mapping, or recordings.

    Parameters
    ----------
    source : None, mapping, Recording, iterable of Recording or mapping of those
        None: no properties known (returns None). A mapping whose values are Recordings or
        lists of Recordings, a Recording or a list of them: `properties_from_recordings`. Any
        other mapping: a catalogue (`check_catalogue`).

    Returns
    -------
    dict of str -> ndarray, shape (3,), or None

    Raises
    ------
    ValueError
        As `check_catalogue` and `properties_from_recordings`.
    """
    if source is None:
        return None
    if isinstance(source, Mapping) and not any(map(_is_recordings, source.values())):
        return check_catalogue(source)
    if isinstance(source, Mapping) or _is_recordings(source, allow_empty=True):
        return properties_from_recordings(source)
    raise ValueError("catalogue must be None, a mapping of class name -> properties, or "
                     f"Recordings carrying meta[{META_KEY!r}], got {type(source).__name__}")


def _is_recordings(value: Any, *, allow_empty: bool = False) -> bool:
    """A Recording, or a list or tuple of Recordings (empty only with `allow_empty`)."""
    if isinstance(value, Recording):
        return True
    return (isinstance(value, (list, tuple)) and (allow_empty or bool(value))
            and all(isinstance(v, Recording) for v in value))


def plain_catalogue(catalogue: Mapping[str, np.ndarray] | None) -> dict[str, dict[str, float]] | None:
    """A checked catalogue as plain JSON: class -> {property name: float} (None stays None)."""
    if catalogue is None:
        return None
    return {name: dict(zip(PROPERTY_NAMES, (float(v) for v in props)))
            for name, props in check_catalogue(catalogue).items()}
