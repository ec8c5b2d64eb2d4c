"""One work-cycle move (`jaxdp.cycle.plan_cycle`) and its command (`jaxdp cycle`): maneuver B's
start and goal as payload points over the default site. The move's clearance and residual
sway are computed again here, apart from the module (`jaxdp.cycle.site.clearance` on the
plan's states, `jaxdp.check_plan` with 1 ms steps); the command's JSON and files agree with
the library's result; bad input is named by its flag with exit code 2, before any file."""

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp import cli, io, plotting, units
from jaxdp.cycle import path as PP
from jaxdp.cycle import site as S
from jaxdp.cycle.move import plan_cycle
from jaxdp.validation import SettingError

P = jaxdp.CraneParams()
SITE = S.default_site()
N = 100
# B's start (over the bunk, at the stakes' top height) and goal (over pile 0), rounded
PICK, DROP = (4.24, 0.0, 1.72), (4.13, 4.13, -0.2)
CLI_POINTS = ["--pick", *map(str, PICK), "--drop", *map(str, DROP)]


@pytest.fixture(scope="module")
def move():
    return plan_cycle(SITE, PICK, DROP, P, steps=N)


@pytest.fixture(scope="module")
def command(tmp_path_factory):
    """`jaxdp cycle` on the same move, its JSON summary and output folder."""
    out = tmp_path_factory.mktemp("cycle")
    rc = cli.main(["cycle", *CLI_POINTS, "--steps", str(N), "--out", str(out / "files"),
                   "--json", str(out / "result.json"), "--quiet"])
    return rc, json.loads((out / "result.json").read_text()), out


def _clearance_by_step(xs, site=SITE, params=P):
    return np.asarray(jax.vmap(lambda x: S.clearance(x, site, params))(jnp.asarray(xs)))


def test_the_move_keeps_its_clearance_and_damps_the_sway(move):
    plan = move.constrained.plan
    by_step = _clearance_by_step(plan.xs)  # on the plan's own states, apart from plan_cycle
    assert move.collision_free == bool(by_step.min() > 0)
    assert move.collision_free and move.feasible and move.ok and move.reasons == ()
    assert by_step.min() >= move.clearance - 1e-3  # the augmented Lagrangian's tolerance
    np.testing.assert_allclose(move.clearance_m[0], by_step, atol=1e-9)
    assert move.min_clearance_m == pytest.approx(float(by_step.min()), abs=1e-9)
    k = move.nearest.step
    assert by_step[k] == pytest.approx(by_step.min(), abs=1e-12)
    assert move.nearest.body in S.BODY_NAMES and move.nearest.obstacle in S.obstacle_names(SITE)
    assert move.nearest.t == pytest.approx(k * move.tf / N)
    # between the steps: the clearance on an independent fine rollout (0.5 ms RK4 steps over
    # [0, tf]) comes no nearer than the check's, and both stay near the steps' minimum
    fine_us = jnp.repeat(plan.us, 20, axis=0)
    fine_xs = jaxdp.simulate(plan.xs[0], fine_us, move.tf / N / 20, P)
    fine = _clearance_by_step(fine_xs)
    assert move.min_clearance_check_m <= by_step.min() + 1e-6
    assert fine.min() >= move.min_clearance_check_m - 1e-5
    assert move.min_clearance_check_m > move.clearance - 2e-3
    assert move.collision_free == bool(min(by_step.min(), fine.min()) > 0)
    # the residual sway by the library's check, 1 ms RK4 steps, 6 s held still after tf
    check = jaxdp.Check.with_step(1e-3, move.tf, N)
    report = jaxdp.check_plan(plan.us, move.maneuver, P, check=check)
    residual = float(np.degrees(np.max(report.residual_sway)))
    assert move.residual_sway_deg == pytest.approx(residual, rel=1e-6, abs=1e-9)
    assert residual < 0.01 and bool(report.ok)
    # within the limits themselves (the planner holds them its tol inside), from rest to rest
    assert np.all(np.abs(plan.us) <= np.asarray(P.acceleration_limit))
    assert np.all(np.abs(np.asarray(plan.xs)[:, 1:8:2]) <= np.asarray(P.velocity_limit))
    # the timed path alone, the plan's nominal, swings the payload by degrees at tf
    nominal = jaxdp.check_plan(jnp.asarray(move.timed.us), move.maneuver, P, check=check)
    assert float(np.degrees(np.max(nominal.residual_sway))) > 1.0
    np.testing.assert_array_equal(plan.nominal_us, move.timed.us)


