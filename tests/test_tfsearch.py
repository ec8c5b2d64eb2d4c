"""The minimum-tf search (`jaxdp.search.tf`) and the ``jaxdp tf-search`` command.

Compilations dominate the time on a CPU, so the tests share a few: LNT and iterated at
N = 40 (one forward-mode compilation each), one batched search of A, B, C (reused by the
status and CLI tests) and one grid.
"""

import json
import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp import cli
from jaxdp.batching import batch_mesh, shard
from jaxdp.fleet.scenarios import Scenarios, stack_maneuvers
from jaxdp.metrics import Check
from jaxdp.search import grid as G
from jaxdp.search import tf as T

P = jaxdp.CraneParams()
DEG = math.pi / 180
N = 40
# The Euler linearization (eq. 35) compiles in half the time of the RK4 step's Jacobians
# (the chain nominal, linearization, DP, rollout is the same); the search runs LNT on it at
# N = 200 (h = 17 ms), where LNT's plans are good enough to have a boundary for A and B.
LNT_EULER = jaxdp.PlannerConfig(steps=N, method="lnt", discretization="euler").validate()
ITER_EULER = jaxdp.PlannerConfig(steps=N, method="iterated", discretization="euler",
                                 passes=3).validate()
SEARCH_STEPS = 200
LNT = jaxdp.PlannerConfig(steps=SEARCH_STEPS, method="lnt", discretization="euler").validate()
SETTINGS = T.TFSearchSettings()
ABC = Scenarios(stack_maneuvers("ABC"), jnp.full((3,), 495.0))


@pytest.fixture(scope="module")
def search():
    return T.search_tf_batch(ABC, LNT, SETTINGS, P, progress=False)


def test_time_bounds_against_a_hand_computation():
    m = jaxdp.maneuver("B")  # th1 +45 deg, th2 -20 deg, th3 +20 deg, d4 +1 m
    d = np.array([45 * DEG, 20 * DEG, 20 * DEG, 1.0])
    v = np.array([30 * DEG, 20 * DEG, 25 * DEG, 0.8])
    a = np.array([30 * DEG, 25 * DEG, 30 * DEG, 1.0])
    quintic = max(np.max(1.875 * d / v), np.max(np.sqrt(5.773502691896258 * d / a)))
    # the slew's acceleration binds: sqrt(5.7735 * 45 / 30) = 2.943 s (its speed: 2.8125 s)
    assert quintic == pytest.approx(math.sqrt(10 / math.sqrt(3) * 45 / 30))
    # bang-bang: the slew (45 deg > 30^2 / 30 deg) and lift (20 > 20^2 / 25) reach their speed
    # limits (D / v + v / a), fold (20 < 25^2 / 30) does not (2 sqrt(D / a)), telescope does
    bang = max(45 / 30 + 30 / 30, 20 / 20 + 20 / 25, 2 * math.sqrt(20 / 30), 1.0 / 0.8 + 0.8)
    assert bang == pytest.approx(2.5)
    tb = T.time_bounds(m, P, SETTINGS)
    assert float(tb.quintic) == pytest.approx(quintic, rel=1e-12)
    assert float(tb.bang_bang) == pytest.approx(bang, rel=1e-12)
    assert float(tb.lower) == pytest.approx(bang) and float(tb.upper) == pytest.approx(
        SETTINGS.upper_factor * quintic)
    # batched, and the quintic at its bound just meets the binding limit
    tbs = T.time_bounds(ABC.maneuver, P, SETTINGS)
    assert tbs.quintic.shape == (3,) and float(tbs.quintic[1]) == pytest.approx(quintic)
    from jaxdp.planning.nominal import quintic_peaks

    pv, pa = quintic_peaks(m.q0, m.qf, tb.quintic)
    use = max(np.max(np.asarray(pv) / v), np.max(np.asarray(pa) / a))
    assert use == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("config", [LNT_EULER, ITER_EULER], ids=["lnt", "iterated"])
