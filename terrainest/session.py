"""One pass of a fitted `TerrainEstimator` over a course: the run-time state, kept apart from it.

A `Session` holds what changes while the robot drives: the fused terrain belief
(`terrainest.filters.FusionFilter`), the property Kalman filter, the auto-labeller's buffers, and
the session's own copy of the measurement models once a class has been created. The fitted
estimator is only read, so results depend on the inputs and the estimator's `random_state`
alone, whatever was run before.

Physical properties follow seed B's eqs. 8-9 generalised: the posterior over the known classes
weights their catalogue properties (mean and spread as covariance), fed to a random-walk Kalman
filter whose covariance is inflated at every switch of the most probable terrain.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from terrainest.autolabel import AutoLabeler, Proposal
from terrainest.catalogue import PROPERTY_NAMES
from terrainest.filters.fuse import (FusionFilter, FusionParams, WindowMeasurement, fault_prior,
                                     fault_probabilities, stuck_llr)
from terrainest.filters.hmm import map_index, sticky_transition_matrix
from terrainest.filters.properties import PropertyFilter
from terrainest.frontend import BlockStream, FlagStream
from terrainest.training import refit_front_ends, with_created

__all__ = ["Session", "Stream", "property_measurement"]

NOVELTY_MIN_RELIABILITY = 0.95  # windows more disturbed than this give no novelty evidence
#: Total-variation distance from the prior below which a belief carries no information.
INFORMED_TOLERANCE = 1e-3
_PROPERTY_FLOOR_STD = np.array([0.1, 0.05, 0.0002])
_SWITCH_INFLATION = 4.0


def property_measurement(weights: np.ndarray, names: Sequence[str],
                         catalogue: Mapping[str, np.ndarray]) -> tuple[Any, Any]:
    """Weighted catalogue properties of the classes `names` and their spread as covariance
    (None, None when no weighted class has properties)."""
    have = [i for i, k in enumerate(names) if k in catalogue]
    if not have:
        return None, None
    w = np.asarray(weights, dtype=float)[have]
    if not np.isfinite(w).all() or w.sum() <= 1e-9:
        return None, None
    w = w / w.sum()
    theta = np.array([catalogue[names[i]] for i in have])
    z = w @ theta
    dev = theta - z
    return z, (dev.T * w) @ dev + np.diag(_PROPERTY_FLOOR_STD**2)


class Session:
    """The run-time state of one pass over a course (see the module docstring).

    Parameters
    ----------
    estimator : TerrainEstimator
        Fitted; read, never changed.
    """

    def __init__(self, estimator: Any) -> None:
        est = estimator
        self.est = est
        self.classes = tuple(est.classes_)
        self.front_ends = dict(est.front_ends_)
        self.train = dict(est.train_windows_)
        self.properties = dict(est.class_properties_)
        self.rng = np.random.default_rng(est.run_seed_)
        self.labeler = AutoLabeler(est.sensor_names_, min_new_windows=est.min_new_windows,
                                   retrain_every=est.retrain_every,
                                   max_per_class=est.max_per_class)
        self.filter = FusionFilter(self._params())
        self.property_filter = PropertyFilter(PROPERTY_NAMES, process_std=[0.05, 0.02, 2e-4],
                                              dt=est.hop_seconds, initial_mean=[7.0, 0.5, 0.002],
                                              initial_std=[3.0, 0.5, 0.005])
        self.created: list[dict[str, Any]] = []
        self.last_map: str | None = None
        self.evidence = False
        self.missing = {s: 0 for s in est.sensor_names_}

    @property
    def hypotheses(self) -> tuple[str, ...]:
        return self.classes + (("new",) if self.est.new_terrain else ())

    def _params(self) -> FusionParams:
        est = self.est
        A = sticky_transition_matrix(len(self.hypotheses), expected_duration=est.expected_duration,
                                     dt=est.hop_seconds,
                                     new_state=len(self.classes) if est.new_terrain else None,
                                     new_entry_weight=est.new_entry_weight)
        looks = {s: fe.look_prior() for s, fe in self.front_ends.items()}
        entry = stay = 0.0
        stuck: dict[str, float] = {}
        if est.sensor_health and est.new_terrain and all(q is not None for q in looks.values()):
            entry, stay = fault_prior(A, {s: 1.0 - float(np.exp(q[-1])) for s, q in looks.items()})
            # no training window is stuck: the observers' stuck threshold is longer than any
            # run of equal samples in training
            stuck = {s: stuck_llr(len(y)) for s, (_, y, *_) in self.train.items()}
        return FusionParams(transition=A, new_terrain=est.new_terrain, floor=est.floor,
                            weights=dict(est.fusion_weights_),
                            solo_weights=dict(est.solo_weights_),
                            look_priors=looks, fault_entry=entry, fault_stay=stay,
                            stuck_llr=stuck,
                            look_mix=est.look_mix, look_memory=float(est.look_memory),
                            novelty_min_reliability=NOVELTY_MIN_RELIABILITY)

    # -- one window ---------------------------------------------------------------------------
    def advance(self, measurements: Mapping[str, WindowMeasurement],
                windows: Mapping[str, np.ndarray]) -> dict[str, Any]:
        """Fuse one window, update the properties and let the labeller see it.

        `windows` are the window's cut samples per sensor (n_channels, length), for the
        labeller's buffers. Returns the belief row (``posterior``, ``map``, ``event``,
        ``property_mean``, ``property_std``, ``loglik`` and ``weight`` per sensor).
        """
        post = self.filter.update(measurements)
        terms = self.filter.state.terms
        hyps = self.hypotheses
        map_ = hyps[map_index(post, len(hyps) - 1 if self.est.new_terrain else None)]
        self.evidence |= terms.total is not None
        prior = self.filter.prior
        informed = bool(self.evidence and 0.5 * np.abs(post - prior).sum() > INFORMED_TOLERANCE)
        self.property_filter.predict()
        if self.last_map is not None and map_ != self.last_map:
            self.property_filter.inflate(_SWITCH_INFLATION)
        z, R = property_measurement(post[: len(self.classes)], self.classes, self.properties)
        if z is not None:
            self.property_filter.update(z, R)
        event = None
        if self.est.auto_label and self.est.new_terrain:
            proposal = self.labeler.observe(map_ if informed else "", windows, self._class_count)
            if proposal is not None:
                event = self._take(proposal)
        self.last_map = map_
        events = [event] + self._losses(measurements)
        return {"posterior": post, "map": map_ if informed else "", "event": event,
                "events": events, "informed": informed,
                "property_mean": self.property_filter.mean.copy(),
                "property_std": self.property_filter.std.copy(),
                "loglik": terms.rows, "weight": terms.weights,
                "faults": fault_probabilities(self.filter.state)}

    def advance_window(self, measurements: Mapping[str, WindowMeasurement],
                       windows: Mapping[str, np.ndarray], k: int, t: float) -> dict[str, Any]:
        """`advance` for window `k` (ending at `t` s); an event says which window made it."""
        row = self.advance(measurements, windows)
        if row["event"] is not None:
            row["event"].update({"window": k, "t": float(t)})
        return row

    def _losses(self, measurements: Mapping[str, WindowMeasurement]) -> list[dict[str, Any]]:
        """A ``sensor_lost`` event when a given sensor has delivered nothing for longer than a
        window (consecutive windows without a measurement), once per outage."""
        est, out = self.est, []
        for s, m in measurements.items():
            if not np.isnan(m.loglik).all():
                self.missing[s] = 0
                continue
            self.missing[s] += 1
            if self.missing[s] == 2:  # two windows without a sample: longer than one window
                out.append({"kind": "sensor_lost", "sensor": s,
                            "since": float(m.t - est.window - (self.missing[s] - 1) * est.hop_seconds)})
        return out

    def _class_count(self, name: str) -> int:
        return int(min(np.sum(y == name) for _, y, _ in self.train.values()))

    # -- created classes ----------------------------------------------------------------------
    def _take(self, proposal: Proposal) -> dict[str, Any]:
        """Retrain this session's models with a proposal; a created class joins the filter."""
        event: dict[str, Any] = {"name": proposal.name, "kind": proposal.kind}
        if proposal.kind == "created":
            z, R = self._buffer_properties(proposal.windows)
            event["properties"] = None if z is None else dict(zip(PROPERTY_NAMES, z.tolist()))
            event["properties_std"] = (None if R is None else
                                       dict(zip(PROPERTY_NAMES, np.sqrt(np.diag(R)).tolist())))
            if z is not None:
                self.properties[proposal.name] = z
            self.classes = self.classes + (proposal.name,)
            self.created.append({"name": proposal.name, "windows": {}, "properties": z})
        record = next(c for c in self.created if c["name"] == proposal.name)
        self._add_training(proposal.name, proposal.windows, record)
        if proposal.kind == "created":
            self.filter.grow(self._params())
        return event

    def _add_training(self, name: str, windows: Mapping[str, np.ndarray],
                      record: dict[str, Any]) -> None:
        est = self.est
        for s in est.sensor_names_:
            Xb = windows.get(s)
            if Xb is not None and Xb.size:
                self.train[s] = with_created(self.train[s], Xb, name)
                old = record["windows"].get(s)
                record["windows"][s] = Xb if old is None else np.concatenate([old, Xb])
        self.front_ends = refit_front_ends(est, self.front_ends, self.train, self.classes, self.rng)

    def _buffer_properties(self, windows: Mapping[str, np.ndarray]) -> tuple[Any, Any]:
        """Properties of the buffered new terrain: the sensors' fused mean log-posterior over
        the known classes weights their properties, so the nearest known terrains weigh most."""
        known = list(self.classes)
        total = np.zeros(len(known))
        seen = False
        for s in self.est.sensor_names_:
            X = windows.get(s)
            if X is None or not len(X):
                continue
            model = self.front_ends[s].model
            P, rel = model.proba(X)
            P = P[rel > 0]
            if P.size:
                order = [list(model.classes_).index(k) for k in known]
                total += self.est.fusion_weights_.get(s, 1.0) * np.log(np.clip(P[:, order], 1e-9, 1)).mean(axis=0)
                seen = True
        if not seen:
            return None, None
        w = np.exp(total - total.max())
        return property_measurement(w / w.sum(), known, self.properties)


