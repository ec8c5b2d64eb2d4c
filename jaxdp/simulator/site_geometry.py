"""The work site as collision geometry of the MuJoCo crane, and what an execution on it reports.

The site (`jaxdp.cycle.site.Site`, in F_0, the crane's base frame, which is MuJoCo's world
frame here) becomes static geoms of the world body, one per obstacle and named as
`jaxdp.cycle.site.obstacle_names` names them: a plane at z = ground_z (``ground``), boxes for
the bunk floor, the headboard, the cab and the piles (their centres, half sizes and yaw about
z_0), capsules for the stakes (the segment and radius of `jaxdp.cycle.site.stakes`). The
crane's swinging bodies get the spheres of `jaxdp.cycle.site.BodyRadii` (named as
`jaxdp.cycle.site.BODY_NAMES`): ``boom_tip`` at the origin of F_4 (eqs. 1-3, the model's
``boom_tip`` site), ``grapple`` at m0 and ``payload`` at m (eqs. 7-9, the sites ``m0`` and
``m`` of the bodies g5 and g6). `site_model` adds them to the servo model
(`jaxdp.simulator.servo.servo_model`) and turns contacts on.

Only the crane's spheres and the site's geoms collide: the spheres have contype 1 and
conaffinity 2, the site's geoms contype 2 and conaffinity 1 (MuJoCo collides two geoms where
contype of one and conaffinity of the other share a bit), and the crane's own link geoms keep
contype = conaffinity = 0. The spheres carry no mass (the model's inertias are explicit,
``inertiafromgeom="false"``). So a run in which nothing touches is the run of the servo model
without the site, to round-off (tested); where a sphere reaches an obstacle MuJoCo's soft
contact (its defaults: condim 3, friction 1, solref (0.02, 1)) pushes it back.

`site_report` replays the states of an execution (every physics step, as
`simulate_on_site` records them) through MuJoCo's collision detection: the steps with a
crane-site contact and which (body, obstacle) pairs touched; the signed distance of every pair
at every state from MuJoCo's own geometry (`mujoco.mj_geomDistance`), the equations' table
`jaxdp.cycle.site.body_distances` computed by MuJoCo (they agree to round-off where nothing
overlaps, tested); the least of them; the residual sway over t >= tf; and whether MuJoCo reset
the run (time not advancing by one step) or warned. `simulate_on_site` is a plan executed on
the site as `jaxdp.simulator.evaluate.evaluate_plans` executes it without one: its 60 Hz
command computed on the controller's model (the servo model without the site: the command
does not know the site is there), run on the site model in C MuJoCo or MJX
(`jaxdp.simulator.execute.execute`), then `site_report`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import validation
from ..cycle.site import (
    BODY_NAMES,
    BodyRadii,
    Site,
    bunk_floor,
    obstacle_names,
    stakes,
    validate_site,
)
from ..model import state
from ..model.maneuvers import Maneuver, initial_state
from ..model.params import CraneParams
from .execute import SIMULATORS, ExecutionCases, _residual, execute
from .feedforward import COMMANDS, command_samples
from .model import build_mjcf, import_mujoco, joint_addresses
from .servo import ServoGains, servo_gains, servo_model

__all__ = [
    "CRANE_CONTYPE",
    "SITE_CONTYPE",
    "SiteReport",
    "SiteExecution",
    "site_model",
    "site_geom_ids",
    "site_distances",
    "site_report",
    "simulate_on_site",
]

#: Collision bits of the crane's spheres (contype; their conaffinity is `SITE_CONTYPE`).
CRANE_CONTYPE = 1
#: Collision bits of the site's geoms (contype; their conaffinity is `CRANE_CONTYPE`).
SITE_CONTYPE = 2

# Where each crane sphere sits: the model's site at that body's centre (`build_mjcf`).
_BODY_SITES = {"boom_tip": "boom_tip", "grapple": "m0", "payload": "m"}
# The largest distance `site_distances` measures [m]; farther pairs read as this.
_DISTMAX = 1e3


class SiteReport(NamedTuple):
    """What an execution on the site did (`site_report`).

    Attributes:
      t: the checked states' times (R,) [s].
      distances: the signed distance of each crane sphere to each obstacle at each checked
        state, from MuJoCo's geometry (`mujoco.mj_geomDistance`), (R, 3, n) [m]: rows in the
        order of `jaxdp.cycle.site.BODY_NAMES`, columns in that of `obstacle_names`
        (what `jaxdp.cycle.site.body_distances` gives from the equations); negative where a
        sphere overlaps an obstacle.
      clearance: the least of them at each checked state (R,) [m].
      min_clearance_m: the least over the run [m].
      nearest: the (body, obstacle) pair of `min_clearance_m`, and nearest_s its time [s].
      contact_steps: checked states (physics steps, where every step is checked) at which
        MuJoCo's collision detection finds a crane-site contact.
      contact_pairs: ((body, obstacle, steps), ...): the pairs that touched, with the number
        of checked states at which they did, in the order of the distance table.
      first_contact_s: the time of the first contact [s] (nan without one).
      collision_free: no contact, every distance >= 0 and the run not diverged.
      residual_sway: max |th5|, |th6| over t >= tf (2,) [rad].
      diverged: the run was reset by MuJoCo (time not advancing by one physics step) or a
        state is not finite (or the execution said so).
      warnings: MuJoCo's warnings raised while replaying the states (``mjWARN_CONTACTFULL``
        and so on), with their counts: ((name, count), ...).
      body_names, obstacle_names: the rows' and columns' names of `distances`.
    """

    t: np.ndarray
    distances: np.ndarray
    clearance: np.ndarray
    min_clearance_m: float
    nearest: tuple
    nearest_s: float
    contact_steps: int
    contact_pairs: tuple
    first_contact_s: float
    collision_free: bool
    residual_sway: np.ndarray
    diverged: bool
    warnings: tuple
    body_names: tuple
    obstacle_names: tuple


class SiteExecution(NamedTuple):
    """A plan executed on the site (`simulate_on_site`).

    Attributes:
      t: physics times (T,) [s], every step.
      x: states (T, 12), eq. 23 (th5 from F_C1).
      samples_t: the 60 Hz sample times (J,) [s]; samples_q, samples_qd: the command sent
        (J, 4).
      report: the `SiteReport` of the run.
    """

    t: np.ndarray
    x: np.ndarray
    samples_t: np.ndarray
    samples_q: np.ndarray
    samples_qd: np.ndarray
    report: SiteReport


def _single_site(site: Site) -> Site:
    validate_site(site)
    if np.ndim(site.ground_z) != 0:
        raise validation.SettingError(
            "site", f"site must be one site, got a batch of shape {np.shape(site.ground_z)}")
    return site


def site_model(
    site: Site,
    params: CraneParams = CraneParams(),
    radii: BodyRadii = BodyRadii(),
    timestep: float = 1e-3,
):
    """The servo model (`servo_model`: physical variant, a PD servo actuator per crane joint,
    implicitfast) with the site's obstacles as static geoms and the crane's bodies as spheres,
    contacts on (the module docstring).

    Args:
      site: one `jaxdp.cycle.site.Site` (checked by `validate_site`).
      params: the crane (concrete floats).
      radii: the spheres' radii (`BodyRadii`), each > 0.
      timestep: the physics step [s].

    Returns:
      A compiled `mujoco.MjModel`: `servo_model`'s bodies, joints, actuators and options, plus
      the geoms named by `obstacle_names(site)` (in the world body) and by `BODY_NAMES`.

    Examples:
      >>> from jaxdp.cycle import default_site
      >>> from jaxdp.simulator.site_geometry import site_model
      >>> model = site_model(default_site())
      >>> float(model.geom("stake_+y_2").size[0]), float(model.geom("payload").size[0])
      (0.1, 0.45)
    """
    mujoco = import_mujoco()
    site = _single_site(site)
    radii = BodyRadii(*radii)
    for name, r in radii._asdict().items():
        validation.number(f"radii.{name}", r, above=0, unit="m")
    if not (math.isfinite(timestep) and timestep > 0):
        raise ValueError(f"timestep must be > 0 s, got {timestep!r}")
    spec = mujoco.MjSpec.from_string(build_mjcf(params, "physical", timestep, servos=True))
    spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)

    def geom(parent, name, kind, rgba, contype, conaffinity, **fields):
        g = parent.add_geom()
        g.name, g.type, g.rgba = name, kind, rgba
        g.contype, g.conaffinity = contype, conaffinity
        for key, value in fields.items():
            setattr(g, key, value)
        return g

    solid = dict(contype=SITE_CONTYPE, conaffinity=CRANE_CONTYPE)
    world = spec.worldbody
    names = obstacle_names(site)
    geom(world, names[0], mujoco.mjtGeom.mjGEOM_PLANE, [0.45, 0.4, 0.3, 1],
         pos=[0.0, 0.0, float(site.ground_z)], size=[0.0, 0.0, 1.0], **solid)
    floor = bunk_floor(site.load_space)
    boxes = [(np.asarray(floor.center), np.asarray(floor.half_size), float(floor.yaw)),
             (site.headboard.center, site.headboard.half_size, site.headboard.yaw),
             (site.cab.center, site.cab.half_size, site.cab.yaw)]
    boxes += list(zip(np.asarray(site.piles.center), np.asarray(site.piles.half_size),
                      np.asarray(site.piles.yaw)))
    for name, (center, half_size, yaw) in zip(names[1:], boxes):
        yaw = float(yaw)
        geom(world, name, mujoco.mjtGeom.mjGEOM_BOX, [0.5, 0.5, 0.45, 1],
             pos=np.asarray(center, float), size=np.asarray(half_size, float),
             quat=[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], **solid)
    caps = stakes(site.load_space)
    for i, name in enumerate(names[1 + len(boxes):]):
        a, b = np.asarray(caps.a[i], float), np.asarray(caps.b[i], float)
        geom(world, name, mujoco.mjtGeom.mjGEOM_CAPSULE, [0.3, 0.3, 0.3, 1],
             fromto=np.concatenate([a, b]), size=[float(caps.radius[i]), 0.0, 0.0], **solid)
    for name, radius in zip(BODY_NAMES, radii):
        at = spec.site(_BODY_SITES[name])
        geom(at.parent, name, mujoco.mjtGeom.mjGEOM_SPHERE, [0.9, 0.5, 0.1, 0.4],
             pos=np.array(at.pos), size=[float(radius), 0.0, 0.0],
             contype=CRANE_CONTYPE, conaffinity=SITE_CONTYPE)
    model = spec.compile()
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # as servo_model
    return model


def site_geom_ids(model, site: Site):
    """The geom ids of the crane's spheres (3,) (`BODY_NAMES`) and of the site's obstacles (n,)
    (`obstacle_names(site)`) in a `site_model`; ValueError if one is missing."""
    mujoco = import_mujoco()

    def ids(names):
        out = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names])
        if np.any(out < 0):
            missing = [n for n, i in zip(names, out) if i < 0]
            raise ValueError(f"model must come from site_model(site): it has no geom {missing}")
        return out

    return ids(BODY_NAMES), ids(obstacle_names(site))


def _qpos(model, x):
    """MuJoCo's qpos (R, nq) of states x (R, 12) (`state_to_qpos_qvel`, vectorized)."""
    adr = joint_addresses(model)
    if "level" in adr:
        raise ValueError("model must be a site_model (physical variant), not 'paper'")
    q = state.joints(x)
    qpos = np.zeros((x.shape[0], model.nq))
    for i, name in enumerate(state.JOINT_NAMES):
        qpos[:, adr[name][0]] = q[:, i]
    qpos[:, adr["th5"][0]] = x[:, state.SWAY_ANGLES[0]] - q[:, 1] - q[:, 2]
    qpos[:, adr["th6"][0]] = x[:, state.SWAY_ANGLES[1]]
    return qpos


