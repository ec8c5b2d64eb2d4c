"""A plain NumPy/SciPy implementation of jaxdp's LNT planner (no JAX), for tests and benchmarks.

The same algorithm as ``jaxdp.plan(..., PlannerConfig(method="lnt"))``, step by step:

1. nominal input u_bar: the quintic's zero-order-hold mean accelerations on the
   grid t_k = k h, h = tf / N (jaxdp/nominal.py);
2. nominal states x_bar: RK4 rollout of u_bar with `substeps` RK4 steps per
   step (jaxdp/sim.py), in scalar Python (the rollout is sequential; for a
   12-state model Python floats are faster than tiny NumPy arrays);
3. A_k, B_k along (x_bar, u_bar), vectorized over all N steps at once with
   NumPy broadcasting: "euler" A = I + h f_x, B = h f_u (eq. 35), "rk4" the
   Jacobians of one RK4 step, both by complex-step differentiation (exact to
   rounding; the dynamics below use only analytic operations) or, with
   ``jacobian="central"``, central differences;
4. the deviation LQ problem (eqs. 33-37): S = w I, z = 0, Q_N = p I,
   y_N = p (x_bar_N - x_f), with w = h (effort "integral") or 1 ("sum");
5. the backward DP recursion, eqs. 19-22, in a Python loop over N with
   `scipy.linalg.cho_factor` / `cho_solve` on H3;
6. the forward pass on the linear model from dx_1 = 0 (eq. 36), u = u_bar + du;
7. the nonlinear RK4 rollout of u: the complete plan.

The dynamics are eqs. 10-11 with the boom-tip accelerations written by hand
(the analytic J(q) of eqs. 1-3 and the (dJ/dt) qd term), not by autodiff as in
jaxdp/crane/kinematics.py, so agreement with jaxdp is also an independent check
of its dynamics.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from scipy.linalg.lapack import dpotrf, dpotrs

__all__ = [
    "CRANE_PARAMS",
    "ReferencePlan",
    "boom_tip_jacobian",
    "boom_tip_acceleration",
    "dynamics",
    "rk4_step",
    "quintic_inputs",
    "simulate",
    "jacobians",
    "CHOLESKY",
    "solve_lq",
    "rollout_lq",
    "plan_lnt",
]

#: Table I and Fig. 1 constants (the defaults of jaxdp.CraneParams; a test checks they agree).
CRANE_PARAMS = dict(
    d1=1.43, a1=0.15, a2=4.35, a3=0.43, d4cte=2.39,
    l0=0.14, l1=0.25, l2=0.80, m0=65.0, m=495.0, b5=200.0, b6=250.0, g=9.81,
)  # fmt: skip


class _P(NamedTuple):
    d1: float
    a1: float
    a2: float
    a3: float
    d4cte: float
    l0: float
    l1: float
    l2: float
    m0: float
    m: float
    b5: float
    b6: float
    g: float


def _params(params) -> _P:
    """Python floats from a dict, a jaxdp.CraneParams or None (the defaults)."""
    if params is None:
        params = CRANE_PARAMS
    get = params.get if isinstance(params, dict) else lambda k: getattr(params, k)
    return _P(*(float(get(k)) for k in _P._fields))


# ---------------------------------------------------------------------------
# Dynamics, written on components so one code path serves Python floats (with
# math.cos) and NumPy arrays of any shape, real or complex (with np.cos).


def _boom_tip_terms(q, qd, p: _P, cos, sin):
    """J(q) of eqs. 1-3, shape 3 x 4 as nested tuples, and the curvature (dJ/dt) qd (3,)."""
    th1, th2, th3, d4 = q
    th1d, th2d, th3d, d4d = qd
    c1, s1 = cos(th1), sin(th1)
    c2, s2 = cos(th2), sin(th2)
    c23, s23 = cos(th2 + th3), sin(th2 + th3)
    e = d4 + p.d4cte
    # x_bt = c1 R, y_bt = s1 R, z_bt = Z with
    R = -p.a1 + p.a2 * c2 - p.a3 * s23 + e * c23
    R3 = -p.a3 * c23 - e * s23  # dR/dth3
    R2 = -p.a2 * s2 + R3  # dR/dth2
    Z3 = -p.a3 * s23 + e * c23  # dZ/dth3
    Z2 = p.a2 * c2 + Z3  # dZ/dth2
    J = (
        (-s1 * R, c1 * R2, c1 * R3, c1 * c23),
        (c1 * R, s1 * R2, s1 * R3, s1 * c23),
        (0.0 * R, Z2, Z3, s23),
    )
    # (dJ/dt) qd: d/dt R3 = -Z3 w - s23 d4d, d/dt Z3 = R3 w + c23 d4d, w = th2d + th3d.
    w = th2d + th3d
    Rd = R2 * th2d + R3 * th3d + c23 * d4d
    Rdd0 = -p.a2 * c2 * th2d * th2d - Z3 * w * w - 2.0 * s23 * w * d4d
    Zdd0 = -p.a2 * s2 * th2d * th2d + R3 * w * w + 2.0 * c23 * w * d4d
    curv = (
        c1 * Rdd0 - 2.0 * s1 * th1d * Rd - c1 * R * th1d * th1d,
        s1 * Rdd0 + 2.0 * c1 * th1d * Rd - s1 * R * th1d * th1d,
        Zdd0,
    )
    return J, curv


def boom_tip_jacobian(q, params=None):
    """Analytic Jacobian d(x_bt, y_bt, z_bt)/dq of eqs. 1-3 at joints q (..., 4); (..., 3, 4)."""
    q = np.moveaxis(np.asarray(q), -1, 0)
    J, _ = _boom_tip_terms(q, np.zeros_like(q), _params(params), np.cos, np.sin)
    return np.stack([np.stack(np.broadcast_arrays(*row), -1) for row in J], -2)


def boom_tip_acceleration(q, qd, qdd, params=None):
    """Boom-tip acceleration J(q) qdd + (dJ/dt) qd, hand-derived; inputs (..., 4), out (..., 3)."""
    q, qd, qdd = (np.moveaxis(np.asarray(a), -1, 0) for a in (q, qd, qdd))
    acc = _boom_tip_accel(q, qd, qdd, _params(params), np.cos, np.sin)
    return np.stack(np.broadcast_arrays(*acc), -1)


def _boom_tip_accel(q, qd, qdd, p, cos, sin):
    J, curv = _boom_tip_terms(q, qd, p, cos, sin)
    return tuple(
        Ji[0] * qdd[0] + Ji[1] * qdd[1] + Ji[2] * qdd[2] + Ji[3] * qdd[3] + ci
        for Ji, ci in zip(J, curv, strict=True)
    )


def _xdot(x, u, p: _P, cos, sin):
    """Eqs. 10-11 and the double integrators; x: 12 components, u: 4; returns 12 components."""
    th1, th1d, th2, th2d, th3, th3d, d4, d4d, th5, th5d, th6, th6d = x
    th1dd = u[0]
    xdd, ydd, zdd = _boom_tip_accel((th1, th2, th3, d4), (th1d, th2d, th3d, d4d), u, p, cos, sin)
    c1, s1 = cos(th1), sin(th1)
    c5, s5 = cos(th5), sin(th5)
    c6, s6 = cos(th6), sin(th6)
    l3 = p.l1 + p.l2 * c6
    zg = zdd + p.g
    th1d2 = th1d * th1d
    rest5 = (p.m0 * p.l0 + p.m * l3) * (c5 * (c1 * xdd + s1 * ydd) + s5 * zg) - (
        p.m0 * p.l0 * p.l0 * s5 * c5 * th1d2
    ) + p.m * l3 * (
        -2.0 * p.l2 * s6 * th5d * th6d
        - p.l2 * c5 * s6 * th1dd
        - l3 * s5 * c5 * th1d2
        - 2.0 * p.l2 * c5 * c6 * th1d * th6d
    )  # eq. 10
    th5dd = -(p.b5 * th5d + rest5) / (p.m0 * p.l0 * p.l0 + p.m * l3 * l3)
    rest6 = p.m * p.l2 * (
        xdd * (-c6 * s1 - s5 * s6 * c1)
        + ydd * (c6 * c1 - s5 * s6 * s1)
        + c5 * s6 * zg
        + s5 * (p.l1 * c6 + p.l2) * th1dd
        + s6 * (p.l1 - l3 * c5 * c5) * th1d2
        + l3 * s6 * th5d * th5d
        + 2.0 * l3 * c5 * c6 * th1d * th5d
    )  # eq. 11
    th6dd = -(p.b6 * th6d + rest6) / (p.m * p.l2 * p.l2)
    return (th1d, u[0], th2d, u[1], th3d, u[2], d4d, u[3], th5d, th5dd, th6d, th6dd)


def _rk4(x, u, h, substeps, p, cos, sin):
    """`substeps` RK4 steps of h / substeps under a held u, on components."""
    dt = h / substeps
    for _ in range(substeps):
        k1 = _xdot(x, u, p, cos, sin)
        k2 = _xdot([a + 0.5 * dt * b for a, b in zip(x, k1)], u, p, cos, sin)
        k3 = _xdot([a + 0.5 * dt * b for a, b in zip(x, k2)], u, p, cos, sin)
        k4 = _xdot([a + dt * b for a, b in zip(x, k3)], u, p, cos, sin)
        x = [
            a + dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)
        ]
    return x


def dynamics(x, u, params=None):
    """xdot = f(x, u) for states (..., 12) and inputs (..., 4), as NumPy arrays; shape (..., 12)."""
    x, u = np.asarray(x), np.asarray(u)
    out = _xdot(list(np.moveaxis(x, -1, 0)), list(np.moveaxis(u, -1, 0)), _params(params),
                np.cos, np.sin)  # fmt: skip
    return np.stack(np.broadcast_arrays(*out), -1)


def rk4_step(x, u, h, params=None, substeps=1):
    """One zero-order-hold RK4 step for states (..., 12) and inputs (..., 4); shape (..., 12)."""
    x, u = np.asarray(x), np.asarray(u)
    out = _rk4(list(np.moveaxis(x, -1, 0)), list(np.moveaxis(u, -1, 0)), h, substeps,
               _params(params), np.cos, np.sin)  # fmt: skip
    return np.stack(np.broadcast_arrays(*out), -1)


def simulate(x0, us, h, params=None, substeps=1):
    """Nonlinear RK4 rollout x_0 .. x_N, shape (N + 1, 12), in scalar Python floats."""
    p = _params(params)
    h = float(h)
    x = [float(v) for v in x0]
    out = [x]
    for u in np.asarray(us, dtype=float).tolist():
        x = _rk4(x, u, h, substeps, p, math.cos, math.sin)
        out.append(x)
    return np.array(out)


# ---------------------------------------------------------------------------
# Nominal, Jacobians, DP.


def quintic_inputs(q0, qf, tf, steps):
    """ZOH mean accelerations of the quintic rest-to-rest trajectory on an N-step grid, (N, 4)."""
    q0, qf = np.asarray(q0, float), np.asarray(qf, float)
    r = np.linspace(0.0, 1.0, steps + 1)[:, None]
    qd = (qf - q0)[None] * 30.0 * r**2 * (1.0 - r) ** 2 / tf
    return (qd[1:] - qd[:-1]) / (tf / steps)


def jacobians(xs, us, h, params=None, discretization="euler", substeps=1, jacobian="complex",
              chunk=2048):  # fmt: skip
    """A_k (N, 12, 12) and B_k (N, 12, 4) along (xs[:N], us), vectorized over steps.

    discretization "euler": A = I + h f_x, B = h f_u (eq. 35); "rk4": Jacobians of
    `rk4_step`. jacobian "complex": complex step (exact to rounding); "central":
    central differences. The N steps are processed `chunk` at a time, all 16
    directions (12 states, 4 inputs) at once.
    """
    p = _params(params)
    N = us.shape[0]
    z = np.concatenate([np.asarray(xs[:N], float), np.asarray(us, float)], axis=1)  # (N, 16)
    nz = z.shape[1]
    if discretization == "euler":
        fn = lambda x, u: _xdot(x, u, p, np.cos, np.sin)
    elif discretization == "rk4":
        fn = lambda x, u: _rk4(x, u, h, substeps, p, np.cos, np.sin)
    else:
        raise ValueError(f"discretization must be 'euler' or 'rk4', got {discretization!r}")
    jac = np.empty((N, 12, nz))
    idx = np.arange(nz)
    for s in range(0, N, chunk):
        zt = z[s : s + chunk].T  # (16, n)
        n = zt.shape[1]
        if jacobian == "complex":
            eps = 1e-30
            zc = np.empty((nz, nz, n), complex)  # [component, direction, step]
            zc[...] = zt[:, None, :]
            zc[idx, idx, :] += 1j * eps
            out = fn(list(zc[:12]), list(zc[12:]))
            d = np.stack(np.broadcast_arrays(*out)).imag / eps  # (12, 16, n)
        elif jacobian == "central":
            step = 6e-6 * np.maximum(1.0, np.abs(zt))  # (16, n), ~ cbrt(machine eps)
            zc = np.empty((nz, 2 * nz, n))
            zc[...] = zt[:, None, :]
            zc[idx, idx, :] += step
            zc[idx, nz + idx, :] -= step
            out = np.stack(np.broadcast_arrays(*fn(list(zc[:12]), list(zc[12:]))))
            d = (out[:, :nz] - out[:, nz:]) / (2.0 * step[None])
        else:
            raise ValueError(f"jacobian must be 'complex' or 'central', got {jacobian!r}")
        jac[s : s + n] = d.transpose(2, 0, 1)
    A, B = jac[:, :, :12], jac[:, :, 12:]
    if discretization == "euler":
        return np.eye(12) + h * A, h * B  # eq. 35
    return np.ascontiguousarray(A), np.ascontiguousarray(B)


CHOLESKY = ("scipy", "lapack")


def solve_lq(A, B, S, z, QN, yN, etaN=0.0, Q=None, R=None, y=None, c=None, eta=None,
             cholesky="scipy"):  # fmt: skip
    """Backward DP recursion of eqs. 19-22 in a Python loop; terms given as None are zero.

    H3 is factored by `scipy.linalg.cho_factor` / `cho_solve` (cholesky="scipy",
    check_finite=False), or by the same LAPACK routines called directly,
    `scipy.linalg.lapack.dpotrf` / `dpotrs` (cholesky="lapack"), which skips
    the wrappers' ~15 us of Python overhead per step on a 4 x 4 matrix.

    Args:
      A (N, nx, nx), B (N, nx, nu), S (N, nu, nu), z (N, nu): dynamics and input cost;
      QN (nx, nx), yN (nx,), etaN: terminal cost; optional Q (N, nx, nx), R (N, nx, nu),
      y (N, nx), c (N, nx), eta (N,) as in eqs. 12-14; cholesky: "scipy" or "lapack".

    Returns:
      (K (N, nu, nx), k (N, nu), W_0, v_0, zeta_0): u_k = K_k x_k + k_k and Lambda_0.
    """
    if cholesky not in CHOLESKY:
        raise ValueError(f"cholesky must be one of {CHOLESKY}, got {cholesky!r}")
    fast = cholesky == "lapack"
    N, nx, nu = B.shape
    K = np.empty((N, nu, nx))
    kk = np.empty((N, nu))
    W, v, zeta = np.array(QN, float), np.array(yN, float), float(etaN)
    for i in range(N - 1, -1, -1):
        Ai, Bi = A[i], B[i]
        AT, BT = Ai.T, Bi.T
        if c is not None:
            Wc = W @ c[i]
            zeta += c[i] @ v + 0.5 * c[i] @ Wc
            vn = v + Wc
        else:
            vn = v
        WA, WB = W @ Ai, W @ Bi
        H1, H2, H3 = AT @ WA, AT @ WB, S[i] + BT @ WB  # eq. 19
        h4, h5 = AT @ vn, z[i] + BT @ vn
        if Q is not None:
            H1 = H1 + Q[i]
        if R is not None:
            H2 = H2 + R[i]
        if y is not None:
            h4 = h4 + y[i]
        H3 = 0.5 * (H3 + H3.T)
        rhs = np.column_stack([H2.T, h5])
        if fast:
            L, info = dpotrf(H3, lower=1)
            sol, info2 = dpotrs(L, rhs, lower=1)
            if info or info2:
                raise np.linalg.LinAlgError(f"H3 is not positive definite at step {i}")
            sol = -sol
        else:
            factor = cho_factor(H3, check_finite=False)
            sol = -cho_solve(factor, rhs, check_finite=False)  # eq. 20
        Ki, ki = sol[:, :nx], sol[:, nx]
        W = H1 + H2 @ Ki  # eq. 21
        W = 0.5 * (W + W.T)
        v = h4 + H2 @ ki
        zeta += (0.0 if eta is None else eta[i]) + 0.5 * h5 @ ki
        K[i], kk[i] = Ki, ki
    return K, kk, W, v, zeta


def rollout_lq(K, k, A, B, x0, c=None):
    """Forward pass u_k = K_k x_k + k_k on x_{k+1} = A_k x_k + B_k u_k (+ c_k); (xs, us)."""
    N = K.shape[0]
    xs = np.empty((N + 1, A.shape[1]))
    us = np.empty((N, K.shape[1]))
    x = xs[0] = np.asarray(x0, float)
    for i in range(N):
        u = us[i] = K[i] @ x + k[i]
        x = A[i] @ x + B[i] @ u
        if c is not None:
            x = x + c[i]
        xs[i + 1] = x
    return xs, us


# ---------------------------------------------------------------------------
# The planner.


class ReferencePlan(NamedTuple):
    """Result of `plan_lnt`, fields as in jaxdp.Plan, plus wall-clock seconds per phase."""

    us: np.ndarray
    xs: np.ndarray
    nominal_us: np.ndarray
    nominal_xs: np.ndarray
    h: float
    cost: float
    terminal_error: float
    timings: dict


def _states(q, sway=None):
    """[q_1, 0, q_2, 0, ..., sway] as in eqs. 25-26."""
    x = np.zeros(12)
    x[0:8:2] = np.asarray(q, float)
    if sway is not None:
        x[8:] = np.asarray(sway, float)
    return x


def plan_lnt(maneuver, params=None, steps=350, discretization="euler", penalty=1e6,
             effort="integral", substeps=1, jacobian="complex",
             cholesky="scipy") -> ReferencePlan:  # fmt: skip
    """The LNT planner (eqs. 30-37), as jaxdp.plan with PlannerConfig(method="lnt").

    Args:
      maneuver: any object with q0, qf (4,), tf, sway0 (4,) (a jaxdp.Maneuver works).
      params: dict or jaxdp.CraneParams-like object; None for Table I.
      steps: N; discretization "euler" (eq. 35) or "rk4"; penalty p; effort
        "integral" (w = h) or "sum" (w = 1); substeps: RK4 substeps per step;
        jacobian: "complex" (complex step) or "central" differences; cholesky:
        "scipy" (cho_factor / cho_solve) or "lapack" (dpotrf / dpotrs), see `solve_lq`.

    Returns:
      A `ReferencePlan`.
    """
    if effort not in ("integral", "sum"):
        raise ValueError(f"effort must be 'integral' or 'sum', got {effort!r}")
    t = {}
    tic = time.perf_counter()
    q0, qf = np.asarray(maneuver.q0, float), np.asarray(maneuver.qf, float)
    tf = float(maneuver.tf)
    N = int(steps)
    h = tf / N
    x0, x_goal = _states(q0, maneuver.sway0), _states(qf)
    ubar = quintic_inputs(q0, qf, tf, N)
    xbar = simulate(x0, ubar, h, params, substeps)
    t["nominal"] = (toc := time.perf_counter()) - tic

    A, B = jacobians(xbar, ubar, h, params, discretization, substeps, jacobian)
    t["jacobians"] = (tic := time.perf_counter()) - toc

    w = h if effort == "integral" else 1.0
    err = xbar[-1] - x_goal  # eq. 37
    S = np.broadcast_to(w * np.eye(4), (N, 4, 4))
    z = np.zeros((N, 4))  # w (u_bar - r) with r = u_bar
    QN, yN, etaN = penalty * np.eye(12), penalty * err, 0.5 * penalty * err @ err  # eq. 28
    K, k, *_ = solve_lq(A, B, S, z, QN, yN, etaN, cholesky=cholesky)
    t["dp"] = (toc := time.perf_counter()) - tic

    _, dus = rollout_lq(K, k, A, B, np.zeros(12))  # x_1* = 0 (eq. 36)
    us = ubar + dus
    t["forward"] = (tic := time.perf_counter()) - toc

    xs = simulate(x0, us, h, params, substeps)
    e = xs[-1] - x_goal
    cost = 0.5 * w * np.sum(dus**2) + 0.5 * penalty * e @ e
    t["rollout"] = time.perf_counter() - tic
    return ReferencePlan(us, xs, ubar, xbar, h, float(cost), float(np.linalg.norm(e)), t)
