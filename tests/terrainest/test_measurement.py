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


def test_per_class_law_recovers_a_gaussian_class_and_is_not_widened_by_a_varied_one():
    """Class "a" is Gaussian in 4-d: half its squared Mahalanobis distance is chi-square/2 with
    4 degrees of freedom, a gamma law of shape 2 and scale 1. Class "b" is heavy-tailed (a
    student-t), which widens the pooled law; windows near "a" must be judged by "a"'s own."""
    rng = np.random.default_rng(4)
    a = rng.normal(size=(1500, 4))
    b = 20.0 + rng.standard_t(3, size=(1500, 4))
    F, y = np.concatenate([a, b]), np.array(["a"] * 1500 + ["b"] * 1500)
    own = FeatureNovelty(random_state=0).fit(F, y)
    pooled = FeatureNovelty(per_class=False, random_state=0).fit(F, y)
    k = list(own.classes_).index("a")
    assert own.class_score_shape_[k] == pytest.approx(2.0, rel=0.15)
    assert own.class_score_scale_[k] == pytest.approx(1.0, rel=0.2)
    np.testing.assert_array_equal(pooled.class_score_shape_, pooled.score_shape_)
    near_a = rng.normal(size=(300, 4)) + np.array([4.0, 0, 0, 0])  # a new terrain beside "a"
    assert np.median(own.log_ratio(near_a)) > np.median(pooled.log_ratio(near_a)) + 1.0
    known_a = rng.normal(size=(1000, 4))
    assert np.mean(own.log_ratio(known_a, look_alike=0.0) > 2.0) < 0.1
    with pytest.raises(ValueError, match="per_class"):
        FeatureNovelty(per_class="yes").fit(F, y)


def test_training_windows_that_lost_samples_are_not_calibrated_as_whole_ones():
    """A window whose bump was cut out is partly lost, and what is left of it is atypical: its
    features must not widen the law of whole windows (nor the class Gaussians)."""
    from terrainest.measurement import SensorModel
    from terrainest.models import EigenFeatureClassifier

    rng = np.random.default_rng(2)
    scales = {"a": np.array([1.0, 2.0, 0.5]), "b": np.array([2.0, 0.5, 1.0])}

    def panel(k, n):
        return scales[k][None, :, None] * rng.normal(size=(n, 3, 150))

    clean = np.concatenate([panel("a", 300), panel("b", 300)])
    y = np.array(["a"] * 300 + ["b"] * 300)
    cut = clean.copy()
    hit = rng.random(600) < 0.3  # 30% of the windows had a bump: cut out, the rest disturbed
    cut[hit] *= 4.0
    cut[hit, :, 60:90] = np.nan
    ref = SensorModel(EigenFeatureClassifier(), random_state=0).fit(clean[~hit], y[~hit]).novelty_
    got = SensorModel(EigenFeatureClassifier(), random_state=0).fit(cut, y).novelty_
    mean = lambda m: m.score_shape_ * m.score_scale_  # noqa: E731 - the gamma law's mean
    assert mean(got) == pytest.approx(mean(ref), rel=0.25)
    assert got.levels_[0] < 0.95  # the cut windows calibrate a lower level


