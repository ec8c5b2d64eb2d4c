"""The notebooks run top to bottom (kept as jupytext percent scripts)."""

import pathlib

import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).parent.parent / "notebooks").glob("*.py"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path, tmp_path, monkeypatch):
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    monkeypatch.setenv("JAXDP_SWEEP_N", "24")  # sweep_explore: a small sweep on 2 cores
    monkeypatch.setenv("JAXDP_SWEEP_STEPS", "100")
    monkeypatch.setenv("JAXDP_TF_STEPS", "60")  # tf_search: a coarse planner, grid and batch
    monkeypatch.setenv("JAXDP_TF_GRID", "24")
    monkeypatch.setenv("JAXDP_TF_N", "1")  # (the batch search reuses the compiled one)
    nb = jupytext.read(path)
    resources = {"metadata": {"path": str(tmp_path)}}
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3", resources=resources).execute()
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors
