"""Property-based fuzzing of the terrain filter and the likelihood conversions.

Whatever the filter is fed, its posterior stays a distribution (finite, non-negative, summing to
1), or the input is refused with a ValueError that says what was wrong. Examples are bounded and
derandomised, so the run is deterministic and fast.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from fuzzing import fuzz_settings
from terrainest.filters import (
    TerrainFilter,
    floor_loglik,
    hmm_filter,
    posterior_to_loglik,
    sticky_transition_matrix,
    temper,
)

FUZZ = fuzz_settings(50)

# Log-likelihood entries: moderate and huge finite values and -inf (a ruled-out hypothesis).
# Spreads beyond ~1.8e308 overflow `x - max(x)`; that case has its own test below.
finite_ll = st.floats(min_value=-1e150, max_value=1e150, allow_nan=False, allow_infinity=False)
entry = st.one_of(finite_ll, st.just(-math.inf), st.floats(-50, 50))


def assert_distribution(p, size):
    p = np.asarray(p)
    assert p.shape == (size,)
    assert np.all(np.isfinite(p)), p
    assert np.all(p >= 0), p
    assert abs(p.sum() - 1.0) < 1e-9, p.sum()


@st.composite
def filters_and_rows(draw, max_steps=12):
    k = draw(st.integers(1, 5))
    new = draw(st.booleans())
    f = TerrainFilter([f"t{i}" for i in range(k)], new_terrain=new,
                      p_stay=draw(st.floats(0.05, 1.0)))
    H = k + int(new)
    kinds = st.sampled_from(["row", "row", "row", "none", "nan"])
    rows = []
    for _ in range(draw(st.integers(1, max_steps))):
        kind = draw(kinds)
        if kind == "none":
            rows.append(None)
        elif kind == "nan":
            rows.append(np.full(H, np.nan))
        else:
            rows.append(np.array(draw(st.lists(entry, min_size=H, max_size=H))))
    return f, rows


@FUZZ
@given(filters_and_rows())
def test_update_keeps_a_distribution(case):
    f, rows = case
    H = f.n_hypotheses
    for row in rows:
        used = f.update(row)
        assert_distribution(f.posterior, H)
        assert f.last_status in ("updated", "missing", "rejected")
        assert used == (f.last_status == "updated")
        if row is None or np.isnan(row).all():
            assert f.last_status == "missing"
        elif np.all(row == -math.inf):
            assert f.last_status == "rejected"
        assert math.isfinite(f.marginal_loglik) or f.marginal_loglik == -math.inf
    assert f.n_steps == len(rows)
    assert f.n_missing + f.n_rejected <= len(rows)
    assert f.map in f.hypotheses


@FUZZ
@given(filters_and_rows(max_steps=8))
def test_batch_run_equals_streaming_updates(case):
    f, rows = case
    g = TerrainFilter(f.classes, new_terrain=f.new_terrain, transition_matrix=f.transition_matrix)
    post = g.run(rows)
    for t, row in enumerate(rows):
        f.update(row)
        np.testing.assert_allclose(post.filtered_probs[t], f.posterior, atol=1e-9)
    for p in post.filtered_probs:
        assert_distribution(p, f.n_hypotheses)
    assert (g.n_missing, g.n_rejected, g.n_steps) == (f.n_missing, f.n_rejected, f.n_steps)


@FUZZ
@given(st.integers(1, 4), st.integers(0, 7).filter(lambda d: d != 0), st.data())
def test_update_refuses_wrong_length(k, delta, data):
    f = TerrainFilter([f"t{i}" for i in range(k)])
    n = f.n_hypotheses + delta
    if n < 0:
        n = 0
    row = np.array(data.draw(st.lists(st.floats(-5, 5), min_size=n, max_size=n)))
    before = f.posterior
    with pytest.raises(ValueError, match="one value per hypothesis"):
        f.update(row)
    with pytest.raises(ValueError, match="one value per hypothesis"):
        f.update(np.zeros((1, f.n_hypotheses)))  # a (1, H) table is not a row: no broadcasting
    np.testing.assert_array_equal(f.posterior, before)  # a refused input leaves the state alone
    assert f.n_steps == 0


@FUZZ
@given(st.integers(1, 4), st.data())
def test_update_refuses_plus_inf_and_mixed_nan(k, data):
    f = TerrainFilter([f"t{i}" for i in range(k)])
    H = f.n_hypotheses
    row = np.array(data.draw(st.lists(entry, min_size=H, max_size=H)))
    j = data.draw(st.integers(0, H - 1))
    bad = row.copy()
    bad[j] = math.inf
    with pytest.raises(ValueError, match=r"\+inf"):
        f.update(bad)
    if H > 1:
        mixed = row.copy()
        mixed[j] = math.nan
        with pytest.raises(ValueError, match="mixes NaN"):
            f.update(mixed)
    if H > 1:
        table = np.zeros((3, H))
        table[2, j] = math.nan
        with pytest.raises(ValueError, match="mixes NaN"):
            f.run(table)
    assert f.n_steps == 0


@FUZZ
@given(st.integers(2, 6), st.integers(1, 15), st.data())
def test_hmm_filter_rows_are_distributions(K, T, data):
    A = sticky_transition_matrix(K, p_stay=data.draw(st.floats(0.01, 1.0)))
    p0 = np.array(data.draw(st.lists(st.floats(0.0, 1.0), min_size=K, max_size=K)))
    p0 = np.full(K, 1.0 / K) if p0.sum() <= 0 else p0 / p0.sum()
    L = np.array(data.draw(st.lists(st.lists(entry, min_size=K, max_size=K), min_size=T, max_size=T)))
    lost = np.array(data.draw(st.lists(st.booleans(), min_size=T, max_size=T)))
    L[lost] = np.nan
    post = hmm_filter(p0, A, L)
    assert post.filtered_probs.shape == post.predicted_probs.shape == (T, K)
    for t in range(T):
        assert_distribution(post.filtered_probs[t], K)
        assert_distribution(post.predicted_probs[t], K)
    assert np.array_equal(post.missing, lost)
    assert not np.any(post.missing & post.rejected)
    assert not math.isnan(post.marginal_loglik)


@FUZZ
@given(hnp.arrays(float, st.tuples(st.integers(0, 6), st.integers(1, 6)), elements=entry),
       st.floats(1e-6, 0.999), st.sampled_from(["max", "mean"]))
def test_floor_bounds_every_windows_log_odds(L, eps, relative_to):
    out = floor_loglik(L, eps, relative_to=relative_to)
    assert out.shape == L.shape
    for row_in, row in zip(L, out):
        if np.all(row_in == -math.inf):
            assert np.all(row == -math.inf)  # stays a rejected measurement
            continue
        assert np.all(np.isfinite(row))
        spread = row.max() - row.min()
        bound = math.log(1.0 / eps) + (math.log(L.shape[1]) if relative_to == "mean" else 0.0)
        assert spread <= bound + 1e-6 * max(1.0, abs(row.max()))
        assert row[np.argmax(row_in)] == row.max()  # the most likely hypothesis stays so


@FUZZ
@given(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.just(1.0 + 1e-12),
                 st.just(-1e-300)), st.integers(1, 4))
def test_floor_and_temper_refuse_absurd_parameters(value, K):
    L = np.zeros((2, K))
    if not (0.0 <= value < 1.0):
        with pytest.raises(ValueError, match="floor"):
            floor_loglik(L, value)
    else:
        assert floor_loglik(L, value).shape == L.shape
    if not (0.0 <= value <= 1.0):
        with pytest.raises(ValueError, match="weight"):
            temper(L, value)
    else:
        assert np.all(temper(L, value) == 0.0)


@FUZZ
@given(hnp.arrays(float, st.tuples(st.integers(1, 6), st.integers(1, 6)), elements=entry),
       st.data())
def test_temper_scales_and_zero_weight_is_no_information(L, data):
    n = L.shape[0]
    w = np.array(data.draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n)))
    out = temper(L, w)
    assert out.shape == L.shape
    for k in range(n):
        if w[k] == 0:
            assert np.all(out[k] == 0.0)
        else:
            np.testing.assert_array_equal(out[k], L[k] * w[k])
    with pytest.raises(ValueError, match="one value per row"):
        temper(L, np.ones(n + 1))  # no broadcasting of a wrong-length weight vector
    f = TerrainFilter([f"t{i}" for i in range(L.shape[1] - 1)]) if L.shape[1] > 1 else None
    if f is not None:
        for row in out:
            f.update(row)
            assert_distribution(f.posterior, L.shape[1])


@FUZZ
@given(st.integers(1, 6), st.integers(1, 8), st.data())
def test_posterior_to_loglik_is_bayes_rule(K, n, data):
    rows = data.draw(st.lists(st.lists(st.floats(0.0, 1.0), min_size=K, max_size=K),
                              min_size=n, max_size=n))
    P = np.array(rows) + 1e-300
    P /= P.sum(axis=1, keepdims=True)
    prior = np.array(data.draw(st.lists(st.floats(0.01, 1.0), min_size=K, max_size=K)))
    prior /= prior.sum()
    ll = posterior_to_loglik(P, prior)
    assert ll.shape == (n, K)
    assert not np.isnan(ll).any() and not np.any(ll == math.inf)
    with np.errstate(under="ignore"):
        total = np.log(np.sum(np.exp(ll + np.log(prior)), axis=1))
    np.testing.assert_allclose(total, 0.0, atol=1e-9)
    f = TerrainFilter([f"t{i}" for i in range(K)], new_terrain=False)
    for row in floor_loglik(ll, 0.05):
        f.update(row)
        assert_distribution(f.posterior, K)
    with pytest.raises(ValueError, match="class_prior"):
        posterior_to_loglik(P, np.ones(K + 1) / (K + 1))
    with pytest.raises(ValueError, match="sum to 1"):
        posterior_to_loglik(P * 0.5, prior)


@FUZZ
@given(st.integers(1, 5), st.booleans(), st.data())
def test_filter_construction_refuses_bad_arguments(k, new, data):
    names = [f"t{i}" for i in range(k)]
    with pytest.raises(ValueError, match="unique"):
        TerrainFilter(names + names[:1], new_terrain=new)
    with pytest.raises(ValueError, match="reserved"):
        TerrainFilter(names + ["new"], new_terrain=new)
    with pytest.raises(ValueError, match="single string"):
        TerrainFilter("floor")
    H = k + int(new)
    bad = data.draw(st.sampled_from(["shape", "negative", "rows"]))
    if bad == "shape":
        A = np.eye(H + 1)
    elif bad == "negative":
        A = np.eye(H)
        A[0, 0] = -1.0
    else:
        A = np.full((H, H), 2.0 / H)
    with pytest.raises(ValueError, match="transition_matrix"):
        TerrainFilter(names, new_terrain=new, transition_matrix=A)
    p = data.draw(st.one_of(st.floats(max_value=0.0), st.floats(min_value=1.0 + 1e-9),
                            st.just(math.nan)))
    with pytest.raises(ValueError, match="p_stay"):
        TerrainFilter(names, new_terrain=new, p_stay=p)


# -- bugs found by fuzzing, fixed: these keep them fixed ---------------------------------------
def test_update_with_a_spread_beyond_float_range():
    f = TerrainFilter(["a", "b"])
    f.update([1e308, -1e308, 0.0])
    assert_distribution(f.posterior, 3)
    assert f.map == "a"


def test_floor_with_a_spread_beyond_float_range():
    out = floor_loglik(np.array([[1e308, -1e308, 0.0]]), 0.05)
    assert np.all(np.isfinite(out))


@FUZZ
@given(st.integers(1, 3), st.integers(12, 300), st.data())
def test_excursion_detector_flags_are_a_boolean_mask_for_any_signal(c, n, data):
    """Any finite or lost (NaN) signal, including constant, quantised and huge ones: the
    detector fits (or refuses with a ValueError naming the problem) and flags a boolean mask."""
    from terrainest.filters import ExcursionDetector

    values = st.one_of(st.floats(-1e6, 1e6, allow_nan=False), st.just(0.0), st.just(math.nan),
                       st.floats(-1e100, 1e100, allow_nan=False))
    train = data.draw(hnp.arrays(np.float64, (n, c), elements=values))
    test = data.draw(hnp.arrays(np.float64, (data.draw(st.integers(1, 200)), c), elements=values))
    det = ExcursionDetector(baseline_length=data.draw(st.integers(3, 51)))
    try:
        det.fit(train)
    except ValueError as err:
        assert "valid samples" in str(err)
        assert np.isfinite(train).all(axis=1).sum() < 10
        return
    assert np.all(np.isfinite(det.upper_gate_)) and np.all(np.isfinite(det.lower_gate_))
    flags = det.flags(test)
    assert flags.shape == (test.shape[0],) and flags.dtype == bool


@FUZZ
@given(st.integers(1, 12), st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.data())
def test_look_belief_stays_a_distribution(K, rho, keep, data):
    """Any class prior, look-alike and keep probability, any masses and (floored-range) window
    log-likelihoods: the look belief stays a normalised log distribution and the likelihood of
    "new" lies between the smallest and largest look's."""
    from terrainest.filters import look_prior, new_loglik, predict_looks

    pi = data.draw(hnp.arrays(np.float64, K, elements=st.floats(1e-6, 1.0)))
    log_prior = look_prior(pi, rho)
    log_q = None
    for _ in range(data.draw(st.integers(1, 8))):
        stay, enter = data.draw(st.floats(0.0, 1.0)), data.draw(st.floats(0.0, 1.0))
        q_pred = predict_looks(log_q, log_prior, stay, enter, keep)
        looks = data.draw(hnp.arrays(np.float64, K + 1, elements=st.floats(-50, 50)))
        ll, log_q = new_loglik(q_pred, looks)
        live = np.isfinite(q_pred)
        assert looks[live].min() - 1e-9 <= ll <= looks[live].max() + 1e-9
        assert abs(np.logaddexp.reduce(log_q)) < 1e-9
        assert not np.isnan(log_q).any()


