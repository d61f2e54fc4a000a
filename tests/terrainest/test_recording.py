"""Recording: construction checks, windows against a hand computation, exact file round trip."""

from __future__ import annotations

import json
import os
import stat
import zipfile

import numpy as np
import pytest

from terrainest import Recording, load_recording
from terrainest.recording import atomic_savez


def make(n=10, c=2, labels=None, meta=None):
    t = np.arange(n) / 100.0
    signals = np.arange(n * c, dtype=float).reshape(n, c)
    names = tuple(f"ch{k}" for k in range(c))
    return Recording(t, signals, names, labels, sample_rate=100.0, meta=meta)


def test_attributes_and_defaults():
    rec = make()
    assert rec.t.shape == (10,) and rec.signals.shape == (10, 2)
    assert rec.channels == ("ch0", "ch1")
    assert rec.labels.tolist() == [""] * 10
    assert rec.sample_rate == 100.0
    assert rec.duration == pytest.approx(0.1)
    assert rec.meta == {}
    with pytest.raises(ValueError):
        rec.signals[0, 0] = 5.0  # read-only


def test_sample_rate_defaults_to_median_spacing():
    rec = Recording(np.array([0.0, 0.5, 1.0, 1.6]), np.zeros(4), ("x",))
    assert rec.sample_rate == pytest.approx(2.0)


def test_windows_hand_computation():
    labels = ["a"] * 4 + ["b"] * 6
    rec = make(labels=labels)
    X, y = rec.windows(3)
    assert X.shape == (3, 2, 3)
    # X[k, c, j] = signals[3k + j, c]; signals[i, c] = 2 i + c
    for k in range(3):
        for c in range(2):
            assert X[k, c].tolist() == [2.0 * (3 * k + j) + c for j in range(3)]
    assert y.tolist() == ["a", "b", "b"]  # window 1 holds a, b, b
    X2, y2 = rec.windows(4, step=2)
    assert X2.shape == (4, 2, 4)
    assert y2.tolist() == ["a", "a", "b", "b"]  # [0,4) a; [2,6) a a b b: tie -> first; then b

def test_windows_tie_goes_to_first_label():
    rec = make(n=4, labels=["a", "b", "b", "a"])
    _, y = rec.windows(4)
    assert y.tolist() == ["a"]
    rec = make(n=4, labels=["b", "a", "a", "b"])
    _, y = rec.windows(4)
    assert y.tolist() == ["b"]


def test_windows_too_long_gives_empty_panel():
    X, y = make(n=5).windows(6)
    assert X.shape == (0, 2, 6) and y.shape == (0,)


@pytest.mark.parametrize("length, step, exc", [(0, None, ValueError), (2.5, None, TypeError),
                                               (3, 0, ValueError), (True, None, TypeError)])
def test_windows_bad_arguments(length, step, exc):
    with pytest.raises(exc, match="length|step"):
        make().windows(length, step)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(t=np.zeros((2, 2))), "one-dimensional"),
        (dict(t=np.array([0.0, 0.02, 0.01])), "strictly increasing"),
        (dict(t=np.array([0.0, np.nan, 0.02])), "finite"),
        (dict(signals=np.zeros((2, 1))), "shape"),
        (dict(signals=np.array([[0.0], [np.inf], [1.0]])), "infinite"),
        (dict(channels=("a", "b")), "2 channel names"),
        (dict(channels=("",)), "non-empty"),
        (dict(labels=np.array([1, 2, 3])), "strings"),
        (dict(labels=["a", "b"]), "shape"),
        (dict(sample_rate=-1.0), "positive"),
        (dict(meta={"f": object()}), "plain values"),
    ],
)
def test_construction_errors(kwargs, match):
    base = dict(t=np.array([0.0, 0.01, 0.02]), signals=np.zeros((3, 1)), channels=("x",),
                labels=None, sample_rate=100.0, meta=None)
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        Recording(base["t"], base["signals"], base["channels"], base["labels"],
                  sample_rate=base["sample_rate"], meta=base["meta"])


def test_empty_and_duplicate_channels():
    with pytest.raises(ValueError, match="empty"):
        Recording(np.zeros(0), np.zeros((0, 1)), ("x",))
    with pytest.raises(ValueError, match="unique"):
        Recording(np.arange(2.0), np.zeros((2, 2)), ("x", "x"))


def test_nan_allowed_as_lost_sample():
    sig = np.array([[1.0], [np.nan], [2.0]])
    rec = Recording(np.arange(3.0), sig, ("x",))
    assert np.isnan(rec.signals[1, 0])


def test_select_between_replace():
    rec = make(c=3, labels=["a"] * 10)
    sub = rec.select(["ch2", "ch0"])
    assert sub.channels == ("ch2", "ch0")
    np.testing.assert_array_equal(sub.signals[:, 0], rec.signals[:, 2])
    with pytest.raises(ValueError, match="unknown channels"):
        rec.select(["nope"])
    part = rec.between(0.02, 0.05)
    assert part.n_samples == 3 and part.t[0] == pytest.approx(0.02)
    with pytest.raises(ValueError, match="no samples"):
        rec.between(5.0, 6.0)
    with pytest.raises(TypeError, match="unknown fields"):
        rec.replace(colour="red")


