"""The options the commands share, how they become library values, and the flag of a setting.

Every setting is checked once, by the library value it becomes (`PlannerConfig.validate`,
`validate_maneuver`, `SafetyBounds.validate`, ...), which raises a `SettingError` naming the
library's parameter; `flag_for` gives the flag a user typed for it, and `jaxdp.cli.main`
reports the error with that flag and exit code 2, before any planning work. The output paths
(`check_outputs`) and the memory the work needs (`check_memory`) are checked the same way,
before any work too.
"""

from __future__ import annotations

import argparse
import json
import math
import os

from ..validation import SettingError

__all__ = [
    "flag_for",
    "add_maneuver_arguments",
    "add_planner_arguments",
    "add_output_arguments",
    "add_bounds_arguments",
    "add_dtype_argument",
    "check_output_paths",
    "check_outputs",
    "check_memory",
    "plan_bytes_lower_bound",
    "add_force_argument",
    "OUTPUTS",
    "set_precision",
    "planner_config",
    "maneuver_from_args",
    "safety_bounds",
    "chunk_size_arg",
    "add_robust_arguments",
    "robust_samples",
    "add_shaper_arguments",
]

_DEG = math.pi / 180.0

#: Library settings whose flag is not "--" + the name with dashes.
_FLAGS = {
    "residual_sway_deg": "--threshold",
    "max_sway_deg": "--max-sway",
    "sway_rate_deg_s": "--sway-rate",
    "payload_kg": "--payload",
    "payload_mass": "--payload",
    "bandwidth_hz": "--bandwidth",
    "m": "--payload-range",
    "count": "--samples",
    "form": "--robust-form",
    "timing": "--shaper-timing",
    "noise_deg": "--sensor-noise",
    "noise_rate_deg_s": "--sensor-noise",
}

SOLVER_HELP = ("LQ solve per pass: riccati (the DP of eqs. 19-22; iLQR line search) or gramian "
               "(closed form, exact in float32); default riccati for iterated, gramian for "
               "lnt and lcsi")


def flag_for(name: str) -> str:
    """The command-line flag of the library setting `name` (``steps`` -> ``--steps``)."""
    return _FLAGS.get(name, "--" + name.replace("_", "-"))


def add_maneuver_arguments(p, *, several: bool = False) -> None:
    """--maneuver (one, or with `several` one or more of A B C) and the custom --q0, --qf,
    --sway0 of a single maneuver."""
    from ..model.maneuvers import MANEUVERS

    if several:
        which = p.add_mutually_exclusive_group(required=True)
        which.add_argument("--maneuver", nargs="+", type=str.upper, choices=tuple(MANEUVERS),
                           help="the paper's maneuvers (one or more of A B C)")
        which.add_argument("--n", type=int, help="number of seeded random maneuvers, >= 1 "
                           "(jaxdp.fleet.random_scenarios: random initial sway and payload)")
        return
    p.add_argument("--maneuver", required=True, type=str.upper, choices=tuple(MANEUVERS),
                   help="the paper's maneuver (Table II; C starts with Table III's sway)")
    p.add_argument("--tf", type=float, default=3.5, help="maneuver time [s], > 0 (default 3.5)")
    p.add_argument("--q0", metavar="TH1,TH2,TH3,D4", help="custom start joints (deg, deg, deg, m)")
    p.add_argument("--qf", metavar="TH1,TH2,TH3,D4", help="custom goal joints (deg, deg, deg, m)")
    p.add_argument("--sway0", metavar="TH5,TH5D,TH6,TH6D",
                   help="custom initial sway (deg, deg/s, deg, deg/s); |th5|, |th6| < 90 deg")