def test_the_move_hangs_the_payload_at_the_pick_and_the_drop(move):
    for point, q in ((PICK, move.q_pick), (DROP, move.q_drop)):
        m = np.asarray(S.body_positions(PP.hanging_state(q), P))[2]
        np.testing.assert_allclose(m, point, atol=1e-9)
        assert PP.pose_clearance(q, SITE, P) >= PP.DEFAULT_MARGIN
        assert np.all(q > np.asarray(P.joint_lower)) and np.all(q < np.asarray(P.joint_upper))
    np.testing.assert_array_equal(move.path.via_points[0], move.q_pick)
    np.testing.assert_array_equal(move.path.via_points[-1], move.q_drop)
    xs = np.asarray(move.constrained.plan.xs)
    np.testing.assert_allclose(xs[0, 0:8:2], move.q_pick, atol=1e-12)
    np.testing.assert_allclose(xs[-1, 0:8:2], move.q_drop, atol=1e-3)
    assert move.tf == pytest.approx(move.timed.tf) and move.timed.us.shape == (N, 4)
    # of the clear poses, the pick and drop nearest each other at the velocity limits
    # (off the ends of the joint ranges)
    v, lo, hi = (np.asarray(a) for a in (P.velocity_limit, P.joint_lower, P.joint_upper))
    gap = np.max(np.abs(move.q_drop - move.q_pick) / v)
    for q in PP.hanging_poses(np.asarray(DROP), P):
        if PP.pose_clearance(q, SITE, P) >= PP.DEFAULT_MARGIN and np.all((q > lo) & (q < hi)):
            assert np.max(np.abs(q - move.q_pick) / v) >= gap - 1e-12


def test_a_drop_on_a_range_end_comes_out_ok():
    """A drop so far out that only the telescope fully out (d4 = 2.5 m, its range's upper end)
    hangs the payload there, from a pick with the telescope fully in (its lower end): the plan
    passes no range at all, reaching the drop to within 1e-6 of the half-span (the planner's
    hair inside an end its goal sits on; held at the end itself, its last state came out a
    few nm past it, the terminal penalty's error, and the move was not ok)."""
    move = plan_cycle(SITE, PICK, (6.36, 6.36, 0.0), P, steps=N)
    lo, hi = np.asarray(P.joint_lower), np.asarray(P.joint_upper)
    assert move.q_drop[3] == hi[3] and move.q_pick[3] == lo[3]
    assert move.ok and move.feasible and move.reasons == ()
    assert np.all(move.joint_range <= 0)
    d4 = np.asarray(move.constrained.plan.xs)[:, 6]
    assert np.all((d4 >= lo[3]) & (d4 <= hi[3]))
    assert 0 <= hi[3] - d4[-1] <= 1e-6 * (hi[3] - lo[3]) / 2 * (1 + 1e-3)
    check = jaxdp.Check.with_step(1e-3, move.tf, N)
    report = jaxdp.check_plan(move.constrained.plan.us, move.maneuver, P, check=check)
    assert bool(report.ok) and float(np.max(report.joint_range)) <= 0


