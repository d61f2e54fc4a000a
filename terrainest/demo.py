"""`terrainest demo`: the whole system on built-in defaults, with a report.

1. Datasets for both rigs (the leg of seed A and the whisker of seed B) over every catalogue
   terrain, from the dataset cache when they were made before (`terrainest.datasets`).
2. A `TerrainEstimator` trained on all terrains but one (the never-seen terrain, ``carpet`` by
   default, as in seed B).
3. A course with terrain switches and the never-seen terrain, driven by both rigs, estimated
   clean and with transient sensor loss (20% dropout) plus bumps.
4. The seeds' own analyses on the same data: seed A Table 2 (reservoir network against the SD
   and metrology baselines), seed B Fig. 8 (confusion matrices), Table I (new-terrain detection
   against M_disc) and Fig. 10 (property estimate of unknown terrains).
5. ``report.md`` with the summary tables and figures, plus ``summary.json``.
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

__all__ = ["run_demo", "DEMO_DEFAULTS"]

DEMO_DEFAULTS = {
    "quick": {"train_seconds": 60.0, "test_seconds": 30.0, "course_seconds": 150.0, "trials": 3},
    "full": {"train_seconds": 240.0, "test_seconds": 90.0, "course_seconds": 300.0, "trials": 10},
}

FAULTY = "20% dropout + bumps"  # the faulty condition's name in the report


def _summary_row(trace: Any, known: list[str], settle: float) -> dict[str, Any]:
    from terrainest.evaluation.common import switch_latencies
    from terrainest.evaluation.filter_study import score_trace

    sc = score_trace(trace, known, settle=settle)
    steady_known = sc["steady"] & ~sc["novel"]
    steady_novel = sc["steady"] & sc["novel"]
    lat = np.array(switch_latencies(trace.t, trace.truth, trace.map, known), dtype=float)
    return {
        "accuracy": float(sc["correct"][steady_known].mean()) if steady_known.any() else None,
        "new_terrain_recall": float(sc["called_new"][steady_novel].mean()) if steady_novel.any() else None,
        "false_alarm_rate": float(sc["called_new"][steady_known].mean()) if steady_known.any() else None,
        "median_switch_latency_s": float(np.nanmedian(lat)) if np.isfinite(lat).any() else None,
        "classes_created": [e["name"] for e in trace.events if e.get("kind") == "created"],
    }


def _window_accuracy(trace: Any, sensor: str, known: list[str], settle: float) -> float | None:
    from terrainest.evaluation.filter_study import score_trace

    sc = score_trace(trace, known, settle=settle)
    hyps = list(trace.hypotheses)
    cols = [hyps.index(k) for k in known]
    sp = trace.sensor_probs[sensor][:, cols]
    ok = ~np.isnan(sp).all(axis=1) & sc["steady"] & ~sc["novel"]
    if not ok.any():
        return None
    pred = np.array(known)[np.argmax(sp[ok], axis=1)]
    return float(np.mean(pred == trace.truth[ok]))


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{100 * v:.1f}%" if 0 <= v <= 1 else f"{v:.2f}"
    if isinstance(v, list):
        return ", ".join(v) if v else "-"
    return str(v)


def _markdown_table(rows: list[dict[str, Any]], columns: list[tuple[str, str]]) -> str:
    head = "| " + " | ".join(title for _, title in columns) + " |"
    sep = "| " + " | ".join("---" for _ in columns) + " |"
    body = ["| " + " | ".join(_fmt(r.get(key)) for key, _ in columns) + " |" for r in rows]
    return "\n".join([head, sep, *body])


def _by_terrain(recordings: dict[str, list]) -> dict[str, dict[str, list]]:
    """Per sensor, the recordings keyed by their terrain (one recording each)."""
    return {s: {str(r.labels[0]): [r] for r in recs} for s, recs in recordings.items()}


def _filter_rows(est: Any, clean: dict, faulty: dict, known: list[str],
                 settle: float) -> tuple[list[dict[str, Any]], dict[tuple[str, str], Any]]:
    """The demo's filter table: one row per condition (clean, faulty) and setup (fused, each
    sensor alone), each run on a copy of the fitted estimator; and the traces by (condition,
    setup)."""
    rows, traces = [], {}
    for cond, recs in (("clean", clean), (FAULTY, faulty)):
        for setup in ("fused", "leg", "whisker"):
            sensors = recs if setup == "fused" else {setup: recs[setup]}
            trace = copy.deepcopy(est).run(sensors)
            traces[(cond, setup)] = trace
            row = {"condition": cond, "sensors": "leg + whisker" if setup == "fused" else setup,
                   **_summary_row(trace, known, settle)}
            if setup != "fused":
                row["window_accuracy"] = _window_accuracy(trace, setup, known, settle)
            rows.append(row)
    return rows, traces


def _belief_figures(out: Path, traces: dict, faulty: dict, novel: str) -> Path:
    """The fused belief over the faulty and the clean course; returns the faulty figure's path."""
    from terrainest.plotting import plot_belief

    faults = faulty["leg"].meta.get("faults", []) + faulty["whisker"].meta.get("faults", [])
    tr = traces[(FAULTY, "fused")]
    fig = plot_belief(tr.t, tr.probs, tr.hypotheses, out / "belief_faults.png", truth=tr.truth,
                      faults=faults,
                      title=f"fused belief, 20% dropout + bumps ({novel} never seen; top strip: "
                            "true terrain, hatched: sensor loss, red marks: bumps)")
    tr = traces[("clean", "fused")]
    plot_belief(tr.t, tr.probs, tr.hypotheses, out / "belief_clean.png", truth=tr.truth,
                title="fused belief, clean sensors")
    return fig


