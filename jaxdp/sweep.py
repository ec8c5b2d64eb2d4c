"""Sweeps: plan (and optionally simulate) a batch of random maneuvers, written as it goes.

`run_sweep(settings, out_dir)` draws the scenarios (`jaxdp.scenarios.random_scenarios`,
seeded), plans them with `jaxdp.batch.plan_batch` chunk by chunk, and writes each chunk as
soon as it is done (`chunks/chunk_NNNNNN.npz`, written to a temporary name and renamed, so a
file is either whole or absent). `meta.json` records the settings. Run again on the same
folder with the same settings, an interrupted sweep resumes at the first missing chunk and
loses nothing; different settings are refused (a clear error, not a silent mix). At the
end: `results.npz` (scenarios and per-case results of all chunks), `summary.json` and
`histograms.png`.

With `evaluate="mujoco"` or `"mjx"` each chunk's DP plans and quintics are also executed in
the simulator (`jaxdp.forwarder.evaluate.simulate_batch`: a 60 Hz command, linear
interpolation, default servos, each case's payload), adding `sim_residual_sway` and
`sim_ratio`. The residual window is [tf, max tf + 6 s] for every case (one duration per
batch). The default plain command leaves the execution gap (a few % of the quintic,
`experiments/README.md`); `command="servo-aware"` corrects it, at about 1 s of CPU work per
plan (made per maneuver on the host).
"""

from __future__ import annotations

import json
import os
import time
from typing import NamedTuple

import numpy as np

__all__ = ["SweepSettings", "run_sweep", "load_sweep", "SweepMismatch"]

_CHUNK_FMT = "chunk_{:06d}.npz"


class SweepMismatch(ValueError):
    """The output folder holds a sweep with other settings."""


class SweepSettings(NamedTuple):
    """Everything that determines a sweep's results (recorded in meta.json)."""

    n: int
    seed: int = 0
    method: str = "iterated"
    steps: int = 350
    discretization: str = "rk4"
    penalty: float = 1e6
    dtype: str = "float64"
    chunk_size: int | str = 1024
    tf_range: tuple = (3.0, 6.0)
    sway_deg: float = 20.0
    sway_rate_deg_s: float = 25.0
    payload_kg: tuple = (495.0, 1500.0)
    hinge: str = "paper"
    evaluate: str | None = None
    passes: int | None = None
    solver: str | None = None
    check_dt: float = 1e-3
    command: str = "plain"
    fused: bool = False

    def to_json(self) -> dict:
        d = self._asdict()
        d["tf_range"], d["payload_kg"] = list(self.tf_range), list(self.payload_kg)
        return d


def _config(s: SweepSettings):
    from .planner import PlannerConfig

    return PlannerConfig(steps=s.steps, method=s.method, discretization=s.discretization,
                         penalty=s.penalty, passes=s.passes, solver=s.solver,
                         fused=s.fused).validate()


def _params(s: SweepSettings):
    from .crane.params import CraneParams

    if s.hinge not in ("paper", "physical"):
        raise ValueError(f"hinge must be 'paper' or 'physical', got {s.hinge!r}")
    return CraneParams(hinge_coupling=1.0 if s.hinge == "physical" else 0.0)


def _scenarios(s: SweepSettings):
    import jax.numpy as jnp

    from .scenarios import random_scenarios

    dtype = jnp.float64 if s.dtype == "float64" else jnp.float32
    return random_scenarios(s.n, s.seed, tf_range=s.tf_range, sway_deg=s.sway_deg,
                            sway_rate_deg_s=s.sway_rate_deg_s, payload_kg=s.payload_kg,
                            dtype=dtype)


def _write_atomic(path, write):
    tmp = f"{path}.tmp{os.getpid()}"
    write(tmp)
    os.replace(tmp, path)


def _write_text(path, text):
    with open(path, "w") as f:
        f.write(text + "\n")


def _save_npz(path, **arrays):
    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)

    _write_atomic(path, write)


def _done_chunks(chunk_dir, n_chunks):
    done = 0
    while done < n_chunks and os.path.isfile(os.path.join(chunk_dir, _CHUNK_FMT.format(done))):
        done += 1
    return done


