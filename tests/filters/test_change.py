"""The CUSUM change detector: thresholds against Monte Carlo on Gaussian noise, detection of mean
and variance changes, lost samples, the pure functions against the class."""

from __future__ import annotations

import math

import numpy as np
import pytest

from terrainest.filters.change import (STATISTICS, ChangeDetector, CusumParams, CusumState, cusum,
                                       cusum_init, cusum_params, cusum_step, cusum_threshold,
                                       markov_arl, markov_threshold, siegmund_arl, statistic_arls)
from terrainest.filters.change import _gaussian_cdfs


def only(name: str, h: float, **kw) -> CusumParams:
    """Parameters with one statistic switched on at threshold `h`."""
    threshold = np.full(4, np.inf)
    threshold[STATISTICS.index(name)] = h
    return CusumParams(threshold, **kw)


def spacing(index: np.ndarray) -> tuple[float, float]:
    """Mean spacing of alarms from the start (renewal run lengths) and its standard error."""
    runs = np.diff(np.concatenate([[-1], index]))
    return float(runs.mean()), float(runs.std() / math.sqrt(runs.size))


# -- average run lengths against Monte Carlo --------------------------------------------------------
def test_siegmund_matches_the_markov_chain_and_known_values():
    assert siegmund_arl(5.0, 0.5) == pytest.approx(938.2, abs=0.1)  # the textbook k = 0.5, h = 5
    assert siegmund_arl(5.0, 0.5, shift=1.0) == pytest.approx(10.34, abs=0.01)
    assert siegmund_arl(3.0, 0.5, shift=0.5) == pytest.approx(4.166**2)
    cdf = _gaussian_cdfs(0.5, 2.0)[0]
    for h in (3.0, 4.0, 5.0, 6.0):
        assert siegmund_arl(h, 0.5) == pytest.approx(markov_arl(h, cdf), rel=0.015)
    h = cusum_threshold(1000.0)
    assert siegmund_arl(h, 0.5) == pytest.approx(2000.0)  # two sides: each gets 2 x ARL
    assert cusum_threshold(1000.0, sides=1) < h  # one statistic alone: a lower threshold


@pytest.mark.parametrize("name, h", [("mean_up", 4.0), ("mean_down", 3.0), ("variance_up", 8.0),
                                     ("variance_down", 6.0)])
def test_markov_chain_arl_matches_monte_carlo_on_gaussian_noise(name, h):
    params = only(name, h)
    z = np.random.default_rng(STATISTICS.index(name)).normal(size=1_200_000)
    mean, se = spacing(cusum(z, params).alarm_index)
    expected = statistic_arls(params)[STATISTICS.index(name)]
    assert abs(mean - expected) < 3 * se + 0.005 * expected, (mean, se, expected)


def test_cusum_threshold_gives_its_arl_on_gaussian_noise():
    h = cusum_threshold(300.0, sides=1)
    z = np.random.default_rng(11).normal(size=1_500_000)
    mean, se = spacing(cusum(z, only("mean_up", h)).alarm_index)
    assert abs(mean - 300.0) < 3 * se + 0.02 * 300.0  # Siegmund's formula: about 1 % off


