"""Fusion of several sensors' window measurements in one terrain-filter step, as pure functions.

The hidden state is the terrain hypothesis ``z`` (the known classes, then ``"new"``) and, under
``"new"``, each sensor's *look* of the never-seen terrain (`terrainest.filters.looks`). One step
takes the filtered belief of the last window and every sensor's `WindowMeasurement` of this one:

1. predict ``p^ = A.T p`` (rows of `FusionParams.transition` are "from" states);
2. per sensor: its reliability ``r = min(valid, p^ . observed)`` (the valid-sample fraction and the
   disturbance observers' reliability expected under the predicted belief); a window the pooled
   observer finds disturbed gives no novelty evidence (its "new" entry is set to 0); the row is
   floored (`terrainest.filters.floor_loglik`: one window moves the log-odds by at most
   ``log(1/floor)``) and tempered by ``w = clip(weight * r, 0, 1)`` (the sensor's fusion weight,
   or its solo weight when no other sensor measured the window: a window of reliability 0,
   lost, stuck or cut out, is not measured);
3. under "new", each sensor's row is scored under its predicted look belief, which the window
   then updates (a held look, ``look_memory``, or a Polya urn over the visit's mix, ``look_mix``);
4. with a fault prior (`FusionParams.fault_entry` > 0), each sensor is *healthy* or *faulty*, a
   sticky latent of its own: under "faulty" its window says nothing about the terrain (every
   hypothesis gets the same value, the window's novelty entry: how unlike every known class it
   looks), so the tempered row becomes ``log((1 - f^) exp(row) + f^ exp(novelty))`` with ``f^``
   the predicted probability of a fault. A window unlike anything known that only one sensor
   reads so is explained by that sensor's fault or by a new terrain that looks known to the
   others; `fault_prior` puts the fault's prior between the two from the sensors' look-alike
   probabilities, so that a lone departure of the sensor that a new terrain rarely moves alone
   is a fault, and of the one it often moves alone a new terrain. The health belief is kept
   per sensor and hypothesis (``P(faulty | z)``: a sensor read as faulty on the known terrain
   the others read is healthy under "new", and the two stay apart), carried along the terrain
   transitions as an interacting-multiple-model merge;
5. the tempered rows are summed and the sum corrects ``p^`` by `terrainest.filters.forward_step`
   (the same correction `hmm_filter` and `TerrainFilter` use); each sensor's fault probability
   is the posterior mean of its fault probability given the hypothesis.

With one sensor, weight 1, full reliability, no floor and no looks this is exactly the HMM forward
step (tested against `hmm_filter`); with looks it is the assumed-density filter of
`terrainest.filters.looks`. `FusionFilter` is the thin stateful class over `fuse_step`.
"""

from __future__ import annotations

from typing import Mapping, NamedTuple, Sequence

import numpy as np

from terrainest.filters.hmm import check_transition_matrix, forward_step, stationary_distribution
from terrainest.filters.likelihood import floor_loglik
from terrainest.filters.looks import new_loglik, predict_look_counts, predict_looks, urn_looks

__all__ = ["WindowMeasurement", "FusionParams", "FusionState", "WindowTerms", "fuse_terms",
           "fuse_step", "FusionFilter", "missing_measurement", "fault_prior", "fault_probabilities",
           "stuck_llr", "STUCK"]


class WindowMeasurement(NamedTuple):
    """What one sensor's front end says about one window.

    Attributes
    ----------
    t : float
        End time of the window (s).
    loglik : ndarray, shape (H,)
        ``log p(window | z = h)`` per hypothesis (nats, any common offset); all NaN when the
        sensor could not score the window (lost).
    valid : float
        Fraction in [0, 1] of the window's samples that were measured (not lost, not cut out).
    observed : ndarray, shape (H,), or None
        The disturbance observers' reliability in [0, 1] of the window under each hypothesis
        (the last entry, under "new", is the pooled observer's); None without observers.
    novelty : float
        The sensor's own log-likelihood ratio of "new" against the best known class (nats; NaN
        when lost), for reporting.
    stuck : float
        Fraction in [0, 1] of the window's time steps at which the sensor is stuck on its
        worst channel: a run of identical values longer than any in training
        (`terrainest.filters.DisturbanceObserver.stuck_length_`; a frozen or flat-lined
        signal).
    """

    t: float
    loglik: np.ndarray
    valid: float
    observed: np.ndarray | None
    novelty: float
    stuck: float = 0.0


