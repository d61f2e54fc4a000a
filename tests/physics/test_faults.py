"""The fault model (`terrainest.physics.faults`): keyword faults bit-identical to the model
before the split into one function per kind, and scheduled faults (`Fault`) at exact onsets."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from terrainest import Recording
from terrainest._rng import as_generator
from terrainest.physics.faults import FAULT_KINDS, Fault, fault_mask, inject_faults
from terrainest.recording import true_runs


# -- the reference: inject_faults as it was before the split (test-only copy) -------------------------
def _legacy_check_fraction(name: str, value: float, upper: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(value) and 0.0 <= value <= upper):
        raise ValueError(f"{name} must be in [0, {upper}], got {value}")
    return value


def _legacy_stop_time(t: np.ndarray, stop: int, fs: float) -> float:
    """Exclusive end time of the samples ``[.., stop)``: the next sample's time."""
    return float(t[stop]) if stop < t.size else float(t[-1] + 1.0 / fs)


def _legacy_place_runs(rng: np.random.Generator, n: int, target: int, lo: int, hi: int,
                draw_length: Any = None) -> np.ndarray:
    """Boolean mask (n,) with exactly `target` True samples, in runs of `lo`-`hi` samples at
    random places (runs may touch; the last one is shortened to hit `target`). `draw_length`,
    when given, draws a run's length in samples instead (keeping a fault kind's own stream)."""
    mask = np.zeros(n, dtype=bool)
    count = 0
    while count < target:
        length = int(draw_length()) if draw_length is not None else int(rng.integers(lo, hi + 1))
        length = max(1, min(length, n))
        start = int(rng.integers(0, n - length + 1))
        new = ~mask[start:start + length]
        extra = int(new.sum())
        if extra == 0:
            continue
        if count + extra > target:
            keep = np.flatnonzero(new)[: target - count]
            stop = start + int(keep[-1]) + 1
        else:
            stop = start + length
        mask[start:stop] = True
        count = int(mask.sum())
    return mask


def _legacy_channel_sd(signals: np.ndarray) -> np.ndarray:
    """Standard deviation of every channel (NaN ignored); 1 where it is 0 or undefined."""
    with np.errstate(invalid="ignore"):
        scale = np.nanstd(signals, axis=0) if np.isfinite(signals).any() else np.ones(signals.shape[1])
    return np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)


