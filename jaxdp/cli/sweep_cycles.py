"""``jaxdp sweep --cycles N``: seeded random work-cycle moves over a site, planned as a batch
chunk by chunk and resumable (`jaxdp.cycle.random_cycles`, `jaxdp.cycle.plan_cycles`),
optionally executed in MuJoCo on the site: a per-case table (CSV and npz) and the summary.

The chunks are kept in ``--out DIR/cycle_chunks/`` with the sweep's record, ``meta.json``
(the settings and their hash, as the maneuver sweep's: `jaxdp.fleet.sweep`): the same command
on the same folder resumes an interrupted sweep, and other settings are refused."""

from __future__ import annotations

import csv
import io as text_io
import os

import numpy as np

from ..validation import SettingError
from . import args as cli_args
from .report import device_name, emit, files_line, limits_json, notice

__all__ = ["MANEUVER_ONLY", "CYCLE_ONLY", "SIZED_BY_KIND", "CHUNK_FOLDER", "CYCLE_CHUNK_SIZE",
           "run_cycles", "cycles_summary", "format_cycles_table", "COLUMNS", "SIM_COLUMNS"]

#: The sweep's flags that only random maneuvers (--n) use: refused with --cycles.
MANEUVER_ONLY = ("--method", "--passes", "--solver", "--dtype", "--tf-range",
                 "--sway-deg", "--sway-rate", "--payload", "--hinge", "--fused", "--check-dt",
                 "--plan-payload", "--samples", "--placement",
                 "--robust-form", "--shaper", "--shaper-timing", "--controller",
                 "--sensor-noise", "--latency", "--tolerance-deg")

#: The sweep's flags that only work cycles (--cycles) use: refused with --n.
CYCLE_ONLY = ("--site", "--clearance", "--waypoint-tol", "--path-tol")

#: Flags of both kinds whose default differs between them (noted when given).
SIZED_BY_KIND = ("--chunk-size",)

#: Cases a chunk of a --cycles sweep without --chunk-size.
CYCLE_CHUNK_SIZE = 8

#: The folder in --out that keeps the chunks and the sweep's record.
CHUNK_FOLDER = "cycle_chunks"

#: The columns of cycles.csv, one row per case.
COLUMNS = ("case", "ok", "reason", "pick_x_m", "pick_y_m", "pick_z_m", "drop_x_m", "drop_y_m",
           "drop_z_m", "tf_s", "min_clearance_m", "residual_sway_deg", "path_deviation",
           "waypoint_error", "collision_free", "feasible", "plan_seconds", "path_seconds",
           "seconds")

#: The columns --evaluate adds to cycles.csv: the plan executed in MuJoCo.
SIM_COLUMNS = ("sim_evaluated", "sim_contact_steps", "sim_collision_free",
               "sim_min_clearance_m", "sim_nearest", "sim_residual_sway_deg", "sim_diverged",
               "sim_seconds")


def check_flags(args) -> None:
    """Refuse flags of the other kind of sweep (`SettingError` naming them: exit code 2)."""
    given = list(dict.fromkeys(getattr(args, "given_flags", ())))
    if args.cycles is not None:
        wrong = [f for f in given if f in MANEUVER_ONLY]
        if wrong:
            raise SettingError(wrong[0], f"{', '.join(wrong)} {'is' if len(wrong) == 1 else 'are'}"
                               " for random maneuvers (--n), not for --cycles")
    else:
        wrong = [f for f in given if f in CYCLE_ONLY]
        if wrong:
            raise SettingError(wrong[0], f"{', '.join(wrong)} {'is' if len(wrong) == 1 else 'are'}"
                               " for work cycles (--cycles), not for --n")


