"""Run-to-run spread of class features, for classes seen in one recording only.

On real terrain a new run of a known terrain differs from the training runs more than the
windows of one run differ from each other (speed, tyre pressure, weather, the sensor's
mounting). A class fitted on several recordings carries that spread in its covariance; a class
fitted on one recording does not, so every new run of it lies far out and looks new. The
spread is taken to be common to the classes (a hierarchical Gaussian: run means scatter around
the class mean with one covariance ``B``), so it is estimated from the classes that have
several recordings and added to the covariance of the classes that have one.
"""

from __future__ import annotations

import numpy as np

from terrainest.models.gaussians import ClassGaussians, gaussians_from_covariances

__all__ = ["run_counts", "between_run_covariance", "widen"]


def run_counts(y: np.ndarray, recordings: np.ndarray, classes: np.ndarray) -> np.ndarray:
    """Number of distinct recordings of each class (``classes`` order), shape (K,) int."""
    return np.array([np.unique(recordings[y == k]).size for k in classes], dtype=int)


def between_run_covariance(Z: np.ndarray, y: np.ndarray, recordings: np.ndarray,
                           classes: np.ndarray) -> np.ndarray | None:
    """The covariance ``B`` (p, p) of run means around their class's mean, pooled over the
    classes with two or more recordings (each weighted by its number of runs minus one).

    Parameters
    ----------
    Z : ndarray, shape (n, p)
        Features (whole windows only).
    y, recordings : ndarray, shape (n,)
        Class and recording of each row.
    classes : ndarray, shape (K,)

    Returns
    -------
    ndarray, shape (p, p), or None
        None when no class has two recordings (nothing to learn the spread from).
    """
    total, dof = np.zeros((Z.shape[1], Z.shape[1])), 0
    for k in classes:
        rows = y == k
        names = np.unique(recordings[rows])
        if names.size < 2:
            continue
        means = np.stack([Z[rows & (recordings == r)].mean(axis=0) for r in names])
        dev = means - means.mean(axis=0)
        total += dev.T @ dev
        dof += names.size - 1
    if dof == 0:
        return None
    B = total / dof
    return 0.5 * (B + B.T)


def widen(gaussians: ClassGaussians, single: np.ndarray, between: np.ndarray | None) -> ClassGaussians:
    """`gaussians` with `between` added to the covariance of every class in `single` (bool,
    (K,)), precisions and log-determinants recomputed as `FeatureNovelty` computes them;
    unchanged without `between` or single classes."""
    if between is None or not np.any(single):
        return gaussians
    covs = gaussians.covariances.copy()
    covs[single] += between
    return gaussians_from_covariances(gaussians.means, covs, symmetric=False)
