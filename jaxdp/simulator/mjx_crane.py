"""The servo model of the crane in MJX: its state conversions, one case's machine, the
gravity load and the joint forces of an intended motion, in jax.numpy.

The same rules as the C MuJoCo functions beside them (`jaxdp.simulator.model`'s
`state_to_qpos_qvel` / `qpos_qvel_to_state`, `jaxdp.simulator.execute.case_model`,
`jaxdp.simulator.servo.gravity_load`, `jaxdp.simulator.feedforward.JointForces`), written
once for MJX so that the batch executions (`jaxdp.simulator.execute`,
`jaxdp.simulator.controlled`) trace them under `jit` and `vmap`. The servo model is the
"physical" variant (no leveling joint): its th5 hinge measures from the boom tip, th5 - th2 -
th3.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..model import state
from .model import crane_addresses, import_mjx, joint_addresses, payload_body

__all__ = ["MjxCrane"]


class MjxCrane:
    """A servo model (`jaxdp.simulator.servo.servo_model`) put on the device, in `dtype`."""

    def __init__(self, model, dtype):
        self.mjx = import_mjx()
        adr = joint_addresses(model)
        if "level" in adr:
            raise ValueError("MjxCrane needs the physical variant (servo_model), not 'paper'")
        self.dtype = dtype
        self.qadr, self.dofs = (jnp.asarray(a) for a in crane_addresses(model))
        self.q5, self.v5 = adr["th5"]
        self.q6, self.v6 = adr["th6"]
        self.passive = jnp.asarray([self.v5, self.v6])
        self.body = payload_body(model)
        self.nv = model.nv
        self.timestep = float(model.opt.timestep)
        self.model = self.mjx.put_model(model)
        d0 = self.mjx.make_data(self.model)
        self.data = jax.tree_util.tree_map(
            lambda a: a.astype(dtype) if jnp.issubdtype(a.dtype, jnp.floating) else a, d0)

    def to_mj(self, x):
        """jaxdp's state (12,) -> MuJoCo's (qpos, qvel)."""
        q, qd, s = state.joints(x), state.joint_rates(x), state.sway(x)
        qpos = self.data.qpos.at[self.qadr].set(q)
        qvel = self.data.qvel.at[self.dofs].set(qd)
        qpos = qpos.at[self.q5].set(s[0] - q[1] - q[2]).at[self.q6].set(s[2])
        qvel = qvel.at[self.v5].set(s[1] - qd[1] - qd[2]).at[self.v6].set(s[3])
        return qpos, qvel

    def to_x(self, qpos, qvel):
        """MuJoCo's (qpos, qvel) -> jaxdp's state (12,)."""
        q, qd = qpos[self.qadr], qvel[self.dofs]
        s = jnp.stack([qpos[self.q5] + q[1] + q[2], qvel[self.v5] + qd[1] + qd[2],
                       qpos[self.q6], qvel[self.v6]])
        return state.make_state(q, qd, s)

    def with_case(self, payload_mass, b5, b6, kp, kv):
        """The model with one case's payload mass, hinge damping and servo gains (kp, kv (4,))
        (`jaxdp.simulator.execute.case_model` in MJX)."""
        mx, dtype = self.model, self.dtype
        gain = mx.actuator_gainprm.astype(dtype).at[:, 0].set(kp)
        bias = mx.actuator_biasprm.astype(dtype)
        bias = bias.at[:, 0].set(0.0).at[:, 1].set(-kp).at[:, 2].set(-kv)
        return mx.replace(
            body_mass=mx.body_mass.astype(dtype).at[self.body].set(payload_mass),
            dof_damping=mx.dof_damping.astype(dtype).at[self.v5].set(b5).at[self.v6].set(b6),
            actuator_gainprm=gain,
            actuator_biasprm=bias,
        )

    def _dynamics(self, m, x):
        """(qfrc_bias, qfrc_passive, M) of `m` at state x."""
        qpos, qvel = self.to_mj(x)
        d = self.mjx.fwd_velocity(m, self.mjx.fwd_position(m, self.data.replace(qpos=qpos,
                                                                                qvel=qvel)))
        return d.qfrc_bias, d.qfrc_passive, self.mjx.full_m(m, d)

    def _joint_forces(self, bias, passive, M, u):
        p, a = self.passive, self.dofs
        rhs = passive[p] - bias[p] - M[p][:, a] @ u
        qacc = jnp.zeros(self.nv, self.dtype).at[a].set(u).at[p].set(
            jnp.linalg.solve(M[p][:, p], rhs))
        return (M @ qacc + bias - passive)[a]

    def gravity_load(self, m, q):
        """The static force on the crane joints at pose q (4,), the grapple hanging straight."""
        zero = jnp.zeros(4, self.dtype)
        return self._dynamics(m, state.make_state(q, zero, zero))[0][self.dofs]

    def joint_forces(self, m, x, u):
        """The forces on the crane joints that move them at accelerations u (4,) from state x,
        the grapple swinging freely under them (`JointForces`: inverse dynamics
        M qacc + bias - passive, the passive joints' accelerations from their own rows)."""
        return self._joint_forces(*self._dynamics(m, x), u)

    def command_loads(self, m, machine_mass, own_mass, own_damping, q, x, u):
        """What the 60 Hz command needs at a sample, in one traced evaluation of the dynamics
        for three states (one compiled copy of MuJoCo's pipeline instead of three): the gravity
        load at pose q (4,) on the machine (`m`, its payload `machine_mass`), and, on the
        controller's model (payload `own_mass`, hinge damping `own_damping` (b5, b6)), the
        joint forces of accelerations u at state x and the gravity load at q.

        Returns:
          (gravity on the machine, joint forces on the own model, gravity on the own model).
        """
        zero = jnp.zeros(4, self.dtype)
        rest = state.make_state(q, zero, zero)
        damping = m.dof_damping.astype(self.dtype)
        own = damping.at[self.v5].set(own_damping[0]).at[self.v6].set(own_damping[1])
        body = m.body_mass.astype(self.dtype)

        def one(mass, dof_damping, x):
            mk = m.replace(body_mass=body.at[self.body].set(mass), dof_damping=dof_damping)
            return self._dynamics(mk, x)

        masses = jnp.stack([jnp.asarray(machine_mass, self.dtype),
                            jnp.asarray(own_mass, self.dtype), jnp.asarray(own_mass, self.dtype)])
        bias, passive, M = jax.vmap(one)(masses, jnp.stack([damping, own, own]),
                                         jnp.stack([rest, x, rest]))
        forces = self._joint_forces(bias[1], passive[1], M[1], u)
        return bias[0][self.dofs], forces, bias[2][self.dofs]

    def step(self, m, d, ctrl):
        """One physics step of `mjx.step` with actuator controls `ctrl` (4,)."""
        return self.mjx.step(m, d.replace(ctrl=ctrl))
