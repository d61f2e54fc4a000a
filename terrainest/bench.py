"""`terrainest bench`: every speed claim of the project as a measured, repeatable figure.

Each entry is a median over repeats, measured in this process (one core unless stated):

- ``esn_step_us`` / ``reservoirpy_rls_step_us``: one online step (reservoir update + RLS) of
  `EchoStateClassifier`'s maths against reservoirpy's ``RLS`` on the same sizes, same run;
- ``filter_update_us``: one `TerrainFilter.update` with 12 hypotheses;
- ``eigen_window_us``: eigen-features + logistic readout + novelty decision for one window
  alone (streaming); ``eigen_batch_window_us``: the same per window in batches of 256;
- ``whisker_rtf`` / ``leg_rtf``: simulated seconds per wall-clock second of the two rigs;
- ``dataset_1_worker_rtf`` / ``dataset_2_workers_rtf``: simulated seconds per wall second of
  `terrainest dataset` with one and two worker processes (includes process start-up);
- ``estimator_fit_s`` / ``estimator_fit_no_excise_s``: `TerrainEstimator.fit` on the IMU of 70%
  of the BorealTC runs (the ``borealtc`` protocol's IMU estimator) with and without cutting
  bumps out; ``estimator_run_window_us``: `TerrainEstimator.run` per window on the other runs
  (skipped when the BorealTC recordings are not found).
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from typing import Any, Callable

import numpy as np

__all__ = ["run_benchmarks", "machine", "GOALS", "BENCHMARKS"]

#: The names `run_benchmarks` (``terrainest bench --only``) accepts.
BENCHMARKS = ("esn", "filter", "eigen", "whisker", "leg", "dataset", "estimator")

#: The goals the issues set, as (key, comparison, value) for the report.
GOALS: dict[str, tuple[str, float]] = {
    "filter_update_us": ("<", 20.0),
    "eigen_window_us": ("<", 50.0),
    "eigen_batch_window_us": ("<", 50.0),
    "whisker_rtf": (">", 50.0),
    "leg_rtf": (">", 20.0),
    "esn_speedup_vs_reservoirpy": (">", 3.0),
}


def machine() -> dict[str, Any]:
    """A description of the machine and the libraries the figures were measured with."""
    import scipy
    import sklearn

    info: dict[str, Any] = {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "scikit_learn": sklearn.__version__,
    }
    try:
        import exudyn

        info["exudyn"] = exudyn.__version__
    except ImportError:  # pragma: no cover - exudyn is a dependency
        info["exudyn"] = None
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    info["cpu_model"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return info


def _dataset_rtf(workers: int, seconds: float) -> float:
    """Simulated seconds per wall second of `generate_dataset` (both rigs' terrains, whisker
    and leg jobs alternating); includes starting the worker processes."""
    from terrainest.datasets import DatasetConfig, generate_dataset

    total = 0.0
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for rig, speeds in (("whisker", (0.2,)), ("leg", None)):
            config = DatasetConfig(rig=rig, terrains=("floor", "sand", "grass", "foam_b"),
                                   seconds=seconds, seeds=(0,), speeds=speeds)
            generate_dataset(config, f"{tmp}/{rig}", workers=workers)
            total += 4 * seconds
    return total / (time.perf_counter() - t0)


def _estimator_benchmark(quick: bool) -> dict[str, Any] | None:
    """Fit and run times of the ``borealtc`` protocol's IMU estimator; None without the data."""
    from terrainest.borealtc import load_borealtc
    from terrainest.evaluation.borealtc import make_estimator

    try:
        runs = load_borealtc(None)
    except ValueError:
        return None
    order = np.random.default_rng(0).permutation(len(runs))
    if quick:
        order = order[:20]
    n_train = int(round(0.7 * order.size))
    train = [runs[i].imu for i in order[:n_train]]
    test = [runs[i].imu for i in order[n_train:]]
    out: dict[str, Any] = {"train_runs": len(train), "test_runs": len(test)}
    for excise in (True, False):
        est = make_estimator(("imu",), excise=excise, random_state=0)
        t0 = time.perf_counter()
        est.fit({"imu": train})
        out["fit_s" if excise else "fit_no_excise_s"] = time.perf_counter() - t0
        if excise:
            t0 = time.perf_counter()
            n = sum(est.run({"imu": rec}).t.size for rec in test)
            out["run_window_us"] = 1e6 * (time.perf_counter() - t0) / max(n, 1)
            out["run_windows"] = n
    return out


