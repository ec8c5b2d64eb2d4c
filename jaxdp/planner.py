"""Anti-sway trajectory planning by dynamic programming (Section III).

Every method minimises, over the held joint accelerations u_0 .. u_{N-1},

    Gamma = sum_k (w / 2) |u_k - r_k|^2 + (p / 2) |x_N - x_f|^2              (eq. 27)

on the crane model, with h = tf / N, x_f the goal of eq. 25, and

* effort weight w = 1 for ``effort="sum"`` (eq. 27 as printed: its meaning
  changes with N, so p has to grow with N), or w = h for ``effort="integral"``
  (the sum approximates (1/2) int |u - r|^2 dt, so one p serves every N);
* reference r: the nominal quintic input for LNT and the iterated method (the
  paper's DP runs on the deviation u* = u - u_bar, eqs. 33-34), zero for LCSI
  (its DP runs on the absolute system of eq. 12).

Methods:

``"lnt"``       Linearization about the nominal trajectory (eqs. 30-37): the
                quintic input is simulated on the nonlinear model, A_k and B_k
                are taken along it, one DP pass gives u = u_bar + u*.
``"lcsi"``      Linearization about the current states and inputs: A_k, B_k are
                the Jacobians at the previous pass's trajectory (the quintic
                first), used as the absolute model x_{k+1} = A_k x_k + B_k u_k
                of eq. 12 (no affine term, as in the paper); `passes` passes.
``"iterated"``  Beyond the paper: LNT repeated about the latest nonlinear
                rollout (Gauss-Newton / iLQR), with a line search over the step
                alpha on the true nonlinear cost, until the relative cost decrease is
                below `tol` (at most `passes` iterations). The line search tries
                both the open-loop step u_hat + alpha du (du from the linear model,
                so the first iteration is never worse than LNT) and the closed-loop
                one, and keeps the cheaper. It converges to a
                stationary point of Gamma on the nonlinear model.

The iterations run in a `lax.scan` of fixed length (converged iterations are
masked), so the planner is differentiable end to end (unrolled) and vmappable.
N (`steps`) is static; tf is traced, so a new tf never recompiles.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .crane.params import CraneParams
from .gramian import solve_terminal_lq, solve_terminal_lq_fused
from .linearize import DISCRETIZATIONS, linearize, step_jacobians
from .lqr import LQProblem, rollout_lq, solve_lq
from .maneuvers import Maneuver, goal_state, initial_state, validate_maneuver
from .nominal import quintic_inputs
from .sim import rk4_step, simulate

__all__ = ["METHODS", "EFFORTS", "SOLVERS", "PlannerConfig", "Plan", "plan", "plan_quintic",
           "problem_cost"]

METHODS = ("lnt", "lcsi", "iterated")
EFFORTS = ("integral", "sum")
SOLVERS = ("gramian", "riccati")
_LINE_SEARCH = tuple(0.5**i for i in range(8))


class PlannerConfig(NamedTuple):
    """Static planner settings (hashable; changing one recompiles).

    Attributes:
      steps: number of DP steps N (h = tf / N). At least 2.
      method: "lnt", "lcsi" or "iterated".
      discretization: "rk4" (Jacobian of the RK4 step) or "euler" (eq. 35).
      penalty: terminal penalty p of eq. 27 (> 0).
      effort: "integral" (effort weighted by h) or "sum" (eq. 27 as printed).
      passes: LCSI passes (default 4, as in the paper's Fig. 4), or the
        iterated method's maximum iterations (default 8). Ignored by LNT.
      substeps: RK4 substeps per step in the nominal simulation and rollouts.
      tol: iterated method: stop when the relative cost decrease falls below it.
      solver: how each pass's LQ problem is solved (default: "riccati" for the iterated
        method, "gramian" for LNT and LCSI). "gramian": in closed form through the
        reachability Gramian (`jaxdp.gramian`): the same minimiser as the DP, about 9 times
        cheaper, and exact in float32 where the Riccati recursion loses the answer at large
        p / h; the iterated method's line search then tries open-loop steps only.
        "riccati": the DP recursion of eqs. 19-22 (`jaxdp.lqr`), whose feedback gains K_k
        also give the iterated method closed-loop trial steps (iLQR), which converge on
        cases where open-loop steps stall (measured: experiments/README.md).
      parallel: "gramian" only: suffix products by `lax.associative_scan` (O(log N)
        depth; for long horizons on a GPU) instead of a sequential scan.
      unroll: `lax.scan` unrolling of the rollouts and recursions (fewer loop trips, a
        larger program; helps launch-bound GPU runs).
      fused: "gramian" only (sequential): form A_k, B_k inside the suffix-product scan
        (`jaxdp.gramian.solve_terminal_lq_fused`) instead of storing them: about 7 times
        less memory per case in the LQ pass, for large GPU batches.
    """

    steps: int = 350
    method: str = "iterated"
    discretization: str = "rk4"
    penalty: float = 1e6
    effort: str = "integral"
    passes: int | None = None
    substeps: int = 1
    tol: float = 1e-4
    solver: str | None = None
    parallel: bool = False
    unroll: int = 1
    fused: bool = False

    def validate(self) -> PlannerConfig:
        """Raise ValueError naming the offending field; return self with defaults filled in."""
        if self.passes is None:
            default = {"lcsi": 4, "iterated": 8}.get(self.method, 1)
            return self._replace(passes=default).validate()
        if self.solver is None:
            default = "riccati" if self.method == "iterated" and not self.parallel else "gramian"
            return self._replace(solver=default).validate()
        if not isinstance(self.steps, (int, np.integer)) or self.steps < 2:
            raise ValueError(f"steps (N) must be an integer >= 2, got {self.steps!r}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.discretization not in DISCRETIZATIONS:
            raise ValueError(
                f"discretization must be one of {DISCRETIZATIONS}, got {self.discretization!r}"
            )
        if not np.isfinite(self.penalty) or self.penalty <= 0:
            raise ValueError(f"penalty must be a finite number > 0, got {self.penalty!r}")
        if self.effort not in EFFORTS:
            raise ValueError(f"effort must be one of {EFFORTS}, got {self.effort!r}")
        if not isinstance(self.passes, (int, np.integer)) or self.passes < 1:
            raise ValueError(f"passes must be an integer >= 1, got {self.passes!r}")
        if not isinstance(self.substeps, (int, np.integer)) or self.substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps!r}")
        if not self.tol >= 0:
            raise ValueError(f"tol must be >= 0, got {self.tol!r}")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.parallel and self.solver != "gramian":
            raise ValueError("parallel=True needs solver='gramian' (the Riccati DP is sequential)")
        if self.fused and (self.solver != "gramian" or self.parallel):
            raise ValueError("fused=True needs solver='gramian' and parallel=False")
        if not isinstance(self.unroll, (int, np.integer)) or self.unroll < 1:
            raise ValueError(f"unroll must be an integer >= 1, got {self.unroll!r}")
        return self


class Plan(NamedTuple):
    """A planned maneuver.

    Attributes:
      us: planned joint accelerations, held over each step, shape (N, 4).
      xs: nonlinear rollout of `us` on the planning grid, shape (N + 1, 12).
      nominal_us, nominal_xs: the quintic's input and its nonlinear rollout.
      h: step tf / N [s].
      cost: Gamma (eq. 27) of the nonlinear rollout after each pass, shape (passes,)
        (for "lnt", one pass; for "iterated", entries after convergence repeat).
      terminal_error: |x_N - x_f| of the nonlinear rollout after each pass.
      iterations: passes taken (iterated: until converged).
      converged: iterated: relative cost decrease fell below tol; LNT/LCSI: True.
      finite: every value of the plan is finite.
    """

    us: jnp.ndarray
    xs: jnp.ndarray
    nominal_us: jnp.ndarray
    nominal_xs: jnp.ndarray
    h: jnp.ndarray
    cost: jnp.ndarray
    terminal_error: jnp.ndarray
    iterations: jnp.ndarray
    converged: jnp.ndarray
    finite: jnp.ndarray


def _effort_weight(h, config: PlannerConfig):
    return h if config.effort == "integral" else jnp.ones_like(h)


def problem_cost(xs, us, ref_us, x_goal, h, config: PlannerConfig):
    """Gamma of eq. 27 for a trajectory: effort relative to `ref_us` plus terminal penalty."""
    w = _effort_weight(h, config)
    err = xs[-1] - x_goal
    return 0.5 * w * jnp.sum((us - ref_us) ** 2) + 0.5 * config.penalty * err @ err


def _penalty_problem(A, B, input_offset, terminal_offset, h, config: PlannerConfig) -> LQProblem:
    """The LQ form of eq. 27 in the DP's variables (v_k, z_k) with z_{k+1} = A_k z_k + B_k v_k:

        sum_k (w / 2) |v_k + d_k|^2 + (p / 2) |z_N + e|^2,

    d = `input_offset` (N, nu), e = `terminal_offset` (nx,). About a rollout (x_hat, u_hat)
    (LNT, iterated; eqs. 33-37): v = u - u_hat, z = x - x_hat, d = u_hat - r, e = x_hat_N - x_f.
    In absolute variables (LCSI; eqs. 12, 28): v = u, z = x, d = 0, e = -x_f.
    """
    N, nx, nu = B.shape
    w = _effort_weight(h, config)
    p = config.penalty
    dtype = A.dtype
    return LQProblem(
        A=A,
        B=B,
        c=jnp.zeros((N, nx), dtype),
        Q=jnp.zeros((N, nx, nx), dtype),
        R=jnp.zeros((N, nx, nu), dtype),
        S=jnp.broadcast_to(w * jnp.eye(nu, dtype=dtype), (N, nu, nu)),
        y=jnp.zeros((N, nx), dtype),
        z=w * input_offset,
        eta=0.5 * w * jnp.sum(input_offset**2, axis=-1),
        QN=p * jnp.eye(nx, dtype=dtype),  # eq. 28
        yN=p * terminal_offset,
        etaN=0.5 * p * terminal_offset @ terminal_offset,
    )


def _deviation_problem(A, B, xs, us, ref_us, x_goal, h, config: PlannerConfig) -> LQProblem:
    """LQ problem in dx = x - x_hat, du = u - u_hat about a rollout (x_hat, u_hat) (eqs. 33-37)."""
    return _penalty_problem(A, B, us - ref_us, xs[-1] - x_goal, h, config)


def _absolute_problem(A, B, x_goal, h, config: PlannerConfig) -> LQProblem:
    """LQ problem of eqs. 12, 27, 28 in absolute x and u (the LCSI form)."""
    zero_offset = jnp.zeros((B.shape[0], B.shape[2]), B.dtype)
    return _penalty_problem(A, B, zero_offset, -x_goal, h, config)


def _open_loop_correction(xs_hat, us_hat, input_offset, terminal_offset, z0, h, params,
                          config: PlannerConfig):
    """The LQ pass's optimal inputs v_k for z_{k+1} = A_k z_k + B_k v_k from z_0 = `z0`
    (the problem of `_penalty_problem`), A_k, B_k linearized about (xs_hat, us_hat), by the
    configured solver."""
    w = _effort_weight(h, config)
    if config.fused:
        jac = lambda x, u: step_jacobians(x, u, h, params, config.discretization,
                                          config.substeps)
        return solve_terminal_lq_fused(jac, xs_hat, us_hat, input_offset, terminal_offset, w,
                                       config.penalty, z0, config.unroll).v
    A, B = linearize(xs_hat, us_hat, h, params, config.discretization, config.substeps)
    if config.solver == "gramian":
        sol = solve_terminal_lq(A, B, input_offset, terminal_offset, w, config.penalty, z0,
                                config.parallel, config.unroll)
        return sol.v
    prob = _penalty_problem(A, B, input_offset, terminal_offset, h, config)
    _, v = rollout_lq(solve_lq(prob, config.unroll), prob, z0, config.unroll)
    return v


def _nominal(m: Maneuver, params: CraneParams, config: PlannerConfig):
    N = config.steps
    h = m.tf / N
    x0 = initial_state(m)
    ubar = quintic_inputs(m.q0, m.qf, m.tf, N).astype(x0.dtype)
    xbar = simulate(x0, ubar, h, params, config.substeps, unroll=config.unroll)
    return h, x0, ubar, xbar


def _closed_loop_rollout(x0, xs_hat, us_hat, K, k, alpha, h, params, substeps, unroll=1):
    """Nonlinear forward pass u = u_hat + alpha k + K (x - x_hat)."""

    def body(x, stage):
        x_hat, u_hat, K_, k_ = stage
        u = u_hat + alpha * k_ + K_ @ (x - x_hat)
        x_next = rk4_step(x, u, h, params, substeps)
        return x_next, (x_next, u)

    _, (xs, us) = jax.lax.scan(body, x0, (xs_hat[:-1], us_hat, K, k), unroll=unroll)
    return jnp.concatenate([x0[None], xs], axis=0), us


def _plan_impl(m: Maneuver, params: CraneParams, config: PlannerConfig) -> Plan:
    h, x0, ubar, xbar = _nominal(m, params, config)
    x_goal = goal_state(m).astype(x0.dtype)
    lin = lambda xs, us: linearize(xs, us, h, params, config.discretization, config.substeps)
    sim = lambda us: simulate(x0, us, h, params, config.substeps, unroll=config.unroll)
    terminal_error = lambda xs: jnp.linalg.norm(xs[-1] - x_goal)
    zero = jnp.zeros_like(x0)

    if config.method == "lnt":
        # Deviations about the nominal (eqs. 33-37) from x_1* = 0 (eq. 36).
        dus = _open_loop_correction(xbar, ubar, ubar - ubar, xbar[-1] - x_goal, zero, h, params,
                                    config)
        us = ubar + dus
        xs = sim(us)
        cost = problem_cost(xs, us, ubar, x_goal, h, config)[None]
        err = terminal_error(xs)[None]
        iterations, converged = jnp.array(1), jnp.array(True)

    elif config.method == "lcsi":

        def lcsi_pass(carry, _):
            xs_hat, us_hat = carry
            # Absolute variables (eqs. 12, 28): v = u, z = x, d = 0, e = -x_f, z_0 = x_0.
            us = _open_loop_correction(xs_hat, us_hat, jnp.zeros_like(us_hat), -x_goal, x0, h,
                                       params, config)
            xs = sim(us)
            zero_ref = jnp.zeros_like(us)
            out = (problem_cost(xs, us, zero_ref, x_goal, h, config), terminal_error(xs))
            return (xs, us), out

        (xs, us), (cost, err) = jax.lax.scan(lcsi_pass, (xbar, ubar), None, length=config.passes)
        iterations, converged = jnp.array(config.passes), jnp.array(True)

    else:  # iterated LNT

        alphas = jnp.asarray(_LINE_SEARCH, x0.dtype)

        def gauss_newton_step(carry):
            xs_hat, us_hat, J, _, count = carry
            # Line search over forward passes: open loop u_hat + alpha du (du from the
            # linear model, as in LNT; robust far from the optimum) and, with the Riccati
            # solver, closed loop u_hat + alpha k + K (x - x_hat) (iLQR; faster near it).
            # Keep the cheapest.
            if config.solver == "gramian":
                dus = _open_loop_correction(
                    xs_hat, us_hat, us_hat - ubar, xs_hat[-1] - x_goal, zero, h, params, config
                )
            else:
                A, B = lin(xs_hat, us_hat)
                prob = _deviation_problem(A, B, xs_hat, us_hat, ubar, x_goal, h, config)
                sol = solve_lq(prob, config.unroll)
                _, dus = rollout_lq(sol, prob, zero, config.unroll)
            trial_us = us_hat[None] + alphas[:, None, None] * dus[None]
            trial_xs = jax.vmap(sim)(trial_us)
            if config.solver == "riccati":
                closed_xs, closed_us = jax.vmap(
                    lambda a: _closed_loop_rollout(
                        x0, xs_hat, us_hat, sol.K, sol.k, a, h, params, config.substeps,
                        config.unroll,
                    )
                )(alphas)
                trial_xs = jnp.concatenate([trial_xs, closed_xs], axis=0)
                trial_us = jnp.concatenate([trial_us, closed_us], axis=0)
            cost_of = lambda xs, us: problem_cost(xs, us, ubar, x_goal, h, config)
            Js = jax.vmap(cost_of)(trial_xs, trial_us)
            Js = jnp.where(jnp.isfinite(Js), Js, jnp.inf)
            best = jnp.argmin(Js)
            accept = Js[best] < J
            xs_new = jnp.where(accept, trial_xs[best], xs_hat)
            us_new = jnp.where(accept, trial_us[best], us_hat)
            J_new = jnp.where(accept, Js[best], J)
            done_new = (J - J_new) <= config.tol * jnp.abs(J)
            return xs_new, us_new, J_new, done_new, count + 1

        def iteration(carry, _):
            # Once converged, later iterations are skipped: a real branch for a single plan
            # on the CPU (early exit), a select under vmap; differentiable either way.
            carry = jax.lax.cond(carry[3], lambda c: c, gauss_newton_step, carry)
            return carry, (carry[2], terminal_error(carry[0]))

        J0 = problem_cost(xbar, ubar, ubar, x_goal, h, config)
        init = (xbar, ubar, J0, jnp.array(False), jnp.array(0))
        (xs, us, _, converged, iterations), (cost, err) = jax.lax.scan(
            iteration, init, None, length=config.passes
        )

    finite = jnp.all(jnp.isfinite(us)) & jnp.all(jnp.isfinite(xs))
    return Plan(us, xs, ubar, xbar, h, cost, err, iterations, converged, finite)


def _plan_full_precision(m: Maneuver, params: CraneParams, config: PlannerConfig) -> Plan:
    # float32 matmuls on NVIDIA GPUs default to TF32; the DP needs full float32.
    with jax.default_matmul_precision("highest"):
        return _plan_impl(m, params, config)


_plan_jit = jax.jit(_plan_full_precision, static_argnames=("config",))


def _is_concrete(tree) -> bool:
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(tree))


def plan(
    maneuver: Maneuver, params: CraneParams = CraneParams(), config: PlannerConfig = PlannerConfig()
) -> Plan:
    """Plan an anti-sway trajectory for one maneuver (jitted; vmap it for a batch).

    Args:
      maneuver: start, goal, tf and initial sway (`jaxdp.maneuver("A")`, say).
      params: crane parameters; any field may be traced or batched.
      config: static planner settings (`PlannerConfig`).

    Returns:
      A `Plan`. With concrete inputs the maneuver and config are validated
      first (ValueError naming the parameter); under `jax.vmap`/`jax.jit` only
      the static config is, and `Plan.finite` flags a failed case.

    >>> import jaxdp
    >>> p = jaxdp.plan(jaxdp.maneuver("A"), config=jaxdp.PlannerConfig(steps=50, method="lnt"))
    >>> p.us.shape
    (50, 4)
    """
    config = PlannerConfig(*config).validate()
    if _is_concrete(maneuver):
        validate_maneuver(maneuver, params)
    return _plan_jit(maneuver, params, config)


def plan_quintic(
    maneuver: Maneuver, params: CraneParams = CraneParams(), steps: int = 350, substeps: int = 1
):
    """The quintic (5OP) baseline on the same grid: (us, xs) with xs its nonlinear rollout."""
    config = PlannerConfig(steps=steps, substeps=substeps).validate()
    _, _, ubar, xbar = _nominal(maneuver, params, config)
    return ubar, xbar
