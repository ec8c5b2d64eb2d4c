"""The whole LNT plan in one Pallas (Triton) kernel, batched over maneuvers (experimental).

On a GPU the batch plan (`jaxdp.plan_batch`, LNT, Gramian, grid check) runs at a few percent
of the card's FP32 peak (`docs/performance.md`, "How far from the card's limit"): XLA writes
the step Jacobians' forward-mode tangents and the scans' state to HBM at every step. This
module runs the same plan as one kernel. Each program takes `block` maneuvers, one a lane,
every value a (block,) vector (matrices are Python lists of them, unrolled at trace time,
structural zeros skipped), and runs, with `lax.fori_loop`s inside the kernel:

1. the nominal: the quintic's held inputs u_bar_k (closed form, eqs. 31-32) and their RK4
   rollout x_bar (the joints as double integrators, the sway by RK4, as
   `jaxdp.integrate.simulate`), written out (`nominal_us`, `nominal_xs`);
2. backward in k, the step Jacobians A_k, B_k at (x_bar_k, u_bar_k) formed where they are
   used, in the structured form of `jaxdp.planning.linearize.structured_step_jacobians`
   (the joint rows in closed form; the sway rows by the chain rule through the four RK4
   stages from the two sway accelerations' partial derivatives, taken by reverse mode
   inside the kernel), and with them the Gramian's suffix products
   Phi_{k-1} = Phi_k A_k and G_k = Phi_k B_k (`jaxdp.planning.lq.gramian`). Phi_k keeps the
   Jacobians' block structure: its joint rows are the double integrator's (closed form), so
   only its 4 x 12 sway rows are carried, and only G_k's 4 x 4 sway rows are stored, never
   A_k, B_k or Phi_k;
3. the reachability Gramian Wc = sum_k G_k G_k' (45 distinct entries: the joints' blocks
   are the double integrator's; compensated sums), the 12 x 12 Cholesky solve of
   ((w / p) I + Wc) lambda = e, e = x_bar_N - x_f (LNT: d = 0, z_0 = 0), unrolled per lane;
4. the plan u_k = u_bar_k - G_k' lambda and its nonlinear RK4 rollout (`us`, `xs`);
5. the grid check (`jaxdp.metrics.measure`, the planner's own rollouts): the 6 s window after
   tf with the crane held still, for the plan and for the quintic, and its residual sway
   (max |th5|, |th6|, local maxima refined as `jaxdp.metrics.sampled_peak` does).

Only the kernel's inputs (the maneuvers and the crane's 14 scalar parameters, one column a
case) and its outputs touch HBM, plus one scratch: G_k's sway rows (16 values a step), which
the solve needs after the backward pass; `nominal_xs` (an output) is read back by the backward
pass. Nothing is left to XLA but the layout (batch last) and padding the batch to a multiple
of `block`.

`plan_batch_pallas` is the batch entry point (the plans and their residual sway);
`PlannerConfig(method="lnt", kernel="pallas")` selects the kernel in `jaxdp.plan` and
everything built on it (`jaxdp.plan_batch` judges the kernel's plans with its own XLA
check): `plan_pallas` is what it dispatches to, one maneuver, with a batching rule
(`jax.custom_batching.custom_vmap`) that sends a vmapped call to the batched kernel. The kernel
implements LNT with the Gramian solver, the RK4 step Jacobians ("rk4" or "rk4-structured",
the same matrices) and one RK4 substep; it is not differentiable (a Pallas kernel has no
autodiff rule).

`interpret=True` (the default on a backend other than a GPU) runs the kernel in the Pallas
interpreter: that is how the tests check it, against the XLA planner. The GPU timing is
`experiments/pallas_plan.py`.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..metrics import Check
from ..model.dynamics import sway_rhs
from ..model.maneuvers import Maneuver, goal_state, initial_state
from ..model.params import CraneParams
from ..planning.planner import register_kernel
from .pallas_rollout import _rk4

__all__ = ["PARAM_FIELDS", "GRID_CHECK", "PallasPlans", "plan_batch_pallas", "plan_pallas",
           "plan_kernel", "param_columns", "case_columns", "check_kernel_config",
           "default_interpret"]

#: The crane's scalar parameters the kernel reads, one row each of its (14, B) input.
PARAM_FIELDS = ("d1", "a1", "a2", "a3", "d4cte", "l0", "l1", "l2", "m0", "m", "b5", "b6", "g",
                "hinge_coupling")
#: The grid check at N <= 350 and tf <= 7 s: `jaxdp.Check.with_step(0.02, tf, N)`, the
#: planner's own rollouts and the 6 s window in 300 RK4 steps of 20 ms.
GRID_CHECK = Check(substeps=1, hold_steps=300, hold_substeps=1)
_N_CASE = 13  # q0 (4), qf (4), tf, sway0 (4)
_N_RESIDUAL = 4  # the plan's th5, th6, the quintic's th5, th6

# The RK4 stages' joint tangents, as in `jaxdp.planning.linearize`:
# q_s = q + a_s dt qd + b_s dt^2 u, qd_s = qd + c_s dt u.
_STAGE_A = (0.0, 0.5, 0.5, 1.0)
_STAGE_B = (0.0, 0.0, 0.25, 0.5)
_STAGE_C = (0.0, 0.5, 0.5, 1.0)
_RK4_WEIGHTS = (1.0, 2.0, 2.0, 1.0)


# ----------------------------------------------------------------- lane arithmetic helpers
# A value is a (block,) array or a Python float; a Python 0.0 is a structural zero, skipped.

def _is_zero(x) -> bool:
    return isinstance(x, (int, float)) and x == 0


def _add(*terms):
    """The sum of `terms`, left to right, structural zeros left out (0.0 if all are)."""
    out = 0.0
    for t in terms:
        if _is_zero(t):
            continue
        out = t if _is_zero(out) else out + t
    return out


def _mul(a, b):
    """a * b, 0.0 where either is a structural zero, the other where one is a Python 1.0."""
    if _is_zero(a) or _is_zero(b):
        return 0.0
    if isinstance(a, (int, float)) and a == 1:
        return b
    if isinstance(b, (int, float)) and b == 1:
        return a
    return a * b


def _dot(xs, ys):
    """sum_i xs[i] * ys[i], structural zeros skipped."""
    return _add(*(_mul(x, y) for x, y in zip(xs, ys)))


def _lane(x, like):
    """`x` as a (block,) array shaped like `like` (a structural zero or a Python constant
    materialized)."""
    if isinstance(x, (int, float)):
        return jnp.full_like(like, x)
    return x


# ------------------------------------------------------------------------- the model, lanes

def _tip_acceleration(q, qd, qdd, p):
    """The boom-tip acceleration (x_bt'', y_bt'', z_bt''): the expression of
    `jaxdp.model.kinematics.boom_tip_velocity_acceleration`, on tuples of lanes (the kernel
    has no stack or concatenate), the same arithmetic in the same order."""
    c1, s1 = jnp.cos(q[0]), jnp.sin(q[0])
    c2, s2 = jnp.cos(q[1]), jnp.sin(q[1])
    c23, s23 = jnp.cos(q[1] + q[2]), jnp.sin(q[1] + q[2])
    e = q[3] + p.d4cte
    w1, w2, w23, de = qd[0], qd[1], qd[1] + qd[2], qd[3]
    a1, a2, a23, dde = qdd[0], qdd[1], qdd[1] + qdd[2], qdd[3]
    reach = -p.a1 + p.a2 * c2 - p.a3 * s23 + e * c23
    reach_d = -p.a2 * s2 * w2 - p.a3 * c23 * w23 + de * c23 - e * s23 * w23
    reach_dd = (-p.a2 * (c2 * w2**2 + s2 * a2) + p.a3 * (s23 * w23**2 - c23 * a23)
                + dde * c23 - 2.0 * de * s23 * w23 - e * (c23 * w23**2 + s23 * a23))
    height_dd = (p.a2 * (-s2 * w2**2 + c2 * a2) - p.a3 * (c23 * w23**2 + s23 * a23)
                 + dde * s23 + 2.0 * de * c23 * w23 + e * (-s23 * w23**2 + c23 * a23))
    radial = reach_dd - reach * w1**2
    tangential = reach * a1 + 2.0 * reach_d * w1
    return c1 * radial - s1 * tangential, s1 * radial + c1 * tangential, height_dd


def _forcing(q, qd, u, p):
    """`jaxdp.model.dynamics.sway_forcing` on lanes: a tuple of 8."""
    acc = _tip_acceleration(q, qd, u, p)
    return (jnp.cos(q[0]), jnp.sin(q[0]), qd[0], u[0], acc[0], acc[1], acc[2], qd[1] + qd[2])


def _accelerations(sway, q, qd, u, p):
    """th5'', th6'' (eqs. 10-11) from the sway and the joints, on lanes."""
    return sway_rhs(sway, _forcing(q, qd, u, p), p)


def _joint_stages(q, qd, u, dt):
    """`jaxdp.integrate.joint_stages` on lanes: the joints and rates at the 4 RK4 stages."""
    qd_mid = tuple(qd[j] + 0.5 * dt * u[j] for j in range(4))
    qs = (tuple(q), tuple(q[j] + 0.5 * dt * qd[j] for j in range(4)),
          tuple(q[j] + 0.5 * dt * qd_mid[j] for j in range(4)),
          tuple(q[j] + dt * qd_mid[j] for j in range(4)))
    qds = (tuple(qd), qd_mid, qd_mid, tuple(qd[j] + dt * u[j] for j in range(4)))
    return qs, qds


def _sway_step(sway, q, qd, u, dt, p):
    """One RK4 step of the sway under held u (`jaxdp.integrate.sway_rk4_step`), lanes."""
    qs, qds = _joint_stages(q, qd, u, dt)
    forcing = [_forcing(qs[i], qds[i], u, p) for i in range(4)]
    return _rk4(tuple(sway), lambda stage: forcing[stage], dt, p)


def _compensated(total, comp, x):
    """One step of Kahan's compensated sum: (total + x, the new compensation). The kernel's
    long sums (the joints over N steps, the Gramian's N terms) run sequentially, where XLA
    forms them by associative scans and tree reductions (rounding error growing with log N,
    not N). Measured in float32, N = 350, 16 random maneuvers: compensated, the grid-check
    residual sway lands 2.5e-7 rad from float64's instead of 7.9e-7 (XLA's float32: 8.4e-7);
    the inputs stay 2.6e-5 of max |u| from float64's either way (XLA's float32: 4.1e-5)."""
    y = x - comp
    t = total + y
    return t, (t - total) - y


def _joint_step(q, qd, comp, u, dt):
    """The joints' exact step under held u (`jaxdp.integrate.joint_starts`), compensated:
    (q, qd, their 8 compensations)."""
    out = [_compensated(q[j], comp[j], dt * qd[j] + 0.5 * dt * dt * u[j]) for j in range(4)]
    out += [_compensated(qd[j], comp[4 + j], dt * u[j]) for j in range(4)]
    return (tuple(t for t, _ in out[:4]), tuple(t for t, _ in out[4:]),
            tuple(c for _, c in out))


def _partials(sway, q, qd, u, p):
    """th5'', th6'' and their gradients with respect to (sway, q, qd, u): one reverse-mode
    pass per acceleration, (a, [(g_sway, g_q, g_qd, g_u)] * 2), each g a tuple of 4."""
    values, grads = [], []
    for o in range(2):
        f = lambda s, q_, qd_, u_, o=o: _accelerations(s, q_, qd_, u_, p)[o]
        a, pullback = jax.vjp(f, tuple(sway), tuple(q), tuple(qd), tuple(u))
        values.append(a)
        grads.append(pullback(jnp.ones_like(a)))
    return values, grads


def _sway_rows(sway, q, qd, u, dt, p):
    """The sway rows of the RK4 step's Jacobian [A_k | B_k], 4 x 16 (columns: the state's 12
    in the order of eq. 23, then u's 4), as `jaxdp.planning.linearize._structured_single_step`
    forms them: the chain rule through the four RK4 stages, carried as 4 x 16 tangent rows."""
    E = [[1.0 if c == 8 + r else 0.0 for c in range(16)] for r in range(4)]
    qs, qds = _joint_stages(q, qd, u, dt)
    sway_s, S = tuple(sway), E
    k_sum = [0.0] * 4
    dk_sum = [[0.0] * 16 for _ in range(4)]
    for i, weight in enumerate(_RK4_WEIGHTS):
        a, grads = _partials(sway_s, qs[i], qds[i], u, p)
        D = []
        for o in range(2):
            g_sway, g_q, g_qd, g_u = grads[o]
            row = [_dot(g_sway, [S[r][c] for r in range(4)]) for c in range(16)]
            for j in range(4):
                row[2 * j] = _add(row[2 * j], g_q[j])
                row[2 * j + 1] = _add(row[2 * j + 1],
                                      _add(_mul(_mul(_STAGE_A[i], dt), g_q[j]), g_qd[j]))
                row[12 + j] = _add(row[12 + j],
                                   _add(_mul(_mul(_STAGE_B[i], dt * dt), g_q[j]),
                                        _mul(_mul(_STAGE_C[i], dt), g_qd[j]), g_u[j]))
            D.append(row)
        k = (sway_s[1], a[0], sway_s[3], a[1])
        dk = (S[1], D[0], S[3], D[1])
        k_sum = [_add(k_sum[r], _mul(weight, k[r])) for r in range(4)]
        dk_sum = [[_add(dk_sum[r][c], _mul(weight, dk[r][c])) for c in range(16)]
                  for r in range(4)]
        if i < 3:  # the next stage's sway: sway + c dt k
            c_dt = _STAGE_C[i + 1] * dt
            sway_s = tuple(sway[r] + c_dt * k[r] for r in range(4))
            S = [[_add(E[r][c], _mul(c_dt, dk[r][c])) for c in range(16)] for r in range(4)]
    return [[_add(E[r][c], _mul(dt / 6.0, dk_sum[r][c])) for c in range(16)] for r in range(4)]


def _quintic_input(k, n_steps, dq, tf, h, dtype):
    """u_bar_k of `jaxdp.planning.nominal.quintic_inputs` (the step's mean acceleration of the
    quintic), lanes, for a traced step index k."""

    def rate_factor(i):  # s'(r) / |dq| at r = i / N: 30 r^2 (1 - r)^2 / tf
        r = i.astype(dtype) / n_steps
        return 30.0 * r**2 * (1.0 - r) ** 2 / tf

    f0, f1 = rate_factor(k), rate_factor(k + 1)
    return tuple((dq[j] * f1 - dq[j] * f0) / h for j in range(4))


def _cholesky_solve(M, r):
    """Solve M x = r for a symmetric positive definite 12 x 12 M of lanes (lists; structural
    zeros skipped), by Cholesky, unrolled."""
    n = len(r)
    L = [[0.0] * n for _ in range(n)]
    for j in range(n):
        d = _add(M[j][j], *(-_mul(L[j][c], L[j][c]) for c in range(j)
                            if not _is_zero(L[j][c])))
        L[j][j] = jnp.sqrt(d)
        for i in range(j + 1, n):
            s = _add(M[i][j], *(-_mul(L[i][c], L[j][c]) for c in range(j)
                                if not (_is_zero(L[i][c]) or _is_zero(L[j][c]))))
            L[i][j] = 0.0 if _is_zero(s) else s / L[j][j]
    y = [0.0] * n
    for i in range(n):  # L y = r
        y[i] = _add(r[i], *(-_mul(L[i][c], y[c]) for c in range(i)
                            if not (_is_zero(L[i][c]) or _is_zero(y[c])))) / L[i][i]
    x = [0.0] * n
    for i in reversed(range(n)):  # L' x = y
        x[i] = _add(y[i], *(-_mul(L[c][i], x[c]) for c in range(i + 1, n)
                            if not (_is_zero(L[c][i]) or _is_zero(x[c])))) / L[i][i]
    return x


def _peak_update(peak, left, mid, right):
    """One interior sample of `jaxdp.metrics.sampled_peak`: the running max with the sample
    `mid`, refined by the parabola's vertex where it is a local maximum."""
    curvature = left - 2.0 * mid + right
    is_peak = (mid >= left) & (mid >= right) & (curvature < 0)
    safe = jnp.where(is_peak, curvature, -1.0)
    refined = jnp.where(is_peak, mid - (left - right) ** 2 / (8.0 * safe), mid)
    return jnp.maximum(peak, jnp.maximum(right, refined))


