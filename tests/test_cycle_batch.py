"""Many work-cycle moves (`jaxdp.cycle.random_cycles`, `jaxdp.cycle.plan_cycles`) and
`jaxdp sweep --cycles`: the draw is reproducible and on the site (picks on top of a pile, drops
in the load space, checked against the Site's fields), each case is `plan_cycle`'s move, the
constrained plan and the judgement compile once for the batch, a case out of reach is a
recorded failure while the others are planned, a batch interrupted in either stage resumes
from its chunks to the batch never interrupted, damaged or foreign chunk files are named and
computed again, the MuJoCo evaluation is simulate_on_site of each plan, the command's files
and JSON agree with the library, an interrupted command resumes to the same table, other
settings on its folder and bad flags exit 2 naming them; with path_tol (--path-tol) each case
is plan_cycle's path-following move, with waypoint_tol (--waypoint-tol) each case is planned
from plan_cycle's waypoint-timed settings, each case's path_deviation is plan_cycle's (in the
command's table and summary too), and a bad tolerance is refused before any work."""

import csv
import json
import math
import os

import numpy as np
import pytest

import jaxdp
from jaxdp import batching, cli, validation
from jaxdp.cli import sweep_cycles as SC
from jaxdp.cycle import batch as CB
from jaxdp.cycle import move as CM
from jaxdp.cycle import site as S
from jaxdp.cycle.path import DEFAULT_MARGIN
from jaxdp.planning import constrained as PC
from jaxdp.simulator import simulate_on_site

P = jaxdp.CraneParams()
SITE = S.default_site()
N = 60
SEED = 1  # its first two cases are within reach and clear
FAR = (12.0, 0.0, 0.0)  # beyond the crane's reach (9.1 m from the column)


@pytest.fixture(scope="module")
def cases():
    good = CB.random_cycles(2, SEED, SITE)
    pick = np.concatenate([good.pick[:1], [FAR], good.pick[1:]])
    drop = np.concatenate([good.drop[:1], good.drop[:1], good.drop[1:]])
    return CB.CycleCases(pick, drop)


@pytest.fixture(scope="module")
def planned(cases):
    """The batch, with how many programs its constrained plan and judgement compiled."""
    before = (PC._plan_constrained_jit._cache_size(), CM._judge_jit._cache_size())
    batch = CB.plan_cycles(cases, SITE, P, steps=N)
    after = (PC._plan_constrained_jit._cache_size(), CM._judge_jit._cache_size())
    return batch, np.subtract(after, before)


def test_random_cycles_are_reproducible_and_on_the_site():
    a, b = CB.random_cycles(12, 3, SITE), CB.random_cycles(12, 3, SITE)
    np.testing.assert_array_equal(a.pick, b.pick)
    np.testing.assert_array_equal(a.drop, b.drop)
    assert not np.array_equal(a.pick, CB.random_cycles(12, 4, SITE).pick)
    first = CB.random_cycles(5, 3, SITE)  # case i is the same whatever n
    np.testing.assert_array_equal(first.pick, a.pick[:5])
    # every pick on top of a pile (in its top face, the payload PICK_HEIGHT above it)
    c, h, yaw = (np.asarray(v) for v in SITE.piles)
    on = []
    for p in a.pick:
        d = p[None, :2] - c[:, :2]
        local = np.stack([np.cos(yaw) * d[:, 0] + np.sin(yaw) * d[:, 1],
                          -np.sin(yaw) * d[:, 0] + np.cos(yaw) * d[:, 1]], axis=-1)
        inside = np.all(np.abs(local) <= h[:, :2], axis=-1)
        assert inside.sum() == 1
        k = int(np.argmax(inside))
        assert p[2] == pytest.approx(c[k, 2] + h[k, 2] + CB.PICK_HEIGHT)
        on.append(k)
    assert set(on) == {0, 1}  # both piles drawn
    # every drop in the load space: between the stakes, above the floor, under the stakes' top
    ls = SITE.load_space
    x, y, z = a.drop.T
    assert np.all((x >= np.min(ls.stake_x)) & (x <= np.max(ls.stake_x)))
    r = S.BodyRadii().payload
    assert np.all(np.abs(y) <= ls.half_width - ls.stake_radius - r - DEFAULT_MARGIN)
    assert np.all(z >= ls.floor_z + CB.DROP_HEIGHT)
    assert np.all(z <= ls.floor_z + CB.LOAD_FILL * ls.stake_height + CB.DROP_HEIGHT)