def test_whole_window_law_is_a_kernel_density_where_the_gamma_law_does_not_fit():
    """Held-out scores of a heavy-tailed class (student-t features) have a bulk and a long tail
    that no gamma law fits: the kernel density of the log-score is chosen, and it explains
    fresh known windows' scores better than the gamma law would. A Gaussian class keeps the
    gamma law."""
    from scipy import stats

    rng = np.random.default_rng(4)
    a = rng.normal(size=(1500, 4))
    b = 20.0 + rng.standard_t(2, size=(1500, 4))
    F, y = np.concatenate([a, b]), np.array(["a"] * 1500 + ["b"] * 1500)
    model = FeatureNovelty(random_state=0).fit(F, y)
    assert list(model.class_score_law_) == ["gamma", "kde"]
    s, nearest = model._score_nearest(20.0 + rng.standard_t(2, size=(2000, 4)))
    s = s[nearest == 1]
    whole = np.full(s.size, model.levels_.size - 1)
    chosen = model._known_logpdf(s, whole, np.ones(s.size, dtype=int))
    gamma = stats.gamma.logpdf(s, model.class_score_shape_[1], scale=model.class_score_scale_[1])
    assert np.mean(chosen) > np.mean(gamma) + 0.05
    # with few windows per class the pooled law is used, and chosen the same way
    few = FeatureNovelty(random_state=0).fit(np.concatenate([a[:80], b[:80]]), np.array(["a"] * 80 + ["b"] * 80))
    assert few.class_score_law_[0] == few.class_score_law_[1]


def test_novelty_gaussians_are_the_shared_class_gaussians():
    from terrainest.models.novelty import ClassGaussians, class_gaussians, regularised_covariance

    rng = np.random.default_rng(2)
    F = np.concatenate([rng.normal(size=(200, 3)), 5.0 + rng.normal(size=(200, 3))])
    y = np.array(["a"] * 200 + ["b"] * 200)
    model = FeatureNovelty(random_state=0).fit(F, y)
    assert isinstance(model.gaussians_, ClassGaussians)
    Z = model.scaler_.transform(F)
    cov = regularised_covariance(Z[y == "a"], ridge=model.ridge)
    np.testing.assert_array_equal(model.gaussians_.precisions[0], np.linalg.inv(cov))
    # a class of one window gets the identity covariance, only when asked for
    g = class_gaussians(Z[:201], y[:201], np.array(["a", "b"]), identity_if_single=True)
    np.testing.assert_array_equal(g.covariances[1], np.eye(3))
    with pytest.raises(ValueError, match="at least 2"):
        class_gaussians(Z[:201], y[:201], np.array(["a", "b"]))


def _runs(rng, center, n_runs, n):
    """`n_runs` runs of `n` 4-feature windows around `center`: each run offset by N(0, 1) per
    feature, windows scattered by N(0, 0.3) within a run; (features, run index)."""
    parts = [center + rng.normal(0, 1.0, 4) + rng.normal(0, 0.3, (n, 4)) for _ in range(n_runs)]
    return np.concatenate(parts), np.repeat(np.arange(n_runs), n)


def test_new_runs_of_known_terrains_are_evidence_against_new_however_runs_vary():
    """Every run of a terrain has its own offset (run-to-run variation, as on real logs): the
    known score law, calibrated across recordings, is wide. New runs of the known terrains must
    still be evidence against "new" on average, and a far terrain strong evidence for it (a
    flat law up to twice the known median gave the new runs +14 nats per window here)."""
    from terrainest.measurement import FeatureNovelty

    rng = np.random.default_rng(0)

    def runs(center, n_runs):
        return _runs(rng, center, n_runs, 120)

    centers = {"a": np.zeros(4), "b": np.full(4, 6.0), "c": np.array([6.0, -6, 6, -6])}
    F, y, rec = [], [], []
    for i, (k, c) in enumerate(centers.items()):
        f, g = runs(c, 4)
        F.append(f)
        y += [k] * len(f)
        rec.append(g + 10 * i)
    model = FeatureNovelty(random_state=0).fit(np.concatenate(F), np.array(y),
                                               recordings=np.concatenate(rec))
    new_runs = np.concatenate([runs(c, 2)[0] for c in centers.values()])
    ratio = model.log_ratio(new_runs)
    assert ratio.mean() < 0 and np.mean(ratio > 0) < 0.3  # here -0.12 and 17%
    assert model.log_ratio(runs(np.array([-8.0, 8, -8, 8]), 2)[0]).mean() > 5  # here 41


