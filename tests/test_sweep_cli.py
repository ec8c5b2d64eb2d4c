"""`jaxdp sweep`: incremental chunk files, resume after an interruption, summary JSON."""

import json
import os
import shutil

import numpy as np
import pytest

from jaxdp import cli

ARGS = ["sweep", "--n", "10", "--steps", "40", "--method", "lnt", "--chunk-size", "4",
        "--no-progress", "--quiet"]  # fmt: skip


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "full"
    assert cli.main(ARGS + ["--out", str(out), "--json", str(out) + ".json"]) == 0
    return out, json.loads(open(str(out) + ".json").read())


def test_summary_json_and_files(full):
    out, s = full
    for key in ("n", "failures", "ratio_median", "ratio_p95", "plans_per_second"):
        assert key in s, key
    assert s["n"] == 10 and s["chunks"] == 3 and s["resumed_from_chunk"] == 0
    assert 0 < s["ratio_median"] <= s["ratio_p95"] < 1.0 and s["plans_per_second"] > 0
    assert sorted(os.listdir(out / "chunks")) == [f"chunk_{i:06d}.npz" for i in range(3)]
    with np.load(out / "results.npz") as z:
        assert z["ratio"].shape == (10, 2) and z["q0"].shape == (10, 4)
        ok = z["status"] == 0
        np.testing.assert_allclose(z["ratio"], z["residual_sway"] / z["quintic_residual_sway"])
        worst = z["ratio"].max(axis=1)  # every case is finite: the statistics cover them all
        assert s["ratio_median"] == pytest.approx(np.median(worst))
        assert s["ratio_max"] == pytest.approx(worst.max())
        assert s["ratio_worst_case"] == int(np.argmax(worst))
        assert s["ok_ratio_max"] == pytest.approx(worst[ok].max())
        # LNT at N = 40 leaves more than 0.5 deg on some cases: those are the failures
        sway_deg = np.degrees(z["residual_sway"].max(axis=1))
        assert s["ok"] == ok.sum() and s["failures"] == (~ok).sum()
        assert s["failure_reasons"]["residual sway above tolerance"] == np.sum(sway_deg > 0.5)
        np.testing.assert_array_equal(~ok, sway_deg > 0.5)
    assert os.path.getsize(out / "histograms.png") > 0


def test_fused_and_grid_check_sweep_matches_the_default(full, tmp_path):
    """--fused (A_k, B_k inside the Gramian's scan) plans the same; --check-dt 0.1 (N = 40:
    the planner's own rollouts, the window in 60 steps) judges them to 0.05 deg."""
    out, s = full
    fast = tmp_path / "fast"
    argv = ARGS + ["--fused", "--check-dt", "0.1", "--out", str(fast), "--json", "-"]
    assert cli.main(argv) == 0
    with np.load(out / "results.npz") as a, np.load(fast / "results.npz") as b:
        np.testing.assert_array_equal(a["status"], b["status"])
        np.testing.assert_allclose(b["terminal_error"], a["terminal_error"], rtol=1e-9)
        assert np.degrees(np.abs(b["residual_sway"] - a["residual_sway"])).max() < 0.05
    meta = json.loads((fast / "meta.json").read_text())["settings"]
    assert meta["planner"]["fused"] is True and meta["check_dt_s"] == 0.1


def test_interrupted_sweep_resumes_and_loses_nothing(full, tmp_path):
    out, s = full
    part = tmp_path / "part"
    shutil.copytree(out, part)
    # As if killed while chunk 1 was being written: chunk 0 whole, a partial temporary file.
    for name in ("chunk_000001.npz", "chunk_000002.npz"):
        os.remove(part / "chunks" / name)
    (part / "chunks" / "chunk_000001.npz.tmp123").write_bytes(b"partial")
    for name in ("results.npz", "summary.json", "histograms.png"):
        os.remove(part / name)
    assert cli.main(ARGS + ["--out", str(part), "--json", str(tmp_path / "r.json")]) == 0
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["resumed_from_chunk"] == 1 and r["planned_this_run"] == 6
    # the temporary file is removed, not left beside the chunk written in its place
    assert sorted(os.listdir(part / "chunks")) == [f"chunk_{i:06d}.npz" for i in range(3)]
    with np.load(out / "results.npz") as a, np.load(part / "results.npz") as b:
        for key in ("residual_sway", "quintic_residual_sway", "ratio", "status", "q0", "tf"):
            np.testing.assert_allclose(b[key], a[key], rtol=1e-12, err_msg=key)
    assert r["ratio_median"] == pytest.approx(s["ratio_median"], rel=1e-12)


def test_other_settings_on_the_same_folder_are_refused(full, capsys):
    out, _ = full
    rc = cli.main([a if a != "40" else "50" for a in ARGS] + ["--out", str(out)])
    assert rc == 2
    assert "holds a sweep with other settings (steps differ" in capsys.readouterr().err