def test_each_case_is_plan_cycles_move_and_compiles_once(cases, planned):
    batch, compiled = planned
    assert compiled[0] <= 1 and compiled[1] <= 1  # one program each for the whole batch
    check = jaxdp.Check.with_step(1e-3, float(np.nanmax(batch.tf)), N)
    for i in (0, 2):
        move = CM.plan_cycle(SITE, cases.pick[i], cases.drop[i], P, steps=N, check=check)
        assert batch.ok[i] == move.ok and batch.feasible[i] == move.feasible
        assert batch.collision_free[i] == move.collision_free
        for name in ("min_clearance_m", "tf", "residual_sway_deg", "path_deviation"):
            assert getattr(batch, name)[i] == pytest.approx(getattr(move, name), rel=1e-9,
                                                            abs=1e-12), name
        assert batch.reason[i] == ("" if move.ok else CB.failure_reason(move))
        assert move.path_tol is None and batch.path_deviation[i] > 0  # measured without a tube
    # the same moves with each one's own check (1 ms steps for its tf) agree closely
    own = CM.plan_cycle(SITE, cases.pick[0], cases.drop[0], P, steps=N)
    assert batch.residual_sway_deg[0] == pytest.approx(own.residual_sway_deg, rel=1e-3,
                                                       abs=1e-6)
    assert batch.min_clearance_m[0] == pytest.approx(own.min_clearance_m, abs=1e-9)


def test_a_case_out_of_reach_is_recorded_and_the_others_planned(planned):
    batch, _ = planned
    assert batch.reason[1] == "out of reach" and "out of the crane's reach" in batch.detail[1]
    assert not batch.ok[1] and np.isnan(batch.tf[1]) and np.isnan(batch.plan_seconds[1])
    assert np.isnan(batch.path_deviation[1])  # no plan: NaN, as its other figures
    assert np.all(np.isfinite(batch.tf[[0, 2]])) and np.all(batch.finite[[0, 2]])
    s = batch.summary
    assert s["n"] == 3 and s["planned"] == 2 and s["failure_reasons"]["out of reach"] == 1
    assert s["ok"] == int(batch.ok.sum()) and s["failures"] == 3 - s["ok"]
    assert 1 in s["failed_cases"]
    finite = batch.finite
    assert s["all_tf_s"]["worst"] == pytest.approx(batch.tf[finite].max())
    assert s["all_min_clearance_m"]["worst"] == pytest.approx(batch.min_clearance_m[finite].min())
    assert s["all_residual_sway_deg"]["p50"] == pytest.approx(
        np.median(batch.residual_sway_deg[finite]))
    assert s["all_path_deviation"]["worst"] == pytest.approx(batch.path_deviation[finite].max())
    if s["ok"]:
        assert s["ok_residual_sway_deg"]["worst"] == pytest.approx(
            batch.residual_sway_deg[batch.ok].max())
    assert sum(s["failure_reasons"].values()) == s["failures"]


#: A --cycles sweep of two cases, one a chunk, executed in MuJoCo (the plain command).
COMMAND = ["sweep", "--cycles", "2", "--seed", str(SEED), "--steps", str(N), "--chunk-size",
           "1", "--evaluate", "mujoco", "--command", "plain", "--no-progress", "--quiet"]

#: cycles.csv's columns that are no wall time.
KEPT_COLUMNS = [c for c in SC.COLUMNS + SC.SIM_COLUMNS if not c.endswith("seconds")]


