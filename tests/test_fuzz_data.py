"""Property-based fuzzing of the data entry points: `Recording`, its windows, `read_csv`,
`load_recording` and the save/load round trips.

Every property either checks a valid result (shapes, values, equality after a round trip) or
that a ValueError/TypeError names the problem. Bounded, derandomised examples.
"""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from fuzzing import fuzz_settings
from terrainest import Recording, load_model, load_recording, read_csv, save_model
from terrainest.physics.faults import Fault, fault_mask, inject_faults
from terrainest.recording import _write_npz

FUZZ = fuzz_settings(40, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

names = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_0123456789", min_size=1, max_size=8)
finite = st.floats(-1e12, 1e12, allow_nan=False, allow_infinity=False)
sample = st.one_of(finite, st.just(math.nan))


@st.composite
def recordings(draw, max_n=60, max_c=4):
    n = draw(st.integers(1, max_n))
    c = draw(st.integers(1, max_c))
    dt = draw(st.lists(st.floats(1e-4, 10.0), min_size=n, max_size=n))
    t = draw(st.floats(-1e3, 1e3)) + np.cumsum(dt)
    signals = draw(hnp.arrays(float, (n, c), elements=sample))
    channels = draw(st.lists(names, min_size=c, max_size=c, unique=True))
    labels = draw(st.lists(st.sampled_from(["", "floor", "sand", "grass", "ünïcode"]),
                           min_size=n, max_size=n))
    meta = draw(st.dictionaries(names, st.one_of(st.integers(-5, 5), finite, names, st.none(),
                                                 st.lists(st.integers(0, 3), max_size=3)), max_size=3))
    return Recording(t, signals, channels, labels, sample_rate=draw(st.floats(0.5, 2000.0)), meta=meta)


# -- construction -----------------------------------------------------------------------------------
@FUZZ
@given(hnp.arrays(float, st.integers(0, 12),
                  elements=st.one_of(finite, st.just(math.nan), st.just(math.inf), st.just(-math.inf))),
       st.integers(1, 3), st.data())
def test_construction_accepts_exactly_valid_time_axes(t, c, data):
    n = t.size
    signals = data.draw(hnp.arrays(float, (n, c), elements=st.one_of(finite, st.just(math.nan))))
    valid = n > 0 and np.all(np.isfinite(t)) and (n == 1 or np.all(np.diff(t) > 0))
    dt_ok = n < 2 or (valid and 1.0 / float(np.median(np.diff(t))) < math.inf)
    if valid and dt_ok:
        rec = Recording(t, signals, [f"c{i}" for i in range(c)])
        assert rec.n_samples == n and rec.n_channels == c
        assert math.isfinite(rec.sample_rate) and rec.sample_rate > 0
        assert not rec.t.flags.writeable and not rec.signals.flags.writeable
        np.testing.assert_array_equal(rec.signals, signals)
        assert rec == rec.replace()
    else:
        with pytest.raises(ValueError, match="t |t must|t is empty|sample_rate"):
            Recording(t, signals, [f"c{i}" for i in range(c)])


@FUZZ
@given(st.integers(1, 20), st.integers(1, 4), st.data())
def test_construction_refuses_bad_signals_channels_labels(n, c, data):
    t = np.arange(n) / 10.0
    good = np.zeros((n, c))
    ch = [f"c{i}" for i in range(c)]
    problem = data.draw(st.sampled_from(
        ["inf", "rows", "ndim", "names", "dup", "empty_name", "labels_len", "labels_type",
         "rate", "meta"]))
    kwargs: dict = {}
    signals, channels, labels = good, ch, None
    if problem == "inf":
        signals = good.copy()
        signals[data.draw(st.integers(0, n - 1)), data.draw(st.integers(0, c - 1))] = \
            data.draw(st.sampled_from([math.inf, -math.inf]))
        match = "infinite"
    elif problem == "rows":
        signals = np.zeros((n + data.draw(st.integers(1, 3)), c))
        match = "signals must have shape"
    elif problem == "ndim":
        signals = np.zeros((n, c, 2))
        match = "signals must have shape"
    elif problem == "names":
        channels = ch + ["extra"]
        match = "channel names"
    elif problem == "dup":
        channels = ["same"] * c if c > 1 else [""]
        match = "unique|non-empty"
    elif problem == "empty_name":
        channels = [""] + ch[1:]
        match = "non-empty strings"
    elif problem == "labels_len":
        labels = ["floor"] * (n + 1)
        match = "labels must have shape"
    elif problem == "labels_type":
        labels = np.arange(n)
        match = "labels must be strings"
    elif problem == "rate":
        kwargs["sample_rate"] = data.draw(st.sampled_from([0.0, -1.0, math.nan, math.inf, "fast"]))
        match = "sample_rate"
    else:
        kwargs["meta"] = {"rng": np.random.default_rng(0)}
        match = "meta must hold only plain values"
    with pytest.raises(ValueError, match=match):
        Recording(t, signals, channels, labels, **kwargs)


# -- windows ----------------------------------------------------------------------------------------
@FUZZ
@given(recordings(), st.integers(1, 70), st.one_of(st.none(), st.integers(1, 70)))
def test_windows_are_exact_slices(rec, length, step):
    X, y = rec.windows(length, step)
    hop = length if step is None else step
    n_win = 0 if rec.n_samples < length else (rec.n_samples - length) // hop + 1
    assert X.shape == (n_win, rec.n_channels, length)
    assert y.shape == (n_win,)
    starts = rec.window_starts(length, step)
    assert starts.shape == (n_win,)
    for k, s in enumerate(starts):
        np.testing.assert_array_equal(X[k], rec.signals[s:s + length].T)
        window_labels = rec.labels[s:s + length].tolist()
        counts = {v: window_labels.count(v) for v in window_labels}
        assert counts[y[k]] == max(counts.values())


@FUZZ
@given(recordings(max_n=10), st.one_of(st.integers(-5, 0), st.floats(0.5, 3.0), st.booleans(),
                                       st.text(max_size=2), st.none()))
def test_windows_refuse_bad_lengths(rec, length):
    if isinstance(length, (int, np.integer)) and not isinstance(length, bool):
        with pytest.raises(ValueError, match="length must be at least 1"):
            rec.windows(length)
    else:
        with pytest.raises(TypeError, match="length must be an integer"):
            rec.windows(length)
    with pytest.raises((TypeError, ValueError), match="step"):
        rec.windows(2, step=0 if isinstance(length, int) else 1.5)


# -- save / load --------------------------------------------------------------------------------------
@FUZZ
@given(recordings())
def test_save_load_round_trip(tmp_path, rec):
    path = rec.save(tmp_path / "rec")
    back = load_recording(path)
    assert back == rec
    assert back.channels == rec.channels and back.sample_rate == rec.sample_rate
    assert back.meta == rec.meta
    again = rec.save(tmp_path / "again.npz")
    assert again.read_bytes() == path.read_bytes()  # deterministic bytes


@FUZZ
@given(st.binary(max_size=400))
@example(b"")
@example(b"PK\x03\x04")
def test_load_recording_refuses_random_bytes(tmp_path, blob):
    path = tmp_path / "random.npz"
    path.write_bytes(blob)
    with pytest.raises(ValueError, match="not a terrainest recording|corrupted"):
        load_recording(path)


@pytest.fixture(scope="module")
def saved_bytes(tmp_path_factory):
    rng = np.random.default_rng(0)
    rec = Recording(np.arange(30) / 10.0, rng.normal(size=(30, 2)), ("a", "b"), ["floor"] * 30,
                    meta={"rig": "test"})
    path = rec.save(tmp_path_factory.mktemp("rec") / "base.npz")
    return rec, path.read_bytes()


@FUZZ
@given(st.data())
def test_load_recording_refuses_mutated_files(tmp_path, saved_bytes, data):
    rec, blob = saved_bytes
    kind = data.draw(st.sampled_from(["flip", "truncate", "insert", "delete"]))
    b = bytearray(blob)
    pos = data.draw(st.integers(0, len(b) - 1))
    if kind == "flip":
        b[pos] ^= data.draw(st.integers(1, 255))
    elif kind == "truncate":
        b = b[:pos]
    elif kind == "insert":
        b[pos:pos] = data.draw(st.binary(min_size=1, max_size=8))
    else:
        del b[pos:pos + data.draw(st.integers(1, 16))]
    path = tmp_path / "mutated.npz"
    path.write_bytes(bytes(b))
    try:
        back = load_recording(path)
    except ValueError as exc:
        assert "corrupted" in str(exc) or "not a terrainest recording" in str(exc) \
            or "format version" in str(exc)
    else:
        assert back == rec  # a mutation the archive format ignores (e.g. in zip padding)


def _rewrite_header(blob: bytes, change) -> bytes:
    """Re-pack a saved recording with its JSON header edited by `change` (a consistent zip)."""
    with np.load(io.BytesIO(blob), allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(str(arrays["header"][()]))
    change(header)
    arrays["header"] = np.array(json.dumps(header))
    out = io.BytesIO()
    _write_npz(out, arrays)
    return out.getvalue()


def test_load_recording_refuses_foreign_and_future_files(tmp_path, saved_bytes):
    _, blob = saved_bytes
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, t=np.arange(3.0), signals=np.zeros((3, 1)))
    with pytest.raises(ValueError, match="missing arrays"):
        load_recording(foreign)
    future = tmp_path / "future.npz"
    future.write_bytes(_rewrite_header(blob, lambda h: h.update(version=99)))
    with pytest.raises(ValueError, match="format version 99"):
        load_recording(future)
    tagged = tmp_path / "tag.npz"
    tagged.write_bytes(_rewrite_header(blob, lambda h: h.update(format="other")))
    with pytest.raises(ValueError, match="format tag"):
        load_recording(tagged)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, t=np.array([{"a": 1}], dtype=object), signals=np.zeros((1, 1)),
             labels=np.array(["x"]), header=np.array("{}"))
    with pytest.raises(ValueError, match="plain arrays|not a terrainest recording"):
        load_recording(pickled)
    with pytest.raises(FileNotFoundError, match="no such recording"):
        load_recording(tmp_path / "absent.npz")