def test_a_folder_judged_by_an_older_verdict_is_refused(full, tmp_path, capsys):
    """A sweep recorded before the statuses judged the joint ranges (no verdict_version in its
    meta.json) is not resumed with chunks judged by the new rule: refused, exit 2, before any
    work, naming why; this jaxdp's record carries the version, the chunks the joint ranges."""
    out, _ = full
    meta = json.loads((out / "meta.json").read_text())
    assert meta["verdict_version"] == 2
    with np.load(out / "results.npz") as z:
        assert z["joint_range"].shape == (10, 4)
        assert np.all(z["joint_range"][z["status"] == 0] <= 0)  # an ok case keeps within
        assert np.all(np.any(z["joint_range"][z["status"] == 8] > 0, axis=1))
    old = tmp_path / "old"
    shutil.copytree(out, old)
    del meta["verdict_version"]
    (old / "meta.json").write_text(json.dumps(meta))
    before = sorted(os.listdir(old / "chunks"))
    assert cli.main(ARGS + ["--out", str(old)]) == 2
    err = capsys.readouterr().err
    assert "holds a sweep judged by another verdict (its statuses do not judge the joint " \
           "ranges): verdict_version 1, this jaxdp's 2" in err and "Traceback" not in err
    assert sorted(os.listdir(old / "chunks")) == before


@pytest.mark.parametrize("argv, match", [
    (["--n", "0"], "--n must be"), (["--tf-range", "2", "1"], "--tf-range must be"),
    (["--sway-deg", "95"], "--sway-deg must be a finite number >= 0 and < 90 deg"),
    (["--payload", "0", "10"], "--payload must"),
    (["--check-dt", "0"], "--check-dt must be a step in"),
    (["--fused"], "--fused needs the Gramian solver"),
])  # fmt: skip
def test_bad_input_names_the_option(argv, match, capsys):
    assert cli.main(["sweep", "--n", "4"] + argv + ["--no-progress"]) == 2
    assert match in capsys.readouterr().err


def test_auto_chunk_size_and_its_resume(full, tmp_path, capsys):
    out = tmp_path / "auto"
    argv = [a if a != "4" else "auto" for a in ARGS] + ["--out", str(out), "--json", "-"]
    assert cli.main(argv) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["chunks"] == 1 and s["failures"] == full[1]["failures"]  # one chunk, unprobed
    with np.load(out / "results.npz") as a, np.load(full[0] / "results.npz") as b:
        np.testing.assert_allclose(a["residual_sway"], b["residual_sway"], rtol=1e-12)
    # run again: the chunk size recorded in meta.json is kept, nothing is planned again
    assert cli.main(argv) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["resumed_from_chunk"] == 1 and s["planned_this_run"] == 0
    assert cli.main(["sweep", "--n", "4", "--chunk-size", "big", "--no-progress"]) == 2
    assert "--chunk-size" in capsys.readouterr().err
    # auto on a folder of other settings: refused at once (no probe), naming what differs
    refused = [a if a != "4" else "auto" for a in ARGS] + ["--out", str(full[0])]
    assert cli.main(refused) == 2
    assert "chunk_size" in capsys.readouterr().err


def test_sweep_with_simulator_evaluation(tmp_path):
    pytest.importorskip("mujoco")
    out = tmp_path / "sim"
    argv = ["sweep", "--n", "3", "--steps", "40", "--method", "lnt", "--chunk-size", "3",
            "--evaluate", "mujoco", "--hinge", "physical", "--no-progress", "--quiet",
            "--out", str(out), "--json", str(tmp_path / "s.json")]  # fmt: skip
    assert cli.main(argv) == 0
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["sim"] == "mujoco" and s["sim_diverged"] == 0
    with np.load(out / "results.npz") as z:
        assert z["sim_ratio"].shape == (3, 2)
        # The simulated quintic sways like the equations' quintic (same maneuver, same payload).
        np.testing.assert_allclose(z["sim_quintic_residual_sway"], z["quintic_residual_sway"],
                                   rtol=0.15)

    # The servo-aware command (--command) narrows the execution gap the plain one leaves: the
    # simulated DP plans sway closer to the equations' plans (median over cases and angles;
    # measured 0.18 against 0.43 deg at this coarse N = 40).
    aware = tmp_path / "aware"
    argv = [a if a != str(out) else str(aware) for a in argv] + ["--command", "servo-aware"]
    assert cli.main(argv) == 0
    with np.load(out / "results.npz") as plain, np.load(aware / "results.npz") as z:
        np.testing.assert_array_equal(z["residual_sway"], plain["residual_sway"])
        gap = lambda r: np.median(np.abs(r["sim_residual_sway"] - r["residual_sway"]))
        assert gap(z) < 0.6 * gap(plain)
