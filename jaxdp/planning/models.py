"""The systems the planner optimizes one input sequence for.

Every method of `jaxdp.planning.planner` minimises

    sum_k (w / 2) |u_k - r_k|^2 + (p / 2) |s * (X_N - X_f)|^2                  (eq. 27)

over the held inputs u_k of a `PlanningModel`: a state X, its held-input step
X_{k+1} = F(X_k, u_k) and that step's Jacobians, the start X_0, the goal X_f, and the terminal
weights s (elementwise; ones for the paper's problem). Three models:

* `single`: the crane (eqs. 1-12) for one `CraneParams`, X = x (12,): the paper's problem.
* `ensemble`: S copies of the crane, one per parameter sample theta_s, all driven by the same
  inputs, X = (x^1, ..., x^S) (12 S,), copy s's terminal error weighted by omega_s
  (s = sqrt(omega_s)): multi-model robust planning. The Jacobians are block-diagonal.
* `sensitivity`: the crane for theta_bar and the derivatives S_j = dx / dtheta_j of its state
  with respect to J parameters, X = (x, S_1, ..., S_J) (12 (J + 1),), propagated exactly
  through the RK4 step (S_j' = F_x S_j + F_theta_j, by forward-mode autodiff) from S_j = 0,
  each weighted by the parameter's spread sigma_j: (p / 2) (|x_N - x_f|^2 +
  sum_j sigma_j^2 |S_j,N|^2) is the first-order expectation of the terminal cost over
  parameters of mean theta_bar and standard deviations sigma_j.

Every function here is unbatched and traceable; the model closes over its (possibly traced)
parameters, so it is built inside the planner's jitted function.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..integrate import rk4_step, simulate
from ..model.params import CraneParams
from .linearize import step_jacobians

__all__ = ["PlanningModel", "single", "ensemble", "sensitivity", "block_diagonal"]


class PlanningModel(NamedTuple):
    """A system the planner optimizes for (see the module docstring).

    Attributes:
      x0: start X_0 (nX,).
      goal: goal X_f (nX,).
      scale: terminal weights s (nX,), or None for ones (exactly the paper's problem).
      simulate: us (N, 4) -> the held-input rollout (N + 1, nX) from x0.
      step: (X, u) -> X_{k+1}.
      jacobians: (X, u) -> (A_k (nX, nX), B_k (nX, 4)), the step's (or eq. 35's) Jacobians.
      copies: S, the crane states stacked in X (1 for `single` and `sensitivity`).
    """

    x0: Float[Array, " nX"]
    goal: Float[Array, " nX"]
    scale: Float[Array, " nX"] | None
    simulate: Callable
    step: Callable
    jacobians: Callable
    copies: int = 1


def block_diagonal(blocks: Float[Array, "S n m"]) -> Float[Array, "S*n S*m"]:
    """The block-diagonal matrix of S blocks (S, n, m)."""
    S, n, m = blocks.shape
    eye = jnp.eye(S, dtype=blocks.dtype)
    return jnp.einsum("st,sij->sitj", eye, blocks).reshape(S * n, S * m)


def single(x0, x_goal, h, params: CraneParams, discretization: str = "rk4", substeps: int = 1,
           unroll: int = 1) -> PlanningModel:
    """The crane for one `params`: the paper's problem (eqs. 27-37)."""
    return PlanningModel(
        x0=x0,
        goal=x_goal,
        scale=None,
        simulate=lambda us: simulate(x0, us, h, params, substeps, unroll=unroll),
        step=lambda x, u: rk4_step(x, u, h, params, substeps),
        jacobians=lambda x, u: step_jacobians(x, u, h, params, discretization, substeps),
    )


def ensemble(x0, x_goal, h, params: CraneParams, weights: Float[Array, " S"],
             discretization: str = "rk4", substeps: int = 1, unroll: int = 1) -> PlanningModel:
    """S copies of the crane, copy s with parameters `params[s]` (every leaf with a leading
    axis S) and terminal weight `weights[s]` (> 0), all from `x0` to `x_goal`."""
    S = weights.shape[0]
    n = x0.shape[-1]
    split = lambda X: X.reshape(S, n)
    copy = lambda f: jax.vmap(f, in_axes=(0, None, 0))

    def simulate_all(us):
        xs = jax.vmap(lambda p: simulate(x0, us, h, p, substeps, unroll=unroll))(params)
        return jnp.moveaxis(xs, 0, 1).reshape(us.shape[0] + 1, S * n)

    def step(X, u):
        return copy(lambda x, u_, p: rk4_step(x, u_, h, p, substeps))(split(X), u, params
                                                                      ).reshape(S * n)

    def jacobians(X, u):
        A, B = copy(lambda x, u_, p: step_jacobians(x, u_, h, p, discretization, substeps))(
            split(X), u, params)
        return block_diagonal(A), B.reshape(S * n, -1)

    scale = jnp.repeat(jnp.sqrt(weights).astype(x0.dtype), n)
    return PlanningModel(jnp.tile(x0, S), jnp.tile(x_goal, S), scale, simulate_all, step,
                         jacobians, S)


def sensitivity(x0, x_goal, h, params: CraneParams, directions: CraneParams,
                spreads: Float[Array, " J"], substeps: int = 1,
                unroll: int = 1) -> PlanningModel:
    """The crane for `params` and its state's derivatives along J parameter `directions`
    (a `CraneParams` whose every leaf has a leading axis J: the tangent of each direction),
    their terminal values weighted by `spreads` (J,). The Jacobians are those of the RK4
    step (the sensitivities are the RK4 step's own)."""
    J = spreads.shape[0]
    n = x0.shape[-1]

    def step(X, u):
        x, S = X[:n], X[n:].reshape(J, n)
        # (F(x, u, theta), F_x S_j + F_theta d_j): one forward-mode pass per direction
        tangent = lambda s, d: jax.jvp(lambda x_, p_: rk4_step(x_, u, h, p_, substeps),
                                       (x, params), (s, d))
        x_next, S_next = jax.vmap(tangent)(S, directions)
        return jnp.concatenate([x_next[0], S_next.reshape(J * n)])

    def simulate_all(us):
        def body(X, u):
            X = step(X, u)
            return X, X

        X0 = jnp.concatenate([x0, jnp.zeros(J * n, x0.dtype)])
        _, Xs = jax.lax.scan(body, X0, us, unroll=unroll)
        return jnp.concatenate([X0[None], Xs], axis=0)

    jacobians = jax.jacfwd(step, argnums=(0, 1))
    scale = jnp.concatenate([jnp.ones(n, x0.dtype),
                             jnp.repeat(spreads.astype(x0.dtype), n)])
    return PlanningModel(jnp.concatenate([x0, jnp.zeros(J * n, x0.dtype)]),
                         jnp.concatenate([x_goal, jnp.zeros(J * n, x0.dtype)]), scale,
                         simulate_all, step, jacobians)
