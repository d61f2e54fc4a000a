"""Sensor models and the sensor fault model.

- `HallSensor`: an SS49E-like linear Hall sensor reading an axially magnetised cylindrical
  magnet; output voltage is a nonlinear function of the magnet's distance.
- `quantise`: ADC quantisation with saturation.
- `inject_faults`: transient sensor loss (runs of NaN), bumps (short impulsive disturbances),
  stuck and flat-lined channels and bias drift added to a `Recording`, with every fault written
  to ``meta["faults"]``.
- `fault_mask`: per-sample masks of the injected faults, for scoring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from terrainest._rng import as_generator
from terrainest.recording import Recording, true_runs

__all__ = ["HallSensor", "quantise", "inject_faults", "fault_mask", "FAULT_KINDS"]


@dataclass(frozen=True)
class HallSensor:
    """SS49E-like ratiometric linear Hall sensor facing an axially magnetised disc magnet.

    The on-axis flux density of a cylinder magnet of remanence ``B_r``, radius ``R`` and length
    ``L`` at distance ``z`` from its face is (exact magnetostatics of a uniformly magnetised
    cylinder)::

        B(z) = B_r / 2 * ((z + L) / sqrt(R^2 + (z + L)^2) - z / sqrt(R^2 + z^2))

    and the sensor's output is ``V = V_q + S * B`` clipped to its output span.

    Parameters
    ----------
    remanence : float
        Magnet remanence in T (N35 neodymium: 1.2 T).
    magnet_radius, magnet_length : float
        Magnet size in m (5 mm x 3 mm disc by default).
    sensitivity : float
        Output sensitivity in V/T (SS49E datasheet: 1.4 mV/G typical = 14 V/T).
    quiescent : float
        Output at zero field in V (2.5 V at 5 V supply).
    v_min, v_max : float
        Output span in V (SS49E: 0.86 V to 4.21 V typical).
    noise_rms : float
        Output noise in V RMS.

    Notes
    -----
    Validated against the closed-form far-field dipole limit
    ``B -> mu0 m / (2 pi z^3)`` with ``m = B_r pi R^2 L / mu0`` (see tests).
    """

    remanence: float = 1.2
    magnet_radius: float = 2.5e-3
    magnet_length: float = 3.0e-3
    sensitivity: float = 14.0
    quiescent: float = 2.5
    v_min: float = 0.86
    v_max: float = 4.21
    noise_rms: float = 0.003

    def __post_init__(self) -> None:
        for name in ("remanence", "magnet_radius", "magnet_length", "sensitivity"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"HallSensor.{name} must be positive and finite, got {value}")
        if not (self.v_min < self.quiescent < self.v_max):
            raise ValueError("HallSensor needs v_min < quiescent < v_max")
        if not (math.isfinite(self.noise_rms) and self.noise_rms >= 0):
            raise ValueError(f"HallSensor.noise_rms must be >= 0, got {self.noise_rms}")

    def field(self, distance: Any) -> np.ndarray:
        """On-axis flux density in T at `distance` (m, > 0) from the magnet face."""
        z = np.asarray(distance, dtype=float)
        if np.any(~np.isfinite(z)) or np.any(z <= 0):
            raise ValueError("distance must be finite and positive (the magnet may not touch the sensor)")
        r2 = self.magnet_radius**2
        zl = z + self.magnet_length
        return 0.5 * self.remanence * (zl / np.sqrt(r2 + zl**2) - z / np.sqrt(r2 + z**2))

    def voltage(self, distance: Any, *, rng: np.random.Generator | None = None) -> np.ndarray:
        """Output voltage in V at `distance` (m); noise is added when `rng` is given."""
        v = self.quiescent + self.sensitivity * self.field(distance)
        if rng is not None and self.noise_rms > 0:
            v = v + rng.normal(0.0, self.noise_rms, size=np.shape(v))
        return np.clip(v, self.v_min, self.v_max)


def quantise(values: Any, *, bits: int = 10, v_ref: float = 5.0, v_low: float = 0.0) -> np.ndarray:
    """ADC quantisation: map `values` in [v_low, v_ref] to ``2**bits`` levels and back.

    Values outside the range saturate; NaN stays NaN. The result is the code's centre value
    in the input's unit (``v_low + code * lsb``, ``lsb = (v_ref - v_low) / 2**bits``).
    """
    if not (isinstance(bits, (int, np.integer)) and 1 <= bits <= 32):
        raise ValueError(f"bits must be an integer in 1..32, got {bits!r}")
    if not (math.isfinite(v_ref) and math.isfinite(v_low) and v_ref > v_low):
        raise ValueError(f"need finite v_low < v_ref, got v_low={v_low}, v_ref={v_ref}")
    x = np.asarray(values, dtype=float)
    levels = 2**int(bits)
    lsb = (v_ref - v_low) / levels
    with np.errstate(invalid="ignore"):
        code = np.clip(np.floor((x - v_low) / lsb), 0, levels - 1)
    return v_low + code * lsb


def _check_fraction(name: str, value: float, upper: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(value) and 0.0 <= value <= upper):
        raise ValueError(f"{name} must be in [0, {upper}], got {value}")
    return value


def _stop_time(t: np.ndarray, stop: int, fs: float) -> float:
    """Exclusive end time of the samples ``[.., stop)``: the next sample's time."""
    return float(t[stop]) if stop < t.size else float(t[-1] + 1.0 / fs)


