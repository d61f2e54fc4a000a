"""Every protocol the command line offers takes ``quick`` (nothing here runs a protocol), and
the quick settings of the borealtc, leg-calibration and model protocols reach their data."""

from __future__ import annotations

import importlib
import inspect
import json
from types import SimpleNamespace

import numpy as np
import pytest

from terrainest.cli import PROTOCOLS


@pytest.mark.parametrize("name", sorted(PROTOCOLS))
def test_every_protocol_takes_quick_as_a_keyword_that_defaults_to_false(name):
    run = importlib.import_module(PROTOCOLS[name]).run
    params = inspect.signature(run).parameters
    assert "quick" in params, f"protocol {name!r} has no quick"
    assert params["quick"].kind is inspect.Parameter.KEYWORD_ONLY
    assert params["quick"].default is False
    assert "quick : bool" in inspect.getdoc(run), f"protocol {name!r} does not document quick"


class _Stop(Exception):
    pass


def test_quick_leg_calibration_simulates_half_the_time(monkeypatch):
    from terrainest.evaluation import leg_calibration

    durations = []

    class FakeLeg:
        def __init__(self, **kw):
            pass

        def simulate(self, terrain, *, duration, random_state):
            durations.append(duration)
            raise _Stop

    monkeypatch.setattr(leg_calibration, "HexapodLeg", FakeLeg)
    for quick in (False, True):
        with pytest.raises(_Stop):
            leg_calibration.run(seed=0, quick=quick)
    assert durations == [120.0, 60.0]


# -- borealtc: a fake data set and estimator, so only the protocol's loop runs -------------------
def _fake_runs(n_per_class=3):
    runs = []
    for terrain in ("ice", "snow"):
        for _ in range(n_per_class):
            runs.append(SimpleNamespace(terrain=terrain, imu=terrain, pro=terrain))
    return runs


class _FakeEstimator:
    def __init__(self, sensors):
        self.sensors = sensors
        self.fusion_weights_ = {s: 1.0 for s in sensors}
        self.solo_weights_ = {s: 1.0 for s in sensors}

    def fit(self, recordings):
        return self

    def run_subsets(self, recordings, subsets):
        return {tuple(sub): self.run({s: recordings[s] for s in sub}) for sub in subsets}

    def run(self, recordings):
        truth = next(iter(recordings.values()))
        n = 4
        probs = np.tile([0.9, 0.1] if truth == "ice" else [0.2, 0.8], (n, 1))
        return SimpleNamespace(correct=lambda: np.ones(n, dtype=bool), hypotheses=("ice", "snow"),
                               truth=np.full(n, truth), sensor_probs={s: probs for s in recordings})


@pytest.fixture
def fake_borealtc(monkeypatch):
    import terrainest.borealtc
    from terrainest.evaluation import borealtc

    monkeypatch.setattr(terrainest.borealtc, "load_borealtc", lambda data: _fake_runs())
    monkeypatch.setattr(borealtc, "make_estimator", lambda sensors, **kw: _FakeEstimator(sensors))
    return borealtc


def test_quick_borealtc_takes_the_first_two_splits_of_the_full_protocol(fake_borealtc):
    full = fake_borealtc.run(seed=3)
    quick = fake_borealtc.run(seed=3, quick=True)
    assert full["setup"]["splits"] == 10 and quick["setup"]["splits"] == 2
    for name in ("imu", "pro", "fused"):
        assert len(quick[name]["fusion_weights"]) == 2
        assert quick[name]["filtered_accuracy"]["per_split"] == [1.0, 1.0]
    # the splits given win over quick
    assert fake_borealtc.run(seed=3, quick=True, splits=4)["setup"]["splits"] == 4


def test_borealtc_scores_the_fused_single_window_call(fake_borealtc):
    res = fake_borealtc.run(seed=0, splits=1)
    for name in ("imu", "pro", "fused"):
        assert res[name]["window_accuracy"]["mean"] == 1.0  # the argmax of the fake posteriors
    with pytest.raises(ValueError, match="splits must be a positive integer"):
        fake_borealtc.run(seed=0, splits=0)


# -- model: a fake estimator on a fake dataset folder -------------------------------------------
def test_quick_model_protocol_scores_the_first_recording_of_every_terrain(tmp_path, monkeypatch):
    import terrainest.datasets
    from terrainest.estimator import TerrainEstimator
    from terrainest.evaluation import model_eval

    seen = []

    class Fitted(TerrainEstimator):
        classes_ = ("floor", "sand")
        sensor_names_ = ("leg",)

        def run(self, recordings):
            rec = recordings["leg"]
            seen.append(rec)
            n = 5
            return SimpleNamespace(time_since_switch=lambda: np.arange(n, dtype=float) * 1.5,
                                   correct=lambda known: np.ones(n, dtype=bool),
                                   map=np.full(n, rec.split("-")[0]))

    (tmp_path / "manifest.json").write_text(json.dumps({"config": {"rig": "leg"}}))
    data = {"floor": ["floor-0", "floor-1", "floor-2"], "sand": ["sand-0", "sand-1"]}
    monkeypatch.setattr(terrainest.datasets, "load_dataset", lambda folder: data)
    full = model_eval.run(model=Fitted(), data=tmp_path)
    assert seen == ["floor-0", "floor-1", "floor-2", "sand-0", "sand-1"] and "quick" not in full
    seen.clear()
    quick = model_eval.run(model=Fitted(), data=tmp_path, quick=True)
    assert seen == ["floor-0", "sand-0"] and quick["quick"] is True
    assert quick["sensors"]["leg"]["floor"]["filtered_accuracy"] == 1.0
