"""The tapered whisker as a chain of masses and coil springs, and the robot body it rides on:
the chain's mass and stiffness matrices, its Exudyn-free linear system, the vehicle, and the
static state a simulation starts from (`terrainest.physics.whisker.WhiskerRig`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

GRAVITY = 9.81


def _chain(p: dict[str, Any]) -> dict[str, np.ndarray]:
    """Segment stiffness k (N,), damping c (N,), node mass m (N,), magnet nodes; top first."""
    n = p["n_nodes"]
    s = np.arange(n) / (n - 1)  # 0 at the top, 1 at the tip
    k = p["taper"] ** (1.0 - s)
    k *= p["stiffness"] * np.sum(1.0 / k)  # series stiffness = p["stiffness"]
    w = p["mass_taper"] ** s
    m = p["whisker_mass"] * w / w.sum()
    magnets = np.array([n - 1, n // 2, 0])  # bottom, middle, top
    m[magnets] += p.get("magnet_mass", 0.0)
    m[-1] += p["tip_mass"]
    mass, stiff = _chain_mk(k, m, tip_fixed=True)
    omega1 = math.sqrt(float(np.min(_eig(mass, stiff))))
    beta = 2.0 * p.get("damping_ratio", 0.0) / omega1
    return {"k": k, "c": beta * k, "m": m, "magnets": magnets}


def _chain_mk(k: np.ndarray, m: np.ndarray, *, tip_fixed: bool,
              tip_stiffness: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    n = m.size
    stiff = np.zeros((n, n))
    for i in range(n):  # segment i joins node i-1 (the mount for i = 0) and node i
        stiff[i, i] += k[i]
        if i > 0:
            stiff[i - 1, i - 1] += k[i]
            stiff[i, i - 1] -= k[i]
            stiff[i - 1, i] -= k[i]
    if tip_fixed:
        stiff[-1, -1] += k[-1] if tip_stiffness == 0 else tip_stiffness
    return np.diag(m), stiff


def _eig(mass: np.ndarray, stiff: np.ndarray) -> np.ndarray:
    from scipy.linalg import eigh

    return eigh(stiff, mass, eigvals_only=True)


def _coil_force(c: Any, v: Any, k: Any, d: Any, gap: float, ops: Any) -> Any:
    """Segment force (compression positive) ``k c (1 + (max(c,0)/gap)^2) + d v``."""
    if gap == math.inf:
        return k * c + d * v
    cp = ops.max(c, 0.0) / gap
    return k * c * (1.0 + cp * cp) + d * v


def _chain_system(p: dict[str, Any], *, tip: str, tip_stiffness: float = 0.0,
                  tip_load: float = 0.0, linear: bool = True):
    """Whisker chain alone in Exudyn: clamped top, tip 'free', 'fixed' (spring) or 'load'."""
    import exudyn as exu
    from exudyn.advancedUtilities import CreateSymbolicUserFunction
    from exudyn.itemInterface import (CoordinateSpringDamper, LoadCoordinate, Mass1D,
                                      MarkerNodeCoordinate, Node1D, NodePointGround)

    esym = exu.symbolic
    ch = _chain(p)
    gap = math.inf if linear else p["coil_gap"]
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    ground = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=mbs.AddNode(NodePointGround()), coordinate=0))
    keep, markers, nodes = [], [], []
    for mi in ch["m"]:
        node = mbs.AddNode(Node1D(referenceCoordinates=[0.0], initialCoordinates=[0.0],
                                  initialVelocities=[0.0]))
        mbs.AddObject(Mass1D(nodeNumber=node, mass=float(mi)))
        nodes.append(node)
        markers.append(mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=node, coordinate=0)))

    def coil(mbs, t, itemNumber, displacement, velocity, stiffness, damping, offset):
        return _coil_force(displacement - offset, velocity, stiffness, damping, gap, esym)

    upper = ground
    for i, lower in enumerate(markers):
        obj = mbs.AddObject(CoordinateSpringDamper(markerNumbers=[upper, lower], stiffness=float(ch["k"][i]),
                                                   damping=float(ch["c"][i])))
        if not linear:
            fn = CreateSymbolicUserFunction(mbs, coil, "springForceUserFunction", obj)
            mbs.SetObjectParameter(obj, "springForceUserFunction", fn)
            keep.append(fn)
        upper = lower
    if tip == "fixed":
        kt = float(ch["k"][-1] if tip_stiffness == 0 else tip_stiffness)
        mbs.AddObject(CoordinateSpringDamper(markerNumbers=[ground, markers[-1]], stiffness=kt))
    elif tip == "load":
        mbs.AddLoad(LoadCoordinate(markerNumber=markers[-1], load=float(tip_load)))
    mbs.Assemble()
    return sc, mbs, nodes, keep


def _vehicle(p: dict[str, Any]) -> dict[str, np.ndarray]:
    """Half-car matrices in coordinates q = (z_mount, z_rear, w_front, w_rear) (m)."""
    a = b = 0.5 * p["wheelbase"]
    span = a + b + p["overhang"]
    t_g = np.array([b / span, 1 - b / span, 0.0, 0.0])
    t_th = np.array([1 / span, -1 / span, 0.0, 0.0])
    t_f = np.array([(a + b) / span, 1 - (a + b) / span, -1.0, 0.0])
    t_r = np.array([0.0, 1.0, 0.0, -1.0])
    mass = p["chassis_mass"] * np.outer(t_g, t_g) + p["chassis_inertia"] * np.outer(t_th, t_th)
    mass += np.diag([0.0, 0.0, p["axle_mass"], p["axle_mass"]])
    shape = np.outer(t_f, t_f) + np.outer(t_r, t_r)
    force = -GRAVITY * (p["chassis_mass"] * t_g + np.array([0, 0, p["axle_mass"], p["axle_mass"]]))
    return {"M": mass, "K": p["suspension_stiffness"] * shape, "D": p["suspension_damping"] * shape,
            "f": force}


def _coil_compression(force: np.ndarray, k: np.ndarray, gap: float) -> np.ndarray:
    """Inverse of the static coil law: compression (m) of segments carrying `force` (N).

    Solves ``k c (1 + (c/gap)^2) = F`` for ``F >= 0`` in closed form (Cardano; the cubic
    ``c^3 + gap^2 c - gap^2 F / k = 0`` has one real root) and ``c = F / k`` in tension.
    """
    force = np.asarray(force, dtype=float)
    linear = force / k
    if gap == math.inf:
        return linear
    pp, q = gap**2, gap**2 * np.maximum(force, 0.0) / k
    disc = np.sqrt(q * q / 4.0 + pp**3 / 27.0)
    cubic = np.cbrt(q / 2.0 + disc) + np.cbrt(q / 2.0 - disc)
    return np.where(force >= 0, cubic, linear)


def _static_state(p, ch, veh, law, h_tip, h_front, h_rear) -> np.ndarray:
    """Static equilibrium (whisker nodes then vehicle coordinates).

    In a series chain the segment forces follow from the tip reaction ``F_c`` alone
    (``F_i = F_c - g sum_{j >= i} m_j``), so equilibrium is one monotone scalar equation in
    ``F_c`` (solved by Brent's method) per vehicle state; the vehicle (tyres in contact, linear)
    is re-solved with the whisker's reaction at the mount until both agree.
    """
    from scipy.optimize import brentq

    kt = p["tyre_stiffness"]
    weight_below = GRAVITY * np.cumsum(ch["m"][::-1])[::-1]
    k_v = veh["K"] + np.diag([0.0, 0.0, kt, kt])

    def contact(d):
        d = max(d, 0.0)
        return law["k"] * d ** law["n"] + law["k_bottom"] * max(d - law["layer"], 0.0) ** 1.5

    def tip_position(f_c, z_m):
        c = _coil_compression(f_c - weight_below, ch["k"], p["coil_gap"])
        return z_m - p["preload"] + np.cumsum(c)

    mount_force, v = 0.0, np.zeros(4)
    for _ in range(6):
        rhs = veh["f"] + np.array([mount_force, 0.0, kt * h_front, kt * h_rear])
        v = np.linalg.solve(k_v, rhs)

        def gap(f_c):
            return contact(h_tip - tip_position(f_c, v[0])[-1]) - f_c

        hi = 1.0 + weight_below[0]
        while gap(hi) > 0:
            hi *= 4.0
            if hi > 1e6:
                raise RuntimeError("could not find the static equilibrium of the whisker rig")
        f_c = brentq(gap, 0.0, hi, xtol=1e-14, rtol=1e-12) if gap(0.0) > 0 else 0.0
        new_force = f_c - weight_below[0]
        if abs(new_force - mount_force) < 1e-12:
            break
        mount_force = new_force
    u = tip_position(f_c, v[0])
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v))):
        raise RuntimeError("could not find the static equilibrium of the whisker rig")
    return np.concatenate([u, v])
