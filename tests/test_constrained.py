"""Planning under inequality constraints (`jaxdp.planning.constrained`): inactive constraints
leave the iterated plan, active limits are met at a cost no lower than the unconstrained
optimum's, a caller's stage constraint holds, robust samples that coincide give the single
plan, vmap equals a loop, the plan differentiates in tf, bad settings are named."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.planning.constrained import ALConfig, Constraints, constraint_values, plan_constrained

P = jaxdp.CraneParams()
N = 100
CONFIG = jaxdp.PlannerConfig(steps=N)
A_MAX = np.asarray(P.acceleration_limit)
V_MAX = np.asarray(P.velocity_limit)


def _effort(plan):
    return 0.5 * float(plan.h) * float(jnp.sum((plan.us - plan.nominal_us) ** 2))


def _rates(xs):
    return np.abs(np.asarray(xs)[:, 1:8:2])


@pytest.fixture(scope="module")
def tight():
    """B at 2.8 s (between its bang-bang bound of 2.5 s and the quintic's 2.94 s): the
    unconstrained plan exceeds the slew's acceleration limit."""
    m = jaxdp.maneuver("B", tf=2.8)
    return m, jaxdp.plan(m, P, CONFIG), plan_constrained(m, P, CONFIG)


def test_inactive_constraints_leave_the_iterated_plan():
    m = jaxdp.maneuver("B")  # 3.5 s: well within the limits
    free = jaxdp.plan(m, P, CONFIG)
    assert np.all(np.abs(free.us).max(0) < 0.9 * A_MAX)
    c = plan_constrained(m, P, CONFIG)
    assert bool(c.feasible) and float(c.max_violation) < 0
    # the same optimum: the iterated plan stops once a pass gains less than tol = 1e-4 of
    # its cost; the constrained loop runs all its passes, so it is as good or a little better
    np.testing.assert_allclose(c.plan.us, free.us, atol=1e-4 * float(np.abs(free.us).max()))
    assert float(c.plan.cost[-1]) <= float(free.cost[-1]) * (1 + 1e-9)
    assert np.all(np.asarray(c.multipliers) == 0)


def test_active_limits_are_met_at_a_cost_no_lower_than_the_free_optimum(tight):
    m, free, c = tight
    assert np.abs(free.us[:, 0]).max() > 1.1 * A_MAX[0]  # the slew's limit binds
    assert bool(c.feasible) and bool(c.plan.finite)
    # within the limits themselves: the planner holds them its tol (1e-3) inside
    assert np.all(np.abs(c.plan.us).max(0) <= A_MAX)
    assert np.all(_rates(c.plan.xs).max(0) <= V_MAX)
    # the limits bind: some step uses the slew's acceleration up to that margin, with a
    # multiplier on it
    assert np.abs(c.plan.us[:, 0]).max() > A_MAX[0] * (1 - 1e-3) * (1 - 1e-6)
    assert float(jnp.max(c.multipliers)) > 0
    # a constrained optimum cannot cost less than the unconstrained one (same terminal error)
    assert float(c.plan.terminal_error[-1]) < 1e-5
    assert _effort(c.plan) >= _effort(free) * (1 - 1e-6)
    # and it still damps the sway on the nonlinear model; the verdict, whose limits are
    # exact, accepts it
    report = jaxdp.check_plan(c.plan.us, m, P)
    assert float(np.degrees(np.max(report.residual_sway))) < 1e-3
    assert bool(report.feasible) and bool(report.ok)


def test_the_constraint_vector_is_the_limits_as_fractions():
    x = jnp.zeros(12).at[1].set(0.5 * V_MAX[0])
    u = jnp.asarray(A_MAX * np.array([2.0, 0.0, -0.5, 0.0]))
    g = constraint_values(x, u, P, Constraints(fraction=0.5))
    np.testing.assert_allclose(g[:4], [3.0, -1.0, -2.0, -1.0])  # u / (0.5 a) - 1
    np.testing.assert_allclose(g[4:8], [-5.0, -1.0, 0.0, -1.0])  # -u / (0.5 a) - 1
    np.testing.assert_allclose(g[8], 0.0)  # th1's rate at half its limit, fraction 0.5
    # the planner's margin holds them that share of themselves inside: g + margin
    held = constraint_values(x, u, P, Constraints(fraction=0.5), margin=1e-3)
    np.testing.assert_allclose(held[:16], g[:16] + 1e-3, atol=1e-14)


def test_a_tol_that_leaves_nothing_of_the_limits_is_named():
    with pytest.raises(jaxdp.SettingError) as e:
        plan_constrained(jaxdp.maneuver("B"), P, CONFIG, Constraints(fraction=0.5),
                         ALConfig(tol=0.5))
    assert e.value.name == "tol" and "below Constraints.fraction" in str(e.value)


def _th1_rate_at_most_0_3(x, u):
    return jnp.atleast_1d(x[1] - 0.3)


def test_a_stage_constraint_of_the_caller_holds():
    m = jaxdp.maneuver("B")
    free = jaxdp.plan(m, P, CONFIG)
    assert _rates(free.xs)[:, 0].max() > 0.35  # a 45 deg slew in 3.5 s: 0.22 rad/s on average
    c = plan_constrained(m, P, CONFIG, Constraints(stage=_th1_rate_at_most_0_3))
    assert bool(c.feasible)
    assert _rates(c.plan.xs)[:-1, 0].max() <= 0.3 * (1 + 1e-3)
    assert float(c.plan.terminal_error[-1]) < 1e-4


def test_coinciding_samples_give_the_single_plan(tight):
    m, _, c = tight
    same = jaxdp.parameter_range(P, count=3, m=(495.0, 495.0))
    r = plan_constrained(m, P, CONFIG, samples=same)
    np.testing.assert_allclose(r.plan.us, c.plan.us, atol=1e-6 * float(np.abs(c.plan.us).max()))


def test_vmap_over_tf_equals_a_loop_and_the_plan_differentiates_in_tf():
    small = jaxdp.PlannerConfig(steps=25)
    al = ALConfig(outer=3, inner=2)
    m = jaxdp.maneuver("B")
    tfs = jnp.array([2.9, 3.3])
    batch = jax.vmap(lambda tf: plan_constrained(m._replace(tf=tf), P, small, al=al))(tfs)
    for i, tf in enumerate(tfs):
        one = plan_constrained(m._replace(tf=tf), P, small, al=al)
        np.testing.assert_allclose(batch.plan.us[i], one.plan.us, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(batch.max_violation[i], one.max_violation, rtol=1e-9,
                                   atol=1e-12)

    def effort(tf):
        c = plan_constrained(m._replace(tf=tf), P, small, al=al).plan
        return 0.5 * c.h * jnp.sum((c.us - c.nominal_us) ** 2)

    tf, eps = 3.3, 1e-5
    fd = (effort(tf + eps) - effort(tf - eps)) / (2 * eps)
    _, tangent = jax.jvp(effort, (jnp.asarray(tf),), (jnp.asarray(1.0),))  # forward mode
    np.testing.assert_allclose(tangent, fd, rtol=1e-4)


def test_early_stop_skips_only_updates_past_convergence(tight):
    m, _, c = tight  # the default: stopped once an update converged
    every = plan_constrained(m, P, CONFIG, al=ALConfig(early_stop=False))
    al = ALConfig()
    assert bool(c.plan.converged) and bool(every.plan.converged)
    assert int(c.plan.iterations) < int(every.plan.iterations) <= al.outer * al.inner
    # after the stop the updates left everything as it was: the cost history repeats the
    # converged update's, which is within the planner's tol of the update before it
    cost = np.asarray(c.plan.cost)
    k = int(np.argmax(cost == cost[-1]))  # the converged update
    assert 1 <= k < al.outer - 1 and np.all(cost[k:] == cost[k])
    assert abs(cost[k] - cost[k - 1]) <= CONFIG.tol * abs(cost[k])
    # the same answer to the loop's tolerances: the limits met, the plan and its cost close
    assert bool(c.feasible) and bool(every.feasible)
    np.testing.assert_allclose(c.plan.us, every.plan.us,
                               atol=1e-3 * float(np.abs(every.plan.us).max()))
    assert float(every.plan.cost[-1]) == pytest.approx(cost[-1], rel=1e-3)


@pytest.mark.parametrize("settings, name", [
    (Constraints(fraction=0.0), "fraction"), (Constraints(fraction=1.5), "fraction"),
    (Constraints(stage=3.0), "stage"), (Constraints(clearance=-0.1), "clearance"),
    (ALConfig(outer=0), "outer"), (ALConfig(inner=0), "inner"), (ALConfig(mu=0.0), "mu"),
    (ALConfig(growth=0.5), "growth"), (ALConfig(tol=-1.0), "tol"),
    (ALConfig(early_stop="yes"), "early_stop"),
])
def test_bad_settings_name_the_field(settings, name):
    with pytest.raises(jaxdp.SettingError) as e:
        settings.validate()
    assert e.value.name == name


def test_the_swinging_payload_keeps_clear_of_the_site():
    """The paper's maneuver B swings its payload through the +y stakes of the default work
    site (the unconstrained plan by 12 cm); with the site as a constraint every body keeps
    5 cm from every obstacle at every step, the sway still damped and the limits met."""
    from jaxdp.cycle.site import body_distances, default_site

    site = default_site()
    m = jaxdp.maneuver("B")
    clear = lambda xs: float(jnp.min(jax.vmap(lambda x: body_distances(x, site, P))(xs)))
    free = jaxdp.plan(m, P, CONFIG)
    assert clear(free.xs) < -0.05
    c = plan_constrained(m, P, CONFIG, Constraints(clearance=0.05), site=site)
    assert bool(c.feasible)
    assert clear(c.plan.xs) >= 0.05 - 1e-3
    report = jaxdp.check_plan(c.plan.us, m, P)
    assert bool(report.feasible)
    assert float(np.degrees(np.max(report.residual_sway))) < 1e-3
    assert float(c.plan.terminal_error[-1]) < 1e-5
    with pytest.raises(jaxdp.SettingError) as e:
        plan_constrained(m, P, CONFIG, site=site)  # a site needs a clearance
    assert e.value.name == "clearance"


def test_planning_along_a_global_path_damps_its_sway_and_keeps_clear():
    """A work cycle's move: a collision-free path from B's start to its goal
    (`jaxdp.cycle.path`, RRT-Connect), timed at the fastest within the limits, swings the
    payload by tens of degrees; planned with it as reference and first guess, under the site
    and the limits, the sway is gone at tf and every body keeps 5 cm clear."""
    from jaxdp.cycle.path import PathConfig, plan_path, time_parameterize
    from jaxdp.cycle.site import body_distances, default_site
    from jaxdp.model.maneuvers import initial_state

    site = default_site()
    b = jaxdp.maneuver("B")
    path = plan_path(site, b.q0, b.qf, P, PathConfig(seed=0))
    assert path.found
    timed = time_parameterize(path, P, steps=N)
    m = b._replace(tf=jnp.asarray(timed.tf))
    nominal = jaxdp.simulate(initial_state(m), jnp.asarray(timed.us), timed.tf / N, P)
    assert float(np.degrees(np.abs(nominal[-1, 8:12:2]).max())) > 5.0
    c = plan_constrained(m, P, CONFIG, Constraints(clearance=0.05), site=site,
                         reference=timed.us)
    assert bool(c.feasible)
    clear = float(jnp.min(jax.vmap(lambda x: body_distances(x, site, P))(c.plan.xs)))
    assert clear >= 0.05 - 1e-3
    report = jaxdp.check_plan(c.plan.us, m, P)
    assert bool(report.ok)
    assert float(np.degrees(np.max(report.residual_sway))) < 1e-3
    with pytest.raises(jaxdp.SettingError) as e:
        plan_constrained(m, P, CONFIG, reference=timed.us[:-1])
    assert e.value.name == "reference"


def test_timed_waypoints_are_passed_within_their_tolerance():
    from jaxdp.planning.constrained import waypoints_at

    m, N = jaxdp.maneuver("B"), 40
    config = jaxdp.PlannerConfig(steps=N)
    free = plan_constrained(m, config=config)
    q_mid = np.asarray(free.plan.xs[20])[[0, 2, 4, 6]]
    target = q_mid + np.array([0.08, -0.03, 0.0, 0.05])  # off the free plan's pose
    c = plan_constrained(m, config=config, waypoints=waypoints_at([20], [target], N, 0.005))
    off = np.asarray(c.plan.xs[20])[[0, 2, 4, 6]] - target
    assert bool(c.feasible) and np.abs(off).max() <= 0.005 + 1e-3 * 0.005
    # the constraint is what moved it: free, the pose at step 20 is 0.08 rad away
    assert np.abs(np.asarray(free.plan.xs[20])[[0, 2, 4, 6]] - target).max() > 0.07
    report = jaxdp.check_plan(c.plan.us, m, P)
    assert bool(report.ok)  # still at the goal, sway-free and within the limits
    # the waypoint's constraint rows are +-(q - pose) - tol at its step, -1 elsewhere
    wp = waypoints_at([20], [target], N, 0.005)
    g = jax.vmap(lambda x, u, q, a: constraint_values(x, u, P, Constraints(), None,
                                                      (q, a, wp.tol)))(
        c.plan.xs[:-1], c.plan.us, wp.q, wp.active)
    np.testing.assert_allclose(g[20, -8:-4], off - 0.005, atol=1e-12)
    np.testing.assert_allclose(g[20, -4:], -off - 0.005, atol=1e-12)
    assert np.all(g[np.arange(N) != 20][:, -8:] == -1.0)


@pytest.mark.parametrize("steps, poses, word", [
    ([0], [[0.0] * 4], "within 1"), ([40], [[0.0] * 4], "within 1"),
    ([5, 6], [[0.0] * 4], "one pose per step"), ([5], [[float("nan")] * 4], "finite"),
])
def test_bad_waypoints_are_named(steps, poses, word):
    from jaxdp.planning.constrained import waypoints_at

    with pytest.raises(jaxdp.SettingError) as e:
        waypoints_at(steps, poses, 40)
    assert e.value.name == "waypoints" and word in str(e.value)


# The crane at B's goal with its telescope fully in (d4 = 0, its range's lower end), Table
# III's sway to damp in place: the free plan pulls the telescope 1 cm past its end.
_AT_THE_END = (0.785, 0.611, -1.623, 0.0)
_HALF_SPAN = (np.asarray(P.joint_upper) - np.asarray(P.joint_lower)) / 2


def _in_place(tf=3.5, sway=1.0):
    q = jnp.asarray(_AT_THE_END)
    return jaxdp.Maneuver(q, q, jnp.asarray(tf), sway * jaxdp.maneuver("C").sway0)


@pytest.mark.parametrize("tf, sway", [
    (3.5, 1.0),
    # faster and half as much sway again: an acceleration limit binds too, and
    # held at the end itself, the plan would touch it from the wrong side by the loop's
    # residual (7e-10 of the half-span)
    (2.5, 1.5),
])
def test_the_joint_ranges_hold_where_the_free_plan_leaves_them(tf, sway):
    from jaxdp.limits import joint_range_use

    m, config = _in_place(tf, sway), jaxdp.PlannerConfig(steps=60)
    free = jaxdp.plan(m, P, config)
    assert np.asarray(free.xs)[:, 6].min() < -0.008  # the telescope 8 mm past its end
    assert float(joint_range_use(free.xs, free.us, free.h, P)[3]) > 5e-3
    c = plan_constrained(m, P, config)
    assert bool(c.feasible) and float(c.max_violation) <= 1e-3
    # at every step within the range, and between the steps too (the joints' exact extremes),
    # with nothing past it at all: its goal on the end, the plan holds it 1e-6 of the
    # half-span (1.25 um) inside at every constrained step after the first (x_1 .. x_N-1;
    # x_N, the goal, within the range), less the loop's residual, which its early stop
    # leaves below that margin
    q = np.asarray(c.plan.xs)[:, 0:8:2]
    lo, hi = np.asarray(P.joint_lower), np.asarray(P.joint_upper)
    assert np.all(q >= lo) and np.all(q <= hi)
    assert np.all(np.asarray(joint_range_use(c.plan.xs, c.plan.us, c.plan.h, P)) <= 0)
    residual = float(c.max_violation)
    assert residual <= 1e-6
    assert np.all(q[1:-1, 3] >= (1e-6 - residual) * _HALF_SPAN[3] * (1 - 1e-6))
    # and reaches the goal all the same, to within that hair
    assert abs(q[-1, 3] - _AT_THE_END[3]) <= 1e-6 * _HALF_SPAN[3] * (1 + 1e-3)
    # the free plan's joints are infeasible by these constraints
    g = jax.vmap(lambda x, u: constraint_values(x, u, P, Constraints()))(free.xs[:-1], free.us)
    assert float(g.max()) > 1e-3
    # the sway is damped all the same, and the verdict, whose joint ranges and actuator
    # limits are exact, accepts the plan: within every range, limit, goal and sway bound
    report = jaxdp.check_plan(c.plan.us, m, P)
    assert float(np.max(report.joint_range)) <= 0 and float(np.max(report.constraints)) <= 0
    assert float(np.degrees(np.max(report.residual_sway))) < 0.01
    assert bool(report.ok)


def test_the_joint_range_constraints_against_an_independent_count():
    """`joint_range_values` against NumPy (fraction, the ends kept), its rows in
    `constraint_values` and their Jacobian against central differences, and `joint_extremes`
    against the held inputs' parabolas sampled finely."""
    from jaxdp.limits import joint_extremes, joint_range_values

    rng = np.random.default_rng(0)
    lo, hi = np.asarray(P.joint_lower), np.asarray(P.joint_upper)
    c, r = (hi + lo) / 2, (hi - lo) / 2
    q = rng.uniform(lo - 0.2 * r, hi + 0.2 * r, (50, 4))
    np.testing.assert_allclose(joint_range_values(q, P),
                               np.concatenate([(q - hi) / r, (lo - q) / r], -1), atol=1e-14)
    ends = np.array([lo + 0.01 * r, c])  # a start near the lower ends: the range keeps it
    upper, lower = c + 0.9 * r, np.minimum(c - 0.9 * r, ends.min(0))
    np.testing.assert_allclose(joint_range_values(q, P, 0.9, ends),
                               np.concatenate([(q - upper) / r, (lower - q) / r], -1),
                               atol=1e-14)
    x = jnp.zeros(12).at[0:8:2].set(q[0]).at[1:8:2].set(0.01)
    u = jnp.full(4, 0.02)
    rows = lambda x: constraint_values(x, u, P, Constraints(fraction=0.9), ends=ends)[16:24]
    np.testing.assert_allclose(rows(x), joint_range_values(q[0], P, 0.9, ends), atol=1e-14)
    eps, jac = 1e-6, np.asarray(jax.jacfwd(rows)(x))
    fd = np.stack([(rows(x.at[i].add(eps)) - rows(x.at[i].add(-eps))) / (2 * eps)
                   for i in range(12)], axis=-1)
    np.testing.assert_allclose(jac, fd, atol=1e-8)
    # over a step of h (the planner's rows): the ranges at the joints' extremes along the
    # step's parabolas (sampled here), tightened by the margin, the ends still held
    h, margin = 0.1, 0.01
    x = x.at[1:8:2].set(jnp.array([0.01, 0.01, -0.01, 0.01]))
    u = jnp.array([-0.4, 0.02, 0.4, 0.02])  # th1, th3 turn back within the step
    t = np.linspace(0.0, h, 20001)[:, None]
    path = q[0] + np.asarray(x[1:8:2]) * t + 0.5 * np.asarray(u) * t**2
    upper, lower = np.maximum(c + 0.89 * r, ends.max(0)), np.minimum(c - 0.89 * r, ends.min(0))
    expected = np.concatenate([(path.max(0) - upper) / r, (lower - path.min(0)) / r])
    over = lambda x, u: constraint_values(x, u, P, Constraints(fraction=0.9), ends=ends, h=h,
                                          margin=margin)[16:24]
    np.testing.assert_allclose(over(x, u), expected, atol=1e-12)
    assert np.any(path.max(0) > np.maximum(path[0], path[-1]) + 1e-6)  # an extreme inside
    for i, v in enumerate((x, u)):  # the Jacobians in x and in u
        jac = np.asarray(jax.jacfwd(over, argnums=i)(x, u))
        shift = lambda d: over(*[w + d if j == i else w for j, w in enumerate((x, u))])
        fd = np.stack([(shift(eps * e) - shift(-eps * e)) / (2 * eps)
                       for e in jnp.eye(v.shape[0])], axis=-1)
        np.testing.assert_allclose(jac, fd, atol=1e-8)
    # held inputs: the joints' exact extremes lie between the grid points as often as on them
    n, h = 40, 0.05
    us = rng.normal(0.0, 1.0, (n, 4))
    qs, rates = [rng.normal(0.0, 0.5, 4)], [rng.normal(0.0, 0.2, 4)]
    for k in range(n):
        qs.append(qs[-1] + rates[-1] * h + 0.5 * us[k] * h**2)
        rates.append(rates[-1] + us[k] * h)
    xs = np.zeros((n + 1, 12))
    xs[:, 0:8:2], xs[:, 1:8:2] = np.stack(qs), np.stack(rates)
    t = np.linspace(0.0, h, 20001)[None, :, None]
    fine = (xs[:-1, None, 0:8:2] + xs[:-1, None, 1:8:2] * t + 0.5 * us[:, None] * t**2)
    q_min, q_max = joint_extremes(xs, us, h)
    np.testing.assert_allclose(q_min, fine.min(axis=(0, 1)), atol=1e-12)
    np.testing.assert_allclose(q_max, fine.max(axis=(0, 1)), atol=1e-12)
    assert np.any(q_max > xs[:, 0:8:2].max(0) + 1e-6)  # some extreme falls between the steps
