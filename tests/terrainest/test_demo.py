"""`terrainest demo`'s pieces that run without simulating (the whole demo is `terrainest demo
--quick`, about a minute): argument checks, the report's tables and the filter rows."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from terrainest import demo


def test_an_unknown_never_seen_terrain_is_refused_before_anything_is_made(tmp_path):
    out = tmp_path / "report"
    with pytest.raises(ValueError, match="unknown never-seen terrain 'lava'"):
        demo.run_demo(out, novel="lava", say=None, progress=False)
    assert not out.exists()


def test_markdown_table_formats_shares_numbers_lists_and_gaps():
    rows = [{"a": 0.5, "b": 2.25, "c": ["new_1", "new_2"], "d": None},
            {"a": 1.0, "b": 3, "c": [], "d": "x"}]
    table = demo._markdown_table(rows, [("a", "A"), ("b", "B"), ("c", "C"), ("d", "D")])
    assert table.splitlines() == ["| A | B | C | D |", "| --- | --- | --- | --- |",
                                  "| 50.0% | 2.25 | new_1, new_2 | - |",
                                  "| 100.0% | 3 | - | x |"]


class _Trace(SimpleNamespace):
    def time_since_switch(self):
        return self.t - self.t[0]

    def correct(self, *, known=None):
        return self.map == self.truth


class _Estimator:
    """Runs return a fixed trace; counts how often it was copied and run."""

    def __init__(self, log):
        self.log = log

    def __deepcopy__(self, memo):
        self.log.append("copy")
        return self

    def run(self, sensors):
        self.log.append(tuple(sorted(sensors)))
        n = 8
        t = np.arange(n) * 1.0
        probs = np.tile([0.8, 0.2, 0.0], (n, 1))
        return _Trace(t=t, truth=np.array(["floor"] * n), map=np.array(["floor"] * 6 + ["new"] * 2),
                      hypotheses=("floor", "sand", "new"), probs=probs, events=[],
                      sensor_probs={s: probs for s in sensors})


def test_filter_rows_run_a_copy_of_the_estimator_per_condition_and_setup():
    log = []
    rows, traces = demo._filter_rows(_Estimator(log), {"leg": 1, "whisker": 2},
                                     {"leg": 3, "whisker": 4}, ["floor", "sand"], settle=3.0)
    assert [r["condition"] for r in rows] == ["clean"] * 3 + [demo.FAULTY] * 3
    assert [r["sensors"] for r in rows] == ["leg + whisker", "leg", "whisker"] * 2
    assert log == ["copy", ("leg", "whisker"), "copy", ("leg",), "copy", ("whisker",)] * 2
    assert set(traces) == {(c, s) for c in ("clean", demo.FAULTY) for s in ("fused", "leg", "whisker")}
    # steady windows are t >= 3: five of them, the last two called "new"
    assert rows[0]["accuracy"] == pytest.approx(3 / 5)
    assert rows[0]["false_alarm_rate"] == pytest.approx(2 / 5)
    assert "window_accuracy" not in rows[0] and rows[1]["window_accuracy"] == 1.0


# -- the fitted estimator's cache -------------------------------------------------------------------
def _small_estimator(**changes):
    from terrainest.estimator import TerrainEstimator
    from terrainest.models.spectral import SpectralFeatureClassifier

    params = {"sensors": {"s1": SpectralFeatureClassifier(n_bands=8)}, "window": 1.0,
              "expected_duration": 10.0, "auto_label": False, "random_state": 0, **changes}
    return TerrainEstimator(**params)


@pytest.fixture(scope="module")
def small_data():
    from synthetic import training  # tests/support

    return {"s1": training(seconds=30.0)["s1"]}


def _no_fit(monkeypatch):
    from terrainest.estimator import TerrainEstimator

    def refuse(self, recordings):
        raise AssertionError("fit was called on a cache hit")

    monkeypatch.setattr(TerrainEstimator, "fit", refuse)


@pytest.fixture(scope="module")
def base_fit(tmp_path_factory, small_data):
    """(cache folder, the first `cached_fit` into it)."""
    root = tmp_path_factory.mktemp("cache")
    return root, demo.cached_fit(_small_estimator(), small_data, root=root)


def test_the_fitted_estimator_is_cached_and_loaded_on_the_second_call(base_fit, small_data,
                                                                       monkeypatch):
    from synthetic import course_recordings

    root, first = base_fit
    assert not first.hit and first.path.is_file()
    assert first.path.parent == root / "estimators" and first.path.suffix == ".npz"
    with monkeypatch.context() as m:
        _no_fit(m)
        second = demo.cached_fit(_small_estimator(), small_data, root=root)
    assert second.hit and second.path == first.path
    assert second.estimator is not first.estimator
    course = {"s1": course_recordings([("a", 6.0), ("b", 6.0)], 5)["s1"]}
    np.testing.assert_array_equal(second.estimator.run(course).probs,
                                  first.estimator.run(course).probs)


def test_the_cache_misses_after_a_configuration_or_data_change(base_fit, small_data):
    from terrainest.models.spectral import SpectralFeatureClassifier

    root, base = base_fit
    other_config = demo.cached_fit(_small_estimator(random_state=1), small_data, root=root)
    assert not other_config.hit and other_config.path != base.path
    nested = demo.cached_fit(_small_estimator(sensors={"s1": SpectralFeatureClassifier(n_bands=6)}),
                             small_data, root=root)
    assert not nested.hit and nested.path not in (base.path, other_config.path)
    recs = list(small_data["s1"])
    recs[0] = recs[0].replace(signals=recs[0].signals + 1e-9)  # one sample-level change
    other_data = demo.cached_fit(_small_estimator(), {"s1": recs}, root=root)
    assert not other_data.hit and other_data.path not in (base.path, other_config.path, nested.path)
    assert demo.cached_fit(_small_estimator(), small_data, root=root).hit  # the first stays


def test_the_key_covers_the_library_source_but_not_the_report_code(monkeypatch, small_data):
    est = _small_estimator()
    key = demo.estimator_key(est, small_data)
    assert demo.estimator_key(_small_estimator(), small_data) == key
    monkeypatch.setattr(demo, "library_source_digest", lambda: "another library")
    assert demo.estimator_key(est, small_data) != key
    assert {"demo.py", "plotting.py"} <= demo._NOT_FITTING


def test_an_unreadable_cache_file_is_fitted_again_and_replaced(tmp_path, base_fit, small_data):
    import shutil

    path = tmp_path / "estimators" / base_fit[1].path.name
    path.parent.mkdir()
    shutil.copy(base_fit[1].path, path)
    assert demo.cached_fit(_small_estimator(), small_data, root=tmp_path).hit
    path.write_bytes(b"not a model file")
    again = demo.cached_fit(_small_estimator(), small_data, root=tmp_path)
    assert not again.hit and again.path == path
    assert demo.cached_fit(_small_estimator(), small_data, root=tmp_path).hit
