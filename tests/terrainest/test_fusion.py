"""Fusion weights from out-of-fold predictions (terrainest.fusion)."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.filters.hmm import hmm_filter, sticky_transition_matrix
from terrainest.fusion import (course_indices, filtered_hits, filtered_log_loss, fold_ids,
                               fusion_weights)


def _runs(seed=0, K=3, runs_per_class=10, n=40):
    """Two sensors over single-terrain runs: `a` errs window by window, `b` is more confident
    but wrong about a whole run 40% of the time."""
    rng = np.random.default_rng(seed)
    keys, y, LA, LB = [], [], [], []
    r = 0
    for k in range(K):
        for _ in range(runs_per_class):
            believed = k if rng.random() < 0.6 else (k + 1 + rng.integers(K - 1)) % K
            for t in range(n):
                keys.append((r, t * 1500))
                y.append(k)
                LA.append(np.eye(K)[k] + rng.normal(0, 1, K))
                LB.append(2.0 * np.eye(K)[believed] + rng.normal(0, 0.5, K))
            r += 1
    return np.array(keys), np.array(y), {"a": np.array(LA), "b": np.array(LB)}


def test_persistent_errors_are_seen_by_the_filter_not_by_the_window_loss():
    keys, y, L = _runs()
    w = fusion_weights(L, y)
    assert w["a"] > 0 and w["b"] > 0  # per window, b helps

    def per_window(ww):
        return np.mean(np.argmax(sum(ww[s] * L[s] for s in L), axis=1) == y)

    alone = {"a": fusion_weights({"a": L["a"]}, y)["a"], "b": 0.0}
    assert per_window(w) > per_window(alone) + 0.03  # here 0.68 vs 0.63
    idx = course_indices(keys, y, step_ms=1500, mean_windows=20, n_windows=4000,
                         random_state=np.random.default_rng(1))
    fused = filtered_hits(L, y, w, idx, expected_duration=30.0, dt=1.5).mean()
    a_alone = filtered_hits(L, y, alone, idx, expected_duration=30.0, dt=1.5).mean()
    assert a_alone > fused + 0.01  # here 0.82 vs 0.80: b's wrong runs drag the fusion down


def test_weights_learnt_on_courses_discount_the_sensor_whose_errors_persist():
    keys, y, L = _runs()
    idx = course_indices(keys, y, step_ms=1500, mean_windows=20, n_windows=4000,
                         random_state=np.random.default_rng(1))
    A = sticky_transition_matrix(3, expected_duration=30.0, dt=1.5)
    per_window = fusion_weights(L, y)
    on_courses = fusion_weights(L, y, course=idx, transition=A)
    assert on_courses["b"] < per_window["b"]  # here 0.1 against 0.35
    acc = {name: filtered_hits(L, y, w, idx, expected_duration=30.0, dt=1.5).mean()
           for name, w in (("window", per_window), ("courses", on_courses))}
    assert acc["courses"] > acc["window"] + 0.01
    with pytest.raises(ValueError, match="transition"):
        fusion_weights(L, y, course=idx)


def test_filtered_log_loss_is_the_hmm_filters():
    rng = np.random.default_rng(4)
    T, K = 300, 4
    y = np.repeat(rng.integers(0, K, 10), 30)
    tot = rng.normal(0, 1.5, (2, T, K)) + 1.0 * np.eye(K)[y][None]
    A = sticky_transition_matrix(K, expected_duration=20.0, dt=1.0)
    got = filtered_log_loss(tot, y, A)
    for g in range(2):
        P = hmm_filter(np.full(K, 1.0 / K), A, tot[g]).filtered_probs
        assert got[g] == pytest.approx(-np.mean(np.log(P[np.arange(T), y])), rel=1e-10)


def test_weights_drop_a_useless_sensor():
    rng = np.random.default_rng(3)
    y = rng.integers(0, 4, 2000)
    L = {"good": 2.0 * np.eye(4)[y] + rng.normal(0, 1, (2000, 4)), "noise": rng.normal(0, 2, (2000, 4))}
    w = fusion_weights(L, y)
    assert w["good"] >= 0.75 and w["noise"] <= 0.1
    assert fusion_weights({"x": np.zeros((10, 3))}, np.zeros(10, dtype=int)) == {"x": 1.0}  # never all 0


def test_courses_splice_stretches_of_alternating_classes():
    keys, y, _ = _runs(runs_per_class=4)
    idx = course_indices(keys, y, step_ms=1500, mean_windows=10, n_windows=1000,
                         random_state=np.random.default_rng(0))
    again = course_indices(keys, y, step_ms=1500, mean_windows=10, n_windows=1000,
                           random_state=np.random.default_rng(0))
    np.testing.assert_array_equal(idx, again)
    assert idx.size >= 1000
    seg = np.flatnonzero(np.diff(idx) != 1) + 1  # segment starts
    bounds = np.split(idx, seg)
    assert all(b.size >= 2 for b in bounds)
    assert all(np.unique(y[b]).size == 1 and np.unique(keys[b, 0]).size == 1 for b in bounds)
    # consecutive segments are of different classes
    firsts = np.array([y[b[0]] for b in bounds])
    assert np.all(firsts[1:] != firsts[:-1])
    with pytest.raises(ValueError, match="two classes"):
        course_indices(keys[y == 0], y[y == 0], step_ms=1500, mean_windows=10, n_windows=10,
                       random_state=np.random.default_rng(0))


def test_folds_are_whole_recordings_of_every_terrain_that_has_several():
    keys, y, _ = _runs(runs_per_class=3, n=5)
    labels = np.array(["abc"[k] for k in y])
    folds, kind = fold_ids(keys, labels, 3)
    assert kind == "recordings"
    for r in np.unique(keys[:, 0]):
        assert np.unique(folds[keys[:, 0] == r]).size == 1  # a recording stays in one fold
    for f in range(3):
        assert set(labels[folds == f]) == {"a", "b", "c"}
    folds, kind = fold_ids(keys, labels, 4)  # more folds than recordings: still whole runs
    assert kind == "recordings"
    for r in np.unique(keys[:, 0]):
        assert np.unique(folds[keys[:, 0] == r]).size == 1
    single = np.isin(keys[:, 0], np.unique(keys[labels != "c", 0])) | (keys[:, 0] == keys[labels == "c", 0][0])
    folds, kind = fold_ids(keys[single], labels[single], 3)  # one recording of c
    assert kind == "recordings and time blocks"
    k, lab = keys[single], labels[single]
    for r in np.unique(k[:, 0]):
        sel = k[:, 0] == r
        if lab[sel][0] == "c":  # cut into contiguous blocks, one per fold
            assert np.all(np.diff(folds[sel]) >= 0) and set(folds[sel]) == {0, 1, 2}
        else:
            assert np.unique(folds[sel]).size == 1
    for f in range(3):  # every fold's training keeps every class
        assert set(lab[folds != f]) == {"a", "b", "c"}


def test_auto_folds_hold_out_one_recording_of_the_rarest_terrain_at_a_time():
    from terrainest.fusion import MAX_FOLDS, fold_ids

    def keys_of(counts):
        keys, labels, r = [], [], 0
        for name, n in counts.items():
            for _ in range(n):
                keys += [(r, 750 * i) for i in range(5)]
                labels += [name] * 5
                r += 1
        return np.array(keys), np.array(labels)

    keys, labels = keys_of({"a": 4, "b": 2})
    folds, kind = fold_ids(keys, labels, "auto")
    assert kind == "recordings" and folds.max() == 1
    for f in (0, 1):  # every fold holds one recording of b and two of a
        held = np.unique(keys[folds == f, 0])
        assert sorted(labels[np.isin(keys[:, 0], held)][::5].tolist()) == ["a", "a", "b"]
    folds, kind = fold_ids(*keys_of({"a": 12, "b": 15}), "auto")
    assert kind == "recordings" and folds.max() == MAX_FOLDS - 1
    folds, kind = fold_ids(*keys_of({"a": 3, "b": 1}), "auto")  # one recording of b
    assert kind == "recordings and time blocks" and folds.max() == 2
    folds, kind = fold_ids(*keys_of({"a": 1, "b": 1}), "auto")  # no terrain with two
    assert kind == "time blocks" and folds.max() == 2
    with pytest.raises(ValueError, match="n_folds must be 'auto'"):
        fold_ids(keys, labels, "many")


def test_a_sensor_alone_must_beat_the_fusion_on_the_recordings_not_on_one_of_them():
    from terrainest.fusion import clearly_better

    groups = np.repeat(np.arange(6), 50)
    fused = np.ones(300, dtype=bool)
    fused[:50] = False  # the fusion misreads recording 0 ...
    alone = np.ones(300, dtype=bool)
    alone[50:60] = False  # ... the sensor alone does better there and a little worse on one
    assert alone.mean() > fused.mean()
    assert not clearly_better(alone, fused, groups)  # one recording is no evidence
    fused = np.ones(300, dtype=bool)
    fused[::5] = False  # the fusion is wrong on a fifth of every recording
    assert clearly_better(alone, fused, groups) and not clearly_better(fused, alone, groups)
    assert not clearly_better(alone, fused, np.zeros(300))  # one recording: never