def run_sweep(settings: SweepSettings, out_dir: str, *, progress: bool = True, devices=None,
              log=print) -> dict:
    """Run (or resume) a sweep into `out_dir`; returns the summary dict (also summary.json)."""
    import jax

    from . import __version__
    from .batch import batch_mesh, plan_batch

    s = SweepSettings(*settings)
    if not (isinstance(s.n, int) and s.n >= 1):
        raise ValueError(f"n must be an int >= 1, got {s.n!r}")
    if s.dtype not in ("float32", "float64"):
        raise ValueError(f"dtype must be 'float32' or 'float64', got {s.dtype!r}")
    if s.evaluate not in (None, "mujoco", "mjx"):
        raise ValueError(f"evaluate must be None, 'mujoco' or 'mjx', got {s.evaluate!r}")
    from .forwarder.feedforward import COMMANDS

    if s.command not in COMMANDS:
        raise ValueError(f"command must be one of {COMMANDS}, got {s.command!r}")
    auto = s.chunk_size == "auto"
    if not (auto or (isinstance(s.chunk_size, int) and s.chunk_size >= 1)):
        raise ValueError(f"chunk_size must be an int >= 1 or 'auto', got {s.chunk_size!r}")
    if not (isinstance(s.check_dt, (int, float)) and 0 < s.check_dt <= 0.1):
        raise ValueError(f"check_dt must be a step in (0, 0.1] s, got {s.check_dt!r}")
    config, params = _config(s), _params(s)
    n_dev = batch_mesh(devices).devices.size
    meta_path = os.path.join(out_dir, "meta.json")
    old = None
    if os.path.isfile(meta_path):
        with open(meta_path) as f:
            old = json.load(f)
    scen = _scenarios(s)
    if auto and old is not None:
        # resuming, the written chunks fix the size (other settings are refused below)
        chunk = int(old.get("chunk", 1))
    elif auto:
        from .batch import auto_chunk_size

        # The simulator's memory is not in the planner's probe: with an evaluation the chunk
        # stays at most 4096 cases a device (8192 executions; bench_sim ran 16384 on an H100).
        cap = {"max_per_device": 4096} if s.evaluate else {}
        chunk = auto_chunk_size(scen, config, params, devices=devices,
                                keep_plans=bool(s.evaluate), check_dt=s.check_dt, log=log, **cap)
    else:
        chunk = -(-min(s.chunk_size, s.n) // n_dev) * n_dev  # as plan_batch cuts it
    n_chunks = -(-s.n // chunk)
    os.makedirs(out_dir, exist_ok=True)
    chunk_dir = os.path.join(out_dir, "chunks")
    os.makedirs(chunk_dir, exist_ok=True)
    meta = {"settings": s.to_json(), "chunk": chunk, "n_chunks": n_chunks,
            "jaxdp_version": __version__}
    if old is not None:
        if old.get("settings") != meta["settings"] or old.get("chunk") != chunk:
            diff = sorted(k for k in meta["settings"]
                          if old.get("settings", {}).get(k) != meta["settings"][k])
            raise SweepMismatch(
                f"--out {out_dir} holds a sweep with other settings ({', '.join(diff) or 'chunk'}"
                f" differ; chunk {old.get('chunk')} vs {chunk}): use another --out, or delete it"
            )
    else:
        _write_atomic(meta_path, lambda tmp: _write_text(tmp, json.dumps(meta, indent=1)))
    start = _done_chunks(chunk_dir, n_chunks)
    if start:
        log(f"resuming: {start} of {n_chunks} chunks already in {chunk_dir}")
    times = []
    t_last = [time.perf_counter()]

    def on_chunk(lo, hi, res):
        arrays = {k: v for k, v in res._asdict().items() if v is not None and k != "us"}
        if s.evaluate:
            arrays.update(_simulate(scen.take(np.arange(lo, hi)), res.us, params, s))
        _save_npz(os.path.join(chunk_dir, _CHUNK_FMT.format(lo // chunk)), lo=lo, hi=hi,
                  **arrays)
        now = time.perf_counter()
        times.append((hi - lo, now - t_last[0]))
        t_last[0] = now

    t0 = time.perf_counter()
    if start < n_chunks:
        plan_batch(scen, config, params, chunk_size=chunk, devices=devices,
                   keep_plans=bool(s.evaluate), progress=progress, on_chunk=on_chunk,
                   start_chunk=start, check_dt=s.check_dt)
    wall = time.perf_counter() - t0
    result = load_sweep(out_dir)
    summary = _summary(result, s, times, wall, start, n_chunks, jax)
    _save_npz(os.path.join(out_dir, "results.npz"), **result)
    _histograms(result, os.path.join(out_dir, "histograms.png"), s)
    summary["files"] = {k: os.path.join(out_dir, v) for k, v in (
        ("meta", "meta.json"), ("summary", "summary.json"), ("results", "results.npz"),
        ("histograms", "histograms.png"), ("chunks", "chunks"))}  # fmt: skip
    with open(os.path.join(out_dir, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    return summary


def load_sweep(out_dir: str) -> dict:
    """All written chunks of a sweep, concatenated, with the scenarios: {name: array}."""
    with open(os.path.join(out_dir, "meta.json")) as f:
        meta = json.load(f)
    s = SweepSettings(**{k: tuple(v) if isinstance(v, list) else v
                         for k, v in meta["settings"].items()})
    chunk_dir = os.path.join(out_dir, "chunks")
    done = _done_chunks(chunk_dir, meta["n_chunks"])
    parts = []
    for c in range(done):
        with np.load(os.path.join(chunk_dir, _CHUNK_FMT.format(c))) as z:
            parts.append({k: z[k] for k in z.files})
    out = {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k not in ("lo", "hi")} \
        if parts else {}
    n_done = int(parts[-1]["hi"]) if parts else 0
    scen = _scenarios(s).take(np.arange(n_done))
    m = scen.maneuver
    out.update(q0=np.asarray(m.q0), qf=np.asarray(m.qf), tf=np.asarray(m.tf),
               sway0=np.asarray(m.sway0), payload_mass=np.asarray(scen.payload_mass))
    return out


def _simulate(scen, us, params, s: SweepSettings) -> dict:
    """Execute a chunk's DP plans and quintics on the servos (`SweepSettings.command`)."""
    from .forwarder.evaluate import simulate_batch

    out = simulate_batch(scen, us, params, sim=s.evaluate, command=s.command)
    out.pop("simulated")  # a plan that is not finite: its case's status already says so
    return out


def _summary(r: dict, s: SweepSettings, times, wall, start, n_chunks, jax) -> dict:
    from .batch import STATUS

    ok = r["status"] == 0 if r else np.zeros(0, bool)
    worst = np.max(r["ratio"][ok], axis=1) if ok.any() else np.zeros(0)
    pct = lambda v, p: float(np.percentile(v, p)) if v.size else None
    planned = sum(n for n, _ in times)
    steady = times[1:] if len(times) > 1 else times
    steady_n, steady_t = sum(n for n, _ in steady), sum(t for _, t in steady)
    dev = jax.devices()[0]
    out = {
        "command": "sweep",
        "n": int(ok.size),
        "failures": int((~ok).sum()),
        "failure_reasons": {STATUS[k]: int(np.sum(r["status"] == k)) for k in STATUS if k},
        "ratio_median": pct(worst, 50),
        "ratio_p95": pct(worst, 95),
        "ratio_max": float(worst.max()) if worst.size else None,
        "ratio_definition": "max over th5, th6 of DP residual sway / quintic residual sway, "
                            "on jaxdp's equations, ok cases only",
        "plans_per_second": steady_n / steady_t if steady_t > 0 else None,
        # With one chunk planned in this run there is no call without compilation to time.
        "plans_per_second_includes_compile": len(times) == 1,
        "plans_per_second_with_compile": planned / wall if planned and wall > 0 else None,
        "planned_this_run": planned,
        "resumed_from_chunk": start,
        "chunks": n_chunks,
        "wall_seconds": wall,
        "settings": s.to_json(),
        "device": f"{dev.platform} ({dev.device_kind})",
        "device_count": jax.device_count(),
        "jax_version": jax.__version__,
    }
    if s.evaluate and "sim_ratio" in r:
        good = ok & ~r["sim_diverged"]
        sw = np.max(r["sim_ratio"][good], axis=1) if good.any() else np.zeros(0)
        out.update(sim=s.evaluate, sim_diverged=int(r["sim_diverged"].sum()),
                   sim_ratio_median=pct(sw, 50), sim_ratio_p95=pct(sw, 95))
    return out


def _histograms(r: dict, path, s: SweepSettings):
    import matplotlib.figure

    from .plotting import save_figure

    ok = r["status"] == 0
    panels = [("ratio", "equations")] + ([("sim_ratio", f"simulator ({s.evaluate})")]
                                         if "sim_ratio" in r else [])
    fig = matplotlib.figure.Figure(figsize=(5.0 * len(panels) + 1, 3.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(panels)))
    for ax, (key, where) in zip(axes, panels):
        v = r[key][ok]
        for j, name in enumerate(("th5", "th6")):
            x = np.log10(np.clip(v[:, j], 1e-12, None))
            if x.size:
                ax.hist(x, bins=40, alpha=0.6, label=rf"$\theta_{5 + j}$")
        ax.set(xlabel="log10(DP residual / quintic residual)", ylabel="cases",
               title=f"{where}: {int(ok.sum())} ok of {ok.size}, {s.method}")
        ax.legend()
    save_figure(fig, path)