def _seed_a_part(out: Path, train: dict, test: dict, seed: int) -> dict[str, Any]:
    """Seed A Table 2 on the leg data (`seed_a.compare`), with a confusion figure per technique."""
    from terrainest.evaluation import seed_a
    from terrainest.physics.terrain import SEED_A_TERRAINS
    from terrainest.plotting import plot_confusion

    sa = seed_a.compare([train["leg"][t][0] for t in SEED_A_TERRAINS],
                        [test["leg"][t][0] for t in SEED_A_TERRAINS], random_state=seed)
    for name in ("reservoir", "sd", "metrology"):
        plot_confusion(sa[name]["confusion_percent"], sa["terrains"], sa["columns"],
                       out / f"seed_a_confusion_{name}.png",
                       title=f"seed A Table 2 layout: {name} (mean accuracy {100 * sa[name]['mean_accuracy']:.0f}%)")
    return sa


def _seed_b_part(out: Path, train: dict, test: dict, trials: int, seed: int) -> tuple[dict, dict, dict]:
    """Seed B Fig. 8, Table I and Fig. 10 on the whisker data, with their figures; returns the
    confusion matrices, detection rates and property estimates."""
    from terrainest.evaluation import seed_b
    from terrainest.physics.terrain import SEED_B_TERRAINS
    from terrainest.plotting import plot_confusion, plot_detection_rates, plot_property_weights

    wtrain = {t: train["whisker"][t] for t in SEED_B_TERRAINS}
    wtest = {t: test["whisker"][t] for t in SEED_B_TERRAINS}
    cm = seed_b.confusion_matrices(wtrain, wtest, unknown="carpet", n_trials=trials,
                                   random_state=seed)
    semi, sup = cm["semi_supervised"], cm["supervised"]
    plot_confusion(100 * np.asarray(semi["matrix"]), semi["rows"], semi["cols"],
                   out / "seed_b_confusion_semi.png",
                   title="seed B Fig. 8a: semi-supervised, carpet unknown")
    plot_confusion(100 * np.asarray(sup["matrix"]), sup["labels"], sup["labels"],
                   out / "seed_b_confusion_supervised.png",
                   title="seed B Fig. 8b: supervised on six terrains")
    det = seed_b.detection_rates(wtrain, wtest, random_state=seed)
    plot_detection_rates(det, out / "seed_b_detection_vs_mdisc.png")
    props = seed_b.property_estimates(wtrain, wtest, random_state=seed)
    plot_property_weights(props, out / "seed_b_property_estimates.png")
    return cm, det, props


