"""Plain-JSON summaries of recordings and model files (what ``terrainest inspect`` prints).

Pure functions: they read an object and return a dict of plain values, for the command line,
notebooks and logs alike.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["summarise_recording", "summarise_model", "load_npz"]


def summarise_recording(rec: Any) -> dict[str, Any]:
    """A plain-JSON summary of a recording (duration, channels, rate, labels, NaN runs)."""
    lost = np.isnan(rec.signals).any(axis=1)
    edges = np.diff(np.concatenate([[0], lost.astype(np.int8), [0]]))
    runs = list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))
    labels, counts = np.unique(rec.labels, return_counts=True)
    with np.errstate(all="ignore"):
        stats = {
            c: {"mean": float(np.nanmean(rec.signals[:, k])) if np.isfinite(rec.signals[:, k]).any() else None,
                "std": float(np.nanstd(rec.signals[:, k])) if np.isfinite(rec.signals[:, k]).any() else None,
                "nan_fraction": float(np.isnan(rec.signals[:, k]).mean())}
            for k, c in enumerate(rec.channels)
        }
    return {
        "n_samples": rec.n_samples,
        "duration_s": float(rec.t[-1] - rec.t[0] + 1.0 / rec.sample_rate),
        "start_s": float(rec.t[0]),
        "sample_rate_hz": rec.sample_rate,
        "channels": list(rec.channels),
        "channel_stats": stats,
        "labels": {str(k) if k else "(unknown)": int(v) for k, v in zip(labels, counts)},
        "nan_runs": {
            "count": len(runs),
            "samples": int(lost.sum()),
            "longest_s": (max(b - a for a, b in runs) / rec.sample_rate) if runs else 0.0,
            "first": [{"start_s": float(rec.t[a]), "samples": b - a} for a, b in runs[:5]],
        },
        "faults": len(rec.meta.get("faults", [])),
        "meta_keys": sorted(rec.meta),
    }


def summarise_model(model: Any) -> dict[str, Any]:
    """A plain-JSON summary of a model read by `load_model`: its class, classes and sensors.

    For a `TerrainEstimator`: the sensors with their channels and sample rates, the window and
    hop in s; for a single measurement model: its classes (and the number of input channels).
    """
    def plain(v: Any) -> Any:
        return v.item() if isinstance(v, np.generic) else v

    summary: dict[str, Any] = {"kind": "model", "class": type(model).__name__,
                               "fitted": hasattr(model, "classes_"),
                               "classes": [str(c) for c in getattr(model, "classes_", ())]}
    if hasattr(model, "sensor_names_"):
        channels = getattr(model, "channels_", {})
        rates = getattr(model, "sample_rates_", {})
        summary["sensors"] = {s: {"channels": list(channels.get(s, ())),
                                  "sample_rate_hz": plain(rates.get(s))}
                              for s in model.sensor_names_}
        summary["window_s"] = plain(getattr(model, "window", None))
        summary["hop_s"] = plain(getattr(model, "hop_seconds", None))
    elif hasattr(model, "n_features_in_"):
        summary["n_channels"] = plain(model.n_features_in_)
    return summary


def load_npz(path: "str | Path") -> tuple[str, Any]:
    """("recording", Recording) or ("model", model) for an .npz file; ValueError for neither."""
    from terrainest.persistence import load_model
    from terrainest.recording import load_recording

    path = Path(path)
    try:
        return "recording", load_recording(path)
    except ValueError as not_recording:
        try:
            return "model", load_model(path)
        except ValueError as not_model:
            raise ValueError(f"{not_recording}; as a model file: {not_model}") from None
