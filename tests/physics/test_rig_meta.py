"""Every simulated Recording carries the properties of its course's terrains in its meta."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import terrainest
from terrainest import catalogue
from terrainest.physics.terrain import PROPERTY_NAMES, TERRAINS, Course, terrain_properties


def test_keys_equal_the_catalogue_names():
    assert PROPERTY_NAMES == catalogue.PROPERTY_NAMES


def test_terrain_properties_values():
    out = terrain_properties(["floor", TERRAINS["sand"]])
    assert list(out) == ["floor", "sand"]
    for name, props in out.items():
        t = TERRAINS[name]
        assert list(props) == list(PROPERTY_NAMES)
        assert props == {"log10_stiffness": math.log10(t.youngs_modulus), "damping": t.damping,
                         "roughness_rms": t.roughness_rms}
        assert all(type(v) is float for v in props.values())
    assert set(terrain_properties(TERRAINS)) == set(TERRAINS)
    np.testing.assert_array_equal(catalogue.check_catalogue(out)["floor"],
                                  [math.log10(TERRAINS["floor"].youngs_modulus),
                                   TERRAINS["floor"].damping, TERRAINS["floor"].roughness_rms])


def test_terrain_properties_of_a_course_and_errors():
    wet = dataclasses.replace(TERRAINS["sand"], name="wet_sand", damping=2.0)
    course = Course([("floor", 1.0), (wet, 1.0), ("floor", 1.0)])
    out = terrain_properties(course)
    assert list(out) == ["floor", "wet_sand"] and out["wet_sand"]["damping"] == 2.0
    fake = dataclasses.replace(TERRAINS["sand"], name="floor")
    with pytest.raises(ValueError, match="two different terrains named 'floor'"):
        terrain_properties([TERRAINS["floor"], fake])
    with pytest.raises(ValueError, match="unknown terrain 'ice'"):
        terrain_properties(["ice"])


def _check(rec, names, tmp_path):
    props = rec.meta["terrain_properties"]
    assert props == terrain_properties(names)
    json.dumps(props)
    back = terrainest.load_recording(rec.save(tmp_path / "r.npz"))
    assert back == rec and back.meta["terrain_properties"] == props
    found = catalogue.properties_from_recordings([back])
    assert set(found) == set(props)


def test_whisker_recordings_carry_terrain_properties(tmp_path):
    from terrainest.physics import WhiskerRig

    wet = dataclasses.replace(TERRAINS["sand"], name="wet_sand", damping=2.0)
    rec = WhiskerRig().simulate(Course([("floor", 0.3), (wet, 0.3)]), random_state=0)
    _check(rec, ["floor", wet], tmp_path)
    assert rec.meta["terrain_properties"]["wet_sand"]["damping"] == 2.0


def test_leg_recordings_carry_terrain_properties(tmp_path):
    from terrainest.physics import HexapodLeg

    rec = HexapodLeg().simulate("foam_a", duration=0.3, random_state=0)
    _check(rec, ["foam_a"], tmp_path)


def test_fault_injection_keeps_the_properties():
    from terrainest.physics import WhiskerRig, inject_faults

    rec = WhiskerRig().simulate("grass", duration=0.5, random_state=1)
    faulty = inject_faults(rec, dropout=0.3, random_state=2)
    assert faulty.meta["terrain_properties"] == rec.meta["terrain_properties"]
