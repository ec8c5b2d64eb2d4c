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
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .. import validation
from ..integrate import simulate
from ..model.maneuvers import Maneuver, goal_state, initial_state, validate_maneuver
from ..model.params import CraneParams
from ..model.validity import physically_valid, validate_params
from . import lq, models
from .linearize import DISCRETIZATIONS
from .lq import SOLVERS
from .lq.gramian import solve_terminal_lq_fused
from .nominal import quintic_inputs

__all__ = ["METHODS", "EFFORTS", "SOLVERS", "KERNELS", "PlannerConfig", "Plan", "plan",
           "plan_quintic", "problem_cost"]

METHODS = ("lnt", "lcsi", "iterated")
EFFORTS = ("integral", "sum")
KERNELS = ("xla", "pallas")

#: The fused plan kernels beside XLA's, by name: (check_config, plan). A kernel's module
#: registers it when imported (`register_kernel`; importing `jaxdp` imports
#: `jaxdp.experimental.pallas_plan`), so the planner does not import the layers above it.
_FUSED_KERNELS: dict = {}


def register_kernel(name: str, check_config, plan) -> None:
    """Make `PlannerConfig(kernel=name)` run `plan(maneuver, params, config)` after
    `check_config(config)` (a `SettingError` for a configuration the kernel does not
    implement)."""
    _FUSED_KERNELS[name] = (check_config, plan)


def _fused_kernel(name: str):
    if name not in _FUSED_KERNELS:
        raise validation.SettingError("kernel", f"kernel {name!r} is not registered (import "
                             "jaxdp.experimental.pallas_plan)")
    return _FUSED_KERNELS[name]
_LINE_SEARCH = tuple(0.5**i for i in range(8))


