"""The AMOS II foot against the ground: leg geometry, the contact force laws as Exudyn symbolic
user functions, and the impact experiment that validates them.

`HexapodLeg` (`terrainest.physics.leg`) builds its multibody model from these pieces; they are
also usable alone (`reference_force`, `static_sinkage`, `impact_restitution`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from terrainest.physics import contact as law
from terrainest.physics.terrain import Terrain

__all__ = ["LegGeometry", "foot_drop", "contact_stiffness", "reference_force", "static_sinkage",
           "impact_restitution"]


class LegGeometry:
    """Kinematic and inertial constants of the AMOS II front leg (stated estimates, SI).

    Attributes
    ----------
    femur, tibia : float
        Segment lengths CTr-FTi and FTi-foot in m.
    lower_leg_mass : float
        Effective vertical mass of tibia and foot in kg.
    foot_radius, foot_modulus, foot_poisson : float
        Rubber foot tip: radius (m), Young's modulus (Pa), Poisson's ratio.
    ground_poisson : float
        Poisson's ratio of rigid grounds (concrete, stone, brick).
    leg_stiffness, leg_damping : float
        Vertical stiffness (N/m) and damping (N s/m) of the servo-driven leg at the foot.
    body_damping : float
        Vertical damping of the body by the rest of the robot in N s/m.
    servo_lag : float
        Time constant of the joint servos in s.
    ctr_stance, fti_stance : float
        CTr elevation and FTi interior angle in stance in rad.
    ctr_swing, fti_swing : float
        CTr elevation added and FTi flexion at the top of the swing in rad.
    tc_mid, tc_amplitude : float
        TC (protraction/retraction) mid angle and amplitude in rad.
    """

    femur = 0.075
    tibia = 0.115
    lower_leg_mass = 0.1
    foot_radius = 0.010
    foot_modulus = 5e6
    foot_poisson = 0.49
    ground_poisson = 0.25
    leg_stiffness = 4000.0
    leg_damping = 100.0
    body_damping = 10.0
    servo_lag = 0.03
    ctr_stance = 0.1
    fti_stance = 1.6
    ctr_swing = 0.7
    fti_swing = 0.35
    tc_mid = 0.0
    tc_amplitude = 0.35


def foot_drop(ctr: Any, fti: Any, geometry: type[LegGeometry] = LegGeometry) -> np.ndarray:
    """Vertical distance (m) from the CTr joint down to the foot for joint angles in rad.

    ``ctr`` is the femur's elevation above the horizontal, ``fti`` the interior angle between
    femur and tibia: ``L = -(l_f sin(ctr) + l_t sin(ctr - pi + fti))``.
    """
    ctr = np.asarray(ctr, dtype=float)
    fti = np.asarray(fti, dtype=float)
    return -(geometry.femur * np.sin(ctr) + geometry.tibia * np.sin(ctr - np.pi + fti))


def contact_stiffness(terrain: Terrain, geometry: type[LegGeometry] = LegGeometry) -> float:
    """Hertz stiffness ``k`` (N/m^n) of the rubber foot on a rigid terrain.

    See `terrainest.physics.contact.hertz_stiffness`.
    """
    return law.hertz_stiffness(geometry.foot_modulus, geometry.foot_poisson,
                               terrain.youngs_modulus, geometry.ground_poisson,
                               geometry.foot_radius, terrain.contact_exponent)


def reference_force(terrain: Terrain, d: Any, d_dot: Any = 0.0, z_max: Any = None, *,
                    bearing_area: float = 7.5e-4, scale: float = 1.0) -> np.ndarray:
    """The numpy reference of the rig's contact force (N) on `terrain` at penetration `d` (m).

    `scale` multiplies the terrain's stiffness (heterogeneity); `z_max` is the largest sinkage
    of the footprint so far (sand; default: `d`, i.e. virgin loading).
    """
    a = terrain.damping
    if terrain.kind == "rigid":
        k = scale * contact_stiffness(terrain)
        return law.hunt_crossley_force(d, d_dot, k=k, n=terrain.contact_exponent, alpha=a)
    if terrain.kind == "foam":
        return law.foam_layer_force(d, d_dot, area=bearing_area, thickness=terrain.layer_thickness,
                                    youngs_modulus=scale * terrain.youngs_modulus,
                                    plateau_stress=scale * terrain.plateau_stress,
                                    densification_strain=terrain.densification_strain, alpha=a)
    if terrain.kind == "fibrous":
        return law.fibrous_layer_force(d, d_dot, area=bearing_area,
                                       thickness=terrain.layer_thickness,
                                       youngs_modulus=scale * terrain.youngs_modulus, alpha=a)
    z_max = d if z_max is None else z_max
    return law.scm_force(d, d_dot, z_max, area=bearing_area, n=terrain.bekker_n,
                         kc=scale * terrain.bekker_kc, kphi=scale * terrain.bekker_kphi,
                         b=math.sqrt(bearing_area / math.pi),
                         unloading_modulus=terrain.unloading_modulus, alpha=a)


def static_sinkage(terrain: Terrain, load: float, *, bearing_area: float = 7.5e-4,
                   scale: float = 1.0) -> float:
    """Penetration (m) at which the reference law carries `load` (N) at rest (bisection)."""
    lo, hi = 0.0, 1e-4
    while float(reference_force(terrain, hi, bearing_area=bearing_area, scale=scale)) < load:
        hi *= 2.0
        if hi > 10.0:
            raise ValueError(f"terrain {terrain.name!r} cannot carry {load} N")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if float(reference_force(terrain, mid, bearing_area=bearing_area, scale=scale)) < load:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# -- Exudyn model -------------------------------------------------------------------------------

def _symbolic_contact(esym, terrain: Terrain, bearing_area: float, v_ground, v_scale, v_zmax,
                      v_active):
    """Symbolic spring-force user function (connector ground -> foot) for `terrain`."""
    alpha = float(terrain.damping)
    kind = terrain.kind
    if kind == "rigid":
        k = contact_stiffness(terrain)
        n = float(terrain.contact_exponent)
    elif kind == "foam":
        e_mod = float(terrain.youngs_modulus)
        eps_d = float(terrain.densification_strain)
        s_pl = float(terrain.plateau_stress)
        if not (0 < s_pl < 0.5 * e_mod * eps_d):
            s_pl = 0.5 * e_mod * eps_d
        eps_y = s_pl / e_mod
        gap = (eps_d - eps_y) / law.FOAM_BOTTOM_RATIO
        eps_c = eps_d - gap
        h = float(terrain.layer_thickness)
    elif kind == "fibrous":
        e_mod = float(terrain.youngs_modulus)
        e_c = law.FIBROUS_COMPACTION
        h = float(terrain.layer_thickness)
    else:
        n = float(terrain.bekker_n)
        b = math.sqrt(bearing_area / math.pi)
        kb = float(terrain.bekker_kc) / b + float(terrain.bekker_kphi)
        k_e = float(terrain.unloading_modulus)

    def force(mbs, t, itemNumber, displacement, velocity, stiffness, damping, offset):
        d = v_ground - displacement
        dd = -velocity
        dpos = esym.max(d, 0.0)
        damp = 1.0 + 1.5 * alpha * dd
        if kind == "rigid":
            f = v_scale * k * dpos**n * damp
        elif kind == "foam":
            e = dpos / h
            sig_lin = e_mod * e
            sig_pl = s_pl * (eps_d - eps_y) / esym.max(eps_d - e, gap)
            sig_bot = s_pl * law.FOAM_BOTTOM_RATIO + s_pl * (eps_d - eps_y) / gap**2 * (e - eps_c)
            sig = esym.IfThenElse(e <= eps_y, sig_lin, esym.IfThenElse(e <= eps_c, sig_pl, sig_bot))
            f = v_scale * bearing_area * sig * damp
        elif kind == "fibrous":
            e = dpos / h
            sig_soft = e_mod * e / (1.0 - esym.min(e, e_c))
            sig_bot = e_mod * e_c / (1 - e_c) + e_mod / (1 - e_c) ** 2 * (e - e_c)
            sig = esym.IfThenElse(e <= e_c, sig_soft, sig_bot)
            f = v_scale * bearing_area * sig * damp
        else:
            p_load = v_scale * kb * dpos**n
            p_max = v_scale * kb * v_zmax**n
            p_un = esym.max(p_max - k_e * (v_zmax - dpos), 0.0)
            p = esym.IfThenElse(dpos >= v_zmax, p_load, p_un)
            f = bearing_area * p * damp
        return -v_active * esym.max(f, 0.0)

    return force


def _solver_settings(exu, end_time: float, step: float, write_period: float):
    s = exu.SimulationSettings()
    s.timeIntegration.endTime = float(end_time)
    s.timeIntegration.numberOfSteps = int(round(end_time / step))
    s.timeIntegration.verboseMode = 0
    s.timeIntegration.newton.relativeTolerance = 1e-6
    s.timeIntegration.newton.useModifiedNewton = True
    s.timeIntegration.generalizedAlpha.spectralRadius = 0.9
    s.solution.file.write = False
    s.solution.sensors.writePeriod = float(write_period)
    s.show.computationTime = False
    s.show.statistics = False
    return s


def impact_restitution(terrain: "Terrain | str", *, speed: float = 0.3, mass: float = 0.1,
                       time_step: float = 2e-4, bearing_area: float = 7.5e-4) -> dict[str, float]:
    """Drop a free mass on `terrain` with the rig's symbolic contact law in Exudyn (no gravity).

    Returns ``{"v_in", "v_out", "energy_lost"}`` (m/s, m/s, J): the impact and rebound speeds
    and the kinetic energy dissipated in the contact. Used to validate the symbolic law
    against an independent scipy integration of the numpy reference law and against the
    Hunt-Crossley restitution ``e ~ 1 - alpha v``.
    """
    import exudyn as exu
    from exudyn.advancedUtilities import CreateSymbolicUserFunction
    from exudyn.itemInterface import (MarkerNodeCoordinate, Node1D, NodePointGround,
                                      ObjectConnectorCoordinateSpringDamper, ObjectMass1D)

    from terrainest.physics.terrain import get_terrain

    terrain = get_terrain(terrain)
    if terrain.kind == "granular":
        raise ValueError("impact_restitution needs a memoryless law "
                         "(a rigid, foam or fibrous terrain)")
    esym = exu.symbolic
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    node = mbs.AddNode(Node1D(referenceCoordinates=[0.0], initialCoordinates=[0.0],
                              initialVelocities=[-float(speed)]))
    mbs.AddObject(ObjectMass1D(nodeNumber=node, mass=float(mass)))
    ground = mbs.AddNode(NodePointGround())
    m_g = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))
    m_f = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=node, coordinate=0))
    conn = mbs.AddObject(ObjectConnectorCoordinateSpringDamper(markerNumbers=[m_g, m_f]))
    fn = _symbolic_contact(esym, terrain, bearing_area, esym.Real("g", 0.0), esym.Real("s", 1.0),
                           esym.Real("z", 0.0), esym.Real("a", 1.0))
    user = CreateSymbolicUserFunction(mbs, fn, "springForceUserFunction", conn)
    mbs.SetObjectParameter(conn, "springForceUserFunction", user)
    sensor = mbs.AddSensor(exu.itemInterface.SensorNode(
        nodeNumber=node, outputVariableType=exu.OutputVariableType.Coordinates_t,
        storeInternal=True, writeToFile=False))
    mbs.Assemble()
    # contact duration ~ pi sqrt(m / k_lin); simulate generously
    end = 0.2
    settings = _solver_settings(exu, end, time_step, time_step)
    settings.timeIntegration.generalizedAlpha.spectralRadius = 1.0
    exu.SolveDynamic(mbs, settings, solverType=exu.DynamicSolverType.GeneralizedAlpha)
    v = mbs.GetSensorStoredData(sensor)[:, 1]
    if not np.all(np.isfinite(v)):
        raise RuntimeError("the impact simulation returned NaN; reduce time_step")
    v_out = float(v[-1])
    return {"v_in": float(speed), "v_out": v_out,
            "energy_lost": 0.5 * float(mass) * (float(speed) ** 2 - v_out**2)}


# -- gait trajectory ----------------------------------------------------------------------------
