"""The estimator core's contract: run is the batch form of step, run never changes the fitted
estimator, scikit-learn conventions, model files."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone

from terrainest import load_model, save_model
from terrainest.estimator import TerrainEstimator
from terrainest.models.spectral import SpectralFeatureClassifier
from terrainest.physics import inject_faults

from synthetic import course_recordings, training  # tests/support


@pytest.fixture(scope="module")
def fitted():
    est = TerrainEstimator(sensors={"s1": SpectralFeatureClassifier(n_bands=8),
                                    "s2": SpectralFeatureClassifier(n_bands=8)},
                           window=1.0, expected_duration=10.0, min_new_windows=8,
                           retrain_every=4, random_state=0)
    return est.fit(training(seconds=40.0))


def _faulty_course(seed):
    return {s: inject_faults(r, dropout=0.2, bumps=0.3, random_state=seed + k) for k, (s, r) in
            enumerate(course_recordings([("a", 6.0), ("d", 20.0), ("b", 6.0)], seed).items())}


def test_run_leaves_the_fitted_estimator_unchanged_and_depends_only_on_its_input(fitted, tmp_path):
    before = save_model(fitted, tmp_path / "before.npz").read_bytes()
    recs = _faulty_course(900)
    first = fitted.run(recs)
    assert first.created, "the never-seen terrain d should create a class on this course"
    fitted.run(_faulty_course(901))  # another course in between
    second = fitted.run(recs)
    np.testing.assert_array_equal(first.probs, second.probs)
    assert first.hypotheses == second.hypotheses
    assert save_model(fitted, tmp_path / "after.npz").read_bytes() == before
    assert fitted.classes_ == ("a", "b", "c")


def test_step_equals_run_when_classes_are_created(fitted):
    recs = _faulty_course(902)
    trace = fitted.run(recs)
    assert trace.created
    est = fitted.reset()
    rows = []
    n = next(iter(recs.values())).n_samples
    for k in range(0, n, 29):
        rows += est.step({s: r.signals[k:k + 29] for s, r in recs.items()})
    # the last windows wait for the samples after them (the exciser's look-ahead)
    fe = fitted.front_ends_["s1"]
    waiting = trace.probs.shape[0] - len(rows)
    assert waiting == int(fe.ahead / fe.sample_rate / fitted.hop_seconds - 1e-9) + 1
    rows += est.finish()
    assert est.finish() == []  # the stream has ended
    assert len(rows) == trace.probs.shape[0]
    H = trace.probs.shape[1]
    for k, row in enumerate(rows):  # rows before a class was created have fewer hypotheses
        p = row["posterior"]
        np.testing.assert_allclose(p[:-1], trace.probs[k, : p.size - 1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(p[-1], trace.probs[k, H - 1], rtol=0, atol=1e-12)
    assert ([r["event"]["name"] for r in rows if r["event"]]
            == [e["name"] for e in trace.events if e["kind"] in ("created", "retrained")])


def test_run_subsets_equals_a_run_per_subset_measuring_each_window_once(fitted, monkeypatch):
    """Each subset's trace equals `run` on those sensors alone (classes created included), and
    each sensor's windows are measured once for all the subsets without an event."""
    from terrainest.frontend import SensorFrontEnd

    recs = _faulty_course(903)
    subsets = [("s1",), ("s2",), ("s1", "s2")]
    want = {sub: fitted.run({s: recs[s] for s in sub}) for sub in subsets}
    calls = []
    measure = SensorFrontEnd.measure
    monkeypatch.setattr(SensorFrontEnd, "measure",
                        lambda fe, windows, t, flags=None, excised=None:
                        calls.append(windows.shape[0]) or measure(fe, windows, t, flags, excised))
    got = fitted.run_subsets(recs, subsets + [["s1", "s2"]])
    assert list(got) == subsets
    for sub in subsets:
        np.testing.assert_array_equal(got[sub].probs, want[sub].probs)
        assert got[sub].hypotheses == want[sub].hypotheses
        assert [c["name"] for c in got[sub].created] == [c["name"] for c in want[sub].created]
    n = want[("s1", "s2")].probs.shape[0]
    assert calls[:2] == [n, n]  # the first measurements of s1 and s2 serve every subset
    assert all(c < n for c in calls[2:])  # later ones: the rest of a course after an event
    for bad in ("s1", [()], [("s1", "s3")], [], [("s1", "s1")]):
        with pytest.raises(ValueError, match="subset"):
            fitted.run_subsets(recs, bad)


def test_clone_and_params_follow_scikit_learn(fitted):
    copy = clone(fitted)
    assert not hasattr(copy, "front_ends_")
    assert copy.get_params()["window"] == 1.0
    assert copy.set_params(window=2.0).window == 2.0
    assert "sensors" in TerrainEstimator().get_params()


