"""Tests of the ground profiles: statistics against the terrain parameters, features, obstacles."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from terrainest.physics.profiles import (
    GroundProfile,
    ground_profile,
    obstacles,
    path_profile,
    periodic_features,
    random_roughness,
    rolling_envelope,
)
from terrainest.physics.terrain import TERRAINS


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and stop indices of the runs of True in `mask`."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _correlation_length(h: np.ndarray, dx: float, max_lag: int) -> float:
    """Least-squares fit of log autocorrelation = -lag / l over lags with R > 0.2."""
    h = h - h.mean()
    var = np.mean(h * h)
    lags = np.arange(1, max_lag)
    r = np.array([np.mean(h[:-k] * h[k:]) for k in lags]) / var
    keep = r > 0.2
    u = lags[keep] * dx
    return float(-np.sum(u * u) / np.sum(u * np.log(r[keep])))


@pytest.mark.parametrize("rms, corr", [(1e-3, 5e-3), (3e-3, 0.03), (2e-4, 0.005)])
def test_roughness_matches_rms_and_correlation_length(rms, corr):
    dx = 2.5e-4
    h = random_roughness(800_000, dx, rms=rms, correlation=corr, random_state=1)  # 200 m
    assert h.std() == pytest.approx(rms, rel=0.04)
    assert abs(h.mean()) < 0.05 * rms
    assert _correlation_length(h, dx, int(3 * corr / dx)) == pytest.approx(corr, rel=0.08)


def test_terrain_profile_rms_matches_catalogue():
    for name in ("sand", "grass", "carpet", "floor"):
        terrain = TERRAINS[name]
        p = ground_profile(terrain, 200.0, random_state=2)
        # heterogeneity scales amplitude by a mean-square-one factor per patch
        assert p.height.std() == pytest.approx(terrain.roughness_rms, rel=0.1), name
        assert p.stiffness_factor.mean() == pytest.approx(1.0, abs=3 * terrain.heterogeneity / 25)


def test_cobbles_are_domes_at_the_catalogue_spacing():
    terrain = dataclasses.replace(TERRAINS["cobblestone"], roughness_rms=0.0)
    p = ground_profile(terrain, 30.0, random_state=3)
    starts, stops = _runs(p.height > 1e-4)
    centres = 0.5 * (p.x[starts] + p.x[stops - 1])
    assert np.mean(np.diff(centres)) == pytest.approx(terrain.feature_spacing, rel=0.03)
    peaks = np.array([p.height[a:b].max() for a, b in zip(starts, stops)])
    assert peaks.mean() == pytest.approx(terrain.feature_height, rel=0.05)
    widths = (stops - starts) * p.dx
    assert np.median(widths) == pytest.approx(terrain.feature_width, rel=0.1)
    assert p.height.min() >= 0.0


def test_brick_joints_are_grooves_at_the_catalogue_spacing():
    terrain = dataclasses.replace(TERRAINS["brick"], roughness_rms=0.0)
    p = ground_profile(terrain, 30.0, random_state=4)
    starts, stops = _runs(p.height < -1e-4)
    centres = 0.5 * (p.x[starts] + p.x[stops - 1])
    assert np.mean(np.diff(centres)) == pytest.approx(terrain.feature_spacing, rel=0.03)
    depths = np.array([p.height[a:b].min() for a, b in zip(starts, stops)])
    assert -depths.mean() == pytest.approx(-terrain.feature_height, rel=0.05)
    assert np.median((stops - starts) * p.dx) == pytest.approx(terrain.feature_width, rel=0.15)
    assert p.height.max() <= 0.0


def test_wood_strips_are_present_with_their_size_and_spacing():
    strips = dataclasses.replace(TERRAINS["floor"], name="floor_strips", roughness_rms=0.0,
                                 obstacle_spacing=0.5, obstacle_height=0.005, obstacle_width=0.02)
    p = ground_profile(strips, 100.0, random_state=5)
    starts, stops = _runs(p.height > 1e-4)
    assert 170 <= starts.size <= 230  # about 100 m / 0.5 m
    centres = 0.5 * (p.x[starts] + p.x[stops - 1])
    assert np.mean(np.diff(centres)) == pytest.approx(0.5, rel=0.08)
    assert p.height.max() == pytest.approx(0.005)
    assert np.median((stops - starts) * p.dx) == pytest.approx(0.02, rel=0.05)
    assert not np.any(ground_profile("floor", 10.0, random_state=5).height > 0.004)


def test_profiles_are_deterministic_and_seed_dependent():
    a = ground_profile("cobblestone", 5.0, random_state=11)
    b = ground_profile("cobblestone", 5.0, random_state=11)
    c = ground_profile("cobblestone", 5.0, random_state=12)
    assert np.array_equal(a.height, b.height) and np.array_equal(a.stiffness_factor, b.stiffness_factor)
    assert not np.array_equal(a.height, c.height)
    assert isinstance(a, GroundProfile) and a.height.shape == a.x.shape
    with pytest.raises(ValueError):
        a.height[0] = 1.0  # read-only


def test_path_profile_switches_terrain_at_the_boundary():
    p = path_profile([("floor", -0.5, 2.0), ("grass", 2.0, 6.0)], random_state=6)
    assert p.x[0] == pytest.approx(-0.5) and p.x[-1] >= 6.0
    assert [t.name for t in p.terrains] == ["floor", "grass"]
    np.testing.assert_array_equal(p.terrain_index_at([0.0, 1.9, 2.1, 5.0]), [0, 0, 1, 1])
    floor, grass = p.height[p.x < 2.0], p.height[p.x > 2.0]
    assert grass.std() > 10 * floor.std()
    assert p.height_at(1.0) == pytest.approx(np.interp(1.0, p.x, p.height))


def test_rolling_envelope_bridges_narrow_grooves():
    dx = 1e-5
    x = np.arange(0.0, 0.02, dx)
    h = np.where(np.abs(x - 0.01) < 0.001, -0.005, 0.0)  # 2 mm wide, 5 mm deep
    env = rolling_envelope(x, h, 0.003)
    # a disc of radius r reaches r - sqrt(r^2 - (w/2)^2) into a groove of width w
    expected = -(0.003 - math.sqrt(0.003**2 - 0.001**2))
    assert env.min() == pytest.approx(expected, abs=2 * dx)
    # on gentle ground (slope <= 0.03, curvature radius 10 cm >> r) the disc follows it:
    # on a slope s the lowest point rides r (sqrt(1 + s^2) - 1) ~ 1.4 um high
    smooth = 1e-4 * np.sin(2 * np.pi * x / 0.02)
    np.testing.assert_allclose(rolling_envelope(x, smooth, 0.003), smooth, atol=5e-6)
    assert np.all(rolling_envelope(x, h, 0.05) >= h)  # pooled path stays an upper envelope


def test_features_and_obstacles_helpers():
    x = np.linspace(0.0, 1.0, 4001)
    assert np.all(periodic_features(x, kind="none", spacing=0.1, height=0.01, width=0.05) == 0)
    assert np.all(obstacles(x, spacing=math.inf, height=0.005, width=0.02) == 0)
    with pytest.raises(ValueError, match="kind"):
        periodic_features(x, kind="waves", spacing=0.1, height=0.01, width=0.05)


@pytest.mark.parametrize("kwargs, name", [
    (dict(rms=-1e-3, correlation=0.01), "rms"),
    (dict(rms=1e-3, correlation=0.0), "correlation"),
    (dict(rms=float("nan"), correlation=0.01), "rms"),
])
def test_bad_roughness_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        random_roughness(100, 1e-3, random_state=0, **kwargs)


def test_bad_profile_arguments():
    with pytest.raises(ValueError, match="unknown terrain"):
        ground_profile("lava", 1.0)
    with pytest.raises(ValueError, match="length"):
        ground_profile("floor", 0.0)
    with pytest.raises(ValueError, match="starts at"):
        path_profile([("floor", 0.0, 1.0), ("sand", 1.5, 2.0)])
    with pytest.raises(ValueError, match="radius"):
        rolling_envelope(np.arange(3.0), np.zeros(3), 0.0)
