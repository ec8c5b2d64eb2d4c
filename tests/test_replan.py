"""Receding-horizon replanning and payload estimation (`jaxdp.control`): the first tick is the
planner, a warm-started tick equals a cold one, an exact loop keeps the plan, the estimate
converges on a noiseless run, the loop recovers a payload the plan was not told, vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.control import (
    EstimatorConfig,
    ReplanConfig,
    Sensor,
    estimate_payload,
    grid_of,
    loop_grid,
    open_loop,
    replan_tick,
    replanning,
    run_controller,
)
from jaxdp.control.replan import interpolate_inputs, resample_inputs
from jaxdp.model.maneuvers import initial_state
from jaxdp.planning.nominal import quintic_inputs

P = jaxdp.CraneParams()
B = jaxdp.maneuver("B")
N = 100
SENSOR = Sensor()
QUIET = Sensor(noise_deg=0.0, noise_rate_deg_s=0.0)
SUB, TICKS = loop_grid(3.5, SENSOR)
TICK_SOLVER = jaxdp.PlannerConfig(steps=50, method="lnt")
# replan_tick is a plain function: jitted here, the ticks of one planner and one kind of guess
# share a compilation
tick_jit = jax.jit(replan_tick, static_argnames=("config",))


@pytest.fixture(scope="module")
def planned():
    return jaxdp.plan(B, P, jaxdp.PlannerConfig(steps=N))


def _loop(plan_us, true_mass, sensor=SENSOR, config=ReplanConfig(planner=TICK_SOLVER), key=0):
    grid = grid_of(B, sensor, SUB, jnp.float64)
    controller = replanning(plan_us, B, P, grid, sensor, config)
    return run_controller(B, controller, plan_us, P, P._replace(m=true_mass), jax.random.key(key),
                          sensor, substeps=SUB, ticks=TICKS)


def test_a_cold_tick_at_the_start_is_the_planner(planned):
    # from x_0 at t = 0 on the plan's crane, the tick's problem is the plan's (eq. 27)
    config = jaxdp.PlannerConfig(steps=N).validate()
    tick = tick_jit(B, initial_state(B), 0.0, None, P, config)
    np.testing.assert_allclose(tick.us, planned.us, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(tick.h, planned.h, rtol=1e-15)


def test_a_warm_started_tick_equals_a_cold_one(planned):
    # Mid-maneuver on the 1500 kg crane under the 495 kg plan: the last tick's solution,
    # executed for one tick and the sway nudged (what a sensor sees), warm-starts this tick.
    # The iterated method from it and from the quintic reach the same optimum, and one pass
    # from it lands far nearer that optimum than one pass from the quintic.
    heavy = P._replace(m=1500.0)
    config = jaxdp.PlannerConfig(steps=60, method="iterated", passes=12, tol=1e-12).validate()
    k = int(1.4 / float(planned.h))
    t_prev = k * planned.h
    x_prev = jaxdp.simulate(initial_state(B), planned.us[:k], planned.h, heavy)[-1]
    prev = tick_jit(B, x_prev, t_prev, None, heavy, config)
    tick = 1.0 / 60
    t = t_prev + tick
    x = jaxdp.simulate(x_prev, resample_inputs(prev.us, prev.start, prev.h,
                                              t_prev + (jnp.arange(10) + 0.5) * tick / 10),
                       tick / 10, heavy)[-1]
    x = x.at[8].add(jnp.deg2rad(0.05)).at[11].add(jnp.deg2rad(0.1))
    h = (3.5 - t) / 60
    guess = resample_inputs(prev.us, prev.start, prev.h, t + (jnp.arange(60) + 0.5) * h)
    cold = tick_jit(B, x, t, None, heavy, config)
    warm = tick_jit(B, x, t, guess, heavy, config)
    scale = float(jnp.max(jnp.abs(cold.us)))
    np.testing.assert_allclose(warm.us, cold.us, atol=1e-6 * scale)
    np.testing.assert_allclose(warm.cost, cold.cost, rtol=1e-8)
    assert bool(cold.converged) and bool(warm.converged)
    one = config._replace(passes=1)
    gap = lambda g: float(tick_jit(B, x, t, g, heavy, one).cost - cold.cost)
    # the quintic's inputs from t: the cold start's first guess (guess=None), given
    # explicitly so that both one-pass ticks share a compilation
    quintic = quintic_inputs(B.q0, B.qf, B.tf, 60, start=t)
    assert 0 <= gap(guess) < 1e-3 * gap(quintic), (gap(guess), gap(quintic))
    # and the tick really replans: the 495 kg plan's rest is not the optimum at 1500 kg
    rest = resample_inputs(planned.us, 0.0, planned.h, t + (jnp.arange(60) + 0.5) * h)
    assert float(jnp.max(jnp.abs(rest - cold.us))) > 1e-2 * scale


def test_an_exact_loop_keeps_the_plan(planned):
    # Exact model, exact sensor, no estimation: every tick replans the rest of the plan's own
    # problem from the plan's own state (the principle of optimality), so the loop leaves what
    # the plan leaves, far below the quintic.
    exact = ReplanConfig(planner=jaxdp.PlannerConfig(steps=N, passes=4), estimate=False,
                         observer="fixed", observer_gain=1.0)
    run = _loop(planned.us, 495.0, QUIET, exact)
    q_us, _ = jaxdp.plan_quintic(B, P, N)
    quintic = run_controller(B, open_loop(q_us, grid_of(B, QUIET, SUB)), q_us, P, P,
                             jax.random.key(0), QUIET, substeps=SUB, ticks=TICKS)
    assert bool(run.finite)
    assert bool(jnp.all(run.info["replanned"][: int((3.5 - 0.25) * 60)]))
    assert float(jnp.max(run.residual_sway)) < 2e-3 * float(jnp.max(quintic.residual_sway))
    # what it applies is the plan, up to the held inputs' change of grid
    moving = run.t[:-1] < 3.5
    rms = lambda a: float(jnp.sqrt(jnp.mean(a[moving] ** 2)))
    assert rms(run.correction) < 0.05 * rms(run.u), (rms(run.correction), rms(run.u))


def test_the_payload_estimate_converges_on_a_noiseless_run():
    # The quintic executed open loop on a 1200 kg crane, its sway sampled exactly one tick
    # late: the estimator (told 495 kg for everything else) finds 1200 kg, up to the
    # third-order error of its expansion about the nearest candidate (1154 kg). On 210 steps,
    # one per tick, the joints' acceleration is constant between samples, as the estimator
    # assumes; on other grids it is smeared over a tick.
    for steps, rtol in ((210, 5e-5), (N, 1e-3)):
        q_us, _ = jaxdp.plan_quintic(B, P, steps)
        grid = grid_of(B, QUIET, SUB, jnp.float64)
        run = run_controller(B, open_loop(q_us, grid), q_us, P, P._replace(m=1200.0),
                             jax.random.key(0), QUIET, substeps=SUB, ticks=TICKS)
        ticks_x = run.x[:-1:SUB]  # the true state at each tick
        delayed = jnp.concatenate([ticks_x[:1], ticks_x[:-1]], axis=0)  # latency 1
        masses = estimate_payload(run.x[0], delayed, P, grid, QUIET)
        assert abs(float(masses[0]) - 875.0) < 1e-9  # the prior: the range's middle
        np.testing.assert_allclose(float(masses[60]), 1200.0, rtol=2e-2)  # after one second
        np.testing.assert_allclose(float(masses[-1]), 1200.0, rtol=rtol)


def test_replanning_recovers_a_payload_the_plan_was_not_told(planned):
    q_us, _ = jaxdp.plan_quintic(B, P, N)
    heavy = P._replace(m=1500.0)
    grid = grid_of(B, SENSOR, SUB)
    quintic = run_controller(B, open_loop(q_us, grid), q_us, P, heavy, jax.random.key(0),
                             SENSOR, substeps=SUB, ticks=TICKS).residual_sway.max()
    plan_only = run_controller(B, open_loop(planned.us, grid), planned.us, P, heavy,
                               jax.random.key(0), SENSOR, substeps=SUB, ticks=TICKS
                               ).residual_sway.max()
    run = _loop(planned.us, 1500.0)  # 0.1 deg noise, one tick late
    blind = _loop(planned.us, 1500.0, config=ReplanConfig(planner=TICK_SOLVER, estimate=False))
    closed = run.residual_sway.max()
    assert plan_only > 0.1 * quintic
    assert closed < 0.01 * quintic and closed < 0.05 * plan_only, (closed, plan_only, quintic)
    assert closed < blind.residual_sway.max()  # the estimate is what makes it
    np.testing.assert_allclose(float(run.info["mass"][-1]), 1500.0, rtol=0.02)
    assert not bool(jnp.any(run.info["replanned"][-30:]))  # min_horizon: the last plan ran out


def test_vmap_over_payload_equals_a_loop(planned):
    cfg = ReplanConfig(planner=jaxdp.PlannerConfig(steps=20, passes=1))
    one = jax.jit(lambda w: _loop(planned.us, w, config=cfg).residual_sway)
    masses = jnp.array([300.0, 1200.0])
    batch = jax.vmap(one)(masses)
    for i in range(2):
        np.testing.assert_allclose(batch[i], one(masses[i]), rtol=1e-8)


@pytest.mark.parametrize("settings, name", [
    (ReplanConfig(min_horizon=0.0), "min_horizon"),
    (ReplanConfig(observer_gain=0.0), "observer_gain"),
    (ReplanConfig(observer_gain=1.5), "observer_gain"),
    (ReplanConfig(interpolation="cubic"), "interpolation"),
    (ReplanConfig(observer="luenberger"), "observer"),
    (ReplanConfig(process_noise=0.0), "process_noise"),
    (ReplanConfig(bias_noise=-0.1), "bias_noise"),
    (ReplanConfig(planner=jaxdp.PlannerConfig(steps=1)), "steps"),
    (EstimatorConfig(low=0.0), "low"), (EstimatorConfig(high=200.0), "high"),
    (EstimatorConfig(candidates=1), "candidates"),
    (EstimatorConfig(noise_floor_deg=0.0), "noise_floor_deg"),
])
def test_bad_settings_name_the_field(settings, name):
    with pytest.raises(jaxdp.SettingError) as e:
        settings.validate()
    assert e.value.name == name


def test_interpolated_inputs_pass_the_midpoints_and_keep_the_velocity_change():
    """The linear reading of held inputs: equal to them at the steps' midpoints, held outside
    the first and last midpoints, linear between, and with the same integral over the horizon
    (the joints' velocity change), on a fine grid independent of the steps."""
    us = jnp.asarray(np.random.default_rng(0).normal(size=(7, 4)))
    start, h = 0.3, 0.25
    mids = start + (jnp.arange(7) + 0.5) * h
    np.testing.assert_allclose(interpolate_inputs(us, start, h, mids), us, atol=1e-14)
    np.testing.assert_allclose(interpolate_inputs(us, start, h, jnp.array([start, start + 0.1])),
                               jnp.stack([us[0], us[0]]), atol=1e-14)
    halfway = interpolate_inputs(us, start, h, (mids[2:3] + mids[3:4]) / 2)[0]
    np.testing.assert_allclose(halfway, (us[2] + us[3]) / 2, atol=1e-14)
    n = 7 * 4000
    t = start + (jnp.arange(n) + 0.5) * (7 * h / n)  # midpoint rule, exact for linear pieces
    integral = interpolate_inputs(us, start, h, t).sum(axis=0) * (7 * h / n)
    np.testing.assert_allclose(integral, us.sum(axis=0) * h, rtol=1e-9, atol=1e-12)


def test_the_kalman_covariance_settles_at_the_riccati_solution():
    """The filter's recursion (`jaxdp.control.observer`) on a fixed linear system, the sway
    linearized at rest at maneuver B's goal over one tick, settles at the steady state of the
    discrete algebraic Riccati equation (SciPy's solver, an independent solution) for a
    sample of every state, and its gain is that steady state's."""
    import scipy.linalg

    from jaxdp.control import observer
    from jaxdp.control.loop import predict_forward
    from jaxdp.model import state

    x_goal = jaxdp.model.maneuvers.goal_state(B)
    tick = SUB * (1.0 / (60.0 * SUB))
    zero = jnp.zeros((SUB, 4))
    F = jax.jacfwd(lambda s: predict_forward(x_goal.at[state.SWAY].set(s), zero, tick / SUB,
                                             P)[state.SWAY])(x_goal[state.SWAY])
    Q = observer.process_noise(0.1, tick)
    R = observer.sensor_noise(SENSOR.sigma()[state.SWAY])
    cov = jnp.zeros((4, 4))
    for _ in range(3000):  # about 50 s of ticks: far past the filter's settling
        cov = observer.kalman_predict(observer.kalman_correct(cov, R)[1], F, Q)
    # the prior covariance's Riccati equation: X = F X F' - F X (X + R)^-1 X F' + Q
    X = scipy.linalg.solve_discrete_are(np.asarray(F).T, np.eye(4), np.asarray(Q), np.asarray(R))
    np.testing.assert_allclose(cov, X, rtol=1e-6, atol=1e-6 * np.abs(X).max())
    gain, _ = observer.kalman_correct(cov, R)
    np.testing.assert_allclose(gain, X @ np.linalg.inv(X + np.asarray(R)), rtol=1e-6, atol=1e-9)
    assert bool(jnp.all(jnp.linalg.eigvalsh(observer.kalman_correct(cov, R)[1]) > 0))


def test_the_kalman_observer_tracks_the_sway_closer_than_the_sensor_and_the_fixed_gain(planned):
    """On the plan's own crane with 0.1 deg (deg/s) of noise one tick late, the state the
    replanner starts from, against the true sway at each tick: the Kalman filter's angles
    (process noise 0.01 deg/s^2/sqrt(Hz)) are several times closer than the samples, and
    closer than the fixed-gain observer's (gain 0.01; measured 0.0018 against 0.0064 deg)."""
    from jaxdp.model import state

    errors = {}
    for kind in ("kalman", "fixed"):
        cfg = ReplanConfig(planner=TICK_SOLVER, estimate=False, observer=kind,
                           process_noise=0.01, observer_gain=0.01)
        run = _loop(planned.us, 495.0, config=cfg, key=3)
        true = run.x[:-1:SUB][:, state.SWAY]  # at each tick
        est = run.info["sway"]
        assert est.shape == true.shape
        settled = slice(60, None)  # after a second
        errors[kind] = np.sqrt(np.mean(np.asarray(est - true)[settled] ** 2, axis=0))
    noise = SENSOR.noise_deg * np.pi / 180
    angles = [0, 2]
    assert np.all(errors["kalman"][angles] < 0.25 * noise), errors
    assert np.all(errors["kalman"][angles] < errors["fixed"][angles]), errors


def test_the_bias_states_find_a_constant_sway_acceleration_offset():
    """The augmented filter (`bias_noise` > 0) on the sway linearized at rest at B's goal,
    driven by a constant offset of both sway accelerations that its model does not have,
    sampled with the sensor's noise: G is the exact effect of a constant acceleration over a
    tick on each (angle, rate) pair, and the bias estimate settles on the offset."""
    from jaxdp.control import observer
    from jaxdp.control.loop import predict_forward
    from jaxdp.model import state

    tick = SUB * (1.0 / (60.0 * SUB))
    G = observer.bias_input(tick)
    # on a double integrator (angle, rate) a constant acceleration a adds (a t^2 / 2, a t)
    np.testing.assert_allclose(G @ jnp.array([2.0, -3.0]),
                               [tick**2, 2 * tick, -1.5 * tick**2, -3 * tick], rtol=1e-14)
    x_goal = jaxdp.model.maneuvers.goal_state(B)
    zero = jnp.zeros((SUB, 4))
    F = jax.jacfwd(lambda s: predict_forward(x_goal.at[state.SWAY].set(s), zero, tick / SUB,
                                             P)[state.SWAY])(x_goal[state.SWAY])
    Fa = jnp.block([[F, G], [jnp.zeros((2, 4)), jnp.eye(2)]])
    Qa = jax.scipy.linalg.block_diag(observer.process_noise(0.01, tick),
                                     observer.bias_noise(0.01, tick))
    R = observer.sensor_noise(SENSOR.sigma()[state.SWAY])
    offset = jnp.deg2rad(jnp.array([1.0, -0.8]))  # [rad/s^2]
    noise = jax.random.normal(jax.random.key(0), (1200, 4)) * jnp.sqrt(jnp.diag(R))[None]

    def tick_(carry, sample_noise):  # 20 s of ticks
        true, z, cov = carry
        gain, cov = observer.kalman_correct(cov, R)
        z = z + gain @ (true + sample_noise - z[:4])
        return (F @ true + G @ offset, Fa @ z, observer.kalman_predict(cov, Fa, Qa)), None

    start = (jnp.zeros(4), jnp.zeros(6), jnp.diag(jnp.array([0, 0, 0, 0, 1e-4, 1e-4])))
    (_, z, cov), _ = jax.lax.scan(tick_, start, noise)
    # within three of the filter's own standard deviations (about 0.04 deg/s^2 from the
    # sensor's noise), which are a small part of the offset
    sigma = np.sqrt(np.diag(cov)[4:])
    assert np.all(sigma < 0.1 * np.abs(offset)), sigma
    assert np.all(np.abs(z[4:] - offset) < 3 * sigma), (z[4:], offset, sigma)
    np.testing.assert_allclose(z[4:], offset, rtol=0.15)
    # with no bias states the correction is the four-state one
    gain4, after4 = observer.kalman_correct(cov[:4, :4], R)
    gain6, after6 = observer.kalman_correct(cov.at[:4, 4:].set(0).at[4:, :4].set(0), R)
    np.testing.assert_allclose(gain6[:4], gain4, rtol=1e-12)
    np.testing.assert_allclose(gain6[4:], 0.0, atol=1e-15)
    np.testing.assert_allclose(after6[:4, :4], after4, rtol=1e-12)


def test_the_bias_states_absorb_a_systematic_model_error(planned):
    """Replanning on the plan's 495 kg crane (no payload estimate) while the crane carries
    700 kg: the model's error is systematic, not white. With bias states the Kalman filter's
    sway is closer to the true sway than without them at the same process noise."""
    from jaxdp.model import state

    errors = {}
    for bias in (0.0, 0.3):
        cfg = ReplanConfig(planner=TICK_SOLVER, estimate=False, observer="kalman",
                           process_noise=0.003, bias_noise=bias)
        run = _loop(planned.us, 700.0, config=cfg, key=3)
        true = run.x[:-1:SUB][:, state.SWAY]
        errors[bias] = np.sqrt(np.mean(np.asarray(run.info["sway"] - true)[60:] ** 2, axis=0))
        assert ("bias" in run.info) == (bias > 0)
    assert np.all(errors[0.3] < errors[0.0]), errors
