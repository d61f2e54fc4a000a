"""TerrainEstimator on synthetic sensors: fusion, missing data, novelty, streaming, auto-labelling."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from terrainest.estimator import BeliefTrace, TerrainEstimator, default_sensors
from terrainest.models.eigen import EigenFeatureClassifier
from terrainest.models.spectral import SpectralFeatureClassifier
from terrainest.physics import inject_faults

from synthetic import course_recordings, synth, training  # tests/support

@pytest.fixture(scope="module")
def fitted():
    est = TerrainEstimator(sensors={"s1": SpectralFeatureClassifier(n_bands=8),
                                    "s2": SpectralFeatureClassifier(n_bands=8)},
                           window=1.0, expected_duration=10.0, auto_label=False, random_state=0)
    return est.fit(training())


def test_fit_attributes(fitted):
    assert fitted.classes_ == ("a", "b", "c")
    assert fitted.hypotheses == ("a", "b", "c", "new")
    assert set(fitted.fusion_weights_) == {"s1", "s2"}
    assert all(0 <= w <= 1 for w in fitted.fusion_weights_.values())
    assert fitted.models_["s1"].novelty_ is not None
    check = fitted.fusion_check_  # two equally good sensors: the fusion is kept
    assert check["chosen"] == "fused" and check["folds"] == "time blocks"
    assert set(check["filtered_accuracy"]) == {"fused", "s1", "s2"}
    assert all(0 <= a <= 1 for a in check["filtered_accuracy"].values())


def test_run_tracks_switches_and_is_a_distribution(fitted):
    course = [("a", 12.0), ("b", 12.0), ("c", 12.0)]
    trace = fitted.run(course_recordings(course, 100))
    assert isinstance(trace, BeliefTrace)
    assert trace.probs.shape == (71, 4)  # 1 s windows, default hop 0.5 s
    np.testing.assert_allclose(trace.probs.sum(axis=1), 1.0, atol=1e-9)
    assert np.all(np.isfinite(trace.probs)) and np.all(trace.probs >= 0)
    assert trace.accuracy(settle=3.0) >= 0.95
    assert trace.t[0] == pytest.approx(1.0) and np.all(np.diff(trace.t) == pytest.approx(0.5))
    assert set(trace.sensor_probs) == {"s1", "s2"}


def test_a_course_too_short_for_one_window_is_refused(fitted):
    short = {s: r.between(0.0, 0.5) for s, r in course_recordings([("b", 6.0)], 151).items()}
    with pytest.raises(ValueError, match="less than one window"):
        fitted.run(short)


def test_never_seen_terrain_is_called_new(fitted):
    course = [("a", 10.0), ("d", 20.0)]
    trace = fitted.run(course_recordings(course, 200))
    late = trace.time_since_switch() >= 3.0
    novel = (trace.truth == "d") & late
    assert np.mean(trace.map[novel] == "new") >= 0.9
    assert np.mean(trace.map[(trace.truth == "a") & late] == "new") <= 0.1


def test_dropout_windows_are_predict_only_and_belief_survives(fitted):
    course = [("b", 30.0)]
    recs = course_recordings(course, 300)
    lossy = {s: inject_faults(r, dropout=0.4, random_state=k) for k, (s, r) in enumerate(recs.items())}
    trace = fitted.run(lossy)
    assert np.all(np.isfinite(trace.probs))
    assert trace.accuracy(settle=3.0) >= 0.9
    # a window with no valid sample of any sensor gives weight 0 to both sensors
    lost = np.isnan(lossy["s1"].signals).any(axis=1) & np.isnan(lossy["s2"].signals).any(axis=1)
    assert lost.any()
    assert min(trace.reliability["s1"].min(), trace.reliability["s2"].min()) < 1.0


def test_subset_of_sensors(fitted):
    recs = course_recordings([("c", 10.0)], 400)
    trace = fitted.run({"s2": recs["s2"]})
    assert set(trace.sensor_probs) == {"s2"}
    assert trace.accuracy(settle=3.0) >= 0.9


def _stream(est, recs, chunk=37):
    est.reset()
    posts = []
    n = next(iter(recs.values())).n_samples
    for k in range(0, n, chunk):  # uneven chunks of 0.37 s
        posts += [out["posterior"] for out in est.step({s: r.signals[k:k + chunk] for s, r in recs.items()})]
    posts += [out["posterior"] for out in est.finish()]  # the windows waiting for later samples
    return np.array(posts)


def test_step_streaming_equals_run_with_dropout_bumps_and_a_new_terrain(fitted):
    recs = {s: inject_faults(r, dropout=0.2, bumps=0.3, random_state=k) for k, (s, r) in
            enumerate(course_recordings([("a", 8.0), ("d", 8.0), ("c", 8.0)], 501).items())}
    trace = fitted.run(recs)
    posts = _stream(fitted, recs)
    assert posts.shape == trace.probs.shape
    np.testing.assert_allclose(posts, trace.probs, rtol=0, atol=1e-12)


def test_step_streaming_equals_run_when_a_sensor_starts_late_and_sticks(fitted):
    """The observers follow each stream from its first recorded sample, and a run of equal
    samples is stuck from its stuck_length-th sample on, in `run` and `step` alike."""
    from terrainest.recording import Recording

    recs = course_recordings([("a", 8.0), ("c", 8.0)], 502)
    late = recs["s1"].signals.copy()
    late[:70] = np.nan                     # s1 records from 0.7 s on
    late[900:1100, 0] = late[900, 0]       # and one of its channels sticks for 2 s
    recs["s1"] = Recording(recs["s1"].t, late, recs["s1"].channels, recs["s1"].labels,
                           sample_rate=recs["s1"].sample_rate)
    trace = fitted.run(recs)
    posts = _stream(fitted, recs)
    assert posts.shape == trace.probs.shape
    np.testing.assert_allclose(posts, trace.probs, rtol=0, atol=1e-12)
    assert trace.reliability["s1"].min() < 1.0


def test_an_estimator_without_disturbance_observers_runs_and_streams_alike():
    est = TerrainEstimator(sensors={"s1": SpectralFeatureClassifier(n_bands=8),
                                    "s2": SpectralFeatureClassifier(n_bands=8)},
                           window=1.0, disturbance=False, random_state=0).fit(training(seconds=20.0))
    assert all(not fe.observers for fe in est.front_ends_.values())
    recs = course_recordings([("a", 6.0), ("b", 6.0)], 1)
    trace = est.run(recs)
    np.testing.assert_allclose(_stream(est, recs), trace.probs, rtol=0, atol=1e-12)


@pytest.mark.parametrize("look_memory, look_mix", [(0.0, None), (1.0, None)])
def test_step_streaming_equals_run_with_other_look_models(fitted, look_memory, look_mix):
    est = copy.deepcopy(fitted).set_params(look_memory=look_memory, look_mix=look_mix)
    for fe in est.front_ends_.values():
        fe.looks = look_memory > 0
    recs = course_recordings([("a", 6.0), ("d", 6.0), ("c", 6.0)], 500)
    trace = est.run(recs)
    posts = _stream(est, recs)
    np.testing.assert_allclose(posts, trace.probs, rtol=0, atol=1e-12)


def test_deterministic():
    tr = training(seed=7, seconds=20.0)
    kw = dict(sensors={"s1": SpectralFeatureClassifier(n_bands=6)}, window=1.0, auto_label=False)
    a = TerrainEstimator(random_state=3, **kw).fit({"s1": tr["s1"]})
    b = TerrainEstimator(random_state=3, **kw).fit({"s1": tr["s1"]})
    rec = {"s1": synth([("a", 5.0), ("b", 5.0)], 9)}
    np.testing.assert_array_equal(a.run(rec).probs, b.run(rec).probs)


@pytest.mark.slow  # 23 s: in .ci/run's slow tests
def test_auto_label_creates_a_class_from_a_new_terrain():
    est = TerrainEstimator(sensors={"s1": SpectralFeatureClassifier(n_bands=8)}, window=1.0,
                           expected_duration=10.0, min_new_windows=10, retrain_every=5,
                           random_state=0)
    est.fit({"s1": training()["s1"]})
    course = {"s1": synth([("a", 5.0), ("d", 40.0)], 600)}
    trace = est.run(course)
    created = [e for e in trace.events if e["kind"] == "created"]
    assert len(created) == 1 and created[0]["name"] == "new_1"
    assert est.classes_ == ("a", "b", "c")  # run proposes; the estimator is unchanged
    assert trace.hypotheses == ("a", "b", "c", "new_1", "new")
    assert [c["name"] for c in trace.created] == ["new_1"]
    assert trace.created[0]["windows"]["s1"].shape[1:] == (2, 100)
    late = trace.t > created[0]["t"] + 5
    assert np.mean(trace.map[late] == "new_1") >= 0.8
    np.testing.assert_allclose(trace.probs.sum(axis=1), 1.0, atol=1e-9)
    np.testing.assert_array_equal(est.run(course).probs, trace.probs)  # no call history
    est.adopt(trace)
    assert est.classes_ == ("a", "b", "c", "new_1")
    after = est.run({"s1": synth([("d", 20.0)], 601)})
    assert np.mean(after.map[after.time_since_switch() >= 3.0] == "new_1") >= 0.8
    with pytest.raises(ValueError, match="known already"):
        est.adopt(trace)


def test_bad_input(fitted):
    with pytest.raises(ValueError, match="unknown sensors"):
        TerrainEstimator(sensors={"s1": SpectralFeatureClassifier()}).fit({"zz": training()["s1"]})
    with pytest.raises(ValueError, match="not fitted"):
        TerrainEstimator(sensors={"s1": SpectralFeatureClassifier()}).run({"s1": synth([("a", 3)], 0)})
    with pytest.raises(ValueError, match="window"):
        TerrainEstimator(sensors={"s1": SpectralFeatureClassifier()}, window=-1).fit({"s1": training()["s1"]})
    with pytest.raises(ValueError, match="no measurement model"):
        fitted.run({"other": synth([("a", 3)], 0)})
    with pytest.raises(ValueError, match="channels"):
        fitted.run({"s1": synth([("a", 3)], 0, channels=3)})
    with pytest.raises(ValueError, match="less than one window"):
        short = synth([("a", 0.5)], 0)
        fitted.run({"s1": short, "s2": short})
    with pytest.raises(ValueError, match="every fitted sensor"):
        fitted.step({"s1": np.zeros((10, 2))})
    with pytest.raises(ValueError, match="shape"):
        fitted.step({"s1": np.zeros((10, 3)), "s2": np.zeros((10, 2))})
    with pytest.raises(ValueError, match="two terrains"):
        one = {"s1": [synth([("a", 10.0)], 0)]}
        TerrainEstimator(sensors={"s1": SpectralFeatureClassifier()}).fit(one)
    with pytest.raises(ValueError, match="look_alike names unknown sensors"):
        TerrainEstimator(sensors={"s1": SpectralFeatureClassifier()},
                         look_alike={"zz": 0.3}).fit({"s1": training()["s1"]})
    with pytest.raises(ValueError, match=r"look_alike\['s1'\]"):
        TerrainEstimator(sensors={"s1": SpectralFeatureClassifier()},
                         look_alike={"s1": 1.5}).fit({"s1": training()["s1"]})


def test_bumps_are_cut_out_before_measuring(fitted):
    """Injected bumps are cut (marked lost) in what the models see, and the belief with cutting
    beats the one without."""
    course = [("a", 15.0), ("b", 15.0), ("c", 15.0)]
    clean = course_recordings(course, 700)
    bumped = {s: inject_faults(r, bumps=1.0, bump_amplitude=10.0, random_state=i)
              for i, (s, r) in enumerate(clean.items())}
    for s, rec in bumped.items():
        cut = fitted.front_ends_[s].cut_mask(rec.signals)
        onsets = [np.searchsorted(rec.t, f["start"]) for f in rec.meta["faults"] if f["kind"] == "bump"]
        assert np.mean([cut[a:a + 10].any() for a in onsets]) >= 0.8
        assert cut.mean() < 0.5  # the rest of the signal is kept
    uncut = copy.deepcopy(fitted)
    for fe in uncut.front_ends_.values():
        fe.exciser = None
    with_cut, without = fitted.run(bumped).accuracy(settle=3.0), uncut.run(bumped).accuracy(settle=3.0)
    assert with_cut >= 0.95 and with_cut > without  # here 1.0 vs 0.84
    assert fitted.models_["s1"].novelty_.levels_[0] < 0.95  # cut windows have a novelty law


def test_look_alike_reaches_the_named_sensor_only():
    est = TerrainEstimator(sensors={"s1": SpectralFeatureClassifier(n_bands=8),
                                    "s2": SpectralFeatureClassifier(n_bands=8)},
                           window=1.0, auto_label=False, look_alike={"s1": 0.2}, random_state=0)
    est.fit(training(seconds=30.0))
    assert est.models_["s1"].novelty_.look_alike == 0.2
    assert est.models_["s2"].novelty_.look_alike == 0.5


def test_the_default_leg_sensor_looks_alike_unless_named():
    """The default sensors: the leg's look-alike probability is `DEFAULT_LOOK_ALIKE`'s unless
    `look_alike` names it; a user's own sensor called "leg" gets the novelty model's 0.5."""
    from terrainest.estimator import DEFAULT_LOOK_ALIKE

    est = TerrainEstimator(auto_label=False)
    assert est.look_alike_of("leg") == DEFAULT_LOOK_ALIKE["leg"] == 0.9
    assert est.look_alike_of("whisker") is None
    est = TerrainEstimator(auto_label=False, look_alike={"leg": 0.4})
    assert est.look_alike_of("leg") == 0.4
    est = TerrainEstimator(sensors={"leg": SpectralFeatureClassifier(n_bands=8),
                                    "s2": SpectralFeatureClassifier(n_bands=8)},
                           window=1.0, auto_label=False, random_state=0)
    assert est.look_alike_of("leg") is None
    est.fit({"leg": training(seconds=30.0)["s1"], "s2": training(seconds=30.0)["s2"]})
    assert est.models_["leg"].novelty_.look_alike == 0.5


def test_fitting_the_default_sensors_gives_the_leg_its_look_alike(monkeypatch):
    """Through `fit`: with the default sensors (cheap stand-ins here) the leg's novelty model
    gets `DEFAULT_LOOK_ALIKE`'s 0.9 and the whisker 0.5; `look_alike` still overrides it."""
    import terrainest.estimator as estimator_module

    monkeypatch.setattr(estimator_module, "default_sensors",
                        lambda: {"leg": SpectralFeatureClassifier(n_bands=8),
                                 "whisker": SpectralFeatureClassifier(n_bands=8)})
    data = training(seconds=30.0)
    recs = {"leg": data["s1"], "whisker": data["s2"]}
    est = TerrainEstimator(window=1.0, auto_label=False, random_state=0).fit(recs)
    assert est.models_["leg"].novelty_.look_alike == 0.9
    assert est.models_["whisker"].novelty_.look_alike == 0.5
    est = TerrainEstimator(window=1.0, auto_label=False, look_alike={"leg": 0.3},
                           random_state=0).fit(recs)
    assert est.models_["leg"].novelty_.look_alike == 0.3