def add_planner_arguments(p, *, substeps: bool = True, effort: bool = True,
                          discretization: bool = True) -> None:
    """--method, --steps, --passes, --solver and, where the command has them, --penalty,
    --effort, --discretization and --substeps (the fields of `PlannerConfig`)."""
    from ..planning.linearize import DISCRETIZATIONS
    from ..planning.planner import EFFORTS, METHODS, SOLVERS, PlannerConfig

    defaults = PlannerConfig()
    p.add_argument("--method", default=defaults.method, choices=METHODS,
                   help="lnt: one DP pass about the quintic (paper); lcsi: passes about the "
                   "current states and inputs (paper); iterated: LNT repeated to convergence "
                   "(default)")
    if discretization:
        p.add_argument("--discretization", default=defaults.discretization,
                       choices=DISCRETIZATIONS,
                       help="linearized step model: Jacobian of the RK4 step (default) or Euler, "
                       "eq. 35")
    p.add_argument("--steps", type=int, default=defaults.steps,
                   help="DP steps N (h = tf / N), >= 2 (default %(default)s)")
    if effort:
        p.add_argument("--penalty", type=float, default=defaults.penalty,
                       help="terminal penalty p of eq. 27, > 0 (default %(default)g)")
        p.add_argument("--effort", default=defaults.effort, choices=EFFORTS,
                       help="effort term weighted by h (integral, default) or as printed in "
                       "eq. 27 (sum)")
    p.add_argument("--passes", type=int, default=None,
                   help="LCSI passes (default 4) or iterated's maximum iterations (default 8; 32 "
                   "for a robust plan, --payload-range), "
                   ">= 1")
    p.add_argument("--solver", default=None, choices=SOLVERS, help=SOLVER_HELP)
    if substeps:
        p.add_argument("--substeps", type=int, default=defaults.substeps,
                       help="RK4 substeps per step in the planner's rollouts, >= 1 (default "
                       "%(default)s)")


def add_dtype_argument(p) -> None:
    p.add_argument("--dtype", default="float64", choices=("float64", "float32"),
                   help="array precision (default float64: the CLI enables jax_enable_x64)")


def add_output_arguments(p, default_out: str, *, no_files: bool = True) -> None:
    """--out, --no-files (if the command can skip its files), --json, --quiet."""
    p.add_argument("--out", metavar="DIR", default=None,
                   help=f"folder for the files (default: {default_out}, relative to the current "
                   "folder)")
    if no_files:
        p.add_argument("--no-files", action="store_true",
                       help="write no files (except --json FILE)")
    p.add_argument("--json", metavar="FILE", default=None,
                   help="also write the JSON summary to FILE; '-' writes it to stdout (the table "
                   "then goes to stderr)")
    p.add_argument("--quiet", action="store_true", help="print no table")
    add_force_argument(p)


def add_bounds_arguments(p) -> None:
    """--threshold and --max-sway (the sway bounds of a feasible plan, `jaxdp.limits`)."""
    p.add_argument("--threshold", type=float, default=0.5, metavar="DEG",
                   help="residual-sway bound of a feasible plan: max |th5|, |th6| over "
                   "[tf, tf + 6 s] [deg], > 0 (default 0.5)")
    p.add_argument("--max-sway", type=float, default=None, metavar="DEG",
                   help="also bound |th5|, |th6| during the maneuver [deg], > 0 (default: no "
                   "bound)")


def add_robust_arguments(p) -> None:
    """--payload-range, --samples, --placement, --robust-form (`jaxdp.plan_robust`)."""
    from ..planning.robust import FORMS, PLACEMENTS

    g = p.add_argument_group("robust planning (one plan for a range of payloads)")
    g.add_argument("--payload-range", nargs=2, type=float, metavar=("LO", "HI"), default=None,
                   help="plan for every payload mass in [LO, HI] kg (0 < LO <= HI) instead of "
                   "the model's 495 kg, and judge the plan across the range")
    g.add_argument("--samples", type=int, default=5,
                   help="payload samples of the robust plan, 1-16 (default 5)")
    g.add_argument("--placement", default="gauss", choices=PLACEMENTS,
                   help="where the samples lie: gauss (Gauss-Legendre nodes and weights, "
                   "default), lobatto (the ends included) or uniform")
    g.add_argument("--robust-form", default="samples", choices=FORMS,
                   help="samples (one copy of the crane per sample, default) or sensitivity "
                   "(the crane at the samples' mean and the derivative of its state in m)")