def run_benchmarks(*, quick: bool = False, only: list[str] | None = None,
                   progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Measure every benchmark; returns ``{"results": {key: value}, "machine": {...}}``."""
    if only is not None:
        unknown = sorted(set(only) - set(BENCHMARKS))
        if unknown or not only:
            raise ValueError(f"unknown benchmarks {unknown}; choose from {', '.join(BENCHMARKS)}")
    results: dict[str, Any] = {}
    details: dict[str, Any] = {}

    def want(name: str) -> bool:
        return only is None or name in only

    def say(msg: str) -> None:
        if progress is not None:
            progress(msg)

    if want("esn"):
        say("ESN step vs reservoirpy RLS")
        from terrainest.models._bench import esn_step_benchmark

        r = esn_step_benchmark(n_steps=1000 if quick else 5000, repeats=3 if quick else 5)
        results["esn_step_us"] = float(r["esn_step_us"])
        results["reservoirpy_rls_step_us"] = float(r["reservoirpy_rls_step_us"])
        results["esn_speedup_vs_reservoirpy"] = results["reservoirpy_rls_step_us"] / results["esn_step_us"]
        details["esn"] = r
    if want("filter"):
        say("filter update")
        from terrainest.filters.terrain_filter import filter_update_benchmark

        r = filter_update_benchmark(n_hypotheses=12, n_updates=5000 if quick else 20000,
                                    repeats=3 if quick else 5)
        results["filter_update_us"] = float(r["filter_update_us"])
        details["filter"] = r
    if want("eigen"):
        say("eigen-features + readout + novelty per window")
        from terrainest.models.eigen import window_pipeline_benchmark

        r = window_pipeline_benchmark(repeats=30 if quick else 200)
        results["eigen_window_us"] = float(r["eigen_window_us"])
        results["eigen_batch_window_us"] = float(r["eigen_batch_window_us"])
        details["eigen"] = r
    if want("whisker"):
        say("whisker real-time factor")
        from terrainest.physics.whisker import whisker_real_time_factor

        reps = [whisker_real_time_factor(seconds=5.0 if quick else 20.0, random_state=k)
                for k in range(1 if quick else 3)]
        results["whisker_rtf"] = float(np.median(reps))
    if want("leg"):
        say("leg real-time factor")
        from terrainest.physics.leg import leg_real_time_factor

        reps = [leg_real_time_factor(seconds=5.0 if quick else 20.0, random_state=k)
                for k in range(1 if quick else 3)]
        results["leg_rtf"] = float(np.median(reps))
    if want("dataset"):
        say("dataset throughput, 1 and 2 workers")
        seconds = 30.0 if quick else 120.0
        results["dataset_1_worker_rtf"] = _dataset_rtf(1, seconds)
        results["dataset_2_workers_rtf"] = _dataset_rtf(2, seconds)
        results["dataset_scaling"] = results["dataset_2_workers_rtf"] / results["dataset_1_worker_rtf"]
    if want("estimator"):
        say("TerrainEstimator fit and run on the BorealTC IMU")
        r = _estimator_benchmark(quick)
        if r is None:
            details["estimator"] = "skipped: BorealTC recordings not found (set $TERRAINEST_BOREALTC)"
        else:
            results["estimator_fit_s"] = float(r["fit_s"])
            results["estimator_fit_no_excise_s"] = float(r["fit_no_excise_s"])
            results["estimator_run_window_us"] = float(r["run_window_us"])
            details["estimator"] = r
    goals = {}
    for key, (op, value) in GOALS.items():
        if key in results:
            ok = results[key] < value if op == "<" else results[key] > value
            goals[key] = {"goal": f"{op} {value:g}", "met": bool(ok)}
    return {"results": results, "goals": goals, "details": details, "machine": machine(),
            "quick": quick}


def format_table(report: dict[str, Any]) -> str:
    """The report as a table for people."""
    units = {"_us": "microseconds", "_rtf": "x real time", "speedup": "x", "scaling": "x",
             "_s": "seconds"}
    lines = [f"{'benchmark':32s} {'value':>12s}  {'unit':14s} goal"]
    for key, value in report["results"].items():
        unit = next((u for suffix, u in units.items() if key.endswith(suffix) or suffix in key), "")
        goal = report["goals"].get(key)
        g = f"{goal['goal']} ({'met' if goal['met'] else 'NOT met'})" if goal else ""
        lines.append(f"{key:32s} {value:12.2f}  {unit:14s} {g}")
    m = report["machine"]
    lines.append("")
    lines.append(f"machine: {m.get('cpu_model', m['processor'])}, {m['cpu_count']} cores, "
                 f"Python {m['python']}, numpy {m['numpy']}, exudyn {m['exudyn']}")
    return "\n".join(lines)