def _new_recall(recs, **options):
    """Share of the never-seen terrain e's windows (3 s after it begins) called "new" by a
    two-sensor estimator with `options`, and the trace."""
    est = TerrainEstimator(sensors={"s1": SpectralFeatureClassifier(n_bands=8),
                                    "s2": SpectralFeatureClassifier(n_bands=8)},
                           window=1.0, expected_duration=10.0, auto_label=False,
                           random_state=0, **options).fit(training())
    trace = est.run(recs)
    late = (trace.truth == "e") & (trace.time_since_switch() >= 3.0)
    return np.mean(trace.map[late] == "new"), trace


def test_look_memory_lets_the_sensor_that_sees_novelty_decide():
    """A never-seen terrain that looks like a known one to one sensor: held per visit, that
    sensor's look is learnt and stops voting against "new"; drawn afresh every window, it
    keeps voting."""
    course_s1, course_s2 = [("b", 10.0), ("a", 30.0)], [("b", 10.0), ("e", 30.0)]
    s1 = synth(course_s1, 300)  # to s1 the new terrain e is a
    recs = {"s1": s1.replace(labels=np.where(s1.labels == "a", "e", s1.labels)),
            "s2": synth(course_s2, 301)}  # to s2 it is new, but close to b
    recall = {memory: _new_recall(recs, look_memory=memory, look_mix=None)[0]
              for memory in (0.0, 1.0)}
    assert recall[1.0] >= 0.95 and recall[1.0] > recall[0.0]