def add_limits_arguments(p) -> None:
    """--within-limits, --balance (`jaxdp.planning.constrained`, `jaxdp.search.balance`)."""
    g = p.add_argument_group("planning within the actuator limits")
    g.add_argument("--within-limits", action="store_true",
                   help="plan with the joint accelerations and rates held within the crane's "
                   "limits and the joints within their ranges (augmented Lagrangian); with "
                   "--payload-range one plan for every payload, its samples balanced toward "
                   "the worst served")
    g.add_argument("--balance", type=int, default=None, metavar="ROUNDS",
                   help="with --within-limits and --payload-range: reweightings of the "
                   "samples by what the plan leaves on each (default 1; 0: the quadrature's "
                   "weights)")


def check_limits_arguments(args) -> int | None:
    """--within-limits and --balance checked before any work: the rounds of balancing for a
    plan within the limits (1 unless given), or None without --within-limits."""
    if args.balance is not None:
        if not args.within_limits:
            raise SettingError("--balance", "--balance needs --within-limits")
        if args.payload_range is None:
            raise SettingError("--balance", "--balance needs --payload-range (it reweights "
                               "the payload samples)")
        if args.balance < 0:
            raise SettingError("--balance",
                               f"--balance must be an integer >= 0, got {args.balance}")
    if not args.within_limits:
        return None
    if args.payload_range is not None and args.robust_form != "samples":
        raise SettingError("--robust-form", "--within-limits plans the samples form; "
                           f"--robust-form {args.robust_form} is not supported with it")
    return 1 if args.balance is None else args.balance


def add_shaper_arguments(p) -> None:
    """--shaper, --shaper-timing (the input-shaping baseline, `jaxdp.planning.shaping`)."""
    from ..planning.shaping import SHAPERS, TIMINGS

    g = p.add_argument_group("input-shaping baseline")
    g.add_argument("--shaper", default=None, choices=SHAPERS,
                   help="also judge the quintic shaped by a two-mode shaper (zv, zvd, ei), "
                   "designed on the sway modes at the goal for the model's payload (the middle "
                   "of --payload-range if given)")
    g.add_argument("--shaper-timing", default="extended", choices=TIMINGS,
                   help="extended (the quintic's tf plus the shaper's length, default) or "
                   "same-tf (the quintic shortened so that the shaped motion takes tf)")


#: The most payload samples `--samples` accepts (each one a copy of the crane in the LQ pass).
MAX_SAMPLES = 16


def robust_samples(args, params):
    """`ParameterSamples` of --payload-range, --samples and --placement, or None without a
    range (validated: `jaxdp.parameter_range` names the setting)."""
    bounds = getattr(args, "payload_range", None)
    if bounds is None:
        return None
    from .. import validation
    from ..planning.robust import parameter_range

    validation.integer("count", args.samples, 1)
    if args.samples > MAX_SAMPLES:
        raise SettingError("--samples", f"--samples must be at most {MAX_SAMPLES}, got "
                           f"{args.samples}")
    if args.robust_form == "sensitivity" and bounds[0] == bounds[1]:
        raise SettingError("--robust-form", "--robust-form sensitivity needs a payload range "
                           "with LO < HI")
    return parameter_range(params, count=args.samples, placement=args.placement, m=bounds)


def chunk_size_arg(value: str):
    """--chunk-size: an integer or 'auto' (argparse names the flag on a bad value)."""
    if value == "auto":
        return value
    try:
        return int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1 or 'auto', got {value!r}")


def check_output_paths(args) -> None:
    """--out must be a folder (or absent) and --json a file name or '-' (the checks of
    `check_outputs` that need no command)."""
    out, js = getattr(args, "out", None), getattr(args, "json", None)
    if out is not None:
        _check_folder("--out", out)
    if js is not None and js != "-":
        _check_file("--json", js)


