"""The command line (`jaxdp.cli`), its files (`jaxdp.io`) and figures (`jaxdp.plotting`).

One planner compilation (maneuver B, N = 60) is shared by the module: later
calls with the same settings hit JAX's cache.
"""

import json
import math
import os
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp import cli, io, plotting

STEPS = 60
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan")
    json_path = out / "result.json"
    rc = cli.main(
        ["plan", "--maneuver", "B", "--steps", str(STEPS), "--out", str(out / "files"),
         "--json", str(json_path), "--quiet"]
    )  # fmt: skip
    assert rc == 0
    return json.loads(json_path.read_text()), out


def test_plan_json(planned):
    s, out = planned
    for key in (
        "residual_sway_deg", "ratio", "plan_seconds", "compile_seconds", "peak_velocity",
        "peak_acceleration", "terminal_joint_error", "method", "discretization", "steps", "tf_s",
        "penalty", "iterations", "converged", "maneuver", "jax_version", "device", "files", "units",
    ):  # fmt: skip
        assert key in s, key
    r = s["residual_sway_deg"]
    assert len(r["quintic"]) == 2 and len(r["dp"]) == 2
    # Maneuver B's quintic leaves about 9 deg of residual sway; DP removes nearly all of it.
    assert 5.0 < r["quintic"][0] < 15.0 and 5.0 < r["quintic"][1] < 15.0
    assert r["dp"][0] < 1e-2 * r["quintic"][0] and r["dp"][1] < 1e-2 * r["quintic"][1]
    assert s["ratio"] == pytest.approx([r["dp"][0] / r["quintic"][0], r["dp"][1] / r["quintic"][1]])
    assert s["method"] == "iterated" and s["discretization"] == "rk4" and s["steps"] == STEPS
    assert s["solver"] == "riccati"  # the iterated method's default (closed-loop line search)
    assert s["tf_s"] == 3.5 and s["penalty"] == jaxdp.PlannerConfig().penalty
    assert s["converged"] is True and 1 <= s["iterations"] <= 8
    assert s["plan_seconds"] > 0 and s["compile_seconds"] >= 0
    # Joint values as people read them: degrees and metres, the unit in every key.
    assert s["maneuver"]["q0"] == pytest.approx(
        {"th1_deg": 0.0, "th2_deg": 55.0, "th3_deg": -113.0, "d4_m": 0.5})
    assert s["maneuver"]["tf_s"] == 3.5
    units = {"peak_velocity": ("th1_dot_deg_s", "th2_dot_deg_s", "th3_dot_deg_s", "d4_dot_m_s"),
             "peak_acceleration": ("th1_ddot_deg_s2", "th2_ddot_deg_s2", "th3_ddot_deg_s2",
                                   "d4_ddot_m_s2"),
             "terminal_joint_error": ("th1_deg", "th2_deg", "th3_deg", "d4_m")}
    for key, names in units.items():
        assert tuple(s[key]["quintic"]) == names and tuple(s[key]["dp"]) == names
    # the quintic's slew rate peaks at 1.875 * 45 deg / 3.5 s (in deg/s, not rad/s)
    assert s["peak_velocity"]["quintic"]["th1_dot_deg_s"] == pytest.approx(1.875 * 45 / 3.5,
                                                                           rel=1e-3)
    assert s["limits"]["velocity_limit"] == pytest.approx(
        {"th1_dot_deg_s": 30.0, "th2_dot_deg_s": 20.0, "th3_dot_deg_s": 25.0, "d4_dot_m_s": 0.8})
    assert max(np.radians(list(s["terminal_joint_error"]["dp"].values())[:3])) < 1e-3
    for kind in ("npz", "csv", "png", "summary"):
        assert os.path.isfile(s["files"][kind]), kind
    with open(s["files"]["png"], "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert json.loads(open(s["files"]["summary"]).read())["residual_sway_deg"] == r


def test_csv_and_npz(planned):
    s, _ = planned
    header, data = io.read_csv(s["files"]["csv"])
    assert header == io.CSV_COLUMNS
    assert header[:5] == ("t_s", "th1_deg", "th2_deg", "th3_deg", "d4_m")
    assert header[5] == "th1_dot_deg_s" and header[8] == "d4_dot_m_s"
    assert header[9] == "th1_ddot_deg_s2" and header[12] == "d4_ddot_m_s2"
    assert header[13:15] == ("th5_deg", "th6_deg") and header[15] == "quintic_th1_deg"
    assert data.shape == (STEPS + 1, len(io.CSV_COLUMNS))
    np.testing.assert_allclose(data[:, 0], np.linspace(0.0, 3.5, STEPS + 1), atol=1e-12)

    saved = io.read_plan(s["files"]["npz"])
    assert saved.us.shape == (STEPS, 4) and saved.xs.shape == (STEPS + 1, 12)
    np.testing.assert_array_equal(saved.q0, np.asarray(jaxdp.maneuver("B").q0))
    # The CSV holds the npz's numbers (SI there) in degrees and metres (written with repr).
    scale = np.array([180 / np.pi] * 3 + [1.0])
    np.testing.assert_allclose(data[:, 1:5], saved.xs[:, [0, 2, 4, 6]] * scale, rtol=1e-15)
    np.testing.assert_allclose(data[:, 5:9], saved.xs[:, [1, 3, 5, 7]] * scale, rtol=1e-15)
    np.testing.assert_allclose(data[:-1, 9:13], saved.us * scale, rtol=1e-15)
    np.testing.assert_array_equal(data[-1, 9:13], 0.0)
    np.testing.assert_allclose(data[:, 13:15], np.degrees(saved.xs[:, [8, 10]]), rtol=1e-15)
    np.testing.assert_allclose(data[:, 15:19], saved.quintic_xs[:, [0, 2, 4, 6]] * scale,
                               rtol=1e-15)
    assert data[0, 2] == pytest.approx(55.0) and data[-1, 4] == pytest.approx(1.5, abs=1e-6)
    assert saved.info["residual_sway_deg"] == s["residual_sway_deg"]
    assert saved.arrays["eval_xs"].shape == (saved.arrays["eval_t"].shape[0], 12)


def test_write_read_roundtrip(tmp_path):
    rng = np.random.default_rng(0)
    n = 5
    m = jaxdp.maneuver("C", tf=2.0)
    us, qus = rng.normal(size=(n, 4)), rng.normal(size=(n, 4))
    xs, qxs = rng.normal(size=(n + 1, 12)), rng.normal(size=(n + 1, 12))
    npz, csv = io.write_plan(tmp_path / "sub" / "p.npz", us, xs, m, qus, qxs, info={"a": 1})
    assert npz.endswith("p.npz") and csv.endswith("p.csv")
    back = io.read_plan(npz)
    for a, b in ((back.us, us), (back.xs, xs), (back.quintic_us, qus), (back.quintic_xs, qxs)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(back.sway0, np.asarray(m.sway0))
    assert float(back.tf) == 2.0 and back.info == {"a": 1} and back.arrays == {}
    np.testing.assert_allclose(back.t, np.linspace(0.0, 2.0, n + 1))
    _, data = io.read_csv(csv)
    np.testing.assert_array_equal(data, io.trajectory_table(back.t, xs, us, qxs, qus))
    with pytest.raises(ValueError, match="reserved"):
        io.write_plan(tmp_path / "q", us, xs, m, qus, qxs, arrays={"us": us})


def test_json_to_stdout_keeps_stdout_clean(planned, capsys):
    rc = cli.main(["plan", "--maneuver", "b", "--steps", str(STEPS), "--no-files", "--json", "-"])
    assert rc == 0
    cap = capsys.readouterr()
    s = json.loads(cap.out)  # nothing but the JSON on stdout
    for kind in ("quintic", "dp"):
        assert s["residual_sway_deg"][kind] == pytest.approx(planned[0]["residual_sway_deg"][kind])
    assert "residual sway th5 [deg]" in cap.err and "dp/quintic" in cap.err  # the table
    assert s["files"] == {"json": "-"}


def test_module_help(capsys):
    env = dict(os.environ, PYTHONPATH=ROOT, JAX_PLATFORMS="cpu")
    res = subprocess.run(
        [sys.executable, "-m", "jaxdp", "plan", "--help"], cwd=ROOT, env=env, capture_output=True,
        text=True, timeout=120,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "--maneuver" in res.stdout and "residual_sway_deg" in res.stdout
    assert cli.main(["--help"]) == 0
    assert "plan" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, names",
    [
        (["--maneuver", "D"], ["--maneuver", "D"]),
        ([], ["--maneuver"]),
        (["--maneuver", "B", "--tf", "0"], ["--tf", "> 0"]),
        (["--maneuver", "B", "--tf", "-2"], ["--tf", "> 0"]),
        (["--maneuver", "B", "--tf", "nan"], ["--tf", "nan"]),
        (["--maneuver", "B", "--steps", "1"], ["--steps", ">= 2"]),
        (["--maneuver", "B", "--steps", "2.5"], ["--steps"]),
        (["--maneuver", "B", "--penalty", "-1"], ["--penalty", "> 0"]),
        (["--maneuver", "B", "--passes", "0"], ["--passes", ">= 1"]),
        (["--maneuver", "B", "--method", "newton"], ["--method"]),
        (["--maneuver", "B", "--qf=0,100,0,1"], ["--qf", "th2", "range", "85"]),
        (["--maneuver", "B", "--q0=0,0,0,-0.5"], ["--q0", "d4", "range"]),
        (["--maneuver", "B", "--q0=0,nan,0,1"], ["--q0", "finite"]),
        (["--maneuver", "B", "--qf=1,2,3"], ["--qf", "4 comma-separated"]),
        (["--maneuver", "B", "--sway0=0,0,95,0"], ["--sway0", "th6", "90"]),
        (["--maneuver", "B", "--sway0=0,inf,0,0"], ["--sway0", "finite"]),
        (["--maneuver", "B", "--payload-range", "1500", "250"], ["--payload-range", "low <= high"]),
        (["--maneuver", "B", "--payload-range", "0", "250"], ["--payload-range", "> 0"]),
        (["--maneuver", "B", "--payload-range", "250", "nan"], ["--payload-range", "finite"]),
        (["--maneuver", "B", "--payload-range", "250", "1500", "--samples", "0"],
         ["--samples", ">= 1"]),
        (["--maneuver", "B", "--payload-range", "250", "1500", "--samples", "17"],
         ["--samples", "at most 16"]),
        (["--maneuver", "B", "--payload-range", "500", "500", "--robust-form", "sensitivity"],
         ["--robust-form", "LO < HI"]),
        (["--maneuver", "B", "--shaper", "zvd", "--shaper-timing", "same-tf"],
         ["--shaper-timing", "longer than the shaper"]),
        (["--maneuver", "B", "--shaper", "zvx"], ["--shaper"]),
        (["--maneuver", "B", "--within-limits", "--payload-range", "250", "1500", "--balance",
          "-1"], ["--balance", ">= 0"]),
        (["--maneuver", "B", "--balance", "2"], ["--balance", "needs --within-limits"]),
        (["--maneuver", "B", "--within-limits", "--balance", "2"],
         ["--balance", "needs --payload-range"]),
        (["--maneuver", "B", "--within-limits", "--payload-range", "250", "1500",
          "--robust-form", "sensitivity"], ["--robust-form", "samples form"]),
    ],
)
def test_bad_input(args, names, capsys, tmp_path):
    rc = cli.main(["plan", *args, "--out", str(tmp_path / "never")])
    cap = capsys.readouterr()
    assert rc == 2
    assert "error" in cap.err
    for name in names:
        assert name in cap.err, (name, cap.err)
    assert cap.out == ""
    assert not (tmp_path / "never").exists()


def test_no_subcommand(capsys):
    assert cli.main([]) == 2
    assert "COMMAND" in capsys.readouterr().err


def test_not_finite_plan_is_an_error(monkeypatch, capsys, tmp_path):
    def broken(m, params, config):
        n = config.steps
        nan = jnp.full((n, 4), jnp.nan)
        xs = jnp.zeros((n + 1, 12))
        one = jnp.ones((config.passes,))
        return jaxdp.Plan(nan, xs, nan, xs, m.tf / n, one, one, jnp.array(1), jnp.array(True),
                          jnp.array(False), jnp.array(True))  # fmt: skip

    monkeypatch.setattr(jaxdp.planning.planner, "plan", broken)
    out = tmp_path / "o"
    rc = cli.main(["plan", "--maneuver", "A", "--steps", "7", "--out", str(out), "--json", "-"])
    cap = capsys.readouterr()
    assert rc == 1
    assert "not finite" in cap.err and "maneuver A" in cap.err
    assert cap.out == "" and not out.exists()


def test_plotting_helpers(tmp_path):
    t = np.linspace(0.0, 9.5, 50)
    xs = np.zeros((50, 12))
    xs[:, 8] = np.sin(t)
    traj = jaxdp.metrics.Trajectory(t, xs)
    fig = plotting.plot_sway(None, {"a": traj, "b": traj}, tf=3.5, path=tmp_path / "s.png")
    assert len(fig.axes) == 2 and (tmp_path / "s.png").is_file()
    line = fig.axes[0].lines[0]
    np.testing.assert_allclose(line.get_ydata(), np.degrees(np.sin(t)))
    fig = plotting.plot_joints(t, {"a": xs}, tf=3.5, rates=True)
    assert len(fig.axes) == 4
    fig = plotting.plot_plan(t, {"a": xs}, tf=3.5, sway_t_end=9.5, joints_t_end=4.2)
    assert len(fig.axes) == 6 and fig.axes[2].get_xlim() == (0.0, 4.2)
    with pytest.raises(ValueError, match="shape"):
        plotting.plot_sway(t, {"a": xs[:10]})
    assert math.isclose(plotting.SWAY_LABELS[0][2], 180.0 / math.pi)


# --------------------------------------------------------------------------- evaluate


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    pytest.importorskip("mujoco")
    out = tmp_path_factory.mktemp("evaluate")
    # A subprocess, as a user runs it: the JSON on stdout must parse (no MuJoCo/MJX notices).
    proc = subprocess.run(
        [sys.executable, "-m", "jaxdp", "evaluate", "--maneuver", "B", "--steps", "120",
         "--out", str(out), "--json", "-"],
        capture_output=True, text=True, cwd=ROOT, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), out, proc.stderr


def test_evaluate_json_is_measured_in_the_simulator(evaluated):
    s, out, stderr = evaluated
    r = s["residual_sway_deg"]
    assert s["command"] == "evaluate" and s["sim"] == "mujoco"
    assert s["command_kind"] == "servo-aware" and s["hinge"] == "physical"
    # The simulator's quintic swings like the equations' (within a few percent) ...
    e = s["equations"]["residual_sway_deg"]
    np.testing.assert_allclose(r["quintic"], e["quintic"], rtol=0.05)
    # ... and the servo-aware command keeps the DP plan below 1 % of it in the simulator.
    assert all(d < 0.01 * q for d, q in zip(r["dp"], r["quintic"])), r
    assert s["ratio"] == pytest.approx([r["dp"][0] / r["quintic"][0], r["dp"][1] / r["quintic"][1]])
    assert s["diverged"] == {"quintic": False, "dp": False}
    assert "simulator: residual sway th5" in stderr  # the table went to stderr


def test_evaluate_writes_the_commanded_60hz_trajectory(evaluated):
    from jaxdp.simulator.command import read_command_csv

    s, out, _ = evaluated
    cmd = read_command_csv(s["files"]["command_csv"])
    np.testing.assert_allclose(np.diff(cmd.t), 1 / 60, rtol=1e-9)
    assert cmd.t[-1] >= s["tf_s"] + 6.0 - 1e-9
    np.testing.assert_allclose(cmd.q[-1], jaxdp.maneuver("B").qf, atol=1e-9)  # ends at the goal
    with np.load(s["files"]["npz"]) as z:
        assert z["x_dp"].shape == z["x_quintic"].shape == (z["t"].shape[0], 12)
        np.testing.assert_allclose(z["samples_q_dp"], cmd.q, atol=1e-12)
        late = z["t"] >= s["tf_s"]
        # The recorded sway (every 10 ms) is within the every-step residual.
        peak = np.degrees(np.abs(z["x_dp"][late][:, 8]).max())
        assert peak <= s["residual_sway_deg"]["dp"][0] + 1e-12
    for kind in ("csv", "png", "summary"):
        assert os.path.getsize(s["files"][kind]) > 0, kind


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--bandwidth", "0"], "--bandwidth must be"),
        (["--payload", "-5"], "--payload must be"),
        (["--tf", "0"], "--tf must be"),
        (["--controller", "mpc", "--sensor-noise", "-1"], "--sensor-noise must be"),
        (["--controller", "feedback", "--latency", "-1"], "--latency must be"),
        (["--shaper", "zvd"], "--shaper needs --controller"),
        (["--payload-range", "250", "1500"], "--payload-range needs --controller"),
        (["--controller", "mpc", "--command", "ilc"], "--command ilc needs"),
        (["--controller", "mpc", "--payload-range", "900", "300"], "--payload-range"),
    ],
)
def test_evaluate_bad_input_names_the_option(argv, match, capsys):
    rc = cli.main(["evaluate", "--maneuver", "B", "--no-files"] + argv)
    assert rc == 2
    assert match in capsys.readouterr().err


