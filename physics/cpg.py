"""SO(2) oscillator central pattern generator (CPG) of the AMOS II locomotion controller.

The CPG is the two-neuron SO(2)-type oscillator of Pasemann, Hild and Zahedi (2003) as used
in Manoonpong's AMOS II controllers (seed A [14], [15]): discrete time, tanh neurons,

    o1(t+1) = tanh(w11 o1(t) + w12 o2(t))
    o2(t+1) = tanh(w22 o2(t) + w21 o1(t))

with ``w11 = w22 = 1.4`` and ``w12 = -w21 = 0.18 + MI``. The modulatory input ``MI`` sets the
frequency (larger MI, faster stepping) and so selects the gait. The weight matrix is
``alpha R(phi)`` with ``alpha = sqrt(1.4^2 + w12^2) > 1`` (a stable limit cycle) and
``phi = atan(w12 / 1.4)``; the tanh makes the true period longer than ``2 pi / phi`` updates,
so `cpg_period` measures it on the limit cycle.

Gait-to-gait variability: `so2_run` can redraw ``MI`` once per cycle (at every upward zero
crossing of ``o1``) from ``MI (1 + mi_jitter N(0, 1))``, so step periods scatter around the
CPG period as a walking robot's do.

Gaits (`GAITS`): the MI values are this project's choice (the seed gives none); the duty
factors and the number of legs on the ground are those of the named hexapod gaits (tetrapod:
four legs on the ground, duty factor 2/3).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from terrainest._rng import as_generator

__all__ = ["SO2_SELF_WEIGHT", "SO2_BASE_COUPLING", "DEFAULT_UPDATE_RATE", "Gait", "GAITS",
           "so2_step", "so2_run", "cpg_period", "swing_threshold"]

SO2_SELF_WEIGHT = 1.4
"""Self-connection weights ``w11 = w22`` of the SO(2) oscillator."""
SO2_BASE_COUPLING = 0.18
"""Base cross-coupling: ``w12 = -w21 = 0.18 + MI``."""
DEFAULT_UPDATE_RATE = 27.0
"""Controller update rate in Hz (about 27 Hz on AMOS II's on-board controller; stated
estimate)."""


class Gait(NamedTuple):
    """A hexapod gait: CPG modulatory input, duty factor and legs on the ground."""

    mi: float
    duty_factor: float
    legs_on_ground: int


GAITS: dict[str, Gait | None] = {
    "tetrapod": Gait(mi=0.21, duty_factor=2.0 / 3.0, legs_on_ground=4),
    "tripod": Gait(mi=0.28, duty_factor=0.5, legs_on_ground=3),
    "wave": Gait(mi=0.12, duty_factor=5.0 / 6.0, legs_on_ground=5),
    "stand": None,
}
"""Gait name -> `Gait`; ``"stand"`` (no stepping, the leg carries its share at rest) is for
static validation."""


def _weights(mi: float) -> np.ndarray:
    w12 = SO2_BASE_COUPLING + mi
    return np.array([[SO2_SELF_WEIGHT, w12], [-w12, SO2_SELF_WEIGHT]])


def so2_step(state: Any, mi: float) -> np.ndarray:
    """One update of the SO(2) oscillator: ``tanh(W(MI) o)``; `state` shape (2,)."""
    return np.tanh(_weights(float(mi)) @ np.asarray(state, dtype=float))


def _check_mi(mi: float) -> float:
    try:
        mi = float(mi)
    except (TypeError, ValueError):
        raise ValueError(f"mi must be a number, got {mi!r}") from None
    if not (math.isfinite(mi) and 0.0 <= mi <= 0.5):
        raise ValueError(f"mi must be in [0, 0.5] (0.02 slow wave .. 0.19 fast tripod), got {mi}")
    return mi


def so2_run(n_steps: int, mi: float, *, mi_jitter: float = 0.0, initial=(0.2, 0.2),
            random_state: "int | np.random.Generator | None" = None,
            ) -> tuple[np.ndarray, np.ndarray]:
    """Run the CPG for `n_steps` updates.

    Parameters
    ----------
    n_steps : int
        Number of updates (>= 1).
    mi : float
        Modulatory input, in [0, 0.5].
    mi_jitter : float
        Relative standard deviation of the per-cycle MI (0 = a clean limit cycle).
    initial : (float, float)
        Initial neuron outputs.
    random_state : int, Generator or None
        Seed of the MI jitter (not used when ``mi_jitter == 0``).

    Returns
    -------
    outputs : ndarray, shape (n_steps, 2)
        ``(o1, o2)`` after every update.
    mi_used : ndarray, shape (n_steps,)
        The MI in force at every update.
    """
    if not (isinstance(n_steps, (int, np.integer)) and n_steps >= 1):
        raise ValueError(f"n_steps must be a positive integer, got {n_steps!r}")
    mi = _check_mi(mi)
    if not (math.isfinite(mi_jitter) and 0.0 <= mi_jitter < 1.0):
        raise ValueError(f"mi_jitter must be in [0, 1), got {mi_jitter}")
    rng = as_generator(random_state) if mi_jitter > 0 else None
    out = np.empty((int(n_steps), 2))
    mi_used = np.empty(int(n_steps))
    o = np.asarray(initial, dtype=float)
    current = mi
    for k in range(int(n_steps)):
        new = so2_step(o, current)
        if rng is not None and o[0] < 0.0 <= new[0]:
            current = min(max(mi * (1.0 + mi_jitter * rng.standard_normal()), 0.0), 0.5)
        o = new
        out[k] = o
        mi_used[k] = current
    return out, mi_used


def cpg_period(mi: float, update_rate: float = DEFAULT_UPDATE_RATE, *, n_cycles: int = 40) -> float:
    """Period of the CPG limit cycle in s for modulatory input `mi` at `update_rate` (Hz).

    Measured on the noise-free limit cycle: the mean spacing of the upward zero crossings of
    ``o1`` (linearly interpolated between updates) over `n_cycles` cycles after a transient.
    Validated against the linearised estimate ``2 pi / atan(w12 / 1.4)`` updates, which it
    exceeds by the tanh's slowing (tests), and against the step period of the walking rig.
    """
    mi = _check_mi(mi)
    if not (math.isfinite(update_rate) and update_rate > 0):
        raise ValueError(f"update_rate must be positive, got {update_rate}")
    phi = math.atan((SO2_BASE_COUPLING + mi) / SO2_SELF_WEIGHT)
    per_cycle = int(math.ceil(2.0 * math.pi / phi)) * 4
    out, _ = so2_run(per_cycle * (n_cycles + 5), mi)
    x = out[:, 0]
    up = np.flatnonzero((x[:-1] < 0.0) & (x[1:] >= 0.0))[3:]
    crossings = up + (-x[up]) / (x[up + 1] - x[up])
    return float(np.mean(np.diff(crossings))) / float(update_rate)


def swing_threshold(mi: float, duty_factor: float) -> float:
    """Level of ``o1`` above which the leg swings, so that it swings ``1 - duty_factor`` of a cycle.

    The quantile `duty_factor` of ``o1`` over the noise-free limit cycle.
    """
    mi = _check_mi(mi)
    if not 0.0 < duty_factor < 1.0:
        raise ValueError(f"duty_factor must be in (0, 1), got {duty_factor}")
    phi = math.atan((SO2_BASE_COUPLING + mi) / SO2_SELF_WEIGHT)
    per_cycle = int(math.ceil(2.0 * math.pi / phi))
    out, _ = so2_run(per_cycle * 60, mi)
    return float(np.quantile(out[per_cycle * 10:, 0], duty_factor))
