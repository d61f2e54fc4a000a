"""Sensor models and the sensor fault model.

- `HallSensor`: an SS49E-like linear Hall sensor reading an axially magnetised cylindrical
  magnet; output voltage is a nonlinear function of the magnet's distance.
- `quantise`: ADC quantisation with saturation.
- `inject_faults`, `Fault`, `fault_mask`, `FAULT_KINDS`: the sensor fault model, which lives in
  `terrainest.physics.faults` and is re-exported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from terrainest.physics.faults import FAULT_KINDS, Fault, fault_mask, inject_faults

__all__ = ["HallSensor", "quantise", "inject_faults", "fault_mask", "FAULT_KINDS", "Fault"]


@dataclass(frozen=True)
class HallSensor:
    """SS49E-like ratiometric linear Hall sensor facing an axially magnetised disc magnet.

    The on-axis flux density of a cylinder magnet of remanence ``B_r``, radius ``R`` and length
    ``L`` at distance ``z`` from its face is (exact magnetostatics of a uniformly magnetised
    cylinder)::

        B(z) = B_r / 2 * ((z + L) / sqrt(R^2 + (z + L)^2) - z / sqrt(R^2 + z^2))

    and the sensor's output is ``V = V_q + S * B`` clipped to its output span.

    Parameters
    ----------
    remanence : float
        Magnet remanence in T (N35 neodymium: 1.2 T).
    magnet_radius, magnet_length : float
        Magnet size in m (5 mm x 3 mm disc by default).
    sensitivity : float
        Output sensitivity in V/T (SS49E datasheet: 1.4 mV/G typical = 14 V/T).
    quiescent : float
        Output at zero field in V (2.5 V at 5 V supply).
    v_min, v_max : float
        Output span in V (SS49E: 0.86 V to 4.21 V typical).
    noise_rms : float
        Output noise in V RMS.

    Notes
    -----
    Validated against the closed-form far-field dipole limit
    ``B -> mu0 m / (2 pi z^3)`` with ``m = B_r pi R^2 L / mu0`` (see tests).
    """

    remanence: float = 1.2
    magnet_radius: float = 2.5e-3
    magnet_length: float = 3.0e-3
    sensitivity: float = 14.0
    quiescent: float = 2.5
    v_min: float = 0.86
    v_max: float = 4.21
    noise_rms: float = 0.003

    def __post_init__(self) -> None:
        for name in ("remanence", "magnet_radius", "magnet_length", "sensitivity"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"HallSensor.{name} must be positive and finite, got {value}")
        if not (self.v_min < self.quiescent < self.v_max):
            raise ValueError("HallSensor needs v_min < quiescent < v_max")
        if not (math.isfinite(self.noise_rms) and self.noise_rms >= 0):
            raise ValueError(f"HallSensor.noise_rms must be >= 0, got {self.noise_rms}")

    def field(self, distance: Any) -> np.ndarray:
        """On-axis flux density in T at `distance` (m, > 0) from the magnet face."""
        z = np.asarray(distance, dtype=float)
        if np.any(~np.isfinite(z)) or np.any(z <= 0):
            raise ValueError("distance must be finite and positive (the magnet may not touch the sensor)")
        r2 = self.magnet_radius**2
        zl = z + self.magnet_length
        return 0.5 * self.remanence * (zl / np.sqrt(r2 + zl**2) - z / np.sqrt(r2 + z**2))

    def voltage(self, distance: Any, *, rng: np.random.Generator | None = None) -> np.ndarray:
        """Output voltage in V at `distance` (m); noise is added when `rng` is given."""
        v = self.quiescent + self.sensitivity * self.field(distance)
        if rng is not None and self.noise_rms > 0:
            v = v + rng.normal(0.0, self.noise_rms, size=np.shape(v))
        return np.clip(v, self.v_min, self.v_max)


def quantise(values: Any, *, bits: int = 10, v_ref: float = 5.0, v_low: float = 0.0) -> np.ndarray:
    """ADC quantisation: map `values` in [v_low, v_ref] to ``2**bits`` levels and back.

    Values outside the range saturate; NaN stays NaN. The result is the code's centre value
    in the input's unit (``v_low + code * lsb``, ``lsb = (v_ref - v_low) / 2**bits``).
    """
    if not (isinstance(bits, (int, np.integer)) and 1 <= bits <= 32):
        raise ValueError(f"bits must be an integer in 1..32, got {bits!r}")
    if not (math.isfinite(v_ref) and math.isfinite(v_low) and v_ref > v_low):
        raise ValueError(f"need finite v_low < v_ref, got v_low={v_low}, v_ref={v_ref}")
    x = np.asarray(values, dtype=float)
    levels = 2**int(bits)
    lsb = (v_ref - v_low) / levels
    with np.errstate(invalid="ignore"):
        code = np.clip(np.floor((x - v_low) / lsb), 0, levels - 1)
    return v_low + code * lsb