class PlannerConfig(NamedTuple):
    """Static planner settings (hashable; changing one recompiles).

    Attributes:
      steps: number of DP steps N (h = tf / N). At least 2.
      method: "lnt", "lcsi" or "iterated".
      discretization: "rk4" (Jacobian of the RK4 step, by `jax.jacfwd`), "rk4-structured"
        (the same Jacobians from the model's structure,
        `jaxdp.planning.linearize.structured_step_jacobians`: a third fewer FLOPs) or "euler"
        (eq. 35).
      penalty: terminal penalty p of eq. 27 (> 0).
      effort: "integral" (effort weighted by h) or "sum" (eq. 27 as printed).
      passes: LCSI passes (default 4, as in the paper's Fig. 4), or the
        iterated method's maximum iterations (default 8). Ignored by LNT.
      substeps: RK4 substeps per step in the nominal simulation and rollouts.
      tol: iterated method: stop when the relative cost decrease falls below it.
      solver: how each pass's LQ problem is solved (default: "riccati" for the iterated
        method, "gramian" for LNT and LCSI). "gramian": in closed form through the
        reachability Gramian (`jaxdp.planning.lq.gramian`): the same minimiser as the DP, about
        9 times cheaper, and exact in float32 where the Riccati recursion loses the answer at large
        p / h; the iterated method's line search then tries open-loop steps only.
        "riccati": the DP recursion of eqs. 19-22 (`jaxdp.planning.lq.riccati`), whose feedback
        gains K_k also give the iterated method closed-loop trial steps (iLQR), which converge on
        cases where open-loop steps stall (measured: experiments/README.md).
      parallel: "gramian" only: suffix products by `lax.associative_scan` (O(log N)
        depth; for long horizons on a GPU) instead of a sequential scan.
      unroll: `lax.scan` unrolling of the rollouts and recursions (fewer loop trips, a
        larger program; helps launch-bound GPU runs).
      fused: "gramian" only (sequential): form A_k, B_k inside the suffix-product scan
        (`jaxdp.planning.lq.gramian.solve_terminal_lq_fused`) instead of storing them: about 7 times
        less memory per case in the LQ pass, for large GPU batches.
      kernel: "xla" (default) or "pallas": `plan` (and what calls it: `plan_batch`, the tf
        search) runs the whole LNT plan in one Pallas kernel (`jaxdp.experimental.pallas_plan`;
        Triton on a GPU, the Pallas interpreter elsewhere; not differentiable). Only for
        method="lnt" with the sequential Gramian solver, RK4 step Jacobians ("rk4" or
        "rk4-structured") and substeps=1; unroll is not used. The robust planner and
        replanning, which do not go through `plan`, run XLA's.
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
    kernel: str = "xla"

    def validate(self) -> PlannerConfig:
        """Raise `SettingError` (a ValueError) naming the offending field; return self with
        the defaults of `passes` and `solver` filled in."""
        v = validation
        method = v.choice("method", self.method, METHODS)
        passes = {"lcsi": 4, "iterated": 8}.get(method, 1) if self.passes is None else self.passes
        solver = self.solver
        if solver is None:
            solver = "riccati" if method == "iterated" and not self.parallel else "gramian"
        config = self._replace(passes=passes, solver=solver)
        v.integer("steps", config.steps, 2)
        v.choice("discretization", config.discretization, DISCRETIZATIONS)
        v.number("penalty", config.penalty, above=0)
        v.choice("effort", config.effort, EFFORTS)
        v.integer("passes", config.passes, 1)
        v.integer("substeps", config.substeps, 1)
        v.number("tol", config.tol, at_least=0)
        v.choice("solver", config.solver, SOLVERS)
        v.integer("unroll", config.unroll, 1)
        if config.parallel and config.solver != "gramian":
            raise v.SettingError("parallel", "parallel=True needs solver='gramian' (the Riccati "
                                 f"DP is sequential), got solver={config.solver!r}")
        if config.fused and (config.solver != "gramian" or config.parallel):
            raise v.SettingError(
                "fused", "fused needs the Gramian solver (solver='gramian', parallel=False); "
                f"method {config.method!r} with solver={config.solver!r}"
                + (", parallel=True" if config.parallel else "") + " does not have it")
        if v.choice("kernel", config.kernel, KERNELS) != "xla":
            _fused_kernel(config.kernel)[0](config)
        return config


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
      converged: the optimizer met its tolerance `tol` (`PlannerConfig`). Iterated: the
        last accepted step lowered Gamma by at most tol |Gamma|, or no step was accepted
        and the Gauss-Newton model predicts at most that decrease from a full step (a
        stationary point); a loop that stalls away from one, or runs out of passes, is not
        converged. LCSI: the last pass changed Gamma by at most tol |Gamma|. LNT: True
        (one exact LQ solve; nothing iterates). Whether the plan is any good is the
        verdict's (`jaxdp.limits.check_plan`'s `ok`), not this flag's.
      finite: every value of the plan is finite.
      valid: the maneuver and the crane are physical (`jaxdp.model.validity`); False flags
        a case under vmap/jit whose inputs were never validated.
    """

    us: Float[Array, "*batch N 4"]
    xs: Float[Array, "*batch N+1 12"]
    nominal_us: Float[Array, "*batch N 4"]
    nominal_xs: Float[Array, "*batch N+1 12"]
    h: Float[Array, "*batch"]
    cost: Float[Array, "*batch passes"]
    terminal_error: Float[Array, "*batch passes"]
    iterations: Int[Array, "*batch"]
    converged: Bool[Array, "*batch"]
    finite: Bool[Array, "*batch"]
    valid: Bool[Array, "*batch"]


def _effort_weight(h, config: PlannerConfig):
    return h if config.effort == "integral" else jnp.ones_like(h)


def problem_cost(
    xs: Float[ArrayLike, "T nX"],
    us: Float[ArrayLike, "T-1 4"],
    ref_us: Float[ArrayLike, "T-1 4"],
    x_goal: Float[ArrayLike, " nX"],
    h: Float[ArrayLike, ""],
    config: PlannerConfig,
    scale: Float[ArrayLike, " nX"] | None = None,
) -> Float[Array, ""]:
    """Gamma of eq. 27 for a trajectory: effort relative to `ref_us` plus terminal penalty,
    the terminal error weighted elementwise by `scale` if given (`jaxdp.planning.models`)."""
    w = _effort_weight(h, config)
    err = xs[-1] - x_goal
    if scale is not None:
        err = scale * err
    return 0.5 * w * jnp.sum((us - ref_us) ** 2) + 0.5 * config.penalty * err @ err


def _within_tol(decrease, cost, tol):
    """|decrease| <= tol |cost|, False where either is not finite."""
    return jnp.isfinite(decrease) & jnp.isfinite(cost) & (jnp.abs(decrease) <= tol * jnp.abs(cost))


