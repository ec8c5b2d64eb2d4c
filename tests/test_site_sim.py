"""The work site in MuJoCo (`jaxdp.simulator.site_geometry`): its geoms against the Site and
the equations' signed distances, contacts and clearance of executed plans, and a run where
nothing touches equal to the run without the site (float64, C MuJoCo), MJX step by step
through a contact and a short plan on the site in MJX equal to the C run."""

import copy

import jax
import mujoco
import numpy as np
import pytest

import jaxdp
from jaxdp.cycle import (
    BODY_NAMES,
    BodyRadii,
    body_distances,
    body_positions,
    box_distance,
    capsule_distance,
    default_site,
    obstacle_names,
)
from jaxdp.cycle.site import site_boxes, stakes
from jaxdp.model import state
from jaxdp.simulator import (
    ExecutionCases,
    execute,
    servo_gains,
    servo_model,
    simulate_on_site,
    site_distances,
    site_model,
    site_report,
)
from jaxdp.simulator.model import state_to_qpos_qvel
from jaxdp.simulator.site_geometry import CRANE_CONTYPE, SITE_CONTYPE, site_geom_ids

B = jaxdp.maneuver("B")
STEPS = 100


def _turned_site():
    """The default site with yawed piles and headboard (the geoms' orientation is tested)."""
    site = default_site()
    return site._replace(piles=site.piles._replace(yaw=np.array([0.4, -1.0])),
                         headboard=site.headboard._replace(yaw=np.array(0.1)))


