"""Average run lengths of Page's one-sided CUSUM, and the thresholds that give a target one.

A statistic ``S_0 = 0``, ``S_t = max(0, S_{t-1} + x_t)`` with i.i.d. increments ``x_t`` alarms
when ``S_t > h``; its average run length ``ARL(h)`` is the mean number of samples to the first
alarm. Two ways to compute it:

- Siegmund's closed-form approximation for Gaussian increments ``N(shift - drift, 1)``
  (`siegmund_arl`, inverted by `cusum_threshold`);
- the Markov-chain approximation of Brook and Evans (1972) for any increment distribution
  (`markov_arl`, inverted by `markov_threshold`): ``[0, h]`` is cut into `states` cells plus
  the atom at 0, and the expected time to absorption above ``h`` solves a linear system.

Both are validated against Monte Carlo runs on Gaussian noise (``tests/filters/test_change.py``).
`terrainest.filters.change` builds its detector's thresholds on them.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
from scipy import linalg, optimize

__all__ = ["siegmund_arl", "cusum_threshold", "markov_arl", "markov_threshold"]


def positive(name: str, value: Any, *, above: float = 0.0) -> float:
    """`value` as a float, or a ValueError naming `name` when it is not a finite number above
    `above`."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number > {above:g}, got {value!r}") from None
    if not (math.isfinite(value) and value > above):
        raise ValueError(f"{name} must be a finite number > {above:g}, got {value}")
    return value


def siegmund_arl(threshold: float, drift: float = 0.5, shift: float = 0.0) -> float:
    """Siegmund's approximation of the ARL of a one-sided CUSUM on Gaussian data.

    For ``S_t = max(0, S_{t-1} + u_t - k)`` with ``u_t ~ N(shift, 1)`` and an alarm when
    ``S_t > h``, with ``d = shift - k`` and ``b = h + 1.166``::

        ARL = (exp(-2 d b) + 2 d b - 1) / (2 d^2)        (b^2 when d = 0)

    Parameters
    ----------
    threshold : float
        ``h`` in sd (>= 0).
    drift : float
        Reference value ``k`` in sd.
    shift : float
        Mean of the data in sd (0: in control, the ARL between false alarms; a shift: the mean
        detection delay from a change at the start, in samples).

    Returns
    -------
    float
        ARL in samples (inf when it overflows).
    """
    h = float(threshold)
    if not (math.isfinite(h) and h >= 0):
        raise ValueError(f"threshold must be a finite number >= 0, got {threshold!r}")
    d, b = float(shift) - float(drift), h + 1.166
    if abs(d) < 1e-9:
        return b * b
    if -2 * d * b > 700:
        return math.inf
    return (math.exp(-2 * d * b) + 2 * d * b - 1) / (2 * d * d)


def cusum_threshold(arl: float, drift: float = 0.5, *, sides: int = 2) -> float:
    """Threshold ``h`` (sd) of the Gaussian mean CUSUM for a target ARL, by Siegmund's formula.

    Parameters
    ----------
    arl : float
        Target average run length between false alarms on ``N(0, 1)`` data, in samples.
    drift : float
        Reference value ``k`` in sd (> 0).
    sides : {1, 2}
        1: one statistic (``mean_up``); 2: both mean statistics, whose false-alarm rates add
        (each side gets ARL ``2 * arl``).

    Returns
    -------
    float
        ``h`` in sd.
    """
    arl, drift = positive("arl", arl), positive("drift", drift)
    if sides not in (1, 2):
        raise ValueError(f"sides must be 1 or 2, got {sides!r}")
    target = arl * sides
    floor = siegmund_arl(0.0, drift)
    if target <= floor:
        raise ValueError(f"arl must exceed {floor / sides:.3g} samples for drift={drift:g} (h = 0), got {arl:g}")
    hi = 1.0
    while siegmund_arl(hi, drift) < target:
        hi *= 2.0
    return float(optimize.brentq(lambda h: math.log(siegmund_arl(h, drift)) - math.log(target),
                                 0.0, hi, xtol=1e-10))