def _evaluation(args) -> tuple[str | None, str | None]:
    """--evaluate and --command of a --cycles sweep: (simulator, command) or (None, None)."""
    from ..cycle.batch import SIMULATORS

    if args.evaluate is None:
        if args.command is not None:
            raise SettingError("--command", "--command is the 60 Hz command of --evaluate: give "
                               "--evaluate mujoco too")
        return None, None
    if args.evaluate not in SIMULATORS:
        raise SettingError("--evaluate", f"--evaluate with --cycles takes "
                           f"{' or '.join(SIMULATORS)}, got {args.evaluate}: each move runs "
                           "alone with its own duration, which MJX would compile again for")
    return args.evaluate, args.command or "servo-aware"


def _chunk_size(args) -> int:
    """--chunk-size of a --cycles sweep: an integer >= 1, `CYCLE_CHUNK_SIZE` when not given."""
    from ..validation import integer

    if "--chunk-size" not in getattr(args, "given_flags", ()):
        return CYCLE_CHUNK_SIZE
    if args.chunk_size == "auto":
        raise SettingError("--chunk-size", "--chunk-size with --cycles must be a number of "
                           "cases (the moves are planned one by one; 'auto' sizes a chunk to "
                           "the devices' memory)")
    return integer("chunk_size", args.chunk_size, 1)


