"""Protocol ``filter``: the fused terrain filter on simulated courses, with faults and a new terrain.

Setup: `TerrainEstimator` with the default measurement models (leg: `EchoStateClassifier`,
whisker: `EigenFeatureClassifier`) is trained on single-terrain recordings of every known
terrain from both rigs: ``train_recordings`` recordings per terrain (default 6, each with its
own seed, so its own draw of the terrain and of the sensor noise) sharing ``train_seconds``
(default 600 s). Several recordings show the models how a terrain varies from one recording
to the next; one long recording per terrain (``train_recordings=1``) shows them one draw of
each terrain. How the default was chosen, and the figures measured with it:
``docs/defaults.md``. Test courses are random sequences of 5-30 s segments over the known
terrains, driven by both rigs (other seeds). Conditions:

- ``clean``; ``dropout`` (20% of each sensor's samples lost in 0.1-1 s gaps); ``bumps`` (0.2
  impulsive disturbances per second); ``both`` (dropout and bumps);
- ``novel`` and ``novel_faults``: courses in which a terrain never seen in training takes about a
  quarter of the time, clean and with both faults.

Metrics per condition (steady state = windows at least ``settle`` s after a switch): per-window
accuracy of each single-window classifier, over the windows it could classify
(``<sensor>_window_accuracy``) and over every steady window on known terrain, the ones the fused
filter is scored on, a window whose samples were lost counting as an error
(``<sensor>_window_accuracy_all``; ``<sensor>_window_coverage`` is the share it could classify);
the gain of the fused filter over the best of them (``gain_over_best_single_window`` and
``gain_over_best_single_window_all``); filtered accuracy per sensor and fused; median switch
latency; expected calibration error of the fused posterior; new-terrain recall and false-alarm
rate. Where the errors are: ``fused_errors_by_time_since_switch`` (scored windows, errors and
errors that called known terrain "new", in bins of 0-1.5, 1.5-4.5, 4.5-12 and over 12 s after
the settling time) and ``confusion`` (true terrain -> called terrain -> windows, for the fused
filter and for each single-window classifier over the windows it could classify).

Rerun: ``terrainest evaluate --protocol filter --seed 0 --json`` (``--quick`` for a smaller
version, see `run`; ``--train-seconds 300 --train-recordings 3`` for another training setup).
Run times: ``docs/protocols.md``.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from terrainest._rng import as_generator

__all__ = ["confusion", "errors_by_time_since_switch", "run", "score_trace", "window_calls",
           "window_hits"]

#: Bins of time since the last switch (s after `settle`) for the fused filter's errors.
TSS_BINS = (0.0, 1.5, 4.5, 12.0)


def score_trace(trace: Any, known: Sequence[str], *, settle: float) -> dict[str, np.ndarray]:
    """Per-window scoring arrays of one belief trace; a window without information (MAP
    ``""``) is not a "new" call."""
    known = list(known)
    steady = trace.time_since_switch() >= settle
    novel_truth = np.array([t not in known for t in trace.truth])
    hyps = list(trace.hypotheses)
    target = np.array([hyps.index("new") if nt else hyps.index(t) for t, nt in zip(trace.truth, novel_truth)])
    return {"steady": steady, "novel": novel_truth, "correct": trace.correct(known=known),
            "target": target,
            "called_new": np.array([m not in known and m != "" for m in trace.map])}


def window_calls(probs: np.ndarray, known: Sequence[str],
                 scored: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The scored windows a single-window classifier could classify (bool, shape (n,)) and the
    terrain it called for each of them (shape (ok.sum(),)); see `window_hits` for the
    arguments."""
    probs = np.asarray(probs, dtype=float)
    ok = ~np.isnan(probs).all(axis=1) & np.asarray(scored, dtype=bool)
    return ok, np.asarray(known)[np.argmax(np.nan_to_num(probs[ok], nan=-1.0), axis=1)]