def _legacy_inject_faults(
    recording: Recording,
    *,
    dropout: float = 0.0,
    bumps: float = 0.0,
    stuck: float = 0.0,
    flatline: float = 0.0,
    drift: float = 0.0,
    dropout_length: tuple[float, float] = (0.1, 1.0),
    stuck_length: tuple[float, float] = (0.2, 2.0),
    bump_amplitude: float = 6.0,
    random_state: "int | np.random.Generator | None" = None,
) -> Recording:
    """Copy of inject_faults at commit 98f3698 (before the split), the reference output."""
    if not isinstance(recording, Recording):
        raise TypeError(f"recording must be a Recording, got {type(recording).__name__}")
    dropout = _legacy_check_fraction("dropout", dropout, 0.9)
    bumps = _legacy_check_fraction("bumps", bumps, 10.0)
    stuck = _legacy_check_fraction("stuck", stuck, 0.9)
    flatline = _legacy_check_fraction("flatline", flatline, 0.9)
    drift = _legacy_check_fraction("drift", drift, 100.0)
    bump_amplitude = _legacy_check_fraction("bump_amplitude", bump_amplitude, 1e3)
    lo, hi = (float(v) for v in dropout_length)
    if not (0 < lo <= hi and math.isfinite(hi)):
        raise ValueError(f"dropout_length must be (shortest, longest) s with 0 < shortest <= longest, got {dropout_length}")
    try:
        s_lo, s_hi = (float(v) for v in stuck_length)
    except (TypeError, ValueError):
        raise ValueError(f"stuck_length must be (shortest, longest) s, got {stuck_length!r}") from None
    if not (0 < s_lo <= s_hi and math.isfinite(s_hi)):
        raise ValueError("stuck_length must be (shortest, longest) s with 0 < shortest <= longest, "
                         f"got {stuck_length}")
    rng = as_generator(random_state)
    rng_drop, rng_bump = rng.spawn(2)
    signals = np.array(recording.signals, copy=True)
    n = recording.n_samples
    fs = recording.sample_rate
    t = recording.t
    faults: list[dict[str, Any]] = []

    # Bumps first (they act on the physical signal), then dropout hides samples.
    if bumps > 0:
        duration = n / fs
        n_bumps = int(rng_bump.poisson(bumps * duration))
        scale = _legacy_channel_sd(signals)
        for _ in range(n_bumps):
            start = int(rng_bump.integers(0, n))
            tau = rng_bump.uniform(0.03, 0.08)
            freq = rng_bump.uniform(6.0, 15.0)
            signs = rng_bump.choice([-1.0, 1.0], size=signals.shape[1])
            length = max(1, int(round(5 * tau * fs)))
            stop = min(n, start + length)
            s = np.arange(stop - start) / fs
            shape = np.exp(-s / tau) * np.sin(2 * np.pi * freq * s + np.pi / 2)
            signals[start:stop] += shape[:, None] * (bump_amplitude * scale * signs)[None, :]
            faults.append({"kind": "bump", "start": float(t[start]), "stop": _legacy_stop_time(t, stop, fs)})

    new_kinds = stuck > 0 or flatline > 0 or drift > 0
    if new_kinds:
        # Separate child streams, spawned after the original two: dropout and bumps unchanged.
        rng_stuck, rng_flat, rng_drift = rng.spawn(3)
        sd = _legacy_channel_sd(recording.signals)
        run_lo = max(1, int(round(s_lo * fs)))
        run_hi = max(run_lo, int(round(s_hi * fs)))
        t_end = _legacy_stop_time(t, n, fs)
        if drift > 0:
            signs = rng_drift.choice([-1.0, 1.0], size=signals.shape[1])
            rates = signs * drift * sd / 60.0  # signal units per s
            signals += (t - t[0])[:, None] * rates[None, :]
            for c, name in enumerate(recording.channels):
                faults.append({"kind": "drift", "start": float(t[0]), "stop": t_end,
                               "channel": name, "rate": float(rates[c])})
        if stuck > 0:
            target = int(round(stuck * n))
            for c, name in enumerate(recording.channels):
                mask = _legacy_place_runs(rng_stuck, n, target, run_lo, run_hi)
                for a, b in true_runs(mask):
                    signals[a:b, c] = signals[a - 1, c] if a > 0 else signals[a, c]
                    faults.append({"kind": "stuck", "start": float(t[a]), "stop": _legacy_stop_time(t, b, fs),
                                   "channel": name})
        if flatline > 0:
            target = int(round(flatline * n))
            clean = recording.signals  # the rails of the sensor, not of the drifted signal
            ok = ~np.isnan(clean)
            finite = ok.any(axis=0)
            lows = np.where(finite, np.where(ok, clean, np.inf).min(axis=0), 0.0)
            highs = np.where(finite, np.where(ok, clean, -np.inf).max(axis=0), 0.0)
            for c, name in enumerate(recording.channels):
                mask = _legacy_place_runs(rng_flat, n, target, run_lo, run_hi)
                for a, b in true_runs(mask):
                    value = float(lows[c] if rng_flat.random() < 0.5 else highs[c])
                    signals[a:b, c] = value
                    faults.append({"kind": "flatline", "start": float(t[a]), "stop": _legacy_stop_time(t, b, fs),
                                   "channel": name, "value": value})

    if dropout > 0:
        target = int(round(dropout * n))
        lost = _legacy_place_runs(rng_drop, n, target, 0, 0,
                           draw_length=lambda: round(rng_drop.uniform(lo, hi) * fs))
        signals[lost] = np.nan
        for a, b in true_runs(lost):
            faults.append({"kind": "dropout", "start": float(t[a]), "stop": _legacy_stop_time(t, int(b), fs)})

    meta = recording.meta
    meta["faults"] = list(meta.get("faults", [])) + sorted(faults, key=lambda f: f["start"])
    meta.setdefault("fault_config", [])
    config = {"dropout": dropout, "bumps": bumps, "bump_amplitude": bump_amplitude,
              "dropout_length": [lo, hi]}
    if new_kinds:
        config.update({"stuck": stuck, "flatline": flatline, "drift_sd_per_min": drift,
                       "stuck_length": [s_lo, s_hi]})
    meta["fault_config"].append(config)
    return recording.replace(signals=signals, meta=meta)


