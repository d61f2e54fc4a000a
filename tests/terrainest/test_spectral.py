"""Spectral features and classifier; the BorealTC reader."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.borealtc import load_borealtc
from terrainest.models.spectral import SpectralFeatureClassifier, spectral_features


def test_band_power_finds_a_sine():
    fs, length = 100.0, 200
    t = np.arange(length) / fs
    X = np.stack([np.sin(2 * np.pi * 20.0 * t), np.sin(2 * np.pi * 5.0 * t)])[None]
    F = spectral_features(X, n_bands=10, correlations=False)
    bands = F[0, :20].reshape(2, 10)
    # 10 bands over 0..50 Hz: 20 Hz falls in band 3 (20-25 Hz) or its edge, 5 Hz in band 0/1
    assert np.argmax(bands[0]) in (3, 4)
    assert np.argmax(bands[1]) in (0, 1)
    assert F.shape == (1, 2 * 10 + 2 + 2)


def test_constant_and_nan_windows_are_finite():
    X = np.ones((2, 3, 50))
    X[1, 0, 10:20] = np.nan
    F = spectral_features(X)
    assert np.all(np.isfinite(F))
    with pytest.raises(ValueError, match="n_bands"):
        spectral_features(X, n_bands=0)


def test_classifier_separates_spectra_and_checks_input():
    rng = np.random.default_rng(0)
    t = np.arange(100) / 100.0
    X, y = [], []
    for k in range(120):
        f = 8.0 if k % 2 else 20.0
        X.append(np.sin(2 * np.pi * f * t + rng.uniform(0, 6)) + 0.5 * rng.normal(size=(2, 100)))
        y.append("a" if k % 2 else "b")
    X, y = np.array(X), np.array(y)
    clf = SpectralFeatureClassifier().fit(X[:80], y[:80])
    assert (clf.predict(X[80:]) == y[80:]).mean() > 0.95
    p = clf.predict_proba(X[80:])
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert clf.classes_.tolist() == ["a", "b"]
    np.testing.assert_allclose(clf.class_prior_, [0.5, 0.5])
    with pytest.raises(ValueError, match="channel"):
        clf.predict(X[:, :1])
    with pytest.raises(ValueError, match="not fitted"):
        SpectralFeatureClassifier().predict(X)
    with pytest.raises(ValueError, match="two terrains"):
        SpectralFeatureClassifier().fit(X[:10], np.array(["a"] * 10))


def test_borealtc_reader(borealtc_dir):
    runs = load_borealtc(borealtc_dir, classes=("ice",))
    imu_files = sorted((borealtc_dir / "ICE").glob("imu_*.csv"))
    assert len(runs) == len(imu_files) >= 10  # runs pair imu_XX with pro_XX
    for r in runs:
        assert r.imu.n_samples == r.pro.n_samples
        np.testing.assert_array_equal(r.imu.t, r.pro.t)
        assert r.imu.sample_rate == r.pro.sample_rate == 100.0
        assert set(r.imu.labels) == {"ice"}
        assert r.pro.channels == ("curL", "curR", "velL", "velR")
    with pytest.raises(ValueError, match="unknown BorealTC classes"):
        load_borealtc(borealtc_dir, classes=("lava",))


def test_borealtc_reader_bad_folder(tmp_path):
    with pytest.raises(ValueError, match="none of the BorealTC class folders"):
        load_borealtc(tmp_path)
