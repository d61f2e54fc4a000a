"""Seed B's Fig. 11 through the estimator, and Table I's operating point M_disc = 20."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.evaluation.seed_b_detection import SEED_M_DISC, detection_rates
from terrainest.evaluation.seed_b_estimator import SETTLE_S, estimator_disturbance
from terrainest.evaluation.whisker_data import synthetic_whisker_recordings
from terrainest.recording import Recording


@pytest.fixture(scope="module")
def data():
    train = synthetic_whisker_recordings(("cobblestone", "grass", "floor", "carpet"),
                                         n_recordings=2, duration=40.0, random_state=0)
    test = synthetic_whisker_recordings(("cobblestone", "grass", "floor", "carpet"),
                                        duration=30.0, random_state=1)
    return train, test


def _knocked(rec: Recording, every_s: float, rng: np.random.Generator) -> Recording:
    """`rec` with a decaying two-sided knock (a strip under the whisker) every `every_s` s."""
    X = rec.signals.copy()
    fs = rec.sample_rate
    sd = X.std(axis=0)
    t = np.arange(int(0.8 * fs)) / fs
    ring = np.exp(-t / 0.15) * np.sin(2 * np.pi * 6.0 * t)
    for start in np.arange(1.0, rec.t[-1] - 1.0, every_s):
        i = int(start * fs)
        X[i:i + ring.size] += 40.0 * sd * ring[:, None] * rng.uniform(0.5, 1.0, X.shape[1])
    return Recording(rec.t, X, rec.channels, labels=rec.labels, sample_rate=rec.sample_rate)


def test_the_estimator_reads_clean_floor_as_floor_and_reports_strips(data):
    train, test = data
    knocked = [_knocked(r, 6.0, np.random.default_rng(2)) for r in test["floor"]]
    out = estimator_disturbance(train, test["floor"], knocked, random_state=0)
    assert out["terrain"] == "floor" and out["settle_s"] == SETTLE_S
    steady = int((test["floor"][0].t[-1] - SETTLE_S) / 0.75)
    for key in ("clean", "disturbed"):
        assert abs(out[key]["n_windows"] - steady) <= 3
        assert 0.0 <= out[key]["accuracy"] <= 1.0 and 0.0 <= out[key]["called_new"] <= 1.0
    assert out["clean"]["accuracy"] >= 0.9
    assert out["clean"]["called_new"] <= 0.1
    again = estimator_disturbance(train, test["floor"], knocked, random_state=0)
    assert again == out
    with pytest.raises(ValueError, match="known terrains"):
        estimator_disturbance(train, test["floor"], knocked, terrain="carpet")


def test_table_1_reports_seed_bs_operating_point(data):
    train, test = data
    out = detection_rates(train, test, held_out=("carpet",))
    res = out["held_out"]["carpet"]
    at = out["m_disc"].index(SEED_M_DISC)
    assert res["new_detected_at_20"] == res["new_detected"][at]
    assert res["known_flagged_at_20"] == res["known_flagged"][at]
    grid = detection_rates(train, test, held_out=("carpet",), m_disc=(3.0, 4.0))
    assert "new_detected_at_20" not in grid["held_out"]["carpet"]
