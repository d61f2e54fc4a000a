"""The measurement-model contract: what the terrain filter needs from a model of one sensor.

A measurement model is a scikit-learn-style classifier on panels ``X`` of shape
(n_windows, n_channels, length) (`terrainest.Recording.windows`) that also says how likely each
window is under each known terrain:

- ``classes_``: the known terrains, sorted (scikit-learn's order); every per-class output has
  its columns in this order;
- ``fit(X, y)`` returns the model;
- ``predict_proba(X)`` of shape (n_windows, n_classes): rows that sum to one; a window the
  model cannot score has a row of NaN or the training prior (the model's documentation says
  which);
- ``log_likelihoods(X)`` of shape (n_windows, n_classes): natural logs of ``p(x | k)`` (up to a
  term common to the classes of one window, such as the ``log p(x)`` left by dividing a
  posterior by the prior); finite or ``-inf`` (a class the window cannot come from); a row of
  NaN exactly for a window the model cannot score (for example one with too few valid
  samples), never a row of zeros standing for "missing" (zeros are a measurement: equal
  evidence for every class).

`MeasurementModel` is that contract as a runtime-checkable `typing.Protocol` (it checks that the
names exist); `check_measurement_model` checks the behaviour, for use in a pytest suite. Every
measurement model terrainest ships conforms: `EchoStateClassifier`, `EigenFeatureClassifier`,
`StdDevClassifier`, `MetrologyClassifier`, `ForwardModelDetector`, `NoveltyDetector` and
`SpectralFeatureClassifier`. (`terrainest.measurement.SensorModel` is the estimator's adapter
on top of one of them and has an interface of its own.)

`SemiSupervisedTerrainClassifier` is not a measurement model: it is the online pipeline of
seed B (classify, detect new terrains, buffer, create and auto-label classes, retrain). Its
``classes_`` end with ``"new"`` and grow with the classes it creates while it streams (created
classes follow the known ones, not sorted), and its ``predict_proba`` takes the readout's
probabilities for some windows and a density posterior for others, so no per-class table of
likelihoods in ``classes_`` order describes it. For a filter, use `NoveltyDetector`, the
measurement model of the same eigen-features, readout and class Gaussians (``log_likelihoods``
over the known classes, ``hypothesis_log_likelihoods`` with a "new" column).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from sklearn.base import clone

__all__ = ["MeasurementModel", "check_measurement_model"]


@runtime_checkable
class MeasurementModel(Protocol):
    """A fitted measurement model of one sensor (see the module docstring for the contract)."""

    classes_: np.ndarray

    def fit(self, X: Any, y: Any) -> Any:
        """Fit on panels X (n_windows, n_channels, length) with terrain labels y (n_windows,)."""

    def predict_proba(self, X: Any) -> np.ndarray:
        """Class probabilities, shape (n_windows, n_classes), columns in ``classes_`` order."""

    def log_likelihoods(self, X: Any) -> np.ndarray:
        """Natural-log likelihoods, shape (n_windows, n_classes); all-NaN rows for windows
        the model cannot score."""


def _fail(model: Any, message: str) -> None:
    raise AssertionError(f"{type(model).__name__} breaks the measurement-model contract: {message}")


def _check_table(model: Any, name: str, table: Any, n: int, k: int) -> np.ndarray:
    table = np.asarray(table)
    if table.shape != (n, k):
        _fail(model, f"{name} has shape {table.shape} for {n} windows and {k} classes; "
                     f"expected ({n}, {k})")
    if table.dtype.kind != "f":
        _fail(model, f"{name} has dtype {table.dtype}; expected floats")
    return table


def _check_loglik_values(model: Any, ll: np.ndarray, missing: np.ndarray) -> None:
    """Rows of `missing` windows all NaN, other rows finite or -inf with a finite entry."""
    nan = np.isnan(ll)
    if not nan[missing].all():
        zero = np.all(ll[missing] == 0.0, axis=1).any()
        _fail(model, "log_likelihoods of windows without any valid sample must be all-NaN rows"
                     + (" (got a row of zeros, which is a measurement)" if zero else ""))
    scored = ~missing
    if nan[scored].any():
        row = int(np.flatnonzero(scored)[np.flatnonzero(nan[scored].any(axis=1))[0]])
        _fail(model, f"log_likelihoods has NaN in row {row}, a window the model was trained on")
    if np.any(ll == np.inf):
        _fail(model, "log_likelihoods contains +inf")
    if not np.isfinite(ll[scored]).any(axis=1).all():
        _fail(model, "log_likelihoods has a row that is -inf for every class")


def _check_proba_values(model: Any, P: np.ndarray, missing: np.ndarray) -> None:
    """Rows of scored windows are probabilities summing to one; rows of `missing` windows are
    all NaN or sum to one."""
    nan_rows = np.isnan(P).all(axis=1)
    if np.isnan(P[~nan_rows]).any():
        _fail(model, "predict_proba mixes NaN and numbers in a row")
    if nan_rows[~missing].any():
        _fail(model, "predict_proba has a NaN row for a window the model was trained on")
    rows = P[~nan_rows]
    if np.any(rows < 0.0) or not np.allclose(rows.sum(axis=1), 1.0, rtol=0.0, atol=1e-9):
        _fail(model, "predict_proba rows must be non-negative and sum to one")


def _check_columns(model: Any, ll: np.ndarray, y: np.ndarray) -> None:
    """Columns in `classes_` order: the training windows of each class are most often scored
    highest (likelihood times prior) in that class's own column."""
    classes = np.asarray(model.classes_).astype(str).tolist()
    prior = getattr(model, "class_prior_", None)
    if prior is None or np.shape(prior) != (len(classes),):
        prior = np.array([np.mean(y == c) for c in classes])
    with np.errstate(divide="ignore"):
        best = np.argmax(ll + np.log(prior)[None, :], axis=1)
    for k, c in enumerate(classes):
        counts = np.bincount(best[y == c], minlength=len(classes))
        if counts.argmax() != k:
            _fail(model, f"training windows of {c!r} score highest in column "
                         f"{classes[counts.argmax()]!r}: columns are not in classes_ order "
                         "(or the model cannot tell these classes apart on this data)")


