"""Terrain catalogue: completeness, units, the published values it claims, Course."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from terrainest.physics import (SEED_A_TERRAINS, SEED_B_TERRAINS, TERRAINS, Course, Terrain,
                                get_terrain, gibson_ashby_foam)


def test_catalogue_has_both_seeds_terrains():
    expected = {"floor", "sand", "foam_a", "foam_b", "foam_c", "foam_d",
                "cobblestone", "brick", "grass", "carpet"}
    assert expected <= set(TERRAINS)
    assert set(SEED_A_TERRAINS) | set(SEED_B_TERRAINS) == expected
    for name, terrain in TERRAINS.items():
        assert terrain.name == name
        assert terrain.source and terrain.description


def test_seed_a_foam_densities_and_gibson_ashby():
    densities = {"foam_a": 80.0, "foam_b": 32.0, "foam_c": 89.0, "foam_d": 37.0}
    for name, rho in densities.items():
        foam = TERRAINS[name]
        assert foam.kind == "foam" and foam.density == rho
        rel = rho / 1200.0
        assert foam.youngs_modulus == pytest.approx(45e6 * rel**2)
        assert foam.plateau_stress == pytest.approx(0.05 * foam.youngs_modulus)
        assert foam.densification_strain == pytest.approx(1 - 1.4 * rel)
        assert math.isfinite(foam.layer_thickness)
    # denser foam is stiffer (E ~ rho^2)
    e = {n: TERRAINS[n].youngs_modulus for n in densities}
    assert e["foam_c"] > e["foam_a"] > e["foam_d"] > e["foam_b"]
    assert e["foam_c"] / e["foam_b"] == pytest.approx((89 / 32) ** 2)


def test_sand_bekker_values_from_wong():
    sand = TERRAINS["sand"]
    assert sand.kind == "granular"
    assert (sand.bekker_n, sand.bekker_kc, sand.bekker_kphi) == (1.1, 990.0, 1528430.0)


def test_units_are_plausible():
    for t in TERRAINS.values():
        assert 1e3 < t.youngs_modulus < 1e12  # Pa
        assert 0 <= t.friction <= 1.5
        assert 0 <= t.roughness_rms < 0.05  # m
        assert 0 < t.damping < 5  # s/m
        assert t.contact_exponent in (1.0, 1.1, 1.5)
    assert TERRAINS["cobblestone"].feature_kind == "cobbles"
    assert TERRAINS["brick"].feature_height < 0  # joints are grooves


def test_replace_makes_new_terrains_and_validates():
    strips = dataclasses.replace(TERRAINS["floor"], name="floor_strips", obstacle_spacing=0.5,
                                 obstacle_height=0.005, obstacle_width=0.02)
    assert strips.obstacle_spacing == 0.5 and TERRAINS["floor"].obstacle_spacing == math.inf
    with pytest.raises(ValueError, match="youngs_modulus"):
        dataclasses.replace(TERRAINS["sand"], youngs_modulus=float("nan"))
    with pytest.raises(ValueError, match="damping"):
        dataclasses.replace(TERRAINS["sand"], damping=-1.0)
    with pytest.raises(ValueError, match="kind"):
        dataclasses.replace(TERRAINS["sand"], kind="lava")
    with pytest.raises(ValueError, match="reserved"):
        dataclasses.replace(TERRAINS["sand"], name="new")
    with pytest.raises(ValueError, match="granular"):
        dataclasses.replace(TERRAINS["sand"], bekker_kphi=0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        TERRAINS["sand"].damping = 1.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        TERRAINS["mud"] = TERRAINS["sand"]  # type: ignore[index]


def test_to_dict_round_trip_is_json():
    for t in TERRAINS.values():
        d = json.loads(json.dumps(t.to_dict()))
        assert Terrain.from_dict(d) == t
    with pytest.raises(ValueError, match="unknown Terrain fields"):
        Terrain.from_dict({**TERRAINS["floor"].to_dict(), "colour": "grey"})


def test_get_terrain_unknown_lists_catalogue():
    assert get_terrain("sand") is TERRAINS["sand"]
    with pytest.raises(ValueError, match="unknown terrain 'mud'.*floor"):
        get_terrain("mud")
    with pytest.raises(TypeError):
        get_terrain(3)


def test_gibson_ashby_bad_density():
    with pytest.raises(ValueError, match="density"):
        gibson_ashby_foam(0.0)


def test_course():
    course = Course([("floor", 10.0), (TERRAINS["sand"], 5)])
    assert course.duration == 15.0 and course.boundaries == (0.0, 10.0)
    assert course.terrain_at(9.99).name == "floor" and course.terrain_at(10.0).name == "sand"
    assert course.terrain_at(100.0).name == "sand"
    labels = course.labels_at(np.array([0.0, 10.5, 14.9]))
    assert labels.tolist() == ["floor", "sand", "sand"]
    assert [t.name for t in course.terrains] == ["floor", "sand"]
    assert Course.of("sand", 3.0).duration == 3.0
    cut = course.fit_to(12.0)
    assert [(t.name, d) for t, d in cut] == [("floor", 10.0), ("sand", 2.0)]
    longer = course.fit_to(40.0)
    assert longer.duration == pytest.approx(40.0)
    assert [t.name for t, _ in longer] == ["floor", "sand", "floor", "sand", "floor"]
    with pytest.raises(ValueError, match="duration is required"):
        Course.of("sand")


@pytest.mark.parametrize("segments, match", [
    ([], "at least one"),
    ([("floor", 0.0)], "positive"),
    ([("floor", float("nan"))], "positive"),
    ([("mud", 1.0)], "unknown terrain"),
    ([("floor",)], "pair"),
    ([("floor", "abc")], "number"),
])
def test_course_errors(segments, match):
    with pytest.raises(ValueError, match=match):
        Course(segments)


def test_course_json_round_trip(tmp_path):
    wet = dataclasses.replace(TERRAINS["sand"], name="wet_sand", bekker_kphi=2.5e6)
    course = Course([("floor", 2.0), (wet, 3.0)])
    path = tmp_path / "course.json"
    path.write_text(json.dumps(course.to_dict()))
    back = Course.load(path)
    assert back == course
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="not a JSON course"):
        Course.load(tmp_path / "bad.json")
    (tmp_path / "bad2.json").write_text('{"segments": [{"terrain": "floor"}]}')
    with pytest.raises(ValueError, match="needs \"terrain\" and \"duration\""):
        Course.load(tmp_path / "bad2.json")