def test_evaluate_with_a_controller_on_an_unknown_payload(tmp_path):
    # The 495 kg plan on a 1500 kg crane, replanned at 60 Hz on the sway sensed in MuJoCo,
    # beside the quintic and ZVD shaping through the same command path (cubic between the
    # 60 Hz samples).
    pytest.importorskip("mujoco")
    proc = subprocess.run(
        [sys.executable, "-m", "jaxdp", "evaluate", "--maneuver", "B", "--steps", "80",
         "--controller", "mpc", "--payload-actual", "1500", "--shaper", "zvd",
         "--interpolation", "cubic", "--out", str(tmp_path), "--json", "-"],
        capture_output=True, text=True, cwd=ROOT, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    r = s["residual_sway_deg"]
    assert s["payload_mass_kg"] == 1500.0 and s["controller"]["kind"] == "mpc"
    assert s["interpolation"] == "cubic"
    assert s["controller"]["sensor_noise_deg"] == 0.1 and s["controller"]["latency_ticks"] == 1
    assert abs(s["controller"]["payload_estimate_kg"] - 1500.0) < 100.0
    assert max(r["dp"]) < 0.05 * max(r["quintic"]), r  # the open-loop plan leaves about 20 %
    assert s["shaper"]["kind"] == "zvd" and s["shaper"]["tf_s"] > s["tf_s"]
    assert max(s["shaper"]["residual_sway_deg"]) < max(r["quintic"])
    assert s["diverged"] == {"quintic": False, "dp": False, "shaper": False}
    assert os.path.getsize(s["files"]["npz"]) > 0
    # the verdict judges what the simulator measured, and the files carry the same verdict
    v = s["verdict"]
    assert v["simulated_residual_sway_ok"] is (max(r["dp"]) <= 0.5)
    assert v["ok"] is s["ok"] is (v["simulated_residual_sway_ok"] and v["feasible"]
                                  and v["terminal_error_ok"])
    assert not any(reason.startswith("residual sway th") for reason in v["reasons"])
    with np.load(s["files"]["npz"]) as z:
        assert json.loads(str(z["info"]))["verdict"] == v


def test_compile_cache_is_filled_then_reused(tmp_path):
    """The persistent compilation cache: the first run writes compiled programs (and the
    exported planner and check, `jaxdp.cli.compiled`) to JAXDP_CACHE_DIR, the second finds
    them all there (writes nothing new) and computes the same numbers; with
    --no-compile-cache nothing is written and the numbers are the plain jit's, the same."""
    cache = tmp_path / "cache"
    env = dict(os.environ, PYTHONPATH=ROOT, JAX_PLATFORMS="cpu", JAXDP_CACHE_DIR=str(cache))
    env.pop("JAXDP_NO_COMPILE_CACHE", None)
    argv = [sys.executable, "-m", "jaxdp", "plan", "--maneuver", "A", "--method", "lnt",
            "--steps", "20", "--no-files", "--json", "-"]

    def run(*extra, env=env):
        proc = subprocess.run(argv + list(extra), cwd=ROOT, env=env, capture_output=True,
                              text=True, timeout=300)
        # LNT at N = 20 leaves 0.68 deg on A: finite and written, not ok (exit 3)
        assert proc.returncode == 3, proc.stderr
        return json.loads(proc.stdout), proc.stderr

    first, err = run()
    assert "compiling" in err and str(cache) in err  # the one-line notice, on stderr
    entries = sorted(p.name for p in cache.iterdir())
    assert any(name.startswith("jaxdp-plan-") for name in entries)
    assert any(name.startswith("jaxdp-judge-") for name in entries)
    second, _ = run()
    assert sorted(p.name for p in cache.iterdir()) == entries  # every program came from it
    assert second["residual_sway_deg"] == first["residual_sway_deg"]
    off = tmp_path / "off"
    plain, _ = run("--no-compile-cache", env=dict(env, JAXDP_CACHE_DIR=str(off)))
    assert not off.exists()
    for key in ("residual_sway_deg", "peak_velocity", "terminal_joint_error"):
        for kind in ("quintic", "dp"):
            a, b = plain[key][kind], first[key][kind]
            a, b = (list(v.values()) if isinstance(v, dict) else v for v in (a, b))
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15, err_msg=key)