@pytest.mark.parametrize("memory", [-0.1, 1.5, True, "yes", float("nan")])
def test_bad_look_memory_is_refused(memory):
    est = TerrainEstimator(sensors={"s1": SpectralFeatureClassifier(n_bands=8),
                                    "s2": SpectralFeatureClassifier(n_bands=8)},
                           window=1.0, look_memory=memory)
    with pytest.raises(ValueError, match="look_memory"):
        est.fit(training(seconds=20.0))


@pytest.mark.parametrize("weight", [0.0, -1.0, float("nan"), float("inf"), True, "rare"])
def test_bad_new_entry_weight_is_refused(weight):
    est = TerrainEstimator(sensors={"s1": SpectralFeatureClassifier(n_bands=8)}, window=1.0,
                           new_entry_weight=weight)
    with pytest.raises(ValueError, match="new_entry_weight"):
        est.fit({"s1": training(seconds=20.0)["s1"]})


def test_new_entry_weight_reaches_the_filter():
    est = TerrainEstimator(sensors={"s1": SpectralFeatureClassifier(n_bands=8)}, window=1.0,
                           new_entry_weight=0.01, random_state=0)
    est.fit({"s1": training(seconds=20.0)["s1"]})
    from terrainest.session import Session

    A = Session(est).filter.params.transition
    H = A.shape[0]
    # a switch from a known class goes to "new" 0.01 times as often as to one other known class
    assert A[0, H - 1] == pytest.approx(0.01 * A[0, 1])


