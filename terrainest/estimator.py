"""`TerrainEstimator`: measurement models of several sensors fused by a Bayesian terrain filter.

Wiring over three parts: per sensor a front end (`terrainest.frontend`: disturbance observers
that follow the sensor's stream, bumps cut out, observer reliability, the measurement model's
log-likelihood per hypothesis, from a window's samples to a
`terrainest.filters.WindowMeasurement`); the fusion of every sensor's window in one filter step
(`terrainest.filters.fuse_step`); and the run-time state of one pass (`terrainest.session`:
belief, properties, seed B's auto-labelling). `fit` learns the front ends and the fusion weights
(`terrainest.training`). `run` is the batch form of `step` (the same flags and windows, measured
by the same code). Neither changes the fitted estimator: classes created on the way come back in
`BeliefTrace.created` and join only through `adopt`.
"""

from __future__ import annotations

import warnings
from typing import Any, Mapping, Sequence

import numpy as np
from sklearn.base import BaseEstimator

from terrainest._rng import as_generator, keep_params
from terrainest.belief import BeliefTrace
from terrainest.catalogue import PROPERTY_NAMES, as_catalogue, properties_from_recordings
from terrainest.estimator_checks import (check_estimator_params, check_fit_input, check_run_input,
                                         check_step_samples)
from terrainest.filters.excursion import ExcursionDetector
from terrainest.course import check_subsets, filter_course
from terrainest.frontend import SensorFrontEnd, bump_mask
from terrainest.recording import Recording
from terrainest.session import Stream
from terrainest.training import (TrainingDataWarning, balanced, data_warnings, fit_observers,
                                 fit_sensor_model, learn_fusion, refit_front_ends,
                                 shared_classes, training_windows, with_created)

__all__ = ["TerrainEstimator", "BeliefTrace", "PROPERTY_NAMES", "DEFAULT_LOOK_ALIKE",
           "default_sensors", "default_sensor_model"]

#: Look-alike probabilities of the default sensors not named in `TerrainEstimator`'s
#: ``look_alike``; every other sensor gets `terrainest.measurement.FeatureNovelty`'s 0.5. The
#: leg's novelty features (spectra of the foot force) barely tell a never-seen terrain from known
#: ones, so a new terrain mostly looks known to it (docs/defaults.md).
DEFAULT_LOOK_ALIKE: dict[str, float] = {"leg": 0.9}


def default_sensors() -> dict[str, Any]:
    """Fresh unfitted default measurement models by sensor name: the leg's echo state network
    (one-hot readout, seed A's RLS forgetting 0.99) and the whisker's eigen-feature classifier
    on log eigenvalues (their spread within a terrain is multiplicative; docs/defaults.md)."""
    from terrainest.models.eigen import EigenFeatureClassifier
    from terrainest.models.esn import EchoStateClassifier

    return {"leg": EchoStateClassifier(readout="onehot", forgetting=0.99),
            "whisker": EigenFeatureClassifier(log_eigenvalues=True, C=10.0)}


def default_sensor_model() -> Any:
    """A fresh unfitted default measurement model for a sensor of any other name (an IMU, motor
    currents, ...): spectral features of each channel with a logistic readout (docs/defaults.md)."""
    from terrainest.models.spectral import SpectralFeatureClassifier

    return SpectralFeatureClassifier()


