"""Actuator limits and sway bounds (`jaxdp.limits`): peaks, the soft maximum, feasibility.

Small N (40) with LNT keeps the compilations short; the plans are judged with the library's
evaluation (RK4 substeps, <= 1 ms).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.limits import (
    CONSTRAINT_NAMES,
    SafetyBounds,
    check_plan,
    constraint_vector,
    limit_report,
    limits_array,
    plan_peaks,
    soft_abs_max,
)
from jaxdp.metrics import Check, default_substeps, resimulate

P = jaxdp.CraneParams()
DEG = math.pi / 180
N = 40
LNT = jaxdp.PlannerConfig(steps=N, method="lnt")
SUB = default_substeps(3.5, N)


@pytest.fixture(scope="module")
def plans():
    """LNT plans of A, B, C at tf = 3.5 s, their evaluations and reports (the compilations
    of ``jaxdp plan --method lnt --steps 40``, shared with test_tfsearch.py)."""
    out = {}
    for name in "ABC":
        m = jaxdp.maneuver(name, tf=3.5, dtype=jnp.float64)
        p = jaxdp.plan(m, P, LNT)
        metrics, trajectory = resimulate(p.us, m, P, check=Check(substeps=SUB))
        out[name] = (m, p, limit_report(metrics, trajectory, N, P, SafetyBounds(), us=p.us),
                     metrics)
    return out


def test_default_limits_are_the_documented_assumptions_and_vmap_still_works():
    v, a = limits_array(P)
    np.testing.assert_allclose(v, [30 * DEG, 20 * DEG, 25 * DEG, 0.8])
    np.testing.assert_allclose(a, [30 * DEG, 25 * DEG, 30 * DEG, 1.0])
    # every field stays a pytree leaf: the documented in_axes prefix still matches the tree
    in_axes = jax.tree.map(lambda _: None, P)._replace(m=0)
    batch = P._replace(m=jnp.array([495.0, 900.0]))
    masses = jax.vmap(lambda p: p.m * p.velocity_limit[0], in_axes=(in_axes,))(batch)
    np.testing.assert_allclose(masses, np.array([495.0, 900.0]) * 30 * DEG)
    with pytest.raises(ValueError, match="residual_sway_deg"):
        SafetyBounds(residual_sway_deg=0.0).validate()
    with pytest.raises(ValueError, match="max_sway_deg"):
        SafetyBounds(max_sway_deg=float("nan")).validate()


def test_soft_abs_max_is_a_bounded_smooth_upper_bound():
    v = jnp.array([0.3, -0.9, 0.1, 0.85, -0.2])
    for T in (0.1, 0.01, 0.001):
        s = soft_abs_max(v, T)
        assert 0.9 <= float(s) <= 0.9 + T * math.log(2 * v.size) + 1e-15
    # smooth at zero (where |v| is not) and its gradient is a probability-weighted sign
    g = jax.grad(lambda x: soft_abs_max(x, 0.01))(jnp.zeros(3))
    np.testing.assert_allclose(g, 0.0, atol=1e-15)
    g = jax.grad(lambda x: soft_abs_max(x, 0.01))(v)
    assert float(jnp.sum(jnp.abs(g))) == pytest.approx(1.0) and float(g[1]) < -0.9


def test_plan_peaks_equal_the_evaluation_and_the_quintic_closed_form(plans):
    m, p, rep, metrics = plans["B"]
    pv, pa = plan_peaks(p.xs, p.us)
    # joints are exact double integrators: the plan's rollout gives the evaluation's peaks
    np.testing.assert_allclose(pv, metrics.peak_velocity, rtol=1e-12)
    np.testing.assert_allclose(pa, metrics.peak_acceleration, rtol=1e-12)
    np.testing.assert_allclose(rep.peak_velocity, metrics.peak_velocity, rtol=1e-12)
    # the held quintic's peak velocity is the quintic's 1.875 D / tf (N even: a grid point
    # at tf / 2)
    qv, _ = plan_peaks(p.nominal_xs, p.nominal_us)
    d = np.abs(np.asarray(m.qf - m.q0))
    np.testing.assert_allclose(qv, 1.875 * d / 3.5, rtol=1e-12)


def test_paper_maneuvers_are_within_the_limits_at_3_5_s(plans):
    for name, (_, _, rep, _) in plans.items():
        assert bool(rep.feasible), name
        assert float(jnp.max(rep.constraints[:8])) < -0.1, name  # >= 10 % margin everywhere
    # LNT's linearization error leaves more than 0.5 deg of residual sway on A and C at
    # 3.5 s (the iterated planner leaves ~1e-5 deg): feasible (the limits), not ok (the sway)
    for name in "AC":
        rep = plans[name][2]
        assert bool(rep.feasible) and not bool(rep.ok)
        assert float(jnp.max(rep.residual_sway)) > 0.5 * DEG
        violated = [n for n, g in zip(CONSTRAINT_NAMES, rep.constraints) if g > 0]
        assert violated and all(n.startswith("residual") for n in violated)


def test_constraint_vector_flags_each_bound(plans):
    m, p, rep, _ = plans["B"]
    g = np.asarray(rep.constraints)
    assert g.shape == (13,) and len(CONSTRAINT_NAMES) == 13
    np.testing.assert_allclose(g[:4], np.asarray(rep.peak_velocity) / np.asarray(
        limits_array(P)[0]) - 1.0, rtol=1e-12)
    assert g[10] == g[11] == -1.0  # no sway bound by default
    # a sway bound below the sway during the maneuver, and a halved slew limit
    tight = SafetyBounds(max_sway_deg=1.0)
    slow = P._replace(velocity_limit=(0.5 * P.velocity_limit[0],) + P.velocity_limit[1:])
    g2 = constraint_vector(rep.peak_velocity, rep.peak_acceleration, rep.residual_sway,
                           rep.peak_sway, rep.terminal_joint_error, slow, tight)
    assert g2[0] > 0 and np.all(np.asarray(g2[10:12]) > 0)
    r2 = check_plan(p.us, m, slow, SafetyBounds(), check=Check(substeps=SUB))
    assert bool(r2.ok) is False and bool(r2.feasible) is False
    assert float(r2.violation) == pytest.approx(float(jnp.max(r2.constraints)))


def test_the_report_judges_the_joint_ranges(plans):
    """`LimitReport.joint_range` is `joint_range_use` of the plan (exact over [0, tf]); B keeps
    within every range, and a narrowed one (the telescope from 0.7 m, past B's 0.5 m start;
    validation bypassed) makes the plan neither feasible nor ok, its violation the range's,
    the 13 constraints unchanged."""
    from jaxdp.limits import joint_range_use

    m, p, rep, _ = plans["B"]
    np.testing.assert_allclose(rep.joint_range, joint_range_use(p.xs, p.us, p.h, P),
                               rtol=1e-9, atol=1e-12)
    assert np.all(np.asarray(rep.joint_range) <= 0) and bool(rep.feasible) and bool(rep.ok)
    narrow = P._replace(joint_lower=P.joint_lower[:3] + (0.7,))
    r2 = check_plan(p.us, m, narrow, SafetyBounds(), check=Check(substeps=SUB))
    past = (0.7 - float(m.q0[3])) / ((P.joint_upper[3] - 0.7) / 2)  # 0.2 m of a 0.9 m half-span
    assert float(r2.joint_range[3]) == pytest.approx(past, rel=1e-9)
    assert bool(r2.finite) and not bool(r2.feasible) and not bool(r2.ok)
    np.testing.assert_allclose(r2.constraints, rep.constraints, rtol=1e-12)
    assert float(r2.violation) == pytest.approx(past, rel=1e-9)