def signal(n=3000, c=3, seed=0, t0=0.0, fs=100.0, nan_fraction=0.0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, c)) * np.arange(1, c + 1) + np.arange(c) * 2.5
    if nan_fraction:
        x[rng.random((n, c)) < nan_fraction] = np.nan
    return Recording(t0 + np.arange(n) / fs, x, tuple("abcdefg"[:c]), ["floor"] * n, sample_rate=fs)


LEGACY_CALLS = [
    dict(dropout=0.2),
    dict(bumps=0.5),
    dict(dropout=0.1, bumps=0.3),
    dict(dropout=0.4, dropout_length=(0.05, 0.3)),
    dict(bumps=1.0, bump_amplitude=10.0),
    dict(stuck=0.25),
    dict(flatline=0.3, stuck_length=(0.1, 0.5)),
    dict(drift=2.0),
    dict(dropout=0.2, bumps=0.3, stuck=0.1, flatline=0.1, drift=1.0),
    dict(),
]


@pytest.mark.parametrize("kwargs", LEGACY_CALLS)
@pytest.mark.parametrize("seed, rec_kw", [
    (0, dict()), (7, dict(t0=12.5, fs=50.0, n=1700)), (123, dict(c=1, nan_fraction=0.05)),
    (2**31 - 1, dict(c=2, n=400, seed=3)),
])
def test_keyword_faults_are_bit_identical_to_the_model_before_the_split(kwargs, seed, rec_kw):
    rec = signal(**rec_kw)
    new = inject_faults(rec, **kwargs, random_state=seed)
    old = _legacy_inject_faults(rec, **kwargs, random_state=seed)
    assert np.array_equal(new.signals, old.signals, equal_nan=True)
    assert json.dumps(new.meta, sort_keys=True) == json.dumps(old.meta, sort_keys=True)
    assert new == old
    # a second call on the result (faults appended to faults) too
    again = dict(bumps=0.2, dropout=0.05)
    assert inject_faults(new, **again, random_state=seed + 1) == \
        _legacy_inject_faults(old, **again, random_state=seed + 1)


def test_keyword_faults_leave_a_given_generator_where_the_old_model_left_it():
    rec = signal(n=800)
    g_new, g_old = np.random.default_rng(5), np.random.default_rng(5)
    for kwargs in LEGACY_CALLS[:3] + LEGACY_CALLS[-2:]:
        assert inject_faults(rec, **kwargs, random_state=g_new) == \
            _legacy_inject_faults(rec, **kwargs, random_state=g_old)
    assert g_new.integers(2**62) == g_old.integers(2**62)
    assert g_new.spawn(1)[0].integers(2**62) == g_old.spawn(1)[0].integers(2**62)


# -- scheduled faults -----------------------------------------------------------------------------------
def _sd_mean(rec):
    return np.nanstd(rec.signals, axis=0), np.nanmean(rec.signals, axis=0)


def _entries(out, kind):
    return [f for f in out.meta["faults"] if f["kind"] == kind]


def test_offset_on_one_channel_inside_its_interval():
    rec = signal(t0=5.0)
    out = inject_faults(rec, faults=[Fault("offset", size=-0.5, onset=10.004, duration=3.0, channels=["b"])])
    sd, _ = _sd_mean(rec)
    inside = (rec.t >= 10.004) & (rec.t < 13.004)
    diff = out.signals - rec.signals
    np.testing.assert_allclose(diff[inside, 1], -0.5 * sd[1], rtol=1e-12)
    assert np.all(diff[~inside] == 0) and np.all(diff[:, [0, 2]] == 0)
    (entry,) = _entries(out, "offset")
    assert entry["start"] == pytest.approx(10.01) and entry["stop"] == pytest.approx(13.01)
    assert entry["channel"] == "b" and entry["fault"] == 0 and entry["size"] == -0.5
    assert entry["value"] == pytest.approx(-0.5 * sd[1])
    assert np.array_equal(fault_mask(out, "offset", channel="b"), inside)
    assert not fault_mask(out, "offset", channel="a").any()