def test_a_class_of_one_recording_borrows_the_run_to_run_spread_of_the_others():
    """Runs of a terrain differ by an offset; terrain "c" is trained on one run only, "a" and
    "b" on four. Without the borrowed spread a new run of "c" lies far out in its one-run
    Gaussian and is evidence for "new"; with it, new runs of "c" are judged as new runs of the
    others are, and a far terrain stays strong evidence for "new"."""
    from terrainest.measurement import FeatureNovelty
    from terrainest.models.runs import between_run_covariance, run_counts, widen

    rng = np.random.default_rng(1)

    def runs(center, n_runs):
        return _runs(rng, center, n_runs, 150)

    centers = {"a": np.zeros(4), "b": np.full(4, 6.0), "c": np.array([6.0, -6, 6, -6])}
    F, y, rec = [], [], []
    for i, (k, c) in enumerate(centers.items()):
        f, g = runs(c, 1 if k == "c" else 4)
        F.append(f)
        y += [k] * len(f)
        rec.append(g + 10 * i)
    F, y, rec = np.concatenate(F), np.array(y), np.concatenate(rec)
    classes = np.array(["a", "b", "c"])
    assert run_counts(y, rec, classes).tolist() == [4, 4, 1]
    B = between_run_covariance(F, y, rec, classes)
    assert 0.2 < np.mean(np.diag(B)) < 3.0  # run offsets of sd 1 (six runs' worth of dof)
    assert between_run_covariance(F, y, np.zeros(len(y)), classes) is None
    model = FeatureNovelty(random_state=0).fit(F, y, recordings=rec)
    within = FeatureNovelty(random_state=0).fit(F, y, recordings=np.where(y == "c", rec, 99))
    new_c = runs(centers["c"], 6)[0]
    borrowed = model.log_ratio(new_c)
    assert borrowed.mean() < 0 and np.mean(borrowed > 0) < 0.2  # here -0.69 and 0%
    # every class in one recording: nothing to borrow, the one-run law calls new runs new
    assert within.log_ratio(new_c).mean() > 5  # here +40 nats, every window above 0
    assert model.log_ratio(runs(np.array([-8.0, 8, -8, 8]), 2)[0]).mean() > 5
    g = model.gaussians_
    assert widen(g, np.zeros(3, dtype=bool), B) is g and widen(g, np.ones(3, dtype=bool), None) is g



def test_the_run_excess_lowers_every_ratio_and_needs_recordings_held_out():
    """Runs of a terrain differ by an offset: held out by recording, the known windows carry
    some steady "new" evidence, and every ratio is lowered by the largest mean excess of a
    held-out run. Without recordings nothing is held out by recording: no excess. A far
    terrain stays strong evidence for "new"."""
    from terrainest.measurement import FeatureNovelty

    rng = np.random.default_rng(2)
    centers = {"a": np.zeros(4), "b": np.full(4, 12.0), "c": np.array([12.0, -12, 12, -12])}
    F, y, rec = [], [], []
    for i, (k, c) in enumerate(centers.items()):
        f, g = _runs(rng, c, 6, 120)
        F.append(f)
        y += [k] * len(f)
        rec.append(g + 10 * i)
    F, y, rec = np.concatenate(F), np.array(y), np.concatenate(rec)
    model = FeatureNovelty(random_state=0).fit(F, y, recordings=rec)
    assert model.run_excess_ > 0.05  # here 0.21 nats per window
    assert FeatureNovelty(random_state=0).fit(F, y).run_excess_ == 0.0
    probe = _runs(rng, np.full(4, 3.0), 1, 50)[0]
    excess = model.run_excess_
    model.run_excess_ = 0.0
    raw = model.log_ratio(probe)
    model.run_excess_ = excess
    np.testing.assert_allclose(model.log_ratio(probe), raw - excess)
    assert model.log_ratio(_runs(rng, np.array([-16.0, 16, -16, 16]), 2, 120)[0]).mean() > 5
