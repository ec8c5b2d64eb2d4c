"""Iterated batches that stop when done (`jaxdp.fleet.compaction`): the host-driven passes on the
running cases equal the vmapped scan; bucket sizes stay on their ladder."""

import math

import jax
import numpy as np
import pytest

import jaxdp
from jaxdp.fleet import compaction
from jaxdp.validation import SettingError

P = jaxdp.CraneParams()
CFG = jaxdp.PlannerConfig(steps=60, method="iterated")  # Riccati, at most 8 passes
CASES = jaxdp.random_scenarios(16, seed=0)


def vmapped(config):
    """The batch planned by the vmapped `jaxdp.plan` (the scan: every case all passes)."""
    return jax.vmap(lambda m, w: jaxdp.plan(m, P._replace(m=w), config))(
        CASES.maneuver, CASES.payload_mass)


def assert_same_plans(a, b):
    # Against the eagerly vmapped plan (another program than plan_batch's jitted chunk) the
    # Riccati pass at p = 1e6 rounds differently: measured up to 2e-9 in us after one pass.
    np.testing.assert_array_equal(b.iterations, a.iterations)
    np.testing.assert_array_equal(b.converged, a.converged)
    np.testing.assert_allclose(b.us, a.us, rtol=0, atol=1e-8)
    np.testing.assert_allclose(b.xs, a.xs, rtol=0, atol=1e-8)
    # (p = 1e6 times the terminal error squared: round-off of 1e-10 in x_N shows at 1e-8)
    np.testing.assert_allclose(b.cost, a.cost, rtol=1e-7, atol=0)
    np.testing.assert_allclose(b.terminal_error, a.terminal_error, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(b.finite, a.finite)
    np.testing.assert_array_equal(b.valid, a.valid)


def test_compacted_batch_equals_uncompacted():
    a = jaxdp.plan_batch(CASES, CFG, P, keep_plans=True, progress=False)
    b = jaxdp.plan_batch(CASES, CFG, P, keep_plans=True, progress=False, compact=True)
    assert len(set(a.iterations.tolist())) > 1  # the cases stop at different passes
    np.testing.assert_array_equal(b.iterations, a.iterations)
    np.testing.assert_array_equal(b.converged, a.converged)
    np.testing.assert_array_equal(b.status, a.status)
    np.testing.assert_allclose(b.us, a.us, rtol=0, atol=1e-10)  # measured 3.6e-12
    np.testing.assert_allclose(b.residual_sway, a.residual_sway, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.terminal_error, a.terminal_error, rtol=1e-9, atol=1e-12)


def test_plans_and_buckets_follow_the_iteration_counts():
    passes = []
    plans, run = compaction.plan_iterated(
        CASES.maneuver, CASES.payload_mass, P, CFG, min_bucket=1,
        on_pass=lambda i, running, size: passes.append((i, running, size)))
    assert_same_plans(vmapped(CFG), plans)
    it = np.asarray(plans.iterations)
    # Pass i ran on the cases whose count exceeds i, at their bucket, and stopped when none ran.
    assert [r for _, r, _ in passes] == [int(np.sum(it > i)) for i in range(it.max())]
    assert run.running == tuple(r for _, r, _ in passes)
    assert run.sizes == tuple(s for _, _, s in passes)
    assert run.sizes[0] == 16 and list(run.sizes) == sorted(run.sizes, reverse=True)
    assert set(run.sizes) <= set(compaction.bucket_ladder(16, min_bucket=1))
    assert len(set(run.sizes)) < len(run.sizes)  # some passes shared a compiled size
    assert all(r <= s < 2 * r or s == 16 for r, s in zip(run.running, run.sizes))


def test_every_case_converged_at_the_first_pass():
    config = CFG._replace(tol=1e9)  # any accepted step is within the tolerance
    a = vmapped(config)
    b, run = compaction.plan_iterated(CASES.maneuver, CASES.payload_mass, P, config)
    assert (np.asarray(a.iterations) == 1).all() and np.asarray(a.converged).all()
    assert run.sizes == (16,)
    assert_same_plans(a, b)


def test_no_case_converges():
    config = CFG._replace(tol=0.0, passes=3)  # no decrease is within a zero tolerance
    a = vmapped(config)
    b, run = compaction.plan_iterated(CASES.maneuver, CASES.payload_mass, P, config)
    assert not np.asarray(a.converged).any()
    assert len(run.sizes) == int(np.max(a.iterations)) <= 3
    assert_same_plans(a, b)


def test_bucket_sizes():
    assert compaction.bucket_size(300, 1024) == 512
    assert compaction.bucket_size(3, 1024) == compaction.MIN_BUCKET
    assert compaction.bucket_size(3, 1024, min_bucket=1) == 4
    assert compaction.bucket_size(700, 1000) == 1000  # never above the batch
    assert compaction.bucket_size(5, 1024, multiple=4, min_bucket=1) == 8
    assert compaction.bucket_size(5, 1024, multiple=3, min_bucket=1) == 6
    for total, multiple, low in ((1000, 1, 8), (1024, 1, 1), (96, 4, 8), (7, 1, 8)):
        ladder = compaction.bucket_ladder(total, multiple, low)
        assert ladder[0] == total and all(s % multiple == 0 for s in ladder[1:])
        assert len(ladder) <= 1 + max(0, math.ceil(math.log2(total / max(low, multiple))))
        for n in range(1, total + 1):
            s = compaction.bucket_size(n, total, multiple, low)
            assert n <= s <= total and s in ladder


def test_only_the_iterated_method_is_compacted():
    with pytest.raises(SettingError, match="method"):
        compaction.iterate(CASES.maneuver, CASES.payload_mass, P,
                           CFG._replace(method="lnt").validate())
