"""MJCF model of the forwarder crane and grapple, built from `CraneParams`.

The kinematic chain follows the DH table of Fig. 1 (see `jaxdp.model.kinematics`):
each DH row A_i = Rot_z(theta_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i) becomes a
MuJoCo body whose joint supplies the variable part (hinge about the body's z for
th1, th2, th3; slide along z for d4) and whose child carries the constant part as
its `pos`/`quat`. The boom-tip site `boom_tip` is the origin of F_4 (eqs. 1-3).

The grapple hangs from the boom tip on two passive hinges, as in Fig. 2:
th5 turns F_G5 about -y_C1 (positive swings the grapple to +x_C1, eq. 4), then th6
turns F_G6 about x_G5 (positive to +y_C1, eq. 5). At th2 + th3 = 0 the boom-tip
frame used here ("tip", axes of F_C1 rotated by the boom pitch about the lift
axis) coincides with F_C1; -y_C1 is parallel to the lift and fold axes z_1, z_2.

Two variants (`variant=`):

* "paper": matches eqs. 10-11 exactly. A massless, prescribed "leveling" hinge at
  the tip, about the lift/fold axis, is set to -(th2 + th3) (the DH table's
  constant pi/2 of row 3 and the fixed quats are absorbed into the bodies'
  orientations), so the body that carries the th5 hinge has the orientation of
  F_C1 (turns with th1 only). MuJoCo's joint damping then acts on th5 measured
  from F_C1, which is the paper's damping form (-b5 th5' in eq. 10).
* "physical": no leveling joint; the th5 hinge is fixed to the boom tip, so its
  MuJoCo angle psi5 is relative to the tip and its damper acts on
  psi5' = th5' - (th2' + th3'). The paper's th5 = psi5 + th2 + th3 (`to_paper`
  handles the conversion). Gravity and inertia are identical; only the damping
  torque differs, by b5 (th2' + th3'), and only while the boom pitches.

The evaluation uses "paper" by default: it is the model the planner plans on, so
the cross-validation can check the equations to round-off; "physical" shows how
much a real hinge's damper would change the result.

Assumptions (the paper gives no crane inertias; they do not enter the sway when
the crane joints are prescribed, but they matter for servos): column (slew body)
1000 kg, boom (lift body) 600 kg, jib (fold body) 400 kg, telescope 150 kg, each
a uniform slender rod (I = m L^2 / 12 about its transverse axes, 1 % of that about
its own axis) at its geometric centre. The grapple masses m0 and m are point
masses at l0 below th5 and l2 below th6 (l1 + l2 below th5 at th6 = 0), modelled
as bodies with isotropic inertia 1e-9 kg m^2 (about 1e-11 of m l2^2): tiny
spheres. The leveling body has no mass of its own: MuJoCo requires a positive
mass on every moving body, so it gets 1e-9 kg and 1e-9 kg m^2, which enter
neither the passive rows of the equations of motion (they involve only the
grapple's subtree) nor, measurably, anything else. Contacts are disabled and no
joint limits are set, so no constraint forces act. Gravity is -g z_0.
"""

from __future__ import annotations

import math
import os

import numpy as np

from ..model import state
from ..model.params import CraneParams

__all__ = [
    "VARIANTS",
    "ACTUATED_JOINTS",
    "build_mjcf",
    "load_model",
    "default_xml_path",
    "joint_addresses",
    "crane_addresses",
    "full_mass_matrix",
    "import_mjx",
    "import_mujoco",
    "INSTALL_HINT",
    "has_leveling",
    "state_to_qpos_qvel",
    "qpos_qvel_to_state",
]

VARIANTS = ("paper", "physical")
#: MuJoCo joint names of the crane joints, in jaxdp's order (eq. 24).
ACTUATED_JOINTS = state.JOINT_NAMES

_POINT_INERTIA = 1e-9  # kg m^2, "tiny sphere" for the grapple point masses
_CRANE_MASSES = {"column": 1000.0, "boom": 600.0, "jib": 400.0, "telescope": 150.0}
_TELESCOPE_LENGTH = 2.5  # m, the telescope's own length (assumption)


