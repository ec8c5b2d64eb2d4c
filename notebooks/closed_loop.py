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
# # A payload the plan does not know: open loop, robust, feedback, replanning, shaping
#
# A forwarder's grapple holds anything from 250 to 1500 kg of logs, and the plan is made for
# one mass (Table I's 495 kg). This notebook runs maneuver B with 1500 kg on the crane and
# compares, on jaxdp's equations with the sway sensed at 60 Hz (0.1 deg of noise, one sample
# late):
#
# * the 495 kg plan open loop, and the quintic;
# * a robust plan for 250-1500 kg, open loop;
# * two-mode ZVD input shaping of the quintic (designed for the range's middle), which takes
#   longer;
# * TV-LQR sway feedback along the 495 kg plan;
# * replanning at every tick, with the payload estimated from the measured sway.
#
# Kept as a jupytext percent script; the tests execute it as a notebook.

# %%
# %matplotlib inline
import os

import jax

jax.config.update("jax_enable_x64", True)  # float64 on the CPU: an entry point's choice

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxdp
from jaxdp.control import Sensor, controller_spec, grid_of, loop_grid, run_controller
from jaxdp.planning import shaping

N = int(os.environ.get("JAXDP_LOOP_STEPS", "350"))  # the tests use fewer steps
m = jaxdp.maneuver("B")
params = jaxdp.CraneParams()
heavy = params._replace(m=1500.0)  # the crane as it is
sensor = Sensor()

# %% [markdown]
# ## The plans
# The nominal plan for 495 kg, a robust plan for five payload samples over 250-1500 kg
# (Gauss-Lobatto), the quintic, and the quintic shaped by ZVD on both sway modes, designed
# for 875 kg and appended to the quintic (the "extended" timing).

# %%
config = jaxdp.PlannerConfig(steps=N)
nominal = jaxdp.plan(m, params, config)
samples = jaxdp.parameter_range(params, count=5, placement="lobatto", m=(250.0, 1500.0))
robust = jaxdp.plan_robust(m, samples, config)
quintic_us, _ = jaxdp.plan_quintic(m, params, N)
zvd = shaping.design("zvd", shaping.sway_modes(m.qf, params._replace(m=875.0)))
shaped_us, shaped_tf = shaping.shaped_quintic(m, zvd, N, "extended")
print(f"ZVD shaping takes {float(shaped_tf):.2f} s instead of {float(m.tf):.2f} s")

# %% [markdown]
# ## Running them on the 1500 kg crane
# `run_controller` simulates the loop on 1 ms RK4 steps; every method goes through it, the
# open-loop ones with the `open-loop` controller (which ignores the sensor).

# %%
def run(kind, us, maneuver=m):
    spec = controller_spec(kind, sensor)
    substeps, ticks = loop_grid(12.0, sensor, hold_time=0.0)  # 12 s for every method
    grid = grid_of(maneuver, sensor, substeps, jnp.float64)
    controller = spec.make(spec.prepare(maneuver, us, params), grid)
    return run_controller(maneuver, controller, us, params, heavy, jax.random.key(0), sensor,
                          substeps=substeps, ticks=ticks)


runs = {
    "quintic": run("open-loop", quintic_us),
    "ZVD shaping (7.35 s)": run("open-loop", shaped_us, m._replace(tf=shaped_tf)),
    "495 kg plan, open loop": run("open-loop", nominal.us),
    "robust plan, open loop": run("open-loop", robust.us),
    "TV-LQR feedback": run("feedback", nominal.us),
    "replanning + payload estimate": run("mpc", nominal.us),
}
quintic_res = float(jnp.max(runs["quintic"].residual_sway))
for name, r in runs.items():
    tf = float(shaped_tf) if name.startswith("ZVD") else float(m.tf)
    late = r.t >= tf
    res = float(jnp.max(jnp.abs(r.x[late][:, [8, 10]])))
    print(f"{name:32s} residual sway {np.degrees(res):7.3f} deg = "
          f"{100 * res / quintic_res:6.2f} % of the quintic's")
print("payload estimate at the end:", float(runs["replanning + payload estimate"].info["mass"][-1]),
      "kg")

# %% [markdown]
# ## The sway, together
# th5 (the grapple's swing in the boom's plane) of every method; the dashed line is tf = 3.5 s.

# %%
fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
for name, r in runs.items():
    axes[0].plot(r.t, np.degrees(r.x[:, 8]), label=name, lw=1.2)
    axes[1].semilogy(r.t, np.maximum(np.degrees(np.abs(r.x[:, 8])), 1e-4), lw=1.0)
for ax in axes:
    ax.axvline(float(m.tf), color="0.5", ls="--", lw=0.8)
    ax.grid(alpha=0.3)
axes[0].set_ylabel("th5 [deg]")
axes[1].set_ylabel("|th5| [deg]")
axes[1].set_xlabel("t [s]")
axes[0].legend(fontsize=8, ncol=2)
axes[0].set_title("Maneuver B, 1500 kg on the crane, plans made for 495 kg")
fig.tight_layout()
plt.show()

# %% [markdown]
# ## The payload estimate during the maneuver
# The replanner starts from the range's middle (875 kg) and, as the sway answers the crane's
# motion, converges on the payload it carries.

# %%
r = runs["replanning + payload estimate"]
ticks = np.arange(r.info["mass"].shape[0]) / sensor.rate_hz
fig, ax = plt.subplots(figsize=(7, 3))
ax.plot(ticks, r.info["mass"], label="estimate")
ax.axhline(1500.0, color="k", lw=0.8, ls=":", label="true payload")
ax.set_xlim(0, float(m.tf))
ax.set_xlabel("t [s]")
ax.set_ylabel("payload [kg]")
ax.legend()
ax.grid(alpha=0.3)
fig.tight_layout()
plt.show()
