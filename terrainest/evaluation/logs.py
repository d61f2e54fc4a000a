"""Protocol ``logs``: the estimator's defaults on a folder of labelled real logs, beside a baseline.

The folder is read by `terrainest.load_log_folder` (layouts and configuration: its module
docstring; the README's "Your own logs"). Runs are split 70/30 (`train_fraction`), stratified by
terrain (a terrain with one run is only trained on; every sensor trained on every terrain it
recorded), ten times by default. On every split:

- ``TerrainEstimator(random_state=...)`` with its defaults is fitted on the training runs and
  run over every test run with all its sensors (fused) and with each sensor alone;
- `BandPowerHMMBaseline` (log band powers + logistic regression + sticky HMM, with the
  estimator's window, hop and expected duration) is fitted and run on the same runs.

Accuracies pool the labelled windows of the test runs; a window whose belief is not informed, or
is "new" or a created class, counts as wrong. ``called_new`` is the share of windows of known
terrains whose most probable hypothesis is "new" or a created class; ``created_classes`` the
number of classes created over the test runs (each run starts from the fitted estimator);
``ece`` the top-label calibration error of the filtered posterior (known classes, the rest
pooled). Runs missing a sensor's file are scored with the sensors they have; the fusion is
compared with each sensor alone on the runs every sensor recorded (``fused_filtered_common``,
``per_sensor`` -> sensor -> ``filtered_common``, ``fused_minus_best_sensor``). With
``open_set``, every terrain in turn is also left out of training, and the estimator's recall
of "new" on it and false "new" on the others are reported, with how far its belief off the
known terrains separates the left-out terrain's windows from the others' whatever the
threshold: ``open_set_auc`` and ``open_set_recall_bound`` (the recall at the threshold that
flags `OPEN_SET_FALSE_RATE` of the known windows, chosen on the test windows: a bound on what
any rule for calling "new" achieves at that false-alarm rate with this evidence).

Rerun: ``terrainest evaluate --protocol logs --data DIR [--config FILE] --seed 0 --json``.
Figures and run times: ``docs/protocols.md``.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Mapping, Sequence

import numpy as np

from terrainest._rng import as_generator
from terrainest.belief import estimates
from terrainest.evaluation.common import separation

__all__ = ["run", "split_runs", "OPEN_SET_FALSE_RATE"]

#: The false "new" rate at which the open set's recall bound is read (issue 21's 5%).
OPEN_SET_FALSE_RATE = 0.05
#: Draws of a terrain's runs `split_runs` makes to train every sensor on it.
REDRAWS = 100

_FOLDERS: dict[tuple, Any] = {}


def _fingerprint(data: Any) -> tuple:
    """Every file under the folder with its size and modification time (a changed folder is
    read again)."""
    from pathlib import Path

    root = Path(data)
    if not root.is_dir():
        return ()
    return tuple(sorted((str(p.relative_to(root)), st.st_size, st.st_mtime_ns)
                        for p in root.rglob("*") if p.is_file() for st in [p.stat()]))


def _folder(data: Any, config: Any):
    """The folder, read once per process while its files are unchanged (workers read it
    themselves)."""
    from terrainest.logfolder import load_log_folder

    key = (str(data), repr(config), _fingerprint(data))
    if key not in _FOLDERS:
        _FOLDERS.clear()
        _FOLDERS[key] = load_log_folder(data, config=config)
    return _FOLDERS[key]


def split_runs(terrains: Sequence[str], train_fraction: float,
               rng: np.random.Generator,
               sensors: Sequence[frozenset] | None = None) -> tuple[list[int], list[int]]:
    """One stratified split of runs (given by their terrains) into training and test indices.

    Every terrain with at least two runs puts ``round((1 - train_fraction) n)`` of its `n`
    runs (at least one, at most ``n - 1``) into the test set; a terrain with one run is only
    trained on. With `sensors` (the sensors each run recorded), a terrain's runs are drawn
    again (up to `REDRAWS` times) while its training runs miss a sensor that some of its runs
    recorded, since every sensor is trained on the same terrains (`TerrainEstimator.fit`);
    a draw that already covers every sensor takes nothing more from `rng`. Both lists are
    sorted.
    """
    terrains = np.asarray(terrains)
    train, test = [], []
    for k in sorted(set(terrains.tolist())):
        idx = np.flatnonzero(terrains == k)
        n_test = 0 if idx.size < 2 else int(min(idx.size - 1, max(1, round((1 - train_fraction) * idx.size))))
        wanted = frozenset().union(*(sensors[i] for i in idx)) if sensors is not None else None
        for _ in range(REDRAWS):
            order = idx[rng.permutation(idx.size)]
            if wanted is None or frozenset().union(*(sensors[i] for i in order[n_test:])) == wanted:
                break
        test += order[:n_test].tolist()
        train += order[n_test:].tolist()
    return sorted(train), sorted(test)


def _pooled(parts: list[np.ndarray]) -> float:
    return float(np.concatenate(parts).mean()) if parts and sum(p.size for p in parts) else float("nan")


def _known_probs(probs: np.ndarray, hypotheses: Sequence[str], classes: Sequence[str]) -> np.ndarray:
    """The posterior over the known `classes`, with every other hypothesis pooled in a last column."""
    cols = [list(hypotheses).index(c) for c in classes]
    rest = [j for j in range(len(hypotheses)) if j not in cols]
    return np.column_stack([probs[:, cols], probs[:, rest].sum(axis=1)])


def _fused_window(est: Any, trace: Any, sensors: list[str]) -> np.ndarray:
    """The sensors' single-window posteriors fused as the filter fuses them (fusion weights,
    or a sensor's solo weight in a window only it measured), as log scores (n_windows, H)."""
    logp = {s: np.log(np.clip(trace.sensor_probs[s], 1e-300, 1)) for s in sensors}
    measured = {s: ~np.isnan(v).any(axis=1) for s, v in logp.items()}
    count = sum(m.astype(int) for m in measured.values())
    total = np.zeros_like(next(iter(logp.values())))
    for s, v in logp.items():
        w = np.where(count == 1, est.solo_weights_[s], est.fusion_weights_[s])
        total += np.where(measured[s][:, None], w[:, None] * np.nan_to_num(v), 0.0)
    return total