#: The files each command writes in its output folder (globs).
OUTPUTS = {
    "plan": ("trajectory.npz", "trajectory.csv", "sway_joints.png", "summary.json"),
    "evaluate": ("command*.csv", "simulation.npz", "simulation.csv", "sway_joints.png",
                 "summary.json"),
    "sweep": ("meta.json", "chunks", "results.npz", "summary.json", "histograms.png"),
    "tf-search": ("results.npz", "search_progress.png", "tf_min_vs_distance.png",
                  "summary.json"),
    "cycle": ("cycle.npz", "cycle.csv", "cycle_3d.png", "summary.json"),
    "sweep-cycles": ("cycle_chunks", "cycles.npz", "cycles.csv", "summary.json"),
}

#: The files only one command writes, the first it writes: they tell whose a folder is.
_MARKS = {
    "plan": ("trajectory.npz", "trajectory.csv"),
    "evaluate": ("command.csv", "simulation.npz", "simulation.csv"),
    "sweep": ("meta.json", "chunks"),
    "tf-search": ("search_progress.png", "tf_min_vs_distance.png"),
    "cycle": ("cycle.npz", "cycle.csv", "cycle_3d.png"),
    "sweep-cycles": ("cycle_chunks", "cycles.npz", "cycles.csv"),
}


def add_force_argument(p) -> None:
    """--force: write into an --out folder that holds another command's outputs."""
    p.add_argument("--force", action="store_true",
                   help="write into --out even if it holds another jaxdp command's outputs "
                   "(refused otherwise; files of the same names are replaced)")


def _writable(path: str) -> bool:
    return os.access(path, os.W_OK | os.X_OK)


def _check_folder(flag: str, path: str, subject: str | None = None) -> None:
    """`path` is a writable folder, or can be created as one (its nearest existing ancestor is
    a writable folder); `subject` names it in the message (default the flag and the path)."""
    subject = subject or f"{flag} {path}"
    if os.path.exists(path):
        if not os.path.isdir(path):
            raise SettingError(flag, f"{subject} is a file, not a folder")
        if not _writable(path):
            raise SettingError(flag, f"{subject} is not writable (its permissions, or a "
                               "read-only file system)")
        return
    if os.path.lexists(path):
        raise SettingError(flag, f"{subject} is a broken symlink")
    up = os.path.dirname(os.path.abspath(path))
    while not os.path.exists(up):
        up = os.path.dirname(up)
    if not os.path.isdir(up):
        raise SettingError(flag, f"{subject} cannot be created: {up} is a file, not a folder")
    if not _writable(up):
        raise SettingError(flag, f"{subject} cannot be created: {up} is not writable")


def _check_file(flag: str, path: str) -> None:
    """`path` names a file that can be written (replaced): not a folder, and its folder
    writable or creatable."""
    if os.path.isdir(path):
        raise SettingError(flag, f"{flag} must be a file name or '-', got the folder {path}")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise SettingError(flag, f"{flag} {path} is not writable")
    folder = os.path.dirname(os.path.abspath(path))
    _check_folder(flag, folder, f"{flag} {path}: its folder {os.path.dirname(path) or '.'}")


def folder_owners(folder: str) -> set[str]:
    """The commands whose outputs `folder` holds (by the files only one command writes;
    "unknown" for a summary.json or figure none can be told from)."""
    names = set(os.listdir(folder))
    owners = {cmd for cmd, marks in _MARKS.items() if names & set(marks)}
    if owners:
        return owners
    if "results.npz" in names:  # a sweep writes meta.json before it
        return {"tf-search"}
    if "summary.json" in names:
        try:
            with open(os.path.join(folder, "summary.json")) as f:
                command = json.load(f).get("command")
        except (OSError, ValueError, AttributeError):
            command = None
        return {command if command in OUTPUTS else "unknown"}
    if names & {"sway_joints.png", "histograms.png"}:
        return {"unknown"}
    return set()


def _matching(folder: str, globs) -> list[str]:
    import fnmatch

    return sorted(n for n in os.listdir(folder) if any(fnmatch.fnmatchcase(n, g) for g in globs))


