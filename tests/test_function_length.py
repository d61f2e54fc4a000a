"""No library function is longer than 80 lines (the project's standard), checked by static analysis.

Every function and method of ``terrainest/``, ``filters/`` and ``physics/`` counts, nested ones
included, from its ``def`` line to its last line (docstring included, decorators not). The two
simulation loops that build and step one Exudyn system are the exceptions (`EXEMPT`).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 80
FOLDERS = ("terrainest", "filters", "physics")

#: ``file:function`` allowed to be longer: the simulation loops.
EXEMPT = {"physics/leg.py:_simulate_leg", "physics/whisker.py:_run_exudyn"}


def long_functions(path: Path, limit: int = MAX_LINES) -> list[tuple[str, int]]:
    """(qualified name, lines) of every function in `path` longer than `limit` lines."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = f"{prefix}{child.name}"
                lines = child.end_lineno - child.lineno + 1
                if lines > limit:
                    out.append((name, lines))
                visit(child, f"{name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(tree, "")
    return out


def test_no_library_function_is_longer_than_80_lines():
    offenders = []
    for folder in FOLDERS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            for name, lines in long_functions(path):
                if f"{rel}:{name}" not in EXEMPT:
                    offenders.append(f"{rel}:{name} ({lines} lines)")
    assert offenders == []


def test_the_checker_counts_methods_and_nested_functions(tmp_path):
    def block(indent: int) -> str:
        return "\n".join([" " * indent + "x = 1"] * 80)

    path = tmp_path / "m.py"
    path.write_text(f"class A:\n    def short(self):\n        pass\n\n    def long(self):\n{block(8)}\n"
                    f"\n\ndef outer():\n    def inner():\n{block(8)}\n    return inner\n")
    found = dict(long_functions(path))
    assert set(found) == {"A.long", "outer", "outer.inner"}
    assert found["A.long"] == 81 and found["outer"] == 83


def test_the_estimator_module_stays_under_400_lines():
    """The estimator wires the parts (front ends, fusion, session, training) and holds none of
    them: its module stays under 400 lines."""
    n = len((ROOT / "terrainest" / "estimator.py").read_text().splitlines())
    assert n < 400, f"terrainest/estimator.py has {n} lines"