def test_one_move_for_a_payload_range_keeps_every_payload_clear_and_still():
    """250-1500 kg, one input sequence, given 6 s (the path's shortest timing, 4.5 s, is too
    short for the range: the augmented Lagrangian does not reach the limits there)."""
    move = plan_cycle(SITE, PICK, DROP, P, payload_range=(250.0, 1500.0), steps=N, tf=6.0)
    assert move.samples.count == 5 and move.tf == 6.0
    assert move.payloads_kg[0] == 250.0 and move.payloads_kg[-1] == 1500.0
    assert set(np.round(move.samples.params.m, 9)) <= set(np.round(move.payloads_kg, 9))
    m, us = move.maneuver, move.constrained.plan.us
    check = jaxdp.Check.with_step(1e-3, move.tf, N)
    x0 = PP.hanging_state(m.q0)  # the pick at rest
    worst_clear, worst_sway = np.inf, 0.0
    for i, w in enumerate(move.payloads_kg):
        p = P._replace(m=float(w))
        xs = jaxdp.simulate(x0, us, move.tf / N, p)
        by_step = _clearance_by_step(xs, params=p)
        np.testing.assert_allclose(move.clearance_m[i], by_step, atol=1e-9)
        worst_clear = min(worst_clear, float(by_step.min()))
        sway = np.degrees(np.asarray(jaxdp.check_plan(us, m, p, check=check).residual_sway))
        np.testing.assert_allclose(move.residual_sway_by_payload_deg[i], sway, rtol=1e-6,
                                   atol=1e-9)
        worst_sway = max(worst_sway, float(sway.max()))
    assert move.min_clearance_m == pytest.approx(worst_clear, abs=1e-9)
    assert move.collision_free == (worst_clear > 0) and worst_clear >= 0.05 - 1e-3
    assert move.residual_sway_deg == pytest.approx(worst_sway, rel=1e-6)
    assert worst_sway < 0.1 and move.feasible and move.ok


def test_bad_settings_are_named_before_any_planning():
    cases = [
        (dict(pick=(1.0, 2.0)), "pick", "3 finite numbers"),
        (dict(drop=(1.0, float("nan"), 0.0)), "drop", "3 finite numbers"),
        (dict(payload_range=(1500.0, 250.0)), "payload_range", "low <= high"),
        (dict(payload_range=(0.0, 250.0)), "payload_range", "0 < low"),
        (dict(payload_range=(500.0, 500.0)), "payload_range", "low < high"),
        (dict(clearance=-0.1), "clearance", ">= 0"),
        (dict(steps=1), "steps", ">= 2"),
        (dict(tf=0.0), "tf", "> 0"),
        (dict(path_tol=0.0), "path_tol", "> 0"),
        (dict(path_tol=-0.01), "path_tol", "> 0"),
        (dict(path_tol=float("nan")), "path_tol", "finite number"),
        (dict(waypoint_tol=0.0), "waypoint_tol", "> 0"),
        (dict(pick=(20.0, 0.0, 0.0)), "pick", "out of the crane's reach"),
        (dict(drop=(4.2, 4.3, -1.3)), "drop", "inside pile_0"),  # in the pile
    ]
    for change, name, words in cases:
        kwargs = dict(pick=PICK, drop=DROP, steps=N) | change
        with pytest.raises(SettingError) as e:
            plan_cycle(SITE, kwargs.pop("pick"), kwargs.pop("drop"), P, **kwargs)
        assert e.value.name == name and e.value.message.startswith(name), e.value.message
        assert words in e.value.message, e.value.message


def _caged(site, point):
    """`site` with a closed box of six walls (as piles) around the payload hanging at
    `point` (the boom tip 1.05 m above it, the grapple between)."""
    p = np.asarray(point, float)
    lo, hi = p - 0.95, p + np.array([0.0, 0.0, P.l1 + P.l2]) + 0.95
    c, half, t = (lo + hi) / 2, (hi - lo) / 2, 0.15
    centers, sizes = [], []
    for axis in range(3):
        for sign in (-1, 1):
            ce, hs = c.copy(), half + 2 * t
            ce[axis] += sign * (half[axis] + t)
            hs[axis] = t
            centers.append(ce)
            sizes.append(hs)
    piles = S.Box(np.concatenate([site.piles.center, centers]),
                  np.concatenate([site.piles.half_size, sizes]),
                  np.concatenate([site.piles.yaw, np.zeros(6)]))
    return site._replace(piles=piles)