class TerrainEstimator(BaseEstimator):
    """Terrain as a latent state: per-sensor measurement models fused by a Bayesian filter.

    How each default was chosen, with the measurements, is in docs/defaults.md.

    Parameters
    ----------
    sensors : dict of str -> classifier, optional
        Unfitted measurement models by sensor name; default `default_sensors()` for "leg" and
        "whisker" and `default_sensor_model()` for a sensor of any other name.
    window : float
        Window length in s (seed B: 1.5 s).
    hop : float, optional
        Time between window starts in s; default half the window.
    new_terrain : bool
        Keep a "new terrain" hypothesis.
    expected_duration : float
        Expected time on one terrain in s (the filter's stickiness).
    new_entry_weight : float
        Prior odds that a switch goes to a never-seen terrain rather than to one given known one.
    floor : float
        Likelihood floor in (0, 1): one window moves the log-odds by at most ``log(1/floor)``.
    fusion_weights : "auto" or dict of str -> float
        Per-sensor tempering exponents; "auto" learns them (`terrainest.training`).
    auto_label : bool
        Create classes from windows judged new (seed B section IV; `terrainest.autolabel`).
    min_new_windows, retrain_every : int
        Seed B's 30 buffered windows to create a class and 20 to retrain it.
    max_per_class : int
        Training windows kept per class (a seeded subsample).
    n_folds : int or "auto"
        Folds for learning the fusion weights: ``"auto"`` holds out one recording of every
        terrain at a time, as many folds as the terrain with the fewest recordings has among
        those with two or more (at most 10; a terrain's single recording is cut into time
        blocks; `terrainest.fusion.fold_ids`).
    disturbance : bool
        Disturbance observers per sensor and terrain weigh each window by its reliability.
    excise : bool
        Cut bumps out before measuring, in training and in use alike.
    look_alike : dict of str -> float, optional
        Per sensor, the probability that a never-seen terrain looks known to it; default
        `DEFAULT_LOOK_ALIKE` for the default sensors, 0.5 for others.
    sensor_health : bool
        With two or more sensors, infer each sensor's health with the terrain: a faulty
        sensor's windows say nothing about the terrain (`terrainest.filters.fuse`,
        `fault_prior`; `BeliefTrace.health`). Off by default: a new terrain that only one
        sensor tells apart is then often taken for its fault (docs/defaults.md).
    look_memory : float
        Probability that a never-seen terrain's held look is kept from window to window (needs
        ``look_mix=None``).
    look_mix : float or None
        Concentration of a never-seen terrain's mix of looks (a Polya urn over the visit);
        None to hold one look or, with ``look_memory=0``, to score windows by the per-window
        look-alike mixture.
    properties : mapping or None
        Physical properties per class (`terrainest.catalogue`: class -> {"log10_stiffness",
        "damping", "roughness_rms"}); default: what the training recordings carry in their
        metadata. Classes without properties get no property estimate.
    random_state : int, Generator or None

    Attributes
    ----------
    classes_ : tuple of str
    sensor_names_ : tuple of str
    front_ends_ : dict of str -> SensorFrontEnd
    fusion_weights_ : dict of str -> float
    solo_weights_ : dict of str -> float
        The exponent of a sensor's likelihood in a window no other sensor measured.
    fusion_check_ : dict or None
        The filter's check of the learnt weights against every sensor alone.
    class_properties_ : dict of str -> ndarray (3,)
    train_windows_ : dict of str -> (ndarray, ndarray, ndarray)
        Training windows, labels and recording index per sensor (for retraining with created
        classes; a created class's windows are one recording).
    """

    _SAVED = ("sensors", "window", "hop", "new_terrain", "expected_duration", "floor",
              "fusion_weights", "auto_label", "min_new_windows", "retrain_every",
              "max_per_class", "n_folds", "disturbance", "excise", "look_alike", "look_memory",
              "look_mix", "new_entry_weight", "sensor_health", "properties", "random_state", "classes_",
              "sensor_names_", "channels_", "sample_rates_", "front_ends_", "fusion_weights_",
              "solo_weights_", "fusion_check_", "class_properties_", "train_windows_", "run_seed_")

    def __init__(self, *, sensors: Mapping[str, Any] | None = None, window: float = 1.5,
                 hop: float | None = None, new_terrain: bool = True,
                 expected_duration: float = 15.0, floor: float = 0.05,
                 fusion_weights: "str | Mapping[str, float]" = "auto", auto_label: bool = True,
                 min_new_windows: int = 30, retrain_every: int = 20, max_per_class: int = 500,
                 n_folds: "int | str" = "auto", disturbance: bool = True, excise: bool = True,
                 look_alike: Mapping[str, float] | None = None, look_memory: float = 0.0,
                 look_mix: float | None = 1.0, new_entry_weight: float = 1.0,
                 sensor_health: bool = False, properties: Any = None,
                 random_state: Any = None) -> None:
        keep_params(self, locals())

    # -- parameters -------------------------------------------------------------------------------
    @property
    def hop_seconds(self) -> float:
        """Time between window starts in s (`hop`, else half the `window`)."""
        return float(self.hop if self.hop is not None else 0.5 * self.window)

    def sensor_specs(self, names: Sequence[str] = ()) -> dict[str, Any]:
        """The unfitted measurement models by sensor name: `sensors`, or the defaults (with
        `default_sensor_model` for every one of `names` that is not a default sensor)."""
        if self.sensors is not None:
            sensors = dict(self.sensors)
            if not sensors:
                raise ValueError("sensors must name at least one measurement model")
            return sensors
        sensors = default_sensors()
        for name in names:
            if name not in sensors:
                sensors[name] = default_sensor_model()
        return sensors

    def look_alike_of(self, sensor: str) -> float | None:
        """The look-alike probability of `sensor`'s novelty model: `look_alike`'s, else
        `DEFAULT_LOOK_ALIKE`'s for a default sensor, else None (the model's own)."""
        rho = (self.look_alike or {}).get(sensor)
        if rho is None and self.sensors is None:
            rho = DEFAULT_LOOK_ALIKE.get(sensor)
        return rho

    @property
    def models_(self) -> dict[str, Any]:
        """The fitted measurement model (`SensorModel`) of every sensor."""
        self._check_fitted()
        return {s: fe.model for s, fe in self.front_ends_.items()}

    @property
    def _looks(self) -> bool:
        return (self.look_memory > 0 or self.look_mix is not None) and bool(self.new_terrain)

    # -- fit --------------------------------------------------------------------------------------
    def fit(self, recordings: Mapping[str, Sequence[Recording]]) -> "TerrainEstimator":
        """Learn every sensor's front end (observers, exciser, measurement model with its novelty
        calibration) and the fusion weights.

        Parameters
        ----------
        recordings : dict of str -> list of Recording
            Labelled recordings per sensor name. Recordings at the same list position of
            different sensors are taken as time-aligned when their time spans agree (the fusion
            weights then see the sensors' correlation). Give several recordings per terrain
            (other runs, days, patches of ground): the models then learn how a terrain varies
            between recordings, not one draw of it.

        Warns
        -----
        TrainingDataWarning
            For every sensor and terrain with fewer training windows than its models need, or
            (with `new_terrain`) only one recording (`terrainest.training.data_warnings`).
        """
        check_estimator_params(self)
        specs = self.sensor_specs(list(recordings) if isinstance(recordings, Mapping) else ())
        check_fit_input(self, recordings, specs)
        rng = as_generator(self.random_state)
        self.sensor_names_ = tuple(s for s in specs if s in recordings)
        self.channels_ = {s: recordings[s][0].channels for s in self.sensor_names_}
        self.sample_rates_ = {s: float(recordings[s][0].sample_rate) for s in self.sensor_names_}
        parts = {s: self._fit_front(s, list(recordings[s])) for s in self.sensor_names_}
        panels = {s: p[2] for s, p in parts.items()}
        self.classes_ = classes = shared_classes(panels)
        for message in data_warnings(panels, window=self.window, hop=self.hop_seconds,
                                     new_terrain=self.new_terrain):
            warnings.warn(message, TrainingDataWarning, stacklevel=2)
        self.train_windows_ = {s: (X, y, keys[:, 0]) for s, (X, y, keys) in panels.items()}
        self.front_ends_ = {}
        for s in self.sensor_names_:
            model = fit_sensor_model(specs[s], *balanced(*self.train_windows_[s],
                                                        self.max_per_class, rng),
                                     novelty=self.new_terrain, look_alike=self.look_alike_of(s),
                                     rng=rng)
            self.front_ends_[s] = SensorFrontEnd(
                model=model, classes=classes, sample_rate=self.sample_rates_[s],
                window=self.window, observers=parts[s][0], exciser=parts[s][1],
                new_terrain=self.new_terrain, looks=self._looks)
        self.fusion_weights_, self.solo_weights_, self.fusion_check_ = learn_fusion(
            specs, panels, classes, fusion=self.fusion_weights, n_folds=self.n_folds,
            floor=self.floor, expected_duration=self.expected_duration, hop=self.hop_seconds,
            max_per_class=self.max_per_class, rng=rng)
        catalogue = as_catalogue(self.properties)
        if catalogue is None:
            catalogue = properties_from_recordings(recordings)
        self.class_properties_ = {k: v for k, v in catalogue.items() if k in classes}
        self.run_seed_ = int(rng.integers(2**31))
        self._live = None
        return self

    def _fit_front(self, sensor: str, recs: list[Recording]) -> tuple[dict, Any, tuple]:
        """(observers, exciser, training windows (X, y, keys)) of one sensor; the windows are
        cut as the front end will cut the course's."""
        observers = fit_observers(recs) if self.disturbance else {}
        exciser = None
        if self.excise:
            exciser = ExcursionDetector().fit([r.signals for r in recs])
            cut = []
            for r in recs:
                bad = bump_mask(r.signals, exciser, observers.get(""))
                cut.append(r if not bad.any() else
                           r.replace(signals=np.where(bad[:, None], np.nan, r.signals)))
            recs = cut
        return observers, exciser, training_windows(recs, self.window, self.hop_seconds)

    def _check_fitted(self) -> None:
        if not hasattr(self, "front_ends_"):
            raise ValueError("this TerrainEstimator is not fitted; call fit(recordings) first")

    # -- use ----------------------------------------------------------------------------------------
    @property
    def hypotheses(self) -> tuple[str, ...]:
        """The fitted classes, then "new" (created classes are the trace's, not the estimator's)."""
        self._check_fitted()
        return tuple(self.classes_) + (("new",) if self.new_terrain else ())

    def run(self, recordings: Mapping[str, Recording]) -> BeliefTrace:
        """Filter a course: time-aligned recordings, one per sensor (any subset of sensors).

        Windows start at the latest first sample of the recordings and follow every `hop`
        seconds while all recordings cover them. The fitted estimator is not changed.
        """
        self._check_fitted()
        check_run_input(self, recordings)
        return filter_course(self, recordings)

    def run_subsets(self, recordings: Mapping[str, Recording],
                    subsets: Sequence[Sequence[str]]) -> dict[tuple[str, ...], BeliefTrace]:
        """`run` over several subsets of one course's sensors, each window measured once.

        Parameters
        ----------
        recordings : dict of str -> Recording
            As for `run`.
        subsets : sequence of sequences of str
            Sensor names, e.g. ``[("imu",), ("pro",), ("imu", "pro")]``: what each sensor
            gives alone and what the fusion gives, as when one sensor fails.

        Returns
        -------
        dict of tuple of str -> BeliefTrace
            Per subset, equal to ``run({s: recordings[s] for s in subset})``.
        """
        self._check_fitted()
        check_run_input(self, recordings)
        cache: dict = {}
        return {sub: filter_course(self, {s: recordings[s] for s in sub}, cache)
                for sub in check_subsets(subsets, tuple(recordings))}

    # -- streaming ----------------------------------------------------------------------------------
    def reset(self) -> "TerrainEstimator":
        """Start streaming afresh (`step`): a new belief and empty buffers; the fitted model is
        not changed."""
        self._check_fitted()
        self._live = None
        return self

    def step(self, samples: Mapping[str, Any]) -> list[dict[str, Any]]:
        """Stream samples at the sensor rate; returns one result per window completed.

        A window is complete when its samples and the front end's `ahead` samples after it
        have arrived (what the exciser's centred medians look at after it: 2.25 s at 100 Hz
        with the defaults, 0 without an exciser); `finish` measures the windows still waiting at the end of the stream.

        Parameters
        ----------
        samples : dict of str -> array, shape (m_s, n_channels_s)
            New samples of every fitted sensor, covering the same stretch of time
            (``m_s / rate_s`` seconds; NaN = lost).

        Returns
        -------
        list of dict
            For every window completed: ``posterior`` (over the session's hypotheses), ``map``,
            ``event`` (a created or retrained class, or None), ``property_mean``,
            ``property_std``, ``loglik`` and ``weight`` per sensor. With `finish`, equal to
            the rows of `run` over the same samples.
        """
        self._check_fitted()
        checked = check_step_samples(self, samples)
        if getattr(self, "_live", None) is None:
            self._live = Stream(self)
        return self._live.push(checked)

    def finish(self) -> list[dict[str, Any]]:
        """End the stream: the windows whose samples have all arrived but which still wait for
        the samples after them (`SensorFrontEnd.ahead`) are measured as `run` measures the last
        windows of a recording (nothing after its end). Returns their results (as `step`);
        the next `step` starts a new stream. `step` over a recording's samples, then `finish`,
        gives exactly the rows of `run`."""
        self._check_fitted()
        live, self._live = getattr(self, "_live", None), None
        return [] if live is None else live.finish()

    # -- created classes ----------------------------------------------------------------------------
    def adopt(self, trace: BeliefTrace) -> "TerrainEstimator":
        """Take the classes a run created (`trace.created`) into the fitted estimator: their
        windows join the training windows, every model is refitted, and they become known
        classes (with their estimated properties)."""
        self._check_fitted()
        created = list(getattr(trace, "created", []) or [])
        if not created:
            return self
        rng = np.random.default_rng(self.run_seed_)
        classes = tuple(self.classes_)
        for c in created:
            if c["name"] in classes:
                raise ValueError(f"class {c['name']!r} is known already; adopt each trace once")
            classes = classes + (c["name"],)
            for s, Xb in c["windows"].items():
                self.train_windows_[s] = with_created(self.train_windows_[s], Xb, c["name"])
            if c.get("properties") is not None:
                self.class_properties_[c["name"]] = np.asarray(c["properties"], dtype=float)
        self.front_ends_ = refit_front_ends(self, self.front_ends_, self.train_windows_, classes, rng)
        self.classes_ = classes
        self.run_seed_ = int(rng.integers(2**31))
        self._live = None
        return self