def test_false_alarm_rate_of_the_whole_detector_matches_the_target():
    arl = 500.0
    detector = ChangeDetector(arl=arl).fit(np.random.default_rng(0).normal(size=5000))
    z = np.random.default_rng(1).normal(size=2_000_000) * detector.scale_ + detector.location_
    result = detector.run(z)
    counts = np.bincount(result.alarm_index // 50_000, minlength=40)  # batch means
    ratio = counts.mean() * arl / 50_000
    se = counts.std(ddof=1) / math.sqrt(counts.size) * arl / 50_000
    assert abs(ratio - 1.0) < 3 * se + 0.01, (ratio, se)
    assert set(result.alarm_kind) == set(STATISTICS)  # each statistic takes its share
    shares = np.array([(result.alarm_kind == s).mean() for s in STATISTICS])
    np.testing.assert_allclose(shares, 0.25, atol=0.05)
    assert 1.0 / np.sum(1.0 / statistic_arls(detector.params_)) == pytest.approx(arl, rel=1e-4)


def test_arl_in_seconds():
    d = ChangeDetector(arl=60.0, sample_rate=100.0).fit(np.random.default_rng(0).normal(size=500))
    assert d.arl_samples_ == 6000.0
    np.testing.assert_allclose(d.threshold_, cusum_params(6000.0, location=d.location_,
                                                         scale=d.scale_).threshold)


# -- detection -------------------------------------------------------------------------------------
def _first_alarms(params, onset, shift, sd, trials, length, seed):
    """First alarm (index, kind) at or after `onset` in each trial of N(0,1) noise that turns into
    N(shift, sd^2) at `onset` (the state at the onset is whatever the noise left)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(trials):
        z = rng.normal(size=onset + length)
        z[onset:] = shift + sd * z[onset:]
        r = cusum(z, params)
        after = np.flatnonzero(r.alarm_index >= onset)
        out.append((r.alarm_index[after[0]] - onset, r.alarm_kind[after[0]]) if after.size else (None, None))
    return out


def test_a_one_sd_mean_shift_is_detected_within_the_expected_delay():
    params = cusum_params(10_000.0)
    delay = statistic_arls(params, shift=1.0)[0]  # mean_up alone, from 0: the expected delay
    assert delay == pytest.approx(siegmund_arl(params.threshold[0], 0.5, shift=1.0), rel=0.03)
    # renewal check: on N(1, 1), mean_up alarms every `delay` samples
    z = np.random.default_rng(3).normal(size=400_000) + 1.0
    r = cusum(z, only("mean_up", params.threshold[0]))
    mean, se = spacing(r.alarm_index)
    assert abs(mean - delay) < 3 * se + 0.01 * delay
    # the whole detector after a change at a known onset: detected, mostly by mean_up, no slower
    first = _first_alarms(params, 300, 1.0, 1.0, trials=300, length=int(20 * delay), seed=4)
    delays = np.array([d for d, _ in first], dtype=float)
    assert np.all(np.isfinite(delays))
    assert delays.mean() < delay + 3 * delays.std() / math.sqrt(delays.size)
    assert np.mean([k == "mean_up" for _, k in first]) > 0.8


def test_a_doubled_variance_is_detected():
    params = cusum_params(10_000.0)
    delay = statistic_arls(params, variance=2.0)[2]
    z = np.random.default_rng(5).normal(size=400_000) * math.sqrt(2.0)
    mean, se = spacing(cusum(z, only("variance_up", params.threshold[2])).alarm_index)
    assert abs(mean - delay) < 3 * se + 0.01 * delay
    first = _first_alarms(params, 300, 0.0, math.sqrt(2.0), trials=200, length=int(20 * delay), seed=6)
    delays = np.array([d for d, _ in first], dtype=float)
    assert np.all(np.isfinite(delays))
    assert delays.mean() < delay + 3 * delays.std() / math.sqrt(delays.size)
    assert delay < 0.02 * statistic_arls(params)[2]  # far sooner than a false alarm
    assert np.mean([k == "variance_up" for _, k in first]) > 0.8


def test_a_flat_line_raises_variance_down_after_h_over_k_down_samples():
    params = cusum_params(1000.0)
    k_down = math.log(2.0) / (2.0 - 1.0)
    r = cusum(np.zeros(200), params)
    first = int(r.alarm_index[0])
    assert first + 1 == math.floor(params.threshold[3] / k_down) + 1  # S_t = (t + 1) k_down > h
    assert r.alarm_kind[0] == "variance_down" and r.change_index[0] == 0
    assert set(r.alarm_kind) == {"variance_down"}


def test_change_index_estimates_the_onset():
    params = cusum_params(10_000.0)
    z = np.random.default_rng(7).normal(size=1000)
    z[600:] += 3.0
    r = cusum(z, params)
    j = np.flatnonzero(r.alarm_index >= 600)[0]
    assert r.alarm_kind[j] == "mean_up" and abs(int(r.change_index[j]) - 600) <= 3


def test_lost_samples_are_skipped():
    params = cusum_params(200.0)
    rng = np.random.default_rng(8)
    clean = rng.normal(size=3000) * 1.3
    lost = np.sort(rng.choice(4000, size=1000, replace=False))
    z = np.empty(4000)
    keep = np.setdiff1d(np.arange(4000), lost)
    z[keep] = clean
    z[lost] = rng.choice([np.nan, np.inf, -np.inf], size=lost.size)
    a, b = cusum(clean, params), cusum(z, params)
    np.testing.assert_allclose(b.statistics[keep], a.statistics, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(keep[a.alarm_index], b.alarm_index)
    np.testing.assert_array_equal(a.alarm_kind, b.alarm_kind)
    held = lost[lost > 0]
    over = b.statistics[held - 1] > params.threshold  # an alarm just before: restarted at 0
    np.testing.assert_allclose(b.statistics[held], np.where(over, 0.0, b.statistics[held - 1]), atol=1e-9)


# -- the pure functions and the class agree ----------------------------------------------------------
def test_cusum_equals_its_steps_and_continues_across_calls():
    params = cusum_params(100.0, drift=0.3, variance_ratio=1.5, location=1.0, scale=2.0)
    z = np.random.default_rng(9).normal(1.0, 2.4, size=2000)
    z[::53] = np.nan
    state, stats, events = cusum_init(), [], []
    for i, v in enumerate(z):
        state, alarms = cusum_step(state, v, params)
        events += [(i, a) for a in alarms]
        stats.append(state.statistics)
    batch = cusum(z, params)
    assert events == list(zip(batch.alarm_index.tolist(), batch.alarm_kind.tolist()))
    assert len(events) > 20
    after = np.where(batch.alarms[:, None] & (batch.statistics > params.threshold), 0.0, batch.statistics)
    np.testing.assert_allclose(np.array(stats), after, atol=1e-9)
    np.testing.assert_allclose(state.statistics, batch.state.statistics, atol=1e-9)
    np.testing.assert_array_equal(state.run_length, batch.state.run_length)
    first = cusum(z[:777], params)
    second = cusum(z[777:], params, first.state)
    np.testing.assert_array_equal(np.concatenate([first.alarm_index, second.alarm_index + 777]),
                                  batch.alarm_index)
    np.testing.assert_allclose(second.statistics, batch.statistics[777:], atol=1e-9)


def test_detector_update_run_and_reset():
    rng = np.random.default_rng(10)
    d = ChangeDetector(arl=100_000.0).fit(rng.normal(5.0, 2.0, size=4000))
    assert d.location_ == pytest.approx(5.0, abs=0.1) and d.scale_ == pytest.approx(2.0, rel=0.05)
    z = rng.normal(5.0, 2.0, size=1500)
    z[800:] += 4.0  # a 2 sd shift
    events, changes = [], []
    for i, v in enumerate(z):
        alarms = d.update(v)
        events += [(i, a) for a in alarms]
        changes += [d.last_change_] if alarms else []
    assert events and events[0][0] >= 800 and abs(changes[0] - 800) < 10  # the first alarm dates the shift
    assert d.n_samples_ == 1500 and d.last_change_ == changes[-1] > 1000  # the shift stays: alarms go on
    stepped = d.state_
    d.reset()
    assert d.n_samples_ == 0 and d.last_change_ is None
    np.testing.assert_array_equal(d.state_.statistics, np.zeros(4))
    r = d.run(z)
    assert list(zip(r.alarm_index.tolist(), r.alarm_kind.tolist())) == events
    np.testing.assert_allclose(d.state_.statistics, stepped.statistics, atol=1e-9)
    assert d.n_samples_ == 1500
    with pytest.raises(ValueError, match="not fitted"):
        ChangeDetector().update(0.0)


def test_statistics_can_be_switched_off():
    d = ChangeDetector(arl=300.0, statistics=("mean_up",)).fit(np.random.default_rng(0).normal(size=100))
    assert np.isinf(d.threshold_[1:]).all()
    assert d.threshold_[0] == pytest.approx(markov_threshold(300.0, _gaussian_cdfs(0.5, 2.0)[0]))
    r = d.run(np.full(500, -10.0))  # far below: only mean_down could see it
    assert r.alarm_index.size == 0


def test_empirical_calibration_keeps_the_rate_on_heavy_tailed_residuals():
    rng = np.random.default_rng(12)
    train, test = rng.standard_t(4, size=40_000), rng.standard_t(4, size=1_500_000)
    arl = 1000.0
    ratios = {}
    for calibration in ("gaussian", "empirical"):
        d = ChangeDetector(arl=arl, calibration=calibration).fit(train)
        ratios[calibration] = d.run(test).alarm_index.size * arl / test.size
    assert ratios["gaussian"] > 2.0  # the Gaussian thresholds are far too low for t(4) tails
    assert 0.8 < ratios["empirical"] < 1.25


# -- arguments ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    (dict(arl=0.0), "arl"), (dict(arl=float("nan")), "arl"), (dict(arl=0.5), "arl must exceed"),
    (dict(drift=-1.0), "drift"), (dict(variance_ratio=1.0), "variance_ratio"),
    (dict(statistics=()), "statistics"), (dict(statistics=("mean_up", "mean_up")), "statistics"),
    (dict(statistics=("skew",)), "statistics"), (dict(calibration="magic"), "calibration"),
    (dict(sample_rate=0.0), "sample_rate"), (dict(states=1), "states"),
])
def test_detector_arguments_are_checked(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ChangeDetector(**kwargs).fit(np.random.default_rng(0).normal(size=100))


def test_other_arguments_are_checked():
    with pytest.raises(ValueError, match="at least 10"):
        ChangeDetector().fit([1.0, np.nan, 2.0])
    with pytest.raises(ValueError, match="constant"):
        ChangeDetector().fit(np.ones(50))
    with pytest.raises(ValueError, match="shape"):
        ChangeDetector().fit(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="params.threshold"):
        cusum(np.zeros(3), CusumParams(np.array([1.0, 1.0, 0.0, 1.0])))
    with pytest.raises(ValueError, match="params must be"):
        cusum(np.zeros(3), {"threshold": 1.0})
    with pytest.raises(ValueError, match="state"):
        cusum_step(CusumState(np.array([-1.0, 0, 0, 0]), np.zeros(4, int)), 0.0, cusum_params(100.0))
    with pytest.raises(ValueError, match="one stream"):
        cusum(np.zeros((5, 2)), cusum_params(100.0))
    with pytest.raises(ValueError, match="sides"):
        cusum_threshold(100.0, sides=3)
    with pytest.raises(ValueError, match="arl must exceed"):
        cusum_threshold(1.0)
    with pytest.raises(ValueError, match="threshold"):
        siegmund_arl(-1.0)
    with pytest.raises(ValueError, match="training"):
        cusum_params(100.0, training=[1.0, 2.0])
    assert markov_arl(1.0, lambda x: np.ones_like(x)) == math.inf  # never a positive increment
