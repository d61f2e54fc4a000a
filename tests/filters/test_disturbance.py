"""DisturbanceObserver on synthetic AR(2)-plus-noise signals with known parameters.

Measured with the seeds below (3 channels, 6000 samples at 100 Hz, inject_faults bumps at
0.5 / s, amplitude 6 channel std): 30 of 30 bump events detected (event recall 1.0), 97 % of
the bump samples larger than 3 innovation std flagged; false-alarm rate on the clean samples of
the faulty stream 0 / 0 / 0 % per channel, on the clean stream 0.0 / 0.1 / 0.0 %; reliability
of clean 1.5 s windows 0.995 on average (minimum 0.8).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from terrainest import Recording
from terrainest.filters.disturbance import DisturbanceObserver
from terrainest.physics import fault_mask, inject_faults

# (a1, a2, process std, measurement std, mean) per channel
CHANNELS = [(1.6, -0.8, 0.05, 0.02, 2.5), (1.2, -0.6, 0.08, 0.03, 2.0), (0.5, 0.2, 0.1, 0.05, 1.0)]


def _ar_signal(n, rng):
    cols = []
    for a1, a2, qs, rs, mu in CHANNELS:
        s = lfilter([1.0], [1.0, -a1, -a2], rng.normal(scale=qs, size=n + 300))[300:]
        cols.append(mu + s + rng.normal(scale=rs, size=n))
    return np.column_stack(cols)


@pytest.fixture(scope="module")
def data():
    """The default (filterpy) observer fitted on clean signal, with training and test signal."""
    rng = np.random.default_rng(0)
    train, test = _ar_signal(6000, rng), _ar_signal(6000, rng)
    return DisturbanceObserver().fit(train), train, test


@pytest.fixture(scope="module")
def lean(data):
    """The same observer on the numpy engine (identical results, see the last test; faster)."""
    return DisturbanceObserver(engine="numpy").fit(data[1]), data[1], data[2]


def test_fit_recovers_the_signal_model(data):
    obs, _, _ = data
    a_true = np.array([[c[0], c[1]] for c in CHANNELS])
    np.testing.assert_allclose(obs.ar_coef_, a_true, atol=0.05)
    np.testing.assert_allclose(obs.process_var_, [c[2] ** 2 for c in CHANNELS], rtol=0.15)
    np.testing.assert_allclose(obs.measurement_var_, [c[3] ** 2 for c in CHANNELS], rtol=0.35)
    np.testing.assert_allclose(obs.mean_, [c[4] for c in CHANNELS], atol=0.05)
    assert obs.n_channels_ == 3
    np.testing.assert_allclose(obs.gate_, 15.137, rtol=0.15)  # chi2(1) 1 - 1e-4 quantile; Gaussian data


def test_bumps_detected_with_few_false_alarms(data):
    obs, _, test = data
    rec = Recording(np.arange(6000) / 100.0, test, ("a", "b", "c"), np.full(6000, "x"), sample_rate=100.0)
    faulty = inject_faults(rec, bumps=0.5, random_state=1)
    fl = obs.flags(faulty.signals)
    events = [f for f in faulty.meta["faults"] if f["kind"] == "bump"]
    assert len(events) >= 20
    hit = [fl.bump[int(round(f["start"] * 100)):int(round(f["stop"] * 100))].any() for f in events]
    assert np.mean(hit) >= 0.9
    clean = ~fault_mask(faulty, "bump")
    assert fl.bump[clean].mean(axis=0).max() <= 0.05
    assert not fl.lost.any() and not fl.stuck.any()
    # the big part of every bump (> 3 innovation std) is flagged
    big = np.abs(faulty.signals - test) > 3 * np.sqrt(obs.innovation_var_)
    assert fl.bump[big].mean() >= 0.9


def test_clean_windows_are_reliable(lean):
    obs, _, test = lean
    r = obs.window_reliability(test, 150)
    assert r.shape == (40,)
    assert r.mean() >= 0.97 and r.min() >= 0.7
    assert obs.flags(test).bump.mean() <= 0.005


def test_nan_runs_reduce_reliability_proportionally(lean):
    obs, _, test = lean
    y = test.copy()
    y[300:345] = np.nan  # window 2 (samples 300-449): 30 % lost on every channel
    y[600:750, 1] = np.nan  # window 4: one channel fully lost
    fl = obs.flags(y)
    assert fl.lost[300:345].all() and fl.lost.sum() == 45 * 3 + 150
    r = obs.window_reliability(y, 150)
    assert r[2] == pytest.approx(0.7, abs=0.04)
    assert r[4] == 0.0
    mean_obs = DisturbanceObserver(channel_reduce="mean", engine="numpy").fit(lean[1])
    assert mean_obs.window_reliability(y, 150)[4] == pytest.approx(2 / 3, abs=0.04)
    panel = np.stack([y[k * 150:(k + 1) * 150].T for k in range(6)])
    rp = obs.reliability(panel)
    assert rp[2] == pytest.approx(0.7, abs=0.04) and rp[4] == 0.0 and rp[0] >= 0.9
    assert np.all(np.isfinite(fl.disturbance))


def test_stuck_segment_is_flagged_and_learned_threshold(lean):
    obs, train, test = lean
    y = test.copy()
    y[1000:1060, 0] = y[1000, 0]  # stuck ADC on channel 0
    y[2000:2100, 2] = 0.0  # flat-lined
    fl = obs.flags(y)
    assert fl.stuck[1000:1060, 0].all() and fl.stuck[2000:2100, 2].all()
    assert fl.stuck.sum() == 160
    assert obs.window_reliability(y, 150, 50)[20] < 0.7
    # quantised training signal: repeated values are normal, so the threshold grows above them
    step = 0.1  # about 0.6 channel std: runs of up to 12 equal values in clean training signal
    q = DisturbanceObserver(engine="numpy").fit(np.round(train / step) * step)
    assert q.stuck_length_[0] > q.min_stuck_length
    assert not q.flags(np.round(test / step) * step).stuck.any()
    assert obs.flags(np.round(test / step) * step).stuck.any()  # the unquantised threshold would


def test_disturbance_estimate_tracks_a_slow_offset(lean):
    obs, _, test = lean
    ramp = np.clip((np.arange(6000) - 3000) / 500.0, 0.0, 1.0)[:, None] * 2.0 * obs.std_
    fl = obs.flags(test + ramp)
    np.testing.assert_allclose(fl.disturbance[-1000:].mean(axis=0) / obs.std_, 2.0, atol=0.2)
    np.testing.assert_allclose(fl.disturbance[1000:3000].mean(axis=0) / obs.std_, 0.0, atol=0.2)
    assert fl.bump.mean() <= 0.01


def test_a_channel_held_constant_in_every_run_at_different_levels_fits():
    """Wheel speeds driven at one speed per run: each run is predicted exactly by the AR model,
    yet the channel varies across runs; the observer fits and flags a step as a disturbance."""
    runs = [np.full((400, 1), level) for level in (0.2, 0.5, 0.8)]
    obs = DisturbanceObserver(ml_fit=False).fit(runs)
    assert np.isfinite(obs.process_var_).all() and (obs.process_var_ > 0).all()
    step = np.concatenate([np.full((300, 1), 0.5), np.full((300, 1), 0.9)])
    fl = obs.flags(step)
    assert not fl.bump[:290].any() and fl.bump[300:310].any()


def test_errors_and_determinism(data):
    obs, train, test = data
    with pytest.raises(ValueError, match="not fitted"):
        DisturbanceObserver().flags(test)
    with pytest.raises(ValueError, match="n_samples, 3"):
        obs.flags(test[:, :2])
    with pytest.raises(ValueError, match="gate_alpha"):
        DisturbanceObserver(gate_alpha=0.0).fit(train)
    with pytest.raises(ValueError, match="constant"):
        DisturbanceObserver().fit(np.ones((500, 1)))
    with pytest.raises(ValueError, match="window_length"):
        obs.window_reliability(test, 0)
    a, b = obs.flags(test[:1000]), obs.flags(test[:1000])
    np.testing.assert_array_equal(a.nis, b.nis)
    two = DisturbanceObserver().fit([train[:3000], train[3000:]])
    np.testing.assert_allclose(two.ar_coef_, obs.ar_coef_, atol=0.02)


def test_numpy_engine_equals_filterpy(data, lean):
    obs, train, test = data
    lean = lean[0]
    y = test[:2000].copy()
    y[500:520] += 5 * obs.std_
    y[800:830] = np.nan
    a, b = obs.flags(y), lean.flags(y)
    np.testing.assert_array_equal(a.bump, b.bump)
    np.testing.assert_allclose(a.nis, b.nis, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(a.disturbance, b.disturbance, rtol=1e-10, atol=1e-12)
    with pytest.raises(ValueError, match="engine"):
        DisturbanceObserver(engine="jax").fit(train)


@pytest.mark.slow
def test_real_borealtc_imu_false_alarms_and_bump_recall(borealtc_dir):
    """Real IMU logs (heavy-tailed): the learned gates keep false alarms rare, bumps are found."""
    from terrainest import read_csv

    terrains = sorted(p.name for p in borealtc_dir.iterdir() if (p / "imu_00.csv").exists())
    train = [read_csv(borealtc_dir / t / "imu_00.csv", terrain=t).signals for t in terrains]
    obs = DisturbanceObserver(engine="numpy").fit(train)
    assert np.all(obs.gate_ >= 15.1)
    events = hits = 0
    false_alarms = []
    for k, t in enumerate(terrains[:2]):
        rec = read_csv(borealtc_dir / t / "imu_05.csv", terrain=t)
        faulty = inject_faults(rec, bumps=0.5, random_state=k)
        fl = obs.flags(faulty.signals)
        for f in faulty.meta["faults"]:
            a, b = np.searchsorted(faulty.t, [f["start"], f["stop"]])
            events += 1
            hits += bool(fl.bump[a:b].any())
        false_alarms.append(fl.bump[~fault_mask(faulty, "bump")].any(axis=1).mean())
    assert events >= 20 and hits / events >= 0.9
    assert max(false_alarms) <= 0.01


def test_scalar_engine_equals_numpy_engine():
    rng = np.random.default_rng(11)
    y = np.zeros((5000, 2))
    e = rng.normal(size=(5000, 2))
    for t in range(2, 5000):
        y[t] = 1.2 * y[t - 1] - 0.5 * y[t - 2] + e[t]
    y[3000:3010] += 20.0
    y[4000:4030, 1] = np.nan
    out = {}
    for engine in ("numpy", "scalar"):
        obs = DisturbanceObserver(engine=engine).fit([y[:2500]])
        out[engine] = obs.flags(y)
    a, b = out["numpy"], out["scalar"]
    np.testing.assert_array_equal(a.bump, b.bump)
    np.testing.assert_array_equal(a.lost, b.lost)
    np.testing.assert_allclose(a.nis, b.nis, rtol=1e-10, atol=1e-10, equal_nan=True)
    np.testing.assert_allclose(a.disturbance, b.disturbance, rtol=1e-10, atol=1e-10)
    assert a.bump[3000:3010].all()


@pytest.mark.parametrize("engine", ["scalar", pytest.param("numpy", marks=pytest.mark.slow)])
def test_flags_batch_equals_flags_of_every_block(engine):  # numpy engine: 34 s, a slow test
    """Many blocks in one pass give exactly each block's own flags (bumps, gaps, stuck runs)."""
    rng = np.random.default_rng(12)
    n = 6000
    y = np.zeros((n, 3))
    e = rng.normal(size=(n, 3))
    for t in range(2, n):
        y[t] = 1.2 * y[t - 1] - 0.5 * y[t - 2] + e[t]
    obs = DisturbanceObserver(engine=engine).fit([y[:2500]])
    y[3000:3010] += 25.0
    y[3500:3560, 1] = np.nan
    y[4200:4300, 2] = y[4200, 2]  # stuck
    y[5000:5040, 0] += 8.0 * np.arange(40)  # a ramp the gate lets through after max_gated
    starts = np.arange(2600, n - 400, 37)
    blocks = np.stack([y[s:s + 400] for s in starts])
    batch = obs.flags_batch(blocks)
    for i, s in enumerate(starts):
        one = obs.flags(y[s:s + 400])
        for name in ("bump", "lost", "stuck"):
            np.testing.assert_array_equal(getattr(batch, name)[i], getattr(one, name))
        np.testing.assert_array_equal(batch.nis[i], one.nis)
        np.testing.assert_array_equal(batch.disturbance[i], one.disturbance)
    assert batch.bump.any() and batch.stuck.any() and batch.lost.any()
    # blocks that begin later (a recording starting inside the block)
    begin = (np.arange(starts.size) * 7) % 120
    late = obs.flags_batch(blocks, begin=begin)
    for i, s in enumerate(starts):
        one = obs.flags(y[s + begin[i]:s + 400])
        for name in one._fields:
            np.testing.assert_array_equal(getattr(late, name)[i, begin[i]:], getattr(one, name))
    with pytest.raises(ValueError, match="blocks must have shape"):
        obs.flags_batch(y[:400])
    with pytest.raises(ValueError, match="begin"):
        obs.flags_batch(blocks, begin=np.full(starts.size, 401))


