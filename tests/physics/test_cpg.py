"""SO(2) CPG (terrainest.physics.cpg)."""

import math

import numpy as np
import pytest

from terrainest.physics import cpg


def test_so2_step_is_the_two_neuron_tanh_network():
    o = np.array([0.3, -0.2])
    mi = 0.1
    w12 = 0.18 + mi
    expected = np.tanh([1.4 * o[0] + w12 * o[1], 1.4 * o[1] - w12 * o[0]])
    np.testing.assert_allclose(cpg.so2_step(o, mi), expected, rtol=1e-15)


def test_limit_cycle_is_stable_and_bounded():
    out, mi_used = cpg.so2_run(2000, 0.21)
    assert np.all(np.abs(out) < 1)
    amp = np.max(np.abs(out[-500:, 0]))
    assert 0.8 < amp < 0.95
    assert np.all(mi_used == 0.21)
    # started near zero or not, the cycle settles to the same amplitude
    out2, _ = cpg.so2_run(2000, 0.21, initial=(0.01, 0.0))
    assert np.max(np.abs(out2[-500:, 0])) == pytest.approx(amp, rel=1e-3)


def test_period_is_longer_than_the_linear_estimate_and_falls_with_mi():
    periods = []
    for mi in (0.02, 0.1, 0.21, 0.3):
        phi = math.atan((0.18 + mi) / 1.4)
        linear = 2 * math.pi / phi / 27.0
        p = cpg.cpg_period(mi, 27.0)
        assert linear < p < 3.0 * linear
        periods.append(p)
    assert np.all(np.diff(periods) < 0)
    # seconds scale with the update rate
    assert cpg.cpg_period(0.21, 54.0) == pytest.approx(cpg.cpg_period(0.21, 27.0) / 2, rel=1e-12)


def test_period_matches_zero_crossings_of_a_long_run():
    mi = 0.21
    out, _ = cpg.so2_run(27 * 200, mi)
    x = out[:, 0]
    up = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    measured = (up[-1] - up[5]) / (len(up) - 6) / 27.0
    assert measured == pytest.approx(cpg.cpg_period(mi), rel=0.01)


def test_jitter_varies_the_cycles_reproducibly():
    a, mi_a = cpg.so2_run(3000, 0.21, mi_jitter=0.1, random_state=3)
    b, mi_b = cpg.so2_run(3000, 0.21, mi_jitter=0.1, random_state=3)
    c, _ = cpg.so2_run(3000, 0.21, mi_jitter=0.1, random_state=4)
    assert np.array_equal(a, b) and np.array_equal(mi_a, mi_b)
    assert not np.array_equal(a, c)
    assert len(np.unique(mi_a)) > 20
    assert np.std(mi_a) / 0.21 == pytest.approx(0.1, rel=0.35)


def test_swing_threshold_gives_the_duty_factor():
    for name in ("tetrapod", "tripod", "wave"):
        g = cpg.GAITS[name]
        thr = cpg.swing_threshold(g.mi, g.duty_factor)
        out, _ = cpg.so2_run(6000, g.mi)
        swing = np.mean(out[1000:, 0] > thr)
        assert swing == pytest.approx(1 - g.duty_factor, abs=0.02)


def test_bad_inputs():
    with pytest.raises(ValueError, match="mi"):
        cpg.cpg_period(float("nan"))
    with pytest.raises(ValueError, match="mi"):
        cpg.so2_run(10, -0.1)
    with pytest.raises(ValueError, match="n_steps"):
        cpg.so2_run(0, 0.1)
    with pytest.raises(ValueError, match="mi_jitter"):
        cpg.so2_run(10, 0.1, mi_jitter=2.0)
    with pytest.raises(ValueError, match="update_rate"):
        cpg.cpg_period(0.1, 0.0)
    with pytest.raises(ValueError, match="duty_factor"):
        cpg.swing_threshold(0.1, 1.0)