def test_load_recording_refuses_an_edited_header(tmp_path, saved_bytes):
    _, blob = saved_bytes
    path = tmp_path / "edited.npz"
    path.write_bytes(_rewrite_header(blob, lambda h: h.update(sample_rate=1000.0)))
    with pytest.raises(ValueError, match="checksum|corrupted"):
        load_recording(path)


@FUZZ
@given(st.binary(max_size=300))
@example(b"PK\x05\x06" + b"\x00" * 18)
def test_load_model_refuses_random_bytes(tmp_path, blob):
    path = tmp_path / "model.npz"
    path.write_bytes(blob)
    with pytest.raises(ValueError, match="not a terrainest model|corrupted|truncated"):
        load_model(path)


@pytest.fixture(scope="module")
def model_blob(tmp_path_factory):
    from terrainest import EigenFeatureClassifier

    rng = np.random.default_rng(1)
    X = rng.normal(size=(20, 2, 30))
    y = np.array(["a", "b"] * 10)
    X[y == "b"] *= 2.0
    model = EigenFeatureClassifier(random_state=0).fit(X, y)
    path = save_model(model, tmp_path_factory.mktemp("model") / "m.npz")
    return model, X, path.read_bytes()


@FUZZ
@given(st.data())
def test_model_files_round_trip_or_refuse_mutations(tmp_path, model_blob, data):
    model, X, blob = model_blob
    b = bytearray(blob)
    if data.draw(st.booleans()):
        pos = data.draw(st.integers(0, len(b) - 1))
        b[pos] ^= data.draw(st.integers(1, 255))
    else:
        b = b[: data.draw(st.integers(0, len(b) - 1))]
    path = tmp_path / "m.npz"
    path.write_bytes(bytes(b))
    try:
        back = load_model(path)
    except ValueError as exc:
        assert any(w in str(exc) for w in ("corrupted", "not a terrainest model", "truncated",
                                            "digest", "version", "class"))
    else:
        np.testing.assert_array_equal(back.predict_proba(X), model.predict_proba(X))
    path.write_bytes(blob)
    np.testing.assert_array_equal(load_model(path).predict_proba(X), model.predict_proba(X))


