"""Class properties come from the user's catalogue or the recordings' meta, never from a name."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

import terrainest
from terrainest.catalogue import (
    META_KEY,
    PROPERTY_NAMES,
    as_catalogue,
    check_catalogue,
    plain_catalogue,
    properties_from_recordings,
)
from terrainest.recording import Recording

FLOOR = {"log10_stiffness": 9.0, "damping": 0.1, "roughness_rms": 1e-4}


def rec(labels, meta=None):
    n = len(labels)
    return Recording(np.arange(n) / 10.0, np.zeros((n, 1)), ("x",), np.array(labels),
                     sample_rate=10.0, meta=meta)


def test_property_names_and_order():
    assert PROPERTY_NAMES == ("log10_stiffness", "damping", "roughness_rms")


def test_check_catalogue_accepts_mappings_and_arrays():
    out = check_catalogue({"floor": FLOOR, "mud": [5.0, 2.0, 0.01], "ice": np.array([9.5, 0.05, 0])})
    assert set(out) == {"floor", "mud", "ice"}
    np.testing.assert_array_equal(out["floor"], [9.0, 0.1, 1e-4])
    np.testing.assert_array_equal(out["mud"], [5.0, 2.0, 0.01])
    assert all(v.shape == (3,) and v.dtype == float for v in out.values())
    assert check_catalogue({}) == {}


@pytest.mark.parametrize("catalogue, match", [
    ({"floor": {**FLOOR, "stiffness": 1.0}}, "unknown properties.*stiffness"),
    ({"floor": {"damping": 0.1}}, r"lacks \['log10_stiffness', 'roughness_rms'\]"),
    ({"floor": {**FLOOR, "damping": math.nan}}, r"non-finite \['damping'\]"),
    ({"floor": [9.0, 0.1, math.inf]}, r"non-finite \['roughness_rms'\]"),
    ({"floor": [9.0, 0.1]}, r"shape \(3,\).*got shape \(2,\)"),
    ({"floor": [[9.0, 0.1, 0.0]]}, r"got shape \(1, 3\)"),
    ({"floor": "hard"}, "must be a mapping"),
    ({"floor": {**FLOOR, "damping": "a lot"}}, "must hold numbers"),
    ({"": FLOOR}, "non-empty strings"),
    ({3: FLOOR}, "non-empty strings"),
    ([("floor", FLOOR)], "catalogue must be a mapping"),
])
def test_check_catalogue_errors_say_what_is_wrong(catalogue, match):
    with pytest.raises(ValueError, match=match):
        check_catalogue(catalogue)


def test_properties_from_recordings_reads_meta():
    a = rec(["floor"] * 3, {META_KEY: {"floor": FLOOR}})
    b = rec(["mud"] * 3, {META_KEY: {"mud": dict(zip(PROPERTY_NAMES, [5.0, 2.0, 0.01]))}})
    real = rec(["floor"] * 3, {"source": "a real robot"})
    out = properties_from_recordings([a, b, real])
    assert set(out) == {"floor", "mud"}
    np.testing.assert_array_equal(out["mud"], [5.0, 2.0, 0.01])
    # mapping forms: sensor -> list of recordings, terrain -> recording
    assert set(properties_from_recordings({"leg": [a], "whisker": [b]})) == {"floor", "mud"}
    assert set(properties_from_recordings({"floor": a})) == {"floor"}


def test_real_floor_recording_has_no_properties():
    assert properties_from_recordings([rec(["floor"] * 3)]) == {}
    assert properties_from_recordings({"leg": []}) == {}


def test_properties_from_recordings_after_save_and_load(tmp_path):
    a = rec(["floor"] * 3, {META_KEY: {"floor": FLOOR}})
    back = terrainest.load_recording(a.save(tmp_path / "a.npz"))
    assert back == a
    np.testing.assert_array_equal(properties_from_recordings(back)["floor"], [9.0, 0.1, 1e-4])


def test_properties_from_recordings_errors():
    a = rec(["floor"] * 3, {META_KEY: {"floor": FLOOR}})
    other = rec(["floor"] * 3, {META_KEY: {"floor": {**FLOOR, "damping": 0.3}}})
    with pytest.raises(ValueError, match="terrain 'floor' two different properties"):
        properties_from_recordings([a, other])
    bad = rec(["floor"] * 3, {META_KEY: {"floor": {"damping": 0.1}}})
    with pytest.raises(ValueError, match="recording 0: .*lacks"):
        properties_from_recordings([bad])
    with pytest.raises(ValueError, match="must hold Recordings"):
        properties_from_recordings([a, "floor.npz"])
    with pytest.raises(ValueError, match="must be a Recording"):
        properties_from_recordings(3)


def test_as_catalogue_dispatches():
    a = rec(["floor"] * 3, {META_KEY: {"floor": FLOOR}})
    assert as_catalogue(None) is None
    assert set(as_catalogue({"floor": FLOOR})) == {"floor"}
    assert set(as_catalogue({"floor": [9.0, 0.1, 0.0]})) == {"floor"}
    assert set(as_catalogue([a])) == {"floor"}
    assert set(as_catalogue({"leg": [a]})) == {"floor"}
    assert set(as_catalogue(a)) == {"floor"}
    assert as_catalogue([]) == {}
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        as_catalogue({"floor": []})  # an empty entry is a bad entry, not "no recordings"
    with pytest.raises(ValueError, match="catalogue must be None, a mapping"):
        as_catalogue(3.0)


def test_plain_catalogue_is_json_and_round_trips():
    import json

    plain = plain_catalogue({"floor": [9.0, 0.1, 1e-4]})
    assert plain == {"floor": FLOOR}
    assert json.loads(json.dumps(plain)) == plain
    np.testing.assert_array_equal(check_catalogue(plain)["floor"], [9.0, 0.1, 1e-4])
    assert plain_catalogue(None) is None


def test_catalogue_module_imports_no_physics():
    tree = ast.parse(Path(terrainest.catalogue.__file__).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module)
    ours = {m for m in imported if m.startswith("terrainest")}
    assert ours == {"terrainest.recording"}
    assert imported - ours <= {"__future__", "math", "reprlib", "typing", "numpy"}

