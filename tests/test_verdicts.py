"""Verdicts that say what is true of the result: converged, valid, feasible, ok, the joint
ranges in `jaxdp plan`'s verdict, `LimitReport` and the batch status, and the statistics over
every case."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp import cli
from jaxdp.cli.plan import format_table
from jaxdp.fleet import STATUS, BatchResult, Scenarios, summarize
from jaxdp.fleet.batch import case_status, chunk_planner
from jaxdp.limits import CONSTRAINT_NAMES, SafetyBounds, joint_extremes, joint_range_reasons
from jaxdp.model.validity import physically_valid, validate_params, violations

jax.config.update("jax_enable_x64", True)

A, B, C = (jaxdp.maneuver(k) for k in "ABC")
P = jaxdp.CraneParams()
ITER = jaxdp.PlannerConfig(steps=40).validate()
plan_iter = jax.jit(lambda m, p: jaxdp.plan(m, p, ITER))


def test_a_loop_that_stalls_on_garbage_is_not_converged():
    # N = 2: every trial step is worse than the quintic (cost 3.7e48): the loop stops at once,
    # and that is not convergence; the verdict on the result is not ok either.
    config = jaxdp.PlannerConfig(steps=2)
    p = jaxdp.plan(A, config=config)
    assert int(p.iterations) == 1 and not bool(p.converged)
    assert float(p.cost[-1]) > 1e40 and float(p.terminal_error[-1]) > 1e20
    rep = jaxdp.check_plan(p.us, A, check=jaxdp.Check(substeps=200))
    assert not bool(rep.ok)
    assert rep.constraints[CONSTRAINT_NAMES.index("terminal error")] > 0


def test_a_loop_that_stops_at_a_stationary_point_is_converged():
    p = plan_iter(B, P)
    cost = np.asarray(p.cost)
    n = int(p.iterations)
    assert bool(p.converged) and n < ITER.passes
    # it stopped because a full Gauss-Newton step is predicted to gain at most tol: the last
    # pass's cost change is within tol of the cost
    assert abs(cost[n - 1] - cost[n - 2]) <= ITER.tol * cost[n - 1]
    # ... and more passes do not lower it beyond tol
    more = jaxdp.plan(B, config=ITER._replace(passes=16, tol=0.0))
    assert float(more.cost[-1]) >= cost[n - 1] * (1 - ITER.tol)


def test_one_pass_is_not_called_converged_when_the_cost_was_still_falling():
    # the iterated method cut off after one pass (tol 1e-4): cost fell by ~99.99 %, so not
    # converged; LNT is one exact LQ solve (True by definition); LCSI's passes still change
    # the cost by tens of per cent on C (it oscillates), so not converged.
    short = jaxdp.plan(C, config=ITER._replace(passes=1))
    assert int(short.iterations) == 1 and not bool(short.converged)
    lnt = jaxdp.plan(C, config=jaxdp.PlannerConfig(steps=40, method="lnt"))
    assert bool(lnt.converged)
    lcsi = jaxdp.plan(C, config=jaxdp.PlannerConfig(steps=40, method="lcsi"))
    c = np.asarray(lcsi.cost)
    assert abs(c[-1] - c[-2]) > 1e-2 * c[-1] and not bool(lcsi.converged)


def test_feasible_is_the_limits_and_ok_every_tolerance():
    p = plan_iter(B, P)
    check = jaxdp.Check.with_step(1e-3, 3.5, ITER.steps)
    rep = jaxdp.check_plan(p.us, B, check=check)
    assert bool(rep.feasible) and bool(rep.ok)
    # a tolerance below the plan's residual sway: still feasible, not ok
    tight = SafetyBounds(residual_sway_deg=float(np.degrees(np.max(rep.residual_sway))) / 2)
    r2 = jaxdp.check_plan(p.us, B, bounds=tight, check=check)
    assert bool(r2.feasible) and not bool(r2.ok)
    # a slew limit below the plan's peak: neither
    slow = P._replace(velocity_limit=(0.5 * float(rep.peak_velocity[0]),) + P.velocity_limit[1:])
    r3 = jaxdp.check_plan(p.us, B, slow, check=check)
    assert not bool(r3.feasible) and not bool(r3.ok)


def test_joint_range_reasons_name_the_joint_and_how_far_past_its_range():
    # joint_range_use's entries are fractions of each range's half-span: the lift's is 65 deg
    use = np.array([-0.5, 0.01, 0.0, np.nan])
    assert joint_range_reasons(use, P) == ("joint range th2 exceeded by 0.65 deg",
                                           "joint range d4 not finite")
    narrow = P._replace(joint_lower=P.joint_lower[:3] + (0.5,))  # the telescope 0.5-2.5 m
    assert joint_range_reasons(np.array([0.0, -1.0, -0.2, 0.02]), narrow) == (
        "joint range d4 exceeded by 0.02 m",)
    assert joint_range_reasons(np.zeros(4), P) == ()  # on a range's end is within it


#: B's goal pose with the telescope fully in (d4 = 0, its range's end) and maneuver C's sway
#: (Table III) to damp in place: the DP plan pulls the telescope about 1 cm past its end.
AT_THE_END = ["--maneuver", "C", "--q0=45,35,-93,0", "--qf=45,35,-93,0"]


def _plan_command(argv, capsys):
    """`jaxdp plan` at ITER's N, its exit code and JSON summary."""
    rc = cli.main(["plan", *argv, "--steps", str(ITER.steps), "--no-files", "--json", "-",
                   "--quiet"])
    return rc, json.loads(capsys.readouterr().out)


