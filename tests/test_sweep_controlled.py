"""`jaxdp sweep --controller`: plans made for one payload (or a range) run through a controller
against each case's drawn payload, beside the quintic and a shaped quintic; bad input named."""

import json

import numpy as np
import pytest

from jaxdp import cli

BASE = ["sweep", "--n", "2", "--steps", "40", "--method", "lnt", "--hinge", "physical",
        "--evaluate", "mujoco", "--no-progress", "--quiet"]  # fmt: skip


@pytest.mark.parametrize("argv, match", [
    (["--controller", "feedback"], "--controller runs plans against a payload"),
    (["--shaper", "zv", "--plan-payload", "495"], "--shaper needs controller"),
    (["--plan-payload", "495", "--payload-range", "250", "1500"], "exclude each other"),
    (["--plan-payload", "-1", "--controller", "open-loop"], "--plan-payload must be"),
    (["--payload-range", "900", "300", "--controller", "open-loop"], "--payload-range must"),
    (["--plan-payload", "495", "--controller", "mpc", "--sensor-noise", "-1"],
     "--sensor-noise must"),
    (["--plan-payload", "495", "--controller", "mpc", "--command", "ilc"], "--command"),
])  # fmt: skip
def test_bad_input_names_the_option(argv, match, capsys):
    assert cli.main(BASE + argv) == 2
    assert match in capsys.readouterr().err


def test_a_controller_needs_the_simulator(capsys):
    argv = [a for a in BASE if a not in ("--evaluate", "mujoco")]
    assert cli.main(argv + ["--controller", "open-loop", "--plan-payload", "495"]) == 2
    assert "--controller needs evaluate" in capsys.readouterr().err


def test_plans_for_one_payload_run_against_the_drawn_one(tmp_path):
    pytest.importorskip("mujoco")

    def sweep(name, *extra):
        out = tmp_path / name
        assert cli.main(BASE + ["--out", str(out), "--json", str(out) + ".json", *extra]) == 0
        with np.load(out / "results.npz") as z:
            return json.loads((tmp_path / f"{name}.json").read_text()), dict(z)

    # The open-loop controller with the plain command is the plain evaluation of the same plans
    # (planned for 495 kg, simulated at 495 kg): the same residual sway in the simulator.
    plain, ref = sweep("plain", "--payload", "495", "495")
    known, run = sweep("known", "--payload", "495", "495", "--controller", "open-loop",
                       "--command", "plain", "--plan-payload", "495", "--shaper", "zv")
    assert known["sim_diverged"] == 0 and known["controller"]["plan_payload_kg"] == 495.0
    np.testing.assert_allclose(run["sim_residual_sway"], ref["sim_residual_sway"], rtol=1e-3)
    np.testing.assert_allclose(run["sim_quintic_residual_sway"], ref["sim_quintic_residual_sway"],
                               rtol=1e-3)
    assert np.all(np.isfinite(run["sim_shaped_ratio"])) and known["shaper_cases"] == 2
    # Drawn heavier, the payload is unknown to the same plans (the maneuvers and plans are the
    # same: the model's own residual is unchanged), and the open-loop plans sway more.
    heavy, hv = sweep("heavy", "--payload", "1400", "1500", "--controller", "open-loop",
                      "--command", "plain", "--plan-payload", "495")
    np.testing.assert_array_equal(hv["residual_sway"], run["residual_sway"])
    np.testing.assert_array_equal(hv["tf"], run["tf"])
    assert np.all(hv["payload_mass"] >= 1400.0)
    assert np.all(hv["sim_ratio"].max(axis=1) > 3 * run["sim_ratio"].max(axis=1)), (
        hv["sim_ratio"], run["sim_ratio"])