def test_observers_run_together_give_each_observer_s_own_flags():
    """`flags_batch_joint` stacks several observers' rows in one pass: each job's flags equal
    that observer's own `flags_batch` exactly, whatever its constants, blocks, lengths and
    begins; an observer of another engine runs on its own."""
    from terrainest.filters.observer_batch import flags_batch_joint

    rng = np.random.default_rng(5)
    n = 5000
    y = lfilter([1.0], [1.0, -1.1, 0.4], rng.normal(size=(n, 2)), axis=0)  # AR(2)
    smooth = DisturbanceObserver(engine="scalar").fit([y[:2000]])
    rough = DisturbanceObserver(engine="scalar").fit([3.0 * y[:2000] + rng.normal(size=(2000, 2))])
    other = DisturbanceObserver(engine="numpy").fit([y[:2000]])
    y[3000:3008] += 30.0
    y[3300:3350, 0] = np.nan
    starts = np.arange(2200, n - 300, 53)
    blocks = np.stack([y[s:s + 300] for s in starts])
    begin = (np.arange(starts.size) * 11) % 90
    jobs = [(smooth, blocks, None), (rough, blocks[::2], begin[::2]), (other, blocks[:4], None),
            (smooth, blocks[1::3], begin[1::3]), (rough, blocks[:, :250], begin)]
    joint = flags_batch_joint(jobs)
    assert len(joint) == len(jobs)
    for (obs, b, beg), got in zip(jobs, joint):
        want = obs.flags_batch(b, begin=beg)
        for name in want._fields:
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
    assert joint[0].bump.any() and not np.array_equal(joint[0].nis[::2], joint[1].nis)
