"""The novelty model of a sensor's windows: how unlike every known terrain a window looks.

`FeatureNovelty` scores a window by half its squared Mahalanobis distance to the nearest known
class (Gaussian classes in a standardised feature space), fits the law of known terrains' scores
to held-out scores (held out by recording where a class has several, so that a new run of a
known terrain is judged as one), and gives the log-likelihood ratio of "new" against "known":
a never-seen terrain's law is the known one stretched, mixed with the chance that it looks like
a known class. Partly lost windows are judged by the law of known windows that lost as much.
`terrainest.measurement.SensorModel` puts it beside the sensor's classifier.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import special, stats
from sklearn.preprocessing import StandardScaler

from terrainest._rng import as_generator, keep_params
from terrainest.models.gaussians import (ClassGaussians, class_gaussians,
                                         squared_mahalanobis_to_classes)
from terrainest.models.runs import between_run_covariance, run_counts, widen

__all__ = ["FeatureNovelty", "NOVELTY_LEVELS", "MIN_CLASS_SCORES"]

#: Valid fractions at which the novelty law is calibrated (besides whole windows).
NOVELTY_LEVELS = (0.4, 0.55, 0.7, 0.85)
_FULL = 0.95  # windows at least this valid count as whole
_MAX_KDE_POINTS = 400  # held-out scores kept per cut level
_MAX_WHOLE_POINTS = 1000  # held-out whole-window scores kept per class
#: Held-out whole windows nearest to a class needed to fit that class's own score law.
MIN_CLASS_SCORES = 100


def _silverman(x: np.ndarray) -> float:
    """Silverman's rule-of-thumb bandwidth of a Gaussian kernel density of the sample `x`."""
    spread = min(np.std(x), (np.quantile(x, 0.75) - np.quantile(x, 0.25)) / 1.34)
    return max(1.06 * spread * x.size ** -0.2, 1e-3)


def _log_kde_density(s: np.ndarray, log_points: np.ndarray, bandwidth: float) -> np.ndarray:
    """Log density at scores `s` (n,) of a Gaussian kernel density of the log-score over
    `log_points` (NaN-padded), transformed to the score (Jacobian ``1 / s``)."""
    pts = log_points[np.isfinite(log_points)]
    x = np.log(s)
    z = -0.5 * ((x[:, None] - pts[None, :]) / bandwidth) ** 2
    return special.logsumexp(z, axis=1) - np.log(pts.size * bandwidth * np.sqrt(2 * np.pi)) - x


class _WholeLaw:
    """The law of whole known windows' held-out scores: a gamma law (a scaled chi-square for
    Gaussian classes), or a kernel density of the log-score where that fits the scores better.

    Real features are seldom Gaussian: with few training windows per class, the held-out
    scores have a bulk and a heavy tail, and a gamma law fitted to both puts too little
    density in the bulk (its shape drops below 1), so that typical known windows look new.
    The kernel density follows both; the gamma law is smoother where it fits. The choice is
    by likelihood: the gamma law's mean log density of the scores against the kernel
    density's leave-one-out one.
    """

    def __init__(self, kind: str, shape: float, scale: float, points: np.ndarray, bandwidth: float):
        self.kind, self.shape, self.scale = kind, shape, scale
        self.points, self.bandwidth = points, bandwidth

    @classmethod
    def fit(cls, scores: np.ndarray, rng: np.random.Generator) -> "_WholeLaw":
        s = np.maximum(np.asarray(scores, dtype=float), 1e-9)
        shape, _, scale = stats.gamma.fit(s, floc=0.0)
        sub = np.sort(rng.choice(s, min(s.size, _MAX_WHOLE_POINTS), replace=False))
        x = np.log(sub)
        h = _silverman(x)
        z = -0.5 * ((x[:, None] - x[None, :]) / h) ** 2
        np.fill_diagonal(z, -np.inf)  # leave one out
        loo = special.logsumexp(z, axis=1) - np.log((x.size - 1) * h * np.sqrt(2 * np.pi)) - x
        gamma_ll = stats.gamma.logpdf(sub, shape, scale=scale)
        ok = np.isfinite(shape) and np.isfinite(scale) and shape > 0 and scale > 0
        kind = "gamma" if ok and np.mean(gamma_ll) >= np.mean(loo) else "kde"
        if not ok:
            shape, scale = 1.0, float(np.mean(s))
        return cls(kind, float(shape), float(scale), x, h)