def run_cycles(args) -> int:
    """The --cycles sweep: every flag checked, then the cases drawn, planned chunk by chunk
    into --out (resumed from the chunks there) and written."""
    from .._version import __version__
    from ..cycle.batch import _fingerprint, plan_cycles, random_cycles
    from ..cycle.move import _payload_range, _tolerance
    from ..cycle.path import PathConfig
    from ..fleet.sweep import _only_sweep_in, _read_meta, _refuse_other_settings, settings_hash
    from ..io import remove_temporaries, write_json_atomic
    from ..planning.planner import PlannerConfig
    from ..validation import integer, number
    from .cycle import _site
    from .resumable import run_resumable

    check_flags(args)
    n = integer("cycles", args.cycles, 1)
    seed = integer("seed", args.seed, 0)
    steps = integer("steps", args.steps, 2)
    number("clearance", args.clearance, at_least=0, unit="m")
    _payload_range(args.payload_range)
    waypoint_tol = _tolerance("waypoint_tol", args.waypoint_tol)  # named by its flag
    path_tol = _tolerance("path_tol", args.path_tol)
    evaluate, command = _evaluation(args)
    chunk = _chunk_size(args)
    out = cli_args.check_outputs(args, "sweep-cycles", args.out or os.path.join(
        "out", f"sweep_cycles_{n}_seed{seed}"))
    cli_args.set_precision("float64")
    cli_args.check_memory(PlannerConfig(steps=steps), "float64", cases_flag="--cycles")
    site, site_name = _site(args.site)
    path_config = PathConfig(seed=seed).validate()
    cases = random_cycles(n, seed, site, margin=path_config.margin, radii=path_config.radii)
    settings = {"cycles": n, "seed": seed, "site": site_name, "site_hash": _fingerprint(site),
                "steps": steps, "clearance_m": float(args.clearance),
                "payload_range_kg": (None if args.payload_range is None
                                     else [float(v) for v in args.payload_range]),
                "evaluate": evaluate, "command": command, "chunk_size": chunk}
    # recorded only when given: a sweep recorded without them resumes
    if waypoint_tol is not None:
        settings["waypoint_tol_m"] = waypoint_tol
    if path_tol is not None:
        settings["path_tol_m"] = path_tol
    meta = {"kind": "cycles", "settings": settings, "chunk": chunk, "n_chunks": -(-n // chunk),
            "jaxdp_version": __version__}
    meta["settings_hash"] = settings_hash(meta)
    chunks = os.path.join(out, CHUNK_FOLDER)
    notice(args, f"jaxdp sweep: {n} work cycles (seed {seed}) over the {site_name} site, N = "
           f"{steps}, {chunk} a chunk: the paths first, then the plans (compiling on the "
           f"first){', each executed in MuJoCo' if evaluate else ''}")

    def sweep():
        old = _read_meta(chunks)
        if old is not None:  # before any work: other settings are refused at once
            _refuse_other_settings(old, meta, chunks)
            notice(args, f"jaxdp sweep: resuming from {chunks} (the chunks there are verified "
                   "and kept)")
        os.makedirs(chunks, exist_ok=True)
        remove_temporaries(chunks, "meta.json")  # left by a process killed while writing
        with _only_sweep_in(chunks):
            if old is None:
                write_json_atomic(os.path.join(chunks, "meta.json"), meta)
            return plan_cycles(cases, site, payload_range=args.payload_range,
                               clearance=args.clearance, steps=steps, path_config=path_config,
                               waypoint_tol=waypoint_tol, path_tol=path_tol, evaluate=evaluate,
                               command=command or "servo-aware", chunk_size=chunk, folder=chunks,
                               progress_bar=not args.no_progress)

    batch, code = run_resumable(sweep, out)
    if code is not None:
        return code
    summary = cycles_summary(batch, {**settings, "waypoint_tol_m": waypoint_tol,
                                     "path_tol_m": path_tol}, args)
    summary["files"] = write_cycle_files(out, batch, summary)
    return emit(args, summary, format_cycles_table)


def cycles_summary(batch, settings: dict, args) -> dict:
    """The JSON summary of a --cycles sweep: `jaxdp.cycle.summarize_cycles` and the settings."""
    import jax

    from .._version import __version__
    from ..limits import SafetyBounds
    from ..model.params import CraneParams

    return {
        "command": "sweep",
        "kind": "cycles",
        **batch.summary,
        "settings": settings,
        "limits": limits_json(CraneParams(), SafetyBounds()),
        "device": device_name(),
        "x64": bool(jax.config.jax_enable_x64),
        "jax_version": jax.__version__,
        "jaxdp_version": __version__,
        "files": {},
    }


def _rows(batch):
    sim = batch.simulation
    for i in range(batch.ok.size):
        yield [i, int(batch.ok[i]), batch.reason[i], *batch.cases.pick[i], *batch.cases.drop[i],
               batch.tf[i], batch.min_clearance_m[i], batch.residual_sway_deg[i],
               batch.path_deviation[i], batch.waypoint_error[i], int(batch.collision_free[i]),
               int(batch.feasible[i]),
               batch.plan_seconds[i], batch.path_seconds[i],
               batch.seconds[i]] + ([] if sim is None else [
            int(sim.evaluated[i]), int(sim.contact_steps[i]), int(sim.collision_free[i]),
            sim.min_clearance_m[i], sim.nearest[i], sim.residual_sway_deg[i],
            int(sim.diverged[i]), sim.seconds[i]])


def write_cycle_files(outdir: str, batch, summary: dict) -> dict:
    """cycles.csv (`COLUMNS`, with --evaluate `SIM_COLUMNS`, one row per case) and cycles.npz
    (the same arrays, with detail: the whole reason), atomically (`jaxdp.io`); the paths by
    kind."""
    from .. import io

    os.makedirs(outdir, exist_ok=True)
    arrays = {k: np.asarray(getattr(batch, k)) for k in (
        "ok", "finite", "collision_free", "feasible", "min_clearance_m", "tf",
        "residual_sway_deg", "path_deviation", "waypoint_error", "plan_seconds", "path_seconds",
        "seconds",
        "reason", "detail")}
    if batch.simulation is not None:
        arrays.update({f"sim_{k}": np.asarray(v) for k, v in batch.simulation._asdict().items()})
    npz = io.write_npz_atomic(os.path.join(outdir, "cycles.npz"), pick=batch.cases.pick,
                              drop=batch.cases.drop, **arrays)
    text = text_io.StringIO()
    writer = csv.writer(text)
    writer.writerow(COLUMNS + (() if batch.simulation is None else SIM_COLUMNS))
    writer.writerows(_rows(batch))
    csv_path = io.write_text_atomic(os.path.join(outdir, "cycles.csv"), text.getvalue())
    return {"csv": csv_path, "npz": npz, "summary": os.path.join(outdir, "summary.json"),
            "chunks": os.path.join(outdir, CHUNK_FOLDER)}


def format_cycles_table(s: dict) -> str:
    """The human-readable summary of a --cycles sweep."""
    fmt = lambda v, spec: "-" if v is None else format(v, spec)
    st = s["settings"]
    reasons = ", ".join(f"{k}: {v}" for k, v in s["failure_reasons"].items() if v) or "none"
    lines = [
        f"jaxdp sweep: {s['n']} work cycles (seed {st['seed']}) over the {st['site']} site, "
        f"N = {st['steps']}, clearance {st['clearance_m']:g} m"
        + ("" if st.get("waypoint_tol_m") is None else f", via-points within "
           f"{st['waypoint_tol_m']:g} [rad, m]")
        + ("" if st.get("path_tol_m") is None else f", path-following within "
           f"{st['path_tol_m']:g} [rad, m]") + f", on {s['device']}",
        f"ok: {s['ok']} of {s['n']} (collision-free, feasible, within the limits, residual "
        f"sway <= {s['limits']['residual_sway_deg']:g} deg); failures: {s['failures']} "
        f"({reasons})" + (f", first cases {s['failed_cases'][:8]}" if s["failures"] else ""),
        f"  {'':<26}{'p50':>10}{'p95':>10}{'worst':>10}",
    ]
    for prefix, label in (("ok_", "ok cases"), ("all_", "every finite case")):
        lines.append(f"  {label}:")
        for key, name, spec in (("tf_s", "tf [s]", ".3g"),
                                ("min_clearance_m", "min clearance [m]", ".3g"),
                                ("residual_sway_deg", "residual sway [deg]", ".2g"),
                                ("path_deviation", "path deviation [rad, m]", ".3g"),
                                ("waypoint_error", "via-point error [rad, m]", ".3g")):
            if prefix + key not in s:  # via-point errors: only with --waypoint-tol
                continue
            v = s[prefix + key]
            lines.append(f"    {name:<24}" + "".join(f"{fmt(v[k], spec):>10}"
                                                       for k in ("p50", "p95", "worst")))
    if "sim_evaluated" in s:
        most = fmt(s["sim_contact_steps_worst"], "d")
        lines.append(
            f"in MuJoCo ({st['command']} 60 Hz command, the site as collision geometry): "
            f"{s['sim_evaluated']} run, {s['sim_collision_free']} collision-free, "
            f"{s['sim_contact_cases']} with a contact (at most {most} steps), "
            f"{s['sim_diverged']} diverged; ok and collision-free in MuJoCo: "
            f"{s['sim_ok_and_collision_free']}")
        for key, name, spec in (("sim_min_clearance_m", "min clearance [m]", ".3g"),
                                ("sim_residual_sway_deg", "residual sway [deg]", ".2g")):
            v = s[key]
            lines.append(f"    {name:<24}" + "".join(f"{fmt(v[k], spec):>10}"
                                                       for k in ("p50", "p95", "worst")))
    lines.append(f"time: {fmt(s['seconds_per_case'], '.3g')} s per case ({s['seconds']:.1f} s "
                 f"in all); plan {fmt(s['plan_seconds_first'], '.3g')} s for the first "
                 f"(compiling), {fmt(s['plan_seconds_after_first'], '.3g')} s after; path "
                 f"{fmt(s['path_seconds_mean'], '.3g')} s"
                 + (f"; MuJoCo {fmt(s['sim_seconds_per_case'], '.3g')} s a case"
                    if "sim_evaluated" in s else ""))
    c = s.get("chunks")
    if c and (c["kept_paths"] or c["kept_plans"]):
        lines.append(f"resumed: {c['kept_paths']} of {c['count']} chunks of paths and "
                     f"{c['kept_plans']} of plans read back ({c['size']} cases a chunk)")
    return "\n".join(lines + files_line(s))