def _quat_axis_angle(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _fmt(v):
    out = []
    for x in np.atleast_1d(np.asarray(v, float)):
        x = 0.0 if abs(x) < 1e-15 else float(x)
        out.append(repr(x))
    return " ".join(out)


def _rod_inertia(mass, length, axis):
    transverse = mass * length**2 / 12.0
    d = np.full(3, transverse)
    d["xyz".index(axis)] = 0.01 * transverse
    return d


def build_mjcf(
    params: CraneParams = CraneParams(),
    variant: str = "paper",
    timestep: float = 1e-3,
    servos: bool = False,
) -> str:
    """The MJCF text of the crane and grapple.

    Args:
      params: crane parameters (concrete floats).
      variant: "paper" (leveling joint, eqs. 10-11 exactly) or "physical".
      timestep: MuJoCo's `option/timestep` [s] (used by `mj_step` only).
      servos: add one affine "general" actuator per crane joint (th1, th2, th3, d4, in
        that order), force = gain * ctrl + bias1 * q + bias2 * qd, with gain = 1 and
        bias = 0 here; `jaxdp.simulator.servo.set_servo_gains` turns them into PD
        position servos. Physical variant only (the paper variant is for prescribed
        kinematics).

    Returns:
      The XML as a string (deterministic: the default file is this text).
    """
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    if servos and variant != "physical":
        raise ValueError(
            f"servos=True needs variant='physical' (the paper variant's leveling joint cannot be "
            f"stepped freely), got variant={variant!r}"
        )
    p = {
        k: float(v) for k, v in params._asdict().items() if not isinstance(v, (tuple, list))
    }
    x, z = (1, 0, 0), (0, 0, 1)
    half = math.pi / 2
    q_lift = _quat_axis_angle(x, half)  # row 1: Rot_x(pi/2)
    q_tele = _quat_mul(
        _quat_axis_angle(z, half), _quat_axis_angle(x, half)
    )  # row 3: Rot_z(pi/2) Rot_x(pi/2)
    # tip frame relative to the telescope body: R_tele^T Rz(th1) Rx(pi/2) Rz(th23) Rx(-pi/2)
    #   = Rx(-pi/2) Rz(-pi/2) Rx(-pi/2); its -y axis is the lift axis z_1.
    q_tip = _quat_mul(
        _quat_mul(_quat_axis_angle(x, -half), _quat_axis_angle(z, -half)),
        _quat_axis_angle(x, -half),
    )
    m = _CRANE_MASSES
    col_len, boom_len, jib_len, tel_len = p["d1"], p["a2"], p["d4cte"], _TELESCOPE_LENGTH
    tip_z = p["d4cte"]
    vis = 'contype="0" conaffinity="0"'

    def inertial(pos, mass, diag):
        return f'<inertial pos="{_fmt(pos)}" mass="{_fmt(mass)}" diaginertia="{_fmt(diag)}"/>'

    grapple_axis5 = "0 -1 0"
    g = [
        '<body name="g5" pos="0 0 0">',
        f'  <joint name="th5" type="hinge" axis="{grapple_axis5}" damping="{_fmt(p["b5"])}"/>',
        f"  {inertial((0, 0, -p['l0']), p['m0'], [_POINT_INERTIA] * 3)}",
        f'  <geom type="capsule" fromto="0 0 0 0 0 {_fmt(-p["l1"])}" size="0.04" {vis}/>',
        f'  <site name="m0" pos="0 0 {_fmt(-p["l0"])}" size="0.03"/>',
        f'  <body name="g6" pos="0 0 {_fmt(-p["l1"])}">',
        f'    <joint name="th6" type="hinge" axis="1 0 0" damping="{_fmt(p["b6"])}"/>',
        f"    {inertial((0, 0, -p['l2']), p['m'], [_POINT_INERTIA] * 3)}",
        f'    <geom type="capsule" fromto="0 0 0 0 0 {_fmt(-p["l2"])}" size="0.05" {vis}/>',
        f'    <site name="m" pos="0 0 {_fmt(-p["l2"])}" size="0.08"/>',
        "  </body>",
        "</body>",
    ]
    if variant == "paper":
        grapple = (
            [
                '<body name="level" pos="0 0 0">',
                "  <!-- prescribed: level = -(th2 + th3), so g5 keeps the orientation of F_C1 -->",
                f'  <joint name="level" type="hinge" axis="{grapple_axis5}"/>',
                f"  {inertial((0, 0, 0), _POINT_INERTIA, [_POINT_INERTIA] * 3)}",
            ]
            + ["  " + s for s in g]
            + ["</body>"]
        )
    else:
        grapple = g

    jib_from_to = _fmt((0, p["a3"], 0, jib_len, p["a3"], 0))
    tel_from_to = _fmt((0, 0, tip_z - tel_len, 0, 0, tip_z))
    tel_inertial = inertial(
        (0, 0, tip_z - tel_len / 2), m["telescope"], _rod_inertia(m["telescope"], tel_len, "z")
    )

    def indent(lines, n):
        return "\n".join(" " * n + s for s in lines)

    actuators = ""
    if servos:
        rows = "\n".join(
            f'    <general name="servo_{n}" joint="{n}" gaintype="fixed" biastype="affine" '
            f'gainprm="1" biasprm="0 0 0"/>'
            for n in ACTUATED_JOINTS
        )
        actuators = f"""  <actuator>
    <!-- PD position servos: gains set by jaxdp.simulator.servo.set_servo_gains -->
{rows}
  </actuator>
"""
    xml = f"""<!-- Forwarder crane and grapple (jaxdp.simulator), variant "{variant}".
     Generated by jaxdp.simulator.model.build_mjcf; see that module for the
     conventions and the assumed crane masses and inertias. -->
<mujoco model="forwarder_{variant}">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{_fmt(timestep)}" gravity="0 0 {_fmt(-p["g"])}" integrator="RK4">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="column" pos="0 0 0">
      <!-- DH row 1: th1 about z_0, then Trans_z(d1) Trans_x(-a1) Rot_x(pi/2) -->
      <joint name="th1" type="hinge" axis="0 0 1"/>
      {inertial((0, 0, col_len / 2), m["column"], _rod_inertia(m["column"], col_len, "z"))}
      <geom type="cylinder" fromto="0 0 0 0 0 {_fmt(p["d1"])}" size="0.25" {vis}/>
      <body name="boom" pos="{_fmt((-p["a1"], 0, p["d1"]))}" quat="{_fmt(q_lift)}">
        <!-- DH row 2: th2 about z_1, then Trans_x(a2) -->
        <joint name="th2" type="hinge" axis="0 0 1"/>
        {inertial((boom_len / 2, 0, 0), m["boom"], _rod_inertia(m["boom"], boom_len, "x"))}
        <geom type="capsule" fromto="0 0 0 {_fmt(p["a2"])} 0 0" size="0.15" {vis}/>
        <body name="jib" pos="{_fmt((p["a2"], 0, 0))}">
          <!-- DH row 3: th3 about z_2, then Rot_z(pi/2) Trans_x(a3) Rot_x(pi/2) -->
          <joint name="th3" type="hinge" axis="0 0 1"/>
          {inertial((jib_len / 2, p["a3"], 0), m["jib"], _rod_inertia(m["jib"], jib_len, "x"))}
          <geom type="capsule" fromto="0 0 0 0 {_fmt(p["a3"])} 0" size="0.12" {vis}/>
          <geom type="capsule" fromto="{jib_from_to}" size="0.12" {vis}/>
          <body name="telescope" pos="{_fmt((0, p["a3"], 0))}" quat="{_fmt(q_tele)}">
            <!-- DH row 4: d4 along z_3, boom tip at d4 + d4cte -->
            <joint name="d4" type="slide" axis="0 0 1"/>
            {tel_inertial}
            <geom type="capsule" fromto="{tel_from_to}" size="0.09" {vis}/>
            <site name="boom_tip" pos="0 0 {_fmt(tip_z)}" size="0.05"/>
            <body name="tip" pos="0 0 {_fmt(tip_z)}" quat="{_fmt(q_tip)}">
              <!-- axes of F_C1 turned by th2 + th3 about the lift axis (-y here) -->
{indent(grapple, 14)}
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
{actuators}</mujoco>
"""
    return xml


def default_xml_path() -> str:
    """Path of the default model file (paper variant, `CraneParams()`), kept beside this loader."""
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "forwarder.xml")