def _score_estimator(est: Any, courses: list[Mapping[str, Any]]) -> dict[str, Any]:
    """Fused and per-sensor accuracies, "new" calls, created classes and ECE over test courses."""
    from terrainest.filters.consistency import expected_calibration_error

    classes = [str(c) for c in est.classes_]
    hits, window_hits, new_calls, truths, maps, P, Y = [], [], [], [], [], [], []
    every = set(est.sensor_names_)
    common_hits = []  # on the runs every sensor recorded
    sensor_window: dict[str, list] = {s: [] for s in est.sensor_names_}
    created, t0 = 0, time.perf_counter()
    alone = []  # per course: each sensor's trace alone (with more than one sensor)
    for course in courses:
        fused = tuple(course)
        subsets = [fused] + ([(s,) for s in course] if len(every) > 1 else [])
        traces = est.run_subsets(course, subsets)
        trace = traces[fused]
        alone.append({s: traces[(s,)] for s in course if (s,) in traces})
        lab = trace.truth != ""
        truth, mp = trace.truth[lab], trace.map[lab]
        hits.append(mp == truth)
        if set(course) == every:
            common_hits.append(mp == truth)
        truths.append(truth)
        maps.append(mp)
        new_calls.append(np.array([m not in classes and m != "" for m in mp]))
        created += len(trace.created)
        hyp = np.array(trace.hypotheses)
        window_hits.append(estimates(hyp, _fused_window(est, trace, list(course)))[lab] == truth)
        for s in course:
            sp = trace.sensor_probs[s][lab]
            ok = ~np.isnan(sp).any(axis=1)
            sensor_window[s].append(estimates(hyp, np.log(np.clip(sp[ok], 1e-300, 1))) == truth[ok])
        P.append(_known_probs(trace.probs[lab], trace.hypotheses, classes))
        Y.append(np.array([classes.index(t) for t in truth]))
    run_s = time.perf_counter() - t0
    P, Y = np.concatenate(P), np.concatenate(Y)
    return {"filtered": _pooled(hits), "window": _pooled(window_hits),
            "filtered_common": _pooled(common_hits),
            "called_new": _pooled(new_calls), "created_classes": created,
            "ece": expected_calibration_error(P, Y), "run_s": run_s, "alone": alone,
            "sensor_window": {s: _pooled(v) for s, v in sensor_window.items() if v},
            "truth": np.concatenate(truths), "map": np.concatenate(maps)}


