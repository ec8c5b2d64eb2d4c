"""Discrete-time linearizations of the crane model along a trajectory (Section III-B).

Two discretizations of the linearized ODE (eq. 30):

* ``"euler"``: the paper's eq. 35, A_k = I + h df/dx, B_k = h df/du, with the
  Jacobians of f taken by `jax.jacfwd` at (x_k, u_k);
* ``"rk4"``: the exact Jacobians of one zero-order-hold RK4 step
  x_{k+1} = F(x_k, u_k) (the map used by `jaxdp.integrate.simulate`), again by
  `jax.jacfwd`. Its linear model is consistent with the nonlinear rollout to
  fourth order in h, so far fewer steps give the same plan quality.

`structured_step_jacobians` forms the same RK4 step Jacobians from the model's structure
instead: eight of the twelve rows of f are the joints' double integrators, whose rows of A_k
and B_k are known in closed form, and the four sway rows need only the partial derivatives of
the two sway accelerations (eqs. 10-11) at the step's four RK4 stages, taken in reverse mode (two
cotangents each), carried through the RK4 stages by the chain rule as 4 x 16 tangent matrices.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .. import validation
from ..integrate import joint_stages, rk4_step
from ..model import state
from ..model.dynamics import dynamics, sway_forcing, sway_rhs
from ..model.params import CraneParams

__all__ = ["DISCRETIZATIONS", "continuous_jacobians", "linearize", "step_jacobians",
           "structured_step_jacobians"]

#: How A_k, B_k are formed: eq. 35, `jax.jacfwd` of the RK4 step, or the RK4 step's Jacobians
#: from the model's structure (`structured_step_jacobians`, equal to "rk4" to round-off).
DISCRETIZATIONS = ("euler", "rk4", "rk4-structured")


def continuous_jacobians(
    x: Float[ArrayLike, " 12"], u: Float[ArrayLike, " 4"], params: CraneParams
) -> tuple[Float[Array, "12 12"], Float[Array, "12 4"]]:
    """df/dx, shape (12, 12), and df/du, shape (12, 4), at one point (eq. 30)."""
    return jax.jacfwd(dynamics, argnums=(0, 1))(x, u, params)


def linearize(
    xs: Float[ArrayLike, "_ 12"],
    us: Float[ArrayLike, "N 4"],
    h: Float[ArrayLike, ""],
    params: CraneParams,
    discretization: str = "rk4",
    substeps: int = 1,
) -> tuple[Float[Array, "N 12 12"], Float[Array, "N 12 4"]]:
    """A_k and B_k along a trajectory.

    Args:
      xs: states, shape (N + 1, 12) (the last one is not used) or (N, 12).
      us: inputs, shape (N, 4).
      h: step [s], scalar, may be traced.
      params: crane parameters.
      discretization: "euler" (eq. 35), "rk4" (Jacobian of the RK4 step by `jax.jacfwd`) or
        "rk4-structured" (the same by `structured_step_jacobians`).
      substeps: RK4 substeps per step, as in the rollout being linearized.

    Returns:
      (A, B), shapes (N, 12, 12) and (N, 12, 4).
    """
    xs = xs[: us.shape[0]]
    step = lambda x, u: step_jacobians(x, u, h, params, discretization, substeps)
    return jax.vmap(step)(xs, us)


def step_jacobians(
    x: Float[ArrayLike, " 12"],
    u: Float[ArrayLike, " 4"],
    h: Float[ArrayLike, ""],
    params: CraneParams,
    discretization: str = "rk4",
    substeps: int = 1,
) -> tuple[Float[Array, "12 12"], Float[Array, "12 4"]]:
    """A_k and B_k at one point (x_k, u_k), shapes (12, 12) and (12, 4); see `linearize`."""
    validation.choice("discretization", discretization, DISCRETIZATIONS)
    if discretization == "euler":
        fx, fu = continuous_jacobians(x, u, params)
        return jnp.eye(x.shape[-1], dtype=x.dtype) + h * fx, h * fu  # eq. 35
    if discretization == "rk4-structured":
        return structured_step_jacobians(x, u, h, params, substeps)
    step = lambda x_, u_: rk4_step(x_, u_, h, params, substeps)
    return jax.jacfwd(step, argnums=(0, 1))(x, u)


# The tangents of the joints and rates at the four RK4 stages of a step of dt under a held
# input u (`jaxdp.integrate.joint_stages`): q_s = q + a_s dt qd + b_s dt^2 u, qd_s = qd + c_s dt u.
_STAGE_A = (0.0, 0.5, 0.5, 1.0)
_STAGE_B = (0.0, 0.0, 0.25, 0.5)
_STAGE_C = (0.0, 0.5, 0.5, 1.0)


def _structured_single_step(x, u, dt, params):
    """(x_next, A, B) of one RK4 step of dt (see `structured_step_jacobians`)."""
    dtype = x.dtype
    eye = jnp.eye(16, dtype=dtype)  # tangent columns: the state's 12, then u's 4
    E_sway = eye[state.SWAY]
    q, qd, sway = state.joints(x), state.joint_rates(x), state.sway(x)

    def accelerations(sway_s, q_s, qd_s, u_):  # th5'', th6'' (eqs. 10-11)
        a = jnp.stack(sway_rhs(sway_s, sway_forcing(q_s, qd_s, u_, params), params))
        return a, a

    partials = jax.jacrev(accelerations, argnums=(0, 1, 2, 3), has_aux=True)
    sway_s, S = sway, E_sway
    k_sum, dk_sum = jnp.zeros(4, dtype), jnp.zeros((4, 16), dtype)
    qs, qds = joint_stages(q, qd, u, dt)  # the stage joints; their tangents below
    for i, weight in enumerate((1.0, 2.0, 2.0, 1.0)):
        (G_sway, G_q, G_qd, G_u), a = partials(sway_s, qs[i], qds[i], u)
        # the stage joints' tangents are constant: q_s, qd_s, u in the 16 columns
        D = G_sway @ S
        D = D.at[:, state.JOINTS].add(G_q)
        D = D.at[:, state.JOINT_RATES].add(_STAGE_A[i] * dt * G_q + G_qd)
        D = D.at[:, 12:].add(_STAGE_B[i] * dt**2 * G_q + _STAGE_C[i] * dt * G_qd + G_u)
        k = jnp.stack([sway_s[1], a[0], sway_s[3], a[1]])
        dk = jnp.stack([S[1], D[0], S[3], D[1]])
        k_sum, dk_sum = k_sum + weight * k, dk_sum + weight * dk
        if i < 3:  # the next stage's sway: sway + c dt k
            c = _STAGE_C[i + 1]
            sway_s, S = sway + c * dt * k, E_sway + c * dt * dk
    sway_next = sway + dt / 6.0 * k_sum
    J_sway = E_sway + dt / 6.0 * dk_sum  # (4, 16)
    x_next = state.make_state(q + dt * qd + 0.5 * dt**2 * u, qd + dt * u, sway_next)
    # The joints' rows: exact double integrators.
    A = jnp.zeros((12, 12), dtype).at[state.SWAY].set(J_sway[:, :12])
    A = A.at[state.JOINTS, state.JOINTS].set(1.0).at[state.JOINTS, state.JOINT_RATES].set(dt)
    A = A.at[state.JOINT_RATES, state.JOINT_RATES].set(1.0)
    B = jnp.zeros((12, 4), dtype).at[state.SWAY].set(J_sway[:, 12:])
    B = B.at[state.JOINTS, jnp.arange(4)].set(0.5 * dt**2)
    B = B.at[state.JOINT_RATES, jnp.arange(4)].set(dt)
    return x_next, A, B


def structured_step_jacobians(
    x: Float[ArrayLike, " 12"],
    u: Float[ArrayLike, " 4"],
    h: Float[ArrayLike, ""],
    params: CraneParams,
    substeps: int = 1,
) -> tuple[Float[Array, "12 12"], Float[Array, "12 4"]]:
    """A_k, B_k of the RK4 step (`step_jacobians` with ``"rk4"``) from the model's structure
    (the module docstring): equal to `jax.jacfwd` of `jaxdp.integrate.rk4_step` to round-off.

    With `substeps` > 1 the substeps' Jacobians are chained: A = A_n ... A_1,
    B = sum_j A_n ... A_{j+1} B_j.
    """
    x, u = jnp.asarray(x), jnp.asarray(u)
    dt = h / substeps
    if substeps == 1:
        return _structured_single_step(x, u, dt, params)[1:]

    def body(carry, _):
        x_, A, B = carry
        x_next, A_j, B_j = _structured_single_step(x_, u, dt, params)
        return (x_next, A_j @ A, A_j @ B + B_j), None

    eye = jnp.eye(12, dtype=x.dtype)
    (_, A, B), _ = jax.lax.scan(body, (x, eye, jnp.zeros((12, 4), x.dtype)), None,
                                length=substeps)
    return A, B