def _summary(rows: list, course: list, novel: str, est: Any, sa: dict, cm: dict, det: dict,
             props: dict, created: list, quick: bool, seed: int) -> dict[str, Any]:
    """The JSON summary of the demo (``seconds`` filled in by the caller)."""
    semi, sup = cm["semi_supervised"], cm["supervised"]
    return {
        "conditions": rows,
        "course": [{"terrain": n, "seconds": round(d, 2)} for n, d in course],
        "never_seen": novel,
        "fusion_weights": est.fusion_weights_,
        "seed_a": {k: {"mean_accuracy": sa[k]["mean_accuracy"], "per_terrain": sa[k]["per_terrain_accuracy"],
                       "dropout_cost_points": sa[k]["dropout_cost_points"]}
                   for k in ("reservoir", "reservoir_level", "sd", "metrology")},
        "seed_b": {"supervised_accuracy": sup["accuracy"], "semi_supervised": {
            k: semi[k] for k in ("new_detected", "known_accuracy", "known_flagged_new", "accuracy") if k in semi},
            "detection_vs_m_disc": {"m_disc": det["m_disc"], "mean_new_detected": det["mean_new_detected"]},
            "property_estimates": {h: props[h]["weights"] for h in props}},
        "created_classes": created,
        "seconds": None,
        "quick": quick,
        "seed": seed,
    }


