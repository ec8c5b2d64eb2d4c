"""The RK4 step's Jacobians A_k, B_k, seven ways, against `jax.jacfwd` of the full step.

On a GPU the step Jacobians are 58 % of a batch plan (`batch_phase_breakdown.py`; one H100, batch
32768). Variants, each vmapped over N steps and the batch, timed in the same process and
checked against the baseline:

* ``jacfwd full step, autodiff tip`` (baseline: jaxdp before the closed-form tip): 16 tangents
  through the 12-state RK4 step, the boom-tip accelerations of eqs. 1-3 by a jvp of a jvp
  (`jaxdp.model.kinematics.boom_tip_velocity_acceleration_autodiff`);
* ``jacfwd full step, closed-form tip`` (jaxdp now, `jaxdp.planning.linearize.step_jacobians`): the
  same with the tip's acceleration differentiated by hand
  (`boom_tip_velocity_acceleration`: reach R and height Z in cylindrical coordinates);
* ``split, jacfwd``: the joint rows in closed form (double integrators under a held input),
  the sway rows (4) by `jax.jacfwd` of the split step (`jaxdp.integrate`'s joint stages and sway
  RK4) with respect to (x, u); with either tip;
* ``split, jacrev``: the same sway rows by reverse mode (4 cotangents instead of 16
  tangents); with either tip;
* ``structured`` (`jaxdp.planning.linearize.structured_step_jacobians`, the planner's
  ``discretization="rk4-structured"``): the joint rows in closed form, the sway rows by the
  chain rule through the RK4 stages from the two sway accelerations' partial derivatives
  (reverse mode, two cotangents a stage), closed-form tip.

    python experiments/step_jacobians.py --platform cuda --batches 8192 32768
    python experiments/step_jacobians.py --batches 1 64 --dtype float64      # CPU
"""

from __future__ import annotations

import argparse
import json

