"""The notebooks run top to bottom, show their figures and print the values their text
describes (kept as jupytext percent scripts; run with the coarser settings below)."""

import pathlib
import re

import numpy as np
import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).parent.parent / "notebooks").glob("*.py"))
# Figures each notebook draws (the executed notebook must hold them as PNG images, not the
# text repr of a Figure); the simulator's figures need MuJoCo.
FIGURES = {"quickstart": 2, "sweep_explore": 2, "tf_search": 3, "closed_loop": 2,
           "work_cycle": 3}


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
    monkeypatch.setenv("JAXDP_CYCLE_STEPS", "100")  # work_cycle: a coarser move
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
    printed = "".join(o["text"] for o in outputs
                      if o.get("output_type") == "stream" and o.get("name") == "stdout")
    CHECKS[path.stem](printed)


NUMBER = r"(?<![\w.])[-+]?\d+\.?\d*(?:e[-+]?\d+)?"


def numbers(text: str, after: str) -> list[float]:
    """The numbers of the first printed line that starts with `after` (past it)."""
    line = re.search(rf"^\s*{re.escape(after)}(.*)$", text, re.M)
    assert line, (after, text)
    return [float(v) for v in re.findall(NUMBER, line.group(1))]


def check_quickstart(text):
    import jaxdp

    m = jaxdp.maneuver("B")
    np.testing.assert_allclose(numbers(text, "start [deg, m]:"),
                               np.r_[np.degrees(m.q0[:3]), m.q0[3]], atol=0.006)
    np.testing.assert_allclose(numbers(text, "goal  [deg, m]:"),
                               np.r_[np.degrees(m.qf[:3]), m.qf[3]], atol=0.006)
    iterations = re.search(r"iterated: iterations (\d+) converged (\w+)", text)
    assert 1 <= int(iterations.group(1)) <= 8 and iterations.group(2) == "True", text
    # th5, th6 [deg], then the ratios: the quintic's 8.7 / 9.4 deg (the resimulate doctest),
    # LNT 4-6 % of it (the paper's method), the iterated method about a millionth
    quintic = numbers(text, "quintic:")
    np.testing.assert_allclose(quintic[:2], [8.71, 9.38], atol=0.01)
    lnt = numbers(text, "LNT (paper):")[-2:]
    assert all(0.03 < r < 0.07 for r in lnt), lnt
    iterated = numbers(text, "iterated LNT:")
    assert all(v < 3e-5 for v in iterated[:2]) and all(r < 3e-6 for r in iterated[-2:])
    # the derivative of the terminal sway of the N = 100 LNT plan (measured -6.4986e-3)
    slope = numbers(text, "d(terminal sway^2)/d(tf) at 3.5 s:")[-1]
    np.testing.assert_allclose(slope, -6.4986e-3, rtol=1e-3)
    # MuJoCo, 60 Hz servo-aware command: the quintic as in the equations (8.7 / 9.4 deg), the
    # plan below 1 % of it (the text's claim)
    sim = numbers(text, "simulator residual sway th5/th6 [deg]: quintic")
    np.testing.assert_allclose(sim[:2], [8.72, 9.38], atol=0.02)
    assert all(d < 0.01 * q for d, q in zip(sim[2:], sim[:2])), sim


def check_sweep_explore(text):
    # the five worst ok cases, printed worst first, each with its status
    cases = re.findall(rf"case \d+: ratio ({NUMBER}), .*status (\w[\w ]*)", text)
    assert len(cases) == 5, text
    ratios = [float(r) for r, _ in cases]
    assert ratios == sorted(ratios, reverse=True) and ratios[0] < 1e-3, ratios
    assert all(status == "ok" for _, status in cases), cases