def test_forward_slopes_match_central_differences_and_do_not_retrace(config):
    """The search's derivatives: forward mode (`constraint_slopes`, d g / d log tf of all 13
    smooth constraints at once: peaks, residual sway, terminal error) through nominal,
    linearization, DP and rollout (the iterated planner unrolled), against central
    differences in float64 per constraint; several tf values trace the jitted function
    once."""
    m = jaxdp.maneuver("C")
    traces = []

    @jax.jit
    def slopes(s):
        traces.append(1)  # runs only while tracing
        return T.constraint_slopes(s, m, P, config, SETTINGS)

    s, eps = jnp.log(3.3), 1e-5
    g, dg = (np.asarray(v) for v in slopes(s))
    fd = (np.asarray(slopes(s + eps)[0]) - np.asarray(slopes(s - eps)[0])) / (2 * eps)
    assert np.min(np.abs(dg[:10])) > 1e-3  # every peak and the residual sway move with tf
    np.testing.assert_allclose(dg, fd, rtol=2e-5, atol=1e-9)  # (terminal: ~1e-5, noise 4e-10)
    np.testing.assert_array_equal(dg[10:12], 0.0)  # the sway bound is off: constant -1
    for tf in (2.9, 3.7, 4.4, 5.0):
        slopes(jnp.log(tf))
    assert len(traces) == 1


def test_search_finds_the_feasibility_boundary(search):
    r = search
    assert r.tf_min.shape == (3,) and list(r.status) == [0, 0, 1]
    ok = np.array([True, True, False])
    assert np.all(r.report.ok[ok]) and np.all(r.report.feasible[ok])
    # an infeasible tf lies within rtol below tf_min (the bracket closed)
    assert np.all(r.tf_below[ok] > 0)
    assert np.all(r.tf_min[ok] / r.tf_below[ok] - 1 <= SETTINGS.rtol * (1 + 1e-9))
    # LNT's residual sway binds (its linearization error grows at short tf) ...
    assert set(np.argmax(r.report.constraints[ok], axis=1).tolist()) <= {8, 9}
    assert np.all(r.tf_min[ok] > 3.5) and np.all(r.tf_min[ok] < 6.0)
    # ... and on C (starting with Table III's sway) it stays above 0.5 deg up to the upper end
    # of the interval, 2.5 times the quintic's time at the limits
    assert np.isnan(r.tf_min[2]) and r.tf_below[2] == pytest.approx(r.bounds.upper[2])
    # cheap: a handful of plans
    assert np.all(r.gradient_steps[ok] + r.probes[ok] <= 12)
    # the brute-force grid agrees: infeasible just below the bracket, feasible at tf_min and
    # on points above it
    offsets = np.array([-0.02, -0.005, -0.0015, 0.0, 0.0015, 0.005, 0.02])
    tfs = r.tf_min[ok, None] * (1 + offsets)[None, :]
    tfs[:, 2] = r.tf_below[ok] * (1 - 1e-9)
    grid = G.tf_grid(ABC.take(np.arange(2)), tfs, LNT, SETTINGS.bounds, P, progress=False)
    np.testing.assert_array_equal(grid.feasible[:, 3:], True)
    np.testing.assert_array_equal(grid.feasible[:, 2], False)
    np.testing.assert_allclose(grid.tf_min_connected, r.tf_min[ok], rtol=1e-12)
    # (the grid simulates with its own <= 1 ms substeps: the same numbers to ~1e-11)
    np.testing.assert_allclose(grid.violation[:, 3], r.report.violation[ok], atol=1e-9)
    # a case's result does not depend on its batch neighbours (vmap = loop)
    perm = T.search_tf_batch(ABC.take(np.array([2, 0, 1])), LNT, SETTINGS, P, progress=False)
    np.testing.assert_allclose(perm.tf_min, r.tf_min[[2, 0, 1]], rtol=1e-10)
    np.testing.assert_array_equal(perm.status, r.status[[2, 0, 1]])


