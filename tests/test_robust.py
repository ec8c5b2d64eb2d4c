"""Robust planning: parameter samples, the ensemble and sensitivity models, `plan_robust`
against independent dense solutions, the single-model planner, vmap and finite differences,
the samples balanced toward the worst served."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.fleet.batch import batch_check
from jaxdp.integrate import simulate
from jaxdp.metrics import sample_residuals
from jaxdp.model.maneuvers import goal_state, initial_state
from jaxdp.planning import models, robust
from jaxdp.planning.nominal import quintic_inputs
from jaxdp.search.balance import plan_balanced

P = jaxdp.CraneParams()
B = jaxdp.maneuver("B")
N = 30
LNT = jaxdp.PlannerConfig(steps=N, method="lnt")


# --- samples -------------------------------------------------------------------------------


@pytest.mark.parametrize("placement, exact_degree", [("gauss", 9), ("lobatto", 7),
                                                     ("uniform", 1)])
def test_placements_are_quadratures_of_the_mean_over_the_range(placement, exact_degree):
    # The weighted samples approximate (1 / (b - a)) int_a^b f(m) dm: Gauss-Legendre exactly
    # to degree 2S - 1, Gauss-Lobatto to 2S - 3, and the ends are Lobatto's first and last.
    a, b = 250.0, 1500.0
    s = jaxdp.parameter_range(P, count=5, placement=placement, m=(a, b))
    m, w = np.asarray(s.params.m), np.asarray(s.weights)
    assert s.count == 5 and s.varying == ("m",)
    assert np.isclose(w.sum(), 1.0) and np.all(w > 0)
    assert np.all((m >= a) & (m <= b))
    for degree in range(exact_degree + 1):
        t = (m - a) / (b - a)  # on [0, 1]: the mean of t^n is 1 / (n + 1)
        assert np.isclose(w @ t**degree, 1.0 / (degree + 1), rtol=1e-12), degree
    if placement != "gauss":
        assert m[0] == a and m[-1] == b
    t = (m - a) / (b - a)
    assert not np.isclose(w @ t ** (exact_degree + 1), 1.0 / (exact_degree + 2), rtol=1e-9)
    # every other field keeps the starting value, one row per sample
    np.testing.assert_array_equal(s.params.l2, np.full(5, P.l2))
    assert all(np.shape(v)[:1] == (5,) for v in jax.tree.leaves(s.params))


def test_several_ranges_give_the_tensor_product():
    s = jaxdp.parameter_range(P, count=3, placement="gauss", m=(250.0, 1500.0), l2=(0.6, 1.0))
    assert s.count == 9 and s.varying == ("m", "l2")
    pairs = {(round(float(m), 6), round(float(l), 6)) for m, l in zip(s.params.m, s.params.l2)}
    assert len(pairs) == 9
    # weights are the products of the one-dimensional weights
    w1 = jaxdp.parameter_range(P, count=3, m=(250.0, 1500.0)).weights
    np.testing.assert_allclose(np.sort(s.weights), np.sort(np.outer(w1, w1).ravel()))
    np.testing.assert_allclose(s.mean().m, 875.0)
    np.testing.assert_allclose(s.mean().l2, 0.8)
    spread = s.spread()
    np.testing.assert_allclose(spread["m"], np.sqrt(w1 @ (s.params.m[::3] - 875.0) ** 2))


@pytest.mark.parametrize("kwargs, name", [
    (dict(count=0, m=(250.0, 1500.0)), "count"),
    (dict(placement="random", m=(250.0, 1500.0)), "placement"),
    (dict(), "ranges"),
    (dict(mass=(250.0, 1500.0)), "mass"),
    (dict(velocity_limit=(0.1, 0.2)), "velocity_limit"),
    (dict(m=(1500.0, 250.0)), "m"),
    (dict(m=(0.0, 250.0)), "m"),
    (dict(m=(250.0, float("nan"))), "m"),
    (dict(m=250.0), "m"),
    (dict(b5=(-1.0, 10.0)), "b5"),
])
def test_bad_ranges_name_the_parameter(kwargs, name):
    with pytest.raises(jaxdp.SettingError) as e:
        jaxdp.parameter_range(P, **kwargs)
    assert e.value.name == name


def test_malformed_samples_and_settings_name_the_parameter():
    good = jaxdp.parameter_range(P, count=3, m=(250.0, 1500.0))
    bad_weights = robust.ParameterSamples(good.params, np.array([0.5, 0.5, 0.5]), ("m",))
    negative = robust.ParameterSamples(good.params, np.array([1.5, -1.0, 0.5]), ("m",))
    short = robust.ParameterSamples(good.params._replace(l2=np.full(2, P.l2)), good.weights,
                                    ("m",))
    cases = [(bad_weights, {}, "weights"), (negative, {}, "weights"), (short, {}, "l2"),
             (good, dict(form="minimax"), "form"),
             (jaxdp.parameter_range(P, count=3, m=(495.0, 495.0)), dict(form="sensitivity"),
              "form"),
             (good, dict(form="sensitivity",
                         config=LNT._replace(discretization="euler")), "discretization"),
             (good, dict(config=LNT._replace(steps=1)), "steps")]
    for samples, kwargs, name in cases:
        with pytest.raises(jaxdp.SettingError) as e:
            jaxdp.plan_robust(B, samples, **{"config": LNT, **kwargs})
        assert e.value.name == name, (name, e.value)
    # not samples at all: the library's ValueError, or the test-time type check's TypeError
    with pytest.raises((jaxdp.SettingError, TypeError), match="samples"):
        jaxdp.plan_robust(B, P, LNT)
    with pytest.raises(jaxdp.SettingError) as e:  # a bad maneuver, against the samples' crane
        jaxdp.plan_robust(B._replace(tf=-1.0), good, LNT)
    assert e.value.name == "tf"


# --- the models ----------------------------------------------------------------------------


def test_ensemble_model_is_the_copies_side_by_side():
    s = jaxdp.parameter_range(P, count=3, m=(250.0, 1500.0))
    h = B.tf / N
    x0, xf = initial_state(B), goal_state(B)
    us = quintic_inputs(B.q0, B.qf, B.tf, N)

    @jax.jit  # one compilation (run eagerly, every rollout and Jacobian compiles on its own)
    def models_and_copies(params, weights):
        ens = models.ensemble(x0, xf, h, params, weights)
        Xs = ens.simulate(us)
        copies = [simulate(x0, us, h, jax.tree.map(lambda v, i=i: v[i], params))
                  for i in range(3)]
        A, Bk = ens.jacobians(Xs[5], us[5])
        p1 = jax.tree.map(lambda v: v[1], params)
        A1, B1 = jax.jacfwd(lambda x, u: jaxdp.integrate.rk4_step(x, u, h, p1), (0, 1))(
            Xs[5, 12:24], us[5])
        return Xs, copies, A, Bk, A1, B1, ens.scale

    Xs, copies, A, Bk, A1, B1, scale = models_and_copies(s.params, jnp.asarray(s.weights))
    for i, xs in enumerate(copies):
        np.testing.assert_allclose(Xs[:, 12 * i:12 * (i + 1)], xs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(A[12:24, 12:24], A1, atol=1e-12)
    np.testing.assert_allclose(Bk[12:24], B1, atol=1e-12)
    assert float(jnp.abs(A[:12, 12:]).max()) == 0.0  # block-diagonal
    np.testing.assert_allclose(scale, np.repeat(np.sqrt(s.weights), 12))


def test_sensitivity_model_propagates_the_derivative_of_the_state():
    # S_N = d x_N / d m, against a central difference of the rollout in float64.
    h = B.tf / N
    x0, xf = initial_state(B), goal_state(B)
    us = quintic_inputs(B.q0, B.qf, B.tf, N)
    direction = jax.tree.map(lambda v: jnp.zeros((1,) + jnp.shape(v)), P)._replace(
        m=jnp.ones(1))
    sens = models.sensitivity(x0, xf, h, P, direction, jnp.array([300.0]))
    Xs = sens.simulate(us)
    dm = 1e-3
    fd = (simulate(x0, us, h, P._replace(m=P.m + dm)) - simulate(x0, us, h, P._replace(
        m=P.m - dm))) / (2 * dm)
    np.testing.assert_allclose(Xs[:, :12], simulate(x0, us, h, P), atol=1e-12)
    np.testing.assert_allclose(Xs[:, 12:], fd, rtol=1e-6, atol=1e-10)
    assert float(jnp.abs(Xs[-1, 12:]).max()) > 1e-6  # the payload does move the sway
    np.testing.assert_allclose(sens.scale[12:], 300.0)


# --- plan_robust ---------------------------------------------------------------------------


def _dense_lnt(terminal_map, us_bar, weights, h, config):
    """The LNT step in closed form: argmin (w / 2) |v|^2 + (p / 2) sum_s omega_s |G_s v + e_s|^2
    with G_s, e_s the Jacobian and value of copy s's terminal state at the quintic."""
    w = h  # effort "integral"
    e = terminal_map(us_bar)  # (S, n)
    G = jax.jacfwd(terminal_map)(us_bar).reshape(e.shape[0], e.shape[1], -1)  # (S, n, 4N)
    H = w * jnp.eye(G.shape[-1]) + config.penalty * jnp.einsum("s,sni,snj->ij", weights, G, G)
    g = config.penalty * jnp.einsum("s,sni,sn->i", weights, G, e)
    return us_bar - jnp.linalg.solve(H, g).reshape(us_bar.shape)