def _scaled(scale, A, B):
    """A_k, B_k in the weighted variables z' = s * z (the terminal penalty becomes p |z'|^2)."""
    if scale is None:
        return A, B
    return scale[:, None] * A / scale[None, :], scale[:, None] * B


def _lq_pass(model: models.PlanningModel, xs_hat, us_hat, input_offset, terminal_offset, z0,
             h, config: PlannerConfig) -> lq.LQStep:
    """One LQ pass (`jaxdp.planning.lq`) about (xs_hat, us_hat): the minimiser of
    sum_k (w / 2) |v_k + d_k|^2 + (p / 2) |s * (z_N + e)|^2 with d = `input_offset`,
    e = `terminal_offset`, from z_0 = `z0`, by the configured solver (its gains K_k act on
    s * z)."""
    w = _effort_weight(h, config)
    s = model.scale
    if s is not None:
        terminal_offset, z0 = s * terminal_offset, s * z0
    jac = lambda x, u: _scaled(s, *model.jacobians(x, u))
    if config.fused:  # A_k, B_k formed inside the Gramian's scan, never stored
        return lq.LQStep(solve_terminal_lq_fused(jac, xs_hat, us_hat, input_offset,
                                                 terminal_offset, w, config.penalty, z0,
                                                 config.unroll).v)
    A, B = jax.vmap(jac)(xs_hat[: us_hat.shape[0]], us_hat)
    problem = lq.PenaltyProblem(A, B, input_offset, terminal_offset, w,
                                jnp.asarray(config.penalty, A.dtype), z0)
    return lq.solve(problem, config.solver, config.parallel, config.unroll)


def _nominal_inputs(m: Maneuver, config: PlannerConfig):
    """h, x_0 and the quintic's held inputs u_bar (eqs. 31-32) of a maneuver."""
    h = m.tf / config.steps
    x0 = initial_state(m)
    return h, x0, quintic_inputs(m.q0, m.qf, m.tf, config.steps).astype(x0.dtype)


def _nominal(m: Maneuver, params: CraneParams, config: PlannerConfig):
    """`_nominal_inputs` and the quintic's nonlinear rollout x_bar."""
    h, x0, ubar = _nominal_inputs(m, config)
    xbar = simulate(x0, ubar, h, params, config.substeps, unroll=config.unroll)
    return h, x0, ubar, xbar


def _closed_loop_rollout(model: models.PlanningModel, xs_hat, us_hat, K, k, alpha,
                         unroll=1):
    """Nonlinear forward pass u = u_hat + alpha k + K s (x - x_hat)."""
    s = 1.0 if model.scale is None else model.scale

    def body(x, stage):
        x_hat, u_hat, K_, k_ = stage
        u = u_hat + alpha * k_ + K_ @ (s * (x - x_hat))
        x_next = model.step(x, u)
        return x_next, (x_next, u)

    x0 = model.x0
    _, (xs, us) = jax.lax.scan(body, x0, (xs_hat[:-1], us_hat, K, k), unroll=unroll)
    return jnp.concatenate([x0[None], xs], axis=0), us


class IteratedCarry(NamedTuple):
    """The iterated method's state between passes (`iterated_start`, `iterated_pass`).

    Attributes:
      xs: the latest accepted nonlinear rollout x_hat (N + 1, nX).
      us: its inputs u_hat (N, 4).
      cost: its Gamma (eq. 27), J.
      running: the loop goes on (the last pass accepted a step and did not converge).
      converged: the last pass met the tolerance (`Plan.converged`).
      count: passes taken.
    """

    xs: Array
    us: Array
    cost: Array
    running: Array
    converged: Array
    count: Array


def _cost_fn(model: models.PlanningModel, h, config: PlannerConfig):
    return lambda xs, us, ref: problem_cost(xs, us, ref, model.goal, h, config, model.scale)


def iterated_start(model: models.PlanningModel, ubar, h, config: PlannerConfig,
                   guess=None) -> IteratedCarry:
    """The iterated method's state before its first pass: the rollout of `guess` (default the
    quintic's inputs `ubar`), its cost, running, not converged, no passes taken."""
    u_start = ubar if guess is None else guess
    x_start = model.simulate(u_start)
    J0 = _cost_fn(model, h, config)(x_start, u_start, ubar)
    return IteratedCarry(x_start, u_start, J0, jnp.array(True), jnp.array(False), jnp.array(0))