def test_jaxdp_plan_fails_a_plan_that_leaves_a_joint_range(capsys):
    """Within the actuator limits and every tolerance, the plan whose telescope passes its end
    is neither feasible nor ok (exit 3), its reason naming d4 and how far past it went over
    [0, tf]: the library plan's exact least extension (joint_extremes); the quintic, standing
    on the end, is within. The paper's A, B and C stay ok."""
    rc, s = _plan_command(AT_THE_END, capsys)
    v = s["verdict"]
    assert rc == 3 and s["ok"] is False and v["ok"] is False
    assert v["within_joint_ranges"] is False and v["feasible"] is False
    assert s["feasible"] is False and s["feasibility"]["dp"] is False
    assert s["feasibility"]["ok"]["dp"] is False
    assert v["finite"] and v["residual_sway_ok"] and v["sway_ok"] and v["terminal_error_ok"]
    q = jnp.asarray(np.r_[np.radians([45.0, 35.0, -93.0]), 0.0])
    p = jaxdp.plan(jaxdp.Maneuver(q, q, jnp.asarray(3.5), C.sway0), P,
                   jaxdp.PlannerConfig(steps=ITER.steps))
    past = -float(joint_extremes(p.xs, p.us, p.h)[0][3])  # below d4's lower end, 0 m
    assert past > 5e-3
    half = (P.joint_upper[3] - P.joint_lower[3]) / 2
    assert s["feasibility"]["joint_range"]["dp"]["d4"] == pytest.approx(past / half, rel=1e-6)
    assert v["reasons"] == s["feasibility"]["violated"]["dp"] == [
        f"joint range d4 exceeded by {past:.3g} m"]
    assert all(g <= 0 for g in s["feasibility"]["joint_range"]["quintic"].values())
    assert s["feasibility"]["quintic"] is True
    table = format_table(s)
    assert "verdict: NOT ok (joint range d4 exceeded by" in table
    assert "limits, dp: NOT feasible (joint range d4 exceeded by" in table
    for name in "ABC":
        rc, s = _plan_command(["--maneuver", name], capsys)
        assert rc == 0 and s["ok"] is True and s["verdict"]["within_joint_ranges"] is True, name
        assert s["verdict"]["reasons"] == [] and s["feasible"] is True, name
        assert max(s["feasibility"]["joint_range"]["dp"].values()) <= 0, name


def _stack(*ms):
    return jax.tree.map(lambda *v: jnp.stack([jnp.asarray(x, float) for x in v]), *ms)


def test_unphysical_cases_are_flagged_under_vmap_without_touching_the_others():
    bad_tf = B._replace(tf=jnp.asarray(-1.0))
    telescope = B._replace(qf=B.qf.at[3].set(10.0))  # 10 m: outside 0 .. 2.5 m
    sway = C._replace(sway0=C.sway0.at[0].set(np.pi / 2))  # th5 at 90 deg
    ms = _stack(B, bad_tf, telescope, sway)
    cfg = jaxdp.PlannerConfig(steps=40, method="lnt")
    out = jax.vmap(lambda m: jaxdp.plan(m, P, cfg))(ms)
    assert out.valid.tolist() == [True, False, False, False]
    alone = jaxdp.plan(B, P, cfg)
    np.testing.assert_allclose(out.us[0], alone.us, rtol=1e-12)
    # a payload of -495 kg, traced
    neg = jax.vmap(lambda w: jaxdp.plan(B, P._replace(m=w), cfg).valid)(jnp.array([495., -495.]))
    assert neg.tolist() == [True, False]
    # each rule's mask names what is wrong
    v = jax.vmap(lambda m: violations(m, P))(ms)
    assert v["tf"].tolist() == [False, True, False, False]
    assert v["qf"].tolist() == [False, False, True, False]
    assert v["sway0"].tolist() == [False, False, False, True]
    assert bool(physically_valid(B, P))
    for field, value in (("m", 0.0), ("l2", -0.8), ("b5", -1.0), ("g", np.nan),
                         ("hinge_coupling", 2.0)):
        assert not bool(physically_valid(B, P._replace(**{field: value}))), field


