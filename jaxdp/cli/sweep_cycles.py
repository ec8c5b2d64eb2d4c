"""``jaxdp sweep --cycles N``: seeded random work-cycle moves over a site, planned as a batch
(`jaxdp.cycle.random_cycles`, `jaxdp.cycle.plan_cycles`): a per-case table (CSV and npz) and
the summary."""

from __future__ import annotations

import csv
import io as text_io
import os
import sys

import numpy as np

from ..validation import SettingError
from . import args as cli_args
from .report import device_name, emit, files_line, limits_json, notice

__all__ = ["MANEUVER_ONLY", "CYCLE_ONLY", "run_cycles", "cycles_summary", "format_cycles_table",
           "COLUMNS"]

#: The sweep's flags that only random maneuvers (--n) use: refused with --cycles.
MANEUVER_ONLY = ("--method", "--passes", "--solver", "--dtype", "--chunk-size", "--tf-range",
                 "--sway-deg", "--sway-rate", "--payload", "--hinge", "--fused", "--check-dt",
                 "--evaluate", "--command", "--plan-payload", "--samples", "--placement",
                 "--robust-form", "--shaper", "--shaper-timing", "--controller",
                 "--sensor-noise", "--latency", "--tolerance-deg")

#: The sweep's flags that only work cycles (--cycles) use: refused with --n.
CYCLE_ONLY = ("--site", "--clearance")

#: The columns of cycles.csv, one row per case.
COLUMNS = ("case", "ok", "reason", "pick_x_m", "pick_y_m", "pick_z_m", "drop_x_m", "drop_y_m",
           "drop_z_m", "tf_s", "min_clearance_m", "residual_sway_deg", "collision_free",
           "feasible", "plan_seconds", "path_seconds", "seconds")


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


def run_cycles(args) -> int:
    """The --cycles sweep: every flag checked, then the cases drawn, planned and written."""
    from ..cycle.batch import plan_cycles, random_cycles
    from ..cycle.path import PathConfig
    from ..planning.planner import PlannerConfig
    from ..validation import integer
    from .cycle import _site

    check_flags(args)
    from ..cycle.move import _payload_range
    from ..validation import number

    n = integer("cycles", args.cycles, 1)
    seed = integer("seed", args.seed, 0)
    steps = integer("steps", args.steps, 2)
    number("clearance", args.clearance, at_least=0, unit="m")
    _payload_range(args.payload_range)
    out = cli_args.check_outputs(args, "sweep-cycles", args.out or os.path.join(
        "out", f"sweep_cycles_{n}_seed{seed}"))
    cli_args.set_precision("float64")
    cli_args.check_memory(PlannerConfig(steps=steps), "float64", cases_flag="--cycles")
    site, site_name = _site(args.site)
    path_config = PathConfig(seed=seed).validate()
    cases = random_cycles(n, seed, site, margin=path_config.margin, radii=path_config.radii)
    notice(args, f"jaxdp sweep: {n} work cycles (seed {seed}) over the {site_name} site, N = "
           f"{steps}: the paths first, then the plans (compiling on the first)")

    def progress(done, total, text):
        if not args.no_progress:
            stage = "path" if done <= total // 2 else "plan"
            print(f"jaxdp sweep: {stage} {done if stage == 'path' else done - total // 2}/"
                  f"{total // 2} {text}", file=sys.stderr, flush=True)

    batch = plan_cycles(cases, site, payload_range=args.payload_range,
                        clearance=args.clearance, steps=steps, path_config=path_config,
                        progress=progress)
    summary = cycles_summary(batch, site_name, seed, steps, args)
    if out is not None:
        summary["files"] = write_cycle_files(out, batch, summary)
    return emit(args, summary, format_cycles_table)


