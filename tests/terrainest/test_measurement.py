"""SensorModel and FeatureNovelty: cut windows, per-level novelty laws."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.measurement import NOVELTY_LEVELS, FeatureNovelty, cut_gaps, valid_fraction


def test_cut_gaps_removes_the_asked_fraction_in_a_few_gaps():
    X = np.random.default_rng(0).normal(size=(200, 2, 150))
    for level in (0.4, 0.7, 0.95, 1.0):
        Xc = cut_gaps(X, level, random_state=1)
        v = valid_fraction(Xc)
        assert np.all(v >= level - 1.0 / 150) and np.mean(v) <= level + 0.1  # gaps may overlap
        lost = np.isnan(Xc).any(axis=1)
        assert np.all(lost == np.isnan(Xc).all(axis=1))  # every channel together
        runs = (np.diff(lost.astype(int), axis=1) == 1).sum(axis=1) + lost[:, 0]
        assert runs.max() <= 3
        np.testing.assert_array_equal(Xc[~np.isnan(Xc)], X[~np.isnan(Xc)])
    np.testing.assert_array_equal(cut_gaps(X, 0.6, random_state=5), cut_gaps(X, 0.6, random_state=5))


def _features(rng, n, centre, spread=1.0):
    return centre + spread * rng.normal(size=(n, 4))


def test_cut_levels_judge_noisier_windows_against_their_own_law():
    """Known windows that lost data have noisier features (here: twice the spread); judged by
    the whole-window law they would look new, by their level's law they do not."""
    rng = np.random.default_rng(0)
    centres = {"a": np.zeros(4), "b": np.full(4, 6.0)}
    F, y, v = [], [], []
    for k, c in centres.items():
        F.append(_features(rng, 400, c)); y += [k] * 400; v += [1.0] * 400
        F.append(_features(rng, 400, c, spread=2.0)); y += [k] * 400; v += [0.55] * 400
    model = FeatureNovelty(random_state=0).fit(np.concatenate(F), np.array(y), valid=np.array(v))
    assert list(model.levels_) == [0.55, 0.95]
    noisy_known = _features(rng, 500, centres["a"], spread=2.0)
    whole_law = model.log_ratio(noisy_known, np.ones(500))
    own_law = model.log_ratio(noisy_known, np.full(500, 0.6))
    assert np.mean(own_law) < np.mean(whole_law) - 2.0
    assert np.mean(own_law > 2.0) < 0.1 < np.mean(whole_law > 2.0)
    far = _features(rng, 200, np.full(4, -12.0), spread=2.0)  # a new terrain, cut as well
    assert np.mean(model.log_ratio(far, np.full(200, 0.6)) > 0) > 0.95
    # below the lowest calibrated level: no evidence
    assert np.isnan(model.log_ratio(far[:5], np.full(5, 0.3))).all()


def test_groups_keep_cut_copies_with_their_source_and_bad_shapes_are_refused():
    rng = np.random.default_rng(1)
    F = np.concatenate([_features(rng, 100, np.zeros(4)), _features(rng, 100, np.full(4, 5.0))])
    y = np.array(["a"] * 100 + ["b"] * 100)
    with pytest.raises(ValueError, match="shape"):
        FeatureNovelty().fit(F, y, valid=np.ones(3))
    with pytest.raises(ValueError, match="whole windows"):
        FeatureNovelty().fit(F, y, valid=np.full(200, 0.5))
    m1 = FeatureNovelty(random_state=3).fit(F, y, groups=np.arange(200) // 2)
    m2 = FeatureNovelty(random_state=3).fit(F, y, groups=np.arange(200) // 2)
    assert m1.score_shape_ == m2.score_shape_
    assert min(NOVELTY_LEVELS) < 0.95
