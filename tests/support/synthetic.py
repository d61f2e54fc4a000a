"""Synthetic sensors for the estimator tests: a sine at each terrain's frequency."""

from __future__ import annotations

import numpy as np

from terrainest import Recording

FREQ = {"a": 4.0, "b": 9.0, "c": 16.0, "d": 27.0, "e": 10.5}
FS = 100.0


def synth(course, seed, channels=2, noise=1.0):
    """Sine at a terrain's frequency (random amplitude and phase every second) plus noise."""
    rng = np.random.default_rng(seed)
    sig, labels = [], []
    for name, seconds in course:
        n = int(seconds * FS)
        t = np.arange(n) / FS
        amp = np.repeat(rng.uniform(0.5, 1.5, size=(int(np.ceil(seconds)) + 1, channels)), int(FS), axis=0)[:n]
        phase = np.repeat(rng.uniform(0, 2 * np.pi, size=(int(np.ceil(seconds)) + 1, channels)), int(FS), axis=0)[:n]
        s = amp * np.sin(2 * np.pi * FREQ[name] * t[:, None] + phase) + noise * rng.normal(size=(n, channels))
        sig.append(s)
        labels += [name] * n
    sig = np.concatenate(sig)
    t = np.arange(sig.shape[0]) / FS
    return Recording(t, sig, tuple(f"ch{k}" for k in range(channels)), labels, sample_rate=FS)


def training(seed=0, seconds=120.0):
    return {s: [synth([(k, seconds)], seed + 10 * i + j) for j, k in enumerate("abc")]
            for i, s in enumerate(("s1", "s2"))}


def course_recordings(course, seed):
    return {"s1": synth(course, seed), "s2": synth(course, seed + 1)}
