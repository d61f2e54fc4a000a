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