def missing_measurement(t: float, n_hypotheses: int) -> WindowMeasurement:
    """A window with no information (lost sensor)."""
    return WindowMeasurement(float(t), np.full(n_hypotheses, np.nan), 0.0, None, float("nan"))


class FusionParams(NamedTuple):
    """Fixed parameters of the fusion step.

    Attributes
    ----------
    transition : ndarray, shape (H, H)
        Row-stochastic terrain transition matrix (rows are "from" states).
    new_terrain : bool
        The last hypothesis is "new".
    floor : float
        Likelihood floor in (0, 1).
    weights : dict of str -> float
        Per-sensor tempering exponent (fusion weight) in [0, 1].
    solo_weights : dict of str -> float
        Per-sensor exponent in a window that no other sensor measured (default: `weights`).
    look_priors : dict of str -> ndarray (H,) or None
        Per sensor, the log prior of a never-seen terrain's looks (``[like class 0, ..., like
        none]``, `terrainest.filters.look_prior`); None for a sensor scored without looks.
    look_mix : float or None
        Concentration of the Polya urn of looks; None to hold one look (`look_memory`).
    look_memory : float
        Probability that a held look is kept from one window to the next.
    novelty_min_reliability : float
        Windows the pooled observer finds less reliable than this give no novelty evidence.
    fault_entry : float
        Probability per window that a healthy sensor becomes faulty (0: sensors are always
        healthy, and the step is the one without health; `fault_prior`).
    fault_stay : float
        Probability per window that a faulty sensor stays faulty.
    stuck_llr : dict of str -> float
        Per sensor, the log-likelihood ratio faulty : healthy of a stuck window (nats,
        `stuck_llr`); a sensor not in it takes 0 (no evidence).
    """

    transition: np.ndarray
    new_terrain: bool = True
    floor: float = 0.05
    weights: Mapping[str, float] = {}
    solo_weights: Mapping[str, float] = {}
    look_priors: Mapping[str, np.ndarray | None] = {}
    look_mix: float | None = 1.0
    look_memory: float = 0.0
    novelty_min_reliability: float = 0.95
    fault_entry: float = 0.0
    fault_stay: float = 0.0
    stuck_llr: Mapping[str, float] = {}


#: Share of a window's time steps stuck that makes it a stuck window.
STUCK = 0.5


def stuck_llr(n_windows: int, n_stuck: int = 0) -> float:
    """Log-likelihood ratio faulty : healthy of a stuck window, in nats.

    A healthy sensor is stuck in a window with probability ``(n_stuck + 1) / (n_windows + 2)``
    (Laplace's rule on its `n_windows` training windows, `n_stuck` of them stuck: none, when
    the stuck threshold is longer than every run in training); a faulty one with probability
    1/2 (no preference between the faults that freeze a sensor and those that distort it). A
    window that is not stuck is not counted as evidence either way: the faults that distort a
    sensor are left to the novelty branch.
    """
    n, k = int(n_windows), int(n_stuck)
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= n_stuck <= n_windows, got {n_stuck!r} of {n_windows!r}")
    return float(np.log(0.5) - np.log((k + 1.0) / (n + 2.0)))


