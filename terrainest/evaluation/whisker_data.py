"""Whisker recordings for seed B's experiments: windows by terrain, and cheap stand-ins.

`panel` cuts ``{terrain: [Recording, ...]}`` into labelled non-overlapping windows;
`synthetic_whisker_recordings` makes stand-in recordings (filtered noise whose spectrum and
channel covariance depend on the terrain's catalogue parameters) for tests and for trying the
protocol without the physics rig.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.signal import lfilter

from terrainest._rng import as_generator
from terrainest.recording import Recording

__all__ = ["Recordings", "panel", "synthetic_whisker_recordings"]

Recordings = Mapping[str, Sequence[Recording]]


def panel(recordings: Recordings, terrains: Sequence[str] | None = None, *,
          length: int = 150) -> tuple[np.ndarray, np.ndarray]:
    """Windows of the recordings, labelled by their dictionary key.

    Returns
    -------
    X : ndarray, shape (n_windows, n_channels, length)
    y : ndarray of str, shape (n_windows,)
    """
    if not isinstance(recordings, Mapping) or not recordings:
        raise ValueError("recordings must be a non-empty mapping terrain -> list of Recording")
    terrains = list(recordings) if terrains is None else list(terrains)
    Xs, ys = [], []
    for name in terrains:
        if name not in recordings:
            raise ValueError(f"no recordings of terrain {name!r}; have {sorted(recordings)}")
        recs = recordings[name]
        if isinstance(recs, Recording):
            recs = [recs]
        for rec in recs:
            X, _ = rec.windows(int(length))
            Xs.append(X)
            ys.append(np.full(X.shape[0], name))
    X = np.concatenate(Xs) if Xs else np.zeros((0, 3, length))
    if X.shape[0] == 0:
        raise ValueError(f"recordings of {terrains} give no window of {length} samples")
    return X, np.concatenate(ys).astype(str)


def synthetic_whisker_recordings(terrains: Sequence[str] = ("cobblestone", "brick", "grass", "sand",
                                                            "floor", "carpet"), *,
                                 n_recordings: int = 1, duration: float = 60.0,
                                 sample_rate: float = 100.0, speed: float = 0.2,
                                 random_state: Any = None) -> dict[str, list[Recording]]:
    """Stand-in whisker recordings: class-dependent filtered noise on three channels.

    Not physics: a quick generator whose statistics follow the catalogue. Two resonant AR(2)
    sources drive the whisker: the texture, at ``f_tex = speed / roughness_correlation``
    (clipped to 2-40 Hz) with amplitude ``10 sqrt(roughness_rms)`` (V), and the contact
    resonance, at ``f_c = 2.5 log10(E / 1 kPa)`` Hz with damping ratio ``0.05 + 0.25 alpha``
    (alpha the Hunt-Crossley damping) and amplitude ``0.05 (1 + alpha)``. The three channels see
    each source through first-order low-pass gains of corner 25, 10 and 4 Hz (bottom, middle,
    top: the taper separates frequencies), plus a common 3 Hz chassis vibration, Hall-sensor
    offsets of 2.5 V and white noise; each 1.5 s block's amplitudes vary by the terrain's
    heterogeneity.

    Returns
    -------
    dict
        terrain -> list of `n_recordings` Recordings (channels ``hall_bottom, hall_middle,
        hall_top``; labels the terrain name).
    """
    from terrainest.physics.terrain import get_terrain

    rng = as_generator(random_state)
    n = int(round(duration * sample_rate))
    if n < 2:
        raise ValueError(f"duration {duration} s gives fewer than 2 samples")
    fs = float(sample_rate)
    t = np.arange(n) / fs
    out: dict[str, list[Recording]] = {}
    streams = rng.spawn(len(terrains))
    corners = np.array([25.0, 10.0, 4.0])  # bottom, middle, top

    def resonator(f0: float, zeta: float, noise: np.ndarray) -> np.ndarray:
        r = math.exp(-zeta * 2 * math.pi * f0 / fs)
        x = lfilter([1.0], [1.0, -2 * r * math.cos(2 * math.pi * f0 / fs), r * r], noise)
        return x / max(float(np.std(x)), 1e-12)

    for name, stream in zip(terrains, streams):
        ter = get_terrain(name)
        f_tex = float(np.clip(speed / ter.roughness_correlation, 2.0, 40.0))
        f_c = float(np.clip(2.5 * math.log10(ter.youngs_modulus / 1e3), 2.0, 40.0))
        zeta = float(np.clip(0.05 + 0.25 * ter.damping, 0.05, 0.6))
        a_tex = 10.0 * math.sqrt(ter.roughness_rms)
        a_c = 0.05 * (1.0 + ter.damping)
        g_tex = 1.0 / np.sqrt(1.0 + (f_tex / corners) ** 2)
        g_c = 1.0 / np.sqrt(1.0 + (f_c / corners) ** 2)
        recs = []
        for child in stream.spawn(int(n_recordings)):
            blocks = n // 150 + 1
            m1 = np.repeat(1.0 + ter.heterogeneity * child.standard_normal(blocks), 150)[:n]
            m2 = np.repeat(1.0 + ter.heterogeneity * child.standard_normal(blocks), 150)[:n]
            s1 = a_tex * m1 * resonator(f_tex, 0.1, child.standard_normal(n))
            s2 = a_c * m2 * resonator(f_c, zeta, child.standard_normal(n))
            chassis = 0.05 * np.sin(2 * np.pi * 3.0 * t + child.uniform(0, 2 * np.pi))
            chassis = chassis + 0.02 * child.standard_normal(n)
            sig = (2.5 + g_tex[None, :] * s1[:, None] + g_c[None, :] * s2[:, None]
                   + np.array([0.3, 0.6, 1.0])[None, :] * chassis[:, None]
                   + 0.01 * child.standard_normal((n, 3)))
            recs.append(Recording(t, sig, ("hall_bottom", "hall_middle", "hall_top"),
                                  np.full(n, ter.name), sample_rate=fs,
                                  meta={"generator": "synthetic_whisker_recordings", "speed": speed}))
        out[name] = recs
    return out


def _split(y: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Indices of a random `fraction` of the windows of every class (stratified)."""
    idx = []
    for c in np.unique(y):
        members = np.flatnonzero(y == c)
        k = max(2, int(round(fraction * members.size)))
        idx.append(rng.choice(members, size=min(k, members.size), replace=False))
    return np.sort(np.concatenate(idx))


def _known(recordings: Recordings, unknown: str | Sequence[str]) -> list[str]:
    unknown = [unknown] if isinstance(unknown, str) else list(unknown)
    for u in unknown:
        if u not in recordings:
            raise ValueError(f"unknown terrain {u!r} has no recordings; have {sorted(recordings)}")
    return [t for t in recordings if t not in unknown]