def test_gain_scales_the_deviation_from_the_mean():
    rec = signal(n=6000)
    out = inject_faults(rec, faults=[Fault("gain", size=1.5, onset=30.0)])
    sd, mean = _sd_mean(rec)
    after = rec.t >= 30.0
    np.testing.assert_allclose(out.signals[after], mean + 1.5 * (rec.signals[after] - mean), rtol=1e-12)
    np.testing.assert_array_equal(out.signals[~after], rec.signals[~after])
    assert [e["centre"] for e in _entries(out, "gain")] == pytest.approx(list(mean))
    assert _entries(out, "gain")[0]["stop"] == pytest.approx(60.0)  # to the end


def test_drift_ramps_from_its_onset_and_ends_with_its_interval():
    rec = signal(n=12000, c=2)
    out = inject_faults(rec, faults=[Fault("drift", size=3.0, onset=20.0, duration=60.0)])
    sd, _ = _sd_mean(rec)
    diff = out.signals - rec.signals
    inside = (rec.t >= 20.0) & (rec.t < 80.0)
    np.testing.assert_allclose(diff[inside], (rec.t[inside, None] - 20.0) * 3.0 * sd / 60.0, atol=1e-12)
    assert np.all(diff[~inside] == 0)
    assert diff[np.searchsorted(rec.t, 79.99)] == pytest.approx(3.0 * sd * 59.99 / 60.0)
    assert [e["rate"] for e in _entries(out, "drift")] == pytest.approx(list(3.0 * sd / 60.0))


def test_stuck_repeats_the_last_finite_value_before_the_onset():
    x = np.arange(20.0)[:, None] * [1.0, -1.0]
    x[9, 0] = np.nan  # the last sample before the onset was lost on channel a
    rec = Recording(np.arange(20) / 10.0, x, ("a", "b"), sample_rate=10.0)
    out = inject_faults(rec, faults=[Fault("stuck", onset=1.0, duration=0.5)])
    np.testing.assert_array_equal(out.signals[10:15, 0], 8.0)
    np.testing.assert_array_equal(out.signals[10:15, 1], -9.0)
    np.testing.assert_array_equal(out.signals[15:], rec.signals[15:])
    assert [e["value"] for e in _entries(out, "stuck")] == [8.0, -9.0]
    first = inject_faults(rec, faults=[Fault("stuck", duration=0.3)])  # from the first sample
    np.testing.assert_array_equal(first.signals[:3], np.tile(x[0], (3, 1)))


def test_flatline_reads_the_mean_or_a_chosen_level():
    rec = signal()
    sd, mean = _sd_mean(rec)
    out = inject_faults(rec, faults=[Fault("flatline", onset=10.0, duration=5.0),
                                     Fault("flatline", size=-2.0, onset=20.0, duration=1.0, channels="c")])
    span = (rec.t >= 10.0) & (rec.t < 15.0)
    np.testing.assert_allclose(out.signals[span], np.broadcast_to(mean, (span.sum(), 3)), rtol=1e-12)
    low = (rec.t >= 20.0) & (rec.t < 21.0)
    np.testing.assert_allclose(out.signals[low, 2], mean[2] - 2.0 * sd[2], rtol=1e-12)
    assert {e["fault"] for e in _entries(out, "flatline")} == {0, 1}
    assert len(_entries(out, "flatline")) == 4  # three channels, then one