def test_status_codes_on_contrived_cases(search):
    # a lift rate limit no plan can meet: the warm start (and the interval) hits the top of
    # tf_range, and every probe there is infeasible
    # (the compiled batch search of the fixture is reused: params are traced)
    sub = Check.with_step(1e-3, float(np.max(search.bounds.upper)), SEARCH_STEPS)
    cases = jax.tree.map(np.asarray, ABC)
    # called as search_tf_batch calls it (the cases on its mesh, form positional): no recompile
    chunk = lambda m, mass, params: T._search_chunk(*shard((m, mass), batch_mesh()), params, LNT,
                                                    SETTINGS, sub, "samples")
    slow = P._replace(velocity_limit=(P.velocity_limit[0], 1e-4, *P.velocity_limit[2:]))
    r = chunk(cases.maneuver, cases.payload_mass, slow)
    assert list(np.asarray(r.status)) == [1, 1, 1] and np.all(np.isnan(r.tf_min))
    np.testing.assert_allclose(r.bounds.upper, SETTINGS.tf_range[1])
    # a fold range ending at 0.5 rad, short of A's goal (validation bypassed): every tf's plan
    # leaves it, so A is infeasible, each probe's violation at least the fold's distance past
    # the end; B (its fold negative throughout) keeps its tf_min
    short = P._replace(joint_upper=(P.joint_upper[0], P.joint_upper[1], 0.5, P.joint_upper[3]))
    r = chunk(cases.maneuver, cases.payload_mass, short)
    assert list(np.asarray(r.status)) == [1, 0, 1] and np.isnan(r.tf_min[0])
    past = (float(cases.maneuver.qf[0, 2]) - 0.5) / ((0.5 - P.joint_lower[2]) / 2)
    probed = np.asarray(r.violation_history[0])
    probed = probed[np.isfinite(probed)]
    assert probed.size > 0 and np.all(probed >= past * (1 - 1e-6))
    assert float(r.tf_min[1]) == pytest.approx(float(search.tf_min[1]), rel=1e-10)
    # a NaN start (validation bypassed, as under jit): not finite; its neighbours unharmed
    bad = cases.maneuver._replace(q0=cases.maneuver.q0.copy())
    bad.q0[1, 0] = np.nan
    out = chunk(bad, cases.payload_mass, P)
    assert list(np.asarray(out.status)) == [0, 3, 1]
    assert float(out.tf_min[0]) == pytest.approx(float(search.tf_min[0]), rel=1e-10)
    with pytest.raises(ValueError, match="q0"):
        T.search_tf_batch(Scenarios(bad, ABC.payload_mass), LNT, SETTINGS, P, progress=False)
    with pytest.raises(ValueError, match="rtol"):
        T.TFSearchSettings(rtol=0.0).validate()
    # the status rule: found and closed, found only, infeasible at the top, not finite
    assert list(T.STATUS) == [0, 1, 2, 3]


def _polish_state(lo, c_lo, hi, c_hi, step=0.64, last=0.0, n_polish=4):
    """A search state at the polish: the bracket (lo, hi; 0 / inf for none) and the true
    constraint vectors there (`CONSTRAINT_NAMES`, then the joint ranges)."""
    n = len(T.CONSTRAINT_NAMES) + len(T.JOINT_RANGE_NAMES)
    fill = lambda c: jnp.full((n,), jnp.inf) if c is None else jnp.asarray(c, float)
    st = T._State(*([jnp.nan] * len(T._State._fields)))
    return st._replace(lo=jnp.asarray(lo, float), v_lo=fill(c_lo), hi=jnp.asarray(hi, float),
                       v_hi=fill(c_hi), step=jnp.asarray(step), last=jnp.asarray(last),
                       n_polish=jnp.asarray(n_polish))