def _replay(model, x, site: Site):
    """Per state: the distance table (R, 3, n), which pairs are in contact (R, 3, n) bool, and
    the warnings raised; MuJoCo's position stage (mj_fwdPosition: kinematics and collision)."""
    mujoco = import_mujoco()
    bodies, obstacles = site_geom_ids(model, site)
    row = {int(g): i for i, g in enumerate(bodies)}
    col = {int(g): j for j, g in enumerate(obstacles)}
    x = np.asarray(x, float)
    qpos = _qpos(model, x)
    data = mujoco.MjData(model)
    distances = np.empty((x.shape[0], len(bodies), len(obstacles)))
    touching = np.zeros(distances.shape, bool)
    for k in range(x.shape[0]):
        data.qpos[:] = qpos[k]
        mujoco.mj_fwdPosition(model, data)
        for i, g1 in enumerate(bodies):
            for j, g2 in enumerate(obstacles):
                distances[k, i, j] = mujoco.mj_geomDistance(model, data, g1, g2, _DISTMAX, None)
        for c in range(data.ncon):
            contact = data.contact[c]
            if contact.exclude:
                continue
            a, b = int(contact.geom1), int(contact.geom2)
            if a in col:
                a, b = b, a
            if a in row and b in col:
                touching[k, row[a], col[b]] = True
    warnings = tuple((mujoco.mjtWarning(i).name, int(data.warning[i].number))
                     for i in range(int(mujoco.mjtWarning.mjNWARNING))
                     if data.warning[i].number)
    return distances, touching, warnings


