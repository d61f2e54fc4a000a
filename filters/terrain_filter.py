"""Streaming Bayesian terrain filter: a thin stateful class over the HMM forward step.

`TerrainFilter` keeps ``p(z_t | y_{1:t})`` over the hypotheses (the known terrain classes, then
``"new"``) and advances it one step per call:

    predict:  p <- A.T @ p                          (A rows are "from" states)
    update:   p <- predict(p) * exp(l - max l), then renormalise

It is exact Bayes on the log-likelihoods it is given (validated against brute-force enumeration
of all state paths in the tests). Robustness (bounding one window's influence, tempering by
reliability) belongs where model outputs become log-likelihoods: see
:mod:`terrainest.filters.likelihood`.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from terrainest.filters.hmm import (
    HMMPosterior,
    check_probabilities,
    forward_step,
    map_index,
    check_transition_matrix,
    hmm_filter,
    stationary_distribution,
    sticky_transition_matrix,
)

__all__ = ["TerrainFilter", "NEW"]

#: Name of the "new terrain" hypothesis (reserved: not allowed as a class name).
NEW = "new"


def _check_class_name(name, existing: Sequence[str]) -> str:
    if not isinstance(name, str) or not name:
        raise ValueError(f"class names must be non-empty strings, got {name!r}")
    if name == NEW:
        raise ValueError(f"{NEW!r} is reserved for the new-terrain hypothesis; rename that class")
    if name in existing:
        raise ValueError(f"class names must be unique; {name!r} appears twice")
    return name




class TerrainFilter:
    """Discrete Bayes filter over terrain hypotheses with an optional "new terrain" hypothesis.

    Parameters
    ----------
    classes : sequence of str
        Known terrain classes (unique, non-empty, not ``"new"``).
    transition_matrix : array_like, shape (H, H), optional
        Row-stochastic over `hypotheses` (rows are "from" states). Default: a sticky matrix from
        :func:`terrainest.filters.hmm.sticky_transition_matrix` with `p_stay` (or
        `expected_duration` and `dt`), `method` and `new_entry_weight`.
    p_stay : float, optional
        Probability of staying on the same terrain per step; overrides `expected_duration`.
    expected_duration : float
        Expected time on one terrain (s); default 10 s (courses of 5-30 s segments).
    dt : float
        Time per step (s); default 1.5 s (seed B's window).
    new_terrain : bool
        Add the ``"new"`` hypothesis after the classes.
    initial_probs : array_like, shape (H,), or "stationary", optional
        Belief before the first step; default uniform. ``"stationary"``: the stationary
        distribution of the transition matrix (`terrainest.filters.hmm.stationary_distribution`;
        uniform when ``new_entry_weight = 1``), recomputed when a class is added, so that steps
        without measurements leave the belief where it is.
    method : {"exponential", "geometric"}
        How `p_stay` follows from `expected_duration` (see :func:`terrainest.filters.hmm.p_stay`).
    new_entry_weight : float
        Relative weight of jumping into ``"new"`` versus into one known class (default 1).

    Attributes
    ----------
    classes, hypotheses : tuple of str
    transition_matrix : ndarray, shape (H, H)
    n_steps, n_missing, n_rejected : int
        Steps taken (predict or update), steps without a measurement, measurements rejected
        because they ruled out every possible hypothesis (treated as no information).
    marginal_loglik : float
        Sum of the log normalisers of the informative updates (nats).
    last_status : str
        ``"updated"``, ``"missing"``, ``"rejected"`` or ``"predicted"`` for the last step.
    """

    def __init__(self, classes: Sequence[str], *, transition_matrix=None, p_stay: float | None = None,
                 expected_duration: float = 10.0, dt: float = 1.5, new_terrain: bool = True,
                 initial_probs=None, method: str = "exponential", new_entry_weight: float = 1.0):
        if isinstance(classes, str):
            raise ValueError("classes must be a sequence of class names, not a single string")
        names: list[str] = []
        for c in classes:
            names.append(_check_class_name(c, names))
        if not names:
            raise ValueError("classes must contain at least one class name")
        self.new_terrain = bool(new_terrain)
        self.p_stay = p_stay
        self.expected_duration = expected_duration
        self.dt = dt
        self.method = method
        self.new_entry_weight = new_entry_weight
        self._custom_transition = transition_matrix is not None
        if self._custom_transition and p_stay is not None:
            raise ValueError("give either transition_matrix or p_stay, not both")
        self._set_classes(tuple(names))
        H = len(self.hypotheses)
        if self._custom_transition:
            A = check_transition_matrix(transition_matrix, H)
        else:
            A = self._sticky(H)
        self._set_transition(A)
        self._stationary_initial = isinstance(initial_probs, str) and initial_probs == "stationary"
        if initial_probs is None:
            self._initial = None
        elif self._stationary_initial:
            self._initial = stationary_distribution(A)
        elif isinstance(initial_probs, str):
            raise ValueError(f"initial_probs must be probabilities or 'stationary', "
                             f"got {initial_probs!r}")
        else:
            self._initial = check_probabilities(initial_probs, H)
        self.reset()

    # -- construction helpers -------------------------------------------------------------------
    def _set_classes(self, classes: tuple[str, ...]) -> None:
        self.classes = classes
        self.hypotheses = classes + ((NEW,) if self.new_terrain else ())
        self._shape = (len(self.hypotheses),)

    def _sticky(self, H: int) -> np.ndarray:
        return sticky_transition_matrix(
            H, p_stay=self.p_stay, expected_duration=self.expected_duration, dt=self.dt,
            method=self.method, new_state=H - 1 if self.new_terrain else None,
            new_entry_weight=self.new_entry_weight,
        )

    def _set_transition(self, A: np.ndarray) -> None:
        self._A = A
        self._AT = np.ascontiguousarray(A.T)

    @property
    def transition_matrix(self) -> np.ndarray:
        """The (H, H) transition matrix (a copy; rows are "from" states)."""
        return self._A.copy()

    @property
    def n_hypotheses(self) -> int:
        return self._shape[0]

    # -- state ------------------------------------------------------------------------------------
    def reset(self) -> "TerrainFilter":
        """Return to the initial belief and zero the counters."""
        H = self._shape[0]
        self._p = np.full(H, 1.0 / H) if self._initial is None else self._initial.copy()
        self.n_steps = 0
        self.n_missing = 0
        self.n_rejected = 0
        self.marginal_loglik = 0.0
        self.last_status = "reset"
        return self

    @property
    def posterior(self) -> np.ndarray:
        """Current ``p(z_t | y_{1:t})`` over `hypotheses`, shape (H,) (a copy; sums to 1)."""
        return self._p.copy()

    @property
    def log_posterior(self) -> np.ndarray:
        """Natural log of `posterior` (``-inf`` where a hypothesis has probability 0)."""
        with np.errstate(divide="ignore"):
            return np.log(self._p)

    @property
    def map(self) -> str:
        """The estimated hypothesis (`terrainest.filters.map_index`: the most probable, and
        "new" only when more probable than not)."""
        return self.hypotheses[map_index(self._p, len(self.hypotheses) - 1 if self.new_terrain
                                         else None)]

    # -- steps ------------------------------------------------------------------------------------
    def _predict(self) -> None:
        p = self._AT @ self._p
        self._p = p / p.sum()
        self.n_steps += 1

    def predict(self) -> np.ndarray:
        """Advance one step without a measurement; return the new posterior (a copy)."""
        self._predict()
        self.last_status = "predicted"
        return self._p.copy()

    def update(self, log_likelihoods) -> bool:
        """Advance one step and condition on one measurement.

        Parameters
        ----------
        log_likelihoods : array_like, shape (H,), or None
            ``log p(y_t | z_t = h)`` in nats, one per hypothesis (any common offset). ``-inf``
            rules a hypothesis out. ``None`` or all NaN = no measurement: exactly
            :meth:`predict`. A measurement ruling out every hypothesis of non-zero predicted
            probability (e.g. all ``-inf``) is treated as no information (a predict step) and
            counted in `n_rejected`.

        Returns
        -------
        bool
            True when the measurement was used, False for missing or rejected ones (see
            `last_status`).

        Raises
        ------
        ValueError
            Wrong length, NaN mixed with numbers, or ``+inf``.
        """
        if log_likelihoods is None:
            self._predict()
            self.n_missing += 1
            self.last_status = "missing"
            return False
        x = np.asarray(log_likelihoods, dtype=float)
        if x.shape != self._shape:
            raise ValueError(
                f"log_likelihoods must have one value per hypothesis {self.hypotheses} "
                f"(shape {self._shape}), got shape {x.shape}"
            )
        m = float(x.max())
        if m != m:  # NaN somewhere
            if np.isnan(x).all():
                self._predict()
                self.n_missing += 1
                self.last_status = "missing"
                return False
            raise ValueError(
                "log_likelihoods mixes NaN with numbers; pass None or all NaN for a missing "
                "measurement and -inf for a ruled-out hypothesis"
            )
        if m == math.inf:
            raise ValueError("log_likelihoods contains +inf; log-likelihoods must be < +inf")
        step = forward_step(self._AT @ self._p, x)
        if step.status == "rejected":
            return self._reject()
        self._p = step.probs
        self.marginal_loglik += step.log_normaliser
        self.n_steps += 1
        self.last_status = "updated"
        return True

    def run(self, log_likelihoods) -> HMMPosterior:
        """Process a batch of steps at once (vectorised forward pass) and advance the state.

        Equivalent to calling :meth:`update` on every row (to rounding), but faster for long
        sequences; the filter ends in the same state with the same counters.

        Parameters
        ----------
        log_likelihoods : array_like, shape (T, H), or a sequence of rows / None

        Returns
        -------
        HMMPosterior
            ``filtered_probs[t]`` is the posterior after step t; ``predicted_probs[t]`` the
            belief before its measurement.
        """
        post = hmm_filter(self._p @ self._A, self._A, log_likelihoods)
        T = post.filtered_probs.shape[0]
        if T:
            self._p = post.filtered_probs[-1].copy()
            self.n_steps += T
            self.n_missing += int(post.missing.sum())
            self.n_rejected += int(post.rejected.sum())
            self.marginal_loglik += post.marginal_loglik
            self.last_status = ("missing" if post.missing[-1] else
                                "rejected" if post.rejected[-1] else "updated")
        return post

    def _reject(self) -> bool:
        self._predict()
        self.n_rejected += 1
        self.last_status = "rejected"
        return False

    # -- growing ----------------------------------------------------------------------------------
    def add_class(self, name: str, *, transition_matrix=None) -> "TerrainFilter":
        """Add a known class (e.g. an auto-labelled new terrain) after the existing classes.

        With ``new_terrain=True`` the current probability of ``"new"`` moves to the added class
        (the terrain that was "new" is now this class) and ``"new"`` restarts at 0; the same
        move is applied to the stored initial belief used by :meth:`reset`. With
        ``new_terrain=False`` the added class starts at probability 0. The transition matrix is
        rebuilt from the sticky parameters; if the filter was built with an explicit
        `transition_matrix`, pass the grown (H+1, H+1) matrix here.

        Returns
        -------
        self
        """
        _check_class_name(name, self.classes)
        H = self._shape[0]
        if self._custom_transition:
            if transition_matrix is None:
                raise ValueError(
                    "this filter was built with an explicit transition_matrix; pass the grown "
                    f"({H + 1}, {H + 1}) matrix to add_class(..., transition_matrix=...)"
                )
            A = check_transition_matrix(transition_matrix, H + 1)
        elif transition_matrix is not None:
            A = check_transition_matrix(transition_matrix, H + 1)
            self._custom_transition = True
        else:
            A = None

        def grow(p: np.ndarray) -> np.ndarray:
            if self.new_terrain:
                return np.concatenate([p[:-1], p[-1:], [0.0]])
            return np.concatenate([p, [0.0]])

        self._p = grow(self._p)
        if self._initial is not None:
            self._initial = grow(self._initial)
        self._set_classes(self.classes + (name,))
        self._set_transition(A if A is not None else self._sticky(H + 1))
        if self._stationary_initial:
            self._initial = stationary_distribution(self._A)
        return self

    def __repr__(self) -> str:
        return f"TerrainFilter(classes={self.classes!r}, new_terrain={self.new_terrain})"
