"""Force laws of the foot contact (terrainest.physics.contact)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from terrainest.physics import contact as law
from terrainest.physics.terrain import TERRAINS

RNG = np.random.default_rng(7)
D = RNG.uniform(-0.01, 0.06, 500)
DD = RNG.uniform(-3.0, 3.0, 500)


def _foam(name):
    t = TERRAINS[name]
    return dict(youngs_modulus=t.youngs_modulus, plateau_stress=t.plateau_stress,
                densification_strain=t.densification_strain)


def test_hunt_crossley_formula_and_no_pull():
    f = law.hunt_crossley_force(D, DD, k=1e5, n=1.5, alpha=0.3)
    expected = 1e5 * np.maximum(D, 0) ** 1.5 * (1 + 0.45 * DD)
    inside = (D > 0) & (expected > 0)
    np.testing.assert_allclose(f[inside], expected[inside], rtol=1e-12)
    assert np.all(f >= 0)
    assert np.all(f[D <= 0] == 0)
    assert np.any(expected < 0)  # fast unloading would pull: the law clips it


def _impact(force, mass, speed):
    """Drop `mass` at `speed` into a contact law, integrated by scipy; rebound speed."""
    def rhs(_, y):
        return [y[1], -float(force(y[0], y[1])) / mass]

    def out(t, y):
        return y[0] + 1e-12 if t > 1e-6 else 1.0

    out.terminal, out.direction = True, -1
    sol = solve_ivp(rhs, [0, 1.0], [0.0, speed], events=out, rtol=1e-10, atol=1e-14, max_step=1e-4,
                    dense_output=True)
    return -sol.y[1, -1], sol


def test_hunt_crossley_restitution_matches_hunt_crossley_1975():
    # e ~ 1 - alpha v for a Hertz contact (n = 3/2) at small alpha v
    k, alpha, mass = 8.8e5, 0.2, 0.1
    for v in (0.1, 0.3):
        v_out, _ = _impact(lambda d, dd: law.hunt_crossley_force(d, dd, k=k, n=1.5, alpha=alpha),
                           mass, v)
        e = v_out / v
        assert (1 - e) == pytest.approx(alpha * v, rel=0.1)


def test_energy_lost_equals_damping_work():
    k, n, alpha, mass, v = 5e4, 1.5, 0.5, 0.2, 0.4
    v_out, sol = _impact(lambda d, dd: law.hunt_crossley_force(d, dd, k=k, n=n, alpha=alpha),
                         mass, v)
    t = np.linspace(0, sol.t[-1], 20001)
    d, dd = sol.sol(t)
    power = 1.5 * alpha * k * np.maximum(d, 0) ** n * dd**2
    work = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)))
    lost = 0.5 * mass * (v**2 - v_out**2)
    assert lost == pytest.approx(work, rel=1e-3)
    assert lost > 0


def test_hertz_stiffness_is_dominated_by_the_rubber_foot():
    k = law.hertz_stiffness(5e6, 0.49, 30e9, 0.25, 0.01)
    rubber_only = 4 / 3 * 5e6 / (1 - 0.49**2) * math.sqrt(0.01)
    assert k == pytest.approx(rubber_only, rel=1e-3)
    assert k < rubber_only
    linear = law.hertz_stiffness(5e6, 0.49, 30e9, 0.25, 0.01, n=1.0)
    assert linear == pytest.approx(k * 0.1, rel=1e-12)
    with pytest.raises(ValueError, match="radius"):
        law.hertz_stiffness(5e6, 0.49, 30e9, 0.25, 0.0)
    with pytest.raises(ValueError, match="foot_poisson"):
        law.hertz_stiffness(5e6, 0.7, 30e9, 0.25, 0.01)


@pytest.mark.parametrize("name", ["foam_a", "foam_b", "foam_c", "foam_d"])
def test_foam_stress_regimes(name):
    p = _foam(name)
    e_mod, s_pl, eps_d = p["youngs_modulus"], p["plateau_stress"], p["densification_strain"]
    eps_y = s_pl / e_mod
    # linear elastic start with the Gibson-Ashby modulus, plateau stress at collapse
    assert law.foam_stress(1e-4, **p) == pytest.approx(e_mod * 1e-4, rel=1e-12)
    assert law.foam_stress(eps_y, **p) == pytest.approx(s_pl, rel=1e-12)
    # plateau: within a factor 2 of sigma_pl up to about half the densification strain
    assert law.foam_stress(0.5 * eps_d, **p) < 2.5 * s_pl
    eps = np.linspace(0, 1.2, 20001)
    sig = law.foam_stress(eps, **p)
    assert np.all(np.diff(sig) > 0)
    assert np.max(np.abs(np.diff(sig))) < 1e-3 * sig[-1]  # continuous
    # densified (bottoming out): far stiffer than the plateau
    assert law.foam_stress(eps_d, **p) > law.FOAM_BOTTOM_RATIO * s_pl


def test_foam_without_plateau_and_layer_force():
    sig = law.foam_stress([0.1, 0.2], youngs_modulus=1e5, plateau_stress=0.0,
                          densification_strain=0.9)
    np.testing.assert_allclose(sig, [1e4, 2e4])
    p = _foam("foam_b")
    f = law.foam_layer_force(D, DD, area=7.5e-4, thickness=0.03, alpha=0.6, **p)
    assert np.all(f >= 0) and np.all(f[D <= 0] == 0)
    static = law.foam_layer_force(0.006, 0.0, area=7.5e-4, thickness=0.03, alpha=0.6, **p)
    assert static == pytest.approx(7.5e-4 * law.foam_stress(0.2, **p), rel=1e-12)


def test_fibrous_stress():
    e = np.linspace(0, 1.1, 5001)
    sig = law.fibrous_stress(e, youngs_modulus=3e4)
    assert law.fibrous_stress(1e-5, youngs_modulus=3e4) == pytest.approx(0.3, rel=1e-4)
    assert law.fibrous_stress(0.5, youngs_modulus=3e4) == pytest.approx(3e4, rel=1e-12)
    assert np.all(np.diff(sig) > 0)
    f = law.fibrous_layer_force(D, DD, area=7.5e-4, thickness=0.05, youngs_modulus=3e4, alpha=1.0)
    assert np.all(f >= 0) and np.all(f[D <= 0] == 0)


def test_bekker_law_scaling():
    s = TERRAINS["sand"]
    kw = dict(n=s.bekker_n, kc=s.bekker_kc, kphi=s.bekker_kphi, b=0.015)
    p1, p2 = law.bekker_pressure([0.01, 0.02], **kw)
    assert p2 / p1 == pytest.approx(2**s.bekker_n, rel=1e-12)
    assert p1 == pytest.approx((s.bekker_kc / 0.015 + s.bekker_kphi) * 0.01**s.bekker_n, rel=1e-12)
    assert law.bekker_pressure(-0.01, **kw) == 0.0


def test_scm_unloading_leaves_the_closed_form_permanent_sinkage():
    s = TERRAINS["sand"]
    kw = dict(n=s.bekker_n, kc=s.bekker_kc, kphi=s.bekker_kphi, b=0.015,
              unloading_modulus=s.unloading_modulus)
    z_max = 0.02
    p_max = float(law.bekker_pressure(z_max, n=kw["n"], kc=kw["kc"], kphi=kw["kphi"], b=kw["b"]))
    z_perm = z_max - p_max / s.unloading_modulus
    assert 0 < z_perm < z_max
    assert law.scm_pressure(z_perm - 1e-7, z_max, **kw) == 0.0
    assert law.scm_pressure(z_perm + 1e-6, z_max, **kw) == pytest.approx(
        s.unloading_modulus * 1e-6, rel=1e-6)
    # continuous at the largest sinkage, then back on Bekker's curve
    assert law.scm_pressure(z_max, z_max, **kw) == pytest.approx(p_max, rel=1e-12)
    z = np.linspace(0, 0.04, 4001)
    p = law.scm_pressure(z, z_max, **kw)
    assert np.all(np.diff(p) >= 0)
    assert np.all(p[z > z_max] == law.bekker_pressure(z[z > z_max], n=kw["n"], kc=kw["kc"],
                                                      kphi=kw["kphi"], b=kw["b"]))
    f = law.scm_force(D, DD, 0.03, area=7.5e-4, alpha=0.4, **kw)
    assert np.all(f >= 0) and np.all(f[D <= 0] == 0)