# ---------------------------------------------------------------------------------- kernel

def _kernel(n_steps, penalty, integral, hold_steps, hold_substeps, hold_time, barrier,
            case_ref, param_ref, us_ref, xs_ref, nus_ref, nxs_ref, res_ref, gs_ref):
    """One program: `block` maneuvers, one a lane (the module docstring's five phases).

    `barrier`: a barrier of the program's threads after the phases whose outputs a later
    phase reads back (the nominal rollout, G_k): on a GPU the thread that loads a value need
    not be the one that stored it (Triton may stage loads through shared memory)."""
    N = n_steps

    def sync():
        if barrier:
            from jax.experimental.pallas import triton as plt

            plt.debug_barrier()

    cols = [case_ref[i, :] for i in range(_N_CASE)]
    q0, qf, tf, sway0 = cols[0:4], cols[4:8], cols[8], cols[9:13]
    dtype = tf.dtype
    p = CraneParams()._replace(**{f: param_ref[i, :] for i, f in enumerate(PARAM_FIELDS)})
    h = tf / N
    zero = jnp.zeros_like(tf)
    dq = tuple(qf[j] - q0[j] for j in range(4))
    ubar = lambda k: _quintic_input(k, N, dq, tf, h, dtype)

    def store_state(ref, k, q, qd, s):
        for j in range(4):
            ref[k, 2 * j, :] = q[j]
            ref[k, 2 * j + 1, :] = qd[j]
        for r in range(4):
            ref[k, 8 + r, :] = s[r]

    def load_state(ref, k):
        x = [ref[k, c, :] for c in range(12)]
        return tuple(x[0:8:2]), tuple(x[1:8:2]), tuple(x[8:12])

    # 1. The nominal: the quintic's inputs and their nonlinear rollout.
    rest = tuple(zero for _ in range(4))
    store_state(nxs_ref, 0, q0, rest, sway0)

    def nominal_step(k, carry):
        q, qd, comp, s = carry
        u = ubar(k)
        for j in range(4):
            nus_ref[k, j, :] = u[j]
        s = _sway_step(s, q, qd, u, h, p)
        q, qd, comp = _joint_step(q, qd, comp, u, h)
        store_state(nxs_ref, k + 1, q, qd, s)
        return q, qd, comp, s

    comp0 = tuple(zero for _ in range(8))
    jax.lax.fori_loop(0, N, nominal_step, (tuple(q0), rest, comp0, tuple(sway0)))
    sync()  # the backward pass reads nominal_xs

    # 2. Backward: A_k, B_k at the nominal, Phi_{k-1} = Phi_k A_k, G_k = Phi_k B_k. Phi_k's
    # joint rows are the double integrator's over the remaining steps, (1, t_k; 0, 1) with
    # t_k = (N - 1 - k) h, and its joint rows have no sway columns; carried: its sway rows,
    # PS (4 x 8, the joint columns) and PT (4 x 4, the sway columns). Stored: G_k's sway
    # rows (4 x 4); its joint rows are (0.5 h^2 + t_k h, h) on each joint's own input.
    b_q, b_qd = 0.5 * h * h, h  # B_k's joint rows

    def backward_step(i, carry):
        PS, PT = carry
        k = N - 1 - i
        q, qd, s = load_state(nxs_ref, k)
        J = _sway_rows(s, q, qd, ubar(k), h, p)
        for r in range(4):
            for j in range(4):
                g = _add(PS[r][2 * j] * b_q, PS[r][2 * j + 1] * b_qd,
                         _dot(PT[r], [J[m][12 + j] for m in range(4)]))
                gs_ref[k, 4 * r + j, :] = g
        new_PS = [[None] * 8 for _ in range(4)]
        new_PT = [[None] * 4 for _ in range(4)]
        for r in range(4):
            for j in range(4):
                new_PS[r][2 * j] = _add(PS[r][2 * j],
                                        _dot(PT[r], [J[m][2 * j] for m in range(4)]))
                new_PS[r][2 * j + 1] = _add(PS[r][2 * j] * h, PS[r][2 * j + 1],
                                            _dot(PT[r], [J[m][2 * j + 1] for m in range(4)]))
            for c in range(4):
                new_PT[r][c] = _lane(_dot(PT[r], [J[m][8 + c] for m in range(4)]), zero)
        new_PS = [[_lane(v, zero) for v in row] for row in new_PS]
        return tuple(map(tuple, new_PS)), tuple(map(tuple, new_PT))

    PS0 = tuple(tuple(zero for _ in range(8)) for _ in range(4))
    PT0 = tuple(tuple(zero + (1.0 if r == c else 0.0) for c in range(4)) for r in range(4))
    jax.lax.fori_loop(0, N, backward_step, (PS0, PT0))
    sync()  # the Gramian and the plan read G_k

    # 3. The Gramian Wc = sum_k G_k G_k' and the solve ((w / p) I + Wc) lambda = e.
    def g_joint_q(k):  # G_k[q_j, j] = 0.5 h^2 + t_k h, t_k = (N - 1 - k) h
        return b_q + (N - 1 - k).astype(dtype) * h * b_qd

    def gramian_terms(k):  # the 45 distinct entries of G_k G_k'
        gq = g_joint_q(k)
        G = [[gs_ref[k, 4 * r + j, :] for j in range(4)] for r in range(4)]
        return ([gq * gq, gq * b_qd, b_qd * b_qd]
                + [gq * G[r][j] for j in range(4) for r in range(4)]
                + [b_qd * G[r][j] for j in range(4) for r in range(4)]
                + [_dot(G[r], G[c]) for r, c in _PAIRS])

    def gramian_step(k, acc):
        total, comp = acc
        out = [_compensated(t, c, x) for t, c, x in zip(total, comp, gramian_terms(k))]
        return tuple(t for t, _ in out), tuple(c for _, c in out)

    n_terms = 3 + 32 + len(_PAIRS)
    acc0 = tuple(zero for _ in range(n_terms))
    W, _ = jax.lax.fori_loop(0, N, gramian_step, (acc0, acc0))
    w_qq, w_qqd, w_qdqd = W[:3]
    w_qs = [W[3 + 4 * j:7 + 4 * j] for j in range(4)]  # w_qs[j][r]: (q_j, sway r)
    w_qds = [W[19 + 4 * j:23 + 4 * j] for j in range(4)]
    w_ss = W[35:]
    reg = (h if integral else 1.0) / penalty  # w / p
    M = [[0.0] * 12 for _ in range(12)]
    for j in range(4):
        M[2 * j][2 * j] = w_qq + reg
        M[2 * j][2 * j + 1] = M[2 * j + 1][2 * j] = w_qqd
        M[2 * j + 1][2 * j + 1] = w_qdqd + reg
        for r in range(4):
            M[2 * j][8 + r] = M[8 + r][2 * j] = w_qs[j][r]
            M[2 * j + 1][8 + r] = M[8 + r][2 * j + 1] = w_qds[j][r]
    for t, (r, c) in enumerate(_PAIRS):
        M[8 + r][8 + c] = M[8 + c][8 + r] = w_ss[t] + (reg if r == c else 0.0)
    qN, qdN, sN = load_state(nxs_ref, N)
    e = []
    for j in range(4):
        e += [qN[j] - qf[j], qdN[j]]
    e += list(sN)
    lam = _cholesky_solve(M, e)

    # 4. The plan u_k = u_bar_k - G_k' lambda and its nonlinear rollout.
    store_state(xs_ref, 0, q0, rest, sway0)

    def plan_step(k, carry):
        q, qd, comp, s = carry
        gq = g_joint_q(k)
        u_bar = ubar(k)
        u = []
        for j in range(4):
            v = _add(gq * lam[2 * j], b_qd * lam[2 * j + 1],
                     *(gs_ref[k, 4 * r + j, :] * lam[8 + r] for r in range(4)))
            u.append(u_bar[j] + (-v))
            us_ref[k, j, :] = u[j]
        s = _sway_step(s, q, qd, u, h, p)
        q, qd, comp = _joint_step(q, qd, comp, u, h)
        store_state(xs_ref, k + 1, q, qd, s)
        return q, qd, comp, s

    qP, _, _, sP = jax.lax.fori_loop(0, N, plan_step, (tuple(q0), rest, comp0, tuple(sway0)))

    # 5. The grid check: the window after tf, crane held still (rates and inputs zero, so the
    # forcing is constant), for the plan and the quintic; max |th5|, |th6| refined at peaks.
    if hold_steps:
        dt_hold = hold_time / hold_steps / hold_substeps
        forcing = [_forcing(qq, rest, rest, p) for qq in (qP, qN)]

        def advance(sways):  # the next sample of both windows
            out = []
            for t in range(2):
                s = sways[t]
                for _ in range(hold_substeps):
                    s = _rk4(s, lambda stage, t=t: forcing[t], dt_hold, p)
                out.append(s)
            return tuple(out)

        def angles(sways):  # |th5|, |th6| of the plan, then of the quintic
            return tuple(jnp.abs(sways[t][a]) for t in range(2) for a in (0, 2))

        def hold_step(_, carry):
            sways, left, mid, peak = carry
            sways = advance(sways)
            right = angles(sways)
            peak = tuple(_peak_update(peak[i], left[i], mid[i], right[i]) for i in range(4))
            return sways, mid, right, peak

        sways = (tuple(sP), tuple(sN))
        first = angles(sways)  # the window's first sample: x_N itself
        sways = advance(sways)
        second = angles(sways)
        peak = tuple(jnp.maximum(a, b) for a, b in zip(first, second))
        _, _, _, peak = jax.lax.fori_loop(1, hold_steps, hold_step,
                                          (sways, first, second, peak))
        for i in range(_N_RESIDUAL):
            res_ref[i, :] = peak[i]
    else:
        for i in range(_N_RESIDUAL):
            res_ref[i, :] = zero + jnp.nan