def site_distances(model, x, site: Site) -> np.ndarray:
    """MuJoCo's signed distances (`mujoco.mj_geomDistance`) of each crane sphere to each
    obstacle at states x (R, 12) (eq. 23), (R, 3, n) [m]: the table that
    `jaxdp.cycle.site.body_distances` computes from the equations (eqs. 1-9), measured on the
    `site_model`'s geometry. Pairs farther than 1 km read 1 km."""
    x = np.atleast_2d(np.asarray(x, float))
    if x.ndim != 2 or x.shape[1] != 12:
        raise ValueError(f"x must be states of shape (R, 12), got {x.shape}")
    return _replay(model, x, site)[0]


def site_report(
    model,
    t,
    x,
    site: Site,
    tf: float,
    *,
    diverged: bool = False,
    residual_sway=None,
) -> SiteReport:
    """What a run on the site model did, from its states (the module docstring).

    Args:
      model: the `site_model` the run was made on (its timestep is the physics step).
      t: the states' times (R,) [s], from 0 (every physics step for a count of physics
        steps; a run recorded every n-th step is checked at those states only).
      x: the states (R, 12), eq. 23 (th5 from F_C1).
      site: the site the model was built with.
      tf: the maneuver's end [s]: the residual sway is taken over t >= tf.
      diverged: the execution's own divergence flag (`jaxdp.simulator.execute.Execution`).
      residual_sway: the execution's residual sway (2,) [rad] if it measured it (over every
        physics step); default, from the states given.

    Returns:
      `SiteReport`.
    """
    site = _single_site(site)
    t, x = np.asarray(t, float), np.asarray(x, float)
    if t.ndim != 1 or x.shape != t.shape + (12,) or t.shape[0] < 1:
        raise ValueError(f"t must have shape (R,) and x (R, 12), got {t.shape} and {x.shape}")
    finite = bool(np.all(np.isfinite(x)) and np.all(np.isfinite(t)))
    # A silent reset shows as time that does not advance by whole physics steps from 0.
    dt = model.opt.timestep
    steps = t / dt
    reset = bool(t[0] != 0.0 or np.any(np.abs(steps - np.round(steps)) > 0.5e-6 * (1 + steps))
                 or np.any(np.diff(t) <= 0))
    diverged = bool(diverged) or reset or not finite
    if residual_sway is None:
        residual_sway = _residual(t, x[None], np.asarray([float(tf)]))[0]
    residual_sway = np.asarray(residual_sway, float)
    names = obstacle_names(site)
    if not finite:
        empty = np.full((x.shape[0], len(BODY_NAMES), len(names)), np.nan)
        return SiteReport(t, empty, np.full(t.shape, np.nan), math.nan, ("", ""), math.nan,
                          0, (), math.nan, False, residual_sway, True, (), BODY_NAMES, names)
    distances, touching, warnings = _replay(model, x, site)
    clearance = distances.min(axis=(1, 2))
    k = int(np.argmin(clearance))
    i, j = np.unravel_index(int(np.argmin(distances[k])), distances[k].shape)
    in_contact = touching.any(axis=(1, 2))
    counts = touching.sum(axis=0)
    pairs = tuple((BODY_NAMES[a], names[b], int(counts[a, b]))
                  for a, b in zip(*np.nonzero(counts)))
    contact_steps = int(in_contact.sum())
    first = float(t[np.argmax(in_contact)]) if contact_steps else math.nan
    min_clearance = float(clearance[k])
    return SiteReport(
        t=t, distances=distances, clearance=clearance, min_clearance_m=min_clearance,
        nearest=(BODY_NAMES[i], names[j]), nearest_s=float(t[k]), contact_steps=contact_steps,
        contact_pairs=pairs, first_contact_s=first,
        collision_free=bool(contact_steps == 0 and min_clearance >= 0 and not diverged),
        residual_sway=residual_sway, diverged=diverged, warnings=warnings,
        body_names=BODY_NAMES, obstacle_names=names)


