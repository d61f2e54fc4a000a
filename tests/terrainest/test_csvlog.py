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


# -- time units, one-row files, error locations --------------------------------------------------
@pytest.mark.parametrize("unit, per_second", [("s", 1), ("ms", 10**3), ("us", 10**6), ("ns", 10**9)])
def test_time_unit_converts_to_seconds(tmp_path, unit, per_second):
    stamps = [k * per_second // 100 if per_second > 1 else k / 100 for k in range(4)]  # 10 ms apart
    p = write(tmp_path, "time,a\n" + "".join(f"{s},{k}\n" for k, s in enumerate(stamps)))
    rec = read_csv(p, time_unit=unit)
    np.testing.assert_allclose(rec.t, [0.0, 0.01, 0.02, 0.03], rtol=0, atol=1e-15)
    assert rec.sample_rate == pytest.approx(100.0)


def test_time_unit_ms_matches_the_same_log_in_seconds(tmp_path):
    ms = write(tmp_path, "time,a\n0,1\n10,2\n20,3\n", "ms.csv")
    rec = read_csv(ms, time_unit="ms", sample_rate=200.0)
    assert rec.sample_rate == 200.0 and rec.n_samples == 5
    np.testing.assert_allclose(rec.t, [0, 0.005, 0.01, 0.015, 0.02])


@pytest.mark.parametrize("unit", ["sec", "S", "", None, 1])
def test_unknown_time_unit_is_refused(tmp_path, unit):
    p = write(tmp_path, "time,a\n0,1\n1,2\n")
    with pytest.raises(ValueError, match="time_unit must be one of"):
        read_csv(p, time_unit=unit)


def test_a_text_value_is_reported_by_line_and_column(tmp_path):
    p = write(tmp_path, "time,a,b\n0,1,2\n0.1,2,oops\n0.2,3,4\n")
    with pytest.raises(ValueError, match=r"line 3, column 'b': 'oops' is not a number"):
        read_csv(p)
    with pytest.raises(ValueError, match=r"line 3, column 'time': an empty cell is not a number"):
        read_csv(write(tmp_path, "time,a\n0,1\n,2\n", "t.csv"))
    with pytest.raises(ValueError, match=r"line 2, column 'a': infinite"):
        read_csv(write(tmp_path, "time,a\n0,-inf\n1,2\n", "i.csv"))


def test_a_text_column_that_is_not_read_is_ignored(tmp_path):
    p = write(tmp_path, "time,note,a\n0,start,1\n0.5,,2\n")
    rec = read_csv(p, channels=["a"])
    assert rec.signals[:, 0].tolist() == [1.0, 2.0]


def test_one_data_row_needs_a_sample_rate(tmp_path):
    p = write(tmp_path, "time,a\n0,1\n")
    with pytest.raises(ValueError, match="only one data row.*sample_rate"):
        read_csv(p)
    rec = read_csv(p, sample_rate=50.0)
    assert rec.n_samples == 1 and rec.sample_rate == 50.0


@pytest.mark.parametrize("delimiter", [",,", "", '"', "\n", 3])
def test_bad_delimiter(tmp_path, delimiter):
    p = write(tmp_path, "time,a\n0,1\n1,2\n")
    with pytest.raises(ValueError, match="delimiter"):
        read_csv(p, delimiter=delimiter)


def test_a_folder_is_not_a_csv_file(tmp_path):
    with pytest.raises(ValueError, match="is a folder"):
        read_csv(tmp_path)


# -- the fast parser and the reference parser ----------------------------------------------------
from terrainest import csvlog  # noqa: E402


def parse_both(text, channels=None, label=None, delimiter=","):
    header = csvlog._read_header(None, text, delimiter)
    cols = csvlog._find_columns(None, header, "time", channels, label)
    return csvlog._parse_fast(text, cols, delimiter), csvlog._parse_rows(None, text, cols, delimiter)


@pytest.mark.parametrize("text, kwargs", [
    ("time,a,b\n0,1,2\n0.1,3,4\n", {}),
    ("time,a,b\r\n0,1,2\r\n0.1,3,4\r\n\r\n", {}),
    ("time,a,b\n0,,2\n0.1,3,\n0.2,,\n", {}),
    ("time;a\n0;1.5e-3\n1;-0\n", {"delimiter": ";"}),
    ("time\ta\n0\t 1\n1\tnan\n", {"delimiter": "\t"}),
    ("time,a,terrain\n0,1, sand \n1,2,\n", {"label": "terrain"}),
    ("time,a\n\n0,1\n\n1,2", {}),
])
def test_fast_parser_takes_plain_files_and_agrees(text, kwargs):
    fast, ref = parse_both(text, **kwargs)
    assert fast is not None
    np.testing.assert_array_equal(fast[0], ref[0])
    np.testing.assert_array_equal(fast[1], ref[1])
    assert fast[2] == ref[2]


@pytest.mark.parametrize("text", [
    'time,a\n0,"1"\n1,2\n',          # quotes: csv rules
    "time,a\n0,1\r1,2\r",            # lone carriage returns
    "time,a\n0,1\n , \n1,2\n",       # a blank row is skipped
    "time,a\n0, \n1,2\n",            # a blank cell of spaces
    "time,a\n0,1_0\n1,2\n",          # Python's float reads underscores
    "time,a\n0,١\n1,2\n",            # ... and other digits
])
def test_files_the_fast_parser_leaves_to_the_reference(tmp_path, text):
    fast, ref = parse_both(text)
    assert fast is None
    rec = read_csv(write(tmp_path, text))
    np.testing.assert_array_equal(rec.t, ref[0])
    np.testing.assert_array_equal(rec.signals, ref[1])


def test_borealtc_takes_the_fast_parser(borealtc_dir):
    text = (borealtc_dir / "SNOW" / "pro_00.csv").read_text()
    fast, ref = parse_both(text)
    assert fast is not None
    np.testing.assert_array_equal(fast[0], ref[0])
    np.testing.assert_array_equal(fast[1], ref[1])


from hypothesis import given, strategies as st  # noqa: E402

from fuzzing import fuzz_settings  # noqa: E402

cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=False).map(repr),
    st.integers(-10**20, 10**20).map(str),
    st.sampled_from(["", " ", "nan", "-nan", "NaN", "inf", "1e400", "1e-400", " 2 ", "\t3", "0x10",
                     "1_0", "+.5", "5.", "e3", "abc", "-0", "1,5", '"7"', "٣", "\x0c4", "1e5\x0b"]),
)


@fuzz_settings(60)
@given(st.lists(st.lists(cells, min_size=3, max_size=3), min_size=1, max_size=6),
       st.sampled_from([",", ";", "\t"]), st.sampled_from(["\n", "\r\n"]), st.booleans())
def test_fast_parser_never_disagrees_with_the_reference(rows, delimiter, newline, increasing):
    lines = [delimiter.join(["time", "a", "b"])]
    for k, row in enumerate(rows):
        if increasing:
            row = [str(k)] + row[1:]
        lines.append(delimiter.join(c.replace(",", delimiter) if delimiter == "," else c for c in row))
    text = newline.join(lines) + newline
    header = csvlog._read_header(None, text, delimiter)
    cols = csvlog._find_columns(None, header, "time", None, None)
    fast = csvlog._parse_fast(text, cols, delimiter)
    try:
        ref = csvlog._parse_rows(None, text, cols, delimiter)
    except ValueError:
        assert fast is None
        return
    if fast is not None:
        np.testing.assert_array_equal(fast[0], ref[0])
        np.testing.assert_array_equal(fast[1], ref[1])
        assert np.array_equal(np.signbit(fast[1]), np.signbit(ref[1]))