def check_outputs(args, command: str, outdir: str | None) -> str | None:
    """Check where `command` will write, before any work (`SettingError` naming the flag:
    exit code 2): `outdir` (--out or the command's default; None or --no-files: no folder)
    must be a writable folder or creatable as one, and must not hold another command's outputs
    (unless --force); --json FILE must be a writable file name. Temporary files left in
    `outdir` by a killed run of the command are removed. Returns the folder (None without)."""
    from .. import io

    if getattr(args, "no_files", False):
        outdir = None
    check_output_paths(args)
    if outdir is None:
        return None
    _check_folder("--out", outdir)
    if os.path.isdir(outdir):
        if not getattr(args, "force", False):
            others = folder_owners(outdir) - {command}
            ours = _matching(outdir, OUTPUTS[command])
            named = sorted(others - {"unknown"})
            if named or (others and ours):
                files = _matching(outdir, [g for c in named for g in _MARKS[c]]) or ours
                whose = (f"the outputs of jaxdp {' and '.join(named)}" if named else
                         "files that jaxdp " + command + " did not write")
                raise SettingError("--out", f"--out {outdir} holds {whose} ({', '.join(files)}):"
                                   f" use another --out, or --force to write into it anyway")
        io.remove_temporaries(outdir, OUTPUTS[command])
    return outdir


#: Memory one plan takes a DP step, in floats of its dtype, at least: the LQ pass's matrices
#: and the rollouts (XLA's account of the jitted planner, float64 and float32 alike: RK4
#: 1090-1280 floats a step for lnt, lcsi and iterated, Euler 570-665, --fused 186). Lower
#: bounds: work refused by `check_memory` cannot fit.
PLAN_FLOATS_PER_STEP = {"rk4": 1000, "rk4-structured": 1000, "euler": 500}
FUSED_FLOATS_PER_STEP = 150
#: Host memory a case of a sweep or search takes at least [bytes]: its scenario, its results
#: and their copies when the chunks are joined.
HOST_BYTES_PER_CASE = 400