def _sensor_filtered(est: Any, courses: list[Mapping[str, Any]],
                     alone: list[Mapping[str, Any]]) -> tuple[dict, dict]:
    """Filtered accuracy of each sensor alone (`alone`: per course, the fitted estimator's
    trace on each sensor only): over every run it recorded, and over the runs every sensor
    recorded (where the fusion's figure compares with it)."""
    out, common = {}, {}
    every = set(est.sensor_names_)
    for s in est.sensor_names_:
        hits, hits_common = [], []
        for course, traces in zip(courses, alone):
            if s in traces:
                trace = traces[s]
                lab = trace.truth != ""
                hits.append(trace.map[lab] == trace.truth[lab])
                if set(course) == every:
                    hits_common.append(hits[-1])
        if hits:
            out[s] = _pooled(hits)
        if hits_common:
            common[s] = _pooled(hits_common)
    return out, common


def _sensor_figures(est: Any, courses: list[Mapping[str, Any]],
                    scored: Mapping[str, Any]) -> dict[str, Any]:
    """``sensor_filtered`` (every run a sensor recorded) and ``sensor_common`` (the runs every
    sensor recorded) of `_sensor_filtered`; with one sensor, the fused figures."""
    if len(est.sensor_names_) > 1:
        every, common = _sensor_filtered(est, courses, scored["alone"])
        return {"sensor_filtered": every, "sensor_common": common}
    s = est.sensor_names_[0]
    return {"sensor_filtered": {s: scored["filtered"]}, "sensor_common": {s: scored["filtered"]}}


def _score_baseline(train: Mapping[str, list], courses: list[Mapping[str, Any]],
                    est: Any) -> dict[str, Any]:
    """The baseline's single-window and filtered accuracies on the test courses."""
    from terrainest.evaluation.baseline import BandPowerHMMBaseline

    base = BandPowerHMMBaseline(window=est.window, hop=est.hop_seconds,
                                expected_duration=est.expected_duration).fit(train)
    window, filtered = [], []
    for course in courses:
        out = base.run(course)
        lab = out["truth"] != ""
        truth = out["truth"][lab]
        window.append(base.classes_[np.argmax(np.nan_to_num(out["window"][lab], nan=-1.0), axis=1)] == truth)
        filtered.append(base.classes_[np.argmax(out["filtered"][lab], axis=1)] == truth)
    return {"filtered": _pooled(filtered), "window": _pooled(window)}


def _confusion(truth: np.ndarray, pred: np.ndarray, classes: Sequence[str]) -> list[list[int]]:
    """Counts (true class x called class, "new" or created last, uninformed not counted)."""
    cols = list(classes) + ["new"]
    C = np.zeros((len(classes), len(cols)), dtype=int)
    for t, p in zip(truth, pred):
        if p == "":
            continue
        C[list(classes).index(t), cols.index(p) if p in classes else len(classes)] += 1
    return C.tolist()


def _open_set(folder: Any, train: list[int], test: list[int], seed: int) -> dict[str, Any]:
    """Leave each terrain out of training in turn: recall of "new" on it, false "new" elsewhere,
    and how far the estimator's belief off the known terrains separates the two whatever the
    threshold (`separation` at `OPEN_SET_FALSE_RATE` of the known windows)."""
    from terrainest.estimator import TerrainEstimator

    runs = folder.runs
    recall, false_new, auc, bound = {}, {}, {}, {}
    for k in sorted({runs[i].terrain for i in train}):
        kept = [runs[i] for i in train if runs[i].terrain != k]
        if len({r.terrain for r in kept}) < 2:
            continue
        est = TerrainEstimator(random_state=seed).fit(folder.recordings(kept))
        known = {str(c) for c in est.classes_}
        novel_hits, false_hits, novel_off, known_off = [], [], [], []
        for i in test:
            trace = est.run(folder.course(runs[i]))
            lab = trace.truth != ""
            called = np.array([m not in known and m != "" for m in trace.map[lab]])
            on_known = [j for j, h in enumerate(trace.hypotheses) if h in known]
            off = 1.0 - trace.probs[lab][:, on_known].sum(axis=1)
            novel = runs[i].terrain == k
            (novel_hits if novel else false_hits).append(called)
            (novel_off if novel else known_off).append(off)
        if novel_hits:
            recall[k] = _pooled(novel_hits)
            false_new[k] = _pooled(false_hits)
            auc[k], bound[k] = separation(np.concatenate(novel_off),
                                          np.concatenate(known_off) if known_off else np.array([]),
                                          OPEN_SET_FALSE_RATE)
    return {"recall": recall, "false_new": false_new, "auc": auc, "recall_bound": bound}


