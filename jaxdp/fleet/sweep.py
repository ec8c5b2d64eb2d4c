"""Sweeps: plan (and optionally evaluate in the simulator) a batch of random maneuvers, written
as it goes.

`run_sweep(settings, out_dir)` draws the scenarios (`RandomScenarios`, seeded), plans them
chunk by chunk on the batching engine (`jaxdp.batching.map_chunks`, the chunk function of
`jaxdp.fleet.plan_batch`) and keeps each chunk in a `jaxdp.batching.ChunkStore`
(`chunks/chunk_NNNNNN.npz`, each written whole or not at all) as soon as it is done.
`meta.json` records the settings, the version of the rule the cases' statuses are judged by
(`verdict_version`, `jaxdp.fleet.batch.VERDICT_VERSION`) and their hash (`settings_hash`),
which every chunk records too. Run again on the same folder with the same settings, an
interrupted sweep resumes and loses nothing: leftover temporary files are removed, the chunks
present are verified (`jaxdp.batching.ChunkStore.scan`: index, bounds, settings hash,
checksum) and kept, and the missing ones and any invalid one (truncated, garbage, another
run's or another index's, named in a warning) are planned; different settings are refused
(`SweepMismatch`, a clear error, not a silent mix), and so is a folder whose statuses were
judged by another rule (a sweep written before the statuses judged the joint ranges records
no `verdict_version`): its chunks would mix two verdicts. At the end: `results.npz`
(scenarios and per-case results of all chunks), `summary.json` and `histograms.png`.

With ``evaluate="mujoco"`` or ``"mjx"`` each chunk's DP plans and quintics are also executed in
the simulator (`jaxdp.fleet.evaluate_batch`: a 60 Hz command, linear interpolation, default
servos, each case's payload), adding `sim_residual_sway` and `sim_ratio`. The residual window
is [tf, max tf + 6 s] for every case (one duration per batch). The default plain command
leaves the execution gap (a few % of the quintic, `experiments/README.md`);
``command="servo-aware"`` corrects it, at about 1 s of CPU work per plan (made per maneuver on
the host).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import time
from typing import NamedTuple

import jax
import numpy as np

from .. import batching, io, validation
from .._version import __version__
from ..control.kinds import CONTROLLERS
from ..control.loop import Sensor
from ..metrics import validate_check_dt
from ..model.params import HINGES, CraneParams
from ..planning.planner import PlannerConfig
from ..planning.robust import FORMS, PLACEMENTS
from ..planning.shaping import SHAPERS, TIMINGS
from ..simulator.controlled import COMMANDS as CONTROLLED_COMMANDS
from ..simulator.execute import SIMULATORS
from ..simulator.feedforward import COMMANDS
from .batch import (
    STATUS,
    VERDICT_VERSION,
    BatchResult,
    auto_chunk_size,
    batch_check,
    check_chunk_size,
    chunk_planner,
    summarize,
)
from .evaluation import evaluate_batch, evaluate_controlled_batch
from .scenarios import RandomScenarios

__all__ = ["SweepSettings", "SweepMismatch", "run_sweep", "load_sweep", "settings_hash",
           "DTYPES", "OUTPUTS"]

#: From this many cases on, `run_sweep` says that it is drawing them (about 15,000 a second
#: on one CPU core).
DRAW_NOTICE = 100_000

#: The files a sweep writes in its folder.
OUTPUTS = ("meta.json", "chunks", "results.npz", "summary.json", "histograms.png")

#: Array precisions of a sweep.
DTYPES = ("float64", "float32")


class SweepMismatch(ValueError):
    """The output folder holds a sweep with other settings."""


class SweepSettings(NamedTuple):
    """Everything that determines a sweep's results (recorded in meta.json).

    Attributes:
      scenarios: how the cases are drawn (`RandomScenarios`: n, seed, ranges).
      planner: the planner (`PlannerConfig`).
      dtype: "float64" or "float32".
      chunk_size: cases a chunk, or "auto" (`jaxdp.fleet.auto_chunk_size`).
      hinge: the damping model planned on, "paper" or "physical" (`CraneParams.with_hinge`).
      check_dt: the nonlinear check's RK4 step bound [s] (`jaxdp.Check.with_step`).
      evaluate: also execute every plan and its quintic in the simulator: None, "mujoco" or
        "mjx".
      command: with `evaluate`, the 60 Hz command (`jaxdp.simulator.feedforward.COMMANDS`;
        with a controller "servo-aware" or "plain").
      plan_payload: the payload every plan assumes [kg]; the case's drawn payload is then the
        actual one, unknown to the plan. None (default): each case is planned for its own.
      payload_range: (lo, hi) [kg]: robust plans for every payload in the range
        (`jaxdp.plan_robust` with `samples` samples at `placement`, `robust_form`), the drawn
        payload the actual one.
      controller: with `evaluate`: run each plan through a controller on the sensed sway
        (`jaxdp.control.CONTROLLERS`: "open-loop", "feedback", "mpc"), against its case's
        payload, the quintic (and the shaper) open loop through the same path; needs
        `plan_payload` or `payload_range`.
      sensor_noise_deg, latency: the controller's sensor (`jaxdp.control.Sensor`).
      shaper, shaper_timing: with a controller, also the quintic shaped by a two-mode
        shaper (`jaxdp.planning.shaping`) designed for the plans' payload (the middle of
        `payload_range`).
      tolerance_deg: a case is ok when its residual sway on the equations is at most this
        [deg] (`jaxdp.limits.SafetyBounds.residual_sway_deg`), its goal reached and its
        plan within the actuator limits and the joint ranges (`jaxdp.fleet.STATUS`).
    """

    scenarios: RandomScenarios
    planner: PlannerConfig = PlannerConfig()
    dtype: str = "float64"
    chunk_size: int | str = 1024
    hinge: str = "paper"
    check_dt: float = 1e-3
    evaluate: str | None = None
    command: str = "plain"
    plan_payload: float | None = None
    payload_range: tuple | None = None
    samples: int = 5
    placement: str = "gauss"
    robust_form: str = "samples"
    controller: str | None = None
    sensor_noise_deg: float = 0.1
    latency: int = 1
    shaper: str | None = None
    shaper_timing: str = "extended"
    tolerance_deg: float = 0.5

    def validate(self) -> SweepSettings:
        """Raise `SettingError` naming the field; return the settings with every default
        filled in (as recorded)."""
        v = validation
        scen = RandomScenarios(*self.scenarios).validate()
        planner = PlannerConfig(*self.planner).validate()
        v.choice("dtype", self.dtype, DTYPES)
        check_chunk_size(self.chunk_size)
        v.choice("hinge", self.hinge, tuple(HINGES))
        check_dt = validate_check_dt(self.check_dt)
        if self.evaluate is not None:
            v.choice("evaluate", self.evaluate, SIMULATORS)
        v.choice("command", self.command, COMMANDS)
        fields = {}
        if self.plan_payload is not None:
            fields["plan_payload"] = v.number("plan_payload", self.plan_payload, above=0,
                                              unit="kg")
        if self.payload_range is not None:
            fields["payload_range"] = v.interval("payload_range", self.payload_range,
                                                 positive=True, unit="kg")
            if self.plan_payload is not None:
                raise v.SettingError("plan_payload", "plan_payload and payload_range exclude "
                                     "each other (a robust plan assumes the whole range)")
            v.integer("samples", self.samples, 1)
            v.choice("placement", self.placement, PLACEMENTS)
            v.choice("robust_form", self.robust_form, FORMS)
        if self.controller is not None:
            v.choice("controller", self.controller, CONTROLLERS)
            if self.evaluate is None:
                raise v.SettingError("controller", "controller needs evaluate (the simulator "
                                     "the controller runs against)")
            if self.plan_payload is None and self.payload_range is None:
                raise v.SettingError("controller", "controller runs plans against a payload "
                                     "they were not told: give plan_payload or payload_range")
            if self.command not in CONTROLLED_COMMANDS:
                raise v.SettingError("command", f"with controller, command must be one of "
                                     f"{CONTROLLED_COMMANDS}, got {self.command!r}")
            Sensor(noise_deg=self.sensor_noise_deg, noise_rate_deg_s=self.sensor_noise_deg,
                   latency=self.latency).validate()
        if self.shaper is not None:
            v.choice("shaper", self.shaper, SHAPERS)
            v.choice("shaper_timing", self.shaper_timing, TIMINGS)
            if self.controller is None:
                raise v.SettingError("shaper", "shaper needs controller (the shaped quintic "
                                     "runs through the controller's command path)")
        self.bounds()
        return self._replace(scenarios=scen, planner=planner, check_dt=check_dt, **fields)

    def bounds(self):
        """The tolerances of an ok case (`jaxdp.limits.SafetyBounds`)."""
        from ..limits import SafetyBounds

        try:
            return SafetyBounds(residual_sway_deg=self.tolerance_deg).validate()
        except validation.SettingError as e:
            raise e.renamed("tolerance_deg") from None

    def plan_params(self) -> CraneParams:
        """The crane every plan assumes: `params` with plan_payload, or the middle of
        payload_range (each case's own payload when neither is set: see `params`)."""
        p = self.params()
        if self.plan_payload is not None:
            return p._replace(m=float(self.plan_payload))
        if self.payload_range is not None:
            return p._replace(m=0.5 * (self.payload_range[0] + self.payload_range[1]))
        return p

    def robust_samples(self):
        """The robust plans' `ParameterSamples`, or None."""
        if self.payload_range is None:
            return None
        from ..planning.robust import parameter_range

        return parameter_range(self.params(), count=self.samples, placement=self.placement,
                               m=tuple(self.payload_range))

    def to_json(self) -> dict:
        """A JSON-able dict, the nested settings as dicts (check_dt's unit in its key)."""
        d = self._asdict()
        d["scenarios"] = self.scenarios.to_json()
        d["planner"] = self.planner._asdict()
        d["check_dt_s"] = d.pop("check_dt")
        return d

    @classmethod
    def from_json(cls, d: dict) -> SweepSettings:
        """The inverse of `to_json`."""
        d = dict(d)
        d["check_dt"] = d.pop("check_dt_s")
        if d.get("payload_range") is not None:
            d["payload_range"] = tuple(d["payload_range"])
        return cls(scenarios=RandomScenarios.from_json(d.pop("scenarios")),
                   planner=PlannerConfig(**d.pop("planner")), **d)

    def params(self) -> CraneParams:
        """The crane planned on (the default crane with this sweep's hinge)."""
        return CraneParams().with_hinge(self.hinge)

    def draw(self):
        """The sweep's scenarios (`Scenarios`) in its dtype."""
        import jax.numpy as jnp

        dtype = jnp.float64 if self.dtype == "float64" else jnp.float32
        return self.scenarios.draw(self.params(), dtype)


def settings_hash(meta: dict) -> str:
    """The identity of a sweep's results: a hash of its settings and chunking (meta.json's
    ``settings``, ``chunk`` and ``n_chunks``) and of its ``verdict_version`` where recorded
    (a record without one, an older sweep's, hashes as it did), recorded in meta.json and in
    every chunk."""
    key = {k: meta.get(k) for k in ("settings", "chunk", "n_chunks")}
    if "verdict_version" in meta:
        key["verdict_version"] = meta["verdict_version"]
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def _meta(settings: SweepSettings, chunk: int, n_chunks: int) -> dict:
    meta = {"settings": settings.to_json(), "chunk": chunk, "n_chunks": n_chunks,
            "verdict_version": VERDICT_VERSION, "jaxdp_version": __version__}
    meta["settings_hash"] = settings_hash(meta)
    return meta


def _read_meta(out_dir: str) -> dict | None:
    path = os.path.join(out_dir, "meta.json")
    if not os.path.lexists(path):
        return None
    try:
        with open(path) as f:
            meta = json.load(f)
        if not isinstance(meta, dict) or "settings" not in meta:
            raise ValueError("no settings in it")
    except (OSError, ValueError) as e:
        raise SweepMismatch(f"--out {out_dir}: {path} is not a sweep's record ({e}): use "
                            "another --out, or delete it") from None
    return meta


def _refuse_other_settings(old: dict, meta: dict, out_dir: str) -> None:
    if old.get("settings") == meta["settings"] and old.get("chunk") == meta["chunk"]:
        return
    new, was = meta["settings"], old.get("settings", {})
    diff = []
    for k in {**was, **new}:  # a setting recorded on one side only differs too
        if isinstance(new.get(k), dict) and isinstance(was.get(k), dict):
            diff += [f for f in {**was[k], **new[k]} if was[k].get(f) != new[k].get(f)]
        elif was.get(k) != new.get(k):
            diff.append(k)
    raise SweepMismatch(
        f"--out {out_dir} holds a sweep with other settings ({', '.join(sorted(diff)) or 'chunk'}"
        f" differ; chunk {old.get('chunk')} vs {meta['chunk']}): use another --out, or delete it"
    )


def _refuse_other_verdict(old: dict, out_dir: str) -> None:
    """Refuse a folder whose cases were judged by another `VERDICT_VERSION` (none recorded:
    version 1, before the statuses judged the joint ranges)."""
    was = old.get("verdict_version", 1)
    if was == VERDICT_VERSION:
        return
    what = " (its statuses do not judge the joint ranges)" if was == 1 else ""
    raise SweepMismatch(
        f"--out {out_dir} holds a sweep judged by another verdict{what}: verdict_version "
        f"{was}, this jaxdp's {VERDICT_VERSION}; its chunks cannot be resumed: use another "
        "--out, or delete it")


@contextlib.contextmanager
def _only_sweep_in(out_dir: str):
    """Hold `out_dir` (an existing folder) for this sweep: a second sweep on it at the same
    time is refused (`SweepMismatch`) instead of mixing its files with this one's. A lock on
    the folder itself (flock; no file), released when the sweep ends or its process dies;
    where the file system has no locks, nothing is held."""
    import fcntl

    try:
        fd = os.open(out_dir, os.O_RDONLY)
    except OSError:
        yield
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepMismatch(f"--out {out_dir} is in use by another sweep running now: wait "
                                "for it, or use another --out") from None
        except OSError:
            pass
        yield
    finally:
        os.close(fd)


def run_sweep(settings: SweepSettings, out_dir: str, *, progress: bool = True, devices=None,
              log=print) -> dict:
    """Run (or resume) a sweep into `out_dir`; returns the summary dict (also summary.json).
    A second sweep on the same folder at the same time is refused (`SweepMismatch`)."""
    if not os.path.isdir(out_dir):
        return _run_sweep(settings, out_dir, progress=progress, devices=devices, log=log)
    with _only_sweep_in(out_dir):
        return _run_sweep(settings, out_dir, progress=progress, devices=devices, log=log)


def _run_sweep(settings: SweepSettings, out_dir: str, *, progress: bool, devices, log) -> dict:
    s = SweepSettings(*settings).validate()
    config, params = s.planner, s.params()
    mesh = batching.batch_mesh(devices)
    old = _read_meta(out_dir)
    scen = None

    def draw():
        if s.scenarios.n >= DRAW_NOTICE:
            log(f"drawing {s.scenarios.n} random maneuvers ...")
        return s.draw()

    if s.chunk_size == "auto" and old is not None:
        # resuming, the written chunks fix the size (other settings are refused below)
        chunk = int(old.get("chunk", 1))
    elif s.chunk_size == "auto":
        # The simulator's memory is not in the planner's probe: with an evaluation the chunk
        # stays at most 4096 cases a device (8192 executions; simulator_throughput.py ran
        # 16384 on an H100).
        cap = {"max_per_device": 4096} if s.evaluate else {}
        scen = draw()
        chunk = auto_chunk_size(scen, config, params, devices=devices,
                                keep_plans=bool(s.evaluate), check_dt=s.check_dt, log=log, **cap)
    else:
        chunk = s.chunk_size
    plan = batching.chunking(s.scenarios.n, chunk, mesh.devices.size)
    meta = _meta(s, plan.size, plan.count)
    if old is not None:  # before drawing the cases: refused at once
        _refuse_other_verdict(old, out_dir)
        _refuse_other_settings(old, meta, out_dir)
    scen = draw() if scen is None else scen
    check = batch_check(scen, config, s.check_dt)
    os.makedirs(out_dir, exist_ok=True)
    io.remove_temporaries(out_dir, OUTPUTS)  # left by a process killed while writing
    if old is None:
        io.write_json_atomic(os.path.join(out_dir, "meta.json"), meta)
    store = batching.ChunkStore(os.path.join(out_dir, "chunks"), run_id=meta["settings_hash"])
    kept = store.scan(plan)  # verified; map_chunks plans the others
    start = next((c for c in range(plan.count) if c not in kept), plan.count)
    if kept:
        log(f"resuming: {len(kept)} of {plan.count} chunks already in {store.folder}")

    plan_params = s.plan_params()

    simulating = [0.0, 0.0]  # seconds in the simulator (this chunk, all): not planning time

    def evaluate(lo, hi, out):  # the chunk's plans in the simulator, on the host
        began = time.perf_counter()
        cases = scen.take(np.arange(lo, hi))
        if s.controller is None:
            sim = evaluate_batch(cases, out.pop("us"), params, sim=s.evaluate,
                                 command=s.command)
        else:
            from ..control import ReplanConfig
            from ..control.estimate import EstimatorConfig

            sensor = Sensor(noise_deg=s.sensor_noise_deg, noise_rate_deg_s=s.sensor_noise_deg,
                            latency=s.latency)
            lo_kg, hi_kg = s.scenarios.payload_kg
            replan = ReplanConfig(estimator=EstimatorConfig(low=lo_kg, high=hi_kg)
                                  if lo_kg < hi_kg else EstimatorConfig())
            sim = evaluate_controlled_batch(
                cases, out.pop("us"), params.with_hinge("physical"),
                plan_params, (s.controller, sensor, replan), case_index=np.arange(lo, hi),
                seed=s.scenarios.seed, sim=s.evaluate, command=s.command, shaper=s.shaper,
                shaper_timing=s.shaper_timing)
        sim.pop("simulated")  # a plan that is not finite: its case's status already says so
        spent = time.perf_counter() - began
        simulating[0] += spent
        simulating[1] += spent
        return {**out, **sim}

    times = []
    t_last = [time.perf_counter()]

    def on_chunk(lo, hi, _):
        now = time.perf_counter()
        times.append((hi - lo, now - t_last[0] - simulating[0]))
        simulating[0] = 0.0
        t_last[0] = now

    t0 = time.perf_counter()
    planner = chunk_planner(config, params, check, keep_plans=bool(s.evaluate),
                            samples=s.robust_samples(), form=s.robust_form, bounds=s.bounds())
    if s.plan_payload is not None:  # every plan for one payload, the drawn one the actual
        known = planner
        planner = lambda sc: known(sc._replace(
            payload_mass=jax.numpy.full_like(sc.payload_mass, s.plan_payload)))
    out = batching.map_chunks(planner, scen, chunk_size=plan.size, devices=devices,
                              progress=progress, desc="sweep",
                              finish=evaluate if s.evaluate else None, on_chunk=on_chunk,
                              store=store)
    wall = time.perf_counter() - t0
    result = _with_scenarios(out, s, scen.size, scen)
    summary = _summary(result, s, times, wall - simulating[1], start, plan.count)
    summary["wall_seconds"] = wall
    summary["chunks_kept"] = len(kept)
    summary["chunks_rejected"] = list(store.rejected)
    if s.evaluate:
        summary["simulate_seconds"] = simulating[1]
    io.write_npz_atomic(os.path.join(out_dir, "results.npz"), **result)
    from ..plotting import plot_ratio_histograms, save_figure

    save_figure(plot_ratio_histograms(result, s.planner.method, s.evaluate),
                os.path.join(out_dir, "histograms.png"))
    summary["files"] = {k: os.path.join(out_dir, v) for k, v in (
        ("meta", "meta.json"), ("summary", "summary.json"), ("results", "results.npz"),
        ("histograms", "histograms.png"), ("chunks", "chunks"))}  # fmt: skip
    io.write_json_atomic(summary["files"]["summary"], summary)
    return summary


def load_sweep(out_dir: str) -> dict:
    """All written chunks of a sweep, concatenated, with the scenarios: {name: array}."""
    meta = _read_meta(out_dir)
    if meta is None:
        raise FileNotFoundError(f"{out_dir} holds no sweep (no meta.json)")
    s = SweepSettings.from_json(meta["settings"])
    store = batching.ChunkStore(os.path.join(out_dir, "chunks"), run_id=settings_hash(meta))
    plan = batching.Chunking(meta["chunk"], meta["n_chunks"], s.scenarios.n)
    kept = store.scan(plan)  # verified: an invalid chunk is warned about and ends the prefix
    done = next((c for c in range(plan.count) if c not in kept), plan.count)
    parts = [kept[c] for c in range(done)]
    out = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]} if parts else {}
    return _with_scenarios(out, s, plan.bounds(done - 1)[1] if done else 0)