def test_polish_steps_from_a_nearly_feasible_probe_and_across_a_bracket():
    n = len(T.CONSTRAINT_NAMES) + len(T.JOINT_RANGE_NAMES)
    offset = math.log1p(SETTINGS.rtol) / 3
    log_lo, log_hi = math.log(1.0), math.log(10.0)
    no_slope = jnp.full((n,), jnp.nan)
    # a probe at 4.47 s 0.09 % past a joint range (no smooth slope) after the one-sided step
    # has doubled to 0.64: the next probe moves by the violation (slope -1) and rtol / 3, not
    # by the doubling step (which went to the interval's end)
    c = np.full(n, -0.5)
    c[-1] = 0.0009
    st = _polish_state(4.47, c, np.inf, None)
    r, _, last = T._polish_step(st, 4.47, False, no_slope, SETTINGS, log_lo, log_hi)
    assert float(r) - math.log(4.47) == pytest.approx(0.0009 + offset, rel=1e-9)
    assert float(last) == pytest.approx(0.0009 + offset, rel=1e-9)
    # the next one-sided step is at least twice the last, however small Newton's
    st = _polish_state(4.47, c, np.inf, None, last=0.01)
    r, _, last = T._polish_step(st, 4.47, False, no_slope, SETTINGS, log_lo, log_hi)
    assert float(r) - math.log(4.47) == pytest.approx(0.02, rel=1e-9)
    # from the feasible side likewise: down by at least twice the last
    st = _polish_state(0.0, None, 4.6, np.full(n, -1e-4), last=0.01)
    r, _, _ = T._polish_step(st, 4.6, True, no_slope, SETTINGS, log_lo, log_hi)
    assert math.log(4.6) - float(r) == pytest.approx(0.02, rel=1e-9)
    # bracketed: the secant runs on the constraint binding at lo (+0.1 there, -0.1 at hi),
    # not on the largest at hi (a joint resting at its range's end, 0 at both): the midpoint
    # (plus rtol / 3), where the largest constraint's secant would sit at hi
    c_lo, c_hi = np.full(n, -0.5), np.full(n, -0.5)
    c_lo[8], c_hi[8] = 0.1, -0.1
    c_lo[-2] = c_hi[-2] = 0.0
    st = _polish_state(4.0, c_lo, 4.4, c_hi, step=0.01, n_polish=0)
    r, step, last = T._polish_step(st, 4.4, True, no_slope, SETTINGS, log_lo, log_hi)
    mid = 0.5 * (math.log(4.0) + math.log(4.4))
    assert float(r) == pytest.approx(mid - offset, rel=1e-12)
    assert float(step) == 0.01 and float(last) == 0.0


def test_search_past_an_infeasible_local_minimum(monkeypatch):
    # a synthetic binding constraint not monotone in tf (as a robust plan's can be): an
    # infeasible local minimum of 0.75 at 3.7 s, a bump, and its root at 4.6745 s. The
    # gradient phase settles in the minimum; after `patience` steps without progress the
    # polish takes over with the probes left and closes the bracket at the root
    root = 3.9 + (1.2 + math.sqrt(1.2**2 + 12 * 0.87)) / 6

    def g_of(s):
        u = jnp.exp(s)
        return 0.75 + 3 * (u - 3.7) ** 2 - 6 * jnp.maximum(u - 3.9, 0.0) ** 2

    def probe(s, m, params, config, settings, check, slopes, form="samples"):
        g0, dg0 = jax.jvp(g_of, (s,), (jnp.ones_like(s),))
        g = jnp.full(13, -1.0).at[2].set(g0)  # constraint 2: a joint's rate
        dg = jnp.zeros(13).at[2].set(dg0) if slopes else jnp.full(13, jnp.nan)
        z4, z2 = jnp.zeros(4), jnp.zeros(2)
        rep = T.LimitReport(z4, z4, z2, z2, z4, g, g0, g0 <= 0, g0 <= 0, jnp.array(True),
                            jnp.full(4, -1.0))
        return g, dg, rep

    monkeypatch.setattr(T, "_probe", probe)
    m = jaxdp.maneuver("A")
    r = jax.jit(lambda m: T._search(m, P, LNT, SETTINGS, None))(m)
    assert int(r.status) == 0, r
    assert root <= float(r.tf_min) <= root * (1 + SETTINGS.rtol)
    assert float(r.tf_below) < root <= float(r.tf_min)
    assert int(r.gradient_steps) < SETTINGS.iterations
    assert int(r.gradient_steps) + int(r.probes) <= SETTINGS.iterations + SETTINGS.polish_steps
    # without the patience the gradient phase spends every one of its steps there
    slow = SETTINGS._replace(patience=SETTINGS.iterations + 1)
    r = jax.jit(lambda m: T._search(m, P, LNT, slow, None))(m)
    assert int(r.gradient_steps) == SETTINGS.iterations


