"""What the commands print and write: the JSON summary, the tables, the verdict, the error line.

Exit codes, the same for every command: `EXIT_OK` 0, every result ok (`jaxdp.limits`: finite,
within the actuator limits and the joint ranges, and the sway and goal tolerances);
`EXIT_FAILED` 1, a plan or simulation that is not finite; `EXIT_USAGE` 2, bad input (argparse
errors and values out of range, reported as ``jaxdp: error: <message>`` naming the flag,
before any work);
`EXIT_NOT_OK` 3, the results are finite and written, but one is not ok (the summary's
``verdict`` says which tolerance or limit it misses).
"""

from __future__ import annotations

import math
import os
import sys

from .. import io, units

__all__ = ["EXIT_OK", "EXIT_FAILED", "EXIT_USAGE", "EXIT_NOT_OK", "PlanFailed", "verdict_json",
           "verdict_line", "optimizer_line", "error", "notice", "emit", "row",
           "finite_or_none", "device_name", "limits_json", "files_line"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_NOT_OK = 0, 1, 2, 3


class PlanFailed(RuntimeError):
    """The plan or its evaluation is not finite (exit code 1)."""


def verdict_json(plan, constraints, ok: bool, joint_range=None, params=None) -> dict:
    """The verdict of one plan, each part on its own: finite, converged (the optimizer met its
    tolerance), feasible (actuator limits and, with `joint_range`, the joint ranges),
    within_joint_ranges (with `joint_range` only), residual_sway_ok and terminal_error_ok (the
    tolerances), ok (all of them but converged: a plan whose loop stopped early but meets
    the tolerances is ok), and `reasons`, the constraints it misses (`CONSTRAINT_NAMES`), then
    the joints past their ranges (`jaxdp.limits.joint_range_reasons`).

    Args:
      plan: the plan (its finite, valid and converged flags).
      constraints: its `LimitReport.constraints`, shape (13,).
      ok: its `LimitReport.ok` (the 13 constraints and the joint ranges).
      joint_range: its `jaxdp.limits.joint_range_use` against the ranges of `params`, shape
        (4,); None: the joint ranges are not judged.
      params: the crane of `joint_range`.
    """
    import numpy as np

    from ..limits import (
        ACTUATORS,
        CONSTRAINT_NAMES,
        RESIDUAL_SWAY,
        SWAY,
        TERMINAL,
        joint_range_reasons,
    )

    g = np.asarray(constraints, float)
    met = lambda group: bool(np.all(g[group] <= 0))
    ranges = () if joint_range is None else joint_range_reasons(joint_range, params)
    within = {} if joint_range is None else {"within_joint_ranges": not ranges}
    return {
        "ok": bool(ok) and not ranges,
        "finite": bool(plan.finite) and bool(np.all(np.isfinite(g))),
        "valid": bool(plan.valid),
        "converged": bool(plan.converged),
        "feasible": met(ACTUATORS) and not ranges,
        **within,
        "residual_sway_ok": met(RESIDUAL_SWAY),
        "sway_ok": met(SWAY),
        "terminal_error_ok": met(TERMINAL),
        "reasons": [n for n, v in zip(CONSTRAINT_NAMES, g) if not v <= 0] + list(ranges),
    }


def verdict_line(v: dict) -> str:
    """"verdict: ok" or "verdict: NOT ok (<the constraints missed>)"."""
    if v["ok"]:
        return "verdict: ok (finite, within the limits and the tolerances)"
    return "verdict: NOT ok (" + ", ".join(v["reasons"] or ["not finite"]) + ")"


def optimizer_line(s: dict) -> str:
    """How the optimizer ended, from a plan summary: passes and whether it converged."""
    n, method = s["iterations"], s["method"]
    if method == "lnt":
        return "1 LNT pass (one LQ solve)"
    if method == "lcsi":
        state = ("converged" if s["converged"] else
                 "NOT converged: the cost still changes between passes")
        return f"{n} LCSI pass{'es' if n != 1 else ''}, {state}"
    if s["converged"]:
        state = "converged"
    elif n < s["passes"]:
        state = "NOT converged: no step lowered the cost (stalled)"
    else:
        state = "NOT converged: out of passes (raise --passes)"
    return f"{n} iteration{'s' if n != 1 else ''}, {state}"


def error(message: str) -> None:
    """``jaxdp: error: <message>`` on stderr."""
    print(f"jaxdp: error: {message}", file=sys.stderr)


def notice(args, message: str) -> None:
    """One progress line on stderr (nothing with --quiet), e.g. before a long compilation."""
    if getattr(args, "quiet", False):
        return
    cache = getattr(args, "compile_cache", None)
    tail = f" (compiled programs are kept in {cache})" if cache else ""
    print(f"{message}{tail} ...", file=sys.stderr, flush=True)


def finite_or_none(v):
    """`v` if it is a finite number, else None (JSON null)."""
    return v if math.isfinite(v) else None


def device_name() -> str:
    """The first JAX device, as "cpu" or "gpu (NVIDIA H100 80GB HBM3)"."""
    import jax

    dev = jax.devices()[0]
    return dev.platform if dev.device_kind == dev.platform else (
        f"{dev.platform} ({dev.device_kind})")


def limits_json(params, bounds) -> dict:
    """The actuator limits and the safety bounds of a feasibility verdict, units in the keys."""
    import numpy as np

    return {
        "velocity_limit": units.joint_dict(params.velocity_limit, "rate"),
        "acceleration_limit": units.joint_dict(params.acceleration_limit, "acceleration"),
        "residual_sway_deg": bounds.residual_sway_deg,
        "max_sway_deg": bounds.max_sway_deg,
        "terminal_tol": units.joint_dict(np.full(4, bounds.terminal_tol), "position"),
    }


def row(label: str, q, d, ratio: bool, fmt="{:>12.4g}", width: int = 33) -> str:
    """One table row: a label, the quintic's and the DP plan's values and, if `ratio`, d / q."""
    cells = [fmt.format(q), fmt.format(d)]
    if ratio:
        cells.append(fmt.format(d / q) if q > 0 else f"{'-':>12}")
    else:
        cells.append(f"{'':>12}")
    return f"{label:<{width}}" + " ".join(cells)


def files_line(summary: dict) -> list[str]:
    """["wrote: a, b, ..."] for the files of a summary, or []."""
    files = [v for v in summary.get("files", {}).values() if v and v != "-"]
    return ["wrote: " + ", ".join(files)] if files else []


def emit(args, summary: dict, table, write_summary_file: bool = True) -> int:
    """Write the JSON summary (its file in the output folder, --json) and print the table;
    returns EXIT_OK. With --json - the JSON is the only thing on stdout."""
    import json

    if args.json is not None:
        summary["files"]["json"] = args.json
    text = json.dumps(summary, indent=2) + "\n"
    if write_summary_file and "summary" in summary["files"]:
        io.write_text_atomic(summary["files"]["summary"], text)
    if args.json is not None and args.json != "-":
        folder = os.path.dirname(args.json)
        if folder:
            os.makedirs(folder, exist_ok=True)
        io.write_text_atomic(args.json, text)
    if not args.quiet:
        stream = sys.stderr if args.json == "-" else sys.stdout
        print(table(summary), file=stream)
    if args.json == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
    return EXIT_OK
