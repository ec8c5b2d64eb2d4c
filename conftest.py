"""pytest's settings for the whole checkout: the tests (tests/) and the docstring examples of
jaxdp/ (``--doctest-modules``, pyproject.toml) run in float64 on the CPU, with strict rank
promotion (as diffrax's suite does) and matplotlib without a display.

The library never changes JAX's configuration itself; this file does it for pytest only. It
must not import jaxdp: the jaxtyping import hook (``--jaxtyping-packages``) instruments jaxdp
when it is first imported, after this file has run.
"""

import os
import tempfile

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")
# A persistent compilation cache (a folder in the temporary directory, kept between runs) for
# each xdist worker, for the command lines and notebooks its tests start as subprocesses (they
# would otherwise compile the same planner again and again); never the user's cache folder. One
# folder a worker, not one for all: JAX writes an entry in place, not atomically. The test
# processes themselves do not use it (below): twice in fresh-clone runs an xdist worker
# segfaulted inside JAX while reading an entry back, in a different test each time, and a
# crashed worker fails whatever test it was running. Results do not depend on the cache: a
# cached program is the program. tests/test_cli.py tests the command line's own cache.
TEST_COMPILE_CACHE = os.environ.setdefault(
    "JAXDP_CACHE_DIR",
    os.path.join(tempfile.gettempdir(), f"jaxdp-test-compile-cache-{os.getuid()}"))
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "")
if _WORKER:  # a worker inherits the controller's folder: its own beside it
    TEST_COMPILE_CACHE = os.environ["JAXDP_CACHE_DIR"] = f"{TEST_COMPILE_CACHE}-{_WORKER}"
    os.environ["JAX_COMPILATION_CACHE_DIR"] = TEST_COMPILE_CACHE
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", TEST_COMPILE_CACHE)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
# in this process only (subprocesses read the environment above): no persistent cache, even
# where a test calls the command line's main(), which points JAX at $JAXDP_CACHE_DIR
jax.config.update("jax_enable_compilation_cache", False)
