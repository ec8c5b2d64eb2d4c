"""Running a resumable sweep from the command line: SIGTERM stopped as Ctrl-C is, and the exit
codes of a sweep refused, interrupted or terminated (both kinds of ``jaxdp sweep``)."""

from __future__ import annotations

import contextlib

from .report import EXIT_USAGE, error

__all__ = ["EXIT_INTERRUPTED", "EXIT_TERMINATED", "run_resumable"]

#: The exit codes of a sweep interrupted by Ctrl-C (SIGINT) or terminated (SIGTERM, as `kill`,
#: `timeout` and batch schedulers stop a job): 128 + the signal, as shells report them.
EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised as Ctrl-C is, so that the sweep stops the same way (its temporary file
    removed, its finished chunks kept)."""


@contextlib.contextmanager
def _terminate_as_interrupt():
    """SIGTERM raises `_Terminated` in the main thread while the block runs."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminated(signum, frame):
        raise _Terminated()

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_resumable(work, out: str):
    """work() with SIGTERM raised as Ctrl-C is: (its result, None), or (None, the exit code)
    where the folder holds another sweep (`jaxdp.fleet.SweepMismatch`: 2, its message
    printed) or the sweep was interrupted (130) or terminated (143), its finished chunks kept
    in `out`."""
    from ..fleet.sweep import SweepMismatch

    try:
        with _terminate_as_interrupt():
            return work(), None
    except SweepMismatch as e:
        error(str(e))
        return None, EXIT_USAGE
    except KeyboardInterrupt as e:
        how = "terminated" if isinstance(e, _Terminated) else "interrupted"
        error(f"{how}: the chunks finished are kept in {out}; run the same command again to "
              "resume")
        return None, EXIT_TERMINATED if isinstance(e, _Terminated) else EXIT_INTERRUPTED
