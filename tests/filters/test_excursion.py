"""ExcursionDetector: per-tail gates on excursions from a running baseline."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from terrainest.filters import ExcursionDetector


def _bump(n: int, start: int, amplitude: np.ndarray, fs: float = 100.0, tau: float = 0.05,
          freq: float = 10.0) -> np.ndarray:
    s = np.arange(n - start) / fs
    shape = np.exp(-s / tau) * np.cos(2 * np.pi * freq * s)
    out = np.zeros((n, amplitude.size))
    out[start:] = shape[:, None] * amplitude[None, :]
    return out


def test_white_noise_gate_is_the_normal_quantile_and_false_alarms_match_alpha():
    rng = np.random.default_rng(0)
    train = rng.normal(size=(80_000, 2))
    det = ExcursionDetector(gate_alpha=1e-3, min_gate=0.1, hold_before=0, hold_after=0).fit(train)
    z = stats.norm.ppf(1 - 1e-3)
    np.testing.assert_allclose(det.upper_gate_, z, rtol=0.05)
    np.testing.assert_allclose(det.lower_gate_, z, rtol=0.05)
    test = rng.normal(size=(80_000, 2))
    e = det.excursions(test)
    for tail in (e > det.upper_gate_, -e > det.lower_gate_):
        rate = tail.mean(axis=0)
        assert np.all(np.abs(rate - 1e-3) < 4 * np.sqrt(1e-3 / test.shape[0]) + 2e-4)


def test_one_sided_spikes_widen_only_their_own_tail_and_bumps_are_still_found():
    rng = np.random.default_rng(1)
    n = 60_000
    base = rng.normal(scale=0.05, size=(n, 3))
    spikes = (rng.random((n, 1)) < 0.01) * rng.uniform(1.0, 3.0, size=(n, 1))  # upward only
    train = base + spikes
    det = ExcursionDetector().fit(train)
    assert np.all(det.upper_gate_ > 3 * det.lower_gate_)  # the heavy tail's gate is wide
    test = rng.normal(scale=0.05, size=(n, 3)) + (rng.random((n, 1)) < 0.01) * 2.0
    starts = np.arange(1000, n - 1000, 3000)
    bumped = test.copy()
    for a in starts:  # both-way shakes, as large as the spikes
        bumped += _bump(n, a, np.array([1.0, -1.0, 1.0]))[:, :3] * (np.arange(n) < a + 40)[:, None]
    flags = det.flags(bumped)
    found = np.mean([flags[a:a + 20].any() for a in starts])
    assert found >= 0.95
    # a symmetric gate as wide as the spikes' tail would miss them: check the detector's
    # advantage is real by comparing with the upper gate applied to both tails
    e = det.excursions(bumped)
    symmetric = (np.abs(e) > det.upper_gate_).any(axis=1)
    assert np.mean([symmetric[a:a + 20].any() for a in starts]) < found
    assert det.flags(test).mean() < 0.05  # clean signal: few time steps cut


def test_flags_extend_around_each_excursion_and_nan_is_never_flagged_by_itself():
    rng = np.random.default_rng(2)
    det = ExcursionDetector(hold_before=3, hold_after=7).fit(rng.normal(size=(20_000, 1)))
    y = np.zeros((1000, 1)) + rng.normal(scale=0.01, size=(1000, 1))
    y[500] = 50.0
    y[100:150] = np.nan
    f = det.flags(y)
    assert f[497:508].all() and not f[490:495].any() and not f[510:520].any()
    assert not f[100:150].any()


def test_errors_say_what_is_wrong():
    det = ExcursionDetector()
    with pytest.raises(ValueError, match="not fitted"):
        det.flags(np.zeros((10, 1)))
    with pytest.raises(ValueError, match="gate_alpha"):
        ExcursionDetector(gate_alpha=0.7).fit(np.zeros((100, 1)))
    with pytest.raises(ValueError, match="baseline_length"):
        ExcursionDetector(baseline_length=1).fit(np.zeros((100, 1)))
    rng = np.random.default_rng(3)
    det.fit(rng.normal(size=(500, 2)))
    with pytest.raises(ValueError, match="2"):
        det.flags(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="infinite"):
        det.flags(np.full((10, 2), np.inf))
    with pytest.raises(ValueError, match="fewer than 10"):
        ExcursionDetector().fit(np.full((100, 1), np.nan))


def test_quantised_quiet_signal_does_not_divide_by_zero():
    y = np.round(np.random.default_rng(4).normal(scale=0.3, size=(5000, 1)))  # mostly exactly 0
    det = ExcursionDetector().fit(y)
    assert np.all(np.isfinite(det.upper_gate_)) and np.all(det.scale_floor_ > 0)
    assert det.flags(y).mean() < 0.2


def test_running_median_agrees_with_scipy_median_filter():
    from scipy.ndimage import median_filter

    from terrainest.filters.excursion import _running_median

    rng = np.random.default_rng(5)
    x = np.cumsum(rng.normal(size=(3000, 2)), axis=0) * 0.01 + rng.normal(size=(3000, 2))
    ref = median_filter(x, size=(201, 1), mode="nearest")
    got = _running_median(x, 201)
    at = np.arange(0, 3000, 10)
    np.testing.assert_allclose(got[at], ref[at], atol=1e-12)  # exact at the evaluation points
    inner = slice(100, -100)  # away from the padded ends, where the median moves fastest
    # between them within the running median's own sampling error (1.25 sd / sqrt(201) = 0.09 sd)
    assert np.max(np.abs(got - ref)[inner]) < 0.2 * np.std(x)
    short = x[:7]
    np.testing.assert_allclose(_running_median(short, 201), median_filter(short, size=(201, 1), mode="nearest"))


def test_flags_batch_equals_flags_of_every_block():
    rng = np.random.default_rng(8)
    y = rng.normal(size=(4000, 3))
    det = ExcursionDetector().fit(y[:2000])
    y[2500:2504] += 30.0
    y[3000:3100, 1] = np.nan
    starts = np.arange(2000, 3400, 41)
    blocks = np.stack([y[s:s + 600] for s in starts])
    batch = det.flags_batch(blocks)
    assert batch.shape == (starts.size, 600) and batch.any()
    for i, s in enumerate(starts):
        # the gate's hits extended hold_before back and hold_after forward, clipped to the block
        e = det.excursions(y[s:s + 600])
        with np.errstate(invalid="ignore"):
            hits = np.flatnonzero(((e > det.upper_gate_) | (-e > det.lower_gate_)).any(axis=1))
        ref = np.zeros(600, dtype=bool)
        for d in range(-det.hold_before, det.hold_after + 1):
            ref[np.clip(hits + d, 0, 599)] = True
        np.testing.assert_array_equal(batch[i], ref)
    with pytest.raises(ValueError, match="blocks must have shape"):
        det.flags_batch(y[:600])


def test_flags_of_blocks_shorter_than_the_hold_extend_to_the_block_edges():
    rng = np.random.default_rng(9)
    det = ExcursionDetector(baseline_length=5).fit(rng.normal(size=(500, 1)))
    for n in range(1, 12):
        y = rng.normal(size=(n, 1))
        y[n // 2] += 1e3  # one clear hit
        e = det.excursions(y)
        with np.errstate(invalid="ignore"):
            hits = np.flatnonzero(((e > det.upper_gate_) | (-e > det.lower_gate_)).any(axis=1))
        ref = np.zeros(n, dtype=bool)
        for d in range(-det.hold_before, det.hold_after + 1):
            ref[np.clip(hits + d, 0, n - 1)] = True
        np.testing.assert_array_equal(det.flags(y), ref)


def test_running_median_needs_an_odd_size():
    from terrainest.filters.excursion import _running_median
    with pytest.raises(ValueError, match="odd"):
        _running_median(np.zeros((50, 2)), 20)


def test_flags_over_a_span_equal_the_whole_block_flags_there_to_the_bit():
    """`flags_batch(span=...)` evaluates only the medians the span needs: inside it the flags
    are those of the whole block (lost samples, held runs and bumps included), outside False."""
    rng = np.random.default_rng(3)
    det = ExcursionDetector().fit([rng.standard_normal((3000, 3))])
    for trial in range(60):
        n, m = int(rng.integers(30, 800)), int(rng.integers(1, 4))
        Y = rng.standard_normal((m, n, 3)) * rng.uniform(0.5, 3.0)
        Y[:, rng.integers(0, n, 5), rng.integers(0, 3)] += 20.0
        if trial % 3 == 0:
            a = int(rng.integers(0, n))
            Y[:, a:a + int(rng.integers(1, 40)), :] = np.nan
        if trial % 4 == 0:
            Y[:, :int(rng.integers(1, n)), 1] = np.nan
        lo = int(rng.integers(0, n))
        hi = int(rng.integers(lo + 1, n + 1))
        whole, part = det.flags_batch(Y), det.flags_batch(Y, span=(lo, hi))
        np.testing.assert_array_equal(part[:, lo:hi], whole[:, lo:hi])
        assert not part[:, :lo].any() and not part[:, hi:].any()
    with pytest.raises(ValueError, match="span must satisfy"):
        det.flags_batch(Y, span=(5, 5))


def test_a_span_s_flags_look_back_no_further_than_lead_in():
    """Blocks that begin `lead_in` samples before a span, or any whole number of strides
    earlier, give the span the same flags (the front end's lead-in is not a knob)."""
    rng = np.random.default_rng(4)
    det = ExcursionDetector().fit([rng.standard_normal((3000, 2))])
    lead, length, ahead = det.lead_in, 150, det.baseline_length // 2
    assert lead % (det.baseline_length // 20) == 0 and lead >= det.baseline_length
    x = rng.standard_normal((4000, 2))
    x[rng.integers(0, 4000, 40), 0] += 15.0
    for start in range(1500, 2500, 75):
        want = None
        for extra in (0, 10, 150, 600):
            a = start - lead - extra
            block = x[a:start + length + ahead][None]
            got = det.flags_batch(block, span=(lead + extra, lead + extra + length))
            got = got[0, lead + extra:lead + extra + length]
            if want is None:
                want = got
            np.testing.assert_array_equal(got, want)


def _aligned_block_flags(det, x, lo, hi):
    """The flags of samples ``lo..hi-1`` of stream `x` (n, c) from a block cut as the front
    end cuts it in streaming: from a multiple of `stride` at least `lead_in` before `lo` to
    `look_ahead` after `hi` (or the stream's end), the last valid samples before it carried."""
    s = det.stride
    b0 = max(0, ((lo - det.lead_in) // s) * s)
    b1 = min(x.shape[0], hi + det.look_ahead)
    before = np.full(x.shape[1], np.nan)
    for j in range(x.shape[1]):
        ok = np.flatnonzero(np.isfinite(x[:b0, j]))
        if ok.size:
            before[j] = x[ok[-1], j]
    got = det.flags_batch(x[b0:b1][None], span=(lo - b0, hi - b0), before=before[None])
    return got[0, lo - b0:hi - b0]


def test_an_aligned_block_gives_a_span_the_flags_of_one_pass_over_the_stream():
    """A block from a multiple of `stride` at least `lead_in` samples before a span to
    `look_ahead` samples after it, with the stream's last valid samples before it, gives the
    span the flags of `flags` over the whole stream, to the bit: at the stream's ends, inside
    long dropouts and held runs, and at other baseline lengths (so streaming equals one pass)."""
    rng = np.random.default_rng(5)
    for baseline, hold in ((201, (5, 25)), (61, (0, 3)), (9, (2, 0))):
        det = ExcursionDetector(baseline_length=baseline, hold_before=hold[0],
                                hold_after=hold[1]).fit([rng.standard_normal((3000, 2))])
        for trial in range(25):
            n = int(rng.integers(40, 3000))
            x = rng.standard_normal((n, 2)) * rng.uniform(0.5, 2.0)
            x[rng.integers(0, n, 10), rng.integers(0, 2)] += 25.0
            if trial % 2 == 0:  # a long dropout of one channel, a short one of both
                a = int(rng.integers(0, n))
                x[a:a + int(rng.integers(1, 900)), 1] = np.nan
                b = int(rng.integers(0, n))
                x[b:b + 30] = np.nan
            if trial % 5 == 0:
                x[:int(rng.integers(1, n)), 0] = np.nan  # a channel that starts late
            whole = det.flags(x)
            for _ in range(6):
                lo = int(rng.integers(0, n))
                hi = int(rng.integers(lo + 1, min(n, lo + 300) + 1))
                np.testing.assert_array_equal(_aligned_block_flags(det, x, lo, hi), whole[lo:hi])
    with pytest.raises(ValueError, match="before must have shape"):
        det.flags_batch(x[None], before=np.zeros(3))