def load_model(variant: str = "paper", params: CraneParams = CraneParams(), timestep: float = 1e-3):
    """A compiled `mujoco.MjModel` of the crane and grapple.

    The default (paper variant, default parameters) is read from `forwarder.xml`;
    any other combination is built by `build_mjcf`.
    """
    mujoco = import_mujoco()

    if variant == "paper" and params == CraneParams():
        model = mujoco.MjModel.from_xml_path(default_xml_path())
        model.opt.timestep = timestep
        return model
    return mujoco.MjModel.from_xml_string(build_mjcf(params, variant, timestep))


def joint_addresses(model):
    """qpos and qvel addresses of the named joints present in `model`.

    Returns:
      dict name -> (qpos_adr, dof_adr) for th1, th2, th3, d4, th5, th6 and, in
      the paper variant, level.
    """
    mujoco = import_mujoco()

    out = {}
    for name in ACTUATED_JOINTS + ("level", "th5", "th6"):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid >= 0:
            out[name] = (int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid]))
    return out


def has_leveling(model) -> bool:
    """True for the paper variant (a prescribed leveling joint at the boom tip)."""
    return "level" in joint_addresses(model)


def state_to_qpos_qvel(model, x):
    """MuJoCo (qpos, qvel) of jaxdp's state x (eq. 23, shape (12,)), paper conventions.

    The leveling joint (paper variant) is set to -(th2 + th3); in the physical
    variant the th5 hinge angle is th5 - (th2 + th3).
    """
    x = np.asarray(x, float)
    adr = joint_addresses(model)
    qpos, qvel = np.zeros(model.nq), np.zeros(model.nv)
    q, qd, (th5, th5d, th6, th6d) = state.joints(x), state.joint_rates(x), state.sway(x)
    for i, name in enumerate(ACTUATED_JOINTS):
        qpos[adr[name][0]], qvel[adr[name][1]] = q[i], qd[i]
    pitch, pitch_d = q[1] + q[2], qd[1] + qd[2]
    if "level" in adr:
        qpos[adr["level"][0]], qvel[adr["level"][1]] = -pitch, -pitch_d
    else:
        th5, th5d = th5 - pitch, th5d - pitch_d
    qpos[adr["th5"][0]], qvel[adr["th5"][1]] = th5, th5d
    qpos[adr["th6"][0]], qvel[adr["th6"][1]] = th6, th6d
    return qpos, qvel


