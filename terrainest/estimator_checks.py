"""Validation of `TerrainEstimator`'s parameters and inputs, with errors that say what to do."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from terrainest.recording import Recording

__all__ = ["check_estimator_params", "check_fit_input", "check_run_input", "check_step_samples"]


def _positive(v: Any) -> bool:
    return (not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating))
            and math.isfinite(v) and v > 0)


def _check_looks(est: Any) -> None:
    if est.look_alike is not None:
        if not isinstance(est.look_alike, Mapping):
            raise ValueError(f"look_alike must be a dict of sensor name -> probability, got "
                             f"{est.look_alike!r}")
        for name, v in est.look_alike.items():
            if not (isinstance(v, (int, float)) and 0.0 <= v < 1.0):
                raise ValueError(f"look_alike[{name!r}] must be in [0, 1), got {v!r}")
    lm = est.look_memory
    if isinstance(lm, bool) or not (isinstance(lm, (int, float)) and 0.0 <= lm <= 1.0):
        raise ValueError(f"look_memory must be a probability in [0, 1], got {lm!r}")
    mix = est.look_mix
    if mix is not None:
        if not _positive(mix):
            raise ValueError(f"look_mix must be None or a positive number, got {mix!r}")
        if lm > 0:
            raise ValueError("look_memory and look_mix are two models of a never-seen terrain's "
                             "look; set one of them (look_memory=0 or look_mix=None)")


def check_estimator_params(est: Any) -> None:
    """Raise ValueError naming the first invalid parameter of `est`."""
    for name in ("window", "expected_duration"):
        if not _positive(getattr(est, name)):
            raise ValueError(f"{name} must be a positive number of seconds, got {getattr(est, name)!r}")
    if est.hop is not None and not _positive(est.hop):
        raise ValueError(f"hop must be a positive number of seconds, got {est.hop!r}")
    if not isinstance(est.sensor_health, (bool, np.bool_)):
        raise ValueError(f"sensor_health must be True or False, got {est.sensor_health!r}")
    if not _positive(est.new_entry_weight):
        raise ValueError(f"new_entry_weight must be a positive number, got {est.new_entry_weight!r}")
    _check_looks(est)
    if not (isinstance(est.floor, (int, float)) and 0 < est.floor < 1):
        raise ValueError(f"floor must be in (0, 1), got {est.floor!r}")
    for name in ("min_new_windows", "retrain_every", "max_per_class", "n_folds"):
        v = getattr(est, name)
        if name == "n_folds" and isinstance(v, str) and v == "auto":
            continue
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (2 if name == "n_folds" else 1):
            raise ValueError(f"{name} must be a positive integer (n_folds: 'auto' or >= 2), got {v!r}")


def check_fit_input(est: Any, recordings: Any, specs: Mapping[str, Any]) -> None:
    """Raise ValueError unless `recordings` maps known sensors to lists of Recordings of one
    channel layout and one sample rate each."""
    if not isinstance(recordings, Mapping) or not recordings:
        raise ValueError("recordings must map sensor names to lists of labelled Recordings")
    unknown_rho = set(est.look_alike or {}) - set(specs)
    if unknown_rho:
        raise ValueError(f"look_alike names unknown sensors {sorted(unknown_rho)}; the "
                         f"estimator's sensors are {sorted(specs)}")
    unknown = set(recordings) - set(specs)
    if unknown:
        raise ValueError(f"recordings for unknown sensors {sorted(unknown)}; the estimator's "
                         f"sensors are {sorted(specs)}")
    for s, recs in recordings.items():
        recs = list(recs) if isinstance(recs, (list, tuple)) else recs
        if not isinstance(recs, list) or not recs or not all(isinstance(r, Recording) for r in recs):
            raise ValueError(f"recordings[{s!r}] must be a non-empty list of Recordings")
        if any(r.channels != recs[0].channels for r in recs):
            raise ValueError(f"recordings of sensor {s!r} have different channels")
        rates = {r.sample_rate for r in recs}
        if len(rates) != 1:
            raise ValueError(f"recordings of sensor {s!r} have different sample rates "
                             f"{sorted(rates)}; resample them to one rate first")


def check_run_input(est: Any, recordings: Any) -> None:
    """Raise unless `recordings` maps fitted sensors to Recordings of their fitted layout."""
    if not isinstance(recordings, Mapping) or not recordings:
        raise ValueError("run needs a dict of sensor name -> Recording")
    unknown = set(recordings) - set(est.sensor_names_)
    if unknown:
        raise ValueError(f"no measurement model for sensors {sorted(unknown)}; fitted sensors: "
                         f"{list(est.sensor_names_)}")
    for s, rec in recordings.items():
        if not isinstance(rec, Recording):
            raise TypeError(f"recordings[{s!r}] must be a Recording, got {type(rec).__name__}")
        if rec.channels != est.channels_[s]:
            raise ValueError(f"sensor {s!r} was fitted on channels {est.channels_[s]}, "
                             f"got {rec.channels}")
        if rec.sample_rate != est.sample_rates_[s]:
            raise ValueError(f"sensor {s!r} was fitted at {est.sample_rates_[s]} Hz, got "
                             f"{rec.sample_rate} Hz; resample it first")


def check_step_samples(est: Any, samples: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Every fitted sensor's new samples as (m, n_channels) arrays covering one stretch of time."""
    if not isinstance(samples, Mapping) or set(samples) != set(est.sensor_names_):
        got = sorted(samples) if isinstance(samples, Mapping) else type(samples).__name__
        raise ValueError(f"step needs samples of every fitted sensor {list(est.sensor_names_)}, "
                         f"got {got}")
    chunk_s, checked = None, {}
    for s in est.sensor_names_:  # check every sensor before buffering any
        a = np.asarray(samples[s], dtype=float)
        if a.ndim == 1 and len(est.channels_[s]) == 1:
            a = a[:, None]
        if a.ndim != 2 or a.shape[1] != len(est.channels_[s]):
            raise ValueError(f"samples[{s!r}] must have shape (m, {len(est.channels_[s])}), "
                             f"got {a.shape}")
        if np.isinf(a).any():
            raise ValueError(f"samples[{s!r}] contains infinite values; mark lost samples NaN")
        dur = a.shape[0] / est.sample_rates_[s]
        if chunk_s is None:
            chunk_s = dur
        elif abs(dur - chunk_s) > 0.5 / min(est.sample_rates_.values()):
            raise ValueError("step needs the same stretch of time from every sensor "
                             f"({chunk_s:.3f} s vs {dur:.3f} s)")
        checked[s] = a
    return checked
