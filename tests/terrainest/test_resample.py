"""resample (linear, gaps stay lost, labels by nearest sample) and common_rate (one rate per sensor)."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest import Recording, read_csv
from terrainest.resample import MAX_SAMPLES, common_rate, resample


def rec(t, x, labels=None, **kw):
    x = np.asarray(x, dtype=float)
    return Recording(np.asarray(t, dtype=float), x.reshape(len(t), -1),
                     [f"c{k}" for k in range(x.reshape(len(t), -1).shape[1])], labels, **kw)


def test_linear_interpolation_by_hand():
    r = rec([0.0, 0.3, 0.4, 1.0], [[0.0, 10.0], [3.0, 7.0], [4.0, 6.0], [10.0, 0.0]])
    out = resample(r, 5.0)
    np.testing.assert_allclose(out.t, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
    np.testing.assert_allclose(out.signals[:, 0], [0.0, 2.0, 4.0, 6.0, 8.0, 10.0])
    np.testing.assert_allclose(out.signals[:, 1], 10.0 - out.signals[:, 0])
    assert out.sample_rate == 5.0 and out.channels == r.channels
    assert out.meta["resampled"] is True and out.meta["resampled_from"] == r.sample_rate


def test_labels_come_from_the_nearest_sample():
    r = rec([0.0, 1.0, 2.0], [0, 1, 2], ["a", "b", "c"])
    out = resample(r, 4.0)
    # 0.5 is a tie between a and b: the earlier wins; 0.75 is nearer to b
    assert out.labels.tolist() == ["a", "a", "a", "b", "b", "b", "b", "c", "c"]


def test_a_nan_sample_blanks_only_the_grid_times_that_need_it():
    r = rec(np.arange(6) * 0.1, [0, 1, np.nan, 3, 4, 5])
    out = resample(r, 20.0)  # grid every 0.05 s
    lost = np.isnan(out.signals[:, 0])
    assert out.t[lost] == pytest.approx([0.15, 0.2, 0.25])
    np.testing.assert_allclose(out.signals[~lost, 0], out.t[~lost] * 10)


def test_a_long_hole_in_the_time_stamps_stays_lost():
    t = np.r_[np.arange(10) * 0.1, 2.0 + np.arange(10) * 0.1]   # 1.1 s without rows
    r = rec(t, t * 2)
    out = resample(r, 10.0)
    lost = np.isnan(out.signals[:, 0])
    inside = (out.t > 0.9 + 1e-9) & (out.t < 2.0 - 1e-9)
    np.testing.assert_array_equal(lost, inside)
    np.testing.assert_allclose(out.signals[~lost, 0], out.t[~lost] * 2)
    # a larger max_gap bridges it
    assert not np.isnan(resample(r, 10.0, max_gap=2.0).signals).any()


def test_one_or_two_missing_rows_are_bridged_by_default():
    t = np.delete(np.arange(20) * 0.01, [5, 6])
    out = resample(rec(t, t), 100.0)
    assert not np.isnan(out.signals).any()
    np.testing.assert_allclose(out.signals[:, 0], out.t, atol=1e-12)


def test_samples_on_the_grid_are_kept_unchanged():
    t = 1234.5 + np.arange(50) * 0.01
    x = np.random.default_rng(0).normal(size=(50, 2))
    r = rec(t, x, sample_rate=100.0000000001)
    out = resample(r, 100.0)
    np.testing.assert_array_equal(out.signals, x)
    np.testing.assert_array_equal(out.t, t)
    assert out.sample_rate == 100.0


def test_irregular_stamps_onto_a_regular_grid():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.004, 0.006, 400))
    r = rec(t, np.sin(t))
    out = resample(r, 200.0)
    np.testing.assert_allclose(np.diff(out.t), 0.005, atol=1e-12)
    assert out.t[0] == t[0] and out.t[-1] <= t[-1]
    np.testing.assert_allclose(out.signals[:, 0], np.interp(out.t, t, np.sin(t)), atol=1e-12)


@pytest.mark.parametrize("kwargs, match", [
    ({"sample_rate": 0}, "sample_rate must be positive"),
    ({"sample_rate": "100"}, "sample_rate must be a number"),
    ({"sample_rate": np.nan}, "sample_rate"),
    ({"sample_rate": 100.0, "max_gap": -1}, "max_gap must be positive"),
    ({"sample_rate": MAX_SAMPLES * 1.0}, "samples"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        resample(rec([0.0, 1.0, 2.0], [0, 1, 2]), **kwargs)
    with pytest.raises(TypeError, match="Recording"):
        resample(np.zeros(3), 10.0)


# -- common_rate -------------------------------------------------------------------------------------
def at(rate, n=50):
    return rec(np.arange(n) / rate, np.zeros(n))


@pytest.mark.parametrize("rates, expected", [
    ([200.014, 200.034], 200.0),
    ([100.00000000000213, 100.0000000000199], 100.0),
    ([6.499999999998522, 6.500000000000023], 6.5),
    ([123.4, 123.5], 123.0),
    ([9.97, 10.04], 10.0),
    ([37.3], 37.0),
])
def test_common_rate_is_the_roundest_rate_within_tolerance(rates, expected):
    got = common_rate([at(r) for r in rates])
    assert got == expected
    assert all(abs(got - r) <= 0.01 * r for r in rates)


def test_common_rate_tolerance_zero_keeps_the_rate():
    assert common_rate([at(200.014)], tolerance=0.0) == pytest.approx(200.014, rel=1e-12)
    assert common_rate([at(200.014), at(200.034)], tolerance=1e-3) == 200.0


def test_common_rate_refuses_rates_too_far_apart_and_names_the_files():
    recs = {"a/imu_00.csv": at(100.0), "a/imu_01.csv": at(200.0)}
    with pytest.raises(ValueError, match=r"a/imu_00.csv at 100 Hz, a/imu_01.csv at 200 Hz.*resample"):
        common_rate(recs)
    many = [at(100.0 + k).replace(meta={"source": f"f{k}.csv"}) for k in range(10)]
    with pytest.raises(ValueError, match=r"f0.csv at 100 Hz.*\.\.\..*f9.csv at 109 Hz"):
        common_rate(many)


@pytest.mark.parametrize("bad", [-0.1, np.nan, np.inf, "0.1", True])
def test_common_rate_bad_tolerance(bad):
    with pytest.raises(ValueError, match="tolerance"):
        common_rate([at(100.0)], tolerance=bad)


def test_common_rate_needs_recordings():
    with pytest.raises(ValueError, match="at least one"):
        common_rate([])
    with pytest.raises(TypeError, match="Recordings"):
        common_rate([100.0])


def test_borealtc_motor_logs_share_6_5_hz(borealtc_dir):
    recs = [read_csv(p) for p in sorted((borealtc_dir / "ICE").glob("pro_*.csv"))]
    rate = common_rate(recs)
    assert rate == 6.5
    out = [resample(r, rate) for r in recs]
    assert {r.sample_rate for r in out} == {6.5}
    for a, b in zip(recs, out):
        np.testing.assert_allclose(b.signals, a.signals[: b.n_samples], rtol=0, atol=1e-9)
