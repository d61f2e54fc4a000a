"""`seed_b.eigen_neighbours`: which terrain each one is nearest to in the whisker's eigen-space."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.evaluation.seed_b import eigen_neighbours
from terrainest.physics.whisker import WhiskerRig


@pytest.fixture(scope="module")
def recordings():
    rig = WhiskerRig(speed=0.2)
    return {t: [rig.simulate(t, duration=30.0, random_state=k)]
            for k, t in enumerate(("floor", "carpet", "cobblestone"))}


def test_smooth_terrains_are_each_others_nearest_and_distances_are_symmetric(recordings):
    d = eigen_neighbours(recordings)
    assert set(d) == {"floor", "carpet", "cobblestone"}
    assert list(d["carpet"])[0] == "floor" and list(d["floor"])[0] == "carpet"
    assert list(d["cobblestone"].values()) == sorted(d["cobblestone"].values())
    for a in d:
        for b, v in d[a].items():
            assert v == pytest.approx(d[b][a]) and np.isfinite(v) and v > 0


def test_too_few_windows_for_the_covariance_are_refused(recordings):
    short = {t: [r[0].between(0.0, 3.0)] for t, r in recordings.items()}
    with pytest.raises(ValueError, match="cannot estimate"):
        eigen_neighbours(short)