# -- read_csv ---------------------------------------------------------------------------------------
@FUZZ
@given(st.integers(2, 30), st.integers(1, 3), st.booleans(), st.data())
def test_read_csv_round_trips_generated_logs(tmp_path, n, c, with_label, data):
    t = np.cumsum(data.draw(st.lists(st.floats(1e-3, 5.0), min_size=n, max_size=n)))
    values = data.draw(hnp.arrays(float, (n, c), elements=sample))
    labels = data.draw(st.lists(st.sampled_from(["floor", "sand", "wet grass"]), min_size=n, max_size=n))
    cols = [f"ch{i}" for i in range(c)]
    header = ["time"] + cols + (["terrain"] if with_label else [])
    lines = [",".join(header)]
    for k in range(n):
        cells = [repr(float(t[k]))] + ["" if math.isnan(v) else repr(float(v)) for v in values[k]]
        lines.append(",".join(cells + ([labels[k]] if with_label else [])))
    path = tmp_path / "log.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    rec = read_csv(path, label="terrain" if with_label else None)
    np.testing.assert_array_equal(rec.t, t)
    np.testing.assert_array_equal(rec.signals, values)
    assert rec.channels == tuple(cols)
    if with_label:
        assert rec.labels.tolist() == labels
    sub = read_csv(path, channels=cols[::-1], terrain="floor")
    np.testing.assert_array_equal(sub.signals, values[:, ::-1])
    assert set(sub.labels.tolist()) == {"floor"}


