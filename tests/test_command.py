"""Joint commands from a plan: exact trajectory, 60 Hz samples, hold, linear and cubic
interpolation."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.model.maneuvers import initial_state
from jaxdp.planning.nominal import quintic
from jaxdp.simulator.command import (
    COMMAND_CSV_COLUMNS,
    CommandedTrajectory,
    between_samples,
    command_at,
    joint_trajectory,
    read_command_csv,
    resample,
    write_command_csv,
)

P = jaxdp.CraneParams()
Q, QD = [0, 2, 4, 6], [1, 3, 5, 7]


@functools.cache
def _quintic_plan(name, steps, tf=None):
    """plan_quintic (us, xs), computed once per case for the whole module."""
    return jaxdp.plan_quintic(jaxdp.maneuver(name, tf=tf), P, steps=steps)


def _random_plan(n=40, seed=0, name="B"):
    m = jaxdp.maneuver(name)
    us = jax.random.normal(jax.random.PRNGKey(seed), (n, 4), jnp.float64) * 0.3
    return us, m


def test_joint_trajectory_matches_simulate_on_the_grid():
    for name in "ABC":
        us, m = _random_plan(name=name)
        n = us.shape[0]
        h = m.tf / n
        xs = jaxdp.simulate(initial_state(m), us, h, P)
        t = jnp.arange(n + 1) * h
        q, qd, qdd = joint_trajectory(us, m, t)
        np.testing.assert_allclose(q, xs[:, Q], rtol=0, atol=1e-12)
        np.testing.assert_allclose(qd, xs[:, QD], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(qdd[:-1], us)
        np.testing.assert_array_equal(qdd[-1], 0.0)


def test_joint_trajectory_is_c1_across_step_boundaries_and_holds_after_tf():
    us, m = _random_plan()
    jt = jax.jit(joint_trajectory)  # one compile per shape instead of op-by-op dispatch
    n = us.shape[0]
    h = float(m.tf) / n
    tk = np.arange(1, n) * h
    eps = 1e-9
    ql, qdl, _ = jt(us, m, tk - eps)
    qr, qdr, qddr = jt(us, m, tk + eps)
    # jumps across a boundary are O(eps * rate) and O(eps * accel), nothing O(1)
    assert np.abs(qr - ql).max() < 1e-8
    assert np.abs(qdr - qdl).max() < 1e-8
    np.testing.assert_array_equal(qddr, us[1:])
    # qd is the derivative of q (autodiff in t) and qdd that of qd
    t = jnp.linspace(0.0, float(m.tf), 57)[1:-1] + 1e-4
    dq = jax.jit(jax.vmap(jax.jacfwd(lambda s: joint_trajectory(us, m, s)[0])))(t)
    ddq = jax.jit(jax.vmap(jax.jacfwd(lambda s: joint_trajectory(us, m, s)[1])))(t)
    q, qd, qdd = jt(us, m, t)
    np.testing.assert_allclose(dq, qd, atol=1e-12)
    np.testing.assert_allclose(ddq, qdd, atol=1e-12)
    # before 0: start at rest; after tf: final position, zero rate and acceleration
    qb, qdb, qddb = jt(us, m, jnp.array([-1.0, -1e-3]))
    np.testing.assert_allclose(qb, np.broadcast_to(m.q0, (2, 4)), atol=0)
    assert not np.any(qdb) and not np.any(qddb)
    qf, _, _ = jt(us, m, m.tf)
    qa, qda, qdda = jt(us, m, m.tf + jnp.array([1e-6, 1.0, 100.0]))
    np.testing.assert_allclose(qa, np.broadcast_to(qf, (3, 4)), atol=0)
    assert not np.any(qda) and not np.any(qdda)
    # shapes follow t
    assert jt(us, m, 0.5)[0].shape == (4,)
    assert jt(us, m, jnp.zeros((2, 3)))[1].shape == (2, 3, 4)


def test_joint_trajectory_differentiable_in_tf():
    us, m = _random_plan(n=10)

    def f(tf):
        return joint_trajectory(us, m._replace(tf=tf), jnp.array([0.7, 2.9]))[0].sum()

    g = jax.grad(f)(m.tf)
    e = 1e-6
    fd = (f(m.tf + e) - f(m.tf - e)) / (2 * e)
    np.testing.assert_allclose(g, fd, rtol=1e-6)


@pytest.mark.parametrize(
    "rate, duration, count", [(60.0, None, 210), (1 / 0.0167, None, 210), (60.0, 5.0, 300)]
)
def test_resample_times_and_endpoint(rate, duration, count):
    m = jaxdp.maneuver("B")
    us, xs = _quintic_plan("B", 350)
    s = resample(us, m, rate_hz=rate, duration=duration)
    assert isinstance(s, CommandedTrajectory)
    assert s.t.shape == (count + 1,)
    assert s.q.shape == s.qd.shape == (count + 1, 4)
    np.testing.assert_allclose(s.t, np.arange(count + 1) / rate, rtol=0, atol=1e-15)
    assert s.t[-1] >= float(m.tf) - 1e-12 and s.t[-2] < (duration or float(m.tf))
    # the last sample is the plan's final position, at rest
    np.testing.assert_allclose(s.q[-1], xs[-1, Q], atol=1e-12)
    np.testing.assert_allclose(s.q[-1], m.qf, atol=1e-9)
    assert np.abs(s.qd[-1]).max() < 1e-12
    q, qd, _ = joint_trajectory(us, m, s.t)
    np.testing.assert_array_equal(s.q, q)
    np.testing.assert_array_equal(s.qd, qd)


def test_resample_period_not_dividing_tf_ends_at_final_position():
    m = jaxdp.maneuver("A", tf=3.51)
    us, xs = _quintic_plan("A", 351, 3.51)
    s = resample(us, m)  # 3.51 * 60 = 210.6 -> samples 0 .. 211, the last at 3.5167 s > tf
    assert s.t.shape == (212,)
    assert s.t[-2] < 3.51 < s.t[-1]
    np.testing.assert_allclose(s.q[-1], xs[-1, Q], atol=1e-12)
    assert not np.any(s.qd[-1])


@functools.cache
def _plan_and_samples():
    m = jaxdp.maneuver("C")
    us, _ = _quintic_plan("C", 350)
    return us, m, resample(us, m)


def test_hold_is_piecewise_constant_and_equals_samples():
    us, m, s = _plan_and_samples()
    c = command_at(s.t, s, "hold")
    np.testing.assert_array_equal(c.q, s.q)
    np.testing.assert_array_equal(c.qd[:-1], s.qd[:-1])
    np.testing.assert_array_equal(c.qd[-1], 0.0)
    # every 1 ms step inside [t_j, t_{j+1}) gives sample j
    t = jnp.arange(0, 4000) * 1e-3
    c = command_at(t, s, "hold")
    j = np.minimum(np.floor(np.asarray(t) * 60.0 + 1e-9).astype(int), s.t.shape[0] - 1)
    np.testing.assert_array_equal(c.q, np.asarray(s.q)[j])
    inside = np.asarray(t) < float(s.t[-1])
    np.testing.assert_array_equal(c.qd[inside], np.asarray(s.qd)[j[inside]])
    assert not np.any(c.qd[~inside])
    # physics time accumulated by t += 1 ms (as a simulator does) drifts by round-off below the
    # sample times it meets (every 50 ms); it still selects the sample it is at
    t_acc = np.concatenate([[0.0], np.cumsum(np.full(3999, 1e-3))])
    assert np.any(t_acc[::50] < np.arange(80) * 0.05)  # the drift is there
    np.testing.assert_array_equal(command_at(t_acc, s, "hold").q, np.asarray(s.q)[j])
    # before the first sample: first sample at zero rate
    c0 = command_at(jnp.array([-0.5]), s, "hold")
    np.testing.assert_array_equal(c0.q[0], s.q[0])
    assert not np.any(c0.qd)


def test_linear_is_continuous_and_exact_at_samples():
    us, m, s = _plan_and_samples()
    c = command_at(s.t, s, "linear")
    np.testing.assert_allclose(c.q, s.q, rtol=0, atol=1e-14)
    eps = 1e-10
    inner = s.t[1:-1]
    left = command_at(inner - eps, s, "linear").q
    right = command_at(inner + eps, s, "linear").q
    assert np.abs(right - left).max() < 1e-8
    # the rate is the segment's slope, and the derivative of the position
    t = jnp.linspace(0.001, 3.49, 333)
    c = command_at(t, s, "linear")
    dq = jax.jit(jax.vmap(jax.jacfwd(lambda x: command_at(x, s, "linear").q)))(t)
    np.testing.assert_allclose(dq, c.qd, atol=1e-10)
    # beyond the last sample: final position at rest
    c = command_at(jnp.array([3.5, 4.0, 10.0]), s, "linear")
    np.testing.assert_allclose(c.q, np.broadcast_to(s.q[-1], (3, 4)), atol=0)
    assert not np.any(c.qd)


def test_cubic_is_c1_exact_at_samples_and_reproduces_a_cubic():
    us, m, s = _plan_and_samples()
    c = command_at(s.t, s, "cubic")
    np.testing.assert_allclose(c.q, s.q, rtol=0, atol=1e-14)
    np.testing.assert_allclose(c.qd[:-1], s.qd[:-1], rtol=0, atol=1e-13)
    eps = 1e-9
    inner = s.t[1:-1]
    for field in ("q", "qd"):  # the rate too is continuous across the samples (C1)
        left = getattr(command_at(inner - eps, s, "cubic"), field)
        right = getattr(command_at(inner + eps, s, "cubic"), field)
        assert np.abs(right - left).max() < 1e-6, field
    t = jnp.linspace(0.001, 3.49, 333)
    dq = jax.jit(jax.vmap(jax.jacfwd(lambda x: command_at(x, s, "cubic").q)))(t)
    np.testing.assert_allclose(dq, command_at(t, s, "cubic").qd, atol=1e-10)
    # the Hermite cubic through a cubic's values and slopes is that cubic
    p = lambda x: 0.3 - 0.7 * x + 1.1 * x**2 - 0.4 * x**3
    dp = lambda x: -0.7 + 2.2 * x - 1.2 * x**2
    w = np.linspace(0.0, 1.0, 11)
    q, qd = between_samples(p(0.5), dp(0.5), p(0.75), dp(0.75), w, 0.25, "cubic")
    np.testing.assert_allclose(q, p(0.5 + 0.25 * w), atol=1e-14)
    np.testing.assert_allclose(qd, dp(0.5 + 0.25 * w), atol=1e-13)


@pytest.mark.parametrize("name", ["A", "C"])
def test_cubic_60hz_command_of_quintic_plan_leaves_only_the_plans_own_drift(name):
    # Against the exact quintic the cubic command's error is the plan's own drift (the last two
    # terms of the linear test's bound) plus the Hermite error on the plan's piecewise
    # quadratic, at most dt^2 / 8 times its acceleration's jumps (h max|q^(3)|); its rate is
    # two orders closer than the linear command's segment slope.
    m = jaxdp.maneuver(name)
    n = 350
    us, _ = _quintic_plan(name, n)
    s = resample(us, m)
    t = jnp.arange(0, 4001) * 1e-3
    q_star, qd_star, _ = quintic(m.q0, m.qf, m.tf, t)
    tf, dt, h = float(m.tf), 1 / 60, float(m.tf) / n
    dq = np.abs(np.asarray(m.qf - m.q0))
    a2, a3, a4 = 10 / math.sqrt(3) * dq / tf**2, 60 * dq / tf**3, 360 * dq / tf**4
    bound = h**2 / 12 * a2 + h**3 * (tf * a4 + 1.5 * a3) / 12 + dt**2 / 8 * h * a3
    cubic, linear = command_at(t, s, "cubic"), command_at(t, s, "linear")
    err = np.abs(np.asarray(cubic.q - q_star)).max(axis=0)
    assert np.all(err <= bound), (err, bound)
    rate_err = np.abs(np.asarray(cubic.qd - qd_star)).max(axis=0)
    rate_err_linear = np.abs(np.asarray(linear.qd - qd_star)).max(axis=0)
    moving = dq > 0
    assert np.all(rate_err[moving] < 0.01 * rate_err_linear[moving]), (rate_err, rate_err_linear)


@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_linear_60hz_command_of_quintic_plan_is_close_to_exact_quintic(name):
    """Bound: dt^2/8 max|q''| (interpolation of the plan at the 60 Hz period dt)
    + h^2/12 max|q''| + h^3 (tf max|q''''| + 1.5 max|q'''|) / 12 (the plan's drift, h = tf / N)."""
    m = jaxdp.maneuver(name)
    n = 350
    us, _ = _quintic_plan(name, n)
    s = resample(us, m)
    t = jnp.arange(0, 4001) * 1e-3
    c = command_at(t, s, "linear")
    q_star, _, _ = quintic(m.q0, m.qf, m.tf, t)
    err = np.abs(np.asarray(c.q - q_star)).max(axis=0)
    tf, dt, h = float(m.tf), 1 / 60, float(m.tf) / n
    dq = np.abs(np.asarray(m.qf - m.q0))
    a2, a3, a4 = 10 / math.sqrt(3) * dq / tf**2, 60 * dq / tf**3, 360 * dq / tf**4
    bound = dt**2 / 8 * a2 + h**2 / 12 * a2 + h**3 * (tf * a4 + 1.5 * a3) / 12
    assert np.all(err <= bound), (err, bound)
    assert np.all(err >= 0.5 * bound * (dq > 0)), (err, bound)  # the bound is tight, not vacuous
    # the hold command lags by up to one period: its error is O(dt max|q'|), much larger
    hold = command_at(t, s, "hold")
    err_hold = np.abs(np.asarray(hold.q - q_star)).max(axis=0)
    assert np.all(err_hold <= dt * 1.875 * dq / tf + 1e-12)
    assert np.all(err_hold[dq > 0] > 10 * err[dq > 0])


def test_jit_and_vmap_over_a_batch_of_plans():
    names = "ABC"
    ms = [jaxdp.maneuver(k) for k in names]
    us = jnp.stack([_quintic_plan(k, 50)[0] for k in names])
    batch = jax.tree.map(lambda *x: jnp.stack(x), *ms)
    t = jnp.arange(0, 4000) * 1e-3

    @jax.jit
    def run(us, m):
        s = resample(us, m, rate_hz=60.0, duration=3.5)
        return s, command_at(t, s, "linear"), command_at(t, s, "hold")

    s, lin, hold = jax.vmap(run)(us, batch)
    assert s.q.shape == (3, 211, 4)
    assert lin.q.shape == hold.qd.shape == (3, 4000, 4)
    for i, m in enumerate(ms):
        si = resample(us[i], m)
        np.testing.assert_allclose(s.q[i], si.q, atol=1e-13)
        np.testing.assert_allclose(lin.q[i], command_at(t, si, "linear").q, atol=1e-13)
        np.testing.assert_allclose(hold.q[i], command_at(t, si, "hold").q, atol=1e-13)
    # a closed-over (concrete) maneuver needs no duration under jit; a scalar command_at in a
    # scan over 1 ms physics steps is differentiable in the plan
    m = ms[2]

    def f(u):
        samples = resample(u, m)

        def step(c, k):
            return c + jnp.sum(command_at(k * 1e-3, samples, "hold").q), None

        return jax.lax.scan(step, 0.0, jnp.arange(4000))[0]

    g = jax.jit(jax.grad(f))(us[2])
    assert g.shape == (50, 4) and np.all(np.isfinite(g)) and np.any(g != 0)
    # jitted joint_trajectory with tf traced
    f = jax.jit(jax.vmap(joint_trajectory, in_axes=(0, 0, None)))
    q, _, _ = f(us, batch, t)
    np.testing.assert_allclose(q[1], joint_trajectory(us[1], ms[1], t)[0], atol=1e-13)


def test_csv_round_trip(tmp_path):
    us, m, s = _plan_and_samples()
    path = tmp_path / "command.csv"
    write_command_csv(path, s)
    lines = path.read_text().splitlines()
    header = "time_s,th1_deg,th2_deg,th3_deg,d4_m"
    assert lines[0] == header and tuple(lines[0].split(",")) == COMMAND_CSV_COLUMNS
    assert len(lines) == 1 + s.t.shape[0]
    # the file is in degrees and metres (a person reads it); read back, SI again
    last = np.array([float(v) for v in lines[-1].split(",")])
    np.testing.assert_allclose(last[1:], np.r_[np.degrees(s.q[-1][:3]), s.q[-1][3]], rtol=1e-15)
    back = read_command_csv(path)
    np.testing.assert_array_equal(back.t, np.asarray(s.t))
    np.testing.assert_allclose(back.q, np.asarray(s.q), rtol=1e-15, atol=1e-16)
    np.testing.assert_allclose(back.qd[:-1], command_at(s.t, s, "linear").qd[:-1], atol=1e-9)


def test_bad_input_raises_value_error_naming_the_parameter(tmp_path):
    us, m, s = _plan_and_samples()
    for rate in (0.0, -60.0, float("nan")):
        with pytest.raises(ValueError, match="rate_hz"):
            resample(us, m, rate_hz=rate)
    # an array rate: the library's ValueError, or, under pytest, the shape-and-type check's
    # TypeError first (jaxtyping, pyproject.toml); both name the parameter
    with pytest.raises((ValueError, TypeError), match="rate_hz"):
        resample(us, m, rate_hz=jnp.array(60.0))
    with pytest.raises(ValueError, match="duration"):
        resample(us, m, duration=1.0)
    with pytest.raises(ValueError, match="duration"):
        resample(us, m, duration=-1.0)
    with pytest.raises(ValueError, match="duration"):
        jax.jit(resample)(us, m)
    with pytest.raises(ValueError, match="us"):
        joint_trajectory(us[:, :3], m, 0.0)
    with pytest.raises(ValueError, match="us"):
        resample(us[0], m)
    with pytest.raises(ValueError, match="q0"):
        joint_trajectory(us, m._replace(q0=m.q0[:3]), 0.0)
    with pytest.raises(ValueError, match="tf"):
        joint_trajectory(us, m._replace(tf=jnp.ones(2)), 0.0)
    with pytest.raises(ValueError, match="mode"):
        command_at(0.0, s, "spline")
    with pytest.raises(ValueError, match="samples.q"):
        command_at(0.0, s._replace(q=s.q[:, :3]), "hold")
    with pytest.raises(ValueError, match="samples.qd"):
        command_at(0.0, s._replace(qd=s.qd[:-1]), "linear")
    with pytest.raises(ValueError, match="samples.t"):
        command_at(0.0, CommandedTrajectory(s.t[:1], s.q[:1], s.qd[:1]), "linear")
    with pytest.raises(ValueError, match="samples.q"):
        write_command_csv(tmp_path / "x.csv", s._replace(q=s.q[:-1]))
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="path"):
        read_command_csv(bad)
