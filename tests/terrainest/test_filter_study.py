"""The ``filter`` protocol's scoring of single-window classifiers, its error breakdown and its
training setup, and the training arguments of the simulated protocols and of the command line (the
full protocol is run by ``terrainest evaluate --protocol filter``, minutes; here only a small run
of two terrains, seconds)."""

import numpy as np
import pytest

from terrainest.evaluation import common
from terrainest.belief import BeliefTrace
from terrainest.evaluation.filter_study import run, score_trace, window_hits

KNOWN = ["a", "b"]


def test_a_lost_window_is_an_error_only_over_every_window():
    probs = np.array([[0.9, 0.1], [np.nan, np.nan], [0.2, 0.8], [0.3, 0.7], [0.6, 0.4]])
    truth = np.array(["a", "a", "b", "a", "b"])
    scored = np.array([True, True, True, True, False])  # the last is not scored
    seen, every = window_hits(probs, truth, KNOWN, scored)
    np.testing.assert_array_equal(seen, [True, True, False])  # windows 0, 2, 3
    np.testing.assert_array_equal(every, [True, False, True, False])  # windows 0 to 3
    assert seen.mean() == 2 / 3 and every.mean() == 0.5


def test_a_classifier_that_never_saw_a_window_scores_zero_over_every_window():
    probs = np.full((3, 2), np.nan)
    seen, every = window_hits(probs, np.array(["a", "b", "a"]), KNOWN, np.ones(3, dtype=bool))
    assert seen.size == 0 and every.size == 3 and not every.any()


def test_a_window_without_information_is_neither_a_new_call_nor_a_correct_one():
    t = np.arange(1.0, 5.0)
    probs = np.array([[0.4, 0.3, 0.3], [0.1, 0.1, 0.8], [0.8, 0.1, 0.1], [0.4, 0.3, 0.3]])
    trace = BeliefTrace(t=t, hypotheses=("a", "b", "new"), probs=probs,
                        map=np.array(["", "new", "a", ""]), truth=np.array(["c", "c", "a", "a"]),
                        sensor_probs={}, reliability={}, properties=np.full((4, 3), np.nan),
                        properties_std=np.full((4, 3), np.nan),
                        informed=np.array([False, True, True, False]))
    sc = score_trace(trace, KNOWN, settle=0.0)
    np.testing.assert_array_equal(sc["called_new"], [False, True, False, False])
    np.testing.assert_array_equal(trace.correct(known=KNOWN), [False, True, True, False])


class _Trained(Exception):
    pass


def test_training_time_is_split_over_recordings_with_their_own_seeds(monkeypatch):
    calls = []

    def fake(terrains, *, seconds, seeds, **kw):
        calls.append((tuple(terrains), seconds, seeds))
        raise _Trained

    monkeypatch.setattr(common, "training_recordings", fake)
    with pytest.raises(_Trained):
        run(seed=4, known=("floor", "sand"), novel="carpet")
    with pytest.raises(_Trained):
        run(seed=4, known=("floor", "sand"), novel="carpet", train_seconds=300.0, train_recordings=1)
    # the default: six recordings of 100 s
    assert calls == [(("floor", "sand"), 100.0, (1004, 1104, 1204, 1304, 1404, 1504)),
                     (("floor", "sand"), 300.0, (1004,))]


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "3"])
def test_train_recordings_must_be_a_whole_number_of_at_least_one(bad, monkeypatch):
    from terrainest.evaluation import faults

    def fake(*a, **kw):
        raise AssertionError("simulated before checking its arguments")

    monkeypatch.setattr(common, "training_recordings", fake)
    with pytest.raises(ValueError, match="train_recordings must be a whole number >= 1"):
        run(seed=0, known=("floor", "sand"), novel="carpet", train_recordings=bad)
    with pytest.raises(ValueError, match="train_recordings must be a whole number >= 1"):
        faults.run(seed=0, known=("floor", "sand"), train_recordings=bad)


def test_the_faults_protocol_trains_on_one_recording_unless_told(monkeypatch):
    from terrainest.evaluation import faults

    calls = []

    def fake(terrains, *, seconds, seeds, **kw):
        calls.append((seconds, seeds))
        raise _Trained

    monkeypatch.setattr(common, "training_recordings", fake)
    for options in ({}, {"train_recordings": 4}):
        with pytest.raises(_Trained):
            faults.run(seed=3, known=("floor", "sand"), train_seconds=200.0, **options)
    assert calls == [(200.0, (1003,)), (50.0, (1003, 1103, 1203, 1303))]


@pytest.mark.parametrize("bad", [0, -30.0, float("nan"), float("inf"), True, "300"])
def test_train_seconds_must_be_a_positive_number(bad):
    with pytest.raises(ValueError, match="train_seconds must be a positive number"):
        run(seed=0, known=("floor", "sand"), novel="carpet", train_seconds=bad)