class Stream:
    """A session fed with samples as they arrive (`TerrainEstimator.step`).

    Each sensor's samples go to a `terrainest.frontend.BlockStream` and to its observers
    (`terrainest.frontend.FlagStream`); window ``k`` (ending at ``k hop + window`` s) is
    measured once every sensor's segment for it is ready (its exciser's look-ahead after it),
    exactly as `TerrainEstimator.run` measures it from whole recordings.
    """

    def __init__(self, estimator: Any) -> None:
        self.session = Session(estimator)
        self.hop, self.window = estimator.hop_seconds, estimator.window
        fes = self.session.front_ends
        self.streams = {s: BlockStream(n_channels=len(estimator.channels_[s]),
                                       sample_rate=estimator.sample_rates_[s], hop=self.hop,
                                       length=fes[s].length, lead=fes[s].lead, ahead=fes[s].ahead)
                        for s in estimator.sensor_names_}
        self.flags = {s: FlagStream(fes[s], len(estimator.channels_[s]))
                      for s in estimator.sensor_names_}
        self.k = 0

    def push(self, samples: Mapping[str, np.ndarray]) -> list[dict[str, Any]]:
        """Append checked samples per sensor; the rows of the windows now ready."""
        for s, a in samples.items():
            self.streams[s].push(a)
            self.flags[s].push(a)
        return self._windows(lambda st, k: st.ready(k))

    def finish(self) -> list[dict[str, Any]]:
        """The rows of the windows whose own samples have arrived, with NaN for the samples
        after them that never will."""
        return self._windows(lambda st, k: st.complete(k))

    def _windows(self, available: Any) -> list[dict[str, Any]]:
        rows = []
        while self.streams and all(available(st, self.k) for st in self.streams.values()):
            k, t = self.k, self.k * self.hop + self.window
            fes = self.session.front_ends
            measured = {}
            for s, st in self.streams.items():
                window, excised = fes[s].stream_window(*st.segment(k, *fes[s].segment_grid))
                measured[s] = fes[s].measure(window[None], np.array([t]),
                                             self.flags[s].window(st.start(k), fes[s].length),
                                             excised[None])
            rows.append(self.session.advance_window({s: m[0][0] for s, m in measured.items()},
                                                    {s: m[1][0] for s, m in measured.items()}, k, t))
            self.k = k + 1
            for s, st in self.streams.items():
                st.release(k + 1)
                self.flags[s].release(st.start(k + 1))
        return rows