def fault_prior(transition: np.ndarray, look_alikes: Mapping[str, float]) -> tuple[float, float]:
    """``(fault_entry, fault_stay)`` for sensors with the given look-alike probabilities under a
    terrain `transition` whose last state is "new".

    A new terrain, entered with probability ``e`` per window from a known one (the mean over the
    known terrains), moves sensor ``s`` alone (``s`` sees it as new, every other sensor as the
    known terrain the robot is on, one of ``K``) with probability ``l_s = (1 - rho_s)
    prod_{o != s} rho_o / K``, ``rho`` the look-alike probabilities (`terrainest.filters.look_prior`).
    A sensor's fault is the other explanation of a lone departure, and a simpler one: under
    "new" the other sensors' looks of the never-seen terrain are learnt over the visit, which
    costs about ``log n`` nats after ``n`` windows (the Polya urn's predictive), while under a
    fault they read the terrain itself. So a lone departure of ``n`` windows is a fault once
    ``n > l_s / (fault_entry / e)``. The fault is entered with probability ``e sqrt(l_min
    l_max) / n_visit``, ``n_visit = 1 / (1 - a)`` the mean windows of a visit to a terrain (``a``
    the mean probability of staying on a known one): a lone departure of the sensor that a new
    terrain rarely moves alone becomes a fault after ``n_visit sqrt(l_min / l_max)`` windows,
    one of the sensor it often moves alone only after ``n_visit sqrt(l_max / l_min)``, and with
    equal look-alikes after a visit's mean length. Several sensors departing together are a new
    terrain (two faults at once cost the square). A fault ends as rarely as one begins
    (``fault_stay = 1 - fault_entry``); the health belief comes back on the evidence of windows
    the sensor reads as the others do. With fewer than two sensors a fault and a new terrain
    cannot be told apart: ``(0, 0)``.

    Parameters
    ----------
    transition : ndarray, shape (H, H)
        Row-stochastic, the last state "new".
    look_alikes : dict of str -> float
        Per sensor, the probability in [0, 1] that a new terrain looks like a known one to it.
    """
    A = np.asarray(transition, dtype=float)
    rho = np.array([float(v) for v in look_alikes.values()])
    if rho.size < 2 or A.shape[0] < 2:
        return 0.0, 0.0
    if not np.all((rho >= 0) & (rho <= 1)):
        raise ValueError(f"look-alike probabilities must be in [0, 1], got {dict(look_alikes)!r}")
    known = np.arange(A.shape[0] - 1)
    lone = np.array([(1.0 - rho[i]) * np.prod(np.delete(rho, i) / known.size)
                     for i in range(rho.size)])
    visit = 1.0 / max(1.0 - float(A[known, known].mean()), 1e-12)
    entry = float(A[known, -1].mean() * np.sqrt(lone.min() * lone.max()) / visit)
    return entry, 1.0 - entry


class WindowTerms(NamedTuple):
    """The parts of one fusion step, for diagnostics and the belief trace.

    Attributes
    ----------
    total : ndarray, shape (H,), or None
        Sum of the tempered rows (None when no sensor contributed).
    rows : dict of str -> ndarray (H,)
        Each sensor's floored, untempered row (its own view; "new" scored under its looks).
    weights : dict of str -> float
        The tempering exponent each sensor's window received (0 when lost).
    faulty : dict of str -> ndarray (H,)
        Per sensor in the health model: the probability that it is faulty given each
        hypothesis and the window; a sensor not in it keeps its predicted fault probability.
    predicted_faults : dict of str -> ndarray (H,)
        Every sensor's predicted fault probability given each hypothesis (the health model
        only).
    """

    total: np.ndarray | None
    rows: dict[str, np.ndarray]
    weights: dict[str, float]
    faulty: dict[str, np.ndarray] = {}
    predicted_faults: dict[str, np.ndarray] = {}


class FusionState(NamedTuple):
    """The filter's state after a step.

    Attributes
    ----------
    probs : ndarray, shape (H,)
        ``p(z_t | windows_{1:t})``.
    looks : dict of str -> ndarray (H,)
        Per sensor with looks: the visit's soft look counts (`look_mix`) or the filtered log
        belief over the held look (`look_memory`).
    terms : WindowTerms or None
        How the step that made this state was composed (None before any step).
    faults : dict of str -> ndarray (H,), or None
        Per sensor, the probability that it is faulty given each hypothesis (None or a missing
        sensor: 0); `fault_probabilities` gives the marginal.
    """

    probs: np.ndarray
    looks: dict[str, np.ndarray]
    terms: WindowTerms | None = None
    faults: dict[str, np.ndarray] | None = None


def fault_probabilities(state: FusionState) -> dict[str, float]:
    """Each sensor's probability of being faulty after the state's window (empty without the
    health model)."""
    return {s: float(np.clip(state.probs @ f, 0.0, 1.0)) for s, f in (state.faults or {}).items()}


def _reliability(m: WindowMeasurement, predicted: np.ndarray, new_terrain: bool) -> tuple[float, float]:
    """The window's reliability and how undisturbed the pooled observer finds it."""
    valid = float(m.valid)
    if m.observed is None:
        return valid, valid
    observed = float(predicted @ m.observed)
    # Whether to withhold novelty evidence is judged under "new", by the pooled observer: what
    # the current terrain's observer flags may be the new terrain's texture. The observer counts
    # lost samples too, which the novelty model already allows for.
    judged = float(m.observed[-1]) if new_terrain else observed
    return min(valid, observed), min(1.0, judged + (1.0 - valid))


