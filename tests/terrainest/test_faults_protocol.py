"""The fault-degradation protocol (`terrainest.evaluation.faults`) on a tiny configuration."""

from __future__ import annotations

import json

import numpy as np
import pytest

from terrainest.evaluation import faults

KNOWN = ("floor", "foam_a", "cobblestone")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("TERRAINEST_CACHE", str(tmp_path_factory.mktemp("cache")))
    try:
        # 60 s of training per terrain (with 30 s, the whisker alone is below 30% accurate over
        # four such courses: it calls most known windows new) and three courses (one 40 s
        # course scores some 40 windows, so a single segment called new moves the figure by
        # a quarter)
        yield faults.run(seed=0, known=KNOWN, train_seconds=60.0, n_courses=3, course_seconds=40.0,
                         levels={"dropout": (0.5,), "flatline": (0.9,), "drift": (20.0,)},
                         scheduled=("offset", "dropout"))
    finally:
        mp.undo()


# The tests on `tiny` fit an estimator and run it over nine courses per fault level (about a
# minute): slow tests, which `.ci/run` runs too.
@pytest.mark.slow
def test_structure_is_json_ready(tiny):
    assert set(tiny) == {"clean", "curves", "one_sensor", "both_sensors", "no_fault_health_ok",
                         "windows_scored", "setup"}
    assert set(tiny["curves"]) == {"dropout", "flatline", "drift"}
    for kind, curve in tiny["curves"].items():
        assert curve["levels"][0] == 0.0 and curve["levels"] == sorted(curve["levels"])
        assert curve["unit"] == faults.FAULT_UNITS[kind]
        for setup in ("fused", "leg", "whisker"):
            assert len(curve[setup]) == len(curve["levels"])
            assert all(0.0 <= a <= 1.0 for a in curve[setup])
            assert curve[setup][0] == tiny["clean"][setup]  # level 0 is the clean condition
    assert tiny["windows_scored"] >= 15  # 40 s course, 1.5 s windows, minus settling
    assert tiny["setup"]["known"] == list(KNOWN)
    json.loads(json.dumps(tiny))  # plain values only


@pytest.mark.slow
def test_accuracy_degrades_with_fault_level(tiny):
    clean = tiny["clean"]["fused"]
    assert clean >= 0.7  # three well separated terrains, both sensors
    # 50% dropout costs at most a little: the filter carries the belief across gaps
    assert tiny["curves"]["dropout"]["fused"][-1] >= clean - 0.25
    # a channel flat-lined 90% of the time, or a bias drifting by 20 sd per minute, must hurt
    assert tiny["curves"]["flatline"]["fused"][-1] < clean - 0.1
    assert tiny["curves"]["drift"]["fused"][-1] < clean - 0.1


@pytest.mark.slow
def test_one_sensor_lost_loses_its_vote_and_both_lost_are_never_confidently_wrong(tiny):
    """Scheduled faults from a third of each course on: a sensor whose samples are all lost
    leaves the fused belief to the other (the fused figure is the healthy sensor's); with
    both lost nothing is called with confidence; every figure is a share."""
    assert set(tiny["one_sensor"]) == set(tiny["both_sensors"]) == {"offset", "dropout"}
    assert tiny["setup"]["scheduled_sizes"] == {"offset": 1.0, "dropout": None}
    for kind, per in tiny["one_sensor"].items():
        assert set(per) == {"leg", "whisker"}
        for fig in per.values():
            assert set(fig) == {"fused", "healthy_alone", "fused_with_health", "detected_within_10s"}
            assert all(0.0 <= v <= 1.0 for v in fig.values())
    for sensor, fig in tiny["one_sensor"]["dropout"].items():
        assert fig["fused"] >= fig["healthy_alone"] - 0.05, sensor
    assert tiny["both_sensors"]["dropout"]["confident_wrong"] == 0.0
    assert 0.0 <= tiny["both_sensors"]["offset"]["confident_wrong"] <= 1.0
    assert 0.0 <= tiny["no_fault_health_ok"] <= 1.0


def test_arguments_are_checked():
    with pytest.raises(ValueError, match="unknown fault kinds"):
        faults.run(known=KNOWN, levels={"gremlins": (0.1,)})
    with pytest.raises(ValueError, match="at least two terrains"):
        faults.run(known=("floor",))
    from terrainest.evaluation.fault_sweep import sweep

    with pytest.raises(ValueError, match="unknown fault kinds"):
        sweep(None, [], KNOWN, settle=3.0, kinds=("gremlins",))
    assert np.all(np.diff(faults.FAULT_LEVELS["dropout"]) > 0) and faults.FAULT_LEVELS["dropout"][-1] == 0.5
