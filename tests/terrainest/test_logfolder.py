"""load_log_folder: the two layouts, the configuration, one rate per sensor, errors, BorealTC."""

from __future__ import annotations

import json

import numpy as np
import pytest

from terrainest import read_csv
from terrainest.logfolder import DEFAULT_SENSOR, FolderConfig, LogFolder, load_log_folder

FREQ = {"sand": 5.0, "grass": 13.0}


def write_log(path, columns, t, rng, freq=5.0, text=None):
    """A CSV log with a time column and sine channels (plus a text column if asked)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    header = ["time", *columns] + (["note"] if text else [])
    lines = [",".join(header)]
    for k, tk in enumerate(t):
        cells = [repr(float(tk))] + [repr(float(np.sin(2 * np.pi * freq * tk + j) + 0.1 * rng.normal()))
                                     for j in range(len(columns))]
        lines.append(",".join(cells + ([text] if text else [])))
    path.write_text("\n".join(lines) + "\n")
    return path


def regular(rate, seconds, start=0.0):
    return start + np.arange(int(rate * seconds)) / rate


def jittered(rate, seconds, rng):
    return np.cumsum(np.full(int(rate * seconds), 1.0 / rate) * rng.uniform(0.9, 1.1, int(rate * seconds)))


@pytest.fixture
def sensor_folder(tmp_path):
    """sand: runs 00 (imu + pro) and 01 (pro only); grass: run 00 (imu + pro)."""
    rng = np.random.default_rng(0)
    root = tmp_path / "logs"
    for terrain, keys in (("sand", ("00", "01")), ("grass", ("00",))):
        for key in keys:
            if (terrain, key) != ("sand", "01"):
                write_log(root / terrain / f"imu_{key}.csv", ["ax", "ay"], regular(100.0, 3.0), rng,
                          FREQ[terrain])
            write_log(root / terrain / f"pro_{key}.csv", ["cur"], regular(6.5, 3.0), rng, 1.0)
    return root


def test_sensor_layout_pairs_files_by_run(sensor_folder):
    folder = load_log_folder(sensor_folder)
    assert isinstance(folder, LogFolder) and len(folder) == 3
    assert folder.sensors == ("imu", "pro")
    assert folder.sample_rates == {"imu": 100.0, "pro": 6.5}
    assert folder.terrains == ("grass", "sand")
    assert [r.name for r in folder] == ["grass/00", "sand/00", "sand/01"]
    run = folder["sand/00"]
    assert run.terrain == "sand" and run.key == "00" and set(run.sensors) == {"imu", "pro"}
    imu = run.sensors["imu"]
    assert imu.channels == ("ax", "ay") and set(imu.labels) == {"sand"}
    assert imu.meta["run"] == "sand/00" and imu.meta["source"].endswith("imu_00.csv")
    assert imu == read_csv(sensor_folder / "sand" / "imu_00.csv", terrain="sand").replace(
        meta=imu.meta, sample_rate=100.0)
    assert set(folder["sand/01"].sensors) == {"pro"}  # used with the sensor it has
    with pytest.raises(TypeError):
        run.sensors["lidar"] = imu  # a run is read-only; course() gives a dict of its own


def test_recordings_are_aligned_by_position(sensor_folder):
    folder = load_log_folder(sensor_folder)
    recs = folder.recordings()
    assert [r.meta["run"] for r in recs["imu"]] == ["grass/00", "sand/00"]
    assert [r.meta["run"] for r in recs["pro"]] == ["grass/00", "sand/00", "sand/01"]
    paired = folder.recordings(partial=False)
    assert [r.meta["run"] for r in paired["pro"]] == ["grass/00", "sand/00"]
    some = folder.recordings(["sand/01", 0], sensors=["pro"])
    assert [r.meta["run"] for r in some["pro"]] == ["sand/01", "grass/00"]
    assert folder.course("grass/00") == dict(folder.runs[0].sensors)
    with pytest.raises(ValueError, match="unknown sensors"):
        folder.recordings(sensors=["lidar"])
    with pytest.raises(KeyError, match="no run 'ice/00'"):
        folder.course("ice/00")
    with pytest.raises(IndexError):
        folder.run(7)


def test_run_layout_reads_every_numeric_column_as_one_sensor(tmp_path):
    rng = np.random.default_rng(1)
    for terrain in ("sand", "grass"):
        for run in ("run2", "run10"):
            write_log(tmp_path / terrain / f"{run}.csv", ["a", "b"], regular(50.0, 2.0), rng,
                      text="hello")
    folder = load_log_folder(tmp_path)
    assert folder.sensors == (DEFAULT_SENSOR,) and len(folder) == 4
    assert [r.key for r in folder][:2] == ["run2", "run10"]  # natural order
    rec = folder.runs[0].sensors[DEFAULT_SENSOR]
    assert rec.channels == ("a", "b") and rec.sample_rate == 50.0  # the text column is left out
    assert set(folder.recordings()) == {DEFAULT_SENSOR}


def test_run_layout_with_sensor_groups_from_the_config_file(tmp_path):
    rng = np.random.default_rng(2)
    for terrain in ("sand", "grass"):
        write_log(tmp_path / terrain / "a.csv", ["f1", "f2", "h1"], regular(100.0, 2.0) * 1000, rng)
    (tmp_path / "terrainest.json").write_text(json.dumps({
        "sensors": {"leg": ["f1", "f2"], "whisker": ["h1"]}, "time_unit": "ms"}))
    folder = load_log_folder(tmp_path)
    assert folder.sensors == ("leg", "whisker")
    run = folder.runs[0]
    assert run.sensors["leg"].channels == ("f1", "f2") and run.sensors["whisker"].channels == ("h1",)
    np.testing.assert_array_equal(run.sensors["leg"].t, run.sensors["whisker"].t)
    assert folder.sample_rates == {"leg": 100.0, "whisker": 100.0}
    assert run.sensors["leg"].t[-1] < 2.0  # ms became s


def test_config_argument_wins_and_picks_terrains_and_columns(sensor_folder):
    (sensor_folder / "terrainest.json").write_text(json.dumps({"sensors": {"pro": ["cur"]}}))
    cfg = {"sensors": {"imu": ["ay"]}, "terrains": {"sand": "wet sand"}}
    folder = load_log_folder(sensor_folder, config=cfg)
    assert folder.sensors == ("imu",) and folder.terrains == ("wet sand",)
    assert [r.name for r in folder] == ["sand/00"]  # sand/01 has no imu file
    assert folder.runs[0].sensors["imu"].channels == ("ay",)
    assert set(folder.runs[0].sensors["imu"].labels) == {"wet sand"}
    path = sensor_folder.parent / "mine.json"
    path.write_text(json.dumps({"terrains": ["grass"]}))
    assert load_log_folder(sensor_folder, config=path).terrains == ("grass",)
    assert load_log_folder(sensor_folder).sensors == ("pro",)  # the folder's own file


def test_irregular_stamps_are_brought_to_one_rate_and_fit_accepts_them(tmp_path):
    from terrainest.estimator import TerrainEstimator
    from terrainest.models.spectral import SpectralFeatureClassifier

    rng = np.random.default_rng(3)
    for terrain in ("sand", "grass"):
        for key in ("00", "01"):
            write_log(tmp_path / terrain / f"{key}.csv", ["x"], jittered(200.0, 12.0, rng), rng,
                      FREQ[terrain])
    raw = [read_csv(p) for p in sorted(tmp_path.glob("*/*.csv"))]
    assert len({r.sample_rate for r in raw}) == 4
    folder = load_log_folder(tmp_path)
    recs = folder.recordings()[DEFAULT_SENSOR]
    assert {r.sample_rate for r in recs} == {200.0}
    assert all(r.meta["resampled"] for r in recs)
    est = TerrainEstimator(sensors={DEFAULT_SENSOR: SpectralFeatureClassifier(n_bands=6)}, window=1.0,
                           auto_label=False, random_state=0).fit(folder.recordings())
    trace = est.run(folder.course("sand/00"))
    assert trace.probs.shape[0] > 10


def test_rates_too_far_apart_are_refused_by_sensor_and_file(tmp_path):
    rng = np.random.default_rng(4)
    write_log(tmp_path / "sand" / "imu_00.csv", ["x"], regular(100.0, 1.0), rng)
    write_log(tmp_path / "sand" / "imu_01.csv", ["x"], regular(50.0, 1.0), rng)
    write_log(tmp_path / "sand" / "pro_00.csv", ["y"], regular(5.0, 2.0), rng)
    with pytest.raises(ValueError, match=r"sensor 'imu'.*imu_01.csv at 50 Hz.*rate_tolerance"):
        load_log_folder(tmp_path)
    assert load_log_folder(tmp_path, config={"rate_tolerance": 1.0}).sample_rates["imu"] in (
        50.0, 60.0, 70.0, 80.0, 90.0, 100.0)


def test_layout_can_be_forced(tmp_path):
    rng = np.random.default_rng(5)
    write_log(tmp_path / "sand" / "imu_00.csv", ["x"], regular(10.0, 2.0), rng)
    write_log(tmp_path / "sand" / "imu_01.csv", ["x"], regular(10.0, 2.0), rng)
    assert [r.key for r in load_log_folder(tmp_path)] == ["imu_00", "imu_01"]  # one prefix: runs
    folder = load_log_folder(tmp_path, config={"layout": "sensors"})
    assert folder.sensors == ("imu",) and [r.key for r in folder] == ["00", "01"]


@pytest.mark.parametrize("make, config, exc, match", [
    (lambda root: None, None, ValueError, "holds no terrain folders"),
    (lambda root: (root / "sand").mkdir(), None, ValueError, "no CSV files"),
    (lambda root: None, {"sensor": {}}, ValueError, r"unknown keys \['sensor'\]"),
    (lambda root: None, {"time_unit": "h"}, ValueError, "time_unit must be one of"),
    (lambda root: None, {"layout": "flat"}, ValueError, "layout must be one of"),
    (lambda root: None, {"sensors": {"imu": "ax"}}, ValueError, "non-empty list of column"),
    (lambda root: None, {"terrains": "sand"}, ValueError, "terrains must be a list"),
    (lambda root: None, {"rate_tolerance": -1}, ValueError, "rate_tolerance"),
    (lambda root: None, {"time": ""}, ValueError, "time must be a non-empty string"),
    (lambda root: None, [1, 2], ValueError, "must be a JSON object"),
])
def test_bad_folders_and_configs(tmp_path, make, config, exc, match):
    make(tmp_path)
    if config is not None and not isinstance(config, dict):
        (tmp_path / "terrainest.json").write_text(json.dumps(config))
        config = None
    with pytest.raises(exc, match=match):
        load_log_folder(tmp_path, config=config)


def test_missing_columns_terrains_and_sensors(sensor_folder):
    with pytest.raises(ValueError, match=r"imu_00.csv has no column\(s\) \['az'\]"):
        load_log_folder(sensor_folder, config={"sensors": {"imu": ["ax", "az"]}})
    with pytest.raises(ValueError, match=r"no terrain folder\(s\) \['ice'\]"):
        load_log_folder(sensor_folder, config={"terrains": ["ice", "sand"]})
    with pytest.raises(ValueError, match=r"no files for sensor\(s\) \['lidar'\]"):
        load_log_folder(sensor_folder, config={"sensors": {"imu": ["ax"], "lidar": ["r"]},
                                               "layout": "sensors"})
    with pytest.raises(ValueError, match="no time column 'stamp'"):
        load_log_folder(sensor_folder, config={"time": "stamp"})


def test_missing_paths_and_bad_json(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such folder"):
        load_log_folder(tmp_path / "absent")
    (tmp_path / "f.csv").write_text("time,a\n")
    with pytest.raises(ValueError, match="not a folder"):
        load_log_folder(tmp_path / "f.csv")
    with pytest.raises(FileNotFoundError, match="no such configuration file"):
        load_log_folder(tmp_path, config=tmp_path / "nope.json")
    (tmp_path / "terrainest.json").write_text("{sensors:")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_log_folder(tmp_path)


def test_config_from_mapping_keeps_defaults():
    cfg = FolderConfig.from_mapping({"sensors": {"imu": ["ax"]}})
    assert cfg.sensors == {"imu": ("ax",)} and cfg.time == "time" and cfg.rate_tolerance == 0.01


def test_borealtc_folder(borealtc_dir):
    folder = load_log_folder(borealtc_dir, config={"terrains": {"ICE": "ice", "SNOW": "snow"}})
    assert folder.sensors == ("imu", "pro")
    assert folder.sample_rates == {"imu": 100.0, "pro": 6.5}
    n_imu = len(list((borealtc_dir / "ICE").glob("imu_*.csv"))) + len(
        list((borealtc_dir / "SNOW").glob("imu_*.csv")))
    n_pro = len(list((borealtc_dir / "ICE").glob("pro_*.csv"))) + len(
        list((borealtc_dir / "SNOW").glob("pro_*.csv")))
    recs = folder.recordings()
    assert len(recs["imu"]) == n_imu and len(recs["pro"]) == n_pro == len(folder)
    assert set(folder["ICE/01"].sensors) == {"pro"}  # its imu file is missing
    imu = folder["SNOW/00"].sensors["imu"]
    assert imu.channels == ("wx", "wy", "wz", "ax", "ay", "az") and set(imu.labels) == {"snow"}
    raw = read_csv(borealtc_dir / "SNOW" / "imu_00.csv")
    np.testing.assert_array_equal(imu.signals, raw.signals)  # already on the 100 Hz grid
    np.testing.assert_array_equal(imu.t, raw.t)
    for k in range(n_imu):  # position k is one run in both lists
        assert recs["imu"][k].meta["run"] == recs["pro"][k].meta["run"]
