"""The floating-point work of one complete plan, counted, and every recorded GPU throughput
as a fraction of the card's peak.

XLA's cost analysis of a whole plan counts each loop body once, whatever its trip count (a
`lax.scan` of 350 RK4 steps costs what one does), so it gives lower bounds only. Here each
piece of a plan is compiled *without* loops (one RK4 step, one step's Jacobians A_k, B_k,
one backward step of the Riccati DP, one step of the Gramian's suffix products, one
closed-loop trial step) and its XLA count is multiplied by how often the plan runs it:

* nominal rollout (the quintic): N RK4 steps;
* step Jacobians: N (`jaxdp.planning.linearize.step_jacobians`, forward mode, closed-form tip);
* LQ solve: N Gramian steps (Phi_k A_k, Phi_k B_k, G_k G_k', G_k' lambda) and one 12 x 12
  Cholesky solve; or N Riccati steps (eqs. 19-21);
* the plan's rollout: N RK4 steps;
* the check: the plan's and the quintic's rollouts with the check's substeps, and the hold
  window after tf (`jaxdp.metrics.Check.with_step`): the grid check (check_dt = 20 ms) reuses
  the planner's rollouts and simulates 300 window steps each; the 1 ms check simulates
  [0, tf] in 1 ms steps and the window in 1200 x 2 steps of 2.5 ms, for both;
* the iterated method: per pass the Jacobians, the Riccati solve and 8 open-loop plus 8
  closed-loop trial rollouts with their costs; `passes` of them under `vmap` (every case runs
  all its passes).

Transcendentals (sin, cos, sqrt) are counted apart, as XLA does. Memory traffic is given as
the least a plan must move in its formulation: its inputs and outputs, plus, unfused, the
stored A_k, B_k and Phi_k written once and read once (the fused formulation forms them inside
the Gramian's scan and stores G_k only).

Throughputs are read from the recorded GPU runs (experiments/results/gpu/batch_throughput_*):
achieved FLOP/s = plans per second x FLOPs per plan, against the card's peak (NVIDIA's data
sheets: H100 SXM5 80 GB 66.9 TFLOP/s FP32 and 33.5 FP64 without tensor cores, HBM3 3.35 TB/s;
H200 the same compute, HBM3e 4.8 TB/s).

    python experiments/flop_count.py [--steps 350] [--json flop_count.json]
"""

from __future__ import annotations

import argparse
import glob
import json
import os

import _common as C

from jaxdp.integrate import rk4_step
from jaxdp.metrics import Check
from jaxdp.planning.linearize import step_jacobians
from jaxdp.planning.lq.riccati import _dp_step

jax, jnp, np, jaxdp = C.jax, C.jnp, C.np, C.jaxdp

NX, NU = 12, 4
#: peak FP32, FP64 [TFLOP/s] (no tensor cores) and memory bandwidth [TB/s], data sheets
PEAKS = {"H100": (66.9, 33.5, 3.35), "H200": (66.9, 33.5, 4.8)}
TRIALS = 8  # the iterated method's line search: 8 step lengths, open and closed loop


def _cost(fn, *args) -> dict:
    """XLA's count for `fn` (loop-free) compiled on the CPU: flops, transcendentals."""
    c = jax.jit(fn).lower(*args).compile().cost_analysis()
    c = c[0] if isinstance(c, list) else c
    return {"flops": float(c.get("flops", 0.0)),
            "transcendentals": float(c.get("transcendentals", 0.0))}


