"""Every notebook executes (in its tiny "test" mode), so the analyses never rot."""

from __future__ import annotations

from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.py"))


def test_the_notebooks_are_there():
    names = {p.stem for p in NOTEBOOKS}
    assert {"seed_a_reproduction", "seed_b_reproduction", "filter_analysis", "own_logs"} <= names


#: Notebooks whose test mode takes half a minute or more (fitting estimators over simulated
#: courses; `own_logs`: a tiny folder cut from the BorealTC recordings in ../shared, 37 s): slow
#: tests, which `.ci/run` runs too.
HEAVY = {"filter_analysis", "own_logs"}


@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.slow) if p.stem in HEAVY else p
                                  for p in NOTEBOOKS], ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path_factory, monkeypatch):
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    cache = tmp_path_factory.getbasetemp() / "notebook-cache"
    monkeypatch.setenv("TERRAINEST_CACHE", str(cache))
    monkeypatch.setenv("TERRAINEST_NOTEBOOK_MODE", "test")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = jupytext.read(path)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    errors = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    assert sum(cell.cell_type == "code" for cell in nb.cells) >= 4
