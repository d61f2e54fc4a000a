"""The ``logs`` protocol: stratified run splits, the band-power baseline, the report, the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.signal import lfilter

from terrainest.borealtc import default_borealtc_dir
from terrainest.cli import main
from terrainest.evaluation import logs
from terrainest.evaluation.baseline import BandPowerHMMBaseline
from terrainest.logfolder import load_log_folder
from terrainest.recording import Recording

#: AR(1) pole of each terrain's vibration: the terrains differ in their spectra.
POLE = {"grass": 0.3, "sand": 0.75, "gravel": 0.92}
RATE = {"imu": 50.0, "pro": 10.0}


def _signal(terrain, n, channels, rng, run_gain):
    x = lfilter([1.0], [1.0, -POLE[terrain]], rng.normal(size=(n, channels)), axis=0)
    return run_gain * x / np.sqrt(1.0 / (1.0 - POLE[terrain] ** 2))


def _write(path, t, X, names):
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = np.column_stack([t, X])
    np.savetxt(path, rows, delimiter=",", header=",".join(["time", *names]), comments="", fmt="%.6f")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """Three terrains x three runs of 30 s, sensors imu (2 channels, 50 Hz) and pro (1, 10 Hz);
    every run has its own gain (run-to-run variation)."""
    rng = np.random.default_rng(0)
    root = tmp_path_factory.mktemp("logs")
    for terrain in POLE:
        for run in range(3):
            gain = rng.uniform(0.8, 1.25)
            for sensor, names in (("imu", ["ax", "ay"]), ("pro", ["cur"])):
                n = int(30 * RATE[sensor])
                t = np.arange(n) / RATE[sensor]
                _write(root / terrain / f"{sensor}_{run:02d}.csv", t,
                       _signal(terrain, n, len(names), rng, gain), names)
    return root


def test_split_runs_is_stratified_and_keeps_one_run_terrains_for_training():
    terrains = ["a"] * 10 + ["b"] * 3 + ["c"]
    train, test = logs.split_runs(terrains, 0.7, np.random.default_rng(1))
    assert sorted(train + test) == list(range(14)) and not set(train) & set(test)
    assert sum(terrains[i] == "a" for i in test) == 3
    assert sum(terrains[i] == "b" for i in test) == 1
    assert all(terrains[i] != "c" for i in test)
    again = logs.split_runs(terrains, 0.7, np.random.default_rng(1))
    assert again == (train, test)


def test_split_runs_trains_every_sensor_on_every_terrain_it_recorded():
    """Terrain "a" has 4 runs, only one of which recorded the IMU: at 20% training (one run of
    "a" trained on) a plain draw often tests that run, and `fit` would refuse an IMU trained
    on fewer terrains than the motor log."""
    terrains = ["a"] * 4 + ["b"] * 4
    sensors = [frozenset({"pro"})] * 3 + [frozenset({"imu", "pro"})] + [frozenset({"imu", "pro"})] * 4
    plain_miss = 0
    for seed in range(20):
        train, test = logs.split_runs(terrains, 0.2, np.random.default_rng(seed), sensors)
        assert 3 in train and sum(terrains[i] == "a" for i in test) == 3
        plain, _ = logs.split_runs(terrains, 0.2, np.random.default_rng(seed))
        plain_miss += 3 not in plain
    assert plain_miss > 0  # the redraw is what keeps the IMU's run of "a" in training
    # where every draw covers the sensors, the split is the plain one, bit for bit
    full = [frozenset({"imu", "pro"})] * 8
    assert (logs.split_runs(terrains, 0.5, np.random.default_rng(3), full)
            == logs.split_runs(terrains, 0.5, np.random.default_rng(3)))


def test_baseline_filters_better_than_its_single_windows(folder):
    logs_ = load_log_folder(folder)
    train = [r for r in logs_.runs if r.key != "02"]
    base = BandPowerHMMBaseline(window=1.5).fit(logs_.recordings(train))
    assert list(base.classes_) == sorted(POLE)
    window, filtered = [], []
    for r in logs_.runs:
        if r.key == "02":
            out = base.run(logs_.course(r))
            assert out["filtered"].shape == out["window"].shape
            np.testing.assert_allclose(out["filtered"].sum(axis=1), 1.0)
            window.append(base.classes_[np.argmax(out["window"], axis=1)] == out["truth"])
            filtered.append(base.classes_[np.argmax(out["filtered"], axis=1)] == out["truth"])
    assert np.concatenate(filtered).mean() >= np.concatenate(window).mean()
    assert np.concatenate(filtered).mean() > 0.9


def test_baseline_refuses_sensors_with_different_terrains():
    rng = np.random.default_rng(0)
    t = np.arange(300) / 50.0

    def rec(terrain):
        return Recording(t=t, signals=rng.normal(size=(300, 1)), labels=np.full(300, terrain),
                         sample_rate=50.0, channels=("x",))

    with pytest.raises(ValueError, match="different terrains"):
        BandPowerHMMBaseline().fit({"a": [rec("sand"), rec("grass")],
                                    "b": [rec("sand"), rec("gravel")]})


KEYS = ("fused_filtered", "fused_window", "baseline_filtered", "baseline_window", "called_new",
        "created_classes", "fit_s", "run_s")


@pytest.mark.slow  # 33 s: in .ci/run's slow tests
def test_protocol_reports_every_figure_and_does_not_depend_on_workers(folder):
    one = logs.run(data=folder, splits=2, seed=3)
    for key in KEYS:
        assert set(one[key]) == {"mean", "std", "per_split"} and len(one[key]["per_split"]) == 2
    for key in ("fused_filtered", "fused_window", "baseline_filtered", "called_new"):
        assert all(0.0 <= v <= 1.0 for v in one[key]["per_split"])
    assert set(one["per_sensor"]) == {"imu", "pro"}
    assert set(one["per_sensor"]["imu"]) == {"filtered", "filtered_common", "window"}
    # every run has both sensors here: the common runs are all of them
    assert one["fused_filtered_common"] == one["fused_filtered"]
    best = np.maximum(one["per_sensor"]["imu"]["filtered_common"]["per_split"],
                      one["per_sensor"]["pro"]["filtered_common"]["per_split"])
    np.testing.assert_allclose(one["fused_minus_best_sensor"]["per_split"],
                               np.subtract(one["fused_filtered"]["per_split"], best), atol=2e-4)
    assert one["fused_filtered"]["mean"] > 0.8  # three clearly different spectra
    assert one["setup"]["terrains"] == sorted(POLE) and len(one["setup"]["test_runs"][0]) == 3
    counts = np.array(one["confusion"]["counts"])
    assert counts.shape == (3, 4) and counts.sum() > 0
    two = logs.run(data=folder, splits=2, seed=3, workers=2)
    for key in ("fused_filtered", "baseline_filtered", "called_new", "per_class_recall"):
        assert json.dumps(two[key]) == json.dumps(one[key])
    assert two["setup"] == one["setup"]


@pytest.mark.slow
def test_protocol_on_a_dask_cluster_gives_the_figures_of_one_process(folder):
    pytest.importorskip("distributed")
    one = logs.run(data=folder, splits=2, seed=5)
    dask = logs.run(data=folder, splits=2, seed=5, scheduler="local")
    for key in ("fused_filtered", "baseline_filtered", "called_new", "per_class_recall"):
        assert json.dumps(dask[key]) == json.dumps(one[key])


@pytest.mark.slow  # 28 s: in .ci/run's slow tests
def test_open_set_scores_each_left_out_terrain(folder):
    out = logs.run(data=folder, splits=1, seed=0, open_set=True)
    assert set(out["open_set_per_class"]) == set(POLE)
    for key in ("open_set_new_recall", "open_set_false_new", "open_set_auc",
                "open_set_recall_bound"):
        v = out[key]["mean"]
        assert 0.0 <= v <= 1.0 and not math.isnan(v)
    # the terrains differ in their spectra: the belief off the known ones separates a left-out
    # terrain's windows from the others' better than chance
    assert out["open_set_auc"]["mean"] > 0.6
    assert set(out["open_set_per_class"]["sand"]) == {"recall", "false_new", "auc",
                                                      "recall_bound"}


def test_separation_is_the_mann_whitney_auc_and_a_bound_at_the_false_rate():
    from terrainest.evaluation.common import separation

    rng = np.random.default_rng(0)
    new, known = rng.normal(1.0, 1.0, 300), rng.normal(0.0, 1.0, 500)
    auc, bound = separation(new, known, 0.05)
    pairwise = np.mean(new[:, None] > known[None, :])
    assert auc == pytest.approx(pairwise, abs=1e-12)
    assert bound == pytest.approx(np.mean(new > np.quantile(known, 0.95)))
    tied = separation(np.array([1.0, 1.0]), np.array([1.0, np.nan]), 0.05)
    assert tied[0] == 0.5 and tied[1] == 0.0
    assert all(np.isnan(separation(np.array([np.nan]), known, 0.05)))


def test_protocol_refuses_a_folder_without_two_terrains_of_two_runs(folder, tmp_path):
    rng = np.random.default_rng(0)
    for terrain, runs in (("sand", 3), ("grass", 1)):
        for run in range(runs):
            t = np.arange(500) / 50.0
            _write(tmp_path / terrain / f"{run:02d}.csv", t, rng.normal(size=(500, 1)), ["x"])
    with pytest.raises(ValueError, match="two terrains with two or more runs"):
        logs.run(data=tmp_path)
    with pytest.raises(ValueError, match="splits"):
        logs.run(data=folder, splits=0)
    with pytest.raises(ValueError, match="workers"):
        logs.run(data=folder, workers=0)


def test_cli_runs_the_logs_protocol_and_refuses_its_options_elsewhere(folder, capsys):
    assert main(["evaluate", "--protocol", "logs", "--data", str(folder), "--splits", "1",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["setup"]["splits"] == 1 and "baseline_filtered" in out
    assert out["setup"]["train_fraction"] == 0.7
    assert main(["evaluate", "--protocol", "logs", "--data", str(folder), "--splits", "1",
                 "--train-fraction", "0.5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["setup"]["train_fraction"] == 0.5
    assert main(["evaluate", "--protocol", "seed-a", "--open-set"]) == 2
    assert "does not take --open-set" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.skipif(not default_borealtc_dir().is_dir(), reason="BorealTC data not present")
def test_borealtc_through_the_folder_protocol():
    """One BorealTC split through the folder protocol: both sensors at their own rates, every
    figure present, and the split the full run starts with (docs/protocols.md, "logs"): the
    defaults at least as good as the baseline there (89.4% against 88.6%), no window of a
    known terrain called new and no class created."""
    out = logs.run(data=default_borealtc_dir(), splits=1, seed=0)
    assert out["setup"]["sensors"] == ["imu", "pro"]
    assert out["setup"]["sample_rates"] == {"imu": 100.0, "pro": 6.5}
    assert out["setup"]["runs"] == 71 and len(out["setup"]["test_runs"][0]) == 21
    assert out["per_sensor"]["imu"]["filtered"]["mean"] > 0.75
    assert out["baseline_filtered"]["mean"] > 0.8
    assert out["fused_filtered"]["mean"] >= out["baseline_filtered"]["mean"]
    assert out["created_classes"]["mean"] == 0 and out["called_new"]["mean"] <= 0.02
    assert out["fused_minus_best_sensor"]["mean"] >= 0.0


@pytest.mark.slow
@pytest.mark.skipif(not default_borealtc_dir().is_dir(), reason="BorealTC data not present")
def test_a_long_unusual_run_of_a_known_terrain_is_not_a_new_terrain():
    """BorealTC's motor log alone, the split of seed 0 whose test runs hold ICE/01 (24 min, far
    from the other ICE runs to the motor log): before the novelty model's run excess
    (`FeatureNovelty.run_excess_`) the estimator called 29.5% of the split's windows new and
    created a class that does not exist (filtered 43.0%, below the baseline's 44.0%)."""
    config = {"layout": "sensors", "sensors": {"pro": ["curL", "curR", "velL", "velR"]}}
    folder = logs._folder(default_borealtc_dir(), config)
    rng = np.random.default_rng(0)
    for _ in range(7):  # the protocol's seventh split (`logs.run`)
        train, test = logs.split_runs([r.terrain for r in folder.runs], 0.7, rng)
        seed = int(rng.integers(2**31))
    assert "ICE/01" in [f"{folder.runs[i].terrain}/{folder.runs[i].key}" for i in test]
    out = logs.run_split(default_borealtc_dir(), config, train, test, seed)
    assert out["created_classes"] == 0 and out["called_new"] <= 0.02  # here 0 and 0.09%
    assert out["filtered"] >= out["baseline"]["filtered"]  # here 62.4% against 44.0%


@pytest.mark.slow
@pytest.mark.skipif(not default_borealtc_dir().is_dir(), reason="BorealTC data not present")
def test_few_training_runs_do_not_create_terrains_that_do_not_exist():
    """BorealTC with a fifth of every terrain's runs trained on (ASPHALT: one run), the first
    split of seed 0 (`--train-fraction 0.2`): when one terrain's single run made every fold of
    the fusion weights a time block of each run, the weights were learnt within runs (IMU 1.0),
    the filter was overconfident on new runs and the split created 6 classes, with 13.5% of
    known windows called new (fused 59.4% against the baseline's 67.3%)."""
    folder = logs._folder(default_borealtc_dir(), None)
    rng = np.random.default_rng(0)
    train, test = logs.split_runs([r.terrain for r in folder.runs], 0.2, rng,
                                  [frozenset(r.sensors) for r in folder.runs])
    out = logs.run_split(default_borealtc_dir(), None, train, test, int(rng.integers(2**31)))
    assert out["created_classes"] == 0 and out["called_new"] <= 0.03  # here 0 and 1.0%
    assert out["fusion_weights"]["imu"] < 1.0  # here 0.5


def test_a_changed_folder_is_read_again(folder, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    first = logs._folder(copy, None)
    assert logs._folder(copy, None) is first  # unchanged: read once
    shutil.rmtree(copy / "gravel")
    again = logs._folder(copy, None)
    assert again is not first and "gravel" not in again.terrains


def test_window_scores_rank_a_model_that_sees_the_spectra_above_one_that_cannot(folder):
    """The AR poles differ in the spectra, not in level or spread: band powers separate them,
    a model of the windows' means alone cannot."""
    from terrainest.evaluation.log_windows import window_scores
    from terrainest.models.baselines import StdDevClassifier
    from terrainest.models.spectral import SpectralFeatureClassifier

    out = window_scores(folder, {"spectral": lambda: SpectralFeatureClassifier(n_bands=8),
                                 "mean": StdDevClassifier}, seed=0, splits=2)
    assert set(out) == {"imu", "pro"}
    imu = out["imu"]
    assert len(imu["spectral"]["accuracy"]["per_split"]) == 2
    assert imu["spectral"]["accuracy"]["mean"] > 0.8
    assert imu["mean"]["accuracy"]["mean"] < 0.6
    assert imu["spectral"]["log_loss"]["mean"] < imu["mean"]["log_loss"]["mean"]
    again = window_scores(folder, {"spectral": lambda: SpectralFeatureClassifier(n_bands=8)},
                          seed=0, splits=2)
    assert again["imu"]["spectral"]["accuracy"] == imu["spectral"]["accuracy"]
    with pytest.raises(ValueError, match="models is empty"):
        window_scores(folder, {}, seed=0)