import _device


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    _device.add_device_arguments(ap)
    ap.add_argument("--batches", type=int, nargs="+", default=[64])
    ap.add_argument("--steps", type=int, default=350)
    args = ap.parse_args()
    jax, dev = _device.init_jax(args)
    import jax.numpy as jnp

    import jaxdp
    from jaxdp.fleet.scenarios import random_scenarios
    from jaxdp.integrate import joint_stages, sway_rk4_step
    from jaxdp.model.dynamics import sway_rhs
    from jaxdp.model.kinematics import (
        boom_tip_velocity_acceleration,
        boom_tip_velocity_acceleration_autodiff,
    )
    from jaxdp.model.maneuvers import initial_state
    from jaxdp.planning.linearize import step_jacobians, structured_step_jacobians
    from jaxdp.planning.nominal import quintic_inputs

    dtype = jnp.dtype(args.dtype)
    n = args.steps
    params = jax.tree.map(lambda v: jnp.asarray(v, dtype), jaxdp.CraneParams())
    print(f"device {dev.platform} ({dev.device_kind}), jax {jax.__version__}, {args.dtype}, "
          f"N = {n}", flush=True)

    def forcing(q, qd, u, p, closed):
        tip = (boom_tip_velocity_acceleration if closed
               else boom_tip_velocity_acceleration_autodiff)
        _, acc = tip(q, qd, u, p)
        return jnp.stack([jnp.cos(q[0]), jnp.sin(q[0]), qd[0], u[0], acc[0], acc[1], acc[2],
                          qd[1] + qd[2]])

    def sway_step(x, u, h, p, closed):
        q, qd, s = x[jnp.array([0, 2, 4, 6])], x[jnp.array([1, 3, 5, 7])], x[8:]
        qs, qds = joint_stages(q, qd, u, h)
        f = jax.vmap(lambda a, b: forcing(a, b, u, p, closed))(qs, qds)
        return sway_rk4_step(s, f, h, p)

    def split_jacobians(x, u, h, p, mode, closed):
        jac = jax.jacfwd if mode == "fwd" else jax.jacrev
        As, Bs = jac(lambda x_, u_: sway_step(x_, u_, h, p, closed), argnums=(0, 1))(x, u)
        block_a = jnp.array([[1.0, 0.0], [0.0, 1.0]], x.dtype) + h * jnp.array(
            [[0.0, 1.0], [0.0, 0.0]], x.dtype)
        A = jnp.zeros((12, 12), x.dtype)
        B = jnp.zeros((12, 4), x.dtype)
        for i in range(4):  # each actuated joint: (q, qd) -> (q + h qd + h^2/2 u, qd + h u)
            A = A.at[2 * i:2 * i + 2, 2 * i:2 * i + 2].set(block_a)
            B = B.at[2 * i, i].set(0.5 * h * h).at[2 * i + 1, i].set(h)
        return A.at[8:].set(As), B.at[8:].set(Bs)

    def full_step(x, u, h, p):
        """`jaxdp.integrate.rk4_step` on eqs. 10-11 with the jvp-of-a-jvp boom-tip acceleration."""
        def f(x_):
            q, qd, s = x_[jnp.array([0, 2, 4, 6])], x_[jnp.array([1, 3, 5, 7])], x_[8:]
            th5dd, th6dd = sway_rhs(s, forcing(q, qd, u, p, False), p)
            return jnp.stack([x_[1], u[0], x_[3], u[1], x_[5], u[2], x_[7], u[3],
                              x_[9], th5dd, x_[11], th6dd])
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    variants = {
        "jacfwd full step, autodiff tip (baseline)": lambda x, u, h: jax.jacfwd(
            lambda x_, u_: full_step(x_, u_, h, params), argnums=(0, 1))(x, u),
        "jacfwd full step, closed-form tip (jaxdp)": lambda x, u, h: step_jacobians(
            x, u, h, params),
        "split, jacfwd, autodiff tip": lambda x, u, h: split_jacobians(x, u, h, params,
                                                                       "fwd", False),
        "split, jacrev, autodiff tip": lambda x, u, h: split_jacobians(x, u, h, params,
                                                                       "rev", False),
        "split, jacfwd, closed-form tip": lambda x, u, h: split_jacobians(x, u, h, params,
                                                                          "fwd", True),
        "split, jacrev, closed-form tip": lambda x, u, h: split_jacobians(x, u, h, params,
                                                                          "rev", True),
        "structured (jaxdp, rk4-structured)": lambda x, u, h: structured_step_jacobians(
            x, u, h, params),
    }

    @jax.jit
    def nominal(m):
        x0 = jax.vmap(initial_state)(m)
        us = jax.vmap(lambda a, b, c: quintic_inputs(a, b, c, n))(m.q0, m.qf, m.tf)
        h = m.tf / n
        xs = jax.vmap(lambda x, u, hh: jaxdp.simulate(x, u, hh, params))(x0, us, h)[:, :-1]
        return xs, us, h

    rows = []
    print("| batch | variant | first call s | ms a call | Jacobians/s | max abs diff A, B |")
    print("|---|---|---|---|---|---|")
    for b in args.batches:
        m = random_scenarios(b, seed=0, dtype=dtype).maneuver
        xs, us, h = jax.block_until_ready(nominal(m))
        ref = None
        for name, fn in variants.items():
            f = jax.jit(jax.vmap(lambda xk, uk, hh, fn=fn: jax.vmap(
                lambda x, u: fn(x, u, hh))(xk, uk)))
            out, first, call = _device.timed(f, xs, us, h, repeats=args.repeats)
            if ref is None:
                ref = out
            diff = max(float(jnp.abs(out[0] - ref[0]).max()), float(jnp.abs(out[1] - ref[1]).max()))
            rows.append(dict(batch=b, variant=name, first_s=first, call_ms=call * 1e3,
                             jacobians_per_second=b * n / call, max_diff=diff))
            print(f"| {b} | {name} | {first:.2f} | {call * 1e3:.4g} | {b * n / call:.4g} "
                  f"| {diff:.1e} |", flush=True)
            if args.json:
                with open(args.json, "w") as fh:
                    json.dump(dict(device=f"{dev.platform} ({dev.device_kind})",
                                   jax=jax.__version__, dtype=args.dtype, steps=n, rows=rows),
                              fh, indent=1)


if __name__ == "__main__":
    main()
