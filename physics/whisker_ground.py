"""What the ground does to the whisker rig: the rubber tip's contact law on each terrain and the
excitation tables along the driven path (tip and wheel heights, their rates, the contact law
under the tip), sampled at every solver step for `terrainest.physics.whisker`'s Exudyn model.

The contact laws are the analytic ones named in `tip_contact_law` (Hertz, a compliant layer,
Bekker); the heights are the rolling envelopes of `terrainest.physics.profiles.path_profile`
under the tip and wheel radii.
"""

from __future__ import annotations

import math

import numpy as np

from terrainest.physics.profiles import path_profile, rolling_envelope
from terrainest.physics.terrain import Course, Terrain, get_terrain
from terrainest.physics.whisker_chain import _chain, _static_state, _vehicle

__all__ = ["tip_contact_law"]

MAX_STEP = 2.5e-3  # s, largest solver step (keeps omega dt < 0.8 for the 50 Hz modes)
PAD_POISSON = 0.5
GROUND_POISSON = 0.25


def tip_contact_law(terrain: Terrain, *, tip_radius: float = 0.003,
                    tip_modulus: float = 5e5) -> dict[str, float]:
    """Contact law of the whisker's rubber tip on `terrain` (SI units).

    Returns ``k`` and ``n`` of ``F = k d^n``, ``c15 = 1.5 alpha`` (s/m), the layer thickness
    ``layer`` (m) beyond which the tip bottoms out on the floor beneath, the bottoming
    stiffness ``k_bottom`` (N/m^1.5) and the friction coefficient ``mu``.

    - rigid: Hertz sphere on a half-space, ``k = 4/3 E* sqrt(R)`` with
      ``1/E* = (1 - 0.5^2)/E_tip + (1 - 0.25^2)/E``;
    - foam, fibrous: a compliant layer under the flattened tip, ``k = E pi R^2 / t`` (n = 1),
      bottoming at ``t * densification_strain``;
    - granular: Bekker ``F = (k_c / b + k_phi) z^n pi R^2`` with ``b = 2R``.
    """
    e_star_floor = 1.0 / ((1 - PAD_POISSON**2) / tip_modulus + (1 - GROUND_POISSON**2) / 30e9)
    k_bottom = 4.0 / 3.0 * e_star_floor * math.sqrt(tip_radius)
    area = math.pi * tip_radius**2
    if terrain.kind == "rigid":
        e_star = 1.0 / ((1 - PAD_POISSON**2) / tip_modulus
                        + (1 - GROUND_POISSON**2) / terrain.youngs_modulus)
        k, layer = 4.0 / 3.0 * e_star * math.sqrt(tip_radius), 1.0
    elif terrain.kind == "granular":
        k = (terrain.bekker_kc / (2 * tip_radius) + terrain.bekker_kphi) * area
        layer = 1.0
    else:
        k = terrain.youngs_modulus * area / terrain.layer_thickness
        layer = terrain.layer_thickness * terrain.densification_strain
    return {"k": float(k), "n": float(terrain.contact_exponent), "c15": 1.5 * terrain.damping,
            "layer": float(layer), "k_bottom": float(k_bottom), "mu": float(terrain.friction)}


# -- excitation tables --------------------------------------------------------------------------
_TABLE = ("h", "hd", "k", "n", "c15", "layer", "kb", "hf", "hfd", "hr", "hrd")


def _speed_profile(p, n_steps: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    """Tip position (m) at every solver step: steady speed with OU jitter."""
    from scipy.signal import lfilter

    tau = 0.5
    phi = math.exp(-dt / tau)
    e = rng.standard_normal(n_steps + 2)
    drive = math.sqrt(1 - phi * phi) * e
    drive[0] = e[0]
    xi = lfilter([1.0], [1.0, -phi], drive)
    v = p["speed"] * np.maximum(1.0 + p["speed_jitter"] * xi, 0.1)
    return np.concatenate([[0.0], np.cumsum(v[:-1] * dt)])


def _substeps(p) -> int:
    """Solver steps per output sample: `substeps`, or more so that no step exceeds MAX_STEP."""
    return max(p["substeps"], int(math.ceil(1.0 / (p["sample_rate"] * MAX_STEP) - 1e-9)))


def _excitation(p, course: Course, n_out: int, r_speed, r_profile):
    sub = _substeps(p)
    dt = 1.0 / (p["sample_rate"] * sub)
    n_warm = sub * int(round(p["warmup"] * p["sample_rate"]))
    n_steps = n_warm + n_out * sub
    s_tip = _speed_profile(p, n_steps, dt, r_speed)
    behind = p["overhang"] + p["wheelbase"] + 2 * p["wheel_radius"] + 0.05
    t_course = np.asarray(course.boundaries[1:]) + n_warm * dt
    cuts = np.interp(t_course, dt * np.arange(s_tip.size), s_tip)
    edges = np.concatenate([[-behind], cuts, [s_tip[-1] + 0.05]])
    pieces = [(terrain, edges[i], edges[i + 1]) for i, (terrain, _) in enumerate(course.segments)
              if edges[i + 1] > edges[i]]
    profile = path_profile(pieces, patch_length=p["patch_length"], random_state=r_profile)
    env_tip = rolling_envelope(profile.x, profile.height, p["tip_radius"])
    env_wheel = rolling_envelope(profile.x, profile.height, p["wheel_radius"])
    laws = [tip_contact_law(t, tip_radius=p["tip_radius"], tip_modulus=p["tip_modulus"])
            for t in profile.terrains]
    h = np.interp(s_tip, profile.x, env_tip)
    slope = np.interp(s_tip, profile.x, np.gradient(env_tip, profile.x))
    idx = profile.terrain_index_at(s_tip)
    fac = profile.stiffness_factor_at(s_tip)
    mu = np.array([law["mu"] for law in laws])[idx]
    tilt = np.clip((1.0 - mu * slope) / np.sqrt(1.0 + slope**2), 0.0, None)
    x_front = s_tip - p["overhang"]
    hf = np.interp(x_front, profile.x, env_wheel)
    hr = np.interp(x_front - p["wheelbase"], profile.x, env_wheel)

    def rate(y):
        return np.concatenate([[0.0], np.diff(y) / dt])

    law_arr = {key: np.array([law[key] for law in laws])[idx]
               for key in ("k", "n", "c15", "layer", "k_bottom")}
    tables = np.stack([h, rate(h), law_arr["k"] * fac * tilt, law_arr["n"], law_arr["c15"],
                       law_arr["layer"], law_arr["k_bottom"] * tilt, hf, rate(hf), hr, rate(hr)])
    ch, veh = _chain(p), _vehicle(p)
    first = {key: float(v[0]) for key, v in law_arr.items()}
    first["k"] *= float(fac[0])
    q0 = _static_state(p, ch, veh, first, float(h[0]), float(hf[0]), float(hr[0]))
    rigid = tip_contact_law(get_terrain("floor"), tip_radius=p["tip_radius"], tip_modulus=p["tip_modulus"])
    q_ref = _static_state(p, ch, veh, rigid, 0.0, 0.0, 0.0)
    n = ch["m"].size
    ref = q_ref[:n][ch["magnets"]] - q_ref[n]
    return {"rows": tables.T, "q0": q0, "chain": ch, "vehicle": veh, "n_warm": n_warm}, dt, n_steps, ref