def qpos_qvel_to_state(model, qpos, qvel):
    """jaxdp's state x (..., 12) from MuJoCo's (qpos, qvel) (..., nq), (..., nv).

    th5 is in the paper's convention (from F_C1); leading axes (time, batch) are kept.
    """
    qpos, qvel = np.asarray(qpos), np.asarray(qvel)
    adr = joint_addresses(model)
    q = np.stack([qpos[..., adr[name][0]] for name in ACTUATED_JOINTS], axis=-1)
    qd = np.stack([qvel[..., adr[name][1]] for name in ACTUATED_JOINTS], axis=-1)
    pitch, pitch_d = q[..., 1] + q[..., 2], qd[..., 1] + qd[..., 2]
    th5, th5d = qpos[..., adr["th5"][0]], qvel[..., adr["th5"][1]]
    if "level" in adr:  # g5's parent has F_C1's orientation once level = -(th2 + th3)
        th5 = th5 + qpos[..., adr["level"][0]] + pitch
        th5d = th5d + qvel[..., adr["level"][1]] + pitch_d
    else:
        th5, th5d = th5 + pitch, th5d + pitch_d
    sway = np.stack([th5, th5d, qpos[..., adr["th6"][0]], qvel[..., adr["th6"][1]]], axis=-1)
    return state.make_state(q, qd, sway).astype(float)


#: How to install what `jaxdp.simulator` needs (the error when it is missing says it).
INSTALL_HINT = ("install the simulator extra, pip install -e '.[sim]' in a clone of the "
                "repository (or pip install mujoco mujoco-mjx)")


def import_mujoco():
    """`mujoco`, or an ImportError that says how to install it."""
    try:
        import mujoco
    except ImportError as e:
        raise ImportError(f"jaxdp.simulator needs MuJoCo: {INSTALL_HINT}") from e
    return mujoco


def import_mjx():
    """`mujoco.mjx`, imported with its "Failed to import warp" print kept off stdout, or an
    ImportError that says how to install it."""
    import contextlib
    import io

    import_mujoco()
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            from mujoco import mjx
    except ImportError as e:
        raise ImportError(f"jaxdp.simulator's MJX paths need mujoco-mjx: {INSTALL_HINT}") from e
    return mjx


def full_mass_matrix(model, data, out=None):
    """The dense joint-space mass matrix M (nv, nv) of `data` (after mj_fwdPosition or
    mj_forward)."""
    mujoco = import_mujoco()

    out = np.zeros((model.nv, model.nv)) if out is None else out
    if hasattr(data, "qM"):  # mujoco 3.x: mj_fullM(m, dst, qM)
        mujoco.mj_fullM(model, out, data.qM)
    else:  # mujoco >= 4: mj_fullM(m, d, dst)
        mujoco.mj_fullM(model, data, out)
    return out


def payload_body(model) -> int:
    """The id of the payload's body (g6, the grapple and its logs)."""
    mujoco = import_mujoco()

    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "g6")


def crane_addresses(model):
    """qpos and dof addresses of the four crane joints th1, th2, th3, d4: two int arrays (4,)."""
    adr = joint_addresses(model)
    return (
        np.array([adr[n][0] for n in ACTUATED_JOINTS]),
        np.array([adr[n][1] for n in ACTUATED_JOINTS]),
    )
