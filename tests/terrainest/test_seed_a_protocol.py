"""The seed-a protocol's comparison on small stand-in recordings (no leg simulation)."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.evaluation.seed_a import compare
from terrainest.recording import Recording


def _recordings(seed: int, seconds: float = 40.0, fs: float = 100.0) -> list[Recording]:
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * fs)) / fs
    out = []
    for k, name in enumerate(("floor", "sand", "foam_a")):
        force = (1.0 + 0.5 * k) * np.clip(np.sin(2 * np.pi * 1.0 * t), 0, None) \
            + 0.05 * rng.standard_normal(t.size)
        out.append(Recording(t, force[:, None], ("foot_force",), np.full(t.size, name),
                             sample_rate=fs))
    return out


def test_compare_reports_the_default_network_beside_seed_a_own():
    out = compare(_recordings(0), _recordings(1), window_s=2.0, n_reservoirs=1, random_state=0)
    for name in ("reservoir", "reservoir_level", "reservoir_forgetting_0.99", "sd", "metrology"):
        res = out[name]
        assert res["min_terrain_accuracy"] == min(res["per_terrain_accuracy"].values())
    # three terrains of clearly different force amplitude: the default network gets them all
    assert out["reservoir"]["min_terrain_accuracy"] >= 0.9
    assert out["windows"]["window_s"] == 2.0


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), 100.0, "2"])
def test_compare_refuses_a_window_it_cannot_cut(bad):
    with pytest.raises(ValueError, match="window must be a length in s"):
        compare(_recordings(0), _recordings(1), window_s=bad, n_reservoirs=1)