def _random_states(n, seed=0):
    """States over the crane's reach and beyond (bodies inside obstacles and the ground too)."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 12))
    x[:, 0] = rng.uniform(-np.pi, np.pi, n)
    x[:, 2] = rng.uniform(-0.8, 1.5, n)
    x[:, 4] = rng.uniform(-2.8, 1.0, n)
    x[:, 6] = rng.uniform(0.0, 2.5, n)
    x[:, 8] = rng.uniform(-1.0, 1.0, n)
    x[:, 10] = rng.uniform(-1.0, 1.0, n)
    return x


@pytest.fixture(scope="module")
def quintic_run():
    us, _ = jaxdp.plan_quintic(B, steps=STEPS)
    return simulate_on_site(np.asarray(us), B, default_site())


@pytest.fixture(scope="module")
def constrained_run():
    c = jaxdp.plan_constrained(B, config=jaxdp.PlannerConfig(steps=STEPS),
                               constraints=jaxdp.Constraints(clearance=0.05),
                               site=default_site())
    assert bool(c.feasible)
    return simulate_on_site(np.asarray(c.plan.us), B, default_site())


def test_geoms_are_the_site():
    """Every obstacle is a geom of its name with the Site's centre, size and yaw; the crane's
    spheres have the BodyRadii radii, no mass, and collide with the site only."""
    site, radii = _turned_site(), BodyRadii(boom_tip=0.25, grapple=0.35, payload=0.5)
    model, plain = site_model(site, radii=radii), servo_model()
    bodies, obstacles = site_geom_ids(model, site)
    names = obstacle_names(site)
    ground = model.geom(names[0])
    assert ground.type == mujoco.mjtGeom.mjGEOM_PLANE and ground.pos[2] == site.ground_z
    boxes = site_boxes(site)
    for i, name in enumerate(names[1:1 + len(boxes.yaw)]):
        g = model.geom(name)
        assert g.type == mujoco.mjtGeom.mjGEOM_BOX
        np.testing.assert_allclose(g.pos, boxes.center[i], atol=1e-15)
        np.testing.assert_allclose(g.size, boxes.half_size[i], atol=1e-15)
        yaw = float(boxes.yaw[i])
        np.testing.assert_allclose(g.quat, [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)], atol=1e-15)
    caps = stakes(site.load_space)
    for i, name in enumerate(names[1 + len(boxes.yaw):]):
        g = model.geom(name)
        assert g.type == mujoco.mjtGeom.mjGEOM_CAPSULE
        np.testing.assert_allclose(g.pos, (caps.a[i] + caps.b[i]) / 2, atol=1e-15)
        assert np.isclose(g.size[0], caps.radius[i]) and np.isclose(
            2 * g.size[1], np.linalg.norm(caps.b[i] - caps.a[i]))
    for name, radius in zip(BODY_NAMES, radii):
        assert model.geom(name).type == mujoco.mjtGeom.mjGEOM_SPHERE
        assert model.geom(name).size[0] == radius
    # collision bits: crane spheres vs site geoms only; the links collide with nothing
    contype, conaffinity = model.geom_contype, model.geom_conaffinity
    crane = set(bodies.tolist())
    for g in range(model.ngeom):
        if g in crane:
            assert (contype[g], conaffinity[g]) == (CRANE_CONTYPE, SITE_CONTYPE)
        elif g in set(obstacles.tolist()):
            assert (contype[g], conaffinity[g]) == (SITE_CONTYPE, CRANE_CONTYPE)
        else:
            assert contype[g] == 0 and conaffinity[g] == 0
    assert not CRANE_CONTYPE & SITE_CONTYPE
    # the same machine: masses, inertias, actuators, options (but contacts on)
    for field in ("body_mass", "body_inertia", "body_pos", "dof_damping", "actuator_gainprm"):
        np.testing.assert_array_equal(getattr(model, field), getattr(plain, field))
    assert model.opt.integrator == plain.opt.integrator
    assert model.opt.timestep == plain.opt.timestep
    assert not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT


def test_mujoco_distances_are_the_equations():
    """mj_geomDistance of each sphere to each geom equals box_distance / capsule_distance /
    the ground's of the sphere's centre, less its radius, and the kinematics put the spheres
    at body_positions (eqs. 1-9): body_distances to round-off, inside the obstacles too."""
    site, radii = _turned_site(), BodyRadii()
    model = site_model(site, radii=radii)
    x = _random_states(400)
    d = site_distances(model, x, site)
    eq = np.asarray(jax.vmap(lambda s: body_distances(s, site, radii=radii))(x))
    assert (eq < 0).any() and (eq > 0).any()
    np.testing.assert_allclose(d, eq, rtol=0, atol=1e-12)
    # the primitives at the spheres' centres as MuJoCo places them
    bodies, obstacles = site_geom_ids(model, site)
    data = mujoco.MjData(model)
    boxes, caps = site_boxes(site), stakes(site.load_space)
    nb = len(boxes.yaw)
    for k in range(0, 400, 40):
        data.qpos[:], _ = state_to_qpos_qvel(model, x[k])
        mujoco.mj_kinematics(model, data)
        centres = data.geom_xpos[bodies]
        np.testing.assert_allclose(centres, body_positions(x[k], jaxdp.CraneParams()),
                                   atol=1e-12)
        for i, (c, r) in enumerate(zip(centres, radii)):
            want = [c[2] - site.ground_z]
            want += [float(box_distance(c, jax.tree.map(lambda a, j=j: a[j], boxes)))
                     for j in range(nb)]
            want += [float(capsule_distance(c, jax.tree.map(lambda a, j=j: a[j], caps)))
                     for j in range(len(caps.radius))]
            got = [mujoco.mj_geomDistance(model, data, bodies[i], g, 1e3, None)
                   for g in obstacles]
            np.testing.assert_allclose(got, np.asarray(want) - r, atol=1e-12)


def test_quintic_hits_a_stake(quintic_run):
    """B's quintic swings the payload into a +y stake: contacts, negative clearance, and the
    distances along the run equal the equations'."""
    r = quintic_run.report
    assert not r.collision_free and not r.diverged and r.warnings == ()
    assert r.contact_steps > 0 and r.min_clearance_m < 0
    assert [p[:2] for p in r.contact_pairs] == [("payload", "stake_+y_2")]
    assert r.nearest == ("payload", "stake_+y_2") and 1.0 < r.first_contact_s < 2.0
    # a contact is an overlap and the reverse, state by state
    assert r.contact_steps == int((r.distances < 0).any(axis=(1, 2)).sum())
    assert sum(p[2] for p in r.contact_pairs) == r.contact_steps
    eq = np.asarray(jax.vmap(lambda s: body_distances(s, default_site()))(quintic_run.x[::5]))
    np.testing.assert_allclose(r.distances[::5], eq, rtol=0, atol=1e-12)
    # the residual sway is the execution's (every physics step over t >= tf)
    late = quintic_run.t >= float(B.tf) - 1e-9
    sway = np.abs(state.sway_angles(quintic_run.x[late])).max(axis=0)
    np.testing.assert_allclose(r.residual_sway, sway, rtol=1e-12)


def test_constrained_plan_clears_the_site(constrained_run):
    """The plan that keeps 5 cm on the equations keeps nearly 5 cm through the servos."""
    r = constrained_run.report
    assert r.collision_free and r.contact_steps == 0 and r.contact_pairs == ()
    assert np.isnan(r.first_contact_s)
    assert 0.04 < r.min_clearance_m < 0.052, r.min_clearance_m
    assert np.degrees(r.residual_sway).max() < 1.0