def _class_gaussians(Z: np.ndarray, y: np.ndarray, classes: np.ndarray,
                     ridge: float) -> ClassGaussians:
    """The class Gaussians of `FeatureNovelty` in the standardised feature space `Z`: shrunk
    correlations plus a ridge, the identity for a class with a single window, precisions as
    computed (not symmetrised)."""
    return class_gaussians(Z, y, classes, ridge=ridge, identity_if_single=True, symmetric=False)


def _nearest_score(gaussians: ClassGaussians, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Half the squared Mahalanobis distance to the nearest class (nats on the Gaussian scale),
    large where no known class explains the window, and the index of that class; both shape
    (n,). Unlike the mixture density it does not favour classes with tight covariances."""
    d = squared_mahalanobis_to_classes(Z, gaussians)
    nearest = d.argmin(axis=1)
    return 0.5 * d[np.arange(d.shape[0]), nearest], nearest


def _halves(y: np.ndarray, groups: np.ndarray, recordings: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
    """Random halves (bool, (n,)) of the rows for the held-out scores: every source window
    (`groups`) falls in a random half, except that a class seen in two or more `recordings`
    has its recordings split between the halves (half of them, in a random order, in each)."""
    _, group_idx = np.unique(groups, return_inverse=True)
    halves = (rng.random(int(group_idx.max()) + 1) < 0.5)[group_idx]
    for k in np.unique(y):
        rows = np.flatnonzero(y == k)
        names, idx = np.unique(recordings[rows], return_inverse=True)
        if names.size >= 2:
            pick = np.zeros(names.size, dtype=bool)
            pick[rng.permutation(names.size)[: names.size // 2]] = True
            halves[rows] = pick[idx]
    return halves


def _largest_run_mean(ratio: np.ndarray, recordings: np.ndarray) -> float:
    """The largest mean of `ratio` (n,) over the rows of one recording (`recordings`, (n,)),
    or 0 when none is positive."""
    names, idx = np.unique(recordings, return_inverse=True)
    means = np.bincount(idx, weights=ratio, minlength=names.size) / np.bincount(idx)
    return float(max(0.0, np.max(means)))


class FeatureNovelty:
    """Absolute-scale "new terrain" evidence from a density model of window features.

    The known terrains are Gaussians in the standardised feature space (per-class means,
    covariances with shrunk correlations and a ridge). A window's score is half its squared
    Mahalanobis distance to the nearest class. On known terrain the score follows a law fitted
    to held-out scores (each half of the training windows scored by a model fitted on the
    other half, so that the spread of real known windows is seen rather than the optimistic
    in-sample one): for whole windows a gamma law (a scaled chi-square for Gaussian classes),
    or a kernel density of the log-score where that explains the scores better (`_WholeLaw`;
    features of real terrain, or of few training windows, give held-out scores a heavy tail
    that a gamma law misfits); for cut windows the kernel density. With `per_class`, a whole
    window's score is judged by the law of the held-out scores whose nearest class was the
    same as its own: the evidence is on the pair (nearest class ``k``, score ``s``), whose law
    on known terrain is ``P(k) f_k(s)``, and a never-seen terrain is taken to be near each
    class as often (its nearest class carries no evidence), so only ``f_k(s)`` enters. A
    terrain that varies a lot (grass) then does not widen the law by which a window near a
    uniform one (floor) is judged. A never-seen terrain either looks like a known one to this
    sensor (probability `look_alike`: its score then follows the known law) or its score
    follows the known law stretched by `width` (``f_new(s) = f_known(s / width) / width``: it
    lies as far from the known classes as known windows do, `width` times farther). Hence

    ``log p(x | new) - log p(x | known) = log(rho + (1 - rho) f_new(s) / f_known(s))``.

    The stretched law keeps the known law's shape, so a typical known window is evidence
    against "new" however widely the known scores spread across runs (docs/defaults.md).

    ``rho`` is `look_alike` whatever the window's valid fraction: a partly lost window's
    evidence is weaker because its level's known law (fitted to known windows with as many
    samples lost) is wider, and so is its stretch.

    The ratio is bounded below by ``log(rho)``: a sensor that cannot tell a new terrain from
    a known one does not veto the others, and one that sees a window far from every known class
    says so with growing weight.

    A new run of a known terrain may lie farther from the training runs as a whole than their
    windows lie from each other (another day, speed or load). Its windows then carry a steady
    excess of "new" evidence, which the filter would sum over the run. The ratio is therefore
    lowered by ``run_excess_``, the largest mean ratio over the held-out windows of one
    recording of a known terrain (classes with two or more recordings, which are held out by
    recording; 0 when none is positive): a new terrain must look newer, window after window,
    than the most unusual run of a known one did in training.

    Parameters
    ----------
    width : float
        How much farther from the known classes a never-seen terrain's windows lie than known
        windows do (the stretch of the known score law, > 1). Smaller is bolder.
    look_alike : float
        Probability that a never-seen terrain looks known to this sensor, in [0, 1).
    ridge : float
        Added to every class covariance (standardised units).
    per_class : bool
        Judge whole windows by the score law of their nearest class (fitted where at least
        `MIN_CLASS_SCORES` held-out whole windows had that class nearest; the pooled law
        elsewhere), else by the pooled law of all known windows.
    random_state : int, Generator or None
        For the random halves.

    Attributes
    ----------
    levels_ : ndarray, shape (m,)
        Valid fractions at which the law of known scores was fitted, ascending; the last is
        the whole-window law. A window uses the law of the largest level not above its valid
        fraction (a partly lost window's features are noisier, its scores larger).
    score_shape_, score_scale_ : float
        The gamma law of whole known windows' scores, pooled.
    class_score_shape_, class_score_scale_ : ndarray, shape (K,)
        The gamma law of whole known windows' scores by nearest class (``classes_`` order);
        the pooled law for classes with too few held-out windows, and everywhere without
        `per_class`.
    class_score_law_ : ndarray of str, shape (K,)
        ``"gamma"`` or ``"kde"``: the law used for whole windows nearest to each class, the
        one under which the held-out scores are likelier (the kernel density's leave-one-out).
    class_log_scores_ : ndarray, shape (K, 1000)
        Held-out whole-window log-scores behind each class's kernel density (NaN-padded),
        with bandwidths ``class_bandwidth_`` (K,).
    cut_log_scores_ : ndarray, shape (m - 1, 400)
        Held-out log-scores of known cut windows at every lower level (NaN-padded): their law
        is a Gaussian kernel density of the log-score with bandwidth ``cut_bandwidth_``.
    cut_bandwidth_ : ndarray, shape (m - 1,)
    run_excess_ : float
        The largest mean log-ratio (nats per window, >= 0) of a held-out known recording,
        subtracted from every ratio.
    """

    _SAVED = ("width", "look_alike", "ridge", "per_class", "random_state", "classes_",
              "scaler_", "gaussians_", "score_shape_", "score_scale_", "class_score_shape_",
              "class_score_scale_", "class_score_law_", "class_log_scores_", "class_bandwidth_",
              "levels_", "cut_log_scores_", "cut_bandwidth_", "run_excess_")

    def __init__(self, *, width: float = 5.0, look_alike: float = 0.5, ridge: float = 1e-3,
                 per_class: bool = True, random_state: Any = None) -> None:
        keep_params(self, locals())

    def fit(self, F: np.ndarray, y: np.ndarray, *, valid: np.ndarray | None = None,
            groups: np.ndarray | None = None,
            recordings: np.ndarray | None = None) -> "FeatureNovelty":
        """Fit on features `F` (n, n_features) with labels `y` (n,); NaN rows are ignored.

        Parameters
        ----------
        valid : ndarray, shape (n,), optional
            Valid fraction of each row's window (default: all whole). The class Gaussians are
            fitted on whole windows (valid >= 0.95); the law of known scores at each level of
            `NOVELTY_LEVELS` is fitted on held-out rows of that level.
        groups : ndarray, shape (n,), optional
            Source window of each row: rows cut from the same window fall in the same random
            half, so no row is scored by Gaussians fitted on its own source.
        recordings : ndarray, shape (n,), optional
            Recording of each row. A class seen in two or more recordings has its recordings
            (not its windows) split into the halves, so its held-out scores are those of a run
            the class Gaussians have not seen: on real terrain one run differs from another
            more than windows of one run do, and the law of known scores must cover that. A
            class seen in one recording, where others are seen in several, borrows their
            run-to-run spread: its Gaussian is widened by the covariance of their run means
            (`terrainest.models.runs`) and its windows are judged by the law of their
            held-out-by-recording scores.
        """
        self._check_params()
        rng = as_generator(self.random_state)
        F = np.asarray(F, dtype=float)
        n = F.shape[0]
        valid = np.ones(n) if valid is None else np.asarray(valid, dtype=float)
        groups = np.arange(n) if groups is None else np.asarray(groups)
        recordings = np.zeros(n, dtype=int) if recordings is None else np.asarray(recordings)
        if valid.shape != (n,) or groups.shape != (n,) or recordings.shape != (n,):
            raise ValueError(f"valid, groups and recordings must have shape ({n},), got "
                             f"{valid.shape}, {groups.shape} and {recordings.shape}")
        ok = np.isfinite(F).all(axis=1)
        F, y, valid = F[ok], np.asarray(y)[ok], valid[ok]
        groups, recordings = groups[ok], recordings[ok]
        full = valid >= _FULL
        self.classes_ = np.unique(y[full])
        if self.classes_.size < 2:
            raise ValueError("the novelty model needs whole windows of at least two known terrains")
        self.scaler_ = StandardScaler().fit(F[full])
        Z = self.scaler_.transform(F)
        # a class seen in one recording gets the other classes' run-to-run spread (models.runs)
        single = run_counts(y[full], recordings[full], self.classes_) < 2
        between = between_run_covariance(Z[full], y[full], recordings[full], self.classes_)
        self.gaussians_ = widen(_class_gaussians(Z[full], y[full], self.classes_, self.ridge),
                                single, between)
        halves = _halves(y, groups, recordings, rng)
        scores, nearest = self._held_out_scores(Z, y, full, halves, single, between)
        borrowed = single & (between is not None)
        self._fit_score_laws(scores, nearest, valid, rng, borrowed,
                             np.isin(y, self.classes_[~single]))
        self.run_excess_ = 0.0
        across = full & np.isfinite(scores) & np.isin(y, self.classes_[~single])
        if across.any():  # rows of classes held out by recording: new runs of known terrain
            ratio = self._ratio(scores[across], np.full(int(across.sum()), self.levels_.size - 1),
                                nearest[across], self.look_alike)
            self.run_excess_ = _largest_run_mean(ratio, recordings[across])
        return self

    def _check_params(self) -> None:
        if not (np.isfinite(self.width) and self.width > 1.0):
            raise ValueError(f"width must be a number > 1, got {self.width!r}")
        if not (0.0 <= self.look_alike < 1.0):
            raise ValueError(f"look_alike must be in [0, 1), got {self.look_alike!r}")
        if not isinstance(self.per_class, (bool, np.bool_)):
            raise ValueError(f"per_class must be True or False, got {self.per_class!r}")

    def _held_out_scores(self, Z: np.ndarray, y: np.ndarray, full: np.ndarray,
                         halves: np.ndarray, single: np.ndarray,
                         between: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Scores (n,) and nearest classes (n,) of every row by Gaussians fitted on the other
        half (`halves`, bool (n,)) of the rows (in-sample where a half lacks a class), the
        `single` classes widened by `between` as the final Gaussians are."""
        scores = np.full(len(y), np.nan)
        nearest = np.zeros(len(y), dtype=int)
        for part in (halves, ~halves):
            train = ~part & full
            if all(np.sum(y[train] == k) >= 2 for k in self.classes_) and part.any():
                g = widen(_class_gaussians(Z[train], y[train], self.classes_, self.ridge),
                          single, between)
                scores[part], nearest[part] = _nearest_score(g, Z[part])
        if not np.isfinite(scores[full]).any():
            scores[full], nearest[full] = _nearest_score(self.gaussians_, Z[full])
        return scores, nearest

    def _fit_score_laws(self, scores: np.ndarray, nearest: np.ndarray, valid: np.ndarray,
                        rng: np.random.Generator, borrowed: np.ndarray,
                        cross: np.ndarray) -> None:
        """The law of known scores at every level with at least 20 held-out scores (levels
        ascending, the whole-window law last); `borrowed` classes (K,) and `cross` rows (n,)
        as in `_fit_whole_laws`."""
        levels = [lv for lv in NOVELTY_LEVELS if lv < _FULL] + [_FULL]
        bins = np.searchsorted(levels, valid + 1e-9, side="right") - 1
        kept, cut_scores = [], []
        for b, lv in enumerate(levels):
            sc = scores[(bins == b) & np.isfinite(scores)]
            if sc.size < 20:
                continue
            if lv == _FULL:
                self._fit_whole_laws(sc, scores, nearest, (bins == b) & np.isfinite(scores), rng,
                                     borrowed, cross)
            else:
                # cut windows' scores are a mixture (a splice across a large swing inflates
                # some by orders of magnitude): a kernel density of their logarithm
                sub = np.sort(rng.choice(sc, min(sc.size, _MAX_KDE_POINTS), replace=False))
                cut_scores.append(np.log(np.maximum(sub, 1e-9)))
            kept.append(lv)
        if not kept or kept[-1] != _FULL:
            raise ValueError("the novelty model needs at least 20 whole known windows")
        self.levels_ = np.array(kept)
        self.cut_log_scores_ = np.full((len(cut_scores), _MAX_KDE_POINTS), np.nan)
        self.cut_bandwidth_ = np.zeros(len(cut_scores))
        for i, x in enumerate(cut_scores):
            self.cut_log_scores_[i, : x.size] = x
            self.cut_bandwidth_[i] = _silverman(x)

    def _fit_whole_laws(self, sc: np.ndarray, scores: np.ndarray, nearest: np.ndarray,
                        whole: np.ndarray, rng: np.random.Generator, borrowed: np.ndarray,
                        cross: np.ndarray) -> None:
        """The score's law on whole known windows (scores `sc`, rows `whole`), pooled and by
        nearest class. A `borrowed` class (seen in one recording, its Gaussian widened by the
        run-to-run spread) is judged by the law of the `cross` rows' scores (rows of classes
        seen in several recordings, held out by recording): its own held-out scores come from
        its one run, and a new run of it differs as a new run of the other classes does."""
        pooled = _WholeLaw.fit(sc, rng)
        self.score_shape_, self.score_scale_ = pooled.shape, pooled.scale
        across = whole & cross
        across_law = (_WholeLaw.fit(scores[across], rng)
                      if borrowed.any() and across.sum() >= MIN_CLASS_SCORES else None)
        laws = [across_law if borrowed[k] and across_law is not None else
                _WholeLaw.fit(scores[whole & (nearest == k)], rng)
                if self.per_class and np.sum(whole & (nearest == k)) >= MIN_CLASS_SCORES
                else pooled for k in range(self.classes_.size)]
        self.class_score_shape_ = np.array([law.shape for law in laws])
        self.class_score_scale_ = np.array([law.scale for law in laws])
        self.class_score_law_ = np.array([law.kind for law in laws])
        self.class_log_scores_ = np.full((len(laws), _MAX_WHOLE_POINTS), np.nan)
        for k, law in enumerate(laws):
            self.class_log_scores_[k, : law.points.size] = law.points
        self.class_bandwidth_ = np.array([law.bandwidth for law in laws])

    def _known_logpdf(self, s: np.ndarray, b: np.ndarray, nearest: np.ndarray) -> np.ndarray:
        """``log f_known(s)`` of scores `s` with nearest class `nearest` under the law of level
        index `b` (all (n,))."""
        s = np.maximum(s, 1e-9)
        out = stats.gamma.logpdf(s, self.class_score_shape_[nearest],
                                 scale=self.class_score_scale_[nearest])
        whole = b == self.levels_.size - 1
        for k in np.flatnonzero(self.class_score_law_ == "kde"):
            sel = whole & (nearest == k) & np.isfinite(s)
            if sel.any():
                out[sel] = _log_kde_density(s[sel], self.class_log_scores_[k],
                                            self.class_bandwidth_[k])
        for i in range(self.cut_bandwidth_.size):
            sel = (b == i) & np.isfinite(s)
            if sel.any():
                out[sel] = _log_kde_density(s[sel], self.cut_log_scores_[i], self.cut_bandwidth_[i])
        return out

    def score(self, F: np.ndarray) -> np.ndarray:
        """Half the squared Mahalanobis distance to the nearest known class, shape (n,); NaN
        for NaN rows."""
        return self._score_nearest(F)[0]

    def _score_nearest(self, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`score` and the index of the nearest class (0 for NaN rows), both shape (n,)."""
        F = np.asarray(F, dtype=float)
        out = np.full(F.shape[0], np.nan)
        nearest = np.zeros(F.shape[0], dtype=int)
        ok = np.isfinite(F).all(axis=1)
        if ok.any():
            out[ok], nearest[ok] = _nearest_score(self.gaussians_, self.scaler_.transform(F[ok]))
        return out, nearest

    def log_ratio(self, F: np.ndarray, valid: np.ndarray | None = None, *,
                  look_alike: float | None = None) -> np.ndarray:
        """``log p(F | new) - log p(F | known)`` (nats), shape (n,): positive means "new".

        Computed on the score: ``log f_new(s) - log f_known(s)`` with `f_known` the fitted
        density of known windows' scores at the window's level of `valid` (default whole; by
        nearest class with `per_class`) and `f_new` that law stretched by `width`. Windows
        below the lowest level get NaN (no evidence). `look_alike` overrides the fitted one (0:
        the evidence of a new terrain that looks like no known one). The run excess is
        subtracted."""
        rho0 = self.look_alike if look_alike is None else look_alike
        if not (isinstance(rho0, (int, float)) and 0.0 <= rho0 < 1.0):
            raise ValueError(f"look_alike must be in [0, 1), got {look_alike!r}")
        s, nearest = self._score_nearest(F)
        v = np.ones(s.shape[0]) if valid is None else np.asarray(valid, dtype=float)
        b = np.searchsorted(self.levels_, v + 1e-9, side="right") - 1
        low = b < 0
        ratio = self._ratio(s, np.maximum(b, 0), nearest, rho0) - self.run_excess_
        return np.where(np.isfinite(s) & ~low, ratio, np.nan)

    def _ratio(self, s: np.ndarray, b: np.ndarray, nearest: np.ndarray, rho: float) -> np.ndarray:
        """``log(rho + (1 - rho) f_new(s) / f_known(s))`` of scores `s` at level indices `b`
        with nearest classes `nearest` (all (n,)), before the run excess."""
        with np.errstate(divide="ignore", invalid="ignore"):
            known = self._known_logpdf(s, b, nearest)
            ratio_new = self._known_logpdf(s / self.width, b, nearest) - np.log(self.width) - known
            # a new terrain may look like a known one to this sensor (probability `look_alike`)
            return (np.logaddexp(np.log(rho), np.log1p(-rho) + ratio_new) if rho > 0
                    else ratio_new)