def test_check_on_the_planning_grid(search):
    # check_dt >= tf / N everywhere: the planner's own rollout is judged, the window simulated
    # in steps of check_dt; the same numbers as re-simulating the plan at the planner's step
    from jaxdp.limits import limit_report
    from jaxdp.metrics import resimulate

    check_dt = 0.05  # N = 200: tf / N <= 0.05 up to tf = 10 s, the interval's top here
    check = Check.with_step(check_dt, float(np.max(search.bounds.upper)), SEARCH_STEPS)
    assert check == Check(LNT.substeps, 120, 1)
    m = jaxdp.maneuver("A")

    @jax.jit
    def both(tf, params):
        rep, p = T.tf_constraints(tf, m, params, LNT, SETTINGS.bounds, check)
        mm = m._replace(tf=tf)
        ref = limit_report(*resimulate(p.us, mm, params, check), LNT.steps, params,
                           SETTINGS.bounds, us=p.us)
        return rep, ref

    rep, ref = both(jnp.asarray(4.2), P)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15), rep, ref)
    assert np.all(rep.joint_range <= 0)
    # the search's verdict judges the joint ranges: with the fold's range ending at 0.5 rad,
    # short of A's goal (0.611 rad; validation bypassed), the plan is neither feasible nor ok,
    # its violation the fold's distance past the end, a fraction of the half-span
    short = P._replace(joint_upper=(P.joint_upper[0], P.joint_upper[1], 0.5, P.joint_upper[3]))
    cut, ref = both(jnp.asarray(4.2), short)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15), cut, ref)
    past = (float(m.qf[2]) - 0.5) / ((0.5 - P.joint_lower[2]) / 2)
    assert float(cut.joint_range[2]) == pytest.approx(past, rel=1e-6)
    assert not bool(cut.feasible) and not bool(cut.ok)
    np.testing.assert_allclose(cut.constraints, rep.constraints, rtol=1e-12, atol=1e-15)
    assert float(cut.violation) == pytest.approx(max(float(np.max(rep.constraints)), past),
                                                 rel=1e-6)
    # the search with it lands where the 1 ms check's did (its bracket is 0.1 % wide)
    r = T.search_tf_batch(ABC, LNT, SETTINGS, P, progress=False, check_dt=check_dt)
    np.testing.assert_array_equal(r.status, search.status)
    np.testing.assert_allclose(r.tf_min[:2], search.tf_min[:2], rtol=3e-3)
    np.testing.assert_allclose(r.report.residual_sway[:2], search.report.residual_sway[:2],
                               atol=2e-3 * DEG)
    with pytest.raises(ValueError, match="check_dt"):
        T.search_tf_batch(ABC, LNT, SETTINGS, P, progress=False, check_dt=0.0)
    with pytest.raises(ValueError, match="check_dt"):
        G.tf_grid(ABC, np.array([4.0, 5.0]), LNT, SETTINGS.bounds, P, progress=False,
                  check_dt=float("nan"))


def test_grid_minimum_definitions():
    tf = np.array([[1.0, 1.1, 1.2, 1.3, 1.4], [1.0, 1.1, 1.2, 1.3, 1.4],
                   [1.0, 1.1, 1.2, 1.3, 1.4]])
    feasible = np.array([[0, 1, 0, 1, 1], [0, 0, 0, 0, 0], [1, 1, 1, 1, 1]], bool)
    tf_min, conn, index = G.grid_minimum(tf, feasible)
    np.testing.assert_allclose(tf_min, [1.1, np.nan, 1.0])
    np.testing.assert_allclose(conn, [1.3, np.nan, 1.0])
    np.testing.assert_array_equal(index, [1, -1, 0])
    grid = G.default_grid(ABC, P, SETTINGS, spacing=0.01)
    tb = T.time_bounds(ABC.maneuver, P, SETTINGS)
    np.testing.assert_allclose(grid[:, 0], tb.lower)
    np.testing.assert_allclose(grid[:, -1], tb.upper)
    assert np.max(grid[:, 1:] / grid[:, :-1]) <= 1.01 + 1e-12


