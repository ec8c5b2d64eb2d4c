"""Controllers against the MuJoCo crane through its servos (`jaxdp.simulator.controlled`): the
open-loop controller is the 60 Hz servo execution, feedback and replanning recover a payload the
plan was not told, bad input is named."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("mujoco")

import jaxdp  # noqa: E402
from jaxdp.control import ReplanConfig, Sensor, controller_spec  # noqa: E402
from jaxdp.model.maneuvers import goal_state, initial_state  # noqa: E402
from jaxdp.simulator.controlled import ControlCases, execute_controller  # noqa: E402
from jaxdp.simulator.evaluate import evaluate_plans  # noqa: E402
from jaxdp.simulator.servo import ServoGains, servo_gains, servo_model  # noqa: E402

P = jaxdp.CraneParams().with_hinge("physical")  # the simulator's hinge, as evaluate plans
B = jaxdp.maneuver("B")
N = 100
HOLD = 4.0


@pytest.fixture(scope="module")
def setup():
    model = servo_model(P)
    plan = jaxdp.plan(B, P, jaxdp.PlannerConfig(steps=N))
    q_us, _ = jaxdp.plan_quintic(B, P, N)
    kp, kv = servo_gains(model, np.asarray(initial_state(B)), ServoGains())
    return model, plan, q_us, kp, kv


def _cases(us_list, masses, kp, kv, seed=0):
    n = len(us_list)
    stack = lambda v: jax.tree.map(lambda a: jnp.stack([a] * n), v)
    return ControlCases(stack(B), jnp.stack(us_list), P, np.asarray(masses, float),
                        np.full(n, P.b5), np.full(n, P.b6), np.tile(kp, (n, 1)),
                        np.tile(kv, (n, 1)), jax.random.split(jax.random.key(seed), n))


def test_the_open_loop_controller_is_the_servo_execution(setup):
    # The plan's 60 Hz command, linear between samples: the plain servo evaluation.
    model, plan, q_us, kp, kv = setup
    quiet = Sensor(noise_deg=0.0, noise_rate_deg_s=0.0)
    run = execute_controller(model, controller_spec("open-loop", quiet),
                             _cases([q_us, plan.us], [495.0, 495.0], kp, kv), quiet, HOLD,
                             command="plain")
    ref = evaluate_plans({"quintic": q_us, "dp": plan.us}, B, P, command="plain", hold=HOLD)
    assert not run.diverged.any()
    # the same commands and sway, up to the float rounding of two ways to integrate the plan
    np.testing.assert_allclose(run.command[:, :, :4], ref.samples_q, atol=1e-6)
    np.testing.assert_allclose(run.command[:, :, 4:], ref.samples_qd, atol=1e-6)
    np.testing.assert_allclose(run.residual_sway, ref.residual_sway, rtol=1e-4)
    # corrected online through the servo, the DP plan leaves far less (the servo's lag is what
    # the plain command leaves in the sway; here 0.4 % of the quintic against 4 %)
    aware = execute_controller(model, controller_spec("open-loop", quiet),
                               _cases([plan.us], [495.0], kp, kv), quiet, HOLD)
    assert aware.residual_sway.max() < 0.3 * run.residual_sway[1].max()
    goal = np.asarray(goal_state(B))[[0, 2, 4, 6]]
    np.testing.assert_allclose(run.command[:, -1, :4], np.stack([goal, goal]), atol=1e-6)


def test_closed_loop_recovers_an_unknown_payload_in_mujoco(setup):
    # 1500 kg, 0.1 deg of noise, one tick late, 4 Hz servos: feedback and replanning with the
    # payload estimate leave far less than the open-loop plan.
    model, plan, q_us, kp, kv = setup
    cases = _cases([plan.us], [1500.0], kp, kv)
    quintic = execute_controller(model, controller_spec("open-loop"),
                                 _cases([q_us], [1500.0], kp, kv), Sensor(), HOLD)
    out = {}
    for kind in ("open-loop", "feedback", "mpc"):
        spec = controller_spec(kind, replan=ReplanConfig(
            planner=jaxdp.PlannerConfig(steps=50, method="lnt")))
        run = execute_controller(model, spec, cases, Sensor(), HOLD)
        assert not run.diverged.any()
        out[kind] = float(run.residual_sway.max() / quintic.residual_sway.max())
        if kind == "mpc":
            np.testing.assert_allclose(run.info["mass"][0, -1], 1500.0, rtol=0.05)
    assert out["open-loop"] > 0.1, out
    assert out["feedback"] < 0.3 * out["open-loop"], out
    assert out["mpc"] < 0.3 * out["open-loop"], out


def test_an_unknown_controller_is_named():
    with pytest.raises(jaxdp.SettingError) as e:
        controller_spec("pid")
    assert e.value.name == "controller"


@pytest.mark.parametrize("mode", ["linear", "cubic"])
def test_mjx_runs_the_same_loop_as_c_mujoco(setup, mode):
    # The whole closed loop in MJX (one scan over the ticks, vmapped) against the C loop: the
    # plan at 495 and 1500 kg with 0.1 deg of noise, corrected online through the servo (the
    # inverse dynamics and gravity loads in MJX): the same commands, states and residual sway.
    model, plan, _, kp, kv = setup
    spec = controller_spec("open-loop")
    cases = _cases([plan.us, plan.us], [495.0, 1500.0], kp, kv)
    hold = 0.5
    ref = execute_controller(model, spec, cases, Sensor(), hold, record_every=1, mode=mode)
    run = execute_controller(model, spec, cases, Sensor(), hold, sim="mjx", mode=mode)
    assert not run.diverged.any() and not ref.diverged.any()
    np.testing.assert_allclose(run.command, ref.command, atol=1e-10)
    steps = np.round(run.t / model.opt.timestep).astype(int)
    np.testing.assert_allclose(run.x, ref.x[:, steps], atol=1e-10)
    np.testing.assert_allclose(run.residual_sway, ref.residual_sway, rtol=1e-8)
    assert run.residual_sway[1].max() > 10 * run.residual_sway[0].max()  # a payload it feels


def test_the_command_predicts_the_sway_through_the_inputs_sent():
    """`predicted_state` carries the delayed sample through the controller's model: all the
    steps valid, the RK4 steps of the inputs sent (an independent loop); none valid, the
    sample itself; the first steps invalid, only the last ones taken."""
    from jaxdp.integrate import rk4_step
    from jaxdp.simulator.controlled import predicted_state

    x = initial_state(jaxdp.maneuver("C"))
    sent = jnp.asarray(np.random.default_rng(1).normal(scale=0.2, size=(6, 4)))
    dt = 1e-3
    z = x
    for u in sent:
        z = rk4_step(z, u, dt, P)
    np.testing.assert_allclose(predicted_state(x, sent, 6, dt, P), z, atol=1e-15)
    np.testing.assert_allclose(predicted_state(x, sent, 0, dt, P), x, atol=0)
    z = x
    for u in sent[2:]:
        z = rk4_step(z, u, dt, P)
    np.testing.assert_allclose(predicted_state(x, sent, 4, dt, P), z, atol=1e-15)


def test_the_sensor_samples_at_the_tick_between_physics_steps():
    # A physics step that does not divide the tick ends up to one step after it: the sample
    # is the state at the tick itself, linear between the two steps around it.
    from jaxdp.simulator.controlled import _at_tick

    before, after = np.full((2, 12), 1.0), np.full((2, 12), 3.0)
    np.testing.assert_allclose(_at_tick(before, after, 0.0500, 0.0505, 1e-3), 2.0)  # mid-step
    np.testing.assert_allclose(_at_tick(before, after, 0.0505, 0.0505, 1e-3), 3.0)  # on a step


def test_the_cubic_command_removes_the_linear_commands_ripple(setup):
    # The linear command's rate steps at every 60 Hz sample, and the servo's velocity term turns
    # each step into an acceleration spike: the joints' acceleration carries a 60 Hz ripple.
    # The cubic command's rate is continuous: the ripple goes, the intended motion stays.
    model, plan, _, kp, kv = setup
    quiet = Sensor(noise_deg=0.0, noise_rate_deg_s=0.0)
    spec = controller_spec("open-loop", quiet)
    cases = _cases([plan.us], [495.0], kp, kv)
    share = {}
    for mode in ("linear", "cubic"):
        run = execute_controller(model, spec, cases, quiet, 0.5, record_every=1, mode=mode)
        assert not run.diverged.any()
        moving = run.t < float(B.tf)
        qd = run.x[0][moving][:, [1, 3, 5, 7]]
        accel = np.diff(qd, axis=0) / model.opt.timestep
        spectrum = np.abs(np.fft.rfft(accel - accel.mean(axis=0), axis=0)) ** 2
        f = np.fft.rfftfreq(accel.shape[0], model.opt.timestep)
        share[mode] = spectrum[f > 30].sum() / spectrum.sum()
        np.testing.assert_allclose(run.command[0, -1, :4], np.asarray(goal_state(B))[[0, 2, 4, 6]],
                                   atol=1e-6)
    assert share["linear"] > 0.1, share  # the ripple is there (about 20 % of the power)
    assert share["cubic"] < 0.01 * share["linear"], share
