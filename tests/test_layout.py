"""The installed layout: physics/ and filters/ live only under the terrainest name."""

from __future__ import annotations

import subprocess
import sys


def _run(code: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True)


def test_no_top_level_physics_or_filters(tmp_path):
    # From a folder outside the repository, only the installed distribution is visible.
    code = (
        "import importlib.util as u\n"
        "print(u.find_spec('physics'), u.find_spec('filters'))\n"
    )
    out = _run(code, tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "None None"


def test_subpackages_import_under_terrainest(tmp_path):
    code = (
        "import terrainest.physics, terrainest.filters, terrainest\n"
        "import os\n"
        "print(os.path.basename(os.path.dirname(terrainest.physics.__file__)),"
        " os.path.basename(os.path.dirname(terrainest.filters.__file__)))\n"
        "print(terrainest.Recording.__module__)\n"
    )
    out = _run(code, tmp_path)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split("\n")
    assert lines[0] == "physics filters"
    assert lines[1] == "terrainest.recording"


def test_importing_a_subpackage_first_has_no_cycle(tmp_path):
    for mod in ("terrainest.physics", "terrainest.filters", "terrainest.physics.sensors",
                "terrainest.models._validation"):
        out = _run(f"import {mod}", tmp_path)
        assert out.returncode == 0, (mod, out.stderr)


def test_recording_module_is_a_leaf():
    import ast
    from pathlib import Path

    import terrainest.recording as rec

    tree = ast.parse(Path(rec.__file__).read_text())
    imported = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    imported += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    assert not [m for m in imported if m and m.startswith("terrainest")]
