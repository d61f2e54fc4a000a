"""The command line: terrains, inspect, --help everywhere, errors without tracebacks."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from terrainest import Recording
from terrainest.cli import build_parser, main
from terrainest.physics import TERRAINS, inject_faults


def test_terrains_table_and_json(capsys):
    assert main(["terrains"]) == 0
    out = capsys.readouterr().out
    for name in TERRAINS:
        assert name in out
    assert main(["terrains", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) == set(TERRAINS)
    assert data["sand"]["bekker_kphi"] == 1528430.0
    assert data["floor"]["layer_thickness"] == "inf"


def test_terrains_one_and_unknown(capsys):
    assert main(["terrains", "foam_b"]) == 0
    out = capsys.readouterr().out
    assert "Gibson-Ashby" in out and "foam_a" not in out
    assert main(["terrains", "mud"]) == 2
    assert "unknown terrain 'mud'" in capsys.readouterr().err


def test_inspect_recording(tmp_path, capsys):
    n = 500
    rec = Recording(np.arange(n) / 100.0, np.random.default_rng(0).normal(size=(n, 2)), ("a", "b"),
                    ["floor"] * 300 + ["sand"] * 200, sample_rate=100.0)
    rec = inject_faults(rec, dropout=0.1, random_state=0)
    path = rec.save(tmp_path / "r.npz")
    assert main(["inspect", str(path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["n_samples"] == n
    assert summary["labels"] == {"floor": 300, "sand": 200}
    assert summary["nan_runs"]["samples"] == 50
    assert summary["channels"] == ["a", "b"]
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "50 samples" in out and "floor: 300" in out


def test_inspect_csv_and_errors(tmp_path, capsys):
    p = tmp_path / "log.csv"
    p.write_text("time,x\n0,1\n0.1,2\n")
    assert main(["inspect", str(p), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_samples"] == 2
    bad = tmp_path / "bad.npz"
    bad.write_text("nope")
    assert main(["inspect", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "not a terrainest recording" in err and "Traceback" not in err


def test_every_command_has_help():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert {"terrains", "inspect"} <= set(sub.choices)
    for name in sub.choices:
        with pytest.raises(SystemExit) as exc:
            main([name, "--help"])
        assert exc.value.code == 0


def test_console_script_installed():
    exe = shutil.which("terrainest") or str(__import__("pathlib").Path(sys.executable).parent / "terrainest")
    out = subprocess.run([exe, "terrains", "--json"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "foam_d" in json.loads(out.stdout)


def test_simulate_whisker_and_leg(tmp_path, capsys):
    from terrainest import load_recording

    out = tmp_path / "w.npz"
    assert main(["simulate", "--rig", "whisker", "--terrain", "brick", "--seconds", "3",
                 "--speed", "0.3", "--seed", "4", "--out", str(out), "--plot", str(tmp_path / "w.png"),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    rec = load_recording(out)
    assert rec.channels == ("hall_bottom", "hall_middle", "hall_top") and rec.n_samples == 300
    assert rec.meta["speed"] == 0.3 and summary["terrains"] == ["brick"]
    assert (tmp_path / "w.png").stat().st_size > 1000
    assert main(["simulate", "--rig", "leg", "--terrain", "foam_b", "--seconds", "3",
                 "--out", str(tmp_path / "l.npz")]) == 0
    assert "foot_force" in load_recording(tmp_path / "l.npz").channels


def test_simulate_course_file_and_errors(tmp_path, capsys):
    from terrainest import load_recording

    course = tmp_path / "c.json"
    course.write_text(json.dumps({"segments": [{"terrain": "floor", "duration": 2},
                                               {"terrain": "sand", "duration": 2}]}))
    assert main(["simulate", "--rig", "whisker", "--course", str(course), "--out",
                 str(tmp_path / "c.npz")]) == 0
    rec = load_recording(tmp_path / "c.npz")
    assert set(rec.labels) == {"floor", "sand"}
    capsys.readouterr()
    for argv, msg in [
        (["--terrain", "mud", "--seconds", "2"], "unknown terrain"),
        (["--terrain", "floor"], "--seconds is required"),
        (["--terrain", "floor", "--course", str(course), "--seconds", "2"], "exactly one"),
        (["--terrain", "floor", "--seconds", "-1"], "duration"),
        (["--terrain", "floor", "--seconds", "2", "--speed", "0"], "speed"),
    ]:
        code = main(["simulate", "--rig", "whisker", "--out", str(tmp_path / "x.npz"), *argv])
        assert code == 2
        assert msg in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


def test_dataset_command(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["dataset", "--rig", "leg", "--terrains", "floor,sand", "--seconds", "2",
                 "--seeds", "0-1", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["files"] == 4 and (out / "manifest.json").exists()
    assert main(["dataset", "--rig", "leg", "--speeds", "0.2", "--seconds", "2", "--out",
                 str(tmp_path / "x")]) == 2


def test_train_and_evaluate_a_model(tmp_path, capsys):
    for rig in ("leg", "whisker"):
        assert main(["dataset", "--rig", rig, "--terrains", "floor,sand,foam_a", "--seconds", "12",
                     "--out", str(tmp_path / rig), "--json"]) == 0
    capsys.readouterr()
    model = tmp_path / "m.npz"
    assert main(["train", "--data", str(tmp_path / "leg"), "--data", str(tmp_path / "whisker"),
                 "--out", str(model), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["classes"] == ["floor", "foam_a", "sand"] and summary["sensors"] == ["leg", "whisker"]
    assert main(["inspect", str(model), "--json"]) == 0
    about = json.loads(capsys.readouterr().out)
    assert about["class"] == "TerrainEstimator" and about["classes"] == summary["classes"]
    assert list(about["sensors"]) == ["leg", "whisker"] and about["hop_s"] == 0.75
    assert "foot_force" in about["sensors"]["leg"]["channels"]
    assert main(["evaluate", "--protocol", "model", "--model", str(model), "--data", str(tmp_path / "leg"),
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["sensors"]["leg"]) == {"floor", "sand", "foam_a"}
    assert 0.0 <= result["leg_mean_accuracy"] <= 1.0
    assert main(["evaluate", "--protocol", "model", "--data", str(tmp_path / "leg")]) == 2
    assert "needs --model" in capsys.readouterr().err
    assert main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "x.npz")]) == 2
    assert "not a dataset folder" in capsys.readouterr().err


def test_bench_refuses_unknown_benchmarks(capsys):
    assert main(["bench", "--only", "filter,warp"]) == 2
    err = capsys.readouterr().err
    assert "warp" in err and "estimator" in err


@pytest.mark.slow
def test_bench_estimator_on_borealtc(borealtc_dir, monkeypatch):
    """The estimator benchmark fits and runs the borealtc protocol's IMU estimator."""
    from terrainest.bench import run_benchmarks

    monkeypatch.setenv("TERRAINEST_BOREALTC", str(borealtc_dir))
    report = run_benchmarks(quick=True, only=["estimator"])
    r = report["results"]
    assert r["estimator_fit_s"] > 0 and r["estimator_fit_no_excise_s"] > 0
    assert 0 < r["estimator_run_window_us"] < 1e6
    assert report["details"]["estimator"]["train_runs"] == 14
    assert report["details"]["estimator"]["run_windows"] > 0