@FUZZ
@given(st.integers(1, 12), st.floats(0.0, 1.0), st.floats(1e-3, 1e3), st.data())
def test_look_mix_stays_a_distribution(K, rho, alpha, data):
    """Any class prior, look-alike and concentration, any masses and window log-likelihoods:
    the urn's counts stay non-negative, its look belief a normalised log distribution, and the
    likelihood of "new" lies between the smallest and largest possible look's."""
    from terrainest.filters import look_prior, new_loglik, predict_look_counts, urn_looks

    pi = data.draw(hnp.arrays(np.float64, K, elements=st.floats(1e-6, 1.0)))
    log_prior = look_prior(pi, rho)
    counts = None
    for _ in range(data.draw(st.integers(1, 8))):
        stay, enter = data.draw(st.floats(0.0, 1.0)), data.draw(st.floats(0.0, 1.0))
        counts = predict_look_counts(counts, K + 1, stay, enter)
        q = urn_looks(log_prior, counts, alpha)
        assert abs(np.logaddexp.reduce(q)) < 1e-9 and not np.isnan(q).any()
        looks = data.draw(hnp.arrays(np.float64, K + 1, elements=st.floats(-50, 50)))
        ll, log_q = new_loglik(q, looks)
        live = np.isfinite(q)
        assert looks[live].min() - 1e-9 <= ll <= looks[live].max() + 1e-9
        counts = counts + data.draw(st.floats(0.0, 1.0)) * np.exp(log_q)
        assert np.all(counts >= 0) and np.isfinite(counts).all()