def test_no_contact_run_is_the_run_without_the_site(constrained_run):
    """Nothing touches, so the geometry changes nothing: the same command on the servo model
    without the site gives the same states to round-off."""
    run = constrained_run
    plain, on_site = servo_model(), site_model(default_site())
    x0 = run.x[0]
    kp, kv = servo_gains(plain, x0)
    p = jaxdp.CraneParams()
    cases = ExecutionCases(x0[None], run.samples_q[None], run.samples_qd[None], kp[None],
                           kv[None], np.array([p.m]), np.array([p.b5]), np.array([p.b6]),
                           np.array([float(B.tf)]))
    duration = float(run.t[-1])
    free = execute(plain, cases, run.samples_t, duration, nthread=1)
    again = execute(on_site, cases, run.samples_t, duration, nthread=1)
    np.testing.assert_allclose(again.x, free.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.x, free.x[0], rtol=0, atol=1e-12)


def test_report_flags_a_reset_and_a_foreign_model(quintic_run):
    model = site_model(default_site())
    t = quintic_run.t[:50].copy()
    t[30:] -= t[30]  # MuJoCo's silent reset: time back to 0
    r = site_report(model, t, quintic_run.x[:50], default_site(), float(B.tf))
    assert r.diverged and not r.collision_free
    bad = quintic_run.x[:50].copy()
    bad[10, 0] = np.nan
    r = site_report(model, quintic_run.t[:50], bad, default_site(), float(B.tf))
    assert r.diverged and not r.collision_free and np.isnan(r.min_clearance_m)
    with pytest.raises(ValueError, match="site_model"):
        site_report(servo_model(), quintic_run.t[:5], quintic_run.x[:5], default_site(), 3.5)


def test_mjx_steps_the_contact_like_cpu_mujoco(quintic_run):
    """MJX collides the same geoms: from the state where the payload presses into the stake
    (crane joints free), mjx.step follows mj_step over 100 steps to the solvers' tolerance
    (1e-8), where the contact moves the joints by 1e-3 to 1e-1."""
    try:
        from mujoco import mjx
    except ImportError:
        pytest.skip("mujoco-mjx is not installed")
    model = site_model(default_site())
    k = int(np.argmin(quintic_run.report.clearance))
    qpos, qvel = state_to_qpos_qvel(model, quintic_run.x[k])
    ends = []
    for contact in (True, False):
        m = copy.copy(model)
        if not contact:
            m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        data = mujoco.MjData(m)
        data.qpos[:], data.qvel[:] = qpos, qvel
        mujoco.mj_forward(m, data)
        assert data.ncon == int(contact)
        if contact:
            with jax.numpy_rank_promotion("allow"):  # MJX relies on implicit rank promotion
                mx, dx = mjx.put_model(m), mjx.put_data(m, data)
                step = jax.jit(mjx.step)
                for _ in range(100):
                    dx = step(mx, dx)
        for _ in range(100):
            mujoco.mj_step(m, data)
        ends.append(data.qpos.copy())
    assert np.abs(ends[0] - ends[1]).max() > 1e-2
    np.testing.assert_allclose(np.asarray(dx.qpos), ends[0], rtol=0, atol=1e-7)


def test_a_plan_on_the_site_in_mjx_is_the_c_mujoco_run():
    """simulate_on_site(sim="mjx") end to end: a short plan (300 physics steps) that brings the
    payload toward stake_+y_2 without touching it, executed in MJX on the site model, equals
    the C MuJoCo run: every state, the distance table of the replay and the residual sway."""
    pytest.importorskip("mujoco.mjx")
    site = default_site()
    m = jaxdp.Maneuver(np.array([0.165, 0.887, -1.899, 0.71]),
                       np.array([0.19, 0.876, -1.888, 0.741]), 0.25,
                       np.array([0.02, 0.0, 0.05, 0.0]))
    us, _ = jaxdp.plan_quintic(m, steps=25)
    c = simulate_on_site(np.asarray(us), m, site, command="plain", hold=0.05)
    j = simulate_on_site(np.asarray(us), m, site, command="plain", hold=0.05, sim="mjx")
    assert c.x.shape == (301, 12) and c.report.collision_free and j.report.collision_free
    assert c.report.nearest == ("payload", "stake_+y_2") and 0.0 < c.report.min_clearance_m < 0.1
    np.testing.assert_allclose(j.t, c.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(j.x, c.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(j.report.distances, c.report.distances, rtol=0, atol=1e-9)
    np.testing.assert_allclose(j.report.residual_sway, c.report.residual_sway, rtol=0,
                               atol=1e-9)
    assert j.report.contact_steps == c.report.contact_steps == 0 and not j.report.diverged