def test_round_trip_exact(tmp_path):
    sig = np.random.default_rng(0).normal(size=(50, 3))
    sig[5:9, 1] = np.nan
    rec = Recording(np.arange(50) / 100.0 + 1e-3 * np.pi, sig, ("a", "b", "c"),
                    ["floor"] * 20 + ["sand"] * 25 + [""] * 5, sample_rate=100.0,
                    meta={"rig": "whisker", "speed": 0.2, "seed": 7, "course": [("x", 1.5)],
                          "nested": {"inf": float("inf")}})
    path = rec.save(tmp_path / "rec")
    assert path.name == "rec.npz"
    back = load_recording(path)
    assert back == rec
    assert back.t.tobytes() == rec.t.tobytes()
    assert back.signals.tobytes() == rec.signals.tobytes()
    assert back.meta["course"] == [["x", 1.5]]
    assert back.labels.tolist() == rec.labels.tolist()


def test_save_is_atomic_and_checks_folder(tmp_path):
    rec = make()
    with pytest.raises(ValueError, match="does not exist"):
        rec.save(tmp_path / "missing" / "r.npz")
    rec.save(tmp_path / "r.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.npz"]  # no temporary left over


def test_load_refuses_foreign_corrupt_truncated_and_tampered(tmp_path):
    rec = make()
    good = rec.save(tmp_path / "good.npz")
    # foreign: a plain npz
    np.savez(tmp_path / "foreign.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="not a terrainest recording"):
        load_recording(tmp_path / "foreign.npz")
    # not a zip at all
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(ValueError, match="not a terrainest recording|corrupted"):
        load_recording(tmp_path / "text.npz")
    # truncated
    data = good.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError):
        load_recording(tmp_path / "trunc.npz")
    # tampered: same structure, one signal value changed
    with np.load(good, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["signals"] = arrays["signals"].copy()
    arrays["signals"][0, 0] += 1.0
    np.savez(tmp_path / "tampered.npz", **arrays)
    with pytest.raises(ValueError, match="checksum"):
        load_recording(tmp_path / "tampered.npz")
    # wrong version
    header = json.loads(str(arrays["header"][()]))
    header["version"] = 99
    arrays["header"] = np.array(json.dumps(header))
    np.savez(tmp_path / "version.npz", **arrays)
    with pytest.raises(ValueError, match="version"):
        load_recording(tmp_path / "version.npz")
    with pytest.raises(FileNotFoundError):
        load_recording(tmp_path / "absent.npz")
    assert zipfile.is_zipfile(good)


def test_file_holds_no_pickled_objects(tmp_path):
    path = make(labels=["a"] * 10, meta={"x": 1}).save(tmp_path / "r.npz")
    with np.load(path, allow_pickle=False) as z:  # would raise if an object array were stored
        for k in z.files:
            assert z[k].dtype != object


def test_equal_recordings_give_byte_identical_files(tmp_path):
    import time

    rec = make(labels=["a"] * 10, meta={"seed": 1})
    a = rec.save(tmp_path / "a.npz").read_bytes()
    time.sleep(1.1)  # zip time stamps have a 2 s resolution; ours are fixed
    b = rec.save(tmp_path / "b.npz").read_bytes()
    assert a == b


@pytest.mark.skipif(os.name != "posix", reason="file modes and the umask are POSIX")
@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_saved_files_follow_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        path = make().save(tmp_path / "r.npz")
        atomic_savez(tmp_path / "a.npz", {"x": np.zeros(2)})
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == mode
    assert stat.S_IMODE((tmp_path / "a.npz").stat().st_mode) == mode


def test_a_failed_save_leaves_no_temporary(tmp_path, monkeypatch):
    import terrainest.recording as recording

    def broken(fh, arrays):
        fh.write(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(recording, "_write_npz", broken)
    with pytest.raises(OSError, match="disk full"):
        make().save(tmp_path / "r.npz")
    assert list(tmp_path.iterdir()) == []


def test_scalar_and_object_labels_and_inferred_rate():
    rec = Recording(np.array([0.0, 0.5, 1.0]), np.zeros(3), "x", "sand")
    assert rec.labels.tolist() == ["sand"] * 3 and rec.channels == ("x",)
    assert rec.sample_rate == 2.0
    obj = Recording(np.arange(2.0), np.zeros(2), ("x",), np.array(["a", "b"], dtype=object))
    assert obj.labels.dtype.kind == "U"
    assert Recording(np.zeros(1), np.zeros(1), ("x",)).sample_rate == 1.0
    with pytest.raises(ValueError, match="too small"):
        Recording(np.array([0.0, 1e-320, 2e-320]), np.zeros(3), ("x",))
    with pytest.raises(ValueError, match="number in Hz"):
        Recording(np.arange(2.0), np.zeros(2), ("x",), sample_rate="100")
