"""Property-based fuzzing of `TerrainEstimator.run` and `.step`.

The estimator is fitted once per module with fast spectral sensors on small synthetic
recordings. Whatever course it is given (any amplitude, lost stretches, stuck channels, other
start times), every posterior is a distribution over its hypotheses; bad input (wrong channels,
rates, shapes, infinities, unknown sensors) is refused with a ValueError/TypeError that says what
was wrong, and a refused call leaves the estimator's state alone. Bounded, derandomised.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fuzzing import fuzz_examples, fuzz_settings
from terrainest import Recording, SpectralFeatureClassifier, TerrainEstimator
from terrainest.filters import stationary_distribution
from terrainest.physics.sensors import inject_faults

FUZZ = fuzz_settings(30)

TERRAINS = ("floor", "sand", "grass")
RATES = {"imu": 50.0, "motor": 100.0}
CHANNELS = {"imu": ("ax", "ay"), "motor": ("current",)}


def synthetic(sensor: str, labels_per_second: list[str], seed: int, t0: float = 0.0) -> Recording:
    """A recording whose spectrum and level depend on the terrain of each second."""
    fs = RATES[sensor]
    rng = np.random.default_rng(seed)
    n = int(len(labels_per_second) * fs)
    t = t0 + np.arange(n) / fs
    labels = np.repeat(labels_per_second, int(fs))
    k = np.array([TERRAINS.index(v) for v in labels])
    freq = np.array([3.0, 7.0, 12.0])[k]
    c = len(CHANNELS[sensor])
    sig = np.sin(2 * np.pi * freq * t)[:, None] * (1.0 + 0.5 * k)[:, None] + 0.3 * k[:, None]
    sig = sig + (0.2 + 0.2 * k)[:, None] * rng.normal(size=(n, c))
    return Recording(t, sig[:, :c], CHANNELS[sensor], labels, sample_rate=fs)


@pytest.fixture(scope="module")
def est():
    train = {s: [synthetic(s, [name] * 30, seed=10 * j + i) for j, name in enumerate(TERRAINS)]
             for i, s in enumerate(RATES)}
    sensors = {s: SpectralFeatureClassifier(n_bands=6) for s in RATES}
    # a switch to "new" twice as likely as to one given known terrain: the filter's prior is
    # then not uniform, which the test of a completely lost course tells apart
    return TerrainEstimator(sensors=sensors, auto_label=False, new_entry_weight=2.0,
                            random_state=0).fit(train)


def course(seed: int, seconds: int = 12, t0: float = 0.0) -> dict[str, Recording]:
    rng = np.random.default_rng(seed)
    labels = [TERRAINS[int(i)] for i in np.repeat(rng.integers(0, 3, size=seconds // 4 + 1), 4)[:seconds]]
    return {s: synthetic(s, labels, seed=100 + seed + i, t0=t0) for i, s in enumerate(RATES)}


def assert_trace_valid(est, trace, n_windows=None):
    H = len(est.hypotheses)
    assert trace.probs.shape[1] == H
    if n_windows is not None:
        assert trace.probs.shape[0] == n_windows
    assert np.all(np.isfinite(trace.probs)) and np.all(trace.probs >= 0)
    np.testing.assert_allclose(trace.probs.sum(axis=1), 1.0, atol=1e-9)
    assert set(trace.map.tolist()) <= set(est.hypotheses) | {""}  # "": not informed
    assert np.all(np.diff(trace.t) > 0)
    for s, sp in trace.sensor_probs.items():
        ok = ~np.isnan(sp).all(axis=1)
        assert np.all(np.isfinite(sp[ok])) and np.allclose(sp[ok].sum(axis=1), 1.0)
        assert np.all((trace.reliability[s] >= 0) & (trace.reliability[s] <= 1 + 1e-12))


def test_clean_course_is_recognised(est):
    trace = est.run(course(0, seconds=24))
    assert_trace_valid(est, trace)
    assert trace.accuracy(settle=3.0) > 0.8


@FUZZ
@given(seed=st.integers(0, 10_000), scale_exp=st.integers(-20, 20), offset=st.floats(-1e3, 1e3),
       dropout=st.floats(0.0, 0.9), stuck=st.floats(0.0, 0.5), which=st.sampled_from(
           [("imu", "motor"), ("imu",), ("motor",)]), t0=st.floats(-100.0, 1e4))
def test_run_on_any_course_gives_distributions(est, seed, scale_exp, offset, dropout, stuck, which, t0):
    recs = course(seed % 50, t0=t0)
    recs = {s: inject_faults(r.replace(signals=r.signals * 10.0 ** scale_exp + offset),
                             dropout=dropout, stuck=stuck, random_state=seed)
            for s, r in recs.items() if s in which}
    trace = est.run(recs)
    assert_trace_valid(est, trace)
    assert trace.probs.shape[0] >= 6  # 12 s of 1.5 s windows
    assert set(trace.sensor_probs) == set(which)


def test_run_on_a_completely_lost_course_predicts_only(est):
    recs = {s: r.replace(signals=np.full_like(r.signals, np.nan)) for s, r in course(1).items()}
    trace = est.run(recs)
    assert_trace_valid(est, trace)
    for s in recs:
        assert np.all(trace.reliability[s] == 0)
    # no information at all: the belief stays at the filter's prior, the terrain process's
    # stationary law (not uniform: a switch goes to "new" `new_entry_weight` times as often as
    # to one given known terrain)
    from terrainest.session import Session

    prior = stationary_distribution(Session(est).filter.params.transition)
    assert est.new_entry_weight != 1.0
    assert (prior[-1] > prior[0]) == (est.new_entry_weight > 1.0)
    np.testing.assert_allclose(trace.probs, np.broadcast_to(prior, trace.probs.shape), atol=1e-9)


@FUZZ
@given(problem=st.sampled_from(["channels", "rate", "sensor", "type", "empty", "mapping", "short"]),
       seed=st.integers(0, 20))
def test_run_refuses_bad_input(est, problem, seed):
    recs = course(seed)
    imu = recs["imu"]
    if problem == "channels":
        bad = {"imu": imu.replace(signals=imu.signals[:, ::-1], channels=("ay", "ax"))}
        exc, match = ValueError, "fitted on channels"
    elif problem == "rate":
        bad = {"imu": imu.replace(sample_rate=49.0)}
        exc, match = ValueError, "resample"
    elif problem == "sensor":
        bad = {**recs, "lidar": imu}
        exc, match = ValueError, "no measurement model for sensors"
    elif problem == "type":
        bad = {"imu": imu.signals}
        exc, match = TypeError, "must be a Recording"
    elif problem == "empty":
        bad = {}
        exc, match = ValueError, "dict of sensor name"
    elif problem == "mapping":
        bad = [imu]
        exc, match = ValueError, "dict of sensor name"
    else:
        bad = {"imu": imu.between(0.0, 0.5)}
        exc, match = ValueError, "window|shorter|cover"
    with pytest.raises(exc, match=match):
        est.run(bad)


def test_unfitted_estimator_says_so():
    with pytest.raises(ValueError, match="not fitted"):
        TerrainEstimator().run(course(0))
    with pytest.raises(ValueError, match="not fitted"):
        TerrainEstimator().step({"imu": np.zeros((10, 2))})


@pytest.mark.parametrize("param, value", [("window", 0.0), ("window", math.nan), ("hop", -1.0),
                                          ("floor", 1.0), ("floor", 0.0), ("expected_duration", math.inf),
                                          ("min_new_windows", 0), ("n_folds", 1), ("max_per_class", 2.5)])
def test_absurd_estimator_parameters_are_refused(param, value):
    train = {"imu": [synthetic("imu", [name] * 4, seed=j) for j, name in enumerate(TERRAINS)]}
    est = TerrainEstimator(sensors={"imu": SpectralFeatureClassifier(n_bands=6)}, **{param: value})
    with pytest.raises(ValueError, match=param):
        est.fit(train)


def _chunks(recs, sizes_s):
    """Split time-aligned recordings into chunks of the given durations (s)."""
    out, start = [], 0.0
    for d in sizes_s:
        out.append({s: r.signals[int(round(start * r.sample_rate)):int(round((start + d) * r.sample_rate))]
                    for s, r in recs.items()})
        start += d
    return out


def _check_row(est, res):
    p = np.asarray(res["posterior"])
    assert p.shape == (len(est.hypotheses),)
    assert np.all(np.isfinite(p)) and np.all(p >= 0) and abs(p.sum() - 1) < 1e-9
    assert res["map"] in est.hypotheses + ("",)


@settings(FUZZ, max_examples=fuzz_examples(15))
@given(seed=st.integers(0, 50), sizes=st.lists(st.sampled_from([0.02, 0.1, 0.5, 1.0, 1.5, 3.0]),
                                                min_size=1, max_size=12),
       lost=st.booleans())
def test_step_streams_valid_posteriors(est, seed, sizes, lost):
    recs = course(seed)
    if lost:
        recs = {s: inject_faults(r, dropout=0.3, random_state=seed) for s, r in recs.items()}
    est.reset()
    windows, delivered = 0, 0
    for chunk in _chunks(recs, sizes):
        delivered += chunk["imu"].shape[0]
        for res in est.step(chunk):
            windows += 1
            _check_row(est, res)
    for res in est.finish():  # the windows waiting for the samples after them
        windows += 1
        _check_row(est, res)
    seconds = delivered / RATES["imu"]  # chunks past the end of the course are empty
    hop = est.hop_seconds  # default: half the 1.5 s window
    assert windows == (int((seconds - 1.5) / hop + 1e-9) + 1 if seconds >= 1.5 else 0)


@FUZZ
@given(problem=st.sampled_from(["shape", "ndim", "inf", "missing", "extra", "duration"]),
       m=st.integers(1, 80))
def test_step_refuses_bad_samples(est, problem, m):
    est.reset()
    good = {"imu": np.zeros((m, 2)), "motor": np.zeros((2 * m, 1))}
    if problem == "shape":
        bad, match = {**good, "imu": np.zeros((m, 3))}, r"samples\['imu'\] must have shape \(m, 2\)"
    elif problem == "ndim":
        bad, match = {**good, "imu": np.zeros((m, 2, 1))}, r"must have shape \(m, 2\)"
    elif problem == "inf":
        x = np.zeros((2 * m, 1))
        x[m // 2] = -math.inf
        bad, match = {**good, "motor": x}, "infinite"
    elif problem == "missing":
        bad, match = {"imu": good["imu"]}, "every fitted sensor"
    elif problem == "extra":
        bad, match = {**good, "lidar": np.zeros((m, 1))}, "every fitted sensor"
    else:
        bad, match = {**good, "motor": np.zeros((2 * m + 50, 1))}, "same stretch of time"
    with pytest.raises(ValueError, match=match):
        est.step(bad)


def test_a_refused_step_leaves_the_streams_alone(est):
    recs = course(3)
    first, second = _chunks(recs, [6.0, 6.0])
    est.reset()
    expected = [r["posterior"] for chunk in (first, second) for r in est.step(chunk)]
    est.reset()
    bad = {"imu": first["imu"], "motor": np.vstack([first["motor"][:-1], [[math.inf]]])}
    with pytest.raises(ValueError, match="infinite"):
        est.step(bad)
    got = [r["posterior"] for chunk in (first, second) for r in est.step(chunk)]
    assert len(got) == len(expected)
    for a, b in zip(got, expected):
        np.testing.assert_allclose(a, b, atol=1e-12)