def test_dropout_on_chosen_channels_or_on_all():
    rec = signal()
    out = inject_faults(rec, faults=[Fault("dropout", onset=5.0, duration=1.0, channels=("a", "c")),
                                     Fault("dropout", onset=8.0, duration=0.5)])
    lost = np.isnan(out.signals)
    one = (rec.t >= 5.0) & (rec.t < 6.0)
    two = (rec.t >= 8.0) & (rec.t < 8.5)
    assert np.array_equal(lost[:, 0], one | two) and np.array_equal(lost[:, 1], two)
    assert np.array_equal(fault_mask(out, "dropout", channel="b"), two)
    assert np.array_equal(fault_mask(out, "dropout"), one | two)
    assert "channel" not in _entries(out, "dropout")[-1]


def test_a_scheduled_bump_starts_at_its_onset_on_its_channels():
    rec = signal()
    sd, _ = _sd_mean(rec)
    out = inject_faults(rec, faults=[Fault("bump", size=8.0, onset=12.0, channels=["a", "b"])],
                        random_state=4)
    diff = out.signals - rec.signals
    a = np.searchsorted(rec.t, 12.0)
    np.testing.assert_allclose(np.abs(diff[a, :2]), 8.0 * sd[:2], rtol=1e-12)  # the waveform starts at 1
    assert np.all(diff[:a] == 0) and np.all(diff[:, 2] == 0)
    entry = _entries(out, "bump")[0]
    assert 5 * 0.03 - 0.011 <= entry["stop"] - entry["start"] <= 5 * 0.08 + 0.011
    assert np.all(diff[~fault_mask(out, "bump")] == 0)
    assert inject_faults(rec, faults=[Fault("bump", onset=12.0)], random_state=4) == \
        inject_faults(rec, faults=[Fault("bump", onset=12.0)], random_state=4)
    # the shape's stream does not depend on which keyword faults are also asked for
    with_stuck = inject_faults(rec, stuck=0.1, faults=[Fault("bump", onset=12.0)], random_state=4)
    alone = inject_faults(rec, faults=[Fault("bump", onset=12.0)], random_state=4)
    assert _entries(with_stuck, "bump")[0]["stop"] == _entries(alone, "bump")[0]["stop"]


def test_schedule_leaves_keyword_faults_where_they_were():
    rec = signal()
    base = inject_faults(rec, dropout=0.2, bumps=0.3, random_state=9)
    more = inject_faults(rec, dropout=0.2, bumps=0.3, random_state=9,
                         faults=[Fault("offset", size=2.0, onset=10.0, duration=5.0)])
    assert np.array_equal(fault_mask(base, "dropout"), fault_mask(more, "dropout"))
    assert np.array_equal(fault_mask(base, "bump"), fault_mask(more, "bump"))
    outside = ~fault_mask(more, "offset")
    np.testing.assert_array_equal(base.signals[outside], more.signals[outside])


def test_order_of_application_is_the_physical_chain():
    rec = signal()
    sd, mean = _sd_mean(rec)
    listed = [Fault("dropout", onset=1.0, duration=1.0), Fault("offset", size=1.0),
              Fault("gain", size=2.0)]  # listed against the chain's order
    out = inject_faults(rec, faults=listed)
    lost = (rec.t >= 1.0) & (rec.t < 2.0)
    assert np.isnan(out.signals[lost]).all()  # the loss hides the rest
    np.testing.assert_allclose(out.signals[~lost], (mean + 2.0 * (rec.signals - mean) + sd)[~lost], rtol=1e-12)


def test_meta_is_plain_json_and_the_schedule_round_trips():
    rec = signal(nan_fraction=0.01)
    sched = [Fault("stuck", onset=0.0, duration=2.0), Fault("offset", size=1.0, onset=3.0, channels=["a"]),
             {"kind": "gain", "size": 0.5, "onset": 4.0, "duration": 1.0, "channels": None}]
    out = inject_faults(rec, dropout=0.1, faults=sched, random_state=0)
    json.dumps(out.meta, allow_nan=False)
    config = out.meta["fault_config"][-1]
    assert [Fault(**d) for d in config["faults"]] == [sched[0], sched[1], Fault(**sched[2])]
    assert Fault(**sched[1].to_dict()) == sched[1]
    assert set(FAULT_KINDS) >= {f["kind"] for f in out.meta["faults"]}
    starts = [f["start"] for f in out.meta["faults"]]
    assert starts == sorted(starts)