def test_a_caged_pick_has_no_path():
    site = _caged(SITE, PICK)
    with pytest.raises(PP.NoPathError, match="max_iterations = 40"):
        plan_cycle(site, PICK, DROP, P, steps=N,
                   path_config=PP.PathConfig(max_iterations=40))


def test_command_json_and_files_agree_with_the_library(move, command):
    rc, s, out = command
    assert rc == 0
    for key in ("ok", "verdict", "collision_free", "min_clearance_m", "clearance_m", "nearest",
                "tf_s", "residual_sway_deg", "residual_sway_by_payload_deg", "payloads_kg",
                "feasible", "max_violation", "limit_use", "plan_seconds", "path_seconds",
                "pick", "drop", "pick_pose", "drop_pose", "path", "timed_path", "steps",
                "site", "limits", "device", "files"):
        assert key in s, key
    assert s["ok"] is True and s["verdict"]["ok"] is True and s["verdict"]["reasons"] == []
    assert s["collision_free"] is move.collision_free and s["feasible"] is move.feasible
    assert s["min_clearance_m"] == pytest.approx(move.min_clearance_m, abs=1e-9)
    assert s["tf_s"] == pytest.approx(move.tf) and s["steps"] == N
    assert s["residual_sway_deg"] == pytest.approx(move.residual_sway_deg, rel=1e-6, abs=1e-9)
    assert s["residual_sway_deg"] <= s["limits"]["residual_sway_deg"] == 0.5
    assert s["pick"] == {"x_m": 4.24, "y_m": 0.0, "z_m": 1.72}
    assert s["pick_pose"] == pytest.approx(units.joint_dict(move.q_pick))
    assert s["drop_pose"] == pytest.approx(units.joint_dict(move.q_drop))
    assert s["nearest"]["obstacle"] == move.nearest.obstacle and s["site"] == "default"
    assert len(s["path"]["via_points"]) == len(move.path.via_points)
    assert s["plan_seconds"] > 0 and s["payload_range_kg"] is None
    assert s["verdict"]["within_joint_ranges"] is True
    assert s["joint_range"] == pytest.approx(dict(zip(("th1", "th2", "th3", "d4"),
                                                      move.joint_range.tolist())))
    assert s["path_deviation"] == pytest.approx(move.path_deviation, abs=1e-12)
    assert s["path_following"] is None and s["waypoints"] is None
    files = s["files"]
    for kind in ("npz", "csv", "png", "summary"):
        assert os.path.isfile(files[kind]), kind
    with open(files["png"], "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    saved = io.read_plan(files["npz"])
    np.testing.assert_allclose(saved.us, move.constrained.plan.us, rtol=0, atol=1e-12)
    np.testing.assert_allclose(saved.quintic_us, move.timed.us)  # the nominal: the timed path
    np.testing.assert_allclose(saved.arrays["via_points"], move.path.via_points)
    np.testing.assert_allclose(saved.arrays["clearance_m"], move.clearance_m, atol=1e-9)
    bodies = saved.arrays["bodies"]
    assert bodies.shape == (N + 1, 3, 3)
    np.testing.assert_allclose(bodies[0, 2], PICK, atol=1e-9)
    assert saved.info["min_clearance_m"] == s["min_clearance_m"]
    header, data = io.read_csv(files["csv"])
    assert header == io.CSV_COLUMNS and data.shape == (N + 1, len(io.CSV_COLUMNS))
    assert json.loads(open(files["summary"]).read())["min_clearance_m"] == s["min_clearance_m"]


def test_command_again_on_its_folder_with_json_on_stdout(command, capsys):
    _, first, out = command
    rc = cli.main(["cycle", *CLI_POINTS, "--steps", str(N), "--out", str(out / "files"),
                   "--json", "-"])
    cap = capsys.readouterr()
    assert rc == 0
    s = json.loads(cap.out)  # nothing else on stdout
    assert s["min_clearance_m"] == first["min_clearance_m"] and s["tf_s"] == first["tf_s"]
    assert "jaxdp cycle: planning the global path" in cap.err  # progress and table on stderr
    assert "verdict: ok" in cap.err and cap.err.count("compiled programs are kept") <= 1


def _site_file(tmp_path, text, name="site.json"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    "argv, names",
    [
        (["--pick", "20", "0", "0", "--drop", *map(str, DROP)], ["--pick", "out of the crane"]),
        (["--pick", *map(str, PICK), "--drop", "4.2", "4.3", "-1.3"],
         ["--drop", "inside pile_0"]),
        (["--pick", "nan", "0", "1", "--drop", *map(str, DROP)], ["--pick", "finite"]),
        (["--pick", *map(str, PICK)], ["--drop", "required"]),
        (CLI_POINTS + ["--payload-range", "1500", "250"], ["--payload-range", "low <= high"]),
        (CLI_POINTS + ["--payload-range", "0", "250"], ["--payload-range", "0 < low"]),
        (CLI_POINTS + ["--payload-range", "500", "500"], ["--payload-range", "low < high"]),
        (CLI_POINTS + ["--clearance", "-0.1"], ["--clearance", ">= 0"]),
        (CLI_POINTS + ["--steps", "1"], ["--steps", ">= 2"]),
        (CLI_POINTS + ["--tf", "0"], ["--tf", "> 0"]),
        (CLI_POINTS + ["--tf", "nan"], ["--tf", "nan"]),
        (CLI_POINTS + ["--path-tol", "0"], ["--path-tol must be a finite number > 0"]),
        (CLI_POINTS + ["--path-tol", "nan"], ["--path-tol", "nan"]),
        (CLI_POINTS + ["--waypoint-tol", "-1"], ["--waypoint-tol", "> 0"]),
        (CLI_POINTS + ["--seed", "-1"], ["--seed", ">= 0"]),
        (CLI_POINTS + ["--threshold", "0"], ["--threshold", "> 0"]),
        (CLI_POINTS + ["--site", "{missing}"], ["--site", "cannot be read"]),
        (CLI_POINTS + ["--site", "{not json}"], ["--site", "not valid JSON"]),
        (CLI_POINTS + ["--site", "{bad field}"], ["--site", "piles.half_size", "> 0"]),
    ],
)
def test_bad_input_exits_2_naming_the_flag(argv, names, capsys, tmp_path):
    site = S.site_to_dict(SITE)
    site["piles"]["half_size"][1][0] = -0.5
    files = {"{missing}": str(tmp_path / "none.json"),
             "{not json}": _site_file(tmp_path, "{ground_z: -1.7", "a.json"),
             "{bad field}": _site_file(tmp_path, json.dumps(site), "b.json")}
    argv = [files.get(a, a) for a in argv]
    rc = cli.main(["cycle", *argv, "--out", str(tmp_path / "never")])
    cap = capsys.readouterr()
    assert rc == 2
    assert "error" in cap.err
    for name in names:
        assert name in cap.err, (name, cap.err)
    assert cap.out == "" and not (tmp_path / "never").exists()


def test_a_caged_pick_exits_2_saying_there_is_no_path(capsys, tmp_path):
    site = _site_file(tmp_path, S.site_to_json(_caged(SITE, PICK)))
    rc = cli.main(["cycle", *CLI_POINTS, "--site", site, "--steps", "100",
                   "--out", str(tmp_path / "never"), "--quiet"])
    cap = capsys.readouterr()
    assert rc == 2
    assert "jaxdp: error: no path from --pick to --drop" in cap.err, cap.err
    assert not (tmp_path / "never").exists()


def test_another_commands_folder_is_refused(capsys, tmp_path):
    (tmp_path / "trajectory.npz").write_bytes(b"")  # a jaxdp plan folder
    rc = cli.main(["cycle", *CLI_POINTS, "--out", str(tmp_path)])
    assert rc == 2 and "--out" in capsys.readouterr().err


def test_plot_cycle_draws_the_site_and_the_move(tmp_path):
    t = np.linspace(0.0, 1.0, 20)
    payload = np.stack([4.0 + 0 * t, 4.0 * t, 1.0 - t], axis=-1)
    bodies = np.stack([payload + [0, 0, 1.05], payload + [0, 0, 0.9], payload], axis=1)
    fig = plotting.plot_cycle(SITE, {"": bodies, "1500 kg": bodies + 0.1}, payload[::5],
                              tmp_path / "c.png", title="move")
    assert len(fig.axes) == 1 and (tmp_path / "c.png").is_file()
    with pytest.raises(ValueError, match=r"\(T, 3, 3\)"):
        plotting.plot_cycle(SITE, {"bad": payload})


def test_the_waypoint_timed_move_passes_the_paths_via_points(move):
    timed = plan_cycle(SITE, PICK, DROP, P, steps=N, waypoint_tol=0.01)
    k = timed.timed.via_index[1:-1]
    assert len(k) >= 1 and timed.ok
    q = np.asarray(timed.constrained.plan.xs)[k][:, [0, 2, 4, 6]]
    err = np.abs(q - timed.path.via_points[1:-1]).max()
    assert err <= 0.01 * (1 + 2e-3) and timed.waypoint_error == pytest.approx(err, abs=1e-12)
    # free of them, the plan leaves the via-points by more than the tolerance
    free = np.asarray(move.constrained.plan.xs)[k][:, [0, 2, 4, 6]]
    assert np.abs(free - move.path.via_points[1:-1]).max() > 0.02
    assert np.isnan(move.waypoint_error)


def _deviation(xs, vertices):
    """The largest distance of the states' joints from the polyline, each segment sampled at
    20001 points (a NumPy brute force, apart from `path_distance`)."""
    q = np.asarray(xs)[:, [0, 2, 4, 6]]
    t = np.linspace(0.0, 1.0, 20001)[:, None]
    points = np.concatenate([a + t * (b - a) for a, b in zip(vertices[:-1], vertices[1:])])
    return float(np.sqrt(((q[:, None] - points[None]) ** 2).sum(-1).min(1)).max())


def test_the_move_keeps_within_its_joint_ranges(move):
    xs = np.asarray(move.constrained.plan.xs)
    lo, hi = np.asarray(P.joint_lower), np.asarray(P.joint_upper)
    q = xs[:, [0, 2, 4, 6]]
    g = np.maximum((q.max(0) - hi), (lo - q.min(0))) / ((hi - lo) / 2)
    # between the steps the joints come at most a_max h^2 / 8 past their extremes at the steps
    np.testing.assert_allclose(move.joint_range, g, atol=np.max(P.acceleration_limit)
                               * (move.tf / N) ** 2 / 8)
    assert np.all(move.joint_range < 0)


def test_the_path_following_move_keeps_to_the_path(move, capsys, tmp_path):
    """Within 0.03 [rad, m] of the global path at every step, where the default plan leaves it
    by 0.14; the sway damped and the clearance kept all the same. The command's JSON reports
    the deviation."""
    assert move.path_deviation > 0.1
    assert move.path_deviation == pytest.approx(_deviation(move.constrained.plan.xs,
                                                           move.path.via_points), abs=1e-6)
    tol = 0.03
    following = plan_cycle(SITE, PICK, DROP, P, steps=N, path_tol=tol)
    assert following.ok and following.feasible and following.reasons == ()
    assert following.path_tol == tol
    deviation = _deviation(following.constrained.plan.xs, following.path.via_points)
    assert deviation <= tol  # planned at 1 - 1e-3 of it, so within tol itself
    assert following.path_deviation == pytest.approx(deviation, abs=1e-6)
    assert following.path_deviation > 0.9 * tol  # the corridor binds
    assert following.residual_sway_deg < 0.01 and following.min_clearance_m >= 0.05 - 1e-3
    assert following.tf == move.tf  # the same timed path: only the plan about it differs
    rc = cli.main(["cycle", *CLI_POINTS, "--steps", str(N), "--path-tol", str(tol),
                   "--no-files", "--json", "-", "--quiet"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["ok"] is True
    assert s["path_following"] == {"tol": tol, "max_deviation": pytest.approx(
        following.path_deviation, abs=1e-12)}
    assert s["path_deviation"] == s["path_following"]["max_deviation"]
