"""terrainest.bench: every benchmark in one module; plumbing only (speed is reported, never asserted)."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest import bench

TINY = {"esn_steps": 20, "esn_repeats": 1, "filter_updates": 50, "filter_repeats": 1,
        "eigen_repeats": 2, "rig_seconds": 1.0, "rig_repeats": 1, "dataset_seconds": 1.0,
        "estimator_terrains": ("floor", "sand"), "estimator_train_seconds": 12.0,
        "estimator_course_seconds": 6.0, "borealtc_runs": 4}


@pytest.fixture
def tiny(monkeypatch):
    monkeypatch.setitem(bench.SIZES, "quick", TINY)


def test_filter_benchmark_reports_microseconds():
    out = bench.filter_update_benchmark(n_hypotheses=12, n_updates=200, repeats=2)
    assert set(out) >= {"filter_update_us", "filter_update_us_best", "n_hypotheses"}
    assert 0 < out["filter_update_us_best"] <= out["filter_update_us"]
    with pytest.raises(ValueError, match="n_hypotheses"):
        bench.filter_update_benchmark(n_hypotheses=1)


def test_filter_benchmark_uses_only_the_public_predict_and_update(monkeypatch):
    import terrainest.filters

    calls = {"predict": 0, "update": 0}

    class PublicOnly:  # a filter with nothing but the public stepping methods
        def __init__(self, classes):
            self.hypotheses = (*classes, "new")

        def predict(self):
            calls["predict"] += 1

        def update(self, log_likelihoods):
            assert len(log_likelihoods) == len(self.hypotheses)
            calls["update"] += 1
            return True

    monkeypatch.setattr(terrainest.filters, "TerrainFilter", PublicOnly)
    bench.filter_update_benchmark(n_hypotheses=5, n_updates=400, repeats=2, random_state=1)
    assert calls["predict"] + calls["update"] == 800
    assert 0 < calls["predict"] < 0.15 * 800  # the missing measurements are predict steps


def test_window_pipeline_benchmark_reports_numbers():
    res = bench.window_pipeline_benchmark(repeats=3, batch=32)
    for key in ("eigen_window_us", "eigen_batch_window_us", "features_single_us",
                "features_batch_window_us"):
        assert np.isfinite(res[key]) and res[key] > 0
    assert res["batch"] == 32
    with pytest.raises(ValueError, match="repeats"):
        bench.window_pipeline_benchmark(repeats=0)


def test_esn_step_benchmark_against_reservoirpy_reports_both_timings():
    pytest.importorskip("reservoirpy")
    r = bench.esn_step_benchmark(n_reservoir=20, n_steps=50, repeats=1)
    for key in ("esn_step_us", "reservoirpy_rls_step_us", "reservoirpy_online_step_us"):
        assert r[key] > 0
    assert r["speedup_vs_rls"] == pytest.approx(r["reservoirpy_rls_step_us"] / r["esn_step_us"])
    with pytest.raises(ValueError, match="n_steps"):
        bench.esn_step_benchmark(n_steps=1)


def test_esn_benchmark_without_reservoirpy_reports_ours_only(monkeypatch, tiny):
    import builtins

    real_import = builtins.__import__

    def no_reservoirpy(name, *args, **kwargs):
        if name.startswith("reservoirpy"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_reservoirpy)
    report = bench.run_benchmarks(quick=True, only=["esn"])
    assert report["results"]["esn_step_us"] > 0
    assert "reservoirpy_rls_step_us" not in report["results"]
    assert report["details"]["esn"]["speedup_vs_rls"] is None


def test_run_benchmarks_keys_goals_and_order(tiny):
    messages = []
    report = bench.run_benchmarks(quick=True, only=["eigen", "filter"], progress=messages.append)
    assert list(report["results"]) == ["filter_update_us", "eigen_window_us", "eigen_batch_window_us"]
    assert messages == ["filter update", "eigen-features + readout + novelty per window"]
    assert set(report["goals"]) == set(report["results"])
    assert report["goals"]["filter_update_us"]["goal"] == "< 20"
    assert set(report["details"]) == {"filter", "eigen"} and report["quick"] is True
    assert "blas_threads" in report["machine"]


def test_run_benchmarks_refuses_unknown_and_empty_names():
    with pytest.raises(ValueError, match="warp.*estimator"):
        bench.run_benchmarks(only=["filter", "warp"])
    with pytest.raises(ValueError, match="choose from"):
        bench.run_benchmarks(only=[])


def test_estimator_benchmark_keys_on_simulated_leg_and_whisker(monkeypatch, tiny):
    from threadpoolctl import threadpool_limits

    monkeypatch.setattr(bench, "_borealtc_estimator_benchmark", lambda n_runs: None)
    with threadpool_limits(1):  # tiny linear algebra: BLAS threads only compete on a shared machine
        report = bench.run_benchmarks(quick=True, only=["estimator"])
    r = report["results"]
    assert set(r) == {"estimator_fit_s_per_hour", "estimator_run_us_per_window"}
    sim = report["details"]["estimator_simulated"]
    assert sim["training_hours"] == pytest.approx(2 * 12.0 / 3600)
    assert r["estimator_fit_s_per_hour"] == pytest.approx(sim["fit_s"] / sim["training_hours"])
    assert sim["run_windows"] > 0 and 0 < r["estimator_run_us_per_window"] < 1e8
    assert report["details"]["estimator"].startswith("skipped")
    table = bench.format_table(report)
    assert "s per hour" in table and "microseconds" in table


def test_estimator_benchmark_refuses_bad_arguments():
    with pytest.raises(ValueError, match="terrains"):
        bench.estimator_benchmark(terrains=("floor",))
    with pytest.raises(ValueError, match="train_seconds"):
        bench.estimator_benchmark(train_seconds=0.0)
    with pytest.raises(ValueError, match="course_seconds"):
        bench.estimator_benchmark(course_seconds=float("nan"))