def test_detection_latency_can_be_scored_from_meta():
    rec = signal(n=4000, c=1)
    out = inject_faults(rec, faults=[Fault("offset", size=5.0, onset=17.333)])
    onset = _entries(out, "offset")[0]["start"]
    alarm = out.t[np.argmax(out.signals[:, 0] > rec.signals[:, 0] + 1e-9)]
    assert alarm - onset == 0.0 and onset == pytest.approx(17.34)


@pytest.mark.parametrize("kwargs, match", [
    (dict(kind="glitch"), "Fault.kind"), (dict(kind="offset"), "Fault.size"),
    (dict(kind="gain", size=float("nan")), "Fault.size"), (dict(kind="stuck", size=1.0), "Fault.size"),
    (dict(kind="dropout", size=0.0), "Fault.size"), (dict(kind="bump", size=-1.0), "Fault.size"),
    (dict(kind="drift", size="fast"), "Fault.size"), (dict(kind="stuck", onset=math.inf), "Fault.onset"),
    (dict(kind="stuck", duration=0.0), "Fault.duration"), (dict(kind="bump", duration=1.0), "Fault.duration"),
    (dict(kind="stuck", channels=[]), "Fault.channels"), (dict(kind="stuck", channels=["a", "a"]), "Fault.channels"),
    (dict(kind="stuck", channels=[1]), "Fault.channels"),
])
def test_fault_arguments_are_checked(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Fault(**kwargs)


@pytest.mark.parametrize("faults, match", [
    (Fault("stuck"), "faults must be a list"), ("stuck", "faults must be a list"),
    ([Fault("stuck", channels=["zz"])], r"faults\[0\].channels"),
    ([Fault("stuck"), Fault("stuck", onset=100.0)], r"faults\[1\].*covers no sample"),
    ([Fault("stuck", onset=-5.0, duration=1.0)], "covers no sample"),
    ([{"kind": "stuck", "colour": "red"}], r"faults\[0\]"), ([{"kind": "offset"}], r"faults\[0\]: Fault.size"), ([("stuck", 1.0)], r"faults\[0\] must be a Fault"),
])
def test_schedule_arguments_are_checked(faults, match):
    with pytest.raises(ValueError, match=match):
        inject_faults(signal(n=500), faults=faults)


def test_defaults_and_channel_strings():
    f = Fault("flatline", channels="a")
    assert f.size == 0.0 and f.channels == ("a",) and f.onset is None and f.duration is None
    assert Fault("bump").size == 6.0 and Fault("stuck").size is None
    assert Fault("offset", size=1).size == 1.0 and isinstance(Fault("offset", size=1).size, float)


# -- keyword faults at random places ------------------------------------------------------------------
def clean(n=3000, c=2, seed=0):
    rng = np.random.default_rng(seed)
    return Recording(np.arange(n) / 100.0, rng.normal(size=(n, c)), ("a", "b"),
                     ["floor"] * n, sample_rate=100.0)


def test_dropout_fraction_gap_lengths_and_meta():
    rec = clean()
    out = inject_faults(rec, dropout=0.2, random_state=1)
    lost = np.isnan(out.signals).all(axis=1)
    assert lost.sum() == round(0.2 * rec.n_samples)
    assert np.array_equal(np.isnan(out.signals).any(axis=1), lost)  # every channel at once
    gaps = [f for f in out.meta["faults"] if f["kind"] == "dropout"]
    assert gaps
    assert np.array_equal(fault_mask(out, "dropout"), lost)
    lengths = np.array([g["stop"] - g["start"] for g in gaps])
    assert lengths.max() <= 2.0 + 1e-9  # two touching gaps at most 2 x 1 s
    np.testing.assert_array_equal(out.signals[~lost], rec.signals[~lost])
    assert out.meta["fault_config"][0]["dropout"] == 0.2
    assert np.isnan(rec.signals).sum() == 0  # input untouched


def test_bumps_are_impulsive_and_recorded():
    rec = clean(n=6000)
    out = inject_faults(rec, bumps=0.5, random_state=2)
    bumps = [f for f in out.meta["faults"] if f["kind"] == "bump"]
    assert 10 <= len(bumps) <= 60  # Poisson(30)
    mask = fault_mask(out, "bump")
    diff = np.abs(out.signals - rec.signals).max(axis=1)
    assert np.all(diff[~mask] == 0)
    assert diff[mask].max() > 3.0  # several standard deviations
    assert mask.mean() < 0.25


def test_faults_are_deterministic_and_compose():
    rec = clean()
    a = inject_faults(rec, dropout=0.1, bumps=0.3, random_state=5)
    b = inject_faults(rec, dropout=0.1, bumps=0.3, random_state=5)
    assert a == b
    c = inject_faults(rec, dropout=0.1, bumps=0.3, random_state=6)
    assert a != c
    twice = inject_faults(a, bumps=0.1, random_state=0)
    assert len(twice.meta["faults"]) >= len(a.meta["faults"])
    assert len(twice.meta["fault_config"]) == 2


@pytest.mark.parametrize("kwargs, match", [
    (dict(dropout=-0.1), "dropout"), (dict(dropout=0.95), "dropout"),
    (dict(dropout=float("nan")), "dropout"), (dict(bumps=-1), "bumps"),
    (dict(dropout_length=(0.0, 1.0)), "dropout_length"), (dict(random_state=-1), "random_state"),
])
def test_fault_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        inject_faults(clean(), **kwargs)
    with pytest.raises(TypeError):
        inject_faults(np.zeros((3, 2)))


# -- stuck, flat-lined and drifting channels ------------------------------------------------------
def test_stuck_channels_hold_their_last_value():
    rec = clean(n=4000, seed=1)
    out = inject_faults(rec, stuck=0.25, random_state=3)
    stuck = [f for f in out.meta["faults"] if f["kind"] == "stuck"]
    assert {f["channel"] for f in stuck} == {"a", "b"}
    for c, name in enumerate(rec.channels):
        mask = fault_mask(out, "stuck", channel=name)
        assert mask.sum() == round(0.25 * rec.n_samples)  # exact fraction per channel
        np.testing.assert_array_equal(out.signals[~mask, c], rec.signals[~mask, c])
        for f in (f for f in stuck if f["channel"] == name):
            idx = np.flatnonzero((rec.t >= f["start"]) & (rec.t < f["stop"]))
            held = rec.signals[idx[0] - 1, c] if idx[0] > 0 else rec.signals[0, c]
            assert np.all(out.signals[idx, c] == held)
            assert f["stop"] - f["start"] >= 0.2 - 1e-9  # runs of 0.2-2 s (touching runs merge)
    assert not np.array_equal(fault_mask(out, "stuck", channel="a"), fault_mask(out, "stuck", channel="b"))
    assert np.array_equal(fault_mask(out, "stuck"),
                          fault_mask(out, "stuck", channel="a") | fault_mask(out, "stuck", channel="b"))


def test_flatline_reads_a_rail_value():
    rec = clean(n=4000, seed=2)
    out = inject_faults(rec, flatline=0.3, random_state=4)
    runs = [f for f in out.meta["faults"] if f["kind"] == "flatline"]
    rails = {(name, float(rec.signals[:, c].min())) for c, name in enumerate(rec.channels)} | \
            {(name, float(rec.signals[:, c].max())) for c, name in enumerate(rec.channels)}
    assert {(f["channel"], f["value"]) for f in runs} <= rails
    assert len({f["value"] for f in runs}) >= 3  # both rails occur
    for c, name in enumerate(rec.channels):
        mask = fault_mask(out, "flatline", channel=name)
        assert mask.sum() == round(0.3 * rec.n_samples)
        assert np.all(np.isin(out.signals[mask, c], [rec.signals[:, c].min(), rec.signals[:, c].max()]))
        np.testing.assert_array_equal(out.signals[~mask, c], rec.signals[~mask, c])


def test_drift_is_a_linear_ramp_in_standard_deviations_per_minute():
    rec = clean(n=12000, seed=3)  # 120 s
    out = inject_faults(rec, drift=2.0, random_state=5)
    sd = rec.signals.std(axis=0)
    offset = out.signals - rec.signals
    for c, name in enumerate(rec.channels):
        slope = np.polyfit(rec.t, offset[:, c], 1)[0]
        assert abs(slope) == pytest.approx(2.0 * sd[c] / 60.0, rel=1e-9)
        assert abs(offset[6000, c]) == pytest.approx(2.0 * sd[c], rel=1e-9)  # after 60 s: 2 sd
        f = next(f for f in out.meta["faults"] if f["kind"] == "drift" and f["channel"] == name)
        assert f["rate"] == pytest.approx(slope, rel=1e-9)
    assert fault_mask(out, "drift").all()
    assert out.meta["fault_config"][0]["drift_sd_per_min"] == 2.0


def test_new_fault_kinds_do_not_move_dropout_or_bumps():
    rec = clean()
    base = inject_faults(rec, dropout=0.2, bumps=0.3, random_state=9)
    more = inject_faults(rec, dropout=0.2, bumps=0.3, stuck=0.1, flatline=0.1, drift=1.0, random_state=9)
    assert np.array_equal(fault_mask(base, "dropout"), fault_mask(more, "dropout"))
    assert np.array_equal(fault_mask(base, "bump"), fault_mask(more, "bump"))
    assert "stuck" not in base.meta["fault_config"][0]  # unchanged configuration record
    again = inject_faults(rec, dropout=0.2, bumps=0.3, stuck=0.1, flatline=0.1, drift=1.0, random_state=9)
    assert more == again
    assert {"stuck", "flatline", "drift"} <= {f["kind"] for f in more.meta["faults"]}


def test_stuck_on_a_single_sample_recording_and_nan_input():
    one = Recording([0.0], [[1.0, 2.0]], ("a", "b"), sample_rate=100.0)
    out = inject_faults(one, stuck=0.9, flatline=0.9, drift=5.0, random_state=0)
    assert np.all(np.isfinite(out.signals))
    gappy = inject_faults(clean(n=500), dropout=0.5, random_state=1)
    out = inject_faults(gappy, flatline=0.2, stuck=0.2, random_state=2)
    values = [f["value"] for f in out.meta["faults"] if f["kind"] == "flatline"]
    assert values and np.all(np.isfinite(values))  # rails ignore the lost samples
    lost = np.isnan(gappy.signals)
    changed = fault_mask(out, "flatline") | fault_mask(out, "stuck")
    assert np.array_equal(np.isnan(out.signals)[~changed], lost[~changed])


@pytest.mark.parametrize("kwargs, match", [
    (dict(stuck=-0.1), "stuck"), (dict(stuck=0.95), "stuck"), (dict(flatline=float("nan")), "flatline"),
    (dict(flatline=2), "flatline"), (dict(drift=-1.0), "drift"), (dict(drift=float("inf")), "drift"),
    (dict(stuck=0.1, stuck_length=(0.0, 1.0)), "stuck_length"),
    (dict(stuck=0.1, stuck_length=(2.0, 1.0)), "stuck_length"), (dict(stuck_length="ab"), "stuck_length"),
])
def test_new_fault_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        inject_faults(clean(), **kwargs)


def test_fault_mask_arguments():
    out = inject_faults(clean(), stuck=0.1, random_state=0)
    with pytest.raises(ValueError, match="kind must be one of"):
        fault_mask(out, "gremlin")
    with pytest.raises(ValueError, match="unknown channel"):
        fault_mask(out, "stuck", channel="zz")
    assert not fault_mask(out, "dropout").any()


def test_the_fault_model_is_reachable_where_it_always_was():
    import terrainest.physics as physics
    import terrainest.physics.sensors as sensors

    assert physics.inject_faults is sensors.inject_faults is inject_faults
    assert physics.fault_mask is sensors.fault_mask is fault_mask
    assert sensors.Fault is Fault and physics.FAULT_KINDS == FAULT_KINDS
