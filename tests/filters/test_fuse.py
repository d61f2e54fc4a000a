"""fuse_step with the sensors' health: a lone departure of the sensor that a new terrain rarely
moves alone is a fault, of the one it often moves alone a new terrain; two together a new terrain."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.filters.fuse import (FusionFilter, FusionParams, WindowMeasurement, fault_prior,
                                     fault_probabilities, fuse_step, FusionState, stuck_llr)
from terrainest.filters.hmm import hmm_filter, sticky_transition_matrix
from terrainest.filters.looks import look_prior

H = 4  # three known classes, then "new"
A = sticky_transition_matrix(H, expected_duration=15.0, dt=0.75, new_state=H - 1)


def window(t, loglik):
    return WindowMeasurement(float(t), np.asarray(loglik, dtype=float), 1.0, None, float("nan"))


# the "new" entry is the evidence of looking like no known class; the filter scores "new"
# under the sensor's looks (a new terrain looks like a known class with probability 0.5)
KNOWN_0 = [2.0, -1.0, -1.0, -3.0]
UNLIKE_ALL = [0.0, 0.0, 0.0, 3.0]  # like nothing known


#: "a" is leg-like (a new terrain mostly looks known to it), "b" whisker-like
LOOK_ALIKE = {"a": 0.9, "b": 0.5}


def run(rows_a, rows_b, fault, look_alike=LOOK_ALIKE):
    entry, stay = fault_prior(A, look_alike) if fault else (0.0, 0.0)
    params = FusionParams(transition=A, floor=0.0,
                          look_priors={s: look_prior(np.ones(H - 1), v) for s, v in look_alike.items()},
                          look_mix=1.0, fault_entry=entry, fault_stay=stay)
    f = FusionFilter(params)
    out = []
    for k, (a, b) in enumerate(zip(rows_a, rows_b)):
        f.update({"a": window(k, a), "b": window(k, b)})
        out.append((f.posterior, fault_probabilities(f.state)))
    return out


def test_fault_prior_lies_between_the_sensors_lone_departures():
    entry, stay = fault_prior(A, LOOK_ALIKE)
    e = A[0, -1]
    K = H - 1  # a new terrain moving one sensor alone, the other reading known class k
    lone_a, lone_b = (1 - 0.9) * 0.5 / K, (1 - 0.5) * 0.9 / K
    visit = 1.0 / (1.0 - A[0, 0])  # windows per visit to a terrain
    assert entry == pytest.approx(e * np.sqrt(lone_a * lone_b) / visit)
    assert stay == pytest.approx(1.0 - entry)
    assert fault_prior(A, {"a": 0.9}) == (0.0, 0.0)
    with pytest.raises(ValueError, match="look-alike"):
        fault_prior(A, {"a": 0.9, "b": 1.5})


def test_the_sensor_a_new_terrain_rarely_moves_alone_is_faulty_when_it_departs_alone():
    # both read class 0, then "a" alone reads unlike everything known
    rows_a, rows_b = [KNOWN_0] * 20 + [UNLIKE_ALL] * 40, [KNOWN_0] * 60
    with_health = run(rows_a, rows_b, fault=True)
    without = run(rows_a, rows_b, fault=False)
    post, faults = with_health[-1]
    # a new terrain that looks like class 0 to "b" explains the windows too, at the price of
    # b's look; the fault is the likelier
    assert np.argmax(post) == 0 and post[0] > 0.7
    assert faults["a"] > 0.99 and faults["b"] < 0.01
    assert min(p[0] for p, _ in with_health[20:]) > 0.5  # never lost to "new" on the way
    assert np.argmax(without[-1][0]) == H - 1  # without health the same windows read as new


def test_the_sensor_a_new_terrain_often_moves_alone_departing_alone_is_a_new_terrain():
    # for a visit's mean length (20 windows) after the departure, not a fault
    rows_a, rows_b = [KNOWN_0] * 60, [KNOWN_0] * 20 + [UNLIKE_ALL] * 40
    out = run(rows_a, rows_b, fault=True)
    visit = int(round(1.0 / (1.0 - A[0, 0])))
    assert all(np.argmax(p) == H - 1 for p, _ in out[22:20 + visit])
    assert all(f["b"] < 0.5 for _, f in out[22:20 + visit])


def test_both_sensors_unlike_everything_is_a_new_terrain():
    n = 40
    post, faults = run([UNLIKE_ALL] * n, [UNLIKE_ALL] * n, fault=True)[-1]
    assert np.argmax(post) == H - 1 and post[-1] > 0.8


def test_healthy_sensors_agreeing_keep_their_health_and_the_fault_free_posterior():
    n = 30
    rows = [KNOWN_0] * n
    with_health = run(rows, rows, fault=True)
    without = run(rows, rows, fault=False)
    assert all(f["a"] < 0.05 and f["b"] < 0.05 for _, f in with_health)
    np.testing.assert_allclose(with_health[-1][0], without[-1][0], atol=1e-3)


def test_without_a_fault_prior_one_sensor_is_the_hmm_forward_step():
    rng = np.random.default_rng(0)
    L = rng.normal(size=(25, H))
    params = FusionParams(transition=A, floor=0.0, look_mix=None)
    state = FusionState(np.full(H, 1.0 / H), {})
    for row in L:
        state, _ = fuse_step(state, {"a": window(0, row)}, params)
    ref = hmm_filter(np.full(H, 1.0 / H), A, L).filtered_probs[-1]
    np.testing.assert_allclose(state.probs, ref, atol=1e-12)
    assert state.faults is None


def test_a_window_only_one_sensor_measured_takes_its_solo_weight():
    params = FusionParams(transition=A, floor=0.0, look_mix=None, weights={"a": 1.0, "b": 0.0},
                          solo_weights={"a": 1.0, "b": 0.5})
    state = FusionState(np.full(H, 1.0 / H), {})
    row = np.array([1.0, 0.0, 0.0, 0.0])
    lost = np.full(H, np.nan)
    state, _ = fuse_step(state, {"a": window(0, lost), "b": window(0, row)}, params)
    assert state.terms.weights == {"a": 0.0, "b": 0.5}
    state, _ = fuse_step(state, {"a": window(1, row), "b": window(1, row)}, params)
    assert state.terms.weights == {"a": 1.0, "b": 0.0}
    # a window scored but without a reliable sample (stuck, cut out) is not measured either
    stuck = WindowMeasurement(2.0, row, 1.0, np.zeros(H), float("nan"), 1.0)
    state, _ = fuse_step(state, {"a": stuck, "b": window(2, row)}, params)
    assert state.terms.weights == {"a": 0.0, "b": 0.5}


def test_stuck_llr_is_half_against_laplace_rule_on_the_training_windows():
    assert stuck_llr(98) == pytest.approx(np.log(50.0))
    assert stuck_llr(0) == pytest.approx(0.0)  # nothing known: 1/2 against 1/2
    assert stuck_llr(98, 49) == pytest.approx(0.0)
    for n, k in ((10, 11), (10, -1), (-1, 0)):
        with pytest.raises(ValueError, match="n_stuck"):
            stuck_llr(n, k)


def test_a_stuck_sensor_is_faulty_within_two_windows_and_leaves_the_terrain_alone():
    entry, stay = fault_prior(A, LOOK_ALIKE)
    params = FusionParams(transition=A, floor=0.0,
                          look_priors={s: look_prior(np.ones(H - 1), v) for s, v in LOOK_ALIKE.items()},
                          look_mix=1.0, fault_entry=entry, fault_stay=stay,
                          stuck_llr={"a": stuck_llr(3000)})
    lost = np.full(H, np.nan)

    def trace(stuck, p=params):
        f = FusionFilter(p)
        out = []
        for k in range(12):
            f.update({"a": window(k, KNOWN_0) if k < 6 else
                      WindowMeasurement(float(k), lost, 0.0, None, float("nan"), stuck),
                      "b": window(k, KNOWN_0)})
            out.append((f.posterior.copy(), fault_probabilities(f.state)["a"]))
        return out
    stuck, brief, unknown = trace(1.0), trace(0.4), trace(1.0, params._replace(stuck_llr={}))
    assert stuck[5][1] < 0.01 and stuck[7][1] > 0.5 and stuck[-1][1] > 0.99
    # stuck for under half the window, or without a training count: no evidence
    assert max(p for _, p in brief) < 0.01 and max(p for _, p in unknown) < 0.01
    # the sensor said nothing about the terrain either way: the belief is "b"'s alone
    for (p_stuck, _), (p_brief, _) in zip(stuck, brief):
        np.testing.assert_allclose(p_stuck, p_brief, atol=1e-9)


def test_growing_a_class_keeps_each_sensors_fault_probability():
    # a lone departure of "a" makes it likely faulty; then "new" becomes a known class: the
    # created class takes "new"'s health beliefs, so every marginal fault probability stays
    entry, stay = fault_prior(A, LOOK_ALIKE)
    params = FusionParams(transition=A, floor=0.0,
                          look_priors={s: look_prior(np.ones(H - 1), v) for s, v in LOOK_ALIKE.items()},
                          look_mix=1.0, fault_entry=entry, fault_stay=stay)
    f = FusionFilter(params)
    for k in range(25):
        f.update({"a": window(k, UNLIKE_ALL if k >= 5 else KNOWN_0), "b": window(k, KNOWN_0)})
    before = fault_probabilities(f.state)
    assert before["a"] > 0.5 > before["b"]
    A5 = sticky_transition_matrix(H + 1, expected_duration=15.0, dt=0.75, new_state=H)
    grown_looks = {s: look_prior(np.ones(H), v) for s, v in LOOK_ALIKE.items()}
    f.grow(params._replace(transition=A5, look_priors=grown_looks))
    assert all(v.shape == (H + 1,) for v in f.state.faults.values())
    after = fault_probabilities(f.state)
    assert after == pytest.approx(before, abs=1e-12)
    f.update({"a": window(25, np.append(UNLIKE_ALL[:-1], [0.0, 3.0])), "b": window(25, KNOWN_0 + [-3.0])})
    assert np.isfinite(f.posterior).all() and f.posterior.size == H + 1