def check_measurement_model(model: Any, X: Any, y: Any) -> Any:
    """Fit a clone of `model` on ``(X, y)`` and check the measurement-model contract.

    Checked: ``fit`` returns the model; the fitted model is a `MeasurementModel`;
    ``classes_`` are the sorted terrains of `y`; ``log_likelihoods`` and ``predict_proba``
    have shape (n_windows, n_classes) also for a single window; their columns are in
    ``classes_`` order (each class's training windows score highest in its own column, so
    `X`, `y` must be data the model can tell apart); ``log_likelihoods`` is finite or
    ``-inf`` on the training windows, an all-NaN row (not a row of zeros) for a window
    without any valid sample, and a window's row does not depend on the other windows of
    the call; ``predict_proba`` rows are probabilities summing to one (a window without any
    valid sample: all NaN or summing to one).

    Parameters
    ----------
    model : estimator
        Unfitted or fitted; a clone is fitted (`sklearn.base.clone`), the model is untouched.
    X : array_like, shape (n_windows, n_channels, length)
        Training windows, at least 4, all usable (the model must be able to score each).
    y : array_like of str, shape (n_windows,)

    Returns
    -------
    The fitted clone.

    Raises
    ------
    AssertionError
        Saying which part of the contract is broken.
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y).astype(str)
    if X.ndim != 3 or X.shape[0] < 4 or y.shape != (X.shape[0],):
        raise ValueError(f"X must be a panel of at least 4 windows with one label each in y, "
                         f"got X {X.shape} and y {y.shape}")
    fitted = clone(model)
    if fitted.fit(X, y) is not fitted:
        _fail(fitted, "fit must return the model itself")
    lacking = [m for m in ("fit", "predict_proba", "log_likelihoods")
               if not callable(getattr(fitted, m, None))]
    if lacking or not isinstance(fitted, MeasurementModel):
        _fail(fitted, f"it lacks {', '.join(lacking) or 'classes_'}")
    classes = np.asarray(fitted.classes_)
    if classes.ndim != 1 or classes.astype(str).tolist() != np.unique(y).tolist():
        _fail(fitted, f"classes_ must be the sorted terrains of y {np.unique(y).tolist()}, got "
                      f"{classes.tolist()}")
    n, k = X.shape[0], classes.size
    none = np.zeros(n, dtype=bool)
    ll = _check_table(fitted, "log_likelihoods", fitted.log_likelihoods(X), n, k)
    _check_loglik_values(fitted, ll, none)
    _check_proba_values(fitted, _check_table(fitted, "predict_proba", fitted.predict_proba(X), n, k),
                        none)
    _check_columns(fitted, ll, y)
    _check_table(fitted, "log_likelihoods", fitted.log_likelihoods(X[:1]), 1, k)
    _check_table(fitted, "predict_proba", fitted.predict_proba(X[:1]), 1, k)
    Xm = X.copy()
    missing = np.arange(n) % 2 == 1
    Xm[missing] = np.nan
    llm = _check_table(fitted, "log_likelihoods", fitted.log_likelihoods(Xm), n, k)
    _check_loglik_values(fitted, llm, missing)
    if not np.allclose(llm[~missing], ll[~missing], rtol=1e-9, atol=1e-9):
        _fail(fitted, "a window's log_likelihoods row changes with the other windows of the call")
    Pm = _check_table(fitted, "predict_proba", fitted.predict_proba(Xm), n, k)
    _check_proba_values(fitted, Pm, missing)
    return fitted
