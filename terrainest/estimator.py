"""`TerrainEstimator`: measurement models of several sensors fused by a Bayesian terrain filter.

Before windows are cut, bumps found by the pooled `terrainest.filters.DisturbanceObserver` or an
`terrainest.filters.ExcursionDetector` are cut out of every sensor's signal (marked lost), in
training and in use alike. Per window of ``window`` seconds (every ``hop`` seconds), each
sensor's `SensorModel` gives a log-likelihood per hypothesis (known classes, then "new"; the
novelty law of partly lost windows is calibrated on training windows with gaps cut into them).
These are made robust where model outputs become likelihoods:

1. a floor (`terrainest.filters.floor_loglik`) bounds the log-odds one window can add, so a bump
   cannot flip a confident belief;
2. tempering by the window's reliability (its valid-sample fraction), so a half-lost window
   counts half and a lost one not at all;
3. tempering by a per-sensor fusion weight learned in `fit` from out-of-fold predictions (the
   exponent that minimises the log loss of the fused per-window posterior; folds are whole
   recordings when there are enough, `terrainest.fusion`), so a miscalibrated or correlated
   sensor is discounted instead of multiplied in blindly. A sensor whose weight comes out 0
   does not count. The fused weights are then checked: the filter runs over random courses
   spliced from held-out stretches, and when one sensor alone is more accurate there than the
   fusion (its errors persist along runs, which the per-window loss cannot see), that sensor
   alone is used (`fusion_check_`).

The sum over sensors goes to a `terrainest.filters.TerrainFilter` (exact Bayes on what it is
given, sticky transitions from ``expected_duration``). When "new" is the most probable
hypothesis for long enough, the estimator creates a new class by seed B's section IV rules:
windows judged new are buffered; once ``min_new_windows`` (30) are buffered and the last two
consecutive windows agree, the class ``new_1`` (``new_2``, ...) is created from the buffer, every
sensor's model is retrained with it, and it is labelled with its estimated physical properties.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from terrainest._rng import as_generator
from terrainest.alignment import window_grid, windows_at
from terrainest.belief import PROPERTY_NAMES, BeliefTrace, catalogue_properties
from terrainest.filters.disturbance import DisturbanceObserver
from terrainest.filters.excursion import ExcursionDetector
from terrainest.filters.likelihood import floor_loglik
from terrainest.filters.looks import (look_prior, new_loglik, predict_look_counts, predict_looks,
                                      urn_looks)
from terrainest.filters.properties import PropertyFilter
from terrainest.filters.terrain_filter import TerrainFilter
from terrainest.fusion import course_indices, filtered_accuracy, fold_ids, fusion_weights
from terrainest.measurement import SensorModel
from terrainest.recording import Recording
from terrainest.reliability import (observed_reliability, observer_keys, observer_signals,
                                    stream_reliability)

__all__ = ["TerrainEstimator", "default_sensors", "BeliefTrace", "PROPERTY_NAMES", "DEFAULT_LOOK_ALIKE", "catalogue_properties"]

NEW = "new"
LEAD_IN = 1.0  # s of signal before a window that the disturbance observer sees first
NOVELTY_MIN_RELIABILITY = 0.95  # windows more disturbed than this give no novelty evidence
_PROPERTY_FLOOR_STD = np.array([0.1, 0.05, 0.0002])


#: Look-alike probabilities of the default sensors not named in `TerrainEstimator`'s
#: ``look_alike`` (see there); the others get `terrainest.measurement.FeatureNovelty`'s 0.5.
DEFAULT_LOOK_ALIKE: dict[str, float] = {"leg": 0.9}


def default_sensors() -> dict[str, Any]:
    """Fresh unfitted default measurement models by sensor name (``"leg"``, ``"whisker"``)."""
    from terrainest.models.eigen import EigenFeatureClassifier
    from terrainest.models.esn import EchoStateClassifier

    return {"leg": EchoStateClassifier(readout="onehot"),
            "whisker": EigenFeatureClassifier(log_eigenvalues=True, C=10.0)}


class TerrainEstimator:
    """Terrain as a latent state: per-sensor measurement models fused by a Bayesian filter.

    Parameters
    ----------
    sensors : dict of str -> classifier, optional
        Unfitted measurement models by sensor name. Default:
        ``{"leg": EchoStateClassifier(readout="onehot"),
        "whisker": EigenFeatureClassifier(log_eigenvalues=True, C=10.0)}``. The whisker's
        readout takes the logarithm of the eigenvalues (their spread within one terrain is
        multiplicative, see `terrainest.models.eigen.eigen_features`; the novelty model used
        them already) with weaker regularisation, instead of seed B's raw eigenvalues with
        ``C=1``. In ``terrainest evaluate --protocol filter`` (seeds 0 / 1 / 2 / 3, one
        training recording per terrain) it classifies 91.2 / 89.9 / 90.0 / 89.5% of clean
        windows on its own, against 73.8 / 78.3 / 72.7 / 76.3% with
        ``EigenFeatureClassifier()``, and 85.0 / 88.3 / 84.8 / 85.1% of the windows it sees
        under 20% dropout and bumps, against 64.2 / 74.3 / 67.5 / 68.3%.
        With log eigenvalues, ``C=1`` called 0.4-2.2 points fewer carpet windows new under
        faults (seeds 0-3, `new_entry_weight` 0.3), and ``C=100`` did as well as 10 (seeds 0
        and 1, weight 1).
    window : float
        Window length in s (seed B: 1.5 s).
    hop : float, optional
        Time between window starts in s; default half the window (50% overlap: twice the
        updates for the same window length, which halves the switch latency and measured better
        under sensor loss and bumps in the ``filter`` protocol than no overlap).
    new_terrain : bool
        Keep a "new terrain" hypothesis.
    expected_duration : float
        Expected time on one terrain in s (sets the filter's stickiness).
    new_entry_weight : float
        How likely a switch goes to a never-seen terrain rather than to one given known one
        (`terrainest.filters.TerrainFilter`'s `new_entry_weight`; default 1). With a mix of
        looks learnt over the visit (`look_mix`, the default) or held looks (`look_memory`)
        this entry cost is paid once per visit; with looks drawn afresh every window it is paid
        in every window (with ``look_mix=None``, 0.3 cut the ``filter`` protocol's carpet
        recall with dropout and bumps from 77.8% to 68.4%, seed 0). Larger values let a visit
        to a never-seen terrain be called new sooner, and a run of unusual windows on a known
        one too (most of the errors on known terrain: "new" on a grass whose draw neither
        sensor's training saw, or for a few windows after a switch). In the ``filter``
        protocol's courses with a never-seen terrain, a switch goes to it three times as often
        as to one given known terrain (none in its other courses). Chosen on seeds 0-9 of that
        protocol with six training recordings of 100 s per terrain and the leg's look-alike
        0.9, replaying its courses with each weight (the replay reproduces ``terrainest
        evaluate --protocol filter --seed 9``): weights 0.7 / 1 / 1.5 / 2 gave, with dropout
        and bumps, carpet called new in at least 90.6 / 91.4 / 91.8 / 92.1% of its windows,
        fused accuracy 97.67 / 97.51 / 97.26 / 97.10% on average and 95.81 / 95.24 / 94.44 /
        94.19% on the worst seed, and false "new" on known terrain at most 3.3 / 3.8 / 3.9 /
        4.1%. 1 keeps a point of margin on the carpet; 0.5 called 87.6% of it new (seed 3,
        three recordings).
    floor : float
        Likelihood floor in (0, 1): one window moves the log-odds by at most ``log(1/floor)``.
    fusion_weights : "auto" or dict of str -> float
        Per-sensor tempering exponents; "auto" learns them from out-of-fold predictions.
    auto_label : bool
        Create new classes from windows judged new (seed B section IV).
    min_new_windows : int
        Buffered new windows needed before a class is created (seed B: 30).
    retrain_every : int
        Retrain after this many further windows of a created class (seed B: 20).
    max_per_class : int
        Training windows kept per class (a seeded subsample; seed B balances at N = 200).
    n_folds : int
        Folds (contiguous time blocks of every recording) for learning the fusion weights.
    disturbance : bool
        Fit `terrainest.filters.DisturbanceObserver` per sensor and terrain on the training
        signals; a window's reliability is then the smaller of its valid fraction and the
        observers' reliability (bumps, stuck or flat-lined samples) expected under the
        predicted belief (what is a bump on the floor is texture on cobblestone).
    excise : bool
        Cut bumps out before measuring: time steps flagged by the pooled disturbance observer
        (when `disturbance`) or by an `terrainest.filters.ExcursionDetector` (a gate per tail,
        which finds bumps on one-sided impulsive signals such as a whisker on stones) are
        marked lost, in the training recordings and in use alike, so the measurement models see
        the same cut signals they were trained on. A cut window then counts as a partly lost
        one (tempered by its valid fraction) instead of a corrupted one.
    look_alike : dict of str -> float, optional
        Per sensor, the probability that a never-seen terrain looks known to it
        (`terrainest.measurement.FeatureNovelty`). Default: `DEFAULT_LOOK_ALIKE` for the
        default sensors (the leg: 0.9), 0.5 for every other sensor. Smaller is bolder: 0.3 for
        the whisker raised the ``filter`` protocol's new-terrain recall from 82% to 90% (seed 0,
        measured before the running median was strided) but, with little training data, lets a
        poorly generalising sensor call known terrain new (the 30 s training of
        tests/terrainest/test_faults_protocol.py: fused 55% against 81%). The leg's 0.9: its
        novelty evidence (spectral features of the foot force) does not tell the ``filter``
        protocol's never-seen carpet from known terrain (area under the ROC curve 0.45-0.49 on
        seeds 0-9, the whisker's 0.98), so at 0.5 it voted against "new" on the carpet. Over
        seeds 0-9 of that protocol (three recordings of 100 s per terrain, `new_entry_weight`
        2) 0.9 raised the worst share of carpet windows called new with dropout and bumps from
        91.0% to 92.7% and the mean fused accuracy with faults from 96.77% to 96.88%.
    look_memory : float
        Probability in [0, 1] that a never-seen terrain's look is kept from one window to the
        next (`terrainest.filters.looks`): under "new", each sensor's look (like which known
        class, or like none) is a latent of the terrain, filtered alongside it. Held (1), a
        sensor that sees a never-seen carpet as floor stops voting against "new" once its look
        is learnt, and the sensor that tells the carpet apart decides; drawn afresh every window
        (0), every window is scored by the per-window look-alike mixture, and a sensor that
        cannot see the new terrain votes against "new" in every window. Held looks alone also
        let one sensor's run of unusual windows on a known terrain (the whisker on grass) call
        "new" without the other's veto; `new_entry_weight` makes that entry costly. Measured
        with ``terrainest evaluate --protocol filter`` (never-seen carpet called new / false
        "new" on known terrain in the same courses), ``look_memory=1, new_entry_weight=0.01``:
        seed 0 88.1% / 4.0%, seed 1 98.1% / 2.7% (dropout + bumps 96.7% / 96.7%); with 0.02:
        89.7% / 4.7% and 98.1% / 3.3% (both with the novelty calibration before per-class
        laws). Not the default: a poorly trained sensor then calls known terrain new unopposed
        (30 s of training per terrain, tests/terrainest/test_faults_protocol.py: fused 33%
        against the leg's 81% alone). Above 0 it needs ``look_mix=None``.
    look_mix : float or None
        Concentration ``alpha`` > 0 of a never-seen terrain's mix of looks
        (`terrainest.filters.urn_looks`; default 1; exclusive with `look_memory`: set
        ``look_mix=None`` to use that, or to score every window by the per-window look-alike
        mixture). The terrain has a latent mix of looks per sensor, drawn from
        ``Dirichlet(alpha prior)`` on entry, and every window's look is drawn from it: a sensor
        to which a carpet is floor in some windows and brick in others stops voting against
        "new" once the mix is learnt. Large ``alpha`` is the per-window mixture.

        Measured with ``terrainest evaluate --protocol filter --seed N`` on the defaults (carpet
        never seen; six training recordings of 100 s per terrain, the protocol's default). On
        seeds 0-9, on which `new_entry_weight` and the leg's look-alike were chosen: carpet
        called new with 20% dropout and bumps in 91.4-97.7% of its windows, on clean courses
        in 98.8-100%; false "new" on known terrain at most 3.8% in any condition; fused
        accuracy with dropout and bumps 95.24-98.22%. On seeds 10-17, run after the choices:
        carpet called new with faults in 90.9-93.9%, clean 98.1-100%; false "new" at most 4.5%;
        fused with faults 95.45-98.00%. ``alpha`` was chosen on seeds 0 and 1 (0.5 to 4, with
        `new_entry_weight` 0.2 to 3) with one training recording of 300 s per terrain; the
        defaults before it (seed B's raw eigenvalues with ``C=1`` for the whisker,
        `new_entry_weight` 0.3) called 82.7 / 90.6 / 83.9 / 81.3% of the carpet new with faults
        on seeds 0-3.
    random_state : int, Generator or None

    Attributes
    ----------
    classes_ : tuple of str
        Known classes, including created ones.
    models_ : dict of str -> SensorModel
    fusion_weights_ : dict of str -> float
    fusion_check_ : dict or None
        With learnt weights and several sensors: the filtered accuracy (``filtered_accuracy``)
        of the fused weights and of every sensor alone over random courses of held-out windows,
        the folds used (``folds``: whole recordings or time blocks) and which was kept
        (``chosen``: "fused", or the sensor alone that beat the fusion).
    excisers_ : dict of str -> ExcursionDetector
        Per sensor (when `excise`).
    observers_ : dict of str -> dict of str -> DisturbanceObserver
        Per sensor (when `disturbance`): one observer per known terrain and a pooled one
        (key ``""``) used under "new" and created classes.
    class_properties_ : dict of str -> ndarray (3,)
        Physical properties of every class with known ones (catalogue or estimated).
    """

    def __init__(self, *, sensors: Mapping[str, Any] | None = None, window: float = 1.5,
                 hop: float | None = None, new_terrain: bool = True,
                 expected_duration: float = 15.0, floor: float = 0.05,
                 fusion_weights: "str | Mapping[str, float]" = "auto", auto_label: bool = True,
                 min_new_windows: int = 30, retrain_every: int = 20, max_per_class: int = 500,
                 n_folds: int = 3, disturbance: bool = True, excise: bool = True,
                 look_alike: Mapping[str, float] | None = None, look_memory: float = 0.0,
                 look_mix: float | None = 1.0, new_entry_weight: float = 1.0,
                 random_state: Any = None) -> None:
        self.sensors = sensors
        self.window = window
        self.hop = hop
        self.new_terrain = new_terrain
        self.expected_duration = expected_duration
        self.floor = floor
        self.fusion_weights = fusion_weights
        self.auto_label = auto_label
        self.min_new_windows = min_new_windows
        self.retrain_every = retrain_every
        self.max_per_class = max_per_class
        self.n_folds = n_folds
        self.disturbance = disturbance
        self.excise = excise
        self.look_alike = look_alike
        self.look_memory = look_memory
        self.look_mix = look_mix
        self.new_entry_weight = new_entry_weight
        self.random_state = random_state

    # -- validation -------------------------------------------------------------------------------
    def _check_params(self) -> None:
        for name in ("window", "expected_duration"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number of seconds, got {v!r}")
        if self.hop is not None and not (math.isfinite(self.hop) and self.hop > 0):
            raise ValueError(f"hop must be a positive number of seconds, got {self.hop!r}")
        if self.look_alike is not None:
            if not isinstance(self.look_alike, Mapping):
                raise ValueError(f"look_alike must be a dict of sensor name -> probability, got "
                                 f"{self.look_alike!r}")
            for name, v in self.look_alike.items():
                if not (isinstance(v, (int, float)) and 0.0 <= v < 1.0):
                    raise ValueError(f"look_alike[{name!r}] must be in [0, 1), got {v!r}")
        nw = self.new_entry_weight
        if isinstance(nw, bool) or not (isinstance(nw, (int, float)) and math.isfinite(nw) and nw > 0):
            raise ValueError(f"new_entry_weight must be a positive number, got {nw!r}")
        lm = self.look_memory
        if isinstance(lm, bool) or not (isinstance(lm, (int, float)) and 0.0 <= lm <= 1.0):
            raise ValueError(f"look_memory must be a probability in [0, 1], got {lm!r}")
        mix = self.look_mix
        if mix is not None:
            if isinstance(mix, bool) or not (isinstance(mix, (int, float)) and math.isfinite(mix) and mix > 0):
                raise ValueError(f"look_mix must be None or a positive number, got {mix!r}")
            if lm > 0:
                raise ValueError("look_memory and look_mix are two models of a never-seen terrain's "
                                 "look; set one of them (look_memory=0 or look_mix=None)")
        if not (0 < self.floor < 1):
            raise ValueError(f"floor must be in (0, 1), got {self.floor!r}")
        for name in ("min_new_windows", "retrain_every", "max_per_class", "n_folds"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (2 if name == "n_folds" else 1):
                raise ValueError(f"{name} must be a positive integer (n_folds >= 2), got {v!r}")

    @property
    def hop_seconds(self) -> float:
        """Time between window starts in s (`hop`, else half the `window`)."""
        return float(self.hop if self.hop is not None else 0.5 * self.window)

    def _sensor_specs(self) -> dict[str, Any]:
        sensors = default_sensors() if self.sensors is None else dict(self.sensors)
        if not sensors:
            raise ValueError("sensors must name at least one measurement model")
        return sensors

    # -- fit ----------------------------------------------------------------------------------------
    def fit(self, recordings: Mapping[str, Sequence[Recording]]) -> "TerrainEstimator":
        """Learn every sensor's measurement model, its novelty calibration and the fusion weights.

        Parameters
        ----------
        recordings : dict of str -> list of Recording
            Labelled recordings per sensor name (every sensor of `sensors` that is given is
            fitted; sensors without recordings are dropped). Recordings at the same list
            position of different sensors are taken as time-aligned when their time spans
            agree, which lets the fusion weights see the sensors' correlation. Give several
            recordings per terrain where you can (other runs, days, patches of ground): the
            models then learn how a terrain varies between recordings, not one draw of it. In
            ``terrainest evaluate --protocol filter`` (seeds 0-7) three recordings of 100 s
            per terrain instead of one of 300 s raised fused accuracy with 20% dropout and
            bumps from 96.5% to 96.9% on average (seed 3: 94.95% to 97.23%; three seeds lost
            0.2-0.6 points) and the worst false "new" from 4.4% to 3.9%; with the defaults
            of now, over seeds 0-9, six of 100 s instead of three lowered the worst false
            "new" from 6.2% to 3.8% (fused accuracy with faults 97.51% against 97.33%).
        """
        self._check_params()
        specs = self._sensor_specs()
        if not isinstance(recordings, Mapping) or not recordings:
            raise ValueError("recordings must map sensor names to lists of labelled Recordings")
        unknown_rho = set(self.look_alike or {}) - set(specs)
        if unknown_rho:
            raise ValueError(f"look_alike names unknown sensors {sorted(unknown_rho)}; the "
                             f"estimator's sensors are {sorted(specs)}")
        unknown = set(recordings) - set(specs)
        if unknown:
            raise ValueError(f"recordings for unknown sensors {sorted(unknown)}; the estimator's "
                             f"sensors are {sorted(specs)}")
        rng = as_generator(self.random_state)
        self._rng = rng
        self.sensor_names_ = tuple(s for s in specs if s in recordings)
        self.channels_, self.sample_rates_ = {}, {}
        panels: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        for s in self.sensor_names_:
            recs = list(recordings[s])
            if not recs or not all(isinstance(r, Recording) for r in recs):
                raise ValueError(f"recordings[{s!r}] must be a non-empty list of Recordings")
            channels = recs[0].channels
            if any(r.channels != channels for r in recs):
                raise ValueError(f"recordings of sensor {s!r} have different channels")
            rates = {r.sample_rate for r in recs}
            if len(rates) != 1:
                raise ValueError(f"recordings of sensor {s!r} have different sample rates {sorted(rates)}")
            self.channels_[s] = channels
            self.sample_rates_[s] = rates.pop()
        self.observers_, self.excisers_ = {}, {}
        for s in self.sensor_names_:
            recs = list(recordings[s])
            if self.disturbance:
                self.observers_[s] = self._fit_observers(recs)
            if self.excise:
                self.excisers_[s] = ExcursionDetector().fit([r.signals for r in recs])
                recs = [self._excised(s, r) for r in recs]
            panels[s] = self._cut_training(recs)
        classes = None
        for s, (_, y, _) in panels.items():
            cls = tuple(sorted(set(y.tolist())))
            if classes is None:
                classes = cls
            elif cls != classes:
                raise ValueError(f"sensor {s!r} was trained on terrains {cls}, others on {classes}; "
                                 "give every sensor recordings of the same terrains")
        if len(classes) < 2:
            raise ValueError("fit needs labelled recordings of at least two terrains")
        self.classes_ = classes
        self._train = {s: (X, y) for s, (X, y, _) in panels.items()}
        self.models_ = {s: self._fit_model(s, *self._balanced(s)) for s in self.sensor_names_}
        self.fusion_weights_ = self._learn_fusion(panels)
        self.class_properties_ = {}
        for k in self.classes_:
            props = catalogue_properties(k)
            if props is not None:
                self.class_properties_[k] = props
        self.n_created_ = 0
        self._created = {}
        self.reset()
        return self

    def _fit_observers(self, recs: list[Recording]) -> dict[str, DisturbanceObserver]:
        """A disturbance observer per known terrain (what is a bump on the floor is texture on
        cobblestone) and a pooled one (key ``""``) for "new" and created classes."""
        def make(signals: list[np.ndarray], ml_fit: bool) -> DisturbanceObserver:
            return DisturbanceObserver(engine="scalar", max_fit_samples=3000, ml_fit=ml_fit).fit(
                observer_signals(signals))

        out = {"": make([r.signals for r in recs], True)}
        by_class: dict[str, list[np.ndarray]] = {}
        for r in recs:
            labels = r.labels
            for name in np.unique(labels):
                if name == "":
                    continue
                mask = labels == name
                if mask.sum() >= 200:
                    by_class.setdefault(str(name), []).append(r.signals[mask])
        for name, signals in by_class.items():
            out[name] = make(signals, False)  # the learned gate does the calibrating
        return out

    def _pooled_flags(self, sensor: str, signals: np.ndarray) -> Any:
        """The pooled observer's flags over `signals` (n, c), or None without an observer."""
        pooled = self.observers_.get(sensor, {}).get("")
        return None if pooled is None else pooled.flags(signals)

    def _cut_mask(self, sensor: str, signals: np.ndarray, pooled_flags: Any = None) -> np.ndarray:
        """Time steps to cut out of `signals` (n, c) as bumps, shape (n,) bool (none without
        `excise`); `pooled_flags` are the pooled observer's flags over `signals` when computed
        already."""
        bad = np.zeros(signals.shape[0], dtype=bool)
        if sensor in self.excisers_:
            bad |= self.excisers_[sensor].flags(signals)
            if pooled_flags is None:
                pooled_flags = self._pooled_flags(sensor, signals)
            if pooled_flags is not None:
                bad |= pooled_flags.bump.any(axis=1)
        return bad

    def _excised(self, sensor: str, rec: Recording, cut: np.ndarray | None = None) -> Recording:
        """`rec` with its bumps (`cut`, by default `_cut_mask`) cut out (marked lost), when
        `excise`."""
        if sensor not in self.excisers_:
            return rec
        bad = self._cut_mask(sensor, rec.signals) if cut is None else cut
        if not bad.any():
            return rec
        sig = rec.signals.copy()
        sig[bad] = np.nan
        return rec.replace(signals=sig)

    def _cut_training(self, recs: list[Recording]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        Xs, ys, keys = [], [], []
        for i, rec in enumerate(recs):
            starts = np.arange(rec.t[0], rec.t[-1] + 1.0 / rec.sample_rate - self.window + 1e-9,
                               self.hop_seconds)
            if starts.size == 0:
                continue
            X, y = windows_at(rec, starts, self.window)
            keep = (y != "") & ~np.isnan(X).all(axis=(1, 2))
            Xs.append(X[keep])
            ys.append(y[keep])
            keys.append(np.stack([np.full(starts.size, i), np.round(starts * 1000)], axis=1)[keep])
        if not Xs or sum(len(y) for y in ys) == 0:
            raise ValueError("the recordings hold no labelled window; are they shorter than the window?")
        return np.concatenate(Xs), np.concatenate(ys).astype(str), np.concatenate(keys).astype(np.int64)

    def _balanced(self, sensor: str) -> tuple[np.ndarray, np.ndarray]:
        """The training windows of `sensor`, at most `max_per_class` per class (seeded subsample)."""
        X, y = self._train[sensor]
        keep = []
        for k in np.unique(y):
            idx = np.flatnonzero(y == k)
            if idx.size > self.max_per_class:
                idx = np.sort(self._rng.choice(idx, self.max_per_class, replace=False))
            keep.append(idx)
        keep = np.concatenate(keep)
        return X[keep], y[keep]

    def _look_alike_of(self, sensor: str) -> float | None:
        """The look-alike probability `sensor`'s novelty model gets: `look_alike`'s, else
        `DEFAULT_LOOK_ALIKE`'s for a default sensor, else None (`FeatureNovelty`'s)."""
        rho = (self.look_alike or {}).get(sensor)
        if rho is None and self.sensors is None:
            rho = DEFAULT_LOOK_ALIKE.get(sensor)
        return rho

    def _fit_model(self, sensor: str, X: np.ndarray, y: np.ndarray) -> SensorModel:
        specs = self._sensor_specs()
        model = SensorModel(specs[sensor], novelty=self.new_terrain,
                            look_alike=self._look_alike_of(sensor),
                            random_state=int(self._rng.integers(2**31)))
        return model.fit(X, y)

    def _learn_fusion(self, panels: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]]) -> dict[str, float]:
        """Fusion weights from out-of-fold predictions (`terrainest.fusion`), checked by the
        filter on courses of held-out windows against every sensor alone."""
        self.fusion_check_ = None
        if isinstance(self.fusion_weights, Mapping):
            weights = {s: float(self.fusion_weights.get(s, 1.0)) for s in self.sensor_names_}
            for s, w in weights.items():
                if not (math.isfinite(w) and w >= 0):
                    raise ValueError(f"fusion weight of {s!r} must be >= 0, got {w}")
            return weights
        if self.fusion_weights != "auto":
            raise ValueError(f"fusion_weights must be 'auto' or a dict, got {self.fusion_weights!r}")
        # Out-of-fold class log-likelihoods of every sensor, keyed by (recording, start).
        oof: dict[str, dict[tuple[int, int], np.ndarray]] = {}
        labels: dict[tuple[int, int], str] = {}
        kinds = set()
        for s in self.sensor_names_:
            X, y, keys = panels[s]
            folds, kind = fold_ids(keys, y, self.n_folds)
            kinds.add(kind)
            oof[s] = {}
            for f in range(self.n_folds):
                test = folds == f
                train = ~test
                if not test.any() or len(np.unique(y[train])) != len(self.classes_):
                    continue  # this fold lacks a class
                model = SensorModel(self._sensor_specs()[s], novelty=False,
                                    random_state=int(self._rng.integers(2**31))).fit(X[train], y[train])
                ll, _ = model.log_likelihoods(X[test])
                order = [list(model.classes_).index(k) for k in self.classes_]
                for key, row, lab in zip(map(tuple, keys[test]), ll[:, order], y[test]):
                    oof[s][key] = row
                    labels[key] = lab
        common = set.intersection(*(set(d) for d in oof.values())) if oof else set()
        if len(common) < 20:
            return {s: 1.0 for s in self.sensor_names_}
        keys = np.array(sorted(common))
        y = np.array([self.classes_.index(labels[tuple(k)]) for k in keys])
        L = {s: np.nan_to_num(floor_loglik(np.array([oof[s][tuple(k)] for k in keys]), self.floor))
             for s in self.sensor_names_}
        weights = fusion_weights(L, y)
        if len(self.sensor_names_) < 2 or np.unique(y).size < 2:
            return weights
        # Fusion must not be worse than the best sensor alone: the filter's accuracy over
        # random courses of held-out stretches (segments as long as `expected_duration` on
        # average) sees errors that persist along a run, which the per-window loss does not.
        idx = course_indices(keys, y, step_ms=1000.0 * self.hop_seconds,
                             mean_windows=self.expected_duration / self.hop_seconds,
                             n_windows=min(10 * len(y), 50000), random_state=self._rng)
        candidates = {"fused": weights}
        for s in self.sensor_names_:  # each sensor alone, with the weight it would get alone
            alone = fusion_weights({s: L[s]}, y)[s]
            candidates[s] = {t: (alone if t == s else 0.0) for t in self.sensor_names_}
        acc = {name: filtered_accuracy(L, y, w, idx, expected_duration=self.expected_duration,
                                       dt=self.hop_seconds) for name, w in candidates.items()}
        best = max(self.sensor_names_, key=lambda s: acc[s])
        chosen = best if acc[best] > acc["fused"] else "fused"
        self.fusion_check_ = {"folds": " and ".join(sorted(kinds)), "filtered_accuracy": acc,
                              "chosen": chosen, "courses_windows": int(idx.size)}
        return candidates[chosen]

    # -- streaming state ----------------------------------------------------------------------------
    def _check_fitted(self) -> None:
        if not hasattr(self, "models_"):
            raise ValueError("this TerrainEstimator is not fitted; call fit(recordings) first")

    def reset(self) -> "TerrainEstimator":
        """Forget the belief and the streaming buffers (not the learned models)."""
        self._check_fitted()
        # the belief before any window: the terrain process's stationary law (uniform with
        # new_entry_weight 1), which windows without measurements then leave unchanged
        self.filter_ = TerrainFilter(list(self.classes_), new_terrain=self.new_terrain,
                                     expected_duration=self.expected_duration, dt=self.hop_seconds,
                                     new_entry_weight=getattr(self, "new_entry_weight", 1.0),
                                     initial_probs="stationary")
        self.property_filter_ = PropertyFilter(PROPERTY_NAMES, process_std=[0.05, 0.02, 2e-4],
                                               dt=self.hop_seconds, initial_mean=[7.0, 0.5, 0.002],
                                               initial_std=[3.0, 0.5, 0.005])
        self._new_buffer: dict[str, list[np.ndarray]] = {s: [] for s in self.sensor_names_}
        if not hasattr(self, "_created"):
            self._created: dict[str, dict[str, list[np.ndarray]]] = {}
        self._new_streak = 0
        self._looks: dict[str, np.ndarray] = {}
        self._look_counts: dict[str, np.ndarray] = {}
        self._last_map: str | None = None
        self._stream: dict[str, np.ndarray] = {}
        self._history: dict[str, np.ndarray] = {}
        self._dropped: dict[str, int] = {}
        self._n_windows = 0
        return self

    @property
    def hypotheses(self) -> tuple[str, ...]:
        return tuple(self.filter_.hypotheses)

    # -- one window ---------------------------------------------------------------------------------
    def _observer_keys(self, sensor: str) -> list[str]:
        """The observer used under each hypothesis (its own terrain's, else the pooled one)."""
        return observer_keys(self.observers_.get(sensor, {}), self.hypotheses)

    def _measure(self, panels: Mapping[str, np.ndarray],
                 extended: Mapping[str, np.ndarray] | None = None,
                 observed: Mapping[str, np.ndarray] | None = None,
                 cuts: Mapping[str, np.ndarray] | None = None,
                 pooled: Mapping[str, Sequence[Any]] | None = None) -> dict[str, dict[str, np.ndarray]]:
        """Every sensor's log-likelihoods, valid fractions and observer reliabilities for a batch
        of windows (the parts of a measurement that do not depend on the belief).

        `extended` holds the same windows with their lead-in, for the disturbance observers
        (the streaming path); `observed` holds their reliabilities computed already (the batch
        path, from one pass over each recording); `cuts` the time steps of `extended` cut out
        as bumps, and `pooled` the pooled observer's flags over them. Per sensor: ``loglik`` (n, H) with NaN rows
        where missing, ``valid`` (n,) and ``observed`` (n, H) or None.
        """
        out: dict[str, dict[str, np.ndarray]] = {}
        memory = (getattr(self, "look_memory", 0.0) > 0  # older files: 0
                  or getattr(self, "look_mix", None) is not None) and self.new_terrain
        for s, X in panels.items():
            model = self.models_[s]
            nov = getattr(model, "novelty_", None)
            # with look memory the "new" column is the evidence of looking like no known class;
            # the chance of looking like one is held in the look prior
            ll, valid = model.log_likelihoods(X, look_alike=0.0) if memory and nov is not None \
                else model.log_likelihoods(X)
            order = [list(model.classes_).index(k) for k in self.classes_]
            ll = np.concatenate([ll[:, order], ll[:, -1:]], axis=1)
            if not self.new_terrain:
                ll = ll[:, :-1]
            missing = np.isnan(ll).all(axis=1)
            ll = np.where(np.isnan(ll), 0.0, ll)
            ll[missing] = np.nan
            obs = None
            if observed is not None and s in observed:
                obs = observed[s]
            elif extended is not None and s in extended:
                obs = observed_reliability(self.observers_[s], self._observer_keys(s), extended[s],
                                           X.shape[2], None if cuts is None else cuts.get(s),
                                           None if pooled is None else pooled.get(s))
            out[s] = {"loglik": ll, "valid": valid, "observed": obs}
            if memory:
                # a sensor without a novelty model cannot see that a terrain is new: to it a new
                # terrain always looks like a known one
                out[s]["look_prior"] = look_prior(model.class_prior_[order],
                                                  1.0 if nov is None else nov.look_alike)
        return out

    def _combine(self, meas: Mapping[str, dict[str, np.ndarray]], j: int) -> tuple[Any, dict, dict]:
        """Window `j`'s robust fused log-likelihood row under the current belief.

        Each sensor's reliability is the smaller of its valid fraction and its observers'
        reliability expected under the predicted belief; unreliable windows give no novelty
        evidence; the row is floored, tempered by fusion weight times reliability, and summed.
        With look memory, the "new" entry is the likelihood under the sensor's predicted look
        belief, which this call then updates (`terrainest.filters.looks`).
        Returns ``(total or None, per-sensor floored rows, per-sensor weights)``.
        """
        post = self.filter_.posterior
        A = self.filter_.transition_matrix
        pred = post @ A
        if self.new_terrain:  # the mass that stays on a new terrain and that enters one
            stay, enter = float(post[-1] * A[-1, -1]), float(post[:-1] @ A[:-1, -1])
        total = np.zeros(len(self.hypotheses))
        present = False
        rows, weights = {}, {}
        mix = getattr(self, "look_mix", None)  # older files: none
        for s, m in meas.items():
            ll = m["loglik"][j]
            q_pred = None
            if "look_prior" in m and mix is not None:
                counts = predict_look_counts(self._look_counts.get(s), m["look_prior"].size,
                                             stay, enter)
                self._look_counts[s] = counts  # updated below when the window is measured
                q_pred = urn_looks(m["look_prior"], counts, float(mix))
            elif "look_prior" in m:
                q_pred = predict_looks(self._looks.get(s), m["look_prior"], stay, enter,
                                       float(self.look_memory))
                self._looks[s] = q_pred  # updated below when the window is measured
            if np.isnan(ll).all():
                rows[s], weights[s] = ll, 0.0
                continue
            valid = float(m["valid"][j])
            rel = undisturbed = valid
            if m["observed"] is not None:
                observed = float(pred @ m["observed"][j])
                rel = min(rel, observed)
                # Whether the window is disturbed enough to withhold novelty evidence is judged
                # under "new", by the pooled observer: what the current terrain's observer
                # flags may be the new terrain's texture. The observer counts lost samples too;
                # the novelty model already allows for them (it is calibrated on partly lost
                # windows), not for bumps or stuck samples.
                judged = float(m["observed"][j][-1]) if self.new_terrain else observed
                undisturbed = min(1.0, judged + (1.0 - valid))
            ll = ll.copy()
            if self.new_terrain and undisturbed < NOVELTY_MIN_RELIABILITY:
                ll[-1] = 0.0  # a bumped or stuck window looks unusual: no novelty evidence
            ll = floor_loglik(ll, self.floor)
            w = float(np.clip(self.fusion_weights_.get(s, 1.0) * rel, 0.0, 1.0))
            contribution = w * ll
            if q_pred is not None and w > 0:
                # the window under each look: like class k, class k's; like none, the novelty
                contribution[-1], log_q = new_loglik(q_pred, contribution)
                if mix is not None:  # the window's look, counted by its weight
                    self._look_counts[s] = counts + w * np.exp(log_q)
                else:
                    self._looks[s] = log_q
                ll[-1] = new_loglik(q_pred, ll)[0]  # the sensor's own view, untempered
            rows[s], weights[s] = ll, w
            if w > 0:
                total += contribution
                present = True
        return (total if present else None), rows, weights

    def _property_measurement(self, weights: np.ndarray, names: Sequence[str]) -> tuple[Any, Any]:
        """Weighted catalogue properties of `names` and their spread as covariance."""
        have = [i for i, k in enumerate(names) if k in self.class_properties_]
        if not have:
            return None, None
        w = np.asarray(weights, dtype=float)[have]
        if not np.isfinite(w).all() or w.sum() <= 1e-9:
            return None, None
        w = w / w.sum()
        theta = np.array([self.class_properties_[names[i]] for i in have])
        z = w @ theta
        dev = theta - z
        return z, (dev.T * w) @ dev + np.diag(_PROPERTY_FLOOR_STD**2)

    def _advance(self, total_row: np.ndarray, panels_row: Mapping[str, np.ndarray]) -> dict[str, Any]:
        """Filter update for one window, the property filter, and the auto-labelling rules."""
        row = None if total_row is None or np.isnan(total_row).all() else total_row
        self.filter_.update(row)
        post = self.filter_.posterior.copy()
        hyps = self.hypotheses
        map_ = hyps[int(np.argmax(post))]
        self.property_filter_.predict()
        if self._last_map is not None and map_ != self._last_map:
            self.property_filter_.inflate(4.0)
        known = list(self.classes_)
        z, R = self._property_measurement(post[: len(known)], known)
        if z is not None:
            self.property_filter_.update(z, R)
        event = None
        if self.auto_label and self.new_terrain:
            if map_ == NEW:
                for s, X in panels_row.items():
                    if not np.isnan(X).all():
                        self._new_buffer[s].append(X)
                self._new_streak += 1
                n_buf = min(len(v) for v in self._new_buffer.values())
                if n_buf >= self.min_new_windows and self._new_streak >= 2:
                    event = self._create_class()
            else:
                self._new_streak = 0
                if map_ in self._created:
                    buf = self._created[map_]
                    for s, X in panels_row.items():
                        if not np.isnan(X).all():
                            buf[s].append(X)
                    n_buf = min(len(v) for v in buf.values())
                    if n_buf >= self.retrain_every and self._class_count(map_) < self.max_per_class:
                        self._add_training(map_, buf)
                        event = {"name": map_, "kind": "retrained"}
        self._last_map = map_
        return {"posterior": post, "map": map_, "event": event,
                "property_mean": self.property_filter_.mean.copy(),
                "property_std": self.property_filter_.std.copy()}

    def _class_count(self, name: str) -> int:
        return int(min(np.sum(self._train[s][1] == name) for s in self.sensor_names_))

    def _add_training(self, name: str, buffers: dict[str, list[np.ndarray]]) -> None:
        for s in self.sensor_names_:
            Xb = np.array(buffers[s][-self.max_per_class:])
            if Xb.size:
                X, y = self._train[s]
                self._train[s] = (np.concatenate([X, Xb]), np.concatenate([y, np.full(len(Xb), name)]))
            buffers[s].clear()
        for s in self.sensor_names_:
            self.models_[s] = self._fit_model(s, *self._balanced(s))

    def _create_class(self) -> dict[str, Any]:
        """Seed B section IV: a new class from the buffered windows; every model retrained."""
        known = list(self.classes_)
        z, R = self._buffer_properties(known)
        self.n_created_ += 1
        name = f"new_{self.n_created_}"
        self._add_training(name, self._new_buffer)
        self.classes_ = tuple(known) + (name,)
        self.filter_.add_class(name)
        self._created[name] = {s: [] for s in self.sensor_names_}
        self._looks = {}  # the classes changed: every look starts from its prior again
        self._look_counts = {}
        if z is not None:
            self.class_properties_[name] = z
        self._new_streak = 0
        return {"name": name, "kind": "created",
                "properties": None if z is None else dict(zip(PROPERTY_NAMES, z.tolist())),
                "properties_std": None if R is None else dict(zip(PROPERTY_NAMES, np.sqrt(np.diag(R)).tolist()))}

    def _buffer_properties(self, known: list[str]) -> tuple[Any, Any]:
        """Properties of the buffered new terrain (seed B eq. 8-9 generalised): the sensors'
        fused mean log-posterior over the known classes weights their properties, so the
        nearest known terrains weigh most."""
        total = np.zeros(len(known))
        seen = False
        for s in self.sensor_names_:
            if not self._new_buffer[s]:
                continue
            P, rel = self.models_[s].proba(np.array(self._new_buffer[s]))
            P = P[rel > 0]
            if P.size:
                order = [list(self.models_[s].classes_).index(k) for k in known]
                total += self.fusion_weights_.get(s, 1.0) * np.log(np.clip(P[:, order], 1e-9, 1)).mean(axis=0)
                seen = True
        if not seen:
            return None, None
        w = np.exp(total - total.max())
        return self._property_measurement(w / w.sum(), known)

    # -- whole course -------------------------------------------------------------------------------
    def _check_run_input(self, recordings: Mapping[str, Recording]) -> None:
        self._check_fitted()
        if not isinstance(recordings, Mapping) or not recordings:
            raise ValueError("run needs a dict of sensor name -> Recording")
        unknown = set(recordings) - set(self.sensor_names_)
        if unknown:
            raise ValueError(f"no measurement model for sensors {sorted(unknown)}; fitted sensors: "
                             f"{list(self.sensor_names_)}")
        for s, rec in recordings.items():
            if not isinstance(rec, Recording):
                raise TypeError(f"recordings[{s!r}] must be a Recording, got {type(rec).__name__}")
            if rec.channels != self.channels_[s]:
                raise ValueError(f"sensor {s!r} was fitted on channels {self.channels_[s]}, "
                                 f"got {rec.channels}")
            if rec.sample_rate != self.sample_rates_[s]:
                raise ValueError(f"sensor {s!r} was fitted at {self.sample_rates_[s]} Hz, got "
                                 f"{rec.sample_rate} Hz; resample it first")

    def run(self, recordings: Mapping[str, Recording], *, reset: bool = True) -> BeliefTrace:
        """Filter a course: time-aligned recordings, one per sensor (any subset of sensors).

        Windows start at the latest first sample of the recordings and follow every ``hop``
        seconds while all recordings cover them. With `auto_label`, classes created on the way
        are added to the estimator (as `partial_fit` would).
        """
        self._check_run_input(recordings)
        starts = window_grid(recordings, self.window, self.hop_seconds)  # may refuse: before any reset
        if reset:
            self.reset()
        panels, observed, truth = {}, {}, None
        flags = {s: {"": self._pooled_flags(s, rec.signals)} for s, rec in recordings.items()}
        cuts = {s: self._cut_mask(s, rec.signals, flags[s][""]) for s, rec in recordings.items()}
        for s, rec in recordings.items():
            X, y = windows_at(self._excised(s, rec, cuts[s]), starts, self.window)
            panels[s] = X
            if s in self.observers_:
                observed[s] = stream_reliability(self.observers_[s], self._observer_keys(s), rec,
                                                 starts, self.window, cuts[s], flags[s])
            truth = y if truth is None else np.where(truth == "", y, truth)
        rows = []
        offset, meas = 0, self._measure(panels, observed=observed)
        for k in range(starts.size):
            j = k - offset
            total, lls, weights = self._combine(meas, j)
            out = self._advance(total, {s: panels[s][k] for s in panels})
            out["loglik"], out["weight"] = lls, weights
            if out["event"] is not None:
                out["event"].update({"window": k, "t": float(starts[k] + self.window)})
                if k + 1 < starts.size:  # the models changed: measure the rest anew
                    observed = {s: stream_reliability(self.observers_[s], self._observer_keys(s),
                                                      recordings[s], starts, self.window, cuts[s],
                                                      flags[s]) for s in observed}
                    offset, meas = k + 1, self._measure({s: panels[s][k + 1:] for s in panels},
                                                        observed={s: v[k + 1:] for s, v in observed.items()})
            rows.append(out)
        return self._trace(starts + self.window, truth, rows, list(panels))

    def _trace(self, t: np.ndarray, truth: np.ndarray, rows: list[dict], sensors: list[str]) -> BeliefTrace:
        hyps = self.hypotheses
        H, n = len(hyps), len(rows)

        def widen(vec: np.ndarray) -> np.ndarray:
            full = np.zeros(H)
            if self.new_terrain:
                full[: vec.size - 1] = vec[:-1]
                full[-1] = vec[-1]
            else:
                full[: vec.size] = vec
            return full

        probs = np.array([widen(r["posterior"]) for r in rows]) if rows else np.zeros((0, H))
        sensor_probs, reliability = {}, {}
        for s in sensors:
            sp = np.full((n, H), np.nan)
            for k, r in enumerate(rows):
                ll = r["loglik"][s]
                if not np.isnan(ll).all():
                    p = np.exp(ll - ll.max())
                    sp[k] = widen(p / p.sum())
            sensor_probs[s] = sp
            reliability[s] = np.array([r["weight"][s] for r in rows])
        return BeliefTrace(
            t=t, hypotheses=hyps, probs=probs,
            map=np.array([r["map"] for r in rows], dtype=str), truth=np.asarray(truth).astype(str),
            sensor_probs=sensor_probs, reliability=reliability,
            properties=np.array([r["property_mean"] for r in rows]).reshape(n, len(PROPERTY_NAMES)),
            properties_std=np.array([r["property_std"] for r in rows]).reshape(n, len(PROPERTY_NAMES)),
            events=[r["event"] for r in rows if r["event"] is not None],
        )

    # -- streaming ----------------------------------------------------------------------------------
    def step(self, samples: Mapping[str, Any]) -> list[dict[str, Any]]:
        """Stream samples at the sensor rate; returns one result per window completed.

        Parameters
        ----------
        samples : dict of str -> array, shape (m_s, n_channels_s)
            New samples of each sensor, covering the same stretch of time (``m_s / rate_s``
            seconds; NaN = lost). Every fitted sensor must be given.

        Returns
        -------
        list of dict
            For every window completed by these samples: ``posterior`` (over `hypotheses`),
            ``map``, ``event`` (a created class or None), ``property_mean``, ``property_std``.

        Notes
        -----
        Without a disturbance observer and without `excise` the results equal `run`'s exactly. With one, each window's
        observer reliability comes from a pass over the window and the `LEAD_IN` seconds before
        it (`run` makes one pass over the whole recording), and bumps are cut out of that
        stretch alone, so the two can differ slightly in windows near a bump.
        """
        self._check_fitted()
        if set(samples) != set(self.sensor_names_):
            raise ValueError(f"step needs samples of every fitted sensor {list(self.sensor_names_)}, "
                             f"got {sorted(samples)}")
        chunk_s = None
        checked = {}
        for s in self.sensor_names_:  # check every sensor before buffering any
            a = np.asarray(samples[s], dtype=float)
            if a.ndim == 1 and len(self.channels_[s]) == 1:
                a = a[:, None]
            if a.ndim != 2 or a.shape[1] != len(self.channels_[s]):
                raise ValueError(f"samples[{s!r}] must have shape (m, {len(self.channels_[s])}), "
                                 f"got {a.shape}")
            if np.isinf(a).any():
                raise ValueError(f"samples[{s!r}] contains infinite values; mark lost samples NaN")
            dur = a.shape[0] / self.sample_rates_[s]
            if chunk_s is None:
                chunk_s = dur
            elif abs(dur - chunk_s) > 0.5 / min(self.sample_rates_.values()):
                raise ValueError("step needs the same stretch of time from every sensor "
                                 f"({chunk_s:.3f} s vs {dur:.3f} s)")
            checked[s] = a
        for s, a in checked.items():
            prev = self._stream.get(s)
            self._stream[s] = a if prev is None else np.concatenate([prev, a])
        results = []
        lengths = {s: max(1, int(round(self.window * fs))) for s, fs in self.sample_rates_.items()}
        leads = {s: int(round(LEAD_IN * fs)) for s, fs in self.sample_rates_.items()}
        for s in self.sensor_names_:
            if s not in self._history:
                self._history[s] = np.full((leads[s], len(self.channels_[s])), np.nan)
                self._dropped[s] = 0

        def start(s: str, k: int) -> int:  # sample index of window k's start, as `run` places it
            return int(np.ceil(k * self.hop_seconds * self.sample_rates_[s] - 1e-9))

        while all(self._stream[s].shape[0] >= start(s, self._n_windows) - self._dropped[s] + lengths[s]
                  for s in self.sensor_names_):
            k = self._n_windows
            a = {s: start(s, k) - self._dropped[s] for s in self.sensor_names_}
            panel, ext, cuts, pooled = {}, {}, {}, {}
            for s in self.sensor_names_:
                joined = np.concatenate([self._history[s], self._stream[s][: a[s] + lengths[s]]])
                block = joined[joined.shape[0] - leads[s] - lengths[s]:]
                cut = np.zeros(block.shape[0], dtype=bool)
                valid = ~np.isnan(block).all(axis=1)  # before the recording began: all NaN
                first = int(np.argmax(valid))
                fl = None
                if s in self.excisers_ and valid.any():  # bumps in the window and its lead-in
                    fl = self._pooled_flags(s, block[first:])
                    cut[first:] = self._cut_mask(s, block[first:], fl)
                panel[s] = np.where(cut[:, None], np.nan, block)[leads[s]:].T[None]
                if s in self.observers_:
                    # the observers start where `observed_reliability` does: at the first
                    # recorded sample, but no later than the window's own start
                    ext[s], cuts[s] = block.T[None], cut[None]
                    pooled[s] = [fl if first <= leads[s] else None]
            total, _, _ = self._combine(self._measure(panel, ext, cuts=cuts, pooled=pooled), 0)
            results.append(self._advance(total, {s: panel[s][0] for s in panel}))
            self._n_windows += 1
            for s in self.sensor_names_:  # keep the lead-in, drop what no later window needs
                drop = start(s, self._n_windows) - self._dropped[s]
                joined = np.concatenate([self._history[s], self._stream[s][:drop]])
                self._history[s] = joined[joined.shape[0] - leads[s]:]
                self._stream[s] = self._stream[s][drop:]
                self._dropped[s] += drop
        return results