def test_minimum_time_plans_in_the_simulator(search):
    pytest.importorskip("mujoco")
    from jaxdp.fleet.evaluation import evaluate_batch
    from jaxdp.planning.planner import plan
    from jaxdp.search.evaluate import evaluate_tf_min
    from jaxdp.simulator.evaluate import evaluate_plans

    sim = evaluate_tf_min(ABC, search, LNT, P, sim="mujoco", command="plain")
    assert sim["simulated"].tolist() == [True, True, False]  # C has no tf_min
    assert np.all(np.isnan(sim["sim_residual_sway"][2])) and not sim["sim_diverged"].any()
    # the re-plan at tf_min is the searched plan (the same residual sway in the model)
    np.testing.assert_allclose(sim["model_residual_sway"][:2],
                               search.report.residual_sway[:2], rtol=1e-6)
    # LNT's plans at tf_min leave 0.5 deg in the model (its binding constraint); executed with
    # the plain command on the physical hinge they stay well below the quintic's at that tf
    assert np.all(sim["sim_ratio"][:2] < 0.4)
    assert np.all(sim["sim_quintic_residual_sway"][:2].max(axis=1) > 0.5 * DEG)
    # the batch path equals the one-maneuver path (evaluate_plans) on A at its tf_min
    m = jaxdp.maneuver("A")._replace(tf=jnp.asarray(search.tf_min[0]))
    us = plan(m, P, LNT).us
    one = evaluate_plans({"dp": us}, m, P, command="plain", record_every=100)
    np.testing.assert_allclose(sim["sim_residual_sway"][0], one.residual_sway[0], rtol=1e-6)
    # a plan that is not finite is not simulated (NaN rows, flagged), its neighbour unharmed
    two = Scenarios(stack_maneuvers([m, m]), jnp.full((2,), 495.0))
    run = evaluate_batch(two, np.stack([us, np.full_like(us, np.nan)]), P)
    assert run["simulated"].tolist() == [True, False] and np.isnan(run["sim_ratio"][1]).all()
    np.testing.assert_allclose(run["sim_residual_sway"][0], one.residual_sway[0], rtol=1e-6)
    with pytest.raises(ValueError, match="command must be one of"):
        evaluate_batch(two, np.stack([us, us]), P, command="fast")


def test_cli_tf_search_json_and_files(search, tmp_path, capsys):
    out = tmp_path / "run"
    rc = cli.main(["tf-search", "--maneuver", "A", "B", "C", "--method", "lnt",
                   "--discretization", "euler", "--steps", str(SEARCH_STEPS), "--json", "-",
                   "--out", str(out), "--no-progress"])
    assert rc == 3  # C is infeasible: not every search converged
    s = json.loads(capsys.readouterr().out)
    assert s["ok"] is False and s["ok_each"] == [True, True, False]
    assert s["hinge"] == "paper" and s["solver"] == "gramian" and "sim" not in s
    assert s["names"] == ["A", "B", "C"]
    assert s["status"] == ["converged", "converged", "infeasible"]
    np.testing.assert_allclose(s["tf_min_s"][:2], search.tf_min[:2], rtol=1e-12)
    assert s["tf_min_s"][2] is None
    for key in ("residual_sway_deg", "peak_velocity", "peak_acceleration", "binding",
                "tf_warm_s", "feasible", "joint_range", "distance_m", "limits", "settings"):
        assert len(s[key]) == 3 or key in ("limits", "settings"), key
    assert all(tuple(v) == ("th1_dot_deg_s", "th2_dot_deg_s", "th3_dot_deg_s", "d4_dot_m_s")
               for v in s["peak_velocity"][:2]) and s["feasible"] == [True, True, False]
    np.testing.assert_allclose(list(s["peak_velocity"][0].values())[:3],
                               np.degrees(search.report.peak_velocity[0][:3]), rtol=1e-12)
    np.testing.assert_allclose(list(s["joint_range"][1].values()),
                               search.report.joint_range[1], rtol=1e-12)
    assert max(s["joint_range"][1].values()) <= 0 and s["binding"][1].startswith("residual")
    assert s["settings"]["tf_range_s"] == list(SETTINGS.tf_range) and s["check_dt_s"] == 1e-3
    for kind in ("summary", "npz", "progress_png", "distance_png"):
        assert os.path.isfile(s["files"][kind]), kind
    with open(s["files"]["progress_png"], "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    for argv, flag in ((["--threshold", "0"], "--threshold"), (["--threshold", "nan"],
                       "--threshold"), (["--max-sway", "-1"], "--max-sway"),
                       (["--check-dt", "0"], "--check-dt"), (["--check-dt", "0.5"], "--check-dt")):
        assert cli.main(["tf-search", "--maneuver", "A", *argv]) == 2
        assert flag in capsys.readouterr().err
    assert cli.main(["tf-search", "--n", "0"]) == 2
    assert "--n" in capsys.readouterr().err