_PAIRS = tuple((r, c) for r in range(4) for c in range(r + 1))  # the 4 x 4 lower triangle


def default_interpret() -> bool:
    """Whether the kernel runs in the Pallas interpreter by default: on any backend but a
    GPU's (Triton)."""
    return jax.default_backend() != "gpu"


@functools.partial(jax.jit, static_argnames=("steps", "penalty", "integral", "check", "block",
                                             "interpret", "num_warps", "num_stages"))
def plan_kernel(cases, params, steps: int, penalty: float, integral: bool = True,
                check: Check | None = GRID_CHECK, block: int = 64, interpret: bool = False,
                num_warps: int = 4, num_stages: int | None = None):
    """The fused LNT plan of every case, batch last (the kernel itself).

    Args:
      cases: (13, B): each case's q0 (4), qf (4), tf, sway0 (4) (`case_columns`).
      params: (14, B): each case's crane, the rows `PARAM_FIELDS` (`param_columns`).
      steps: N (static).
      penalty: the terminal penalty p (static).
      integral: the effort weight w = h (`effort="integral"`), else 1 ("sum").
      check: the grid check's window (static; `check.substeps` must be 1, the planning
        grid), or None for none (the residuals are then NaN).
      block: cases a program, a power of two; B must be a multiple of it.
      interpret: the Pallas interpreter (any backend) instead of Triton.
      num_warps, num_stages: Triton's (GPU only).

    Returns:
      (us (N, 4, B), xs (N + 1, 12, B), nominal_us (N, 4, B), nominal_xs (N + 1, 12, B),
      residual (4, B): the plan's max |th5|, |th6| over the window, then the quintic's).
    """
    from jax.experimental import pallas as pl

    n_case, batch = cases.shape
    if block < 1 or block & (block - 1):
        raise ValueError(f"block must be a power of two, got {block}")
    if batch % block:
        raise ValueError(f"the batch ({batch}) must be a multiple of block ({block})")
    if n_case != _N_CASE or params.shape != (len(PARAM_FIELDS), batch):
        raise ValueError(f"cases must have shape ({_N_CASE}, B) and params "
                         f"({len(PARAM_FIELDS)}, B); got {cases.shape} and {params.shape}")
    if check is not None and check.substeps != 1:
        raise ValueError("the kernel checks on the planning grid: check.substeps must be 1, "
                         f"got {check.substeps}")
    hold = (0, 1, 0.0) if check is None else (check.hold_steps, check.hold_substeps,
                                              float(check.hold_time))
    N = steps
    dtype = cases.dtype
    kernel = functools.partial(_kernel, N, float(penalty), bool(integral), *hold,
                               not interpret)
    lanes = lambda *shape: pl.BlockSpec(shape + (block,), lambda i: (0,) * len(shape) + (i,))
    out_shape = [jax.ShapeDtypeStruct(s + (batch,), dtype)
                 for s in ((N, 4), (N + 1, 12), (N, 4), (N + 1, 12), (_N_RESIDUAL,), (N, 16))]
    compiler_params = None
    if not interpret:
        from jax.experimental.pallas import triton as plt

        compiler_params = plt.CompilerParams(num_warps=num_warps, num_stages=num_stages)
    out = pl.pallas_call(
        kernel,
        grid=(batch // block,),
        in_specs=[lanes(_N_CASE), lanes(len(PARAM_FIELDS))],
        out_specs=[lanes(*s.shape[:-1]) for s in out_shape],
        out_shape=out_shape,
        interpret=interpret,
        compiler_params=compiler_params,
        name="lnt_plan",
    )(cases, params.astype(dtype))
    return tuple(out[:5])  # the last output is the kernel's scratch (G_k's sway rows)


def case_columns(m: Maneuver, dtype=None):
    """A batch of maneuvers (leading axis B) as the kernel's (13, B) input."""
    dtype = dtype or jnp.result_type(m.q0)
    tf = jnp.broadcast_to(jnp.asarray(m.tf, dtype), jnp.shape(m.q0)[:-1])
    return jnp.concatenate([jnp.asarray(m.q0, dtype), jnp.asarray(m.qf, dtype), tf[..., None],
                            jnp.asarray(m.sway0, dtype)], axis=-1).T


def param_columns(params: CraneParams, batch: int, dtype):
    """The crane's `PARAM_FIELDS` as the kernel's (14, B) input (each field a scalar or one
    per case)."""
    return jnp.stack([jnp.broadcast_to(jnp.asarray(getattr(params, f), dtype), (batch,))
                      for f in PARAM_FIELDS])


class PallasPlans(NamedTuple):
    """The kernel's plans of a batch (leading axis B).

    Attributes:
      us: planned inputs (B, N, 4); xs: their nonlinear rollout (B, N + 1, 12).
      nominal_us, nominal_xs: the quintic's (B, N, 4), (B, N + 1, 12).
      residual_sway: the plan's max |th5|, |th6| over the window after tf (B, 2) [rad], by
        the grid check (`jaxdp.metrics.measure` of `xs`); NaN without a check.
      quintic_residual_sway: the quintic's (B, 2).
    """

    us: Float[Array, "B N 4"]
    xs: Float[Array, "B N+1 12"]
    nominal_us: Float[Array, "B N 4"]
    nominal_xs: Float[Array, "B N+1 12"]
    residual_sway: Float[Array, "B 2"]
    quintic_residual_sway: Float[Array, "B 2"]


def check_kernel_config(config) -> None:
    """Raise `SettingError` (naming ``kernel``) unless `config` (a validated `PlannerConfig`)
    is a plan the kernel implements: LNT, the sequential Gramian, RK4 step Jacobians, one
    substep."""
    from ..validation import SettingError

    got = dict(method=config.method, solver=config.solver, parallel=config.parallel,
               discretization=config.discretization, substeps=config.substeps)
    ok = (config.method == "lnt" and config.solver == "gramian" and not config.parallel
          and config.discretization in ("rk4", "rk4-structured") and config.substeps == 1)
    if not ok:
        shown = ", ".join(f"{k}={v!r}" for k, v in got.items())
        raise SettingError(
            "kernel", "kernel='pallas' (the fused LNT kernel, jaxdp.experimental.pallas_plan) "
            "needs method='lnt', solver='gramian', parallel=False, discretization 'rk4' or "
            f"'rk4-structured' and substeps=1; got {shown}")


def _block_for(batch: int, block: int | None, interpret: bool) -> int:
    """The program size: `block`, or by default 64 cases on a GPU and the whole batch (up to
    256) in the interpreter, never more than the batch rounded up to a power of two."""
    if block is None:
        block = 256 if interpret else 64
    return min(block, 1 << max(0, math.ceil(math.log2(max(batch, 1)))))


def _run(cases, params, config, check, block, interpret, num_warps=4, num_stages=None):
    """`plan_kernel` on (13, B), (14, B) columns of any B: padded to a multiple of the block
    (with copies of the first case), the padding dropped; outputs batch first."""
    batch = cases.shape[1]
    interpret = default_interpret() if interpret is None else bool(interpret)
    block = _block_for(batch, block, interpret)
    padded = -(-batch // block) * block
    if padded != batch:
        fill = lambda a: jnp.concatenate(
            [a, jnp.broadcast_to(a[:, :1], (a.shape[0], padded - batch))], axis=1)
        cases, params = fill(cases), fill(params)
    out = plan_kernel(cases, params, steps=config.steps, penalty=float(config.penalty),
                      integral=config.effort == "integral", check=check, block=block,
                      interpret=interpret, num_warps=num_warps, num_stages=num_stages)
    us, xs, nus, nxs, res = (jnp.moveaxis(a[..., :batch], -1, 0) for a in out)
    return PallasPlans(us, xs, nus, nxs, res[:, :2], res[:, 2:])


def plan_batch_pallas(maneuvers: Maneuver, params: CraneParams = CraneParams(),
                      config=None, *, check: Check | None = GRID_CHECK,
                      block: int | None = None, interpret: bool | None = None,
                      num_warps: int = 4, num_stages: int | None = None) -> PallasPlans:
    """The LNT plans of a batch of maneuvers and their grid-check residual sway, by the kernel.

    Args:
      maneuvers: a `Maneuver` whose fields have a leading batch axis B (`Scenarios.maneuver`).
      params: the crane; each field a scalar or one value per case (a payload mass per case:
        ``params._replace(m=masses)``).
      config: a `PlannerConfig` the kernel implements (`check_kernel_config`; default
        ``PlannerConfig(method="lnt")``); its `kernel` field is not read.
      check: the grid check's window (`GRID_CHECK`, as `plan_batch(..., check_dt=0.02)` at
        N = 350), or None for none.
      block: cases a program (a power of two; default 64 on a GPU, the batch up to 256 in the
        interpreter). interpret: the Pallas interpreter (default: on any backend but a GPU).
      num_warps, num_stages: Triton's.

    Returns:
      `PallasPlans`, batch first.
    """
    from ..planning.planner import PlannerConfig

    config = PlannerConfig(*(config or PlannerConfig(method="lnt"))).validate()
    check_kernel_config(config)
    dtype = initial_state(maneuvers).dtype
    cases = case_columns(maneuvers, dtype)
    cols = param_columns(params, cases.shape[1], dtype)
    return _run(cases, cols, config, check, block, interpret, num_warps, num_stages)


# ------------------------------------------------------- one maneuver, for jaxdp.plan (vmap)

@functools.cache
def _single(config):
    """One maneuver's kernel outputs as a function of (case (13,), params (14,)), whose vmap
    runs the batched kernel (a custom batching rule) rather than one program per case."""

    def batched(cases, cols):  # (B, 13), (B, 14) -> PallasPlans, batch first
        return _run(cases.T, cols.T, config, None, None, None)

    @jax.custom_batching.custom_vmap
    def one(case, cols):
        return jax.tree.map(lambda a: a[0], batched(case[None], cols[None]))

    @one.def_vmap
    def rule(axis_size, in_batched, case, cols):
        case, cols = (a if b else jnp.broadcast_to(a, (axis_size,) + a.shape)
                      for a, b in zip((case, cols), in_batched))
        out = batched(case, cols)
        return out, jax.tree.map(lambda _: True, out)

    return one


def plan_pallas(m: Maneuver, params: CraneParams, config):
    """`jaxdp.plan` of one maneuver by the kernel (what ``PlannerConfig(kernel="pallas")``
    dispatches to): the same `Plan` as the XLA path (`config` validated, LNT); under
    `jax.vmap` the cases go to the batched kernel together."""
    from ..model.validity import physically_valid
    from ..planning.planner import Plan, problem_cost

    check_kernel_config(config)
    dtype = initial_state(m).dtype
    case = case_columns(jax.tree.map(lambda a: jnp.asarray(a)[None], m), dtype)[:, 0]
    cols = param_columns(params, 1, dtype)[:, 0]
    out = _single(config)(case, cols)
    h = jnp.asarray(m.tf, dtype) / config.steps
    goal = goal_state(m).astype(dtype)
    cost = problem_cost(out.xs, out.us, out.nominal_us, goal, h, config)
    err = jnp.linalg.norm(out.xs[-1] - goal)
    finite = jnp.all(jnp.isfinite(out.us)) & jnp.all(jnp.isfinite(out.xs))
    return Plan(out.us, out.xs, out.nominal_us, out.nominal_xs, h, cost[None], err[None],
                jnp.array(1), jnp.array(True), finite, physically_valid(m, params))


register_kernel("pallas", check_kernel_config, plan_pallas)
