"""Hall sensor and ADC quantisation (the fault model: test_faults.py)."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.physics import HallSensor, quantise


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