def iterated_pass(model: models.PlanningModel, ubar, h, config: PlannerConfig,
                  carry: IteratedCarry) -> IteratedCarry:
    """One pass of the iterated method (the module docstring): an LQ pass about the carry's
    trajectory, the line search, the convergence test. Unbatched and traceable: the planner's
    `lax.scan` runs it under `lax.cond` while `carry.running`; `jaxdp.fleet.compaction` vmaps
    it over the cases still running, from the host."""
    x_goal = model.goal
    sim = model.simulate
    cost_of = _cost_fn(model, h, config)
    zero = jnp.zeros_like(model.x0)
    alphas = jnp.asarray(_LINE_SEARCH, model.x0.dtype)
    xs_hat, us_hat, J, _, _, count = carry
    # Line search over forward passes: open loop u_hat + alpha du (du from the
    # linear model, as in LNT; robust far from the optimum) and, with the Riccati
    # solver, closed loop u_hat + alpha k + K (x - x_hat) (iLQR; faster near it).
    # Keep the cheapest.
    step = _lq_pass(model, xs_hat, us_hat, us_hat - ubar, xs_hat[-1] - x_goal, zero, h,
                    config)
    trial_us = us_hat[None] + alphas[:, None, None] * step.v[None]
    trial_xs = jax.vmap(sim)(trial_us)
    if step.K is not None:  # the Riccati solver's gains: closed-loop trials too
        closed_xs, closed_us = jax.vmap(
            lambda a: _closed_loop_rollout(model, xs_hat, us_hat, step.K, step.k, a,
                                           config.unroll)
        )(alphas)
        trial_xs = jnp.concatenate([trial_xs, closed_xs], axis=0)
        trial_us = jnp.concatenate([trial_us, closed_us], axis=0)
    Js = jax.vmap(lambda xs, us: cost_of(xs, us, ubar))(trial_xs, trial_us)
    Js = jnp.where(jnp.isfinite(Js), Js, jnp.inf)
    best = jnp.argmin(Js)
    accept = Js[best] < J
    xs_new = jnp.where(accept, trial_xs[best], xs_hat)
    us_new = jnp.where(accept, trial_us[best], us_hat)
    J_new = jnp.where(accept, Js[best], J)
    # Converged: an accepted step that lowered Gamma by at most tol |Gamma|, or, where
    # none was accepted, a full step the Gauss-Newton model itself expects to gain at
    # most that (the first-order rollout along it): a stationary point. A stall away
    # from one ends the loop unconverged. (A branch: a single plan only forms the
    # first-order rollout when no step was accepted.)
    def stationary():
        _, dxs = jax.jvp(sim, (us_hat,), (step.v,))
        predicted = J - cost_of(xs_hat + dxs, us_hat + step.v, ubar)
        return _within_tol(predicted, J, config.tol)

    converged = jax.lax.cond(accept, lambda: _within_tol(J - J_new, J, config.tol),
                             stationary)
    return IteratedCarry(xs_new, us_new, J_new, accept & ~converged, converged, count + 1)


class _Optimum(NamedTuple):
    us: Array
    xs: Array
    nominal_xs: Array
    cost: Array
    final_states: Array  # X_N after each pass
    iterations: Array
    converged: Array