def cycles_summary(batch, site_name: str, seed: int, steps: int, args) -> dict:
    """The JSON summary of a --cycles sweep: `jaxdp.cycle.summarize_cycles` and the settings."""
    import jax

    from .._version import __version__
    from ..limits import SafetyBounds
    from ..model.params import CraneParams

    return {
        "command": "sweep",
        "kind": "cycles",
        **batch.summary,
        "settings": {"cycles": int(batch.ok.size), "seed": seed, "site": site_name,
                     "steps": steps, "clearance_m": float(args.clearance),
                     "payload_range_kg": (None if args.payload_range is None
                                          else [float(v) for v in args.payload_range])},
        "limits": limits_json(CraneParams(), SafetyBounds()),
        "device": device_name(),
        "x64": bool(jax.config.jax_enable_x64),
        "jax_version": jax.__version__,
        "jaxdp_version": __version__,
        "files": {},
    }


def _rows(batch):
    for i in range(batch.ok.size):
        yield [i, int(batch.ok[i]), batch.reason[i], *batch.cases.pick[i], *batch.cases.drop[i],
               batch.tf[i], batch.min_clearance_m[i], batch.residual_sway_deg[i],
               int(batch.collision_free[i]), int(batch.feasible[i]), batch.plan_seconds[i],
               batch.path_seconds[i], batch.seconds[i]]


def write_cycle_files(outdir: str, batch, summary: dict) -> dict:
    """cycles.csv (`COLUMNS`, one row per case) and cycles.npz (the same arrays, with detail:
    the whole reason), atomically (`jaxdp.io`); the paths by kind."""
    from .. import io

    os.makedirs(outdir, exist_ok=True)
    arrays = {k: np.asarray(getattr(batch, k)) for k in (
        "ok", "finite", "collision_free", "feasible", "min_clearance_m", "tf",
        "residual_sway_deg", "plan_seconds", "path_seconds", "seconds", "reason", "detail")}
    npz = io.write_npz_atomic(os.path.join(outdir, "cycles.npz"), pick=batch.cases.pick,
                              drop=batch.cases.drop, **arrays)
    text = text_io.StringIO()
    writer = csv.writer(text)
    writer.writerow(COLUMNS)
    writer.writerows(_rows(batch))
    csv_path = io.write_text_atomic(os.path.join(outdir, "cycles.csv"), text.getvalue())
    return {"csv": csv_path, "npz": npz, "summary": os.path.join(outdir, "summary.json")}


def format_cycles_table(s: dict) -> str:
    """The human-readable summary of a --cycles sweep."""
    fmt = lambda v, spec: "-" if v is None else format(v, spec)
    st = s["settings"]
    reasons = ", ".join(f"{k}: {v}" for k, v in s["failure_reasons"].items() if v) or "none"
    lines = [
        f"jaxdp sweep: {s['n']} work cycles (seed {st['seed']}) over the {st['site']} site, "
        f"N = {st['steps']}, clearance {st['clearance_m']:g} m, on {s['device']}",
        f"ok: {s['ok']} of {s['n']} (collision-free, feasible, within the limits, residual "
        f"sway <= {s['limits']['residual_sway_deg']:g} deg); failures: {s['failures']} "
        f"({reasons})" + (f", first cases {s['failed_cases'][:8]}" if s["failures"] else ""),
        f"  {'':<26}{'p50':>10}{'p95':>10}{'worst':>10}",
    ]
    for prefix, label in (("ok_", "ok cases"), ("all_", "every finite case")):
        lines.append(f"  {label}:")
        for key, name, spec in (("tf_s", "tf [s]", ".3g"),
                                ("min_clearance_m", "min clearance [m]", ".3g"),
                                ("residual_sway_deg", "residual sway [deg]", ".2g")):
            v = s[prefix + key]
            lines.append(f"    {name:<24}" + "".join(f"{fmt(v[k], spec):>10}"
                                                       for k in ("p50", "p95", "worst")))
    lines.append(f"time: {fmt(s['seconds_per_case'], '.3g')} s per case ({s['seconds']:.1f} s "
                 f"in all); plan {fmt(s['plan_seconds_first'], '.3g')} s for the first "
                 f"(compiling), {fmt(s['plan_seconds_after_first'], '.3g')} s after; path "
                 f"{fmt(s['path_seconds_mean'], '.3g')} s")
    return "\n".join(lines + files_line(s))