@pytest.fixture(scope="module")
def command_run(tmp_path_factory):
    """The sweep's folder and its JSON summary."""
    out = tmp_path_factory.mktemp("sweep") / "cycles"
    js = out.parent / "s.json"
    assert cli.main(COMMAND + ["--out", str(out), "--json", str(js)]) == 0
    return out, json.loads(js.read_text())


def _table(out):
    with open(out / "cycles.csv") as f:
        return [{k: r[k] for k in KEPT_COLUMNS} for r in csv.DictReader(f)]


def test_the_command_writes_its_files_and_agrees_with_the_library(command_run, capsys):
    out, s = command_run
    assert json.loads((out / "summary.json").read_text()) == s
    assert s["command"] == "sweep" and s["kind"] == "cycles" and s["n"] == 2
    assert s["settings"]["evaluate"] == "mujoco" and s["settings"]["command"] == "plain"
    assert s["chunks"] == {"size": 1, "count": 2, "kept_paths": 0, "kept_plans": 0,
                           "rejected": []}
    lib = CB.plan_cycles(CB.random_cycles(2, SEED, SITE), SITE, P, steps=N,
                         path_config=jaxdp.cycle.PathConfig(seed=SEED))
    assert s["ok"] == lib.summary["ok"] and s["failure_reasons"] == lib.summary["failure_reasons"]
    for key in ("all_tf_s", "all_min_clearance_m", "all_residual_sway_deg"):
        for k in ("p50", "worst"):
            assert s[key][k] == pytest.approx(lib.summary[key][k], rel=1e-9), key
    assert s["all_path_deviation"]["worst"] == pytest.approx(
        lib.summary["all_path_deviation"]["worst"], rel=1e-9)
    with np.load(out / "cycles.npz") as z:
        np.testing.assert_allclose(z["tf"], lib.tf, rtol=1e-12)
        np.testing.assert_allclose(z["path_deviation"], lib.path_deviation, rtol=1e-9)
        np.testing.assert_array_equal(z["pick"], lib.cases.pick)
        sim = {k: z[k] for k in z.files if k.startswith("sim_")}
    rows = list(csv.DictReader(open(out / "cycles.csv")))
    assert len(rows) == 2 and float(rows[1]["tf_s"]) == pytest.approx(lib.tf[1])
    assert [float(r["path_deviation"]) for r in rows] == pytest.approx(list(lib.path_deviation),
                                                                       rel=1e-9)
    assert tuple(rows[0]) == SC.COLUMNS + SC.SIM_COLUMNS
    assert s["sim_evaluated"] == int(sim["sim_evaluated"].sum()) == 2
    assert s["sim_collision_free"] == int(sim["sim_collision_free"].sum())
    for i, r in enumerate(rows):
        assert int(r["sim_contact_steps"]) == sim["sim_contact_steps"][i]
        assert float(r["sim_min_clearance_m"]) == sim["sim_min_clearance_m"][i]
        assert float(r["sim_residual_sway_deg"]) == sim["sim_residual_sway_deg"][i]
    assert s["sim_residual_sway_deg"]["worst"] == sim["sim_residual_sway_deg"].max()
    assert capsys.readouterr().out == ""


def test_the_command_resumes_an_interrupted_sweep_and_refuses_other_settings(
        command_run, tmp_path, capsys, monkeypatch):
    """Interrupted in its second chunk's plan (exit 130, the first chunk kept), the same
    command resumes to the table of the sweep never interrupted; a rerun on a finished folder
    reads everything back; other settings on it are refused, exit 2."""
    done, s = command_run
    out = tmp_path / "cycles"
    plans = CB._plans

    def interrupted(cases, routes, index, *a):
        if index.start == 1:
            raise KeyboardInterrupt
        return plans(cases, routes, index, *a)

    monkeypatch.setattr(CB, "_plans", interrupted)
    assert cli.main(COMMAND + ["--out", str(out)]) == 130
    assert "interrupted: the chunks finished are kept in" in capsys.readouterr().err
    monkeypatch.setattr(CB, "_plans", plans)
    assert os.listdir(out / SC.CHUNK_FOLDER / "plans") == ["chunk_000000.npz"]
    js = tmp_path / "r.json"
    assert cli.main(COMMAND + ["--out", str(out), "--json", str(js)]) == 0
    r = json.loads(js.read_text())
    assert r["chunks"]["kept_paths"] == 2 and r["chunks"]["kept_plans"] == 1
    assert _table(out) == _table(done)
    assert cli.main(COMMAND + ["--out", str(done), "--json", str(js)]) == 0
    assert json.loads(js.read_text())["chunks"]["kept_plans"] == 2
    assert _table(done) == _table(out)
    capsys.readouterr()
    other = [a if a != str(N) else str(N + 1) for a in COMMAND]
    assert cli.main(other + ["--out", str(done)]) == 2
    err = capsys.readouterr().err
    assert f"{done / SC.CHUNK_FOLDER} holds a sweep with other settings (steps differ" in err