def pieces(dtype) -> dict:
    """The per-call counts of a plan's loop-free pieces."""
    P = jaxdp.CraneParams()
    m = jaxdp.maneuver("A")
    x = C.initial_state(m).astype(dtype)
    u = jnp.ones(NU, dtype)
    h = jnp.asarray(0.01, dtype)
    A = jnp.eye(NX, dtype=dtype) + 0.01
    B = jnp.ones((NX, NU), dtype)
    K = jnp.ones((NU, NX), dtype)
    eye = jnp.eye(NX, dtype=dtype)

    def gramian_step(phi, A_k, B_k, lam, d):  # Phi_{k-1} = Phi_k A_k, G_k, its terms
        G = phi @ B_k
        return phi @ A_k, G @ G.T, G @ d, G.T @ lam

    def closed_loop_step(x, x_hat, u_hat, K, k):  # one closed-loop trial step
        return rk4_step(x, u_hat + 0.5 * k + K @ (x - x_hat), h, P)

    def stage_cost(x, u, ubar):  # a trial's effort term per step
        return 0.5 * jnp.sum((u - ubar) ** 2) + 0.0 * x[0]

    def cholesky_solve(M, r):
        from jax.scipy.linalg import cho_factor, cho_solve
        return cho_solve(cho_factor(M), r)

    stage = (A, B, jnp.zeros(NX, dtype), eye, jnp.zeros((NX, NU), dtype), jnp.eye(NU, dtype=dtype),
             jnp.zeros(NX, dtype), jnp.zeros(NU, dtype), jnp.zeros((), dtype))
    with jax.default_matmul_precision("highest"):
        return {
            "rk4_step": _cost(lambda x, u: rk4_step(x, u, h, P), x, u),
            "step_jacobians": _cost(lambda x, u: step_jacobians(x, u, h, P), x, u),
            "gramian_step": _cost(gramian_step, eye, A, B, jnp.ones(NX, dtype), u),
            "riccati_step": _cost(lambda c, s: _dp_step(c, s)[0],
                                  (eye, jnp.zeros(NX, dtype), jnp.zeros((), dtype)), stage),
            "closed_loop_step": _cost(closed_loop_step, x, x, u, K, u),
            "stage_cost": _cost(stage_cost, x, u, u),
            "cholesky_solve": _cost(cholesky_solve, eye * 2.0, jnp.ones(NX, dtype)),
        }


def plan_counts(p: dict, steps: int, tf: float = 3.5, passes: int = 8) -> dict:
    """FLOPs and transcendentals of one complete plan per formulation, phase by phase."""
    N = steps

    def total(parts):
        return {k: sum(n * p[name][k] for name, n in parts) for k in ("flops", "transcendentals")}

    grid = Check.with_step(0.02, tf, N)
    fine = Check.with_step(1e-3, tf, N)
    window_grid = ("rk4_step", 2 * grid.hold_steps * grid.hold_substeps)
    check_1ms = ("rk4_step", 2 * (N * fine.substeps + fine.hold_steps * fine.hold_substeps))
    nominal = ("rk4_step", N)
    jac = ("step_jacobians", N)
    gram = [("gramian_step", N), ("cholesky_solve", 1)]
    ric = [("riccati_step", N), ("closed_loop_step", N)]  # backward pass, forward rollout
    rollout = ("rk4_step", N)
    per_pass = [("step_jacobians", N), ("riccati_step", N), ("rk4_step", TRIALS * N),
                ("closed_loop_step", TRIALS * N), ("stage_cost", 2 * TRIALS * N)]
    phases = {
        "lnt gramian, grid check": {
            "nominal rollout": [nominal], "step Jacobians": [jac], "LQ solve": gram,
            "plan rollout": [rollout], "check": [window_grid]},
        "lnt gramian, 1 ms check": {
            "nominal rollout": [nominal], "step Jacobians": [jac], "LQ solve": gram,
            "plan rollout": [rollout], "check": [check_1ms]},
        "lnt riccati, 1 ms check": {
            "nominal rollout": [nominal], "step Jacobians": [jac], "LQ solve": ric,
            "plan rollout": [rollout], "check": [check_1ms]},
        f"iterated riccati ({passes} passes), grid check": {
            "nominal rollout": [nominal], "passes": [(k, passes * n) for k, n in per_pass],
            "check": [window_grid]},
        f"iterated riccati ({passes} passes), 1 ms check": {
            "nominal rollout": [nominal], "passes": [(k, passes * n) for k, n in per_pass],
            "check": [check_1ms]},
    }
    out = {}
    for name, ph in phases.items():
        counts = {k: total(v) for k, v in ph.items()}
        flops = sum(c["flops"] for c in counts.values())
        out[name] = {"phases": {k: c["flops"] for k, c in counts.items()},
                     "flops": flops,
                     "transcendentals": sum(c["transcendentals"] for c in counts.values()),
                     "share": {k: c["flops"] / flops for k, c in counts.items()}}
    return out


def least_bytes(steps: int, itemsize: int, fused: bool) -> float:
    """The least memory traffic of one plan [bytes]: maneuver in, inputs and states out, and
    (unfused) A, B, Phi written and read once; fused: G_k written and read once."""
    N = steps
    io = 20 + N * NU + (N + 1) * NX
    stored = N * NX * NU if fused else N * (NX * NX + NX * NU + NX * NX)
    return itemsize * (io + 2 * stored)