def run_split(data: Any, config: Any, train: list[int], test: list[int], seed: int,
              open_set: bool = False) -> dict[str, Any]:
    """Every figure of one split (module-level, so that process pools can run it)."""
    from terrainest.estimator import TerrainEstimator

    folder = _folder(data, config)
    train_recs = folder.recordings([folder.runs[i] for i in train])
    courses = [folder.course(folder.runs[i]) for i in test]
    t0 = time.perf_counter()
    est = TerrainEstimator(random_state=seed).fit(train_recs)
    fit_s = time.perf_counter() - t0
    scored = _score_estimator(est, courses)
    classes = [str(c) for c in est.classes_]
    truth, pred = scored.pop("truth"), scored.pop("map")
    sensors = _sensor_figures(est, courses, scored)
    scored.pop("alone")
    out = {"fit_s": fit_s, **scored, **sensors,
           "class_recall": {k: float(np.mean(pred[truth == k] == k)) for k in classes
                            if np.any(truth == k)},
           "confusion": _confusion(truth, pred, classes), "classes": classes,
           "fusion_weights": {s: float(w) for s, w in est.fusion_weights_.items()},
           "baseline": _score_baseline(train_recs, courses, est)}
    if open_set:
        out["open_set"] = _open_set(folder, train, test, seed)
    return out


def _summary(values: Sequence[float]) -> dict[str, Any]:
    vals = np.asarray(values, dtype=float)
    return {"mean": float(np.nanmean(vals)) if vals.size and not np.isnan(vals).all() else float("nan"),
            "std": float(np.nanstd(vals)) if vals.size and not np.isnan(vals).all() else float("nan"),
            "per_split": vals.round(4).tolist()}


def _run_job(job: tuple) -> dict[str, Any]:
    """`run_split` of one job tuple (for Dask, which maps over single items)."""
    return run_split(*job)


def _map_splits(jobs: list[tuple], workers: int, progress: bool,
                scheduler: str | None = None) -> list[dict[str, Any]]:
    """`run_split` over the jobs: on a Dask cluster with `scheduler`, else in a process pool
    when ``workers > 1``; results in job order."""
    from terrainest.datasets import dask_map, pool_context

    if scheduler is not None:
        return dask_map(_run_job, jobs, scheduler)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(jobs), desc="log splits", unit="split", file=sys.stderr)
    try:
        if workers == 1:
            results = []
            for job in jobs:
                results.append(run_split(*job))
                if bar is not None:
                    bar.update()
            return results
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers, mp_context=pool_context()) as pool:
            futures = [pool.submit(run_split, *job) for job in jobs]
            for f in futures:
                f.add_done_callback(lambda _: bar.update() if bar is not None else None)
            return [f.result() for f in futures]
    finally:
        if bar is not None:
            bar.close()


