"""Batch planning (`jaxdp.fleet.batch`) and scenario generation (`jaxdp.fleet.scenarios`)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdp
from jaxdp.batching import chunk_for_memory, free_memory_bytes
from jaxdp.fleet.batch import STATUS, auto_chunk_size, chunk_bytes_per_case, plan_batch, summarize
from jaxdp.fleet.scenarios import Scenarios, Workspace, grid_scenarios, random_scenarios
from jaxdp.model.kinematics import boom_tip_position

CFG = jaxdp.PlannerConfig(steps=30, method="lnt")
P = jaxdp.CraneParams()


def test_random_scenarios_are_seeded_and_prefix_stable():
    a, b = random_scenarios(10, seed=3), random_scenarios(300, seed=3)
    for x, y in zip(a.maneuver, b.maneuver):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y)[:10])
    assert not np.allclose(np.asarray(random_scenarios(10, seed=4).maneuver.q0), a.maneuver.q0)


def test_random_scenarios_respect_ranges_and_workspace():
    s = random_scenarios(600, seed=0, sway_deg=30.0, sway_rate_deg_s=30.0)
    m = s.maneuver
    lo, hi = np.asarray(P.joint_lower), np.asarray(P.joint_upper)
    ws = Workspace()
    for q in (np.asarray(m.q0), np.asarray(m.qf)):
        assert np.all(q >= lo) and np.all(q <= hi)
        tip = np.asarray(jnp.stack([boom_tip_position(qi, P) for qi in jnp.asarray(q[:50])]))
        reach, height = np.hypot(tip[:, 0], tip[:, 1]), tip[:, 2]  # eqs. 1-3, independently
        assert np.all((reach >= ws.reach[0]) & (reach <= ws.reach[1]))
        assert np.all((height >= ws.height[0]) & (height <= ws.height[1]))
    move = np.abs(np.asarray(m.qf) - np.asarray(m.q0))
    assert np.all(move <= np.radians([90, 40, 60, 0]) + np.array([0, 0, 0, 1.5]) + 1e-12)
    sway = np.degrees(np.asarray(m.sway0))
    assert np.all(np.abs(sway) <= 30.0 + 1e-9) and np.abs(sway).max() > 25.0
    assert np.all((np.asarray(m.tf) >= 3.0) & (np.asarray(m.tf) <= 6.0))
    mass = np.asarray(s.payload_mass)
    assert np.all((mass >= 495.0) & (mass <= 1500.0))


def test_grid_is_the_full_product():
    sways = [(0, 0, 0, 0), (0.1, 0, -0.1, 0)]
    g = grid_scenarios("AB", sways, tfs=(3.0, 4.0, 5.0), payloads=(495.0, 900.0))
    assert g.size == 2 * 2 * 3 * 2
    # Last axis fastest: payload, then tf, then sway, then maneuver.
    np.testing.assert_allclose(np.asarray(g.payload_mass[:2]), [495.0, 900.0])
    np.testing.assert_allclose(np.asarray(g.maneuver.tf[:6:2]), [3.0, 4.0, 5.0])
    np.testing.assert_allclose(np.asarray(g.maneuver.sway0[6]), sways[1])
    np.testing.assert_allclose(np.asarray(g.maneuver.q0[12]), jaxdp.maneuver("B").q0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n=0), "n must be an integer >= 1"),
        (dict(n=4, tf_range=(0.0, 3.0)), "tf_range must be"),
        (dict(n=4, payload_kg=(600.0, 500.0)), "payload_kg must be"),
        (dict(n=4, sway_deg=95.0), "sway_deg must be a finite number >= 0 and < 90 deg"),
        (dict(n=4, max_move=(1, 2, 3)), "max_move must be 4 numbers"),
    ],
)
def test_random_scenarios_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        random_scenarios(**kwargs)


@pytest.fixture(scope="module")
def cases():
    return random_scenarios(6, seed=11)


@pytest.fixture(scope="module")
def batch(cases):
    return plan_batch(cases, CFG, chunk_size=6, keep_plans=True, progress=False)


def test_batch_equals_a_loop_of_single_plans(cases, batch):
    for i in range(cases.size):
        sc = cases.take(i)
        single = jaxdp.plan(sc.maneuver, P._replace(m=sc.payload_mass), CFG)
        np.testing.assert_allclose(batch.us[i], np.asarray(single.us), rtol=1e-9, atol=1e-9)
    # the verdict is the result's: LNT at N = 30 leaves more than 0.5 deg on some cases, and
    # exactly those fail, for that reason (every case reaches its goal within the limits)
    over = np.degrees(batch.residual_sway.max(axis=1)) > 0.5
    assert over.any() and not over.all()
    np.testing.assert_array_equal(~batch.ok, over)
    assert {STATUS[int(s)] for s in batch.status[over]} == {"residual sway above tolerance"}
    # LNT removes most of the quintic's residual sway on these random maneuvers.
    assert np.median(batch.ratio.max(axis=1)) < 0.5


def test_chunked_equals_unchunked_and_progress_callback(cases, batch):
    seen = []
    chunked = plan_batch(cases, CFG, chunk_size=4, keep_plans=True, progress=False,
                         on_chunk=lambda lo, hi, r: seen.append((lo, hi, r.status.shape[0])))
    assert seen == [(0, 4, 4), (4, 6, 2)]  # the padded last chunk is cut back to its cases
    for name in ("us", "residual_sway", "quintic_residual_sway", "ratio", "status"):
        np.testing.assert_allclose(getattr(chunked, name), getattr(batch, name), rtol=1e-12,
                                   atol=1e-14)


def test_a_failing_case_is_flagged_and_does_not_poison_the_batch(cases, batch):
    tf = np.asarray(cases.maneuver.tf).copy()
    tf[1] = 0.02  # an impossible maneuver: the simulation blows up
    bad = Scenarios(cases.maneuver._replace(tf=jnp.asarray(tf)), cases.payload_mass)
    r = plan_batch(bad, CFG, chunk_size=6, progress=False)
    assert r.status[1] != 0 and not r.ok[1]
    assert STATUS[int(r.status[1])] in ("plan not finite", "simulation not finite")
    keep = np.arange(6) != 1
    # The others are unchanged (to round-off: the evaluation's substeps follow the longest tf).
    np.testing.assert_allclose(r.residual_sway[keep], batch.residual_sway[keep], rtol=1e-6)
    s = summarize(r)
    failing = 1 + int((~batch.ok[keep]).sum())
    assert s["n"] == 6 and s["failures"] == failing and s["ok"] == 6 - failing
    assert np.isfinite(s["ratio_median"]) and np.isfinite(s["ratio_p95"])
    assert s["finite"] == 5  # the case that blew up is left out of the statistics


def test_bad_scenarios_name_the_parameter(cases):
    mass = np.asarray(cases.payload_mass).copy()
    mass[0] = -1.0
    with pytest.raises(ValueError, match="payload_mass must be finite and > 0"):
        plan_batch(Scenarios(cases.maneuver, jnp.asarray(mass)), CFG, progress=False)
    q0 = np.asarray(cases.maneuver.q0).copy()
    q0[2, 1] = 3.0  # lift beyond its range
    with pytest.raises(ValueError, match=r"q0\[th2\]"):
        plan_batch(Scenarios(cases.maneuver._replace(q0=jnp.asarray(q0)), cases.payload_mass),
                   CFG, progress=False)
    with pytest.raises(ValueError, match="chunk_size must be"):
        plan_batch(cases, CFG, chunk_size=0, progress=False)


def test_chunks_sized_to_the_memory(cases, batch):
    # the rule: per device floor(budget / bytes a case), within [1, the batch's share], rounded
    # down to a multiple of 64 below the share
    assert chunk_for_memory(1e6, 10.5e6, 1, 1000) == 10
    assert chunk_for_memory(1e6, 200e6, 1, 1000) == 192
    assert chunk_for_memory(1e6, 1e12, 2, 1001) == 2 * 501
    assert chunk_for_memory(1e6, 0.0, 4, 1000) == 4
    with pytest.raises(ValueError, match="bytes_per_case"):
        chunk_for_memory(float("nan"), 1e6, 1, 10)
    # XLA's account of a chunk: at least the plans kept (N x 4 float64 a case), and the same a
    # case at 4 and 8 cases (the buffers grow with the chunk, fixed costs are small)
    per4 = chunk_bytes_per_case(cases, CFG, probe_per_device=4, keep_plans=True)
    assert CFG.steps * 4 * 8 < per4 < 50e6
    many = random_scenarios(1000, seed=3)
    seen = []
    chunk = auto_chunk_size(many, CFG, bytes_per_case=per4, memory_bytes=10.5 * per4,
                            memory_fraction=1.0, log=seen.append)
    assert chunk == 10 and seen and "chunk size 10" in seen[0]
    assert auto_chunk_size(many, CFG, bytes_per_case=per4, memory_bytes=1e15) == 1000
    assert auto_chunk_size(many, CFG, bytes_per_case=per4, memory_bytes=1e15,
                           max_per_device=64) == 64
    assert free_memory_bytes(jax.devices()[0]) > 0
    # a batch of <= 256 cases a device is one chunk, unprobed; the result is plan_batch's
    auto = plan_batch(cases, CFG, chunk_size="auto", keep_plans=True, progress=False)
    np.testing.assert_array_equal(auto.us, batch.us)
    with pytest.raises(ValueError, match="memory_fraction"):
        auto_chunk_size(many, CFG, memory_fraction=0.0)
    with pytest.raises(ValueError, match="chunk_size must be an int >= 1 or 'auto'"):
        plan_batch(cases, CFG, chunk_size="big", progress=False)


def test_sharded_over_four_host_devices_equals_one_device(run_on_host_devices):
    out = run_on_host_devices("""
        import jax
        jax.config.update("jax_enable_x64", True)
        import numpy as np, jaxdp
        from jaxdp.fleet.batch import plan_batch
        from jaxdp.fleet.scenarios import random_scenarios
        assert len(jax.devices()) == 4, jax.devices()
        s = random_scenarios(10, seed=5)
        cfg = jaxdp.PlannerConfig(steps=30, method="lnt")
        a = plan_batch(s, cfg, chunk_size=8, keep_plans=True, progress=False)
        b = plan_batch(s, cfg, chunk_size=8, keep_plans=True, progress=False,
                       devices=jax.devices()[:1])
        # Equal to round-off as amplified by the DP's terminal penalty (p = 1e6): XLA splits
        # the work differently over 4 devices.
        np.testing.assert_allclose(a.us, b.us, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(a.residual_sway, b.residual_sway, rtol=1e-6, atol=1e-12)
        np.testing.assert_array_equal(a.status, b.status)
        print("sharded ok", a.us.shape)
    """)
    assert "sharded ok (10, 30, 4)" in out


def test_coarse_check_matches_the_1_ms_check_and_reuses_the_planner_rollouts(cases, batch):
    """A 60 Hz check (window sampled at 60 Hz, [0, tf] in steps <= 1/60 s) gives the 1 ms
    check's residual sway to 1e-3 deg; where check_dt >= tf / N the planner's own rollouts
    (plan and quintic) are judged and only the window is simulated."""
    from jaxdp.metrics import Check, measure

    assert Check.with_step(1e-3, 5.0, 30) == Check(167, 1200, 2)
    assert Check.with_step(0.02, 5.0, 350) == Check(1, 300, 1)
    fast = plan_batch(cases, CFG, chunk_size=6, keep_plans=True, progress=False,
                      check_dt=1 / 60)
    np.testing.assert_array_equal(fast.us, batch.us)
    np.testing.assert_array_equal(fast.status, batch.status)
    assert np.degrees(np.abs(fast.residual_sway - batch.residual_sway)).max() < 1e-3
    assert np.degrees(np.abs(fast.quintic_residual_sway - batch.quintic_residual_sway)).max() < 1e-2
    # N = 60, check_dt = 0.1 s >= tf / N: measure() of the planner's rollouts, window 60 x 1.
    cfg = CFG._replace(steps=60)
    grid = plan_batch(cases, cfg, chunk_size=6, progress=False, check_dt=0.1)
    sc = cases.take(2)
    p = P._replace(m=sc.payload_mass)
    dp = jaxdp.plan(sc.maneuver, p, cfg)
    for xs, us, got in ((dp.xs, dp.us, grid.residual_sway[2]),
                        (dp.nominal_xs, dp.nominal_us, grid.quintic_residual_sway[2])):
        metrics, _ = measure(xs, us, sc.maneuver, p, Check(hold_steps=60, hold_substeps=1))
        np.testing.assert_allclose(got, np.asarray(metrics.residual_sway), rtol=1e-10, atol=1e-14)