def markov_arl(threshold: float, increment_cdf: Callable[[np.ndarray], np.ndarray], *,
               states: int = 1000) -> float:
    """ARL of a one-sided CUSUM from 0, by the Markov chain of Brook and Evans (1972).

    ``S_t = max(0, S_{t-1} + x_t)`` with i.i.d. increments ``x_t`` of distribution function
    `increment_cdf`, alarm when ``S_t > h``. The state is 0 (an atom) or one of `states` cells of
    width ``w = h / states`` represented by their midpoints ``v_i = (i - 1/2) w``; the transition
    probabilities are ``P(i -> 0) = F(-v_i)`` and ``P(i -> j) = F(j w - v_i) - F((j-1) w - v_i)``,
    and the ARL solves ``(I - R) L = 1`` (``L_0`` is the ARL from 0).

    Parameters
    ----------
    threshold : float
        ``h`` (> 0), in the increments' units.
    increment_cdf : callable
        ``F(x)``, vectorised over an array.
    states : int
        Cells of the discretisation (the error falls as ``1 / states^2`` for smooth ``F``).

    Returns
    -------
    float
        ARL in samples (inf when the chain never leaves ``[0, h]``).
    """
    h = positive("threshold", threshold)
    if isinstance(states, bool) or not isinstance(states, (int, np.integer)) or states < 2:
        raise ValueError(f"states must be an integer >= 2, got {states!r}")
    m, w = int(states), h / int(states)
    # R[i, j] for cells i, j >= 1 depends on j - i only (a Toeplitz block); the atom 0 borders it.
    offsets = increment_cdf((np.arange(-m, m) + 0.5) * w)  # F((d + 1/2) w), d = -m .. m-1
    from_zero = increment_cdf(np.arange(m + 1) * w)  # F(j w): the row of the atom
    d = np.arange(-(m - 1), m)
    cell = offsets[d + m] - offsets[d + m - 1]  # R[i, j] with j - i = d
    column, row = -cell[m - 1 - np.arange(m)], -cell[m - 1 + np.arange(m)]
    column[0] = row[0] = 1.0 + column[0]  # I - R on the block
    into_zero = offsets[m - np.arange(1, m + 1)]  # R[i, 0] = F(-(i - 1/2) w)
    rhs = np.column_stack([np.ones(m), -into_zero])
    try:
        x = linalg.solve_toeplitz((column, row), rhs)
    except (linalg.LinAlgError, ValueError):
        return math.inf
    out_of_zero = -np.diff(from_zero)  # -R[0, j], j >= 1
    denominator = 1.0 - from_zero[0] - out_of_zero @ x[:, 1]
    arl = (1.0 - out_of_zero @ x[:, 0]) / denominator if denominator > 0 else math.inf
    return float(arl) if np.isfinite(arl) and arl > 0 else math.inf


def markov_threshold(arl: float, increment_cdf: Callable[[np.ndarray], np.ndarray], *,
                     states: int = 1000) -> float:
    """Threshold ``h`` whose `markov_arl` equals `arl` (samples); ValueError if `arl` is below
    the ARL as ``h -> 0`` (an alarm at the first positive increment)."""
    arl = positive("arl", arl)
    floor = markov_arl(1e-9, increment_cdf, states=states)
    if arl <= floor:
        raise ValueError(f"arl must exceed {floor:.3g} samples (the run length with h -> 0), got {arl:g}")
    lo, hi = 1e-9, 1.0
    while markov_arl(hi, increment_cdf, states=states) < arl:
        lo, hi = hi, 2.0 * hi
        if hi > 1e9:
            raise ValueError(f"no threshold reaches arl={arl:g}: the increments do not drift down")
    target = math.log(arl)
    return float(optimize.brentq(lambda h: math.log(markov_arl(h, increment_cdf, states=states)) - target,
                                 lo, hi, xtol=1e-9, rtol=1e-7))
