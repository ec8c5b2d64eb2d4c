"""Many work-cycle moves (`jaxdp.cycle.random_cycles`, `jaxdp.cycle.plan_cycles`) and
`jaxdp sweep --cycles`: the draw is reproducible and on the site (picks on top of a pile, drops
in the load space, checked against the Site's fields), each case is `plan_cycle`'s move, the
constrained plan and the judgement compile once for the batch, a case out of reach is a
recorded failure while the others are planned, the command's files and JSON agree with the
library, and bad flags exit 2 naming the flag."""

import csv
import json

import numpy as np
import pytest

import jaxdp
from jaxdp import cli
from jaxdp.cycle import batch as CB
from jaxdp.cycle import move as CM
from jaxdp.cycle import site as S
from jaxdp.cycle.path import DEFAULT_MARGIN
from jaxdp.planning import constrained as PC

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
        for name in ("min_clearance_m", "tf", "residual_sway_deg"):
            assert getattr(batch, name)[i] == pytest.approx(getattr(move, name), rel=1e-9,
                                                            abs=1e-12), name
        assert batch.reason[i] == ("" if move.ok else CB._first_reason(move))
    # the same moves with each one's own check (1 ms steps for its tf) agree closely
    own = CM.plan_cycle(SITE, cases.pick[0], cases.drop[0], P, steps=N)
    assert batch.residual_sway_deg[0] == pytest.approx(own.residual_sway_deg, rel=1e-3,
                                                       abs=1e-6)
    assert batch.min_clearance_m[0] == pytest.approx(own.min_clearance_m, abs=1e-9)


def test_a_case_out_of_reach_is_recorded_and_the_others_planned(planned):
    batch, _ = planned
    assert batch.reason[1] == "out of reach" and "out of the crane's reach" in batch.detail[1]
    assert not batch.ok[1] and np.isnan(batch.tf[1]) and np.isnan(batch.plan_seconds[1])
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
    if s["ok"]:
        assert s["ok_residual_sway_deg"]["worst"] == pytest.approx(
            batch.residual_sway_deg[batch.ok].max())
    assert sum(s["failure_reasons"].values()) == s["failures"]


def test_the_command_writes_its_files_and_agrees_with_the_library(tmp_path, capsys):
    out = tmp_path / "cycles"
    rc = cli.main(["sweep", "--cycles", "2", "--seed", str(SEED), "--steps", str(N), "--out",
                   str(out), "--json", str(tmp_path / "s.json"), "--no-progress", "--quiet"])
    assert rc == 0
    s = json.loads((tmp_path / "s.json").read_text())
    assert json.loads((out / "summary.json").read_text()) == s
    assert s["command"] == "sweep" and s["kind"] == "cycles" and s["n"] == 2
    lib = CB.plan_cycles(CB.random_cycles(2, SEED, SITE), SITE, P, steps=N,
                         path_config=jaxdp.cycle.PathConfig(seed=SEED))
    assert s["ok"] == lib.summary["ok"] and s["failure_reasons"] == lib.summary["failure_reasons"]
    for key in ("all_tf_s", "all_min_clearance_m", "all_residual_sway_deg"):
        for k in ("p50", "worst"):
            assert s[key][k] == pytest.approx(lib.summary[key][k], rel=1e-9), key
    with np.load(out / "cycles.npz") as z:
        np.testing.assert_allclose(z["tf"], lib.tf, rtol=1e-12)
        np.testing.assert_array_equal(z["pick"], lib.cases.pick)
    rows = list(csv.DictReader(open(out / "cycles.csv")))
    assert len(rows) == 2 and float(rows[1]["tf_s"]) == pytest.approx(lib.tf[1])
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize("argv, flag", [
    (["--cycles", "0"], "--cycles"),
    (["--cycles", "2", "--clearance", "-1"], "--clearance"),
    (["--cycles", "2", "--steps", "1"], "--steps"),
    (["--cycles", "2", "--payload-range", "900", "300"], "--payload-range"),
    (["--cycles", "2", "--method", "lnt"], "--method"),
    (["--cycles", "2", "--tf-range", "3", "6"], "--tf-range"),  # its default, still refused
    (["--n", "2", "--site", "x.json"], "--site"),
    (["--cycles", "2", "--site", "/nonexistent/site.json"], "--site"),
])
def test_bad_flags_exit_2_naming_the_flag(argv, flag, tmp_path, capsys):
    rc = cli.main(["sweep", *argv, "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and f"jaxdp: error: {flag}" in err, err
    assert not (tmp_path / "o").exists()


def test_cycles_and_n_are_exclusive(capsys):
    assert cli.main(["sweep", "--cycles", "2", "--n", "2"]) == 2
    assert "not allowed with argument" in capsys.readouterr().err
