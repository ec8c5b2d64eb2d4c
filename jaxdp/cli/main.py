"""The ``jaxdp`` command: its parser and entry point (``jaxdp <command> ...`` or
``python -m jaxdp <command> ...``).

Commands, one module each: ``plan`` (`jaxdp.cli.plan`), ``evaluate`` (`jaxdp.cli.evaluate`),
``sweep`` (`jaxdp.cli.sweep`), ``tf-search`` (`jaxdp.cli.tf_search`) and ``cycle``
(`jaxdp.cli.cycle`); their shared options are `jaxdp.cli.args`, their output
`jaxdp.cli.report`.

Every command keeps JAX's compiled programs in a persistent cache (`enable_compile_cache`:
the user's cache folder, ``~/.cache/jaxdp/jax`` on Linux), so a second run with the same
settings loads them instead of compiling again; ``--no-compile-cache`` or the environment
variable ``JAXDP_NO_COMPILE_CACHE=1`` turns it off, ``JAXDP_CACHE_DIR`` moves it.

Exit codes: 0 success; 2 bad input (argparse errors, and values out of range, reported as
``jaxdp: error: <message>`` naming the flag, before any planning work); 1 a plan or
simulation that is not finite.
"""

from __future__ import annotations

import argparse
import os

from ..io import WriteError
from ..validation import SettingError
from . import cycle, evaluate, plan, sweep, tf_search
from .args import flag_for
from .report import EXIT_FAILED, EXIT_USAGE, error

__all__ = ["build_parser", "main", "enable_compile_cache", "compile_cache_dir"]

COMMANDS = (plan, evaluate, sweep, tf_search, cycle)


def build_parser() -> argparse.ArgumentParser:
    """The ``jaxdp`` argument parser, one subcommand per module of `COMMANDS`."""
    from .._version import __version__

    parser = argparse.ArgumentParser(
        prog="jaxdp",
        description="Dynamic-programming anti-sway trajectory planning for a forestry crane "
        "(Jebellat & Sharf), in JAX.",
    )
    parser.add_argument("--version", action="version", version=f"jaxdp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    for p in sub.choices.values():
        p.add_argument("--no-compile-cache", action="store_true",
                       help="do not keep compiled programs in the persistent cache "
                       "(default: kept in the user's cache folder, so that a second run "
                       "with the same settings starts at once; JAXDP_CACHE_DIR moves it)")
    return parser


def compile_cache_dir() -> str:
    """The persistent compilation cache's folder: $JAXDP_CACHE_DIR, else the user's cache
    folder for jaxdp (`platformdirs.user_cache_dir`) / "jax"."""
    if os.environ.get("JAXDP_CACHE_DIR"):
        return os.environ["JAXDP_CACHE_DIR"]
    import platformdirs

    return os.path.join(platformdirs.user_cache_dir("jaxdp"), "jax")


def enable_compile_cache(args) -> str | None:
    """Keep compiled programs in `compile_cache_dir()` (unless --no-compile-cache or
    JAXDP_NO_COMPILE_CACHE=1); returns the folder, or None when off. Call before any JAX
    computation."""
    if getattr(args, "no_compile_cache", False) or os.environ.get("JAXDP_NO_COMPILE_CACHE"):
        return None
    import jax

    folder = compile_cache_dir()
    jax.config.update("jax_compilation_cache_dir", folder)
    # every compiled program counts: the planner's pieces compile in 0.1-10 s each on a CPU
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder


def main(argv=None) -> int:
    """Run the command line; returns the exit code (0 ok, 1 plan failed, 2 bad input)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse: --help, --version (0) or a usage error (2)
        return e.code if isinstance(e.code, int) else EXIT_USAGE
    args.compile_cache = enable_compile_cache(args)
    try:
        return args.func(args)
    except SettingError as e:  # a setting out of its range, named by its flag
        error(e.renamed(flag_for(e.name)).message if not e.name.startswith("-") else e.message)
        return EXIT_USAGE
    except WriteError as e:  # a file that could not be written (a full disk): none half-written
        error(f"{e}; the files written before it are whole")
        return EXIT_FAILED