def _place_runs(rng: np.random.Generator, n: int, target: int, lo: int, hi: int,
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


def _channel_sd(signals: np.ndarray) -> np.ndarray:
    """Standard deviation of every channel (NaN ignored); 1 where it is 0 or undefined."""
    with np.errstate(invalid="ignore"):
        scale = np.nanstd(signals, axis=0) if np.isfinite(signals).any() else np.ones(signals.shape[1])
    return np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)


def inject_faults(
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
    """Add transient sensor loss, bumps, stuck and flat-lined channels and bias drift.

    Parameters
    ----------
    recording : Recording
        The clean recording (unchanged; a new one is returned).
    dropout : float
        Fraction of samples lost, in [0, 0.9]. Lost samples are NaN in every channel, in gaps
        whose lengths are drawn uniformly from `dropout_length` (s) at random places; gaps may
        touch. The last gap is shortened so that exactly ``round(dropout * n)`` samples are lost.
    bumps : float
        Rate of bumps in events per second (Poisson), in [0, 10]. A bump is a short impulsive
        disturbance (a wood strip under the wheel, a stone under the foot): a decaying
        oscillation ``a exp(-s/tau) sin(2 pi f s)`` with ``tau`` in 30-80 ms and ``f`` in
        6-15 Hz, lasting ``5 tau``, added to every channel with amplitude `bump_amplitude` times
        the channel's standard deviation (random sign per channel).
    stuck : float
        Fraction of time, in [0, 0.9], that each channel (independently) is stuck: it repeats
        the last value it read before the run (a frozen ADC or a hung bus), in runs of
        `stuck_length` seconds. Exactly ``round(stuck * n)`` samples per channel.
    flatline : float
        Fraction of time, in [0, 0.9], that each channel (independently) reads a constant rail
        value (a broken wire or a saturated amplifier): per run, the channel's minimum or maximum
        over the input recording (equally likely; NaN ignored), in runs of `stuck_length`
        seconds. Exactly ``round(flatline * n)`` samples per channel; where a stuck and a
        flat-lined run overlap, the flat line wins.
    drift : float
        Bias drift rate in channel standard deviations per minute, in [0, 100]: every channel
        gets a linear ramp ``sign * drift * sd * (t - t[0]) / 60`` (random sign per channel;
        ``sd`` the channel's standard deviation), so after one minute its offset is `drift`
        standard deviations (a thermal offset drift).
    dropout_length : (float, float)
        Shortest and longest gap in s.
    stuck_length : (float, float)
        Shortest and longest stuck or flat-lined run in s.
    bump_amplitude : float
        Bump amplitude in units of each channel's standard deviation.
    random_state : int, Generator or None
        Seed; identical seeds give identical faults. Each fault kind draws from its own child
        stream, so adding one kind does not change where the others fall (and with ``stuck =
        flatline = drift = 0`` the result is that of the dropout/bumps-only fault model).

    Returns
    -------
    Recording
        With ``meta["faults"]``: a list of ``{"kind": "dropout"|"bump"|"stuck"|"flatline"|
        "drift", "start": s, "stop": s}`` (times in s, stop exclusive; the per-channel kinds also
        carry ``"channel"``, flat lines their ``"value"`` and drift its ``"rate"`` in signal
        units per s) appended to any faults already there.

    Notes
    -----
    Order of application: bumps (on the physical signal), drift, stuck runs, flat lines, then
    dropout hides samples. Standard deviations are those of the input recording (NaN ignored).
    """
    if not isinstance(recording, Recording):
        raise TypeError(f"recording must be a Recording, got {type(recording).__name__}")
    dropout = _check_fraction("dropout", dropout, 0.9)
    bumps = _check_fraction("bumps", bumps, 10.0)
    stuck = _check_fraction("stuck", stuck, 0.9)
    flatline = _check_fraction("flatline", flatline, 0.9)
    drift = _check_fraction("drift", drift, 100.0)
    bump_amplitude = _check_fraction("bump_amplitude", bump_amplitude, 1e3)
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
        scale = _channel_sd(signals)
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
            faults.append({"kind": "bump", "start": float(t[start]), "stop": _stop_time(t, stop, fs)})

    new_kinds = stuck > 0 or flatline > 0 or drift > 0
    if new_kinds:
        # Separate child streams, spawned after the original two: dropout and bumps unchanged.
        rng_stuck, rng_flat, rng_drift = rng.spawn(3)
        sd = _channel_sd(recording.signals)
        run_lo = max(1, int(round(s_lo * fs)))
        run_hi = max(run_lo, int(round(s_hi * fs)))
        t_end = _stop_time(t, n, fs)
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
                mask = _place_runs(rng_stuck, n, target, run_lo, run_hi)
                for a, b in true_runs(mask):
                    signals[a:b, c] = signals[a - 1, c] if a > 0 else signals[a, c]
                    faults.append({"kind": "stuck", "start": float(t[a]), "stop": _stop_time(t, b, fs),
                                   "channel": name})
        if flatline > 0:
            target = int(round(flatline * n))
            clean = recording.signals  # the rails of the sensor, not of the drifted signal
            ok = ~np.isnan(clean)
            finite = ok.any(axis=0)
            lows = np.where(finite, np.where(ok, clean, np.inf).min(axis=0), 0.0)
            highs = np.where(finite, np.where(ok, clean, -np.inf).max(axis=0), 0.0)
            for c, name in enumerate(recording.channels):
                mask = _place_runs(rng_flat, n, target, run_lo, run_hi)
                for a, b in true_runs(mask):
                    value = float(lows[c] if rng_flat.random() < 0.5 else highs[c])
                    signals[a:b, c] = value
                    faults.append({"kind": "flatline", "start": float(t[a]), "stop": _stop_time(t, b, fs),
                                   "channel": name, "value": value})

    if dropout > 0:
        target = int(round(dropout * n))
        lost = _place_runs(rng_drop, n, target, 0, 0,
                           draw_length=lambda: round(rng_drop.uniform(lo, hi) * fs))
        signals[lost] = np.nan
        for a, b in true_runs(lost):
            faults.append({"kind": "dropout", "start": float(t[a]), "stop": _stop_time(t, int(b), fs)})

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


FAULT_KINDS = ("dropout", "bump", "stuck", "flatline", "drift")


def fault_mask(recording: Recording, kind: str | None = None, *, channel: str | None = None) -> np.ndarray:
    """Boolean mask (n,) of the samples inside the injected faults of `kind` (None = any).

    Parameters
    ----------
    recording : Recording
        A recording returned by `inject_faults`.
    kind : {"dropout", "bump", "stuck", "flatline", "drift"} or None
        Fault kind; None = any.
    channel : str, optional
        Only faults that affect this channel (dropout and bumps affect every channel).
    """
    if kind is not None and kind not in FAULT_KINDS:
        raise ValueError(f"kind must be one of {FAULT_KINDS} or None, got {kind!r}")
    if channel is not None and channel not in recording.channels:
        raise ValueError(f"unknown channel {channel!r}; this recording has {list(recording.channels)}")
    mask = np.zeros(recording.n_samples, dtype=bool)
    for fault in recording.meta.get("faults", []):
        if kind is not None and fault.get("kind") != kind:
            continue
        if channel is not None and fault.get("channel", channel) != channel:
            continue
        mask |= (recording.t >= fault["start"]) & (recording.t < fault["stop"])
    return mask