def test_text_output_puts_each_record_of_a_short_list_on_its_own_line():
    from terrainest.cli import _format_result

    text = _format_result({"both": {"bins": [{"from_s": 3.0, "to_s": 4.5, "errors": 2},
                                             {"from_s": 4.5, "to_s": None, "errors": 0}],
                                    "long": list(range(20)), "short": [1, 2]}})
    assert text.splitlines() == ["both:", "  bins:", "    - from_s: 3, to_s: 4.5, errors: 2",
                                 "    - from_s: 4.5, to_s: None, errors: 0",
                                 "  long: [20 values]", "  short: [1, 2]"]


# -- errors: the user's in one line, bugs with their traceback, --debug -----------------------------
def test_a_bug_is_not_reported_as_a_user_error(monkeypatch):
    import terrainest.cli as cli

    def broken(args):
        raise TypeError("unsupported operand")

    monkeypatch.setattr(cli, "_cmd_terrains", broken)
    with pytest.raises(TypeError, match="unsupported operand"):
        main(["terrains"])


@pytest.mark.parametrize("argv", [["--debug", "terrains", "mud"], ["terrains", "mud", "--debug"]])
def test_debug_shows_the_traceback_of_a_user_error(argv):
    with pytest.raises(ValueError, match="unknown terrain 'mud'"):
        main(argv)