def _predicted_looks(state: FusionState, sensor: str, prior: np.ndarray, params: FusionParams,
                     stay: float, enter: float) -> tuple[np.ndarray, np.ndarray]:
    """(predicted log look belief, the look state to keep if the window is not measured)."""
    if params.look_mix is not None:
        counts = predict_look_counts(state.looks.get(sensor), prior.size, stay, enter)
        return urn_looks(prior, counts, float(params.look_mix)), counts
    q = predict_looks(state.looks.get(sensor), prior, stay, enter, float(params.look_memory))
    return q, q


def fuse_terms(state: FusionState, measurements: Mapping[str, WindowMeasurement],
               params: FusionParams) -> tuple[np.ndarray, WindowTerms, dict[str, np.ndarray]]:
    """Steps 1-3 of the module docstring: the predicted belief, the window's terms and the
    sensors' updated look states.

    Returns
    -------
    predicted : ndarray, shape (H,)
    terms : WindowTerms
    looks : dict of str -> ndarray
    """
    A = params.transition
    post = state.probs
    predicted = post @ A
    stay = enter = 0.0
    if params.new_terrain:  # the mass that stays on a new terrain and that enters one
        stay, enter = float(post[-1] * A[-1, -1]), float(post[:-1] @ A[:-1, -1])
    total = np.zeros(post.size)
    present = False
    rows, weights, looks = {}, {}, dict(state.looks)
    predicted_faults, faulty = _predicted_faults(state, measurements, params), {}
    scored = {s: _reliability(m, predicted, params.new_terrain) for s, m in measurements.items()
              if not np.isnan(np.asarray(m.loglik, float)).all()}
    measured = [s for s, (rel, _) in scored.items() if rel > 0]  # with some reliable samples
    for s, m in measurements.items():
        if s in predicted_faults and m.stuck >= STUCK:
            faulty[s] = _stuck(predicted_faults[s], params.stuck_llr.get(s, 0.0))
        prior = params.look_priors.get(s)
        q_pred = None
        if prior is not None:
            q_pred, looks[s] = _predicted_looks(state, s, prior, params, stay, enter)
        ll = np.asarray(m.loglik, dtype=float)
        if np.isnan(ll).all():
            rows[s], weights[s] = ll, 0.0
            continue
        rel, undisturbed = scored[s]
        ll = ll.copy()
        if params.new_terrain and undisturbed < params.novelty_min_reliability:
            ll[-1] = 0.0  # a bumped or stuck window looks unusual: no novelty evidence
        ll = floor_loglik(ll, params.floor)
        base = params.weights.get(s, 1.0)
        if measured == [s]:
            base = params.solo_weights.get(s, base)
        w = float(np.clip(base * rel, 0.0, 1.0))
        contribution = w * ll
        novelty = float(contribution[-1]) if params.new_terrain else float("nan")
        if q_pred is not None and w > 0:
            # the window under each look: like class k, class k's; like none, the novelty
            contribution[-1], log_q = new_loglik(q_pred, contribution)
            looks[s] = looks[s] + w * np.exp(log_q) if params.look_mix is not None else log_q
            ll[-1] = new_loglik(q_pred, ll)[0]  # the sensor's own view, untempered
        if w > 0 and s in predicted_faults and np.isfinite(novelty):
            contribution, faulty[s] = _with_fault(contribution, novelty,
                                                  faulty.get(s, predicted_faults[s]))
        rows[s], weights[s] = ll, w
        if w > 0:
            total += contribution
            present = True
    terms = WindowTerms(total if present else None, rows, weights, faulty, predicted_faults)
    return predicted, terms, looks


def _predicted_faults(state: FusionState, measurements: Mapping[str, WindowMeasurement],
                      params: FusionParams) -> dict[str, np.ndarray]:
    """Every sensor's predicted fault probability given each hypothesis, (H,) (empty without a
    fault prior): the health carried along each terrain transition (an interacting-multiple-model
    merge of the terrain's predecessors), then the health chain's own step."""
    if params.fault_entry <= 0:
        return {}
    post, A = state.probs, params.transition
    predicted = post @ A
    before = dict(state.faults or {})
    out = {}
    for s in {**before, **dict.fromkeys(measurements)}:
        f = before.get(s)
        carried = np.zeros(post.size) if f is None else \
            np.divide((post * f) @ A, predicted, out=np.zeros(post.size), where=predicted > 0)
        out[s] = np.clip(carried * params.fault_stay + (1.0 - carried) * params.fault_entry, 0.0, 1.0)
    return out