def test_the_command_line_passes_the_training_setup_to_the_protocol(monkeypatch, capsys):
    from terrainest.cli import main

    calls = []

    def fake(terrains, *, seconds, seeds, **kw):
        calls.append((seconds, seeds))
        raise _Trained

    monkeypatch.setattr(common, "training_recordings", fake)
    with pytest.raises(_Trained):
        main(["evaluate", "--protocol", "filter", "--seed", "2", "--train-seconds", "120",
              "--train-recordings", "4"])
    assert calls == [(30.0, (1002, 1102, 1202, 1302))]
    # a protocol without the option says so, naming the option as typed
    assert main(["evaluate", "--protocol", "seed-a", "--train-recordings", "2"]) == 2
    assert "does not take --train-recordings" in capsys.readouterr().err
    calls.clear()
    with pytest.raises(_Trained):
        main(["evaluate", "--protocol", "faults", "--seed", "1", "--train-seconds", "90",
              "--train-recordings", "3"])
    assert calls == [(30.0, (1001, 1101, 1201))]
    assert main(["evaluate", "--protocol", "filter", "--train-recordings", "0"]) == 2
    assert "train_recordings must be a whole number >= 1" in capsys.readouterr().err


@pytest.mark.parametrize("module", ["faults", "seed_a", "seed_b"])
def test_the_other_protocols_check_train_seconds_before_simulating(module, monkeypatch):
    import importlib

    def fake(*a, **kw):
        raise AssertionError("simulated before checking its arguments")

    monkeypatch.setattr(common, "training_recordings", fake)
    proto = importlib.import_module(f"terrainest.evaluation.{module}")
    if hasattr(proto, "_simulate"):  # seed-b simulates the whisker rig itself
        monkeypatch.setattr(proto, "_simulate", fake)
    for bad in (0, -5.0, float("nan")):
        with pytest.raises(ValueError, match="train_seconds must be a positive number"):
            proto.run(seed=0, train_seconds=bad)


def test_confusion_counts_every_pair_and_keeps_every_true_label():
    from terrainest.evaluation.filter_study import confusion

    got = confusion(["a", "a", "a", "b"], ["a", "new", "new", "a"], ["a", "b", "c"])
    assert got == {"a": {"new": 2, "a": 1}, "b": {"a": 1}, "c": {}}
    assert list(got["a"]) == ["new", "a"]  # most called first
    with pytest.raises(ValueError, match="same shape"):
        confusion(["a"], ["a", "b"], ["a"])


def test_errors_by_time_since_switch_bins_from_the_settling_time():
    from terrainest.evaluation.filter_study import errors_by_time_since_switch

    tss = np.array([3.0, 4.4, 4.5, 7.0, 20.0, 100.0])
    correct = np.array([False, True, False, True, False, True])
    new = np.array([True, False, False, False, True, False])
    bins = errors_by_time_since_switch(tss, correct, new, settle=3.0)
    assert [(b["from_s"], b["to_s"]) for b in bins] == [(3.0, 4.5), (4.5, 7.5), (7.5, 15.0), (15.0, None)]
    assert [b["windows"] for b in bins] == [2, 2, 0, 2]
    assert [b["errors"] for b in bins] == [1, 1, 0, 1]
    assert [b["errors_new"] for b in bins] == [1, 0, 0, 1]
    with pytest.raises(ValueError, match="same length"):
        errors_by_time_since_switch(tss, correct[:-1], new, settle=3.0)


def test_the_error_breakdown_adds_up_to_the_reported_accuracies(tmp_path, monkeypatch):
    """A small run of the protocol (two terrains, one short course per condition): the bins
    and the confusion counts hold every scored window, and their diagonals give the reported
    accuracies."""
    monkeypatch.setenv("TERRAINEST_CACHE", str(tmp_path))
    res = run(seed=0, quick=True, known=("floor", "sand"), novel="carpet", train_seconds=30.0,
              train_recordings=1, n_courses=1, course_seconds=30.0)
    for name in ("clean", "both", "novel_faults"):
        r = res[name]
        bins, conf = r["fused_errors_by_time_since_switch"], r["confusion"]
        n = sum(b["windows"] for b in bins)
        assert n == sum(sum(row.values()) for row in conf["fused"].values()) > 0
        right = sum(conf["fused"][k].get(k, 0) for k in conf["fused"])
        assert right / n == pytest.approx(r["fused_filtered_accuracy"])
        assert n - right == sum(b["errors"] for b in bins)
        assert sum(b["errors_new"] for b in bins) == sum(conf["fused"][k].get("new", 0) for k in conf["fused"])
        for s in ("leg", "whisker"):
            rows = conf[f"{s}_window"]
            seen = sum(sum(row.values()) for row in rows.values())
            assert seen == pytest.approx(r[f"{s}_window_coverage"] * n)
            assert sum(rows[k].get(k, 0) for k in rows) / seen == pytest.approx(r[f"{s}_window_accuracy"])