def _formulation_key(row) -> str | None:
    form = row.get("formulation") or ""
    if row.get("method", "lnt") == "iterated":
        grid = "grid" in (form or "")
        return f"iterated riccati (8 passes), {'grid' if grid else '1 ms'} check"
    if form.startswith("gramian-grid"):
        return "lnt gramian, grid check"
    if form.startswith("gramian"):
        return "lnt gramian, 1 ms check"
    if form.startswith("riccati"):
        return "lnt riccati, 1 ms check"
    return None


def recorded(counts: dict, steps: int) -> list[dict]:
    """Every recorded GPU batch throughput at `steps` against the card's peaks."""
    rows = []
    for path in sorted(glob.glob(str(C.RESULTS / "gpu" / "batch_throughput_*.json"))):
        d = json.load(open(path))
        card = "H200" if "H200" in d.get("device", "") else "H100" if "H100" in d.get(
            "device", "") else None
        if card is None:
            continue
        fp32, fp64, bw = PEAKS[card]
        for r in d.get("rows", []):
            key = _formulation_key(r)
            if key is None or r.get("steps") != steps or not r.get("plans_per_second"):
                continue
            dtype = r.get("dtype", d.get("dtype", "float32"))
            peak = fp64 if dtype == "float64" else fp32
            rate = r["plans_per_second"]
            flops = counts[key]["flops"] * rate
            traffic = least_bytes(steps, 8 if dtype == "float64" else 4,
                                  "fused" in r.get("formulation", "")) * rate
            rows.append({"file": os.path.basename(path), "card": card, "dtype": dtype,
                         "formulation": r.get("formulation") or r.get("method"), "counted_as": key,
                         "batch": r.get("batch"), "plans_per_second": rate,
                         "tflops": flops / 1e12, "fraction_of_peak": flops / (peak * 1e12),
                         "least_traffic_tb_s": traffic / 1e12,
                         "fraction_of_bandwidth": traffic / (bw * 1e12)})
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=350)
    ap.add_argument("--json", default="flop_count.json", help="file name under results/")
    args = ap.parse_args()
    p64, p32 = pieces(jnp.float64), pieces(jnp.float32)
    counts = plan_counts(p32, args.steps)
    for name, c in counts.items():
        print(f"{name}: {c['flops'] / 1e6:.2f} MFLOP, {c['transcendentals'] / 1e3:.1f} k "
              f"transcendentals")
        for k, f in c["phases"].items():
            print(f"    {k:16s} {f / 1e6:8.2f} MFLOP  {100 * c['share'][k]:5.1f} %")
    rows = recorded(counts, args.steps)
    best = {}
    for r in rows:
        k = (r["card"], r["dtype"], r["formulation"])
        if k not in best or r["plans_per_second"] > best[k]["plans_per_second"]:
            best[k] = r
    print("\nrecorded GPU throughputs (best batch per card, dtype and formulation):")
    for r in sorted(best.values(), key=lambda r: -r["plans_per_second"]):
        print(f"  {r['card']} {r['dtype']} {r['formulation']:22s} batch {r['batch']:>6}: "
              f"{r['plans_per_second']:>9,.0f} plans/s = {r['tflops']:.2f} TFLOP/s, "
              f"{100 * r['fraction_of_peak']:.2f} % of peak; least traffic "
              f"{r['least_traffic_tb_s']:.3f} TB/s, {100 * r['fraction_of_bandwidth']:.1f} % "
              "of bandwidth")
    one_million = counts["lnt gramian, grid check"]["flops"] * 1e6 / 1e12
    print(f"\n1,000,000 LNT plans/s (grid check) needs {one_million:.1f} TFLOP/s: "
          f"{100 * one_million / PEAKS['H100'][0]:.0f} % of the H100's FP32 peak, and "
          f"{least_bytes(args.steps, 4, False) * 1e6 / 1e12:.2f} TB/s unfused, "
          f"{least_bytes(args.steps, 4, True) * 1e6 / 1e12:.2f} TB/s fused")
    C.write_json(args.json, {"machine": C.machine(), "steps": args.steps,
                             "pieces_float32": p32, "pieces_float64": p64, "plans": counts,
                             "peaks": PEAKS, "recorded": rows,
                             "one_million_tflops": one_million})


if __name__ == "__main__":
    main()
