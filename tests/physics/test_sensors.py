"""Hall sensor, ADC quantisation and the fault model."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest import Recording
from terrainest.physics import HallSensor, fault_mask, inject_faults, quantise


def test_hall_field_far_field_is_a_dipole():
    s = HallSensor()
    mu0 = 4e-7 * np.pi
    moment = s.remanence * np.pi * s.magnet_radius**2 * s.magnet_length / mu0
    z = np.array([0.2, 0.5])  # far from a 5 mm magnet; distance to its centre = z + L/2
    dipole = mu0 * moment / (2 * np.pi * (z + s.magnet_length / 2) ** 3)
    np.testing.assert_allclose(s.field(z), dipole, rtol=1e-3)


def test_hall_voltage_is_monotone_nonlinear_and_saturates():
    s = HallSensor()
    d = np.linspace(0.004, 0.03, 50)
    v = s.voltage(d)
    assert np.all(np.diff(v) <= 0)  # closer magnet -> higher voltage
    slope = -np.diff(v) / np.diff(d)
    assert slope[0] > 5 * slope[-1]  # strongly nonlinear
    assert s.voltage(0.0005) == pytest.approx(s.v_max)
    assert s.voltage(10.0) == pytest.approx(s.quiescent, abs=1e-6)
    with pytest.raises(ValueError, match="distance"):
        s.field(0.0)
    with pytest.raises(ValueError, match="sensitivity"):
        HallSensor(sensitivity=-1.0)


def test_hall_noise_is_seeded():
    s = HallSensor()
    a = s.voltage(np.full(1000, 0.01), rng=np.random.default_rng(3))
    b = s.voltage(np.full(1000, 0.01), rng=np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert np.std(a) == pytest.approx(s.noise_rms, rel=0.1)


def test_quantise():
    lsb = 5.0 / 1024
    x = np.array([-1.0, 0.0, lsb * 1.5, 2.5, 4.9999, 6.0, np.nan])
    q = quantise(x)
    np.testing.assert_allclose(q[:6], [0.0, 0.0, lsb, 512 * lsb, 1023 * lsb, 1023 * lsb])
    assert np.isnan(q[6])
    assert np.all(np.abs(quantise(np.linspace(0, 4.99, 101)) - np.linspace(0, 4.99, 101)) < lsb)
    with pytest.raises(ValueError, match="bits"):
        quantise(x, bits=0)
    with pytest.raises(ValueError, match="v_low < v_ref"):
        quantise(x, v_ref=0.0)


def clean(n=3000, c=2, seed=0):
    rng = np.random.default_rng(seed)
    return Recording(np.arange(n) / 100.0, rng.normal(size=(n, c)), ("a", "b"),
                     ["floor"] * n, sample_rate=100.0)


def test_dropout_fraction_gap_lengths_and_meta():
    rec = clean()
    out = inject_faults(rec, dropout=0.2, random_state=1)
    lost = np.isnan(out.signals).all(axis=1)
    assert lost.sum() == round(0.2 * rec.n_samples)
    assert np.array_equal(np.isnan(out.signals).any(axis=1), lost)  # every channel at once
    gaps = [f for f in out.meta["faults"] if f["kind"] == "dropout"]
    assert gaps
    assert np.array_equal(fault_mask(out, "dropout"), lost)
    lengths = np.array([g["stop"] - g["start"] for g in gaps])
    assert lengths.max() <= 2.0 + 1e-9  # two touching gaps at most 2 x 1 s
    np.testing.assert_array_equal(out.signals[~lost], rec.signals[~lost])
    assert out.meta["fault_config"][0]["dropout"] == 0.2
    assert np.isnan(rec.signals).sum() == 0  # input untouched


def test_bumps_are_impulsive_and_recorded():
    rec = clean(n=6000)
    out = inject_faults(rec, bumps=0.5, random_state=2)
    bumps = [f for f in out.meta["faults"] if f["kind"] == "bump"]
    assert 10 <= len(bumps) <= 60  # Poisson(30)
    mask = fault_mask(out, "bump")
    diff = np.abs(out.signals - rec.signals).max(axis=1)
    assert np.all(diff[~mask] == 0)
    assert diff[mask].max() > 3.0  # several standard deviations
    assert mask.mean() < 0.25


def test_faults_are_deterministic_and_compose():
    rec = clean()
    a = inject_faults(rec, dropout=0.1, bumps=0.3, random_state=5)
    b = inject_faults(rec, dropout=0.1, bumps=0.3, random_state=5)
    assert a == b
    c = inject_faults(rec, dropout=0.1, bumps=0.3, random_state=6)
    assert a != c
    twice = inject_faults(a, bumps=0.1, random_state=0)
    assert len(twice.meta["faults"]) >= len(a.meta["faults"])
    assert len(twice.meta["fault_config"]) == 2


@pytest.mark.parametrize("kwargs, match", [
    (dict(dropout=-0.1), "dropout"), (dict(dropout=0.95), "dropout"),
    (dict(dropout=float("nan")), "dropout"), (dict(bumps=-1), "bumps"),
    (dict(dropout_length=(0.0, 1.0)), "dropout_length"), (dict(random_state=-1), "random_state"),
])
def test_fault_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        inject_faults(clean(), **kwargs)
    with pytest.raises(TypeError):
        inject_faults(np.zeros((3, 2)))


# -- stuck, flat-lined and drifting channels ------------------------------------------------------
def test_stuck_channels_hold_their_last_value():
    rec = clean(n=4000, seed=1)
    out = inject_faults(rec, stuck=0.25, random_state=3)
    stuck = [f for f in out.meta["faults"] if f["kind"] == "stuck"]
    assert {f["channel"] for f in stuck} == {"a", "b"}
    for c, name in enumerate(rec.channels):
        mask = fault_mask(out, "stuck", channel=name)
        assert mask.sum() == round(0.25 * rec.n_samples)  # exact fraction per channel
        np.testing.assert_array_equal(out.signals[~mask, c], rec.signals[~mask, c])
        for f in (f for f in stuck if f["channel"] == name):
            idx = np.flatnonzero((rec.t >= f["start"]) & (rec.t < f["stop"]))
            held = rec.signals[idx[0] - 1, c] if idx[0] > 0 else rec.signals[0, c]
            assert np.all(out.signals[idx, c] == held)
            assert f["stop"] - f["start"] >= 0.2 - 1e-9  # runs of 0.2-2 s (touching runs merge)
    assert not np.array_equal(fault_mask(out, "stuck", channel="a"), fault_mask(out, "stuck", channel="b"))
    assert np.array_equal(fault_mask(out, "stuck"),
                          fault_mask(out, "stuck", channel="a") | fault_mask(out, "stuck", channel="b"))


def test_flatline_reads_a_rail_value():
    rec = clean(n=4000, seed=2)
    out = inject_faults(rec, flatline=0.3, random_state=4)
    runs = [f for f in out.meta["faults"] if f["kind"] == "flatline"]
    rails = {(name, float(rec.signals[:, c].min())) for c, name in enumerate(rec.channels)} | \
            {(name, float(rec.signals[:, c].max())) for c, name in enumerate(rec.channels)}
    assert {(f["channel"], f["value"]) for f in runs} <= rails
    assert len({f["value"] for f in runs}) >= 3  # both rails occur
    for c, name in enumerate(rec.channels):
        mask = fault_mask(out, "flatline", channel=name)
        assert mask.sum() == round(0.3 * rec.n_samples)
        assert np.all(np.isin(out.signals[mask, c], [rec.signals[:, c].min(), rec.signals[:, c].max()]))
        np.testing.assert_array_equal(out.signals[~mask, c], rec.signals[~mask, c])


def test_drift_is_a_linear_ramp_in_standard_deviations_per_minute():
    rec = clean(n=12000, seed=3)  # 120 s
    out = inject_faults(rec, drift=2.0, random_state=5)
    sd = rec.signals.std(axis=0)
    offset = out.signals - rec.signals
    for c, name in enumerate(rec.channels):
        slope = np.polyfit(rec.t, offset[:, c], 1)[0]
        assert abs(slope) == pytest.approx(2.0 * sd[c] / 60.0, rel=1e-9)
        assert abs(offset[6000, c]) == pytest.approx(2.0 * sd[c], rel=1e-9)  # after 60 s: 2 sd
        f = next(f for f in out.meta["faults"] if f["kind"] == "drift" and f["channel"] == name)
        assert f["rate"] == pytest.approx(slope, rel=1e-9)
    assert fault_mask(out, "drift").all()
    assert out.meta["fault_config"][0]["drift_sd_per_min"] == 2.0


def test_new_fault_kinds_do_not_move_dropout_or_bumps():
    rec = clean()
    base = inject_faults(rec, dropout=0.2, bumps=0.3, random_state=9)
    more = inject_faults(rec, dropout=0.2, bumps=0.3, stuck=0.1, flatline=0.1, drift=1.0, random_state=9)
    assert np.array_equal(fault_mask(base, "dropout"), fault_mask(more, "dropout"))
    assert np.array_equal(fault_mask(base, "bump"), fault_mask(more, "bump"))
    assert "stuck" not in base.meta["fault_config"][0]  # unchanged configuration record
    again = inject_faults(rec, dropout=0.2, bumps=0.3, stuck=0.1, flatline=0.1, drift=1.0, random_state=9)
    assert more == again
    assert {"stuck", "flatline", "drift"} <= {f["kind"] for f in more.meta["faults"]}


def test_stuck_on_a_single_sample_recording_and_nan_input():
    one = Recording([0.0], [[1.0, 2.0]], ("a", "b"), sample_rate=100.0)
    out = inject_faults(one, stuck=0.9, flatline=0.9, drift=5.0, random_state=0)
    assert np.all(np.isfinite(out.signals))
    gappy = inject_faults(clean(n=500), dropout=0.5, random_state=1)
    out = inject_faults(gappy, flatline=0.2, stuck=0.2, random_state=2)
    values = [f["value"] for f in out.meta["faults"] if f["kind"] == "flatline"]
    assert values and np.all(np.isfinite(values))  # rails ignore the lost samples
    lost = np.isnan(gappy.signals)
    changed = fault_mask(out, "flatline") | fault_mask(out, "stuck")
    assert np.array_equal(np.isnan(out.signals)[~changed], lost[~changed])


@pytest.mark.parametrize("kwargs, match", [
    (dict(stuck=-0.1), "stuck"), (dict(stuck=0.95), "stuck"), (dict(flatline=float("nan")), "flatline"),
    (dict(flatline=2), "flatline"), (dict(drift=-1.0), "drift"), (dict(drift=float("inf")), "drift"),
    (dict(stuck=0.1, stuck_length=(0.0, 1.0)), "stuck_length"),
    (dict(stuck=0.1, stuck_length=(2.0, 1.0)), "stuck_length"), (dict(stuck_length="ab"), "stuck_length"),
])
def test_new_fault_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        inject_faults(clean(), **kwargs)


def test_fault_mask_arguments():
    out = inject_faults(clean(), stuck=0.1, random_state=0)
    with pytest.raises(ValueError, match="kind must be one of"):
        fault_mask(out, "gremlin")
    with pytest.raises(ValueError, match="unknown channel"):
        fault_mask(out, "stuck", channel="zz")
    assert not fault_mask(out, "dropout").any()