@pytest.mark.parametrize("solver", ["gramian", "riccati"])
def test_samples_lnt_equals_the_dense_multi_model_solution(solver):
    s = jaxdp.parameter_range(P, count=3, m=(250.0, 1500.0))
    config = LNT._replace(solver=solver)
    r = jaxdp.plan_robust(B, s, config)
    h = B.tf / N
    x0, xf = initial_state(B), goal_state(B)
    us_bar = quintic_inputs(B.q0, B.qf, B.tf, N)
    terminal = lambda us: jax.vmap(lambda p: simulate(x0, us, h, p)[-1] - xf)(s.params)
    expected = _dense_lnt(terminal, us_bar, jnp.asarray(s.weights), h, config.validate())
    np.testing.assert_allclose(r.us, expected, rtol=1e-7, atol=1e-9)
    assert r.xs.shape == (3, N + 1, 12) and r.terminal_error.shape == (3,)
    np.testing.assert_allclose(r.xs[1, -1], simulate(x0, r.us, h, jax.tree.map(
        lambda v: v[1], s.params))[-1], atol=1e-12)


def test_sensitivity_lnt_equals_the_dense_first_order_solution():
    s = jaxdp.parameter_range(P, count=3, m=(250.0, 1500.0))
    r = jaxdp.plan_robust(B, s, LNT, form="sensitivity")
    h = B.tf / N
    x0, xf = initial_state(B), goal_state(B)
    us_bar = quintic_inputs(B.q0, B.qf, B.tf, N)
    centre, sigma = s.mean(), s.spread()["m"]

    def terminal(us):  # (x_N - x_f, sigma d x_N / d m) at the samples' mean
        run = lambda m: simulate(x0, us, h, centre._replace(m=m))[-1]
        x, dx = jax.jvp(run, (centre.m,), (jnp.ones_like(centre.m),))
        return jnp.stack([x - xf, sigma * dx])

    expected = _dense_lnt(terminal, us_bar, jnp.ones(2), h, LNT.validate())
    np.testing.assert_allclose(r.us, expected, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("method", ["lnt", "iterated"])
def test_coincident_samples_give_the_single_model_plan(method):
    config = robust.robust_config(jaxdp.PlannerConfig(steps=N, method=method))
    one = jaxdp.plan(B, P, config)  # with the robust plan's passes
    same = jaxdp.parameter_range(P, count=3, m=(P.m, P.m))
    r = jaxdp.plan_robust(B, same, config)
    np.testing.assert_allclose(r.us, one.us, rtol=0, atol=1e-9 * float(jnp.abs(one.us).max()))
    np.testing.assert_allclose(r.cost, one.cost, rtol=1e-7)
    assert int(r.iterations) == int(one.iterations)
    np.testing.assert_allclose(r.terminal_error, np.full(3, one.terminal_error[-1]), rtol=1e-7)


def test_robust_plan_leaves_less_sway_off_the_design_payload():
    # Judged at the range's ends and between the samples, on the nonlinear model.
    config = jaxdp.PlannerConfig(steps=100)
    s = jaxdp.parameter_range(P, count=4, placement="gauss", m=(250.0, 1500.0))
    r = jaxdp.plan_robust(B, s, config)
    one = jaxdp.plan(B, P, config)
    assert bool(r.finite) and bool(r.converged)
    check = jaxdp.Check(substeps=4, hold_steps=600, hold_substeps=2)
    test_masses = jnp.array([250.0, 600.0, 1100.0, 1500.0])
    residual = lambda us: jax.vmap(lambda m: jaxdp.resimulate(us, B, P._replace(m=m), check)[0]
                                   .residual_sway.max())(test_masses)
    robust_sway, single_sway = residual(r.us), residual(one.us)
    quintic_sway = residual(jaxdp.plan_quintic(B, P, 100)[0])
    assert np.all(robust_sway < 0.1 * single_sway), (robust_sway, single_sway)
    assert np.all(robust_sway < 0.03 * quintic_sway), robust_sway / quintic_sway


def test_vmap_over_maneuvers_equals_a_loop():
    s = jaxdp.parameter_range(P, count=2, m=(250.0, 1500.0))
    config = jaxdp.PlannerConfig(steps=N, passes=3)
    ms = jaxdp.stack_maneuvers([jaxdp.maneuver(n) for n in "ABC"])
    batch = jax.vmap(lambda m: jaxdp.plan_robust(m, s, config))(ms)
    for i, name in enumerate("ABC"):
        one = jaxdp.plan_robust(jaxdp.maneuver(name), s, config)
        # the same arithmetic up to the order of batched floating-point operations
        np.testing.assert_allclose(batch.us[i], one.us, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(batch.terminal_error[i], one.terminal_error, rtol=1e-5,
                                   atol=1e-10)


def test_derivative_in_tf_matches_finite_differences():
    # forward mode, as the minimum-tf search takes it (jax.grad works too, slower to compile);
    # the samples form (the sensitivity form's tf derivative is third-order autodiff, ~170 s
    # to compile on 2 cores: not in the suite)
    form = "samples"
    s = jaxdp.parameter_range(P, count=2, m=(250.0, 1500.0))

    def objective(tf):
        r = jaxdp.plan_robust(B._replace(tf=tf), s, LNT, form=form)
        return jnp.sum(r.terminal_error ** 2) + jnp.sum(r.us ** 2) * 1e-3

    tf, d = jnp.asarray(3.5), 1e-5
    # the central difference from the primal outputs of the same compiled jvp program
    value_and_slope = lambda t: jax.jvp(objective, (t,), (jnp.ones_like(t),))
    grad = value_and_slope(tf)[1]
    fd = (value_and_slope(tf + d)[0] - value_and_slope(tf - d)[0]) / (2 * d)
    np.testing.assert_allclose(grad, fd, rtol=1e-5)
    assert abs(float(grad)) > 0


def test_minimum_tf_search_finds_the_shortest_robust_maneuver():
    # The robust tf_min: its plan feasible on every sample, re-judged sample by sample with
    # the library's check; a little shorter, some sample (or a limit) fails.
    config = jaxdp.PlannerConfig(steps=40, method="lnt")  # LNT: a third of the compile time
    s = jaxdp.parameter_range(P, count=3, m=(250.0, 1500.0))
    settings = jaxdp.TFSearchSettings(rtol=1e-3)
    # jitted: both searches below run one compiled program (called eagerly, search_tf traces
    # and compiles its loop again on every call)
    search = jax.jit(jaxdp.search_tf, static_argnames=("config", "settings", "check_dt"))
    r = search(B, s, config, settings, check_dt=0.02)
    assert int(r.status) == 0, r.status
    tf_min = float(r.tf_min)
    # the single-model tf_min: the design payload in each of the samples, whose plan is the
    # single-model plan (test_coincident_samples_give_the_single_model_plan)
    same = robust.ParameterSamples(s.params._replace(m=np.full(3, P.m)), s.weights, s.varying)
    single = search(B, same, config, settings, check_dt=0.02)
    assert tf_min > float(single.tf_min)  # robustness costs time

    def feasible_on_every_sample(tf):
        m = B._replace(tf=jnp.asarray(tf))
        us = jaxdp.plan_robust(m, s, config).us
        check = jaxdp.Check.with_step(0.02, tf, 40)
        rows = [jax.tree.map(lambda v, i=i: v[i], s.params) for i in range(3)]
        return [bool(jaxdp.check_plan(us, m, p, settings.bounds, check).ok) for p in rows]

    assert all(feasible_on_every_sample(tf_min))
    assert not all(feasible_on_every_sample(tf_min / (1 + 3e-3)))


def test_plan_batch_plans_robustly_and_judges_each_case_with_its_own_payload():
    s = jaxdp.parameter_range(P, count=2, m=(250.0, 1500.0))
    config = jaxdp.PlannerConfig(steps=N, passes=3)
    payloads = np.array([300.0, 900.0, 1400.0])
    ms = jaxdp.stack_maneuvers([jaxdp.maneuver(n) for n in "ABB"])
    scenarios = jaxdp.Scenarios(ms, jnp.asarray(payloads))
    out = jaxdp.plan_batch(scenarios, config, P, samples=s, keep_plans=True, progress=False)
    check = batch_check(scenarios, config)
    for i, name in enumerate("ABB"):
        m = jaxdp.maneuver(name)
        one = jaxdp.plan_robust(m, s, config)
        np.testing.assert_allclose(out.us[i], one.us, rtol=1e-6, atol=1e-9)
        sway = jaxdp.resimulate(out.us[i], m, P._replace(m=payloads[i]), check)[0].residual_sway
        np.testing.assert_allclose(out.residual_sway[i], sway, rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(out.terminal_error[i], np.max(one.terminal_error),
                                   rtol=1e-5)
    np.testing.assert_array_equal(out.us[1], out.us[2])  # the payload is not the plan's
    assert not np.allclose(out.residual_sway[1], out.residual_sway[2])


def test_a_robust_plan_defaults_to_more_passes_and_keeps_converged_results():
    """With `passes` None the iterated method runs up to `ROBUST_PASSES` for a robust plan
    (the plain plan's 8 otherwise), the same plan as when they are given; a plan that
    converges within 8 passes is the same with either cap."""
    from jaxdp.planning.robust import ROBUST_PASSES, robust_config

    assert robust_config(jaxdp.PlannerConfig()).passes == ROBUST_PASSES == 32
    assert robust_config(jaxdp.PlannerConfig(passes=5)).passes == 5
    assert robust_config(jaxdp.PlannerConfig(method="lcsi")).passes == 4
    samples = jaxdp.parameter_range(m=(250.0, 1500.0), count=3)
    m = jaxdp.maneuver("B")
    default = jaxdp.plan_robust(m, samples, jaxdp.PlannerConfig(steps=40))
    assert default.cost.shape == (ROBUST_PASSES,)
    given = jaxdp.plan_robust(m, samples, jaxdp.PlannerConfig(steps=40, passes=32))
    np.testing.assert_array_equal(default.us, given.us)
    assert bool(default.converged) and int(default.iterations) <= 8
    eight = jaxdp.plan_robust(m, samples, jaxdp.PlannerConfig(steps=40, passes=8))
    np.testing.assert_allclose(default.us, eight.us, rtol=0, atol=1e-13)


# --- balancing the samples ---------------------------------------------------------------


def test_sample_residuals_are_the_residual_sway_over_the_quintics_on_each_crane():
    # vmapped over the samples against a loop over their cranes: the plan's residual sway
    # (jaxdp.resimulate) over the quintic's (jaxdp.plan_quintic) on each.
    s = jaxdp.parameter_range(P, count=3, placement="lobatto", m=(250.0, 1500.0))
    plan = jaxdp.plan(B, P, LNT)
    check = jaxdp.Check(substeps=4, hold_steps=300, hold_substeps=4)
    ratios = np.asarray(sample_residuals(plan.us, B, s, check))
    q_us, _ = jaxdp.plan_quintic(B, P, N)
    for k, mass in enumerate(np.asarray(s.params.m)):
        crane = P._replace(m=float(mass))
        left = lambda us: float(jnp.max(jaxdp.resimulate(us, B, crane, check)[0].residual_sway))
        np.testing.assert_allclose(ratios[k], left(plan.us) / left(q_us), rtol=1e-9)
    # the 495 kg plan leaves a large part of the quintic's at 250 kg, less at 875 and 1500 kg
    assert ratios[0] > 0.2 and np.all(ratios[1:] < ratios[0]) and np.all(ratios < 1.0), ratios


def test_balance_moves_weight_to_the_worst_served_samples():
    s = jaxdp.parameter_range(P, count=3, placement="lobatto", m=(250.0, 1500.0))
    w = np.asarray(s.weights)
    same = robust.balance(s, np.array([0.2, 0.2, 0.2]))
    np.testing.assert_allclose(same.weights, w, rtol=1e-15)
    moved = robust.balance(s, np.array([0.4, 0.1, 0.1]), power=1.0)
    expected = w * np.array([4.0, 1.0, 1.0])
    np.testing.assert_allclose(moved.weights, expected / expected.sum(), rtol=1e-14)
    np.testing.assert_array_equal(moved.params.m, s.params.m)
    assert moved.varying == s.varying
    np.testing.assert_allclose(robust.balance(s, np.array([0.4, 0.1, 0.1]), power=0.0).weights, w)
    with pytest.raises(jaxdp.SettingError) as e:
        robust.balance(s, np.array([0.1, 0.2]))
    assert e.value.name == "ratios"
    with pytest.raises(jaxdp.SettingError) as e:
        robust.balance(s, np.array([0.1, 0.0, 0.2]))
    assert e.value.name == "ratios"
    with pytest.raises(jaxdp.SettingError) as e:
        robust.balance(s, np.array([0.1, 0.1, 0.2]), power=-1.0)
    assert e.value.name == "power"


def test_a_balanced_round_lowers_the_worst_sample():
    # Lobatto's end weights are small: the robust plan serves an end worst; one round of
    # reweighting lowers the worst sample's residual. Zero rounds is the planner's plan.
    s = jaxdp.parameter_range(P, count=3, placement="lobatto", m=(250.0, 1500.0))
    planner = lambda samples: jaxdp.plan_robust(B, samples, LNT)
    first, kept = plan_balanced(planner, B, s, rounds=0)
    np.testing.assert_array_equal(first.us, planner(s).us)
    assert kept is s
    before = np.asarray(sample_residuals(first.us, B, s))
    balanced, moved = plan_balanced(planner, B, s, rounds=1)
    after = np.asarray(sample_residuals(balanced.us, B, s))
    assert after.max() < before.max(), (before, after)
    worst = int(np.argmax(before))
    assert moved.weights[worst] > s.weights[worst]
    with pytest.raises(jaxdp.SettingError) as e:
        plan_balanced(planner, B, s, rounds=-1)
    assert e.value.name == "rounds"