def test_novelty_is_withheld_only_when_the_pooled_observer_finds_a_disturbance(fitted):
    """A window the current terrain's observers call disturbed may be a new terrain's texture:
    its novelty evidence counts unless the pooled observer (the one of "new") flags it too."""
    from terrainest.filters.fuse import WindowMeasurement, fuse_step
    from terrainest.session import Session

    session = Session(fitted)
    row = np.array([0.0, -1.0, -2.0, 2.5])  # classes a, b, c, then "new"

    def new_entry(observed):
        meas = {"s1": WindowMeasurement(1.0, row, 1.0, np.array(observed), 2.5)}
        params = session.filter.params._replace(look_priors={})
        return fuse_step(session.filter.state, meas, params)[0].terms.rows["s1"][-1]

    kept = new_entry([0.5, 0.5, 0.5, 1.0])  # only the known terrains' observers flag it
    withheld = new_entry([1.0, 1.0, 1.0, 0.5])  # the pooled observer flags it
    assert kept == pytest.approx(2.5)
    assert withheld < 0.5  # the "new" evidence was set to 0 before flooring


def test_fusion_weights_discount_a_sensor_that_is_wrong_about_whole_runs():
    """s2 is sharp per window but shows another terrain for a whole run in a quarter of its
    recordings; s1 is noisy but right. Held out by whole recordings, s2's errors persist along
    runs, where the filter cannot average them away: the weights, learnt on the filter's
    posterior over courses of held-out stretches, count s2 for little, and the check finds the
    fusion at least as accurate there as s1 alone."""
    wrong = {"a": "b", "b": "c", "c": "a"}
    recs = {"s1": [], "s2": []}
    for run in range(4):
        for j, k in enumerate("abc"):
            good = synth([(k, 40.0)], 100 * run + j, noise=2.0)
            shown = synth([(wrong[k] if run == 0 else k, 40.0)], 1000 + 100 * run + j)
            recs["s1"].append(good)
            recs["s2"].append(shown.replace(labels=good.labels))
    est = TerrainEstimator(sensors={"s1": SpectralFeatureClassifier(n_bands=8),
                                    "s2": SpectralFeatureClassifier(n_bands=8)},
                           window=1.0, expected_duration=10.0, new_terrain=False,
                           auto_label=False, random_state=0).fit(recs)
    check = est.fusion_check_
    assert check["folds"] == "recordings"
    acc = check["filtered_accuracy"]
    assert acc["fused"] >= acc["s1"] > acc["s2"] and check["chosen"] == "fused"
    assert est.fusion_weights_["s1"] == 1.0 and est.fusion_weights_["s2"] <= 0.35  # here 0.2
    # alone, each sensor keeps the weight learnt for it alone (a run without s1 still uses s2)
    assert 0.0 < est.solo_weights_["s2"]
    only_s2 = est.run({"s2": synth([("a", 15.0)], 9)})
    assert only_s2.reliability["s2"].max() == est.solo_weights_["s2"]
    # a course on which s2 shows the wrong terrain throughout: s1 carries the belief
    course = [("a", 15.0), ("b", 15.0)]
    shown = synth([(wrong[k], d) for k, d in course], 7)
    trace = est.run({"s1": synth(course, 8, noise=2.0), "s2": shown})
    lab = trace.truth != ""
    assert np.mean(trace.map[lab] == trace.truth[lab]) >= 0.9  # here 0.97 (s1 alone: 1.0)