def test_user_error_message_is_one_line(capsys):
    assert main(["terrains", "mud"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("terrainest terrains: error:")


def test_output_cut_short_by_its_reader_ends_quietly():
    exe = shutil.which("terrainest") or str(__import__("pathlib").Path(sys.executable).parent / "terrainest")
    proc = subprocess.Popen([exe, "terrains", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before the first line is written
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert proc.returncode == 141
    out = subprocess.run(["bash", "-o", "pipefail", "-c", f"'{exe}' terrains --json | head -1"],
                         capture_output=True, text=True, timeout=120)
    assert out.stdout == "{\n" and "Traceback" not in out.stderr


def test_files_written_follow_the_umask(tmp_path, capsys):
    import os

    old = os.umask(0o022)
    try:
        assert main(["dataset", "--rig", "whisker", "--terrains", "floor", "--seconds", "1",
                     "--out", str(tmp_path / "ds"), "--json"]) == 0
        assert main(["simulate", "--rig", "whisker", "--terrain", "floor", "--seconds", "1",
                     "--out", str(tmp_path / "one.npz"), "--json"]) == 0
        os.umask(0o027)
        assert main(["simulate", "--rig", "whisker", "--terrain", "floor", "--seconds", "1",
                     "--out", str(tmp_path / "two.npz"), "--json"]) == 0
    finally:
        os.umask(old)
    written = sorted((tmp_path / "ds").iterdir())
    assert len(written) == 2 and (tmp_path / "ds" / "manifest.json") in written
    for path in [*written, tmp_path / "one.npz"]:
        assert path.stat().st_mode & 0o777 == 0o644, path
    assert (tmp_path / "two.npz").stat().st_mode & 0o777 == 0o640


def test_missing_model_file_message(tmp_path, capsys):
    assert main(["evaluate", "--protocol", "model", "--model", str(tmp_path / "nope.npz"),
                 "--data", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no such model file: " in err and "file file" not in err


def test_inspect_a_model_file(tmp_path, capsys):
    from terrainest import EigenFeatureClassifier, save_model

    rng = np.random.default_rng(0)
    X = rng.normal(size=(20, 3, 50)) * np.repeat([1.0, 3.0], 10)[:, None, None]
    clf = EigenFeatureClassifier(random_state=0).fit(X, ["floor"] * 10 + ["sand"] * 10)
    path = save_model(clf, tmp_path / "m.npz")
    assert main(["inspect", str(path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["kind"] == "model" and summary["class"] == "EigenFeatureClassifier"
    assert summary["classes"] == ["floor", "sand"] and summary["fitted"] is True
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "model file (EigenFeatureClassifier)" in out and "floor, sand" in out
    assert main(["inspect", str(tmp_path / "missing.npz")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_summarise_model_of_an_estimator():
    from types import SimpleNamespace

    from terrainest.summaries import summarise_model

    est = SimpleNamespace(classes_=("floor", "sand"), sensor_names_=("leg", "whisker"),
                          channels_={"leg": ("foot_force",), "whisker": ("hall_bottom",)},
                          sample_rates_={"leg": np.float64(100.0), "whisker": 100.0},
                          window=1.5, hop_seconds=0.75)
    summary = summarise_model(est)
    assert summary["sensors"] == {"leg": {"channels": ["foot_force"], "sample_rate_hz": 100.0},
                                  "whisker": {"channels": ["hall_bottom"], "sample_rate_hz": 100.0}}
    assert summary["window_s"] == 1.5 and summary["hop_s"] == 0.75
    json.dumps(summary)


# -- evaluate: every option the user gives reaches the protocol, or is refused ----------------------
@pytest.fixture
def fake_protocol(monkeypatch):
    import types

    import terrainest.cli as cli

    calls = []
    module = types.ModuleType("fake_protocol")
    monkeypatch.setitem(sys.modules, "fake_protocol", module)
    monkeypatch.setitem(cli.PROTOCOLS, "fake", "fake_protocol")

    def define(run):
        def recording_run(**kwargs):
            calls.append(kwargs)
            return run(**kwargs)
        recording_run.__signature__ = __import__("inspect").signature(run)
        module.run = recording_run
        return calls
    return define


def test_evaluate_refuses_an_option_the_protocol_does_not_take(fake_protocol, capsys):
    calls = fake_protocol(lambda *, seed=0: {"seed": seed})
    assert main(["evaluate", "--protocol", "fake", "--quick"]) == 2
    err = capsys.readouterr().err
    assert "'fake' does not take --quick" in err and "--seed" in err
    assert main(["evaluate", "--protocol", "fake", "--train-seconds", "5"]) == 2
    assert "--train-seconds" in capsys.readouterr().err
    assert main(["evaluate", "--protocol", "fake", "--model", "missing.npz"]) == 2
    assert "'fake' does not take --model" in capsys.readouterr().err
    assert calls == []


def test_evaluate_passes_the_options_given(fake_protocol, capsys):
    calls = fake_protocol(lambda *, seed=0, quick=False, progress=False: {"ok": 1})
    assert main(["evaluate", "--protocol", "fake", "--quick", "--seed", "3", "--json"]) == 0
    assert calls[-1] == {"seed": 3, "quick": True, "progress": False}
    assert main(["evaluate", "--protocol", "fake"]) == 0
    assert calls[-1] == {"progress": True}  # unset options keep the protocol's defaults


def test_evaluate_passes_the_window_as_window_s(fake_protocol, capsys):
    calls = fake_protocol(lambda *, window_s=3.0, quick=False: {"ok": 1})
    assert main(["evaluate", "--protocol", "fake", "--window", "2", "--json"]) == 0
    assert calls[-1] == {"window_s": 2.0}
    assert main(["evaluate", "--protocol", "seed-b", "--window", "2"]) == 2
    assert "'seed-b' does not take --window" in capsys.readouterr().err


def test_evaluate_names_a_missing_required_option(fake_protocol, capsys):
    fake_protocol(lambda *, data, seed=0: {"data": data})
    assert main(["evaluate", "--protocol", "fake"]) == 2
    assert "'fake' needs --data" in capsys.readouterr().err
    assert main(["evaluate", "--protocol", "fake", "--data", "a", "--data", "b"]) == 2
    assert "one --data folder" in capsys.readouterr().err


def test_evaluate_real_protocols_refuse_options_they_lack(capsys):
    assert main(["evaluate", "--protocol", "seed-b", "--train-recordings", "2"]) == 2
    assert "'seed-b' does not take --train-recordings" in capsys.readouterr().err
