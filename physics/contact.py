"""Ground-contact force laws of the hexapod foot, as pure numpy reference functions.

Every law maps the penetration ``d`` of the foot below the undisturbed surface (m, positive
into the ground) and its rate ``d_dot`` (m/s) to the vertical ground reaction force on the foot
(N). Every law is compressive: it never pulls (``F >= 0``) and it is zero out of contact.
`HexapodLeg` evaluates the same formulas as Exudyn symbolic user functions (near C++ speed);
the test suite checks the symbolic and the numpy versions against each other and against
independent results named in each docstring.

Laws
----
- `hunt_crossley_force`: ``F = k d^n + c d^n d_dot`` with ``c = 3/2 alpha k`` [HC].
- `hertz_stiffness`: ``k`` of a rubber hemisphere (the foot) on an elastic half-space.
- `foam_stress` / `foam_layer_force`: a Gibson-Ashby foam layer on a rigid floor (linear
  elastic, collapse plateau, densification, bottoming out) with Hunt-Crossley-type
  viscoelastic damping [GA].
- `fibrous_stress` / `fibrous_layer_force`: a compacting fibre layer (grass, carpet pile).
- `bekker_pressure` / `scm_pressure` / `scm_force`: Bekker pressure-sinkage on loading, stiff
  elastic unloading, permanent sinkage: the scheme of Chrono's SCM soil [Wong], [SCM].

References are those of `terrainest.physics.terrain`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "hunt_crossley_force",
    "hertz_stiffness",
    "foam_stress",
    "foam_layer_force",
    "fibrous_stress",
    "fibrous_layer_force",
    "bekker_pressure",
    "scm_pressure",
    "scm_force",
    "FOAM_BOTTOM_RATIO",
    "FIBROUS_COMPACTION",
]

FOAM_BOTTOM_RATIO = 20.0
"""Stress (in units of the plateau stress) at which the densification branch of the foam law
is continued linearly: the foam is practically solid there and the foot bottoms out on the
floor beneath."""

FIBROUS_COMPACTION = 0.9
"""Strain of a fibre layer beyond which its stiffening law is continued linearly (bottoming
out on the soil or floor beneath)."""


def _arr(x: Any) -> np.ndarray:
    return np.asarray(x, dtype=float)


def hunt_crossley_force(d: Any, d_dot: Any, *, k: float, n: float, alpha: float) -> np.ndarray:
    """Hunt-Crossley contact force ``F = k d^n + c d^n d_dot`` with ``c = 1.5 alpha k``.

    Parameters
    ----------
    d : array_like
        Penetration in m (positive in contact); any shape.
    d_dot : array_like
        Penetration rate in m/s (positive while loading), broadcast with `d`.
    k : float
        Contact stiffness in N/m^n.
    n : float
        Contact exponent (1.5 for Hertz, 1 for a linear contact).
    alpha : float
        Damping factor in s/m.

    Returns
    -------
    ndarray
        Force in N, same shape as ``d + d_dot``; zero where ``d <= 0`` and clipped at zero
        where fast unloading would make it pull.

    Notes
    -----
    Validated against Hunt & Crossley's small-velocity result: the coefficient of
    restitution of an impact at speed ``v`` is ``e ~ 1 - alpha v``, so the energy lost per
    impact is ``(1 - e^2) m v^2 / 2 ~ alpha m v^3``; the tests integrate an impact of this law
    with scipy and with the Exudyn rig and compare the loss with the damping integral
    ``int c d^n d_dot^2 dt`` and with this first-order estimate.
    """
    d = _arr(d)
    d_dot = _arr(d_dot)
    dn = np.power(np.maximum(d, 0.0), n)
    force = k * dn * (1.0 + 1.5 * alpha * d_dot)
    return np.where(d > 0, np.maximum(force, 0.0), 0.0)


def hertz_stiffness(foot_modulus: float, foot_poisson: float, ground_modulus: float,
                    ground_poisson: float, radius: float, n: float = 1.5) -> float:
    """Contact stiffness ``k = 4/3 E* R^(2 - n)`` of a rubber foot on a half-space.

    ``1/E* = (1 - nu_f^2)/E_f + (1 - nu_g^2)/E_g``: the softer body (the rubber foot on a
    floor) dominates. For ``n = 3/2`` this is Hertz's sphere on a half-space,
    ``F = 4/3 E* sqrt(R) d^(3/2)`` (K. L. Johnson, *Contact Mechanics*, Cambridge 1985,
    ch. 4); for ``n = 1`` it is
    a linear contact with ``k = 4/3 E* R``, within 2/3 of Boussinesq's flat punch of radius R
    (``2 E* R``). Units: Pa, m -> N/m^n.
    """
    for name, value in (("foot_modulus", foot_modulus), ("ground_modulus", ground_modulus),
                        ("radius", radius), ("n", n)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be positive and finite, got {value}")
    for name, value in (("foot_poisson", foot_poisson), ("ground_poisson", ground_poisson)):
        if not 0.0 <= value <= 0.5:
            raise ValueError(f"{name} must be in [0, 0.5], got {value}")
    e_star = 1.0 / ((1 - foot_poisson**2) / foot_modulus + (1 - ground_poisson**2) / ground_modulus)
    return 4.0 / 3.0 * e_star * radius ** (2.0 - n)


def foam_stress(strain: Any, *, youngs_modulus: float, plateau_stress: float,
                densification_strain: float) -> np.ndarray:
    """Quasi-static compressive stress of an open-cell foam (Pa) at engineering `strain`.

    Three regimes [GA, ch. 5]: linear elasticity ``E eps`` up to the collapse strain
    ``eps_y = sigma_pl / E``; the collapse plateau rising into densification as
    ``sigma_pl (eps_D - eps_y) / (eps_D - eps)`` (the ``m = 1`` form of Gibson and Ashby's
    densification expression, continuous at ``eps_y``); and, from the strain where that stress
    reaches ``FOAM_BOTTOM_RATIO * sigma_pl``, a linear continuation with the slope reached
    there (the compacted foam bottoms out on the floor beneath; no singularity for the solver).
    A foam with no plateau (``plateau_stress = 0`` or ``>= E eps_D / 2``) is linear up to half
    the densification strain and then densifies in the same way.

    Validated by its limits: slope ``E`` at zero strain, ``sigma_pl`` at ``eps_y``, continuity
    and monotonicity across the three branches (tests), and against the analytic sinkage of
    the rig at rest.
    """
    eps = np.maximum(_arr(strain), 0.0)
    e_mod, eps_d = float(youngs_modulus), float(densification_strain)
    sigma_pl = float(plateau_stress)
    if not (0 < sigma_pl < 0.5 * e_mod * eps_d):
        sigma_pl = 0.5 * e_mod * eps_d
    eps_y = sigma_pl / e_mod
    gap_c = (eps_d - eps_y) / FOAM_BOTTOM_RATIO
    eps_c = eps_d - gap_c
    sigma_c = sigma_pl * FOAM_BOTTOM_RATIO
    slope_c = sigma_pl * (eps_d - eps_y) / gap_c**2
    plateau = sigma_pl * (eps_d - eps_y) / np.maximum(eps_d - eps, gap_c)
    return np.where(eps <= eps_y, e_mod * eps,
                    np.where(eps <= eps_c, plateau, sigma_c + slope_c * (eps - eps_c)))


def foam_layer_force(d: Any, d_dot: Any, *, area: float, thickness: float, youngs_modulus: float,
                     plateau_stress: float, densification_strain: float,
                     alpha: float) -> np.ndarray:
    """Force (N) of a foam layer of `thickness` (m) under a flat foot of bearing `area` (m^2).

    ``F = A sigma(d / h) (1 + 1.5 alpha d_dot)`` clipped at zero: the quasi-static foam stress of
    `foam_stress` with Hunt-Crossley-type viscoelastic damping (force-proportional, so no jump
    at touch-down and no pull at lift-off). Validated as `foam_stress` (static sinkage of the
    rig) and, for the damping, as `hunt_crossley_force`.
    """
    d = _arr(d)
    sigma = foam_stress(np.maximum(d, 0.0) / thickness, youngs_modulus=youngs_modulus,
                        plateau_stress=plateau_stress, densification_strain=densification_strain)
    force = area * sigma * (1.0 + 1.5 * alpha * _arr(d_dot))
    return np.where(d > 0, np.maximum(force, 0.0), 0.0)


def fibrous_stress(strain: Any, *, youngs_modulus: float) -> np.ndarray:
    """Compressive stress (Pa) of a fibre layer: ``E eps / (1 - eps)`` (compaction stiffening).

    Fibres (grass blades, carpet pile) bend and pack: the layer is soft at first and
    stiffens as the free volume closes, without a plateau. Beyond ``FIBROUS_COMPACTION`` the
    law continues linearly with the slope reached there (bottoming out on the soil or floor
    beneath). Slope ``E`` at zero strain (tested); a stated modelling choice, not a published
    law for the seeds' samples.
    """
    eps = np.maximum(_arr(strain), 0.0)
    e_c = FIBROUS_COMPACTION
    sigma_c = youngs_modulus * e_c / (1 - e_c)
    slope_c = youngs_modulus / (1 - e_c) ** 2
    soft = youngs_modulus * eps / (1.0 - np.minimum(eps, e_c))
    return np.where(eps <= e_c, soft, sigma_c + slope_c * (eps - e_c))


def fibrous_layer_force(d: Any, d_dot: Any, *, area: float, thickness: float,
                        youngs_modulus: float, alpha: float) -> np.ndarray:
    """Force (N) of a fibre layer under a flat foot: ``A sigma(d/h) (1 + 1.5 alpha d_dot)``.

    Clipped at zero (never pulls); validated as `fibrous_stress` and `hunt_crossley_force`.
    """
    d = _arr(d)
    sigma = fibrous_stress(np.maximum(d, 0.0) / thickness, youngs_modulus=youngs_modulus)
    force = area * sigma * (1.0 + 1.5 * alpha * _arr(d_dot))
    return np.where(d > 0, np.maximum(force, 0.0), 0.0)


def bekker_pressure(z: Any, *, n: float, kc: float, kphi: float, b: float) -> np.ndarray:
    """Bekker's pressure-sinkage law ``p = (k_c / b + k_phi) z^n`` in Pa (zero for ``z <= 0``).

    `z` sinkage in m, `b` the smaller dimension of the contact patch in m (the radius of a
    circular plate), `kc` in N/m^(n+1), `kphi` in N/m^(n+2) [Wong]. Validated against
    Wong's worked values for dry sand (tests) and against the rig's static sinkage.
    """
    zz = np.maximum(_arr(z), 0.0)
    return (kc / b + kphi) * np.power(zz, n)


def scm_pressure(z: Any, z_max: Any, *, n: float, kc: float, kphi: float, b: float,
                 unloading_modulus: float) -> np.ndarray:
    """Soil pressure (Pa) of the SCM scheme at sinkage `z` after a largest sinkage `z_max`.

    Loading beyond the largest sinkage so far follows Bekker's law; below it the soil
    unloads (and reloads) elastically with slope `unloading_modulus` (Pa/m) from
    ``p(z_max)``, so a permanent hole of depth ``z_max - p(z_max) / K_e`` remains when the foot
    lifts [SCM]. ``p = bekker(z)`` if ``z >= z_max``, else ``max(0, bekker(z_max) - K_e
    (z_max - z))``. Validated against the closed-form permanent sinkage (tests).
    """
    z = _arr(z)
    z_max = np.maximum(_arr(z_max), 0.0)
    p_load = bekker_pressure(z, n=n, kc=kc, kphi=kphi, b=b)
    p_max = bekker_pressure(z_max, n=n, kc=kc, kphi=kphi, b=b)
    p_unload = np.maximum(p_max - unloading_modulus * (z_max - z), 0.0)
    return np.where(z >= z_max, p_load, p_unload)


def scm_force(z: Any, z_dot: Any, z_max: Any, *, area: float, n: float, kc: float, kphi: float,
              b: float, unloading_modulus: float, alpha: float) -> np.ndarray:
    """Foot force (N) on granular soil: ``A p_SCM(z, z_max) (1 + 1.5 alpha z_dot)``, >= 0."""
    z = _arr(z)
    p = scm_pressure(z, z_max, n=n, kc=kc, kphi=kphi, b=b, unloading_modulus=unloading_modulus)
    force = area * p * (1.0 + 1.5 * alpha * _arr(z_dot))
    return np.where(z > 0, np.maximum(force, 0.0), 0.0)