@pytest.mark.slow  # 21 s: in .ci/run's slow tests
def test_look_mix_learns_a_new_terrain_that_looks_like_two_known_ones():
    """To s1 the never-seen terrain e looks like a and c in turn (2 s each); to s2 it is new.
    Drawn afresh every window, s1's look votes against "new" all along; as a mix of looks
    learnt over the visit (a Polya urn), it stops."""
    course = [("b", 10.0)] + [("a", 2.0), ("c", 2.0)] * 7 + [("a", 2.0)]
    s1 = synth(course, 300)
    labels = np.where(s1.t >= 10.0, "e", np.asarray(s1.labels))
    recs = {"s1": s1.replace(labels=labels), "s2": synth([("b", 10.0), ("e", 30.0)], 301)}
    recall = {}
    for mix in (None, 2.0, "default"):
        # a costly entry into "new" (0.3) shows the difference: the per-window mixture pays it
        # in every window, the learnt mix once per visit
        options = {} if mix == "default" else {"look_mix": mix, "new_entry_weight": 0.3}
        recall[mix], trace = _new_recall(recs, **options)
        assert np.all(trace.map[(trace.truth == "b") & (trace.time_since_switch() >= 3.0)] == "b")
    assert recall[2.0] >= 0.95 and recall[2.0] >= recall[None] + 0.05  # here 1.0 vs 0.89
    assert recall["default"] >= 0.95  # the defaults (look_mix=1, new_entry_weight=1)