def window_hits(probs: np.ndarray, truth: np.ndarray, known: Sequence[str],
                scored: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whether a single-window classifier got each scored window right.

    Parameters
    ----------
    probs : ndarray, shape (n, len(known))
        The classifier's posterior over the known terrains per window; an all-NaN row is a
        window it could not classify (its samples were lost).
    truth : ndarray of str, shape (n,)
    known : sequence of str
    scored : ndarray of bool, shape (n,)
        The windows to score (steady windows on known terrain).

    Returns
    -------
    seen : ndarray of bool
        Over the scored windows it could classify.
    every : ndarray of bool, shape (scored.sum(),)
        Over every scored window, a window it could not classify counting as an error.
    """
    truth = np.asarray(truth)
    scored = np.asarray(scored, dtype=bool)
    ok, pred = window_calls(probs, known, scored)
    hit = np.zeros(truth.size, dtype=bool)
    hit[ok] = pred == truth[ok]
    return hit[ok], hit[scored]


def confusion(truth: Sequence[str], pred: Sequence[str], labels: Sequence[str]) -> dict[str, dict[str, int]]:
    """Counts of (true terrain, called terrain) pairs: ``{truth: {called: count}}`` for every
    label of `labels` (nonzero counts only, called terrains in order of count)."""
    truth, pred = np.asarray(truth).astype(str), np.asarray(pred).astype(str)
    if truth.shape != pred.shape:
        raise ValueError(f"truth and pred must have the same shape, got {truth.shape} and {pred.shape}")
    out: dict[str, dict[str, int]] = {}
    for t in labels:
        called, counts = np.unique(pred[truth == t], return_counts=True)
        order = np.argsort(-counts, kind="stable")
        out[str(t)] = {str(called[i]): int(counts[i]) for i in order}
    return out


def errors_by_time_since_switch(tss: np.ndarray, correct: np.ndarray, called_new: np.ndarray, *,
                                settle: float, bins: Sequence[float] = TSS_BINS) -> list[dict[str, Any]]:
    """The fused filter's scored windows and errors by time since the last switch.

    Parameters
    ----------
    tss : ndarray, shape (n,)
        Time since the last switch of every scored window (s, at least `settle`).
    correct, called_new : ndarray of bool, shape (n,)
        Whether the window was right, and whether it was called "new".
    bins : sequence of float
        Bin starts in seconds after `settle`; the last bin is open.

    Returns
    -------
    list of dict
        Per bin: ``from_s``, ``to_s`` (None for the open bin), ``windows``, ``errors`` and
        ``errors_new`` (errors that called a known terrain "new").
    """
    tss, correct, called_new = (np.asarray(a) for a in (tss, correct, called_new))
    if not (tss.shape == correct.shape == called_new.shape and tss.ndim == 1):
        raise ValueError("tss, correct and called_new must be 1-d arrays of the same length")
    edges = [settle + float(b) for b in bins] + [np.inf]
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (tss >= lo) & (tss < hi)
        out.append({"from_s": lo, "to_s": None if np.isinf(hi) else hi, "windows": int(sel.sum()),
                    "errors": int((sel & ~correct).sum()),
                    "errors_new": int((sel & ~correct & called_new).sum())})
    return out


def _conditions(dropout: float, bumps: float) -> dict[str, tuple[float, float, bool]]:
    """The six conditions by name: (dropout fraction, bumps per s, with the never-seen terrain)."""
    return {"clean": (0.0, 0.0, False), "dropout": (dropout, 0.0, False),
            "bumps": (0.0, bumps, False), "both": (dropout, bumps, False),
            "novel": (0.0, 0.0, True), "novel_faults": (dropout, bumps, True)}


def _with_faults(recs: dict[str, Any], dropout: float, bumps: float,
                 rng: np.random.Generator) -> dict[str, Any]:
    """Every sensor's recording with its own draw of the faults (unchanged when both are 0)."""
    from terrainest.physics.sensors import inject_faults

    if not (dropout or bumps):
        return dict(recs)
    return {s: inject_faults(rec, dropout=dropout, bumps=bumps, random_state=int(rng.integers(2**31)))
            for s, rec in recs.items()}


def _fused_arrays(trace: Any, sc: dict[str, np.ndarray], known: Sequence[str]) -> dict[str, Any]:
    """What the fused trace of one course adds to a condition's pool: per-window arrays of its
    scored (steady, known-terrain) windows, its switch latencies (s), its steady posteriors and
    targets, and each single-window classifier's hits and calls."""
    from terrainest.evaluation.common import switch_latencies

    scored = sc["steady"] & ~sc["novel"]
    truth = np.asarray(trace.truth)
    out: dict[str, Any] = {
        "tss": trace.time_since_switch()[scored], "called_new": sc["called_new"][scored],
        "called_fused": np.asarray(trace.map)[scored], "truth_fused": truth[scored],
        "latencies": switch_latencies(trace.t, trace.truth, trace.map, known),
        "probs": trace.probs[sc["steady"]], "targets": sc["target"][sc["steady"]],
        "new_rec": sc["called_new"][sc["steady"] & sc["novel"]],
        "new_fa": sc["called_new"][sc["steady"] & ~sc["novel"]]}
    cols = [list(trace.hypotheses).index(k) for k in known]
    for s in ("leg", "whisker"):
        sp = trace.sensor_probs[s][:, cols]
        out[f"{s}_window"], out[f"{s}_window_all"] = window_hits(sp, trace.truth, known, scored)
        ok, out[f"called_{s}_window"] = window_calls(sp, known, scored)
        out[f"truth_{s}_window"] = truth[ok]
    return out


def _pool_condition(est: Any, courses: list[dict[str, Any]], known: Sequence[str], dropout: float,
                    bumps: float, settle: float, rng: np.random.Generator) -> dict[str, list]:
    """Run the fused estimator and each sensor alone over every course of one condition (faults
    drawn per course and sensor from `rng`); returns lists of per-course arrays by key (the
    filtered hits ``fused``, ``leg``, ``whisker`` and `_fused_arrays`' keys)."""
    pool: dict[str, list] = {}
    for recs in courses:
        faulty = _with_faults(recs, dropout, bumps, rng)
        traces = est.run_subsets(faulty, [tuple(faulty), ("leg",), ("whisker",)])
        for setup, trace in zip(("fused", "leg", "whisker"), traces.values()):
            sc = score_trace(trace, known, settle=settle)
            pool.setdefault(setup, []).append(sc["correct"][sc["steady"] & ~sc["novel"]])
            if setup == "fused":
                for key, value in _fused_arrays(trace, sc, known).items():
                    if key == "latencies":
                        pool.setdefault(key, []).extend(value)
                    else:
                        pool.setdefault(key, []).append(value)
    return pool


def _condition_result(pool: dict[str, list], known: Sequence[str], *, is_novel: bool,
                      settle: float) -> dict[str, Any]:
    """The JSON-ready metrics of one condition from its pool (see the module docstring)."""
    from terrainest.filters.consistency import expected_calibration_error

    cat = {k: np.concatenate(v) if v else np.zeros(0) for k, v in pool.items() if k != "latencies"}
    lat = np.array(pool.get("latencies", []), dtype=float)
    res: dict[str, Any] = {
        "fused_filtered_accuracy": float(cat["fused"].mean()),
        "leg_filtered_accuracy": float(cat["leg"].mean()),
        "whisker_filtered_accuracy": float(cat["whisker"].mean()),
        "leg_window_accuracy": float(cat["leg_window"].mean()),
        "whisker_window_accuracy": float(cat["whisker_window"].mean()),
        "median_switch_latency_s": float(np.nanmedian(lat)) if np.isfinite(lat).any() else None,
        "switches_missed": int(np.isnan(lat).sum()),
        "switches": int(lat.size),
        "ece": float(expected_calibration_error(cat["probs"], cat["targets"])),
        "false_alarm_rate": float(cat["new_fa"].mean()),
    }
    for s in ("leg", "whisker"):
        res[f"{s}_window_accuracy_all"] = float(cat[f"{s}_window_all"].mean())
        res[f"{s}_window_coverage"] = float(cat[f"{s}_window"].size / max(1, cat[f"{s}_window_all"].size))
    for tail in ("", "_all"):
        best = max(res[f"leg_window_accuracy{tail}"], res[f"whisker_window_accuracy{tail}"])
        res[f"best_single_window_accuracy{tail}"] = best
        res[f"gain_over_best_single_window{tail}"] = res["fused_filtered_accuracy"] - best
    if is_novel:
        res["new_terrain_recall"] = float(cat["new_rec"].mean())
    res["fused_errors_by_time_since_switch"] = errors_by_time_since_switch(
        cat["tss"], cat["fused"], cat["called_new"], settle=settle)
    res["confusion"] = {name: confusion(cat[f"truth_{name}"], cat[f"called_{name}"], known)
                        for name in ("fused", "leg_window", "whisker_window")}
    return res


def run(*, seed: int = 0, quick: bool = False, novel: str = "carpet",
        known: Sequence[str] | None = None, train_seconds: float | None = None,
        n_courses: int | None = None, course_seconds: float | None = None,
        dropout: float = 0.2, bumps: float = 0.2, settle: float = 3.0,
        hop: float | None = None, train_recordings: int = 6,
        progress: bool = False) -> dict[str, Any]:
    """Run the filter study; returns plain JSON-ready numbers per condition.

    Parameters
    ----------
    seed : int
        Master seed (training recordings, estimator, courses, faults).
    quick : bool
        A smaller study with the same conditions and metrics: 120 s of training per terrain
        (unless `train_seconds` is given), 2 courses of 90 s per condition (unless given)
        instead of 6 of 180 s. Its figures are noisier (fewer switches and windows).
    novel : str
        The terrain never seen in training.
    known : sequence of str, optional
        Known terrains; default the catalogue without `novel`.
    train_seconds : float, optional
        Training time per terrain in s (default 600, quick 120), split evenly over
        `train_recordings` recordings (seeds ``1000 + seed + 100 i``).
    n_courses, course_seconds : optional
        Courses per condition and their length in s.
    dropout, bumps : float
        Fraction of samples lost, and bumps per second, in the faulty conditions.
    settle : float
        Seconds after every switch that are not scored.
    hop : float, optional
        The estimator's hop in s (default half its window).
    train_recordings : int
        Recordings per terrain the training time is split over (each its own draw).
    progress : bool
        Progress bars while the training data is simulated.

    Returns
    -------
    dict
        Per condition (``clean``, ``dropout``, ``bumps``, ``both``, ``novel``,
        ``novel_faults``) the metrics of the module docstring, and ``setup``.
    """
    from terrainest.estimator import TerrainEstimator
    from terrainest.evaluation.common import (check_train_recordings, check_train_seconds,
                                              simulated_courses, training_recordings,
                                              training_seeds)
    from terrainest.physics.terrain import TERRAINS

    known = tuple(t for t in TERRAINS if t != novel) if known is None else tuple(known)
    if novel in known:
        raise ValueError(f"the never-seen terrain {novel!r} must not be among the known terrains")
    n_recordings = check_train_recordings(train_recordings)
    train_seconds = check_train_seconds(train_seconds) or (120.0 if quick else 600.0)
    n_courses = n_courses or (2 if quick else 6)
    course_seconds = course_seconds or (90.0 if quick else 180.0)
    rng = as_generator(seed)
    train = training_recordings(known, seconds=train_seconds / n_recordings,
                                seeds=training_seeds(seed, n_recordings), progress=progress)
    est = TerrainEstimator(auto_label=False, hop=hop, random_state=int(rng.integers(2**31)))
    est.fit(train)
    courses = {is_novel: simulated_courses(known, n_courses, course_seconds,
                                           novel=novel if is_novel else None, random_state=rng)
               for is_novel in (False, True)}
    results: dict[str, Any] = {}
    for name, (drop, bump, is_novel) in _conditions(dropout, bumps).items():
        pool = _pool_condition(est, courses[is_novel], known, drop, bump, settle, rng)
        results[name] = _condition_result(pool, known, is_novel=is_novel, settle=settle)
    results["setup"] = {"known": list(known), "novel": novel, "train_seconds": train_seconds,
                        "train_recordings": n_recordings,
                        "courses_per_condition": n_courses, "course_seconds": course_seconds,
                        "dropout": dropout, "bumps_per_s": bumps, "settle_s": settle, "seed": seed,
                        "window_s": est.window, "hop_s": est.hop_seconds, "fusion_weights": est.fusion_weights_}
    return results
