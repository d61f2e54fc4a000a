"""The ``filter`` protocol's scoring of single-window classifiers and its training setup, and the
training arguments of the simulated protocols and of the command line (the protocol itself is run
by ``terrainest evaluate --protocol filter``; minutes, so not in the tests)."""

import numpy as np
import pytest

from terrainest.evaluation import common
from terrainest.evaluation.filter_study import run, window_hits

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


@pytest.mark.parametrize("module", ["faults", "seed_a"])
def test_the_other_protocols_check_train_seconds_before_simulating(module, monkeypatch):
    import importlib

    def fake(*a, **kw):
        raise AssertionError("simulated before checking its arguments")

    monkeypatch.setattr(common, "training_recordings", fake)
    proto = importlib.import_module(f"terrainest.evaluation.{module}")
    for bad in (0, -5.0, float("nan")):
        with pytest.raises(ValueError, match="train_seconds must be a positive number"):
            proto.run(seed=0, train_seconds=bad)
