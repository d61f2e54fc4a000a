"""Tests of the whisker rig: validation against closed forms, contract, determinism, bad input."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.linalg import eigh
from scipy.signal import welch

from terrainest.physics import whisker as W
from terrainest.physics.terrain import TERRAINS, Course
from terrainest.physics.whisker import (
    CHANNELS,
    WhiskerRig,
    tip_contact_law,
    whisker_eigenfrequencies,
    whisker_matrices,
    whisker_real_time_factor,
    whisker_static_compression,
)
from terrainest.recording import Recording

UNTAPERED = dict(taper=1.0, mass_taper=1.0, magnet_mass=0.0, tip_mass=0.0)


@pytest.fixture(scope="module")
def cobble_recording() -> Recording:
    return WhiskerRig().simulate("cobblestone", duration=20.0, random_state=0)


# -- validation ------------------------------------------------------------------------------
@pytest.mark.parametrize("tip_fixed", [True, False])
def test_untapered_linear_frequencies_match_closed_form(tip_fixed):
    """Uniform chain of N masses m and springs k, top clamped.

    Fixed tip (N + 1 springs): w_j = 2 sqrt(k/m) sin(j pi / (2 (N + 1))).
    Free tip (N springs):      w_j = 2 sqrt(k/m) sin((2j - 1) pi / (2 (2N + 1))).
    """
    rig = WhiskerRig(**UNTAPERED)
    n = rig.n_nodes
    k = n * rig.stiffness  # N equal springs in series give `stiffness`
    m = rig.whisker_mass / n
    j = np.arange(1, n + 1)
    if tip_fixed:
        omega = 2 * np.sqrt(k / m) * np.sin(j * np.pi / (2 * (n + 1)))
    else:
        omega = 2 * np.sqrt(k / m) * np.sin((2 * j - 1) * np.pi / (2 * (2 * n + 1)))
    f = whisker_eigenfrequencies(rig, tip_fixed=tip_fixed)
    np.testing.assert_allclose(f, omega / (2 * np.pi), rtol=0.02)
    np.testing.assert_allclose(f, omega / (2 * np.pi), rtol=1e-6)  # in fact exact


def test_tapered_frequencies_match_independent_eigh():
    rig = WhiskerRig()
    for tip_fixed in (True, False):
        M, K = whisker_matrices(rig, tip_fixed=tip_fixed)
        reference = np.sqrt(eigh(K, M, eigvals_only=True)) / (2 * np.pi)
        np.testing.assert_allclose(whisker_eigenfrequencies(rig, tip_fixed=tip_fixed), reference,
                                   rtol=0.02)


def test_taper_matrices_follow_parameters():
    M, K = whisker_matrices(WhiskerRig(magnet_mass=0.0, tip_mass=0.0))
    k_segments = -np.diag(K, 1)  # segments 1..N-1 (between nodes)
    assert np.all(np.diff(k_segments) < 0)  # stiffer towards the top
    assert np.all(np.diff(np.diag(M)) > 0)  # heavier towards the tip
    assert k_segments[0] / k_segments[-1] == pytest.approx(4.0 ** (5 / 6), rel=1e-12)
    # series stiffness of all segments equals the rig's stiffness
    k_all = np.concatenate([[K[0, 0] - k_segments[0]], k_segments])
    assert 1.0 / np.sum(1.0 / k_all) == pytest.approx(WhiskerRig().stiffness, rel=1e-12)


def test_relevant_modes_below_nyquist():
    rig = WhiskerRig()
    for tip_fixed in (True, False):
        assert whisker_eigenfrequencies(rig, tip_fixed=tip_fixed).max() < 0.5 * rig.sample_rate


def test_static_compression_linear_matches_series_springs():
    rig = WhiskerRig()
    load = 0.05  # N
    assert whisker_static_compression(load, rig, linear=True) == pytest.approx(load / rig.stiffness,
                                                                               rel=1e-6)


def test_static_compression_progressive_matches_cardano():
    """Every segment carries the load F: k c (1 + (c/g)^2) = F, a cubic solved by Cardano."""
    rig = WhiskerRig()
    load = 0.1
    k = W._chain(rig._validated())["k"]
    g = rig.coil_gap
    p, q = g**2, g**2 * load / k
    disc = np.sqrt(q**2 / 4 + p**3 / 27)
    c = np.cbrt(q / 2 + disc) + np.cbrt(q / 2 - disc)
    expected = float(np.sum(c))
    got = whisker_static_compression(load, rig)
    assert got == pytest.approx(expected, rel=1e-6)
    assert got < load / rig.stiffness  # progressive: stiffer than the linear spring


def test_tip_contact_laws_by_kind():
    rigid = tip_contact_law(TERRAINS["floor"])
    layer = tip_contact_law(TERRAINS["carpet"])
    sand = tip_contact_law(TERRAINS["sand"])
    r, e_tip = 0.003, 5e5
    e_star = 1 / ((1 - 0.25) / e_tip + (1 - 0.0625) / 30e9)
    assert rigid["k"] == pytest.approx(4 / 3 * e_star * math.sqrt(r), rel=1e-12)
    assert layer["k"] == pytest.approx(300e3 * math.pi * r**2 / 0.008, rel=1e-12)
    assert sand["k"] == pytest.approx((0.99e3 / 0.006 + 1528.43e3) * math.pi * r**2, rel=1e-12)
    assert sand["n"] == 1.1 and layer["n"] == 1.0 and rigid["n"] == 1.5
    assert rigid["c15"] == pytest.approx(1.5 * 0.2)


def test_frequency_separation_along_the_whisker(cobble_recording):
    """Spectral centroids rise from the bottom to the top magnet (cobblestone, 0.2 m/s).

    Measured with seed 0: about 4.1, 8.8 and 14.3 Hz (bottom, middle, top).
    """
    x = cobble_recording.signals - cobble_recording.signals.mean(axis=0)
    f, pxx = welch(x, fs=100.0, nperseg=256, axis=0)
    centroid = (f[:, None] * pxx).sum(axis=0) / pxx.sum(axis=0)
    bottom, middle, top = centroid
    assert bottom < middle < top
    assert top > 2.0 * bottom
    spectra = pxx / pxx.sum(axis=0)
    assert np.abs(spectra[:, 0] - spectra[:, 2]).sum() > 0.5  # total-variation distance x 2


# -- contract ----------------------------------------------------------------------------------
def test_recording_contract(cobble_recording):
    rec = cobble_recording
    assert rec.channels == CHANNELS
    assert rec.signals.shape == (2000, 3)
    assert rec.sample_rate == 100.0
    assert set(rec.labels) == {"cobblestone"}
    assert np.all(np.isfinite(rec.signals))
    assert np.all((rec.signals >= 0) & (rec.signals <= 5))
    lsb = 5.0 / 1024
    np.testing.assert_allclose(rec.signals / lsb, np.round(rec.signals / lsb), atol=1e-9)
    meta = rec.meta
    assert meta["rig"] == "whisker" and meta["speed"] == 0.2 and meta["sample_rate"] == 100.0
    assert meta["seed"] == 0
    assert Course.from_dict(meta["course"]).segments[0][0] == TERRAINS["cobblestone"]
    json.dumps(meta)  # plain values


def test_course_labels_and_terrain_effect():
    course = Course([("floor", 3.0), ("cobblestone", 3.0)])
    rec = WhiskerRig().simulate(course, random_state=3)
    assert rec.n_samples == 600
    assert np.all(rec.labels[:300] == "floor") and np.all(rec.labels[300:] == "cobblestone")
    spread = rec.signals.std(axis=0)
    floor, cobble = rec.signals[50:300].std(axis=0), rec.signals[350:].std(axis=0)
    assert np.all(cobble > 3 * floor), (floor, cobble, spread)


def test_wood_strips_disturb_the_floor():
    strips = dataclasses.replace(TERRAINS["floor"], name="floor_strips", obstacle_spacing=0.3,
                                 obstacle_height=0.005, obstacle_width=0.02)
    rig = WhiskerRig()
    plain = rig.simulate("floor", duration=6.0, random_state=4).signals.std(axis=0)
    disturbed = rig.simulate(strips, duration=6.0, random_state=4).signals.std(axis=0)
    assert np.all(disturbed > 2 * plain)


def test_speed_dependent_excitation():
    """Faster driving moves the ground excitation to higher frequencies and larger amplitudes."""
    def centroid_and_std(speed):
        rec = WhiskerRig(speed=speed).simulate("grass", duration=10.0, random_state=5)
        x = rec.signals - rec.signals.mean(axis=0)
        f, pxx = welch(x[:, 0], fs=100.0, nperseg=256)
        return (f * pxx).sum() / pxx.sum(), x.std(axis=0)

    slow_c, slow_s = centroid_and_std(0.1)
    fast_c, fast_s = centroid_and_std(0.4)
    assert fast_c > 1.5 * slow_c
    assert np.all(fast_s > slow_s)


def test_simulation_writes_no_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    WhiskerRig().simulate("floor", duration=1.0, random_state=0)
    whisker_static_compression(0.05)
    assert list(tmp_path.iterdir()) == []


def test_determinism():
    rig = WhiskerRig()
    a = rig.simulate("brick", duration=2.0, random_state=7)
    b = rig.simulate("brick", duration=2.0, random_state=7)
    c = rig.simulate("brick", duration=2.0, random_state=8)
    assert np.array_equal(a.signals, b.signals) and a == b
    assert not np.array_equal(a.signals, c.signals)
    gen = rig.simulate("brick", duration=2.0, random_state=np.random.default_rng(7))
    assert gen.meta["seed"] is None and np.array_equal(gen.signals, a.signals)


def test_init_only_stores_arguments():
    rig = WhiskerRig(speed=-1.0, sample_rate=float("nan"))
    assert rig.speed == -1.0 and math.isnan(rig.sample_rate)
    assert rig.get_params()["speed"] == -1.0


@pytest.mark.parametrize("kwargs, name", [
    (dict(speed=0.0), "speed"), (dict(speed=-0.2), "speed"), (dict(speed=float("nan")), "speed"),
    (dict(sample_rate=0.0), "sample_rate"), (dict(sample_rate=float("nan")), "sample_rate"),
    (dict(stiffness=float("nan")), "stiffness"), (dict(n_nodes=2), "n_nodes"),
    (dict(sensor_distance=(0.01, 0.01)), "sensor_distance"), (dict(substeps=0), "substeps"),
])
def test_bad_rig_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        WhiskerRig(**kwargs).simulate("floor", duration=1.0, random_state=0)


@pytest.mark.parametrize("duration", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_duration(duration):
    with pytest.raises(ValueError, match="duration"):
        WhiskerRig().simulate("floor", duration=duration, random_state=0)


def test_unknown_terrain_and_missing_duration():
    with pytest.raises(ValueError, match="unknown terrain"):
        WhiskerRig().simulate("lava", duration=1.0)
    with pytest.raises(ValueError, match="duration"):
        WhiskerRig().simulate("floor")


def test_non_finite_solver_result_is_an_error():
    """Exudyn reports success on NaN states; the rig checks the numbers itself."""
    rig = WhiskerRig()
    p = rig._validated()
    rng = np.random.default_rng(0)
    tables, dt, n_steps, _ = W._excitation(p, Course.of("floor", 1.0), 100, *rng.spawn(2))
    tables["rows"] = tables["rows"].copy()
    tables["rows"][tables["n_warm"] + 40:, 0] = np.nan  # ground height becomes NaN
    with pytest.raises(RuntimeError, match="non-finite|solver"):
        W._run_exudyn(p, tables, dt, n_steps, 100)


def test_real_time_factor_is_reported():
    assert whisker_real_time_factor(seconds=1.0, random_state=0) > 0
    assert whisker_real_time_factor(seconds=1.0, clock="process") > 0
    with pytest.raises(ValueError, match="clock"):
        whisker_real_time_factor(seconds=1.0, clock="sundial")


# -- calibration protocol ----------------------------------------------------------------------
def test_eigen_features_reconstruct_the_covariance():
    from terrainest.evaluation.whisker_calibration import _eigen_features

    rng = np.random.default_rng(0)
    X = rng.normal(size=(5, 3, 150)) * np.array([1.0, 2.0, 0.5])[None, :, None]
    X[:, 1] += 0.8 * X[:, 0]
    f = _eigen_features(X)
    assert f.shape == (5, 12)
    vecs, vals = f[:, :9].reshape(5, 3, 3), f[:, 9:]
    assert np.all(np.diff(vals, axis=1) <= 0)  # descending eigenvalues
    for w in range(5):
        cov = np.cov(X[w])
        np.testing.assert_allclose(vecs[w] @ np.diag(vals[w]) @ vecs[w].T, cov, atol=1e-12)
        big = np.argmax(np.abs(vecs[w]), axis=0)
        assert np.all(vecs[w][big, np.arange(3)] > 0)  # sign convention
    np.testing.assert_allclose(_eigen_features(-X), f, atol=1e-12)  # sign-invariant features


@pytest.mark.slow  # 18 s: in .ci/run's slow tests
def test_calibration_protocol_small_run():
    """A short run of the protocol: far above chance (1/6), carpet mostly confused with floor."""
    from terrainest.evaluation.whisker_calibration import run

    result = run(seed=0, seconds=60.0, runs=2, splits=3)
    assert result["n_windows"] == 6 * 40
    assert 0.6 < result["accuracy_random_split"] < 0.99
    assert 0.6 < result["accuracy_across_seed"] < 0.99
    cm = np.array(result["confusion_across_seed"])
    classes = result["classes"]
    np.testing.assert_allclose(cm.sum(axis=1), 1.0)
    carpet, floor = classes.index("carpet"), classes.index("floor")
    off = cm[carpet].copy()
    off[carpet] = 0
    assert np.argmax(off) == floor
    json.dumps(result)


@pytest.mark.slow
def test_calibration_protocol_lands_near_seed_b():
    """Seed B reports 86.2 %; the calibrated rig must land between 75 % and 95 %."""
    from terrainest.evaluation.whisker_calibration import run

    result = run(seed=0)
    assert 0.75 <= result["accuracy_random_split"] <= 0.95
    assert 0.75 <= result["accuracy_across_seed"] <= 0.95
    cm = np.array(result["confusion_random_split"])
    classes = result["classes"]
    assert cm[classes.index("carpet"), classes.index("floor")] > 0.05


def test_calibration_rejects_bad_arguments():
    from terrainest.evaluation.whisker_calibration import run

    with pytest.raises(ValueError, match="seed"):
        run(seed=-1)
    with pytest.raises(ValueError, match="seconds"):
        run(seconds=1.0)


def test_progress_callback_reports_and_changes_nothing():
    from terrainest.physics import HexapodLeg, WhiskerRig

    for rig, terrain in ((WhiskerRig(), "brick"), (HexapodLeg(), "sand")):
        calls = []
        a = rig.simulate(terrain, duration=3.0, random_state=2)
        b = rig.simulate(terrain, duration=3.0, random_state=2, progress=calls.append)
        assert a == b
        assert 50 <= len(calls) <= 101 and calls == sorted(calls) and 0.95 <= calls[-1] <= 1.0


@pytest.mark.slow
@pytest.mark.parametrize("speed, terrain", [(0.5, "cobblestone"), (0.4, "grass")])
def test_long_fast_runs_keep_the_output_grid(speed, terrain):
    """The solver halves its step on hard impacts at speed; the 100 Hz grid must survive."""
    from terrainest.physics import WhiskerRig

    rec = WhiskerRig(speed=speed).simulate(terrain, duration=300.0, random_state=11)
    assert rec.n_samples == 30000 and np.isfinite(rec.signals).all()