def test_cli_plan_reports_feasibility(tmp_path, capsys):
    # (the same compilations as test_limits.py's plans: B at 3.5 s, LNT, N = 40)
    argv = ["plan", "--maneuver", "B", "--method", "lnt", "--steps", str(N), "--json", "-",
            "--no-files", "--quiet"]
    assert cli.main(argv) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["ok"] is s["feasible"] is True and s["feasibility"]["violated"]["dp"] == []
    assert s["verdict"] == {"ok": True, "finite": True, "valid": True, "converged": True,
                            "feasible": True, "within_joint_ranges": True,
                            "residual_sway_ok": True, "sway_ok": True,
                            "terminal_error_ok": True, "reasons": []}
    # the quintic's slew at 1.875 * 45 / 3.5 deg/s of its 30 deg/s limit
    assert s["feasibility"]["limit_use"]["velocity"]["quintic"]["th1"] == pytest.approx(
        1.875 * 45 / 3.5 / 30, rel=1e-9)
    assert len(s["peak_velocity"]["dp"]) == 4 and s["limits"]["residual_sway_deg"] == 0.5
    # LNT leaves about 0.49 deg: not ok below that tolerance (and the quintic's 9 deg), exit 3,
    # though within the limits
    assert cli.main(argv + ["--threshold", "0.4"]) == 3
    s = json.loads(capsys.readouterr().out)
    assert s["ok"] is False and s["feasible"] is True
    assert s["feasibility"]["violated"]["dp"] == s["verdict"]["reasons"] == [
        "residual sway th5", "residual sway th6"] and s["feasibility"]["ok"]["quintic"] is False
    assert s["verdict"]["residual_sway_ok"] is False and s["verdict"]["terminal_error_ok"]
    assert cli.main(["plan", "--maneuver", "B", "--threshold", "-1"]) == 2
    assert "--threshold" in capsys.readouterr().err


def test_search_and_grid_sharded_over_four_host_devices_equal_one_device(run_on_host_devices):
    # the grid; the search spreads its chunks over the devices with the same runner
    # (jaxdp.batching.map_chunks)
    out = run_on_host_devices("""
        import jax
        jax.config.update("jax_enable_x64", True)
        import numpy as np, jax.numpy as jnp, jaxdp
        from jaxdp.search import grid as G, tf as T
        from jaxdp.fleet.scenarios import Scenarios, stack_maneuvers
        assert len(jax.devices()) == 4, jax.devices()
        cfg = jaxdp.PlannerConfig(steps=40, method="lnt", discretization="euler")
        st = T.TFSearchSettings(iterations=4, polish_steps=4)
        cases = Scenarios(stack_maneuvers("ABC"), jnp.full((3,), 495.0))
        one = jax.devices()[:1]
        tfs = np.array([3.0, 4.0, 5.0])
        g = G.tf_grid(cases, tfs, cfg, st.bounds, progress=False, check_dt=0.05, chunk_size=2)
        h = G.tf_grid(cases, tfs, cfg, st.bounds, progress=False, check_dt=0.05, devices=one,
                      chunk_size=2)
        np.testing.assert_allclose(g.violation, h.violation, rtol=1e-9, atol=1e-12)
        print("sharded ok", g.violation.shape)
    """)
    assert "sharded ok (3, 3)" in out