csv_chars = st.sampled_from(list("0123456789.,-+e\n\r \"';\tnaNinfxyz") + ["time", "é", "\x00"])


@FUZZ
@given(st.lists(csv_chars, max_size=120).map("".join), st.booleans())
@example("time,a\n1,2\n1,3\n", False)
@example("time,a\n1,inf\n", False)
@example("time,a\nnan,1\n", False)
@example("time,a\n0,1\n1,2,3\n", False)
@example("\ufefftime,a\n0,1\n", False)
@example("time,x,x\n0,1,2\n", False)
@example("time,x\n0,1\n1e-320,2\n", False)
def test_read_csv_on_garbage_gives_a_recording_or_a_clear_error(tmp_path, text, header):
    path = tmp_path / "garbage.csv"
    path.write_text(("time,a,b\n" if header else "") + text, encoding="utf-8", errors="surrogatepass")
    try:
        rec = read_csv(path)
    except ValueError as exc:
        msg = str(exc)
        file_problems = ("time column", "no column", "empty", "no data rows", "could not be parsed",
                         "time must increase", "not a readable CSV", "no signal columns")
        record_problems = ("channel names must be unique", "non-empty strings", "sample_rate")
        if any(w in msg for w in file_problems):
            assert str(path) in msg  # ... and says which file
        else:
            assert any(w in msg for w in record_problems), msg
    else:
        assert rec.n_samples >= 1
        assert np.all(np.isfinite(rec.t)) and np.all(np.diff(rec.t) > 0)
        assert not np.isinf(rec.signals).any()


@FUZZ
@given(st.binary(max_size=200))
def test_read_csv_on_binary_files(tmp_path, blob):
    path = tmp_path / "binary.csv"
    path.write_bytes(blob)
    try:
        read_csv(path)
    except ValueError as exc:
        assert str(path) in str(exc)


