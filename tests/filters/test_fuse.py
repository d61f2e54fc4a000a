"""fuse_step with the sensors' health: one sensor's departure is a fault, two together a new terrain."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.filters.fuse import (FusionFilter, FusionParams, WindowMeasurement, fault_prior,
                                     fuse_step, FusionState)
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


def run(rows_a, rows_b, fault):
    entry, stay = fault_prior(A, 2) if fault else (0.0, 0.0)
    prior = look_prior(np.ones(H - 1), 0.5)
    params = FusionParams(transition=A, floor=0.0, look_priors={"a": prior, "b": prior},
                          look_mix=1.0, fault_entry=entry, fault_stay=stay)
    f = FusionFilter(params)
    out = []
    for k, (a, b) in enumerate(zip(rows_a, rows_b)):
        f.update({"a": window(k, a), "b": window(k, b)})
        out.append((f.posterior, dict(f.state.faults or {})))
    return out


def test_fault_prior_favours_one_faulty_sensor_over_a_new_terrain_but_not_two():
    entry, stay = fault_prior(A, 2)
    e = A[0, -1]
    assert e < entry < 1 and entry ** 2 == pytest.approx(e)
    assert stay == pytest.approx(A[0, 0])
    assert fault_prior(A, 1) == (0.0, 0.0)


def test_one_sensor_unlike_everything_is_faulty_not_a_new_terrain():
    n = 40
    with_health = run([KNOWN_0] * n, [UNLIKE_ALL] * n, fault=True)
    without = run([KNOWN_0] * n, [UNLIKE_ALL] * n, fault=False)
    post, faults = with_health[-1]
    # a new terrain that looks like class 0 to "a" explains the windows too: only the priors
    # tell the two apart, and a fault is the likelier
    assert np.argmax(post) == 0 and post[-1] < 0.45
    assert faults["b"] > 0.9 and faults["a"] < 0.1
    assert np.argmax(without[-1][0]) == H - 1  # without health the same windows read as new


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