def _size(b: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if b >= scale:
            return f"{b / scale:.3g} {unit}"
    return f"{b:.0f} B"


def plan_bytes_lower_bound(config, dtype: str) -> tuple[int, int]:
    """(bytes a DP step, bytes a plan) that one plan of `config` takes at least in `dtype`
    (`PLAN_FLOATS_PER_STEP`, `FUSED_FLOATS_PER_STEP`)."""
    if getattr(config, "fused", False):
        floats = FUSED_FLOATS_PER_STEP
    else:
        floats = PLAN_FLOATS_PER_STEP.get(getattr(config, "discretization", "rk4"),
                                          min(PLAN_FLOATS_PER_STEP.values()))
    per_step = floats * (8 if dtype == "float64" else 4)
    return per_step, per_step * int(config.steps)


def check_memory(config, dtype: str, *, cases: int = 1, chunk=1,
                 chunk_flag: str = "--chunk-size", cases_flag: str = "--n") -> None:
    """Refuse, before any work, what cannot fit memory (`SettingError` naming the flag: exit
    code 2): one plan of `config` (`plan_bytes_lower_bound`),
    a chunk of `chunk` plans over the local devices (an int, or "auto": sized to the memory),
    and `cases` cases on the host (`HOST_BYTES_PER_CASE` each). The estimates are lower
    bounds, so nothing that fits is refused."""
    import jax

    from ..batching import free_memory_bytes, host_memory_bytes

    devices = jax.local_devices()
    free = min(free_memory_bytes(d) for d in devices)
    where = f"{devices[0].platform}" + (f" ({len(devices)} devices)" if len(devices) > 1 else "")
    per_step, per_plan = plan_bytes_lower_bound(config, dtype)
    if per_plan > free:
        raise SettingError("--steps", f"--steps {config.steps} needs at least {_size(per_plan)}"
                           f" of memory for one plan ({_size(per_step)} a step in {dtype}), and "
                           f"{_size(free)} are free on the {where}: use fewer --steps")
    if chunk != "auto":
        per_device = -(-min(int(chunk), int(cases)) // len(devices))
        if per_plan * per_device > free:
            raise SettingError(chunk_flag, f"{chunk_flag} {chunk} at --steps {config.steps} "
                               f"needs at least {_size(per_plan * per_device)} a device "
                               f"({per_device} plans of {_size(per_plan)}), and {_size(free)} "
                               f"are free on the {where}: use a smaller {chunk_flag}"
                               + (" or 'auto'" if chunk_flag == "--chunk-size" else ""))
    host = HOST_BYTES_PER_CASE * int(cases)
    avail = host_memory_bytes()
    if host > avail:
        raise SettingError(cases_flag, f"{cases_flag} {cases} needs at least {_size(host)} of "
                           f"host memory for the cases and their results, and {_size(avail)} are"
                           " available: run fewer cases at a time")


def set_precision(dtype: str):
    """Enable float64 for "float64" (before this command makes any array); the jnp dtype."""
    import jax

    if dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    return jnp.float64 if dtype == "float64" else jnp.float32


def planner_config(args, **fields):
    """The validated `PlannerConfig` of the planner options (and `fields`)."""
    from ..planning.planner import PlannerConfig

    options = {k: getattr(args, k) for k in PlannerConfig._fields if hasattr(args, k)}
    config = PlannerConfig(**{**options, **fields})
    if getattr(args, "payload_range", None) is not None:  # a robust plan's defaults
        from ..planning.robust import robust_config

        return robust_config(config)
    return config.validate()


def _vector(text: str, flag: str, units: str) -> list[float]:
    """Parse 'a,b,c,d' for `flag`, naming the flag in errors."""
    message = f"{flag} must be 4 comma-separated numbers ({units}), got {text!r}"
    parts = [s.strip() for s in text.split(",")]
    if len(parts) != 4 or not all(parts):
        raise SettingError(flag, message)
    try:
        values = [float(s) for s in parts]
    except ValueError:
        raise SettingError(flag, message) from None
    if not all(math.isfinite(v) for v in values):
        raise SettingError(flag, f"{flag} must be finite (no NaN or inf), got {text!r}")
    return values


def maneuver_from_args(args, params, dtype):
    """(name, Maneuver of `dtype` arrays in SI units, custom field names) from --maneuver,
    --tf, --q0, --qf, --sway0, validated against the crane (`validate_maneuver`) first.
    Call `set_precision` before."""
    import jax.numpy as jnp
    import numpy as np

    from ..model.maneuvers import Maneuver, maneuver, validate_maneuver

    base = maneuver(args.maneuver, dtype=dtype)
    fields = {k: np.asarray(v, float) for k, v in base._asdict().items()}
    fields["tf"] = np.asarray(args.tf, float)
    custom = []
    for flag in ("q0", "qf"):
        text = getattr(args, flag)
        if text is not None:
            deg_m = _vector(text, f"--{flag}", "th1,th2,th3 in deg, d4 in m")
            fields[flag] = np.array([v * _DEG for v in deg_m[:3]] + [deg_m[3]])
            custom.append(flag)
    if args.sway0 is not None:
        units = "th5 in deg, th5_dot in deg/s, th6 in deg, th6_dot in deg/s"
        fields["sway0"] = np.array(_vector(args.sway0, "--sway0", units)) * _DEG
        custom.append("sway0")
    m = Maneuver(**fields)
    validate_maneuver(m, params)
    return args.maneuver, Maneuver(*(jnp.asarray(v, dtype) for v in m)), sorted(custom)


def safety_bounds(args):
    """The validated `SafetyBounds` of --threshold and --max-sway (defaults if absent)."""
    from ..limits import SafetyBounds

    threshold = getattr(args, "threshold", 0.5)
    max_sway = getattr(args, "max_sway", None)
    return SafetyBounds(residual_sway_deg=threshold, max_sway_deg=max_sway).validate()