def test_concrete_unphysical_input_is_an_error_naming_it():
    with pytest.raises(ValueError, match=r"params\.m must be finite and > 0, got -495"):
        jaxdp.plan(B, P._replace(m=-495.0))
    with pytest.raises(ValueError, match=r"params\.b6 must be finite and >= 0"):
        validate_params(P._replace(b6=-1.0))
    with pytest.raises(ValueError, match=r"params\.l1 .*\(case 1\)"):
        validate_params(P._replace(l1=np.array([0.25, 0.0])))
    with pytest.raises(ValueError, match="tf must be > 0"):
        jaxdp.plan(B._replace(tf=jnp.asarray(-1.0)))
    with pytest.raises(ValueError, match=r"qf\[d4\] = 10 m is outside"):
        jaxdp.plan(B._replace(qf=B.qf.at[3].set(10.0)))


def test_case_status_takes_the_first_reason():
    g_ok = -np.ones(13)
    t, f = jnp.array(True), jnp.array(False)

    def status(valid=t, plan_finite=t, sim_finite=t, joint_range=-np.ones(4), **bumps):
        g = g_ok.copy()
        for name, value in bumps.items():
            g[CONSTRAINT_NAMES.index(name.replace("_", " "))] = value
        return int(case_status(valid, plan_finite, sim_finite, jnp.asarray(g),
                               jnp.asarray(joint_range)))

    assert status() == 0
    assert STATUS[status(valid=f, plan_finite=f)] == "invalid input"
    assert STATUS[status(plan_finite=f, sim_finite=f)] == "plan not finite"
    assert STATUS[status(sim_finite=f)] == "simulation not finite"
    assert STATUS[status(**{"velocity_th1": np.nan})] == "simulation not finite"
    assert STATUS[status(residual_sway_th6=0.1, terminal_error=1.0)] == \
        "residual sway above tolerance"
    assert STATUS[status(terminal_error=1.0, acceleration_d4=3.0)] == "goal missed"
    assert STATUS[status(acceleration_d4=3.0, sway_th5=1.0)] == "limits exceeded"
    assert STATUS[status(sway_th5=1.0, joint_range=[-1, -1, -1, 0.01])] == "sway above max_sway"
    assert STATUS[status(joint_range=[-1, -1, -1, 0.01])] == "joint range exceeded"
    assert status(joint_range=[-1, 0.0, -1, -1]) == 0  # on a range's end is within it
    assert STATUS[status(joint_range=[-1, np.nan, -1, -1])] == "simulation not finite"


#: `AT_THE_END`'s maneuver: B's goal pose with the telescope fully in, C's sway to damp.
END_POSE = jnp.asarray(np.r_[np.radians([45.0, 35.0, -93.0]), 0.0])
AT_THE_END_M = jaxdp.Maneuver(END_POSE, END_POSE, jnp.asarray(3.5), C.sway0)


@pytest.fixture(scope="module")
def judged():
    """Five cases judged by the batch path, validation bypassed (as under jit): B, B with tf
    too short for its residual sway tolerance (LNT), an unphysical tf, a telescope goal out of
    range, and `AT_THE_END_M`, whose plan pulls the telescope past its end."""
    ms = _stack(B, B._replace(tf=jnp.asarray(1.2)), B._replace(tf=jnp.asarray(-1.0)),
                B._replace(qf=B.qf.at[3].set(10.0)), AT_THE_END_M)
    cfg = jaxdp.PlannerConfig(steps=40, method="lnt")
    check = jaxdp.Check.with_step(0.02, 3.5, cfg.steps)
    run = chunk_planner(cfg, P, check)
    out = jax.tree.map(np.asarray, run(Scenarios(ms, jnp.full(5, 495.0))))
    return BatchResult.from_arrays(out), out