def _with_scenarios(out: dict, s: SweepSettings, n_done: int, scen=None) -> dict:
    """The per-case results `out` of the first `n_done` cases with their scenarios (`scen`,
    the sweep's, drawn if not given)."""
    out = dict(out)
    scen = (s.draw() if scen is None else scen).take(np.arange(n_done))
    m = scen.maneuver
    out.update(q0=np.asarray(m.q0), qf=np.asarray(m.qf), tf=np.asarray(m.tf),
               sway0=np.asarray(m.sway0), payload_mass=np.asarray(scen.payload_mass))
    return out


def _summary(r: dict, s: SweepSettings, times, wall, start, n_chunks) -> dict:
    result = BatchResult.from_arrays(r) if r.get("status") is not None else None
    summary = summarize(result) if result is not None else {
        "n": 0, "ok": 0, "failures": 0, "failure_reasons": {STATUS[k]: 0 for k in STATUS if k},
        "failed_cases": [], "not_converged": 0, "not_converged_but_ok": 0,
        "limits_exceeded_quintic_too": 0,
        **{f"{p}{k}": None for p in ("ratio_", "ok_ratio_")
           for k in ("median", "p95", "max", "worst_case")}}
    pct = lambda v, p: float(np.percentile(v, p)) if v.size else None
    planned = sum(n for n, _ in times)
    steady = times[1:] if len(times) > 1 else times
    steady_n, steady_t = sum(n for n, _ in steady), sum(t for _, t in steady)
    dev = jax.devices()[0]
    out = {
        "command": "sweep",
        **{k: summary[k] for k in ("n", "ok", "failures", "failure_reasons", "failed_cases",
                                   "limits_exceeded_quintic_too", "not_converged",
                                   "not_converged_but_ok")},
        **{f"{p}{k}": summary[f"{p}{k}"] for p in ("ratio_", "ok_ratio_")
           for k in ("median", "p95", "max", "worst_case")},
        "ratio_definition": "max over th5, th6 of DP residual sway / quintic residual sway, "
                            "on jaxdp's equations: ratio_* over every finite case, ok_ratio_* "
                            "over the ok cases; *_worst_case the index of the largest",
        "tolerance_deg": s.tolerance_deg,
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
        planned = ~np.isin(r["status"], (1, 2))  # a plan was made for the case
        good = planned & ~r["sim_diverged"] & np.all(np.isfinite(r["sim_ratio"]), axis=1)
        sw = np.max(r["sim_ratio"][good], axis=1) if good.any() else np.zeros(0)
        out.update(sim=s.evaluate, sim_diverged=int(r["sim_diverged"].sum()),
                   sim_ratio_median=pct(sw, 50), sim_ratio_p95=pct(sw, 95),
                   sim_ratio_max=float(sw.max()) if sw.size else None)
        if s.controller is not None:
            out["controller"] = {"kind": s.controller, "sensor_noise_deg": s.sensor_noise_deg,
                                 "latency_ticks": s.latency, "command": s.command,
                                 "plan_payload_kg": float(s.plan_params().m),
                                 "payload_range_kg": s.payload_range}
        if "sim_payload_estimate" in r and good.any():
            err = np.abs(r["sim_payload_estimate"][good] / r["payload_mass"][good] - 1.0)
            out["payload_estimate_error_p95"] = pct(err, 95)
        if "sim_shaped_ratio" in r:
            fits = good & np.all(np.isfinite(r["sim_shaped_ratio"]), axis=1)
            sh = np.max(r["sim_shaped_ratio"][fits], axis=1) if fits.any() else np.zeros(0)
            out.update(shaper=s.shaper, shaper_timing=s.shaper_timing, shaper_cases=int(sh.size),
                       sim_shaped_ratio_median=pct(sh, 50), sim_shaped_ratio_p95=pct(sh, 95))
    return out