def simulate_on_site(
    plan_us,
    maneuver: Maneuver,
    site: Site,
    params: CraneParams = CraneParams(),
    *,
    radii: BodyRadii = BodyRadii(),
    sim: str = "mujoco",
    command: str = "servo-aware",
    mode: str = "linear",
    gains: ServoGains = ServoGains(),
    hold: float = 6.0,
    timestep: float = 1e-3,
    rate_hz: float = 60.0,
    model=None,
    controller_model=None,
) -> SiteExecution:
    """Execute a plan (held joint accelerations) on the site through the 60 Hz command and the
    servos, and report its contacts and clearance (the module docstring).

    Args:
      plan_us: the plan's held joint accelerations (N, 4) (`jaxdp.plan(...).us`, its
        `nominal_us` for the quintic).
      maneuver: its `Maneuver` (q0, tf, the initial sway set in the simulator).
      site: one `jaxdp.cycle.site.Site`.
      params: the simulated machine (its payload m and damping b5, b6; the hinge is physical).
      radii: the crane spheres' radii (`BodyRadii`, as the planner's clearance used).
      sim: "mujoco" (C) or "mjx".
      command: "plain", "servo-aware" (default) or "ilc" (`feedforward.COMMANDS`), computed on
        `controller_model` (ILC's trial runs too: it learns on a machine without the site).
      mode: "linear" (default), "cubic" or "hold" between the samples.
      gains: the servo gains; hold: simulated time after tf [s]; timestep: physics step [s];
        rate_hz: command sample rate.
      model: the `site_model` to run on (default built from site, params, radii, timestep).
      controller_model: the model the command is computed on (default `servo_model(params)`:
        the machine without the site).

    Returns:
      `SiteExecution`: every physics step's state and the `SiteReport`.

    Examples:
      >>> import jaxdp
      >>> from jaxdp.cycle import default_site
      >>> from jaxdp.simulator.site_geometry import simulate_on_site
      >>> b = jaxdp.maneuver("B")
      >>> quintic, _ = jaxdp.plan_quintic(b, steps=100)
      >>> run = simulate_on_site(quintic, b, default_site(), command="plain", hold=1.0)
      >>> run.report.collision_free, run.report.contact_pairs[0][:2]
      (False, ('payload', 'stake_+y_2'))
    """
    validation.choice("sim", sim, SIMULATORS)
    validation.choice("command", command, COMMANDS)
    if not (math.isfinite(hold) and hold > 0):
        raise ValueError(f"hold must be a finite time > 0 s, got {hold}")
    us = np.asarray(plan_us, float)
    if us.ndim != 2 or us.shape[1] != 4 or not np.all(np.isfinite(us)):
        raise ValueError(f"plan_us must be finite held inputs of shape (N, 4), got {us.shape}")
    model = site_model(site, params, radii, timestep) if model is None else model
    controller = servo_model(params, timestep=timestep) if controller_model is None \
        else controller_model
    tf = float(maneuver.tf)
    duration = tf + float(hold)
    x0 = np.asarray(initial_state(maneuver), float)
    kp, kv = servo_gains(model, x0, gains)
    samples = command_samples(command, controller, us, maneuver, x0, gains, mode, rate_hz,
                              duration)
    sample_t, q, qd = (np.asarray(v, float) for v in samples)
    cases = ExecutionCases(
        x0=x0[None], q=q[None], qd=qd[None], kp=kp[None], kv=kv[None],
        payload_mass=np.array([float(params.m)]), b5=np.array([float(params.b5)]),
        b6=np.array([float(params.b6)]), tf=np.array([tf]))
    run = execute(model, cases, sample_t, duration, mode=mode, sim=sim, record_every=1,
                  nthread=1)
    report = site_report(model, run.t, run.x[0], site, tf, diverged=bool(run.diverged[0]),
                         residual_sway=run.residual_sway[0])
    return SiteExecution(run.t, run.x[0], sample_t, q, qd, report)