def _aggregate(results: list[dict[str, Any]], open_set: bool) -> dict[str, Any]:
    sensors = sorted({s for r in results for s in r["sensor_filtered"]})
    fused = [r["filtered"] for r in results]
    best = [max(r["sensor_common"].values(), default=np.nan) for r in results]
    fused_common = [r["filtered_common"] for r in results]
    out = {"fused_filtered": _summary(fused), "fused_window": _summary([r["window"] for r in results]),
           "baseline_filtered": _summary([r["baseline"]["filtered"] for r in results]),
           "baseline_window": _summary([r["baseline"]["window"] for r in results]),
           "fused_filtered_common": _summary(fused_common),
           "fused_minus_best_sensor": _summary(np.subtract(fused_common, best)),
           "called_new": _summary([r["called_new"] for r in results]),
           "created_classes": _summary([r["created_classes"] for r in results]),
           "ece": _summary([r["ece"] for r in results]),
           "fit_s": _summary([r["fit_s"] for r in results]),
           "run_s": _summary([r["run_s"] for r in results]),
           "per_sensor": {s: {"filtered": _summary([r["sensor_filtered"].get(s, np.nan) for r in results]),
                              "filtered_common": _summary([r["sensor_common"].get(s, np.nan)
                                                           for r in results]),
                              "window": _summary([r["sensor_window"].get(s, np.nan) for r in results])}
                          for s in sensors}}
    classes = results[0]["classes"]
    out["per_class_recall"] = {k: _summary([r["class_recall"].get(k, np.nan) for r in results])
                               for k in classes}
    if all(r["classes"] == classes for r in results):
        out["confusion"] = {"classes": classes, "called": classes + ["new"],
                            "counts": np.sum([r["confusion"] for r in results], axis=0).tolist()}
    out["fusion_weights"] = [r["fusion_weights"] for r in results]
    if open_set:
        out["open_set_new_recall"] = _summary([np.mean(list(r["open_set"]["recall"].values()))
                                               for r in results])
        out["open_set_false_new"] = _summary([np.mean(list(r["open_set"]["false_new"].values()))
                                              for r in results])
        out["open_set_auc"] = _summary([np.mean(list(r["open_set"]["auc"].values()))
                                        for r in results])
        out["open_set_recall_bound"] = _summary(
            [np.mean(list(r["open_set"]["recall_bound"].values())) for r in results])
        out["open_set_per_class"] = {
            k: {key: _summary([r["open_set"][key].get(k, np.nan) for r in results])
                for key in ("recall", "false_new", "auc", "recall_bound")}
            for k in sorted({k for r in results for k in r["open_set"]["recall"]})}
    return out


def run(*, data: Any, config: Any = None, seed: int = 0, splits: int | None = None,
        train_fraction: float = 0.7, open_set: bool = False, workers: int = 1,
        quick: bool = False, scheduler: str | None = None,
        progress: bool = False) -> dict[str, Any]:
    """Evaluate the estimator's defaults and the baseline on a folder of labelled logs.

    Parameters
    ----------
    data : path
        The folder (one subfolder per terrain).
    config : path or mapping, optional
        The folder's configuration (default ``data/terrainest.json`` when it exists).
    seed : int
        Seed of the splits and of the estimators.
    splits : int, optional
        Random splits by run (default 10; 2 with `quick`, the first two of the full run).
    train_fraction : float
        Share of every terrain's runs used for training.
    open_set : bool
        Also leave every terrain out in turn and score the detection of it as "new".
    workers : int
        Processes over the splits (results do not depend on it).
    quick : bool
        The first two splits of the full protocol.
    scheduler : str, optional
        Run the splits on a Dask distributed cluster at this address (``tcp://host:8786``), or
        ``"local"`` for a local one (needs ``terrainest[dask]``); results do not depend on it.
    progress : bool
        A progress bar over the splits (tqdm, on standard error).

    Returns
    -------
    dict
        Each figure as ``{"mean", "std", "per_split"}`` (see the module docstring), plus
        ``per_class_recall``, ``confusion`` (summed counts), ``fusion_weights`` and ``setup``.
    """
    splits = (2 if quick else 10) if splits is None else splits
    if isinstance(splits, bool) or not isinstance(splits, int) or splits < 1:
        raise ValueError(f"splits must be a positive integer, got {splits!r}")
    if not (0 < train_fraction < 1):
        raise ValueError(f"train_fraction must be in (0, 1), got {train_fraction!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    folder = _folder(data, config)
    terrains = [r.terrain for r in folder.runs]
    sensors = [frozenset(r.sensors) for r in folder.runs]
    if sum(terrains.count(k) >= 2 for k in set(terrains)) < 2:
        raise ValueError(f"{data}: the logs protocol needs at least two terrains with two or more "
                         f"runs each (it has {dict((k, terrains.count(k)) for k in sorted(set(terrains)))})")
    rng = as_generator(seed)
    jobs = []
    for _ in range(splits):
        train, test = split_runs(terrains, train_fraction, rng, sensors)
        jobs.append((data, config, train, test, int(rng.integers(2**31)), open_set))
    out = _aggregate(_map_splits(jobs, workers, progress, scheduler), open_set)
    out["setup"] = {"data": str(data), "runs": len(folder.runs), "terrains": list(folder.terrains),
                    "sensors": list(folder.sensors), "sample_rates": dict(folder.sample_rates),
                    "splits": splits, "train_fraction": train_fraction, "seed": seed,
                    "test_runs": [[folder.runs[i].name for i in job[3]] for job in jobs]}
    return out
