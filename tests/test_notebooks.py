"""The notebooks run top to bottom and show their figures (kept as jupytext percent scripts)."""

import pathlib

import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).parent.parent / "notebooks").glob("*.py"))
# Figures each notebook draws (the executed notebook must hold them as PNG images, not the
# text repr of a Figure); the simulator's figures need MuJoCo.
FIGURES = {"quickstart": 2, "sweep_explore": 2, "tf_search": 3, "closed_loop": 2}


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
    monkeypatch.setenv("JAXDP_LOOP_STEPS", "100")  # closed_loop: coarser plans
    nb = jupytext.read(path)
    resources = {"metadata": {"path": str(tmp_path)}}
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3", resources=resources).execute()
    outputs = [o for c in nb.cells for o in c.get("outputs", [])]
    errors = [o for o in outputs if o.get("output_type") == "error"]
    assert not errors
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= FIGURES[path.stem], (len(images), path.stem)
    # no figure shown only as its text repr ("<Figure size 640x480 with 1 Axes>")
    bare = [o for o in outputs if "<Figure" in str(o.get("data", {}).get("text/plain", ""))
            and "image/png" not in o.get("data", {})]
    assert not bare, bare