def run_demo(out: "str | Path" = "terrainest-demo", *, quick: bool = False, seed: int = 0,
             novel: str = "carpet", workers: int | None = None,
             say: Callable[[str], None] | None = print, progress: bool = True) -> dict[str, Any]:
    """Run the demo and write the report into folder `out`; returns the summary.

    Parameters
    ----------
    out : path
        Folder for ``report.md``, ``summary.json`` and the figures (made if missing).
    quick : bool
        Smaller datasets, a shorter course and fewer trials (`DEMO_DEFAULTS`): the same steps,
        tables and figures in a fraction of the time.
    seed : int
        Seed of the datasets (training ``seed``, test ``seed + 1``), the estimator and the course.
    novel : str
        The catalogue terrain left out of training (the never-seen terrain on the course).
    workers : int, optional
        Processes that simulate the datasets (default up to 2).
    say : callable or None
        Receives one line per step (default `print`; None for silence).
    progress : bool
        Progress bars while datasets are simulated.

    Returns
    -------
    dict
        The summary written to ``summary.json`` (see `_summary`), with ``seconds`` of wall time.
    """
    import os

    from terrainest.estimator import TerrainEstimator
    from terrainest.evaluation.common import random_course, simulate_course, training_recordings
    from terrainest.physics.sensors import inject_faults
    from terrainest.physics.terrain import TERRAINS

    t_start = time.perf_counter()
    say = say or (lambda m: None)
    cfg = DEMO_DEFAULTS["quick" if quick else "full"]
    if novel not in TERRAINS:
        raise ValueError(f"unknown never-seen terrain {novel!r}; choose one of {sorted(TERRAINS)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    workers = workers or min(2, os.cpu_count() or 1)
    terrains = list(TERRAINS)
    known = [t for t in terrains if t != novel]

    say(f"[1/5] datasets: both rigs x {len(terrains)} terrains ({cfg['train_seconds']:g} s training, "
        f"{cfg['test_seconds']:g} s test per terrain; cached)")
    train = training_recordings(terrains, seconds=cfg["train_seconds"], seeds=(seed,),
                                workers=workers, progress=progress)
    test = training_recordings(terrains, seconds=cfg["test_seconds"], seeds=(seed + 1,),
                               workers=workers, progress=progress)

    say(f"[2/5] training the TerrainEstimator on {len(known)} terrains ({novel} is never seen)")
    est = TerrainEstimator(random_state=seed)
    est.fit({s: [r for r in recs if str(r.labels[0]) in known] for s, recs in train.items()})

    say(f"[3/5] a {cfg['course_seconds']:g} s course with switches, {novel}, dropout and bumps")
    rng = np.random.default_rng(seed + 7)
    course = random_course(known, cfg["course_seconds"], novel=novel,
                           random_state=int(rng.integers(2**31)))
    clean = simulate_course(course, random_state=int(rng.integers(2**31)))
    faulty = {s: inject_faults(r, dropout=0.2, bumps=0.2, random_state=int(rng.integers(2**31)))
              for s, r in clean.items()}
    rows, traces = _filter_rows(est, clean, faulty, known, settle=3.0)
    fig_belief = _belief_figures(out, traces, faulty, novel)

    say("[4/5] seed A Table 2 on the leg data (reservoir network vs SD and metrology)")
    sa = _seed_a_part(out, _by_terrain(train), _by_terrain(test), seed)

    say("[5/5] seed B: confusion matrices, detection rate against M_disc, property estimates")
    cm, det, props = _seed_b_part(out, _by_terrain(train), _by_terrain(test), cfg["trials"], seed)

    summary = _summary(rows, course, novel, est, sa, cm, det, props,
                       traces[(FAULTY, "fused")].events, quick, seed)
    summary["seconds"] = time.perf_counter() - t_start
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    _write_report(out, summary, rows, sa, fig_belief.name)
    return summary


def _write_report(out: Path, summary: dict, rows: list[dict], sa: dict, belief_png: str) -> None:
    columns = [("condition", "condition"), ("sensors", "sensors"), ("accuracy", "filtered accuracy"),
               ("window_accuracy", "single-window accuracy"),
               ("new_terrain_recall", f"{summary['never_seen']} called new"),
               ("false_alarm_rate", "false 'new' on known"),
               ("median_switch_latency_s", "median switch latency [s]"),
               ("classes_created", "classes created")]
    sa_rows = [{"technique": k, **{t: v for t, v in summary["seed_a"][k]["per_terrain"].items()},
                "mean": summary["seed_a"][k]["mean_accuracy"]}
               for k in ("reservoir", "reservoir_level", "sd", "metrology")]
    sa_cols = [("technique", "technique")] + [(t, t) for t in sa["terrains"]] + [("mean", "mean")]
    sb = summary["seed_b"]
    lines = [
        "# terrainest demo",
        "",
        f"Seed {summary['seed']}, {'quick' if summary['quick'] else 'full'} run, "
        f"{summary['seconds']:.0f} s. Never-seen terrain: **{summary['never_seen']}**. "
        f"Fusion weights learned: {summary['fusion_weights']}.",
        "",
        "Course: " + ", ".join(f"{c['terrain']} {c['seconds']:.0f} s" for c in summary["course"]),
        "",
        "## Terrain filter (steady state: 3 s after each switch)",
        "",
        _markdown_table(rows, columns),
        "",
        f"![belief over time]({belief_png})",
        "",
        "![belief over time, clean](belief_clean.png)",
        "",
        "## Seed A: reservoir network against the SD and metrology baselines (leg, foot force)",
        "",
        _markdown_table(sa_rows, sa_cols),
        "",
        "![reservoir](seed_a_confusion_reservoir.png) ![sd](seed_a_confusion_sd.png) "
        "![metrology](seed_a_confusion_metrology.png)",
        "",
        "## Seed B: whisker eigen-features, novelty detection and property estimation",
        "",
        f"Supervised accuracy on six terrains: {_fmt(sb['supervised_accuracy'].get('mean') if isinstance(sb['supervised_accuracy'], dict) else sb['supervised_accuracy'])}.",
        "",
        "![semi-supervised](seed_b_confusion_semi.png) ![supervised](seed_b_confusion_supervised.png)",
        "",
        "![detection rate against M_disc](seed_b_detection_vs_mdisc.png)",
        "",
        "![property estimates](seed_b_property_estimates.png)",
        "",
        "Property estimates (two nearest known terrains): "
        + "; ".join(f"{h} = " + " + ".join(f"{w:.2f} {k}" for k, w in ws.items())
                    for h, ws in sb["property_estimates"].items()),
        "",
    ]
    (out / "report.md").write_text("\n".join(lines))
