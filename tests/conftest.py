"""The tests' fixtures. The settings they run under (float64 on the CPU, strict rank
promotion, matplotlib without a display) are the root conftest.py's, shared with the docstring
examples."""

import gc
import os
import subprocess
import sys
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# The files that take longest (mostly compilation), longest first. pytest-xdist hands out
# whole files in collection order (--dist loadfile --no-loadscope-reorder, pyproject.toml), so
# these start early and the short files fill in at the end on whichever worker is free.
SLOW_FILES = ("test_notebooks.py", "test_robust.py", "test_planner.py", "test_cli.py",
              "test_tfsearch.py", "test_controlled.py", "test_replan.py", "test_multihost.py",
              "test_sweep_batch.py", "test_faults.py", "test_constrained.py",
              "test_site_sim.py", "test_cycle_move.py", "test_cycle_batch.py",
              "test_cycle_shortest.py", "test_compaction.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(SLOW_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(SLOW_FILES)))  # stable


@pytest.fixture(scope="module", autouse=True)
def _release_compiled_programs():
    """After each test file, drop JAX's compiled programs (`jax.clear_caches`): a worker runs
    dozens of files, each compiling its own planners, and otherwise holds every executable
    it ever built until it exits. Fresh-clone runs had a worker abort inside XLA's
    compilation near the end of the run (and crash in other native code before), in files
    that pass on their own; bounding what a worker holds is the suspected remedy, the cause
    is not proven."""
    yield
    import jax

    jax.clear_caches()
    gc.collect()


@pytest.fixture(scope="session")
def run_on_host_devices():
    """run(code, devices=4, timeout=600) -> stdout: `code` (dedented) in a fresh Python with
    that many CPU host devices (`--xla_force_host_platform_device_count`), which must exit 0."""

    def run(code: str, devices: int = 4, timeout: int = 600) -> str:
        env = dict(os.environ, JAX_PLATFORMS="cpu",
                   XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
        proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                              text=True, env=env, cwd=ROOT, timeout=timeout)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return proc.stdout

    return run