def test_a_model_file_round_trips_and_runs_identically(fitted, tmp_path):
    path = save_model(fitted, tmp_path / "est.npz")
    loaded = load_model(path)
    recs = _faulty_course(903)
    np.testing.assert_array_equal(loaded.run(recs).probs, fitted.run(recs).probs)


def test_a_completely_lost_course_is_not_informed_and_raises_a_loss_event(fitted):
    recs = {s: r.replace(signals=np.full_like(r.signals, np.nan))
            for s, r in course_recordings([("a", 8.0)], 904).items()}
    trace = fitted.run(recs)
    assert not trace.informed.any()
    assert set(trace.map.tolist()) == {""}
    assert trace.coverage() == 0.0 and np.isnan(trace.accuracy())
    lost = [e for e in trace.events if e["kind"] == "sensor_lost"]
    assert sorted(e["sensor"] for e in lost) == ["s1", "s2"]
    rows = fitted.reset().step({s: r.signals for s, r in recs.items()}) + fitted.finish()
    fitted.reset()
    assert [r["map"] for r in rows] == [""] * len(rows)
    assert not any(r["informed"] for r in rows)


def test_windows_after_evidence_are_informed_and_scored(fitted):
    recs = course_recordings([("a", 8.0)], 905)
    lossy = {"s1": recs["s1"], "s2": recs["s2"].replace(signals=np.full_like(recs["s2"].signals, np.nan))}
    trace = fitted.run(lossy)
    assert trace.informed.all() and trace.coverage() == 1.0
    assert [e["sensor"] for e in trace.events if e["kind"] == "sensor_lost"] == ["s2"]
    assert trace.accuracy(settle=3.0) >= 0.9


def test_a_sensor_of_any_name_gets_the_default_measurement_model():
    from terrainest.estimator import default_sensor_model

    train = {"imu": training(seconds=30.0)["s1"]}
    est = TerrainEstimator(window=1.0, new_terrain=False, auto_label=False, random_state=0).fit(train)
    assert est.sensor_names_ == ("imu",)
    assert type(est.models_["imu"].classifier_) is type(default_sensor_model())
    trace = est.run({"imu": course_recordings([("a", 8.0), ("c", 8.0)], 5)["s1"]})
    assert trace.accuracy() > 0.7
    assert est.get_params()["sensors"] is None  # the default is chosen in fit, not stored


def test_a_window_is_cut_as_a_pass_over_the_whole_recording_cuts_it(fitted):
    """The exciser and the observers pass over the whole recording once: every window's cut,
    the recording's first and last windows included, is the cut of one pass over the recording
    (how the training recordings were cut)."""
    from terrainest.frontend import recording_windows, window_flags, window_rows, window_starts

    fe = fitted.front_ends_["s1"]
    assert fe.exciser is not None
    assert fe.lead >= fe.exciser.baseline_length and fe.ahead > fe.exciser.baseline_length // 2
    rec = _faulty_course(903)["s1"]
    whole = fe.cut_mask(rec.signals)
    starts = rec.t[0] + np.arange(0.0, rec.t[-1] - rec.t[0] - fitted.window, 0.5)
    first = window_starts(rec, starts)
    windows = recording_windows(rec, starts, fe.length)
    flags = window_flags(fe.recording_flags(rec), first, fe.length)
    excised = window_rows(fe.recording_excised(rec.signals), first, fe.length, False)
    _, panels = fe.measure(windows, starts + fitted.window, flags, excised)
    assert whole.any()
    for i, a in enumerate(first):
        expected = np.where(whole[a:a + fe.length, None], np.nan, rec.signals[a:a + fe.length]).T
        np.testing.assert_array_equal(np.isnan(panels[i]), np.isnan(expected))
    with pytest.raises(ValueError, match="exciser's flags"):
        fe.measure(windows, starts + fitted.window, flags)


def test_window_flags_take_each_window_of_the_stream_and_lose_what_lies_outside():
    from terrainest.filters.disturbance import DisturbanceFlags
    from terrainest.frontend import window_flags

    rng = np.random.default_rng(0)
    N, c, length = 500, 3, 150
    fl = DisturbanceFlags(*(rng.random((N, c)) < 0.1 for _ in range(3)), rng.random((N, c)),
                          rng.random((N, c)))
    first = np.array([-200, -5, 0, 37, 350, 499, 600])
    idx = first[:, None] + np.arange(length)
    outside = ((idx < 0) | (idx >= N))[:, :, None]
    got = window_flags({"a": fl}, first, length, light=False)["a"]
    for field, want, fill in zip(got, fl, (False, True, False, np.nan, np.nan)):
        np.testing.assert_array_equal(field, np.where(outside, fill, want[np.clip(idx, 0, N - 1)]))
    light = window_flags({"a": fl}, first, length)["a"]
    assert light.nis is None and light.disturbance is None
    np.testing.assert_array_equal(light.bump, got.bump)