def test_robust_plan_is_the_library_plan_judged_across_the_range(tmp_path):
    out = tmp_path / "robust"
    rc = cli.main(["plan", "--maneuver", "B", "--steps", "40", "--payload-range", "250", "1500",
                   "--samples", "3", "--out", str(out), "--quiet"])
    assert rc == 3  # robustness at 3.5 s costs acceleration: written, but not ok
    s = json.loads((out / "summary.json").read_text())
    assert s["verdict"]["feasible"] is False and s["verdict"]["residual_sway_ok"] is True
    assert s["verdict"]["reasons"] and all(r.startswith("acceleration")
                                           for r in s["verdict"]["reasons"])
    r = s["robust"]
    assert r["payload_range_kg"] == [250.0, 1500.0] and r["samples"] == 3
    assert r["placement"] == "gauss" and r["form"] == "samples"
    assert r["payloads_kg"][0] == 250.0 and r["payloads_kg"][-1] == 1500.0
    assert set(np.round(r["sample_payloads_kg"], 9)) <= set(np.round(r["payloads_kg"], 9))
    # the plan is jaxdp.plan_robust's; its residual sway at each payload is the check's
    samples = jaxdp.parameter_range(count=3, m=(250.0, 1500.0))
    m = jaxdp.maneuver("B")
    expected = jaxdp.plan_robust(m, samples, jaxdp.PlannerConfig(steps=40))
    us = io.read_plan(str(out / "trajectory.npz")).us
    np.testing.assert_allclose(us, expected.us, rtol=1e-9, atol=1e-12)
    check = jaxdp.Check.with_step(1e-3, 3.5, 40)
    for i in (0, len(r["payloads_kg"]) // 2, -1):
        params = jaxdp.CraneParams()._replace(m=r["payloads_kg"][i])
        sway = np.degrees(jaxdp.resimulate(us, m, params, check)[0].residual_sway)
        np.testing.assert_allclose(r["residual_sway_deg"]["dp"][i], sway, rtol=1e-9)
    worst = max(max(v) for v in r["ratio"])
    assert r["worst_ratio"] == pytest.approx(worst)
    dp = r["residual_sway_deg"]["dp"]
    assert r["worst_residual_sway_deg"] == pytest.approx(max(map(max, dp)))


def test_tf_search_refuses_evaluating_robust_plans(capsys):
    rc = cli.main(["tf-search", "--maneuver", "B", "--payload-range", "250", "1500",
                   "--evaluate", "mujoco", "--no-files"])
    assert rc == 2
    assert "--evaluate" in capsys.readouterr().err


def test_shaper_baseline_is_judged_as_the_library_judges_it(tmp_path):
    from jaxdp.planning import shaping

    js = tmp_path / "shaped.json"
    rc = cli.main(["plan", "--maneuver", "B", "--steps", str(STEPS), "--shaper", "zv",
                   "--no-files", "--json", str(js), "--quiet"])
    assert rc == 0
    s = json.loads(js.read_text())
    b = s["shaper"]
    assert b["kind"] == "zv" and b["timing"] == "extended" and b["design_payload_kg"] == 495.0
    m = jaxdp.maneuver("B")
    modes = shaping.sway_modes(m.qf, jaxdp.CraneParams())
    us, tf = shaping.shaped_quintic(m, shaping.design("zv", modes), STEPS, "extended")
    assert b["tf_s"] == pytest.approx(tf) and b["tf_s"] == pytest.approx(3.5 + b["shaper_s"])
    check = jaxdp.Check.with_step(1e-3, tf, STEPS)
    sway = np.degrees(jaxdp.resimulate(us, m._replace(tf=tf), check=check)[0].residual_sway)
    np.testing.assert_allclose(b["residual_sway_deg"], sway, rtol=1e-9)
    q = s["residual_sway_deg"]["quintic"]
    assert b["ratio"] == pytest.approx([sway[0] / q[0], sway[1] / q[1]])
    assert max(b["limit_use"]["acceleration"].values()) < 1.0  # slower than the quintic
    assert b["feasible"] is True  # within the limits and the joint ranges
    # the joint ranges are the library's verdict on the shaped quintic (check_plan's)
    rep = jaxdp.check_plan(us, m._replace(tf=tf), check=check)
    np.testing.assert_allclose(list(b["joint_range"].values()), rep.joint_range, rtol=1e-9)
    assert max(b["joint_range"].values()) <= 0 and bool(rep.feasible)
    # its feasible includes them: a telescope range ending at 1.4 m, short of B's 1.5 m goal
    # (validation bypassed) leaves the shaped quintic within the actuator limits, not feasible
    from jaxdp.cli.plan import _shaper_block

    P = jaxdp.CraneParams()
    short = P._replace(joint_upper=P.joint_upper[:3] + (1.4,))
    shaped = dict(kind="zv", timing="extended", design_payload_kg=495.0, us=us, tf=tf,
                  shaper_seconds=b["shaper_s"])
    config = jaxdp.PlannerConfig(steps=STEPS)
    nb = _shaper_block(shaped, m, short, config, jaxdp.SafetyBounds(), q, None, None)
    assert nb["feasible"] is False
    for kind in ("velocity", "acceleration"):
        assert nb["limit_use"][kind] == pytest.approx(b["limit_use"][kind], rel=1e-9)
    rep = jaxdp.check_plan(us, m._replace(tf=tf), short, check=check)
    assert not bool(rep.feasible)
    np.testing.assert_allclose(list(nb["joint_range"].values()), rep.joint_range, rtol=1e-9)
    assert nb["joint_range"]["d4"] == pytest.approx(0.1 / 0.7, rel=1e-4)  # 1.5 m over 1.4 m


def test_plan_within_the_limits_for_a_payload_range():
    # One plan for 250-1500 kg at the paper's 3.5 s held within the limits, its samples balanced
    # once: the constrained planner's verdict agrees with the check's, the plan uses at most
    # the limits, and the weights moved toward the light end.
    proc = subprocess.run(
        [sys.executable, "-m", "jaxdp", "plan", "--maneuver", "B", "--steps", "60",
         "--payload-range", "250", "1500", "--placement", "lobatto", "--within-limits",
         "--no-files", "--json", "-"],
        capture_output=True, text=True, cwd=ROOT, timeout=600,
    )  # fmt: skip
    s = json.loads(proc.stdout)
    assert proc.returncode == (0 if s["ok"] else 3), proc.stderr
    w = s["within_limits"]
    assert w["feasible"] is s["feasible"] and w["balance_rounds"] == 1
    assert w["multiplier_updates"] == 20
    weights = np.asarray(w["sample_weights"])
    assert weights.shape == (5,) and np.isclose(weights.sum(), 1.0)
    assert weights[0] > 0.05 * 2  # Lobatto's end weight 0.05, moved to the worst-served end
    if w["feasible"]:
        use = s["feasibility"]["limit_use"]
        assert max(max(v.values()) for v in (use["velocity"]["dp"],
                                               use["acceleration"]["dp"])) <= 1.0 + 1e-9
    assert s["robust"]["worst_ratio"] < 0.05