def test_the_batch_status_judges_the_result(judged):
    r, out = judged
    assert [STATUS[int(s)] for s in r.status][2:4] == ["invalid input", "invalid input"]
    assert STATUS[int(r.status[0])] == "ok" and bool(r.ok[0])
    assert np.all(r.joint_range[0] <= 0)
    assert int(r.status[1]) != 0  # 1.2 s: too fast for B (limits, residual sway)
    assert float(r.violation[1]) > 0 and float(r.violation[0]) <= 0
    # the same verdict as check_plan's on the case's own plan
    plan = jaxdp.plan(B._replace(tf=jnp.asarray(1.2)), P, jaxdp.PlannerConfig(steps=40,
                                                                          method="lnt"))
    rep = jaxdp.check_plan(plan.us, B._replace(tf=jnp.asarray(1.2)),
                           check=jaxdp.Check.with_step(0.02, 3.5, 40))
    assert not bool(rep.ok)
    np.testing.assert_allclose(r.violation[1], rep.violation, rtol=1e-9)


def test_the_batch_flags_a_plan_that_leaves_a_joint_range(judged):
    """Within the limits and the tolerances, the plan whose telescope passes its end is
    "joint range exceeded" beside B, which stays ok; its values are the single plan's
    `check_plan` verdict (feasible and ok False, the reason and distance `jaxdp plan` words:
    the exact least extension of the plan, `joint_extremes`)."""
    r, _ = judged
    assert STATUS[int(r.status[4])] == "joint range exceeded" and not bool(r.ok[4])
    cfg = jaxdp.PlannerConfig(steps=40, method="lnt")
    p = jaxdp.plan(AT_THE_END_M, P, cfg)
    rep = jaxdp.check_plan(p.us, AT_THE_END_M, check=jaxdp.Check.with_step(0.02, 3.5, 40))
    assert bool(rep.finite) and np.all(np.asarray(rep.constraints) <= 0)
    assert not bool(rep.feasible) and not bool(rep.ok)
    np.testing.assert_allclose(r.joint_range[4], rep.joint_range, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r.violation[4], rep.violation, rtol=1e-9)
    assert float(rep.violation) == pytest.approx(float(rep.joint_range[3]), rel=1e-12)
    past = -float(joint_extremes(p.xs, p.us, p.h)[0][3])  # below d4's lower end, 0 m
    assert past > 5e-3
    half = (P.joint_upper[3] - P.joint_lower[3]) / 2
    assert float(r.joint_range[4][3]) == pytest.approx(past / half, rel=1e-9)
    assert np.all(r.joint_range[4][:3] <= 0)
    assert joint_range_reasons(r.joint_range[4], P) == (f"joint range d4 exceeded by {past:.3g} m",)
    # the quintic standing on the end keeps within it: not a "limits exceeded" of the move
    assert bool(r.quintic_feasible[4])


def test_statistics_cover_every_finite_case_and_name_the_worst(judged):
    r, _ = judged
    s = summarize(r)
    assert s["n"] == 5 and s["ok"] == 1 and s["failures"] == 4
    assert s["failed_cases"] == [1, 2, 3, 4]
    assert s["failure_reasons"]["invalid input"] == 2
    assert s["failure_reasons"]["joint range exceeded"] == 1
    assert sum(s["failure_reasons"].values()) == s["failures"]
    ratio = np.max(r.ratio, axis=1)
    # over the finite (physical) cases 0, 1 and 4: the failed cases' ratio is not hidden
    assert s["finite"] == 3
    assert s["ratio_max"] == pytest.approx(ratio[[0, 1, 4]].max())
    assert s["ratio_worst_case"] == [0, 1, 4][int(np.argmax(ratio[[0, 1, 4]]))]
    assert s["ok_ratio_max"] == pytest.approx(ratio[0]) and s["ok_ratio_worst_case"] == 0


def test_a_batch_refused_for_one_bad_case_names_its_index():
    from jaxdp.model.maneuvers import validate_maneuver

    ms = jax.tree.map(lambda v: np.stack([np.asarray(v)] * 5), B)
    q0 = ms.q0.copy()
    q0[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"q0 must be finite, got \[0.0, nan, .*\] \(case 3\)"):
        validate_maneuver(ms._replace(q0=q0))
    with pytest.raises(ValueError, match=r"tf must be > 0 s, got -1.0 \(case 2\)"):
        validate_maneuver(ms._replace(tf=np.array([3.5, 3.5, -1.0, 3.5, 3.5])))
    with pytest.raises(ValueError, match=r"qf must have shape \(\.\.\., 4\), got \(5, 3\)"):
        validate_maneuver(ms._replace(qf=ms.qf[:, :3]))


def test_malformed_crane_fields_are_errors_naming_them():
    for kw, match in ((dict(velocity_limit=(0.5, 0.3, 0.4)), r"params\.velocity_limit must have 4"),
                      (dict(joint_lower=(0.0, 0.0)), r"params\.joint_lower must have 4"),
                      (dict(m=np.ones(3)), r"params\.m must be a single number")):
        with pytest.raises(ValueError, match=match):
            jaxdp.plan(B, P._replace(**kw))
