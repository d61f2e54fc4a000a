"""The direction of the imports (DESIGN.md, "Direction of the arrows"), checked by static analysis.

Every module is parsed (nothing is imported) and every import in it is collected, those inside
functions included, along with ``importlib.import_module("...")`` calls on a literal name:

- ``filters/*`` (``terrainest.filters``) import nothing of terrainest but ``terrainest._rng``
  and ``terrainest.filters.*``: pure inference over arrays;
- ``physics/*`` (``terrainest.physics``) import only ``terrainest.recording``,
  ``terrainest._rng`` and ``terrainest.physics.*``: no filters, no classifiers;
- ``terrainest/models/*`` import no ``terrainest.physics``;
- ``terrainest/recording.py`` and ``terrainest/_rng.py`` are leaves: nothing of terrainest.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Source folder -> the package name it is installed as.
PACKAGES = {"terrainest": "terrainest", "filters": "terrainest.filters",
            "physics": "terrainest.physics"}


def module_name(path: Path) -> str:
    """The installed dotted name of a source file of the repository."""
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join([PACKAGES[parts[0]], *parts[1:]])


def imported_names(path: Path) -> list[tuple[int, str]]:
    """(line, dotted module name) of every import in `path`, relative imports resolved.

    ``from a import b`` counts as importing ``a.b`` (b may be a submodule; if it is an
    attribute, ``a.b`` still names where it comes from).
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module_name(path)
    if path.name != "__init__.py":
        package = package.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            out += [(node.lineno, f"{base}.{alias.name}" if alias.name != "*" else base)
                    for alias in node.names]
        elif (isinstance(node, ast.Call) and isinstance(node.func, (ast.Attribute, ast.Name))
              and (node.func.attr if isinstance(node.func, ast.Attribute) else node.func.id)
              == "import_module" and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)):
            out.append((node.lineno, node.args[0].value))
    return out


def ours(name: str) -> bool:
    return name == "terrainest" or name.startswith("terrainest.")


def within(name: str, allowed: tuple[str, ...]) -> bool:
    return any(name == a or name.startswith(a + ".") for a in allowed)


def violations(files: list[Path], allowed: tuple[str, ...] | None = None,
               forbidden: tuple[str, ...] = ()) -> list[str]:
    """``file:line imports name`` for each import of ours outside `allowed` or inside `forbidden`."""
    bad = []
    for path in files:
        for line, name in imported_names(path):
            if not ours(name):
                continue
            if (allowed is not None and not within(name, allowed)) or within(name, forbidden):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    return bad


def sources(folder: str) -> list[Path]:
    return sorted((ROOT / folder).rglob("*.py"))


RULES = {
    "filters": (sources("filters"), ("terrainest._rng", "terrainest.filters"), ()),
    "physics": (sources("physics"),
                ("terrainest.recording", "terrainest._rng", "terrainest.physics"), ()),
    "models": (sources("terrainest/models"), None, ("terrainest.physics",)),
    "leaves": ([ROOT / "terrainest" / "recording.py", ROOT / "terrainest" / "_rng.py"], (), ()),
}


@pytest.mark.parametrize("rule", sorted(RULES))
def test_imports_follow_the_direction_of_the_arrows(rule):
    files, allowed, forbidden = RULES[rule]
    assert files, f"no source files found for rule {rule!r}"
    assert violations(files, allowed, forbidden) == []


def test_the_checker_sees_relative_function_level_and_dynamic_imports(tmp_path, monkeypatch):
    pkg = tmp_path / "filters"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "bad.py").write_text(
        "import numpy as np\n"
        "from . import hmm\n"
        "from terrainest._rng import as_generator\n"
        "def f():\n"
        "    from ..models import esn\n"
        "    import terrainest.physics.leg\n"
        "    return importlib.import_module('terrainest.estimator')\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    bad = violations([pkg / "bad.py"], ("terrainest._rng", "terrainest.filters"))
    assert bad == ["filters/bad.py:5 imports terrainest.models.esn",
                   "filters/bad.py:6 imports terrainest.physics.leg",
                   "filters/bad.py:7 imports terrainest.estimator"]
    assert violations([pkg / "bad.py"], (), ())[0] == "filters/bad.py:2 imports terrainest.filters.hmm"