def _optimize(model: models.PlanningModel, ubar, h, config: PlannerConfig,
              guess=None) -> _Optimum:
    """LNT, LCSI or the iterated method (the module docstring) on `model`, the quintic's
    inputs `ubar` as reference, and `guess` (default `ubar`) as first guess: LNT linearizes
    about it, LCSI and the iterated method start from it (a warm start)."""
    x0, x_goal, scale = model.x0, model.goal, model.scale
    sim = model.simulate
    cost_of = lambda xs, us, ref: problem_cost(xs, us, ref, x_goal, h, config, scale)
    zero = jnp.zeros_like(x0)
    xbar = sim(ubar)
    u_start = ubar if guess is None else guess
    x_start = xbar if guess is None else sim(guess)

    if config.method == "lnt":
        # Deviations about the nominal (eqs. 33-37) from x_1* = 0 (eq. 36).
        dus = _lq_pass(model, x_start, u_start, u_start - ubar, x_start[-1] - x_goal, zero, h,
                       config).v
        us = u_start + dus
        xs = sim(us)
        cost = cost_of(xs, us, ubar)[None]
        finals = xs[-1][None]
        iterations, converged = jnp.array(1), jnp.array(True)

    elif config.method == "lcsi":

        def lcsi_pass(carry, _):
            xs_hat, us_hat = carry
            # Absolute variables (eqs. 12, 28): v = u, z = x, d = 0, e = -x_f, z_0 = x_0.
            us = _lq_pass(model, xs_hat, us_hat, jnp.zeros_like(us_hat), -x_goal, x0, h,
                          config).v
            xs = sim(us)
            return (xs, us), (cost_of(xs, us, jnp.zeros_like(us)), xs[-1])

        (xs, us), (cost, finals) = jax.lax.scan(lcsi_pass, (x_start, u_start), None,
                                                length=config.passes)
        iterations = jnp.array(config.passes)
        previous = cost_of(x_start, u_start, jnp.zeros_like(u_start)) if config.passes == 1 \
            else cost[-2]
        converged = _within_tol(previous - cost[-1], cost[-1], config.tol)

    else:  # iterated LNT

        def iteration(carry, _):
            # Once stopped (converged or stalled), later iterations are skipped: a real branch
            # for a single plan on the CPU (early exit), a select under vmap; differentiable
            # either way.
            carry = jax.lax.cond(carry.running,
                                 lambda c: iterated_pass(model, ubar, h, config, c),
                                 lambda c: c, carry)
            return carry, (carry.cost, carry.xs[-1])

        init = iterated_start(model, ubar, h, config, guess)
        (xs, us, _, _, converged, iterations), (cost, finals) = jax.lax.scan(
            iteration, init, None, length=config.passes
        )

    return _Optimum(us, xs, xbar, cost, finals, iterations, converged)


def _single_problem(m: Maneuver, params: CraneParams, config: PlannerConfig):
    """h, the quintic's inputs u_bar and the crane's `PlanningModel` of one maneuver."""
    h, x0, ubar = _nominal_inputs(m, config)
    x_goal = goal_state(m).astype(x0.dtype)
    model = models.single(x0, x_goal, h, params, config.discretization, config.substeps,
                          config.unroll)
    return h, ubar, model


def _plan_of(m: Maneuver, params: CraneParams, h, ubar, model: models.PlanningModel,
             opt: _Optimum) -> Plan:
    """The `Plan` of an optimizer's result on `_single_problem`'s model."""
    err = jnp.linalg.norm(opt.final_states - model.goal[None], axis=-1)
    finite = jnp.all(jnp.isfinite(opt.us)) & jnp.all(jnp.isfinite(opt.xs))
    return Plan(opt.us, opt.xs, ubar, opt.nominal_xs, h, opt.cost, err, opt.iterations,
                opt.converged, finite, physically_valid(m, params))


def _plan_impl(m: Maneuver, params: CraneParams, config: PlannerConfig) -> Plan:
    if config.kernel != "xla":  # a fused plan kernel
        return _fused_kernel(config.kernel)[1](m, params, config)
    h, ubar, model = _single_problem(m, params, config)
    return _plan_of(m, params, h, ubar, model, _optimize(model, ubar, h, config))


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

    Examples:
      >>> import jaxdp
      >>> p = jaxdp.plan(jaxdp.maneuver("A"), config=jaxdp.PlannerConfig(steps=50, method="lnt"))
      >>> p.us.shape
      (50, 4)
    """
    config = PlannerConfig(*config).validate()
    if _is_concrete(params):
        validate_params(params, scalar=True)
    if _is_concrete(maneuver):
        validate_maneuver(maneuver, params)
    return _plan_jit(maneuver, params, config)


def plan_quintic(
    maneuver: Maneuver, params: CraneParams = CraneParams(), steps: int = 350, substeps: int = 1
) -> tuple[Float[Array, "{steps} 4"], Float[Array, "{steps}+1 12"]]:
    """The quintic (5OP) baseline on the same grid: (us, xs) with xs its nonlinear rollout."""
    config = PlannerConfig(steps=steps, substeps=substeps).validate()
    _, _, ubar, xbar = _nominal(maneuver, params, config)
    return ubar, xbar