def check_tf_search(text):
    import jaxdp

    # the bounds of B from the limits alone (maneuver B, the assumed limits): the bang-bang
    # time of the slowest joint (a trapezoid where the velocity limit is reached), and the
    # quintic's tf at which its peak rate (1.875 D / tf) or acceleration (5.7735 D / tf^2)
    # meets a limit
    m, p = jaxdp.maneuver("B"), jaxdp.CraneParams()
    D = np.abs(np.asarray(m.qf) - np.asarray(m.q0))
    v, a = np.asarray(p.velocity_limit), np.asarray(p.acceleration_limit)
    bang = np.where(D >= v**2 / a, D / v + v / a, 2 * np.sqrt(D / a)).max()
    quintic = np.maximum(1.875 * D / v, np.sqrt(10 / np.sqrt(3) * D / a)).max()
    bounds = numbers(text, "bang-bang bound")
    np.testing.assert_allclose(bounds, [bang, quintic], atol=6e-4)
    search = re.search(rf"search: tf_min ({NUMBER}) s, (\w+), binding (.+); grid: ({NUMBER}) s",
                       text)
    assert search and search.group(2) == "converged", text
    tf_min, grid = float(search.group(1)), float(search.group(4))
    assert float(numbers(text, "grid minimum:")[0]) == grid
    assert bounds[0] < tf_min <= grid * (1 + 1e-3)
    # the headline's 3.026 s for B (N = 350, the paper's hinge); here N = 60, the physical one
    assert abs(tf_min / 3.026 - 1) < 0.01, tf_min
    counts = eval(re.search(r"^\{'converged'.*\}$", text, re.M).group(0))  # a dict's repr
    assert counts["converged"] == 2 and sum(counts.values()) == 2, counts  # B and one random
    ratio = numbers(text, "tf_min / quintic warm start: median")[0]
    assert 0.8 < ratio < 1.3, ratio
    sim = re.search(rf"plan \[({NUMBER}) +({NUMBER})\] deg, quintic \[({NUMBER}) +({NUMBER})\]"
                    rf" deg \(ratio ({NUMBER})%\)", text)
    if "mujoco is not installed" not in text:
        dp, q, ratio = [float(v) for v in sim.groups()[:2]], [float(v) for v in
                                                                sim.groups()[2:4]], sim.group(5)
        assert max(dp) < 0.01 * min(q) and float(ratio) < 1.0, sim.group(0)


def check_closed_loop(text):
    assert numbers(text, "ZVD shaping takes") == [7.35, 3.50]
    rows = dict(re.findall(rf"^(.+?) +residual sway +{NUMBER} deg = +({NUMBER}) % of", text,
                           re.M))
    share = {name.strip(): float(v) for name, v in rows.items()}
    assert len(share) == 6 and share["quintic"] == 100.0, share
    # B with 1500 kg on the 495 kg plan (N = 100 here): open loop leaves a large share, the
    # robust plan, TV-LQR and the replanner with the payload estimate under 1.5 % of the
    # quintic, the replanner the least
    assert 15 < share["495 kg plan, open loop"] < 40, share
    assert share["ZVD shaping (7.35 s)"] < 10, share
    assert share["robust plan, open loop"] < 1.0 and share["TV-LQR feedback"] < 1.5, share
    assert share["replanning + payload estimate"] == min(share.values()) < 0.25, share
    mass = numbers(text, "payload estimate at the end:")[0]
    np.testing.assert_allclose(mass, 1500.0, rtol=0.01)


def check_work_cycle(text):
    # the documented example over the default site (N = 100 here): ok, 5 cm kept (within the
    # augmented Lagrangian's tolerance), the sway damped where the timed path alone leaves
    # tens of degrees; in MuJoCo no contact
    verdict = re.search(r"verdict: ok (\w+), collision_free (\w+), feasible (\w+)", text)
    assert verdict and verdict.groups() == ("True", "True", "True"), text
    clearance = numbers(text, "min clearance:")
    assert clearance[0] >= 0.049 and clearance[-1] >= 0.049, clearance
    assert numbers(text, "residual sway:")[0] < 0.01, text
    assert numbers(text, "the timed path alone: residual sway")[0] > 5.0, text
    sim = re.search(r"MuJoCo: contact steps (\d+), collision_free (\w+), diverged (\w+)", text)
    assert sim and sim.groups() == ("0", "True", "False"), text
    assert numbers(text, "MuJoCo min clearance:")[0] > 0.0, text
    assert numbers(text, "MuJoCo residual sway:")[0] < 1.0, text


CHECKS = {"quickstart": check_quickstart, "sweep_explore": check_sweep_explore,
          "tf_search": check_tf_search, "closed_loop": check_closed_loop,
          "work_cycle": check_work_cycle}
