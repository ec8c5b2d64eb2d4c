# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # One move of the work cycle: from a pick to a drop, clear of the site and sway-free
#
# A forwarder's crane carries logs between a pile and the load space, past the stakes, the
# headboard and the cab, with the grapple and its logs swinging below the boom tip. This
# notebook plans one such move on the default site with `jaxdp.plan_cycle` (the global path
# for the hanging grapple, its timing within the crane's limits, then the anti-sway plan
# along it under the limits and the site's clearance), prints its verdict, draws it in 3-D
# with the site, plots the sway, and executes it in MuJoCo with the site as collision
# geometry. The points are the documented example: maneuver B's start over the bunk and its
# goal over pile 0.
#
# Kept as a jupytext percent script; the tests execute it as a notebook.
# `JAXDP_CYCLE_STEPS` sets the plan's grid N (default 350; the tests use fewer steps).

# %%
# %matplotlib inline
import os

import jax

jax.config.update("jax_enable_x64", True)  # float64 on the CPU: an entry point's choice

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

import jaxdp
from jaxdp.cycle import PathConfig, hanging_state
from jaxdp.cycle.site import body_positions
from jaxdp.metrics import Check, resimulate
from jaxdp.plotting import plot_cycle

N = int(os.environ.get("JAXDP_CYCLE_STEPS", "350"))
site = jaxdp.default_site()
params = jaxdp.CraneParams()
pick, drop = [4.24, 0.0, 1.72], [4.13, 4.13, -0.2]  # the payload's centre in F_0 [m]

# %% [markdown]
# ## The move
# `plan_cycle` hangs the payload at each point, finds a path for the hanging grapple's
# envelope (RRT-Connect, seed 0), times it within the rate and acceleration limits (the
# shortest such timing, stopping at each via-point, unless `tf=` is given) and plans the move
# along it with every body kept 5 cm from every obstacle at every step. The verdict is judged
# on the plan itself: the clearance at the plan's steps and on the 1 ms check between them,
# the residual sway over the 6 s after the drop, the limits and the joint ranges.

# %%
move = jaxdp.plan_cycle(site, pick, drop, params, steps=N)
print(f"path: {len(move.path.via_points)} via-points, found in {move.path.seconds:.2f} s")
print(f"verdict: ok {move.ok}, collision_free {move.collision_free}, "
      f"feasible {move.feasible}")
print(f"min clearance: {move.min_clearance_m:.4f} m ({move.nearest.body} and "
      f"{move.nearest.obstacle} at {move.nearest.t:.2f} s); "
      f"between the steps {move.min_clearance_check_m:.4f} m")
print(f"tf: {move.tf:.3f} s")
print(f"residual sway: {move.residual_sway_deg:.3g} deg")
print(f"plan seconds: {move.plan_seconds:.1f} (compilation included on a first call)")

# %% [markdown]
# ## In 3-D
# The site's boxes (bunk, headboard, cab, piles) and stakes, the payload hanging still at the
# path's via-points, and along the plan the boom tip, the grapple's m0 and the payload m,
# with the rope from the tip to the payload at a dozen instants.

# %%
plan = move.constrained.plan
bodies = np.asarray(jax.vmap(lambda x: body_positions(x, params))(plan.xs))  # (N + 1, 3, 3)
via = np.asarray(jax.vmap(lambda q: body_positions(hanging_state(q), params))(
    jax.numpy.asarray(move.path.via_points)))[:, 2]
fig = plot_cycle(site, {"plan": bodies}, via,
                 title=f"tf {move.tf:.2f} s, least clearance {100 * move.min_clearance_m:.1f} cm")
display(fig)

# %% [markdown]
# ## The sway
# th5 and th6 of the plan and of the timed path alone (the planner's nominal: the same path,
# each segment timed by a quintic), on the nonlinear model with 1 ms RK4 steps over the move
# and the 6 s after it, the crane held still.

# %%
check = Check.with_step(1e-3, move.tf, N)
nominal, nominal_traj = resimulate(move.timed.us, move.maneuver, params, check)
_, plan_traj = resimulate(plan.us, move.maneuver, params, check)
print(f"the timed path alone: residual sway "
      f"{np.degrees(float(np.max(nominal.residual_sway))):.2f} deg")
fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
for label, traj, style in (("timed path alone", nominal_traj, "--"),
                           ("plan", plan_traj, "-")):
    for ax, i, name in ((axes[0], 8, "th5"), (axes[1], 10, "th6")):
        ax.plot(traj.t, np.degrees(traj.x[:, i]), style, lw=1.2, label=label)
        ax.set_ylabel(f"{name} [deg]")
for ax in axes:
    ax.axvline(move.tf, color="0.5", ls=":", lw=0.8)
    ax.grid(alpha=0.3)
axes[0].legend()
axes[1].set_xlabel("t [s]")
axes[0].set_title("Sway during the move and after the drop (dotted: tf)")
fig.tight_layout()
plt.show()

# %% [markdown]
# ## In MuJoCo, on the site
# `simulate_on_site` sends the plan to the crane's position servos as the 60 Hz servo-aware
# command, with the site's obstacles as collision geometry and the crane's bodies as spheres of
# the planner's radii, over the move and 6 s after it (1 ms physics steps; the simulator's
# hinge is the physical one, the plan's eq. 10's: the residual sway here is the execution
# gap).

# %%
from jaxdp.simulator import simulate_on_site

run = simulate_on_site(plan.us, move.maneuver, site, params, radii=PathConfig().radii)
r = run.report
print(f"MuJoCo: contact steps {r.contact_steps}, collision_free {r.collision_free}, "
      f"diverged {r.diverged}")
print(f"MuJoCo min clearance: {r.min_clearance_m:.4f} m ({r.nearest[0]} and {r.nearest[1]} "
      f"at {r.nearest_s:.2f} s)")
print(f"MuJoCo residual sway: {np.degrees(float(np.max(r.residual_sway))):.3f} deg")

fig, ax = plt.subplots(figsize=(9, 3))
ax.plot(r.t, 100 * r.clearance, lw=1.0, label="MuJoCo")
ax.plot(np.linspace(0.0, move.tf, N + 1), 100 * move.clearance_m[0], "--", lw=1.0,
        label="plan (its steps)")
ax.axhline(100 * move.clearance, color="k", ls=":", lw=0.8, label="asked")
ax.set_xlabel("t [s]")
ax.set_ylabel("least clearance [cm]")
ax.set_ylim(0, None)
ax.grid(alpha=0.3)
ax.legend()
fig.tight_layout()
plt.show()