@pytest.mark.parametrize("argv, flag", [
    (["--cycles", "0"], "--cycles"),
    (["--cycles", "2", "--clearance", "-1"], "--clearance"),
    (["--cycles", "2", "--steps", "1"], "--steps"),
    (["--cycles", "2", "--payload-range", "900", "300"], "--payload-range"),
    (["--cycles", "2", "--method", "lnt"], "--method"),
    (["--cycles", "2", "--tf-range", "3", "6"], "--tf-range"),  # its default, still refused
    (["--n", "2", "--site", "x.json"], "--site"),
    (["--cycles", "2", "--evaluate", "mjx"], "--evaluate"),
    (["--cycles", "2", "--command", "plain"], "--command"),
    (["--cycles", "2", "--chunk-size", "auto"], "--chunk-size"),
    (["--cycles", "2", "--chunk-size", "0"], "--chunk-size"),
    (["--cycles", "2", "--site", "/nonexistent/site.json"], "--site"),
    (["--cycles", "2", "--path-tol", "0"], "--path-tol"),
    (["--n", "2", "--path-tol", "0.05"], "--path-tol"),
    (["--cycles", "2", "--waypoint-tol", "0"], "--waypoint-tol"),
    (["--cycles", "2", "--waypoint-tol", "nan"], "--waypoint-tol"),
    (["--n", "2", "--waypoint-tol", "0.01"], "--waypoint-tol"),
])
def test_bad_flags_exit_2_naming_the_flag(argv, flag, tmp_path, capsys):
    rc = cli.main(["sweep", *argv, "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and f"jaxdp: error: {flag}" in err, err
    assert not (tmp_path / "o").exists()


def test_cycles_and_n_are_exclusive(capsys):
    assert cli.main(["sweep", "--cycles", "2", "--n", "2"]) == 2
    assert "not allowed with argument" in capsys.readouterr().err


#: The per-case results a resumed batch must reproduce exactly (all but the wall times).
RESULTS = ("ok", "finite", "collision_free", "feasible", "min_clearance_m", "tf",
           "residual_sway_deg", "path_deviation", "reason", "detail")


def _stop_at(case):
    """A progress callback that interrupts the batch when it reports case `case` of the
    paths' and plans' 2 n cases (1-based), as Ctrl-C would."""

    def tell(done, total, text):
        if done == case:
            raise KeyboardInterrupt

    return tell


def test_an_interrupted_batch_resumes_to_the_uninterrupted_one(cases, planned, tmp_path):
    """Killed in the paths' stage, then in the plans' stage, then run to the end on the same
    folder, one case a chunk: the batch of one chunk without a folder, exactly, and the
    chunks written before each interruption read back, not computed again; the judgement
    keeps its one compiled check (the longest tf of every case's path)."""
    full, _ = planned
    folder = tmp_path / "chunks"
    kw = dict(steps=N, chunk_size=1, folder=folder)
    with pytest.raises(KeyboardInterrupt):  # during the third case's path
        CB.plan_cycles(cases, SITE, P, progress=_stop_at(3), **kw)
    assert sorted(os.listdir(folder / "paths")) == ["chunk_000000.npz", "chunk_000001.npz"]
    with pytest.raises(KeyboardInterrupt):  # during the third case's plan
        CB.plan_cycles(cases, SITE, P, progress=_stop_at(6), **kw)
    assert len(os.listdir(folder / "plans")) == 2
    judged = CM._judge_jit._cache_size()
    seen = []
    batch = CB.plan_cycles(cases, SITE, P, progress=lambda d, t, text: seen.append(d), **kw)
    assert seen == [6]  # only the last plan computed
    assert CM._judge_jit._cache_size() == judged
    chunks = batch.summary.pop("chunks")
    assert chunks == {"size": 1, "count": 3, "kept_paths": 3, "kept_plans": 2, "rejected": []}
    for name in RESULTS:
        np.testing.assert_array_equal(getattr(batch, name), getattr(full, name), err_msg=name)
    np.testing.assert_array_equal(batch.cases.pick, full.cases.pick)
    for key in ("n", "ok", "failure_reasons", "all_tf_s", "all_min_clearance_m",
                "all_residual_sway_deg"):
        assert batch.summary[key] == full.summary[key], key


def test_damaged_or_foreign_chunks_are_named_and_computed_again(cases, planned, tmp_path,
                                                                 capsys):
    """A chunk file cut short and one written by a run of other settings are named in a
    warning, not used, and computed again to the same batch; bad settings are refused by
    name."""
    full, _ = planned
    folder = tmp_path / "chunks"
    kw = dict(steps=N, chunk_size=2, folder=folder)
    CB.plan_cycles(cases, SITE, P, **kw)
    plans = folder / "plans"
    damaged = plans / "chunk_000000.npz"
    damaged.write_bytes(damaged.read_bytes()[:200])
    other = batching.ChunkStore(str(plans), run_id="0123456789abcdef")
    other.write(1, 2, 3, {k: np.asarray(getattr(full, k))[2:] for k in RESULTS})
    capsys.readouterr()
    batch = CB.plan_cycles(cases, SITE, P, **kw)
    err = capsys.readouterr().err
    assert f"{damaged}: unreadable" in err
    assert f"{plans / 'chunk_000001.npz'}: belongs to another run" in err
    assert batch.summary["chunks"]["rejected"] == ["plans/chunk_000000.npz",
                                                   "plans/chunk_000001.npz"]
    assert batch.summary["chunks"]["kept_paths"] == 2
    for name in RESULTS:
        np.testing.assert_array_equal(getattr(batch, name), getattr(full, name), err_msg=name)
    with pytest.raises(validation.SettingError, match="chunk_size"):
        CB.plan_cycles(cases, SITE, P, steps=N, chunk_size=0)
    with pytest.raises(validation.SettingError, match="evaluate"):
        CB.plan_cycles(cases, SITE, P, steps=N, evaluate="mjx")


def test_the_mujoco_evaluation_is_simulate_on_site_of_each_plan(cases, planned):
    """evaluate="mujoco": case 0's columns are simulate_on_site's report of case 0's plan
    (plan_cycle with the batch's check, then simulate_on_site called directly); the case out
    of reach is not run; the summary counts and ranks the runs."""
    full, _ = planned
    batch = CB.plan_cycles(cases, SITE, P, steps=N, evaluate="mujoco", command="plain")
    for name in RESULTS:  # the plans are those of the batch without the simulator
        np.testing.assert_array_equal(getattr(batch, name), getattr(full, name), err_msg=name)
    sim = batch.simulation
    check = jaxdp.Check.with_step(1e-3, float(np.nanmax(batch.tf)), N)
    move = CM.plan_cycle(SITE, cases.pick[0], cases.drop[0], P, steps=N, check=check)
    report = simulate_on_site(np.asarray(move.constrained.plan.us), move.maneuver, SITE, P,
                              command="plain").report
    assert sim.evaluated[0] and sim.contact_steps[0] == report.contact_steps
    assert sim.collision_free[0] == report.collision_free
    assert sim.diverged[0] == report.diverged and sim.nearest[0] == "/".join(report.nearest)
    assert sim.min_clearance_m[0] == pytest.approx(report.min_clearance_m, rel=0, abs=1e-12)
    assert sim.residual_sway_deg[0] == pytest.approx(
        np.degrees(report.residual_sway).max(), rel=1e-12)
    assert not sim.evaluated[1] and sim.contact_steps[1] == -1
    assert np.isnan(sim.min_clearance_m[1]) and sim.nearest[1] == ""
    s = batch.summary
    ran = sim.evaluated
    assert s["sim_evaluated"] == 2 and s["sim_collision_free"] == int(sim.collision_free.sum())
    assert s["sim_min_clearance_m"]["worst"] == pytest.approx(sim.min_clearance_m[ran].min())
    assert s["sim_residual_sway_deg"]["worst"] == pytest.approx(
        sim.residual_sway_deg[ran].max())
    assert s["sim_residual_sway_deg"]["p50"] == pytest.approx(
        np.median(sim.residual_sway_deg[ran]))


#: The path-following variant's tolerance (tests/test_cycle_move.py's): it binds on both of
#: the command's cases, whose plans stray 0.07-0.08 [rad, m] from their paths without it.
PATH_TOL = 0.03

#: The command's two cases with --path-tol, in one chunk, not executed in MuJoCo.
FOLLOWING = ["sweep", "--cycles", "2", "--seed", str(SEED), "--steps", str(N), "--path-tol",
             str(PATH_TOL), "--no-progress", "--quiet"]


@pytest.fixture(scope="module")
def following():
    """The command's two cases (and its paths' seed) planned with path_tol."""
    return CB.plan_cycles(CB.random_cycles(2, SEED, SITE), SITE, P, steps=N, path_tol=PATH_TOL,
                          path_config=jaxdp.cycle.PathConfig(seed=SEED))


def test_path_following_cases_are_plan_cycles_moves_with_path_tol(following):
    """Case i of plan_cycles(path_tol=) is plan_cycle(path_tol=) of its points with the
    batch's check: the same verdict, and tf, clearance and residual sway to float64's
    rounding; each plan keeps within the tolerance of its path."""
    check = jaxdp.Check.with_step(1e-3, float(np.nanmax(following.tf)), N)
    cases = following.cases
    for i in range(2):
        move = CM.plan_cycle(SITE, cases.pick[i], cases.drop[i], P, steps=N, check=check,
                             path_tol=PATH_TOL, path_config=jaxdp.cycle.PathConfig(seed=SEED))
        assert move.path_tol == PATH_TOL and move.path_deviation <= PATH_TOL
        assert following.path_deviation[i] <= PATH_TOL
        for name in ("ok", "finite", "collision_free", "feasible"):
            assert getattr(following, name)[i] == getattr(move, name), name
        for name in ("min_clearance_m", "tf", "residual_sway_deg", "path_deviation"):
            assert getattr(following, name)[i] == pytest.approx(getattr(move, name), rel=1e-9,
                                                                abs=1e-12), name
        assert following.reason[i] == CB.failure_reason(move)
        assert following.detail[i] == "; ".join(move.reasons)


def test_the_command_follows_the_paths_and_refuses_another_path_tol(following, command_run,
                                                                    tmp_path, capsys):
    """--path-tol: the command's table is the library's batch with path_tol, which differs from
    the sweep without it (the same cases, paths and tf; the tube binds); its folder refuses
    the same sweep without --path-tol or with another, and the folder of a sweep without it
    refuses --path-tol, exit 2 naming path_tol_m."""
    done, plain = command_run
    out, js = tmp_path / "following", tmp_path / "f.json"
    assert cli.main(FOLLOWING + ["--out", str(out), "--json", str(js)]) == 0
    s = json.loads(js.read_text())
    assert s["settings"]["path_tol_m"] == PATH_TOL and plain["settings"]["path_tol_m"] is None
    assert s["settings"]["waypoint_tol_m"] is None
    table = SC.format_cycles_table(s)
    assert f"path-following within {PATH_TOL:g} [rad, m]" in table, table
    assert "path deviation [rad, m]" in table and "via-points within" not in table
    assert "via-points within 0.01 [rad, m]" in SC.format_cycles_table(
        {**s, "settings": {**s["settings"], "waypoint_tol_m": 0.01}})
    assert s["ok"] == following.summary["ok"]
    with np.load(out / "cycles.npz") as z, np.load(done / "cycles.npz") as free:
        np.testing.assert_array_equal(z["ok"], following.ok)
        for name in ("tf", "min_clearance_m", "residual_sway_deg", "path_deviation"):
            np.testing.assert_allclose(z[name], getattr(following, name), rtol=1e-9,
                                       err_msg=name)
        assert np.all(z["path_deviation"] <= PATH_TOL) and np.all(
            free["path_deviation"] > 2 * PATH_TOL)
        np.testing.assert_array_equal(z["tf"], free["tf"])
        assert np.all(np.abs(z["min_clearance_m"] - free["min_clearance_m"]) > 1e-3)
    capsys.readouterr()
    without = [a for a in FOLLOWING if a not in ("--path-tol", str(PATH_TOL))]
    other = [a if a != str(PATH_TOL) else "0.05" for a in FOLLOWING]
    for argv, folder in ((without, out), (other, out),
                         (COMMAND + ["--path-tol", str(PATH_TOL)], done)):
        assert cli.main(argv + ["--out", str(folder)]) == 2
        err = capsys.readouterr().err
        assert f"{folder / SC.CHUNK_FOLDER} holds a sweep with other settings (" in err, err
        assert "path_tol_m" in err.split("differ")[0], err


@pytest.mark.parametrize("name", ["path_tol", "waypoint_tol"])
@pytest.mark.parametrize("tol", [0.0, -0.01, float("nan")])
def test_a_bad_tolerance_is_refused_before_any_work(name, tol, tmp_path):
    folder = tmp_path / "chunks"
    with pytest.raises(validation.SettingError) as e:
        CB.plan_cycles(CB.random_cycles(2, SEED, SITE), SITE, P, steps=N, folder=folder,
                       **{name: tol})
    assert e.value.name == name
    assert e.value.message.startswith(f"{name} must be a finite number > 0, got "), e.value
    assert not folder.exists()


#: The waypoint-timed variant's tolerance (tests/test_cycle_move.py's).
WAYPOINT_TOL = 0.01


class _Planned(Exception):
    """Raised by `_recorder` in place of a move's constrained plan."""


def _recorder(seen):
    """A stand-in for `_plan_route` that records the settings, route and check it is given,
    then raises `_Planned`: the waypoint-timed plan compiles a program of its own (some 40 s
    on 2 cores), and plan_cycle's waypoint-timed move is tested in tests/test_cycle_move.py."""

    def record(site, pick, drop, params, s, route, check, say, start):
        seen.append((s, route, check))
        raise _Planned

    return record


def test_waypoint_tol_reaches_each_case_as_plan_cycles(monkeypatch):
    """plan_cycles(waypoint_tol=, path_tol=) plans each case from the settings and route
    plan_cycle plans the same move from (one rule: `move._settings`), the batch's check aside;
    the tolerance is part of the run's identity."""
    seen = []
    monkeypatch.setattr(CB, "_plan_route", _recorder(seen))
    monkeypatch.setattr(CM, "_plan_route", _recorder(seen))
    cases = CB.random_cycles(1, SEED, SITE)
    kw = dict(steps=N, waypoint_tol=WAYPOINT_TOL, path_tol=PATH_TOL)
    with pytest.raises(_Planned):
        CB.plan_cycles(cases, SITE, P, **kw)
    check = seen[0][2]
    with pytest.raises(_Planned):
        CM.plan_cycle(SITE, cases.pick[0], cases.drop[0], P, check=check, **kw)
    (batch, route, _), (move, own_route, own_check) = seen
    assert batch.waypoint_tol == WAYPOINT_TOL and batch.path_tol == PATH_TOL
    assert batch == move._replace(check=None) and own_check is check
    for a, b in zip(route[:2], own_route[:2]):  # the poses
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(route[2].via_points, own_route[2].via_points)
    np.testing.assert_array_equal(route[3].us, own_route[3].us)  # the timed path
    plain = CM._settings(SITE, P, None, 5, 0.05, N, None, jaxdp.cycle.PathConfig(),
                         jaxdp.ALConfig(), jaxdp.SafetyBounds(), None)
    ids = {CB._fingerprint(plain._replace(**tols)) for tols in (
        {}, {"waypoint_tol": WAYPOINT_TOL}, {"waypoint_tol": 0.02}, {"path_tol": WAYPOINT_TOL})}
    assert len(ids) == 4


def test_each_case_keeps_its_via_point_error(monkeypatch):
    """plan_cycles(waypoint_tol=) keeps each move's waypoint_error beside its other figures
    (the moves stand-ins carrying known errors: the waypoint-timed plan itself is tested in
    tests/test_cycle_move.py), and its summary takes their statistics; without waypoint_tol
    the errors are NaN and the summary has no such key."""
    given = []

    def move(site, pick, drop, params, s, route, check, say, start):
        blank = dict.fromkeys(CM.CycleMove._fields)
        return CM.CycleMove(**{**blank, **dict(
            ok=True, finite=True, collision_free=True, feasible=True, min_clearance_m=0.1,
            tf=5.0, residual_sway_deg=1e-3, path_deviation=0.05,
            waypoint_error=(given.append(0.001 * (len(given) + 4)) or given[-1])
            if s.waypoint_tol is not None else math.nan,
            plan_seconds=0.1, reasons=())})

    monkeypatch.setattr(CB, "_plan_route", move)
    cases = CB.random_cycles(3, SEED, SITE)
    batch = CB.plan_cycles(cases, SITE, P, steps=N, waypoint_tol=WAYPOINT_TOL)
    planned = np.isfinite(batch.plan_seconds)
    assert planned.sum() == len(given) >= 2
    np.testing.assert_array_equal(batch.waypoint_error[planned], given)
    assert np.isnan(batch.waypoint_error[~planned]).all()
    assert batch.summary["all_waypoint_error"]["worst"] == max(given)
    assert batch.summary["ok_waypoint_error"]["p50"] == pytest.approx(np.median(given))
    plain = CB.plan_cycles(cases, SITE, P, steps=N)
    assert np.isnan(plain.waypoint_error).all() and "all_waypoint_error" not in plain.summary


def test_the_command_hands_waypoint_tol_to_every_move(tmp_path, monkeypatch, capsys):
    """--waypoint-tol: recorded in the sweep's settings (waypoint_tol_m) and given to each
    move's plan; the folder of a sweep with it refuses the same sweep without it or with
    another, exit 2 naming waypoint_tol_m, before any work."""
    seen = []
    monkeypatch.setattr(CB, "_plan_route", _recorder(seen))
    out = tmp_path / "waypoints"
    argv = ["sweep", "--cycles", "1", "--seed", str(SEED), "--steps", str(N), "--no-progress",
            "--quiet", "--out", str(out)]
    with pytest.raises(_Planned):
        cli.main(argv + ["--waypoint-tol", str(WAYPOINT_TOL)])
    assert seen[0][0].waypoint_tol == WAYPOINT_TOL and seen[0][0].path_tol is None
    meta = json.loads((out / SC.CHUNK_FOLDER / "meta.json").read_text())
    assert meta["settings"]["waypoint_tol_m"] == WAYPOINT_TOL
    assert "path_tol_m" not in meta["settings"]
    capsys.readouterr()
    for extra in ([], ["--waypoint-tol", "0.02"]):
        assert cli.main(argv + extra) == 2
        err = capsys.readouterr().err
        assert "holds a sweep with other settings (" in err and "waypoint_tol_m" in err, err
    assert len(seen) == 1
