"""read_csv on the real BorealTC logs and on malformed files."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from terrainest import read_csv


def test_borealtc_first_window_equals_first_150_rows(borealtc_dir):
    path = borealtc_dir / "SNOW" / "imu_00.csv"
    rec = read_csv(path, channels=["ax", "ay", "az"], terrain="snow")
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    first = np.array([[float(r[c]) for c in ("ax", "ay", "az")] for r in rows[:150]])
    X, y = rec.windows(150)
    assert X.shape[1:] == (3, 150)
    np.testing.assert_array_equal(X[0], first.T)
    assert set(y) == {"snow"}
    assert rec.sample_rate == pytest.approx(100.0)
    assert rec.channels == ("ax", "ay", "az")
    assert rec.meta["source"].endswith("imu_00.csv")


def test_borealtc_motor_log_resampled(borealtc_dir):
    path = borealtc_dir / "SNOW" / "pro_00.csv"
    raw = read_csv(path, channels=["curL", "curR"])
    assert raw.sample_rate == pytest.approx(6.5, rel=0.05)
    res = read_csv(path, channels=["curL", "curR"], sample_rate=100.0)
    assert res.sample_rate == 100.0
    np.testing.assert_allclose(np.diff(res.t), 0.01, atol=1e-9)
    # resampled values interpolate the raw ones
    np.testing.assert_allclose(res.signals[0], raw.signals[0])
    np.testing.assert_allclose(np.interp(res.t, raw.t, raw.signals[:, 0]), res.signals[:, 0])
    assert res.t[-1] <= raw.t[-1] + 1e-9


def test_every_borealtc_class_reads(borealtc_dir):
    for folder in ("ASPHALT", "FLOORING", "ICE", "SANDY_LOAM", "SNOW"):
        files = sorted((borealtc_dir / folder).glob("imu_*.csv"))
        assert files, folder
        rec = read_csv(files[0], channels=["wx", "wy", "wz", "ax", "ay", "az"], terrain=folder.lower())
        assert rec.n_channels == 6 and rec.n_samples > 150


def write(tmp_path, text, name="log.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_label_column_and_default_channels(tmp_path):
    p = write(tmp_path, "time,a,b,terrain\n0,1,2,sand\n0.1,3,4,sand\n0.2,5,6,floor\n")
    rec = read_csv(p, label="terrain")
    assert rec.channels == ("a", "b")
    assert rec.labels.tolist() == ["sand", "sand", "floor"]
    res = read_csv(p, label="terrain", sample_rate=20.0)
    assert res.labels.tolist() == ["sand", "sand", "sand", "sand", "floor"]


def test_empty_cells_are_lost_samples(tmp_path):
    p = write(tmp_path, "time,a\n0,1\n0.1,\n0.2,3\n")
    rec = read_csv(p)
    assert np.isnan(rec.signals[1, 0])


@pytest.mark.parametrize(
    "text, kwargs, match",
    [
        ("", {}, "empty"),
        ("time,a\n", {}, "no data rows"),
        ("t,a\n0,1\n", {}, "no time column 'time'"),
        ("time,a\n0,1\n", {"channels": ["b"]}, r"no column\(s\) \['b'\]"),
        ("time,a\n0,1\n0.1,abc\n0.2,3\n0.3,x\n", {}, "2 row\\(s\\) could not be parsed: line 3.*line 5"),
        ("time,a\n0,1\n0.1,2,9\n", {}, "line 3: 3 fields"),
        ("time,a\n0,1\n0.2,2\n0.1,3\n", {}, "time must increase; line 4"),
        ("time,a\n0,1\n0,2\n", {}, "time must increase"),
        ("time,a\n0,inf\n", {}, "infinite"),
        ("time,a\n0,1\n", {"sample_rate": 0}, "sample_rate"),
        ("time,a\n0,1\n", {"label": "a", "terrain": "x"}, "not both"),
    ],
)
def test_malformed(tmp_path, text, kwargs, match):
    p = write(tmp_path, text)
    with pytest.raises(ValueError, match=match):
        read_csv(p, **kwargs)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_csv(tmp_path / "absent.csv")


def test_binary_garbage(tmp_path):
    p = tmp_path / "bin.csv"
    p.write_bytes(b"\xff\xfe\x00garbage\x00\x81")
    with pytest.raises(ValueError):
        read_csv(p)