@FUZZ
@given(st.one_of(st.floats(max_value=0.0), st.just(math.nan), st.just(math.inf), st.text(max_size=3)))
def test_read_csv_refuses_absurd_sample_rates(tmp_path, rate):
    path = tmp_path / "ok.csv"
    path.write_text("time,a\n0,1\n0.1,2\n")
    with pytest.raises(ValueError, match="sample_rate"):
        read_csv(path, sample_rate=rate)


def test_read_csv_refuses_a_resampled_grid_too_large(tmp_path):
    path = tmp_path / "ok.csv"
    path.write_text("time,a\n0,1\n1000,2\n")
    with pytest.raises(ValueError, match="sample_rate"):
        read_csv(path, sample_rate=1e15)


def test_subnormal_time_steps_are_blamed_on_the_time_axis():
    with pytest.raises(ValueError, match="time step|spacing"):
        Recording([0.0, 1e-320], [[1.0], [2.0]], ("a",))


# -- inject_faults ------------------------------------------------------------------------------------
FAULT_SIZES = {"offset": st.floats(-10, 10), "gain": st.floats(-10, 10), "drift": st.floats(-10, 10),
               "flatline": st.floats(-10, 10), "bump": st.floats(0, 10),
               "stuck": st.none(), "dropout": st.none()}
KEYWORD_FAULTS = {"dropout": st.floats(0, 0.9), "bumps": st.floats(0, 10), "stuck": st.floats(0, 0.9),
                  "flatline": st.floats(0, 0.9), "drift": st.floats(0, 100)}


@st.composite
def fault_schedules(draw, rec):
    span = float(rec.t[-1] - rec.t[0])
    schedule = []
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.sampled_from(sorted(FAULT_SIZES)))
        onset = draw(st.one_of(st.none(), st.floats(float(rec.t[0]) - 1.0, float(rec.t[-1]) + 1.0)))
        duration = None if kind == "bump" else draw(st.one_of(st.none(), st.floats(1e-3, span + 2.0)))
        channels = draw(st.one_of(st.none(), st.lists(st.sampled_from(rec.channels), min_size=1, unique=True)))
        schedule.append(Fault(kind, draw(FAULT_SIZES[kind]), onset, duration, channels))
    return schedule


def _covers_a_sample(fault, t):
    onset = t[0] if fault.onset is None else fault.onset
    end = math.inf if fault.duration is None else onset + fault.duration
    return bool(np.any((t >= onset) & (t < end)))


@FUZZ
@given(recordings(max_n=80, max_c=3), st.data())
def test_inject_faults_changes_only_the_samples_of_the_faults_it_records(rec, data):
    rec = rec.replace(meta={})
    schedule = data.draw(fault_schedules(rec))
    keywords = data.draw(st.fixed_dictionaries({}, optional=KEYWORD_FAULTS))
    seed = data.draw(st.integers(0, 2**32))
    if not all(_covers_a_sample(f, rec.t) for f in schedule):
        with pytest.raises(ValueError, match="covers no sample"):
            inject_faults(rec, faults=schedule, random_state=seed, **keywords)
        return
    out = inject_faults(rec, faults=schedule, random_state=seed, **keywords)
    assert out == inject_faults(rec, faults=schedule, random_state=seed, **keywords)
    assert np.array_equal(out.t, rec.t) and out.channels == rec.channels
    assert np.array_equal(out.labels, rec.labels)
    json.dumps(out.meta, allow_nan=False)
    assert {f["fault"] for f in out.meta["faults"] if "fault" in f} == set(range(len(schedule)))
    for c, name in enumerate(rec.channels):
        untouched = ~fault_mask(out, channel=name)
        np.testing.assert_array_equal(out.signals[untouched, c], rec.signals[untouched, c])
    lost = np.isnan(out.signals) & ~np.isnan(rec.signals)
    for c, name in enumerate(rec.channels):
        assert not (lost[:, c] & ~fault_mask(out, "dropout", channel=name) & ~fault_mask(out, "stuck", channel=name)).any()
