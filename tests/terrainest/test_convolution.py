"""Random convolution features (MiniRocket's kernels) and their classifier."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.models.convolution import (KERNEL_TAPS, ConvolutionFeatureClassifier,
                                           convolution_features, fit_kernels)


def test_kernels_are_minirockets_84_zero_sum_kernels():
    assert KERNEL_TAPS.shape == (84, 3)
    assert len({tuple(t) for t in KERNEL_TAPS}) == 84
    weights = -np.ones((84, 9))
    for j, taps in enumerate(KERNEL_TAPS):
        weights[j, taps] = 2.0
    np.testing.assert_array_equal(weights.sum(axis=1), 0.0)


def _direct_output(z: np.ndarray, taps: np.ndarray, d: int) -> np.ndarray:
    """The kernel's output written as a plain correlation with zero padding."""
    w = -np.ones(9)
    w[taps] = 2.0
    length = z.size
    padded = np.concatenate([np.zeros(4 * d), z, np.zeros(4 * d)])
    return np.array([sum(w[k] * padded[t + k * d] for k in range(9)) for t in range(length)])


def test_features_are_shares_of_the_convolution_above_each_bias():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(5, 2, 40))
    kernels = fit_kernels(X, 84 * 3 * 2, np.random.default_rng(0))
    F = convolution_features(X, kernels)
    m, n_biases = kernels.biases.shape
    assert F.shape == (5, m * n_biases)
    assert np.all((F >= 0) & (F <= 1))
    Z = (X - kernels.center[None, :, None]) / kernels.scale[None, :, None]
    for p in (0, 17, m - 1):  # a few pairs, computed directly
        taps, d = KERNEL_TAPS[kernels.kernel[p]], int(kernels.dilation[p])
        for i in range(5):
            out = _direct_output(Z[i][kernels.channels[p]].sum(axis=0), taps, d)
            want = (out[:, None] > kernels.biases[p][None, :]).mean(axis=0)
            np.testing.assert_allclose(F[i, p * n_biases:(p + 1) * n_biases], want)


def test_dilations_fit_the_window_and_biases_come_from_training_outputs():
    rng = np.random.default_rng(2)
    long = fit_kernels(rng.normal(size=(10, 3, 150)), 2000, np.random.default_rng(0))
    assert long.dilation.max() * 8 + 1 <= 150
    assert np.unique(long.dilation).size <= 8
    short = fit_kernels(rng.normal(size=(10, 3, 9)), 2000, np.random.default_rng(0))
    assert set(short.dilation.tolist()) == {1}
    assert short.biases.shape == (84, 2000 // 84)
    assert np.all(short.channels.sum(axis=1) >= 1)


def test_classifier_separates_textures_and_is_reproducible():
    rng = np.random.default_rng(3)
    t = np.arange(60)
    X, y = [], []
    for k in range(160):
        f = 0.05 if k % 2 else 0.2
        X.append(np.stack([np.sin(2 * np.pi * f * t + rng.uniform(0, 6)),
                           100.0 + 50.0 * rng.normal(size=60)]) + 0.3 * rng.normal(size=(2, 60)))
        y.append("a" if k % 2 else "b")
    X, y = np.array(X), np.array(y)
    clf = ConvolutionFeatureClassifier(n_features=500, random_state=4).fit(X[:100], y[:100])
    assert (clf.predict(X[100:]) == y[100:]).mean() > 0.95
    again = ConvolutionFeatureClassifier(n_features=500, random_state=4).fit(X[:100], y[:100])
    np.testing.assert_array_equal(again.log_likelihoods(X), clf.log_likelihoods(X))
    # one window scored alone scores as in a batch (the features are per window)
    np.testing.assert_allclose(clf.log_likelihoods(X[7:8]), clf.log_likelihoods(X)[7:8])


def test_lost_samples_are_filled_and_empty_windows_are_nan_rows():
    rng = np.random.default_rng(5)
    X = rng.normal(size=(40, 2, 30))
    y = np.repeat(["a", "b"], 20)
    X[y == "b"] *= 2.0
    clf = ConvolutionFeatureClassifier(n_features=200).fit(X, y)
    Xt = X[:3].copy()
    Xt[0, :, 5:12] = np.nan
    Xt[1] = np.nan
    ll = clf.log_likelihoods(Xt)
    assert np.isfinite(ll[0]).all() and np.isnan(ll[1]).all() and np.isfinite(ll[2]).all()


def test_bad_input_is_refused_with_a_reason():
    rng = np.random.default_rng(6)
    X, y = rng.normal(size=(20, 2, 30)), np.repeat(["a", "b"], 10)
    with pytest.raises(ValueError, match="n_features"):
        ConvolutionFeatureClassifier(n_features=0).fit(X, y)
    with pytest.raises(ValueError, match="not fitted"):
        ConvolutionFeatureClassifier().predict(X)
    clf = ConvolutionFeatureClassifier(n_features=100).fit(X, y)
    with pytest.raises(ValueError, match="length"):
        clf.predict(X[:, :, :20])
    with pytest.raises(ValueError, match="channel"):
        clf.predict(X[:, :1])
