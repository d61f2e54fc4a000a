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