def _stuck(fault: np.ndarray, llr: float) -> np.ndarray:
    """Fault probabilities (H,) after a stuck window: prior odds times ``exp(llr)``."""
    odds = np.exp(llr)
    return np.clip(fault * odds / (fault * odds + 1.0 - fault), 0.0, 1.0)


def _with_fault(contribution: np.ndarray, novelty: float,
                fault: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A sensor's tempered row under its health, ``log((1 - f_h) exp(row_h) + f_h exp(novelty))``
    with ``f_h`` its predicted fault probability given hypothesis ``h``, and the probability
    that it is faulty given each hypothesis and the window (both (H,))."""
    with np.errstate(divide="ignore"):  # a sensor certainly faulty (or healthy): a branch is -inf
        healthy = np.log1p(-fault) + contribution
        bad = np.log(fault) + novelty
    row = np.logaddexp(healthy, bad)
    return row, np.exp(bad - row)


def fuse_step(state: FusionState, measurements: Mapping[str, WindowMeasurement],
              params: FusionParams) -> tuple[FusionState, float]:
    """One filter step over every sensor's measurement of a window.

    Parameters
    ----------
    state : FusionState
        After the last window.
    measurements : dict of str -> WindowMeasurement
        This window, per sensor (any subset; a lost window has an all-NaN `loglik`).
    params : FusionParams

    Returns
    -------
    state : FusionState
        After this window (`terms` says how it was composed).
    log_normaliser : float
        ``log p(window | earlier windows)`` up to the rows' offsets (0 when nothing was
        measured or the window was rejected).
    """
    predicted, terms, looks = fuse_terms(state, measurements, params)
    step = forward_step(predicted, terms.total)
    faults = None
    if terms.predicted_faults:
        faults = dict(terms.predicted_faults)
        faults.update(terms.faulty)
    return FusionState(step.probs, looks, terms, faults), step.log_normaliser


class FusionFilter:
    """A thin stateful class over `fuse_step`.

    Parameters
    ----------
    params : FusionParams
    initial_probs : array_like, shape (H,), optional
        Belief before the first window; default the stationary law of the transition matrix
        (so windows without measurements leave the belief where it is).
    """

    def __init__(self, params: FusionParams, initial_probs: Sequence[float] | None = None) -> None:
        A = check_transition_matrix(params.transition)
        self.params = params._replace(transition=A)
        p0 = stationary_distribution(A) if initial_probs is None else np.asarray(initial_probs, float)
        if p0.shape != (A.shape[0],) or not np.isclose(p0.sum(), 1.0) or (p0 < 0).any():
            raise ValueError(f"initial_probs must be {A.shape[0]} probabilities summing to 1")
        self.prior = p0.copy()
        self.state = FusionState(p0.copy(), {})
        self.marginal_loglik = 0.0

    @property
    def posterior(self) -> np.ndarray:
        """The current belief over the hypotheses, shape (H,) (a copy); `prior` is the belief
        before any window."""
        return self.state.probs.copy()

    def update(self, measurements: Mapping[str, WindowMeasurement]) -> np.ndarray:
        """Advance one window; returns the new posterior (a copy)."""
        self.state, lz = fuse_step(self.state, measurements, self.params)
        self.marginal_loglik += lz
        return self.posterior

    def grow(self, params: FusionParams) -> "FusionFilter":
        """Add a known class before "new" (an auto-labelled terrain): the mass of "new" moves to
        it, "new" restarts at 0, and every look starts from its prior again."""
        A = check_transition_matrix(params.transition)
        p = self.state.probs
        if A.shape[0] != p.size + 1:
            raise ValueError(f"the grown transition matrix must be {p.size + 1} x {p.size + 1}, "
                             f"got {A.shape}")
        grown = np.concatenate([p[:-1], p[-1:], [0.0]]) if params.new_terrain else np.append(p, 0.0)
        self.params = params._replace(transition=A)
        self.prior = stationary_distribution(A)
        faults = {s: np.concatenate([f[:-1], f[-1:], f[-1:]]) if params.new_terrain else
                  np.append(f, 0.0) for s, f in (self.state.faults or {}).items()}
        self.state = FusionState(grown, {}, None, faults or None)
        return self
