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
# One persistent compilation cache (a folder in the temporary directory, kept between runs),
# shared by the xdist workers, the docstring examples and the command lines and notebooks the
# tests start as subprocesses (they would otherwise compile the same planner again and again);
# never the user's cache folder. Results do not depend on it: a cached program is the program.
# tests/test_cli.py tests the command line's own cache in a folder of its own.
TEST_COMPILE_CACHE = os.environ.setdefault(
    "JAXDP_CACHE_DIR",
    os.path.join(tempfile.gettempdir(), f"jaxdp-test-compile-cache-{os.getuid()}"))
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", TEST_COMPILE_CACHE)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