@pytest.mark.parametrize("mix, memory", [(0.0, 0.0), (-1.0, 0.0), (True, 0.0), ("2", 0.0),
                                         (float("inf"), 0.0), (2.0, 1.0)])
def test_bad_look_mix_is_refused(mix, memory):
    est = TerrainEstimator(sensors={"s1": SpectralFeatureClassifier(n_bands=8),
                                    "s2": SpectralFeatureClassifier(n_bands=8)},
                           window=1.0, look_mix=mix, look_memory=memory)
    with pytest.raises(ValueError, match="look_mix"):
        est.fit(training(seconds=20.0))


def _whisker_windows(terrains, seconds, seed):
    from terrainest.physics.whisker import WhiskerRig

    Xs, ys = [], []
    for k, terrain in enumerate(terrains):
        rec = WhiskerRig().simulate(terrain, duration=seconds, random_state=seed + k)
        length = int(round(1.5 * rec.sample_rate))
        X, y = rec.windows(length, step=length // 2)
        Xs.append(X)
        ys.append(y)
    return np.concatenate(Xs), np.concatenate(ys)


def test_default_whisker_readout_beats_seed_b_raw_eigenvalues():
    """The estimator's whisker model reads log eigenvalues with C=10: on simulated whisker
    windows of four foams, floor and brick (held-out seeds) it classifies better than seed B's
    raw-eigenvalue readout (here 0.93 against 0.79)."""
    terrains = ("foam_a", "foam_b", "foam_c", "foam_d", "floor", "brick")
    X, y = _whisker_windows(terrains, 60.0, 100)
    Xt, yt = _whisker_windows(terrains, 30.0, 200)
    default = default_sensors()["whisker"]
    assert isinstance(default, EigenFeatureClassifier)
    acc = {name: np.mean(clf.fit(X, y).predict(Xt) == yt)
           for name, clf in (("default", default), ("seed_b", EigenFeatureClassifier()))}
    assert acc["default"] >= 0.88 and acc["default"] >= acc["seed_b"] + 0.08


def test_default_leg_model_is_one_hot_with_seed_a_forgetting():
    # the estimator's leg keeps forgetting 0.99 on its 1.5 s windows (docs/defaults.md)
    leg = default_sensors()["leg"]
    assert (type(leg).__name__, leg.readout, leg.forgetting) == ("EchoStateClassifier", "onehot", 0.99)


def _health_estimator(sensor_health):
    # s1 leg-like (a new terrain mostly looks known to it), s2 whisker-like
    est = TerrainEstimator(sensors={"s1": SpectralFeatureClassifier(n_bands=8),
                                    "s2": SpectralFeatureClassifier(n_bands=8)},
                           window=1.0, expected_duration=10.0, auto_label=False,
                           look_alike={"s1": 0.9, "s2": 0.5}, sensor_health=sensor_health,
                           fusion_weights={"s1": 1.0, "s2": 1.0}, random_state=0)
    return est.fit(training())


@pytest.mark.parametrize("kind", ["stuck", "flatline"])
def test_a_frozen_sensor_is_called_faulty_within_ten_seconds(kind):
    from terrainest.physics.faults import Fault

    recs = course_recordings([("b", 20.0), ("c", 20.0)], 602)
    onset = 8.0
    faulty = dict(recs, s2=inject_faults(recs["s2"], faults=[Fault(kind, onset=onset)],
                                         random_state=0))
    trace = _health_estimator(True).run(faulty)
    after = trace.t >= onset + 10.0
    assert np.all(trace.health["s2"][after] < 0.5) and np.all(trace.health["s1"][after] > 0.9)
    assert np.all(trace.health["s2"][trace.t < onset] > 0.95)
    assert trace.accuracy(settle=3.0) >= 0.9  # the other sensor carries the terrain


def test_a_sensor_that_loses_samples_for_a_while_is_missing_not_faulty():
    from terrainest.physics.faults import Fault

    recs = course_recordings([("b", 20.0), ("c", 20.0)], 602)
    lossy = dict(recs, s2=inject_faults(recs["s2"], faults=[Fault("dropout", onset=8.0, duration=10.0)],
                                        random_state=0))
    trace = _health_estimator(True).run(lossy)
    assert np.all(trace.health["s2"] > 0.9)
    assert trace.accuracy(settle=3.0) >= 0.9


def test_a_sensor_that_alone_departs_from_the_others_loses_its_vote():
    from terrainest.physics.faults import Fault

    recs = course_recordings([("b", 20.0), ("c", 20.0)], 601)
    onset = 8.0
    faulty = dict(recs, s1=inject_faults(recs["s1"], faults=[Fault("offset", size=3.0, onset=onset)],
                                         random_state=0))
    with_health, without = _health_estimator(True), _health_estimator(False)
    clean = with_health.run(recs)
    assert set(clean.health) == {"s1", "s2"}
    assert np.mean(clean.health["s1"] > 0.95) >= 0.95 and np.mean(clean.health["s2"] > 0.95) >= 0.95
    trace, plain = with_health.run(faulty), without.run(faulty)
    after = trace.t >= onset + 10.0
    assert np.all(trace.health["s1"][after] < 0.5) and np.all(trace.health["s2"][after] > 0.9)
    assert trace.accuracy(settle=3.0) >= 0.9 > plain.accuracy(settle=3.0)
    np.testing.assert_array_equal(plain.health["s1"], 1.0)  # no health model: always healthy


def _decimated(rec, factor):
    from terrainest.recording import Recording
    return Recording(rec.t[::factor], rec.signals[::factor], rec.channels, rec.labels[::factor],
                     sample_rate=rec.sample_rate / factor)


def test_step_streaming_equals_run_with_sensors_at_different_rates():
    """s2 at a fifth of s1's rate: each sensor's exciser and observers follow its own stream
    (the exciser's segments on its own stride grid, its look-ahead 11 s at 20 Hz), and
    streaming half-second chunks then finishing gives `run`'s posteriors."""
    train = training(seconds=60.0)
    train["s2"] = [_decimated(r, 5) for r in train["s2"]]
    est = TerrainEstimator(sensors={"s1": SpectralFeatureClassifier(n_bands=8),
                                    "s2": SpectralFeatureClassifier(n_bands=8)},
                           window=1.0, expected_duration=10.0, auto_label=False,
                           random_state=1).fit(train)
    assert est.sample_rates_ == {"s1": 100.0, "s2": 20.0}
    recs = course_recordings([("a", 12.0), ("b", 12.0), ("c", 12.0)], 503)
    recs["s2"] = _decimated(recs["s2"], 5)
    recs = {s: inject_faults(r, dropout=0.2, bumps=0.3, random_state=k)
            for k, (s, r) in enumerate(recs.items())}
    trace = est.run(recs)
    est.reset()
    posts = []
    for k in range(0, 36 * 2):  # half a second at a time: 50 samples of s1, 10 of s2
        chunk = {"s1": recs["s1"].signals[50 * k:50 * (k + 1)],
                 "s2": recs["s2"].signals[10 * k:10 * (k + 1)]}
        posts += [out["posterior"] for out in est.step(chunk)]
    assert len(posts) < trace.probs.shape[0]  # the last windows wait for s2's look-ahead
    posts += [out["posterior"] for out in est.finish()]
    np.testing.assert_allclose(np.array(posts), trace.probs, rtol=0, atol=1e-12)
