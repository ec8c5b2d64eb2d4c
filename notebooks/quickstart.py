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
# # jaxdp quickstart: one anti-sway maneuver, end to end
#
# The forwarder crane of Jebellat & Sharf carries its grapple on two passive joints
# (sway angles th5, th6). A quintic (5OP) point-to-point motion leaves it swinging;
# the dynamic-programming planner reshapes the joint trajectories so that the sway
# is gone when the maneuver ends. This notebook plans the paper's maneuver B
# (Table II), compares the quintic, the paper's LNT and jaxdp's iterated LNT on the
# nonlinear model, and plots the result.
#
# Kept as a jupytext percent script: `jupytext --to ipynb notebooks/quickstart.py`
# gives a notebook; the tests execute it as one.

# %%
# %matplotlib inline
import jax

jax.config.update("jax_enable_x64", True)  # float64 on the CPU: an entry point's choice

import numpy as np

import jaxdp
from jaxdp.metrics import Check, default_substeps, resimulate

# %% [markdown]
# ## The maneuver and the crane
# `jaxdp.maneuver("B")` is Table II's B: from above the load basket to a log pile,
# tf = 3.5 s. `CraneParams()` holds the Tigercat 1075C geometry (Fig. 1) and the
# grapple's properties (Table I).

# %%
m = jaxdp.maneuver("B")
params = jaxdp.CraneParams()
print(jaxdp.MANEUVERS["B"])
print("start [deg, m]:", np.round(np.r_[np.degrees(m.q0[:3]), m.q0[3]], 2))
print("goal  [deg, m]:", np.round(np.r_[np.degrees(m.qf[:3]), m.qf[3]], 2))

# %% [markdown]
# ## Plan
# N = 350 steps (h = 10 ms). `method="lnt"` is the paper's single pass linearized
# about the quintic; `"iterated"` re-linearizes about each nonlinear rollout until
# the cost stops falling.

# %%
N = 350
plans = {
    "LNT (paper)": jaxdp.plan(m, params, jaxdp.PlannerConfig(steps=N, method="lnt")),
    "iterated LNT": jaxdp.plan(m, params, jaxdp.PlannerConfig(steps=N, method="iterated")),
}
quintic_us, _ = jaxdp.plan_quintic(m, params, N)
print("iterated: iterations", int(plans["iterated LNT"].iterations),
      "converged", bool(plans["iterated LNT"].converged))

# %% [markdown]
# ## Residual sway on the nonlinear model
# Each plan's held accelerations are re-simulated with 1 ms RK4 steps; after tf the
# crane is held still and the sway is watched for 6 s (the paper's measure).

# %%
sub = default_substeps(float(m.tf), N)
inputs = {"quintic": quintic_us, **{k: p.us for k, p in plans.items()}}
results = {k: resimulate(us, m, params, check=Check(substeps=sub)) for k, us in inputs.items()}
q_res = np.degrees(np.asarray(results["quintic"][0].residual_sway))
for k, (metrics, _) in results.items():
    r = np.degrees(np.asarray(metrics.residual_sway))
    print(f"{k:>14}: th5 {r[0]:.2e} deg, th6 {r[1]:.2e} deg, ratio {r / q_res}")
assert np.all(np.degrees(results["iterated LNT"][0].residual_sway) < 1e-3 * q_res)

# %% [markdown]
# ## Plots: sway angles (as the paper's Fig. 6) and the joints (Fig. 7)

# %%
from jaxdp.plotting import plot_plan

fig = plot_plan(None, {k: traj for k, (_, traj) in results.items()}, tf=float(m.tf),
                title="Maneuver B: quintic vs DP")
fig

# %% [markdown]
# ## tf is a traced value
# Changing tf reuses the compiled planner, and the plan is differentiable in tf:
# here the derivative of the terminal sway of a short LNT plan, in forward mode
# (`jax.jvp`: one input, as the minimum-tf search takes it; `jax.grad` gives the
# same number and compiles for a few times longer).

# %%
cfg = jaxdp.PlannerConfig(steps=100, method="lnt")
sway_at_tf = lambda tf: jax.numpy.sum(jaxdp.plan(m._replace(tf=tf), params, cfg).xs[-1, 8:] ** 2)
_, slope = jax.jvp(sway_at_tf, (3.5,), (1.0,))
print("d(terminal sway^2)/d(tf) at 3.5 s:", float(slope))

# %% [markdown]
# ## In the simulator: MuJoCo with 60 Hz servo commands
# The plan and the quintic are sent as 60 Hz joint-position samples to PD servos on the
# MuJoCo forwarder model (physical hinge, 1 ms physics). Planned on the simulator's hinge
# (`hinge_coupling=1`) and commanded "servo-aware", the DP plan keeps below 1 % of the
# quintic's residual sway there too (`jaxdp evaluate` does the same from the shell).

# %%
from jaxdp.simulator import evaluate_plans

hinge = params._replace(hinge_coupling=1.0)
dp_hinge = jaxdp.plan(m, hinge, jaxdp.PlannerConfig(steps=N)).us
sim = evaluate_plans({"quintic": quintic_us, "DP": dp_hinge}, m, params, command="servo-aware")
sim_res = np.degrees(sim.residual_sway)
print("simulator residual sway th5/th6 [deg]: quintic", sim_res[0], "DP", sim_res[1])
assert not sim.diverged.any() and np.all(sim_res[1] < 0.01 * sim_res[0])
plot_plan(sim.t, dict(zip(sim.labels, sim.x)), tf=float(m.tf),
          title="Maneuver B in MuJoCo (servo-aware 60 Hz command)")
