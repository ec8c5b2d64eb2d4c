"""Multi-host for real: two processes on this machine joined by `jax.distributed.initialize`
(a coordinator on localhost, CPU devices, the gloo CPU collectives) run one sharded sweep over
all their devices, equal to the same sweep in one process (tests/multihost_worker.py is each
process's program)."""

import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WORKER = os.path.join(ROOT, "tests", "multihost_worker.py")
PROCESSES, DEVICES_EACH = 2, 2
# The sharded sweep against the one-device sweep: equal to round-off. With 4 devices every
# device plans 1 case of a 4-case chunk, with 1 device one vmapped call plans all 4: XLA
# orders the float64 arithmetic differently, and the DP's terminal penalty amplifies it
# (measured: 1e-13 relative at most where a value is not near zero, 2.1e-13 absolute in the
# constraint violations, of order 40). A case gathered out of place differs in the first digits.
RTOL, ATOL = 1e-9, 1e-12
# [s] for the whole run (on 2 cores about 20 s with the compilation cache warm, 60 s cold): a
# hung collective ends here, not in CI's limit. A worker that fails ends the run at once (its
# peer would wait on it).
TIMEOUT = 240


def _gloo_missing() -> str | None:
    """Why this JAX cannot run CPU collectives across processes, or None."""
    import jax

    try:
        impl = jax.config.jax_cpu_collectives_implementation
    except AttributeError:
        return (f"jax {jax.__version__} has no jax_cpu_collectives_implementation option "
                "(no cross-process collectives on CPU)")
    try:
        from jax._src.lib import _jax as ext
    except ImportError:
        return None  # cannot tell: run, and fail if it does not work
    if not hasattr(ext, "make_gloo_tcp_collectives"):
        return (f"jaxlib {jax.__version__} is built without gloo (no "
                f"make_gloo_tcp_collectives; jax_cpu_collectives_implementation={impl!r})")
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _wait(workers, deadline) -> list:
    """The workers' exit codes once all have ended, or as soon as one fails (None for those
    still running, killed by the caller); None for all at the deadline."""
    while time.monotonic() < deadline:
        codes = [w.poll() for w in workers]
        if all(c is not None for c in codes) or any(c for c in codes):
            return codes
        time.sleep(0.2)
    return [w.poll() for w in workers]


def test_two_processes_sweep_equals_one_process(tmp_path):
    missing = _gloo_missing()
    if missing:
        pytest.skip(missing)
    import jax
    from multihost_worker import settings

    from jaxdp.fleet.sweep import run_sweep

    # Each worker: CPU devices, gloo collectives, this checkout's jaxdp (as in this process).
    env = dict(os.environ, JAX_PLATFORMS="cpu", JAX_CPU_COLLECTIVES_IMPLEMENTATION="gloo",
               XLA_FLAGS=f"--xla_force_host_platform_device_count={DEVICES_EACH}",
               PYTHONPATH=os.pathsep.join([ROOT, *filter(None, [os.environ.get("PYTHONPATH")])]))
    port = _free_port()
    logs = [open(tmp_path / f"worker{i}.log", "w+") for i in range(PROCESSES)]
    # each worker a compilation cache of its own: JAX writes an entry in place, not atomically,
    # and the workers and this process compile the same programs at the same time
    caches = [str(tmp_path / f"compile-cache{i}") for i in range(PROCESSES)]
    workers = [subprocess.Popen([sys.executable, WORKER, str(port), str(i), str(PROCESSES),
                                 str(tmp_path)],
                                env=dict(env, JAXDP_CACHE_DIR=caches[i],
                                         JAX_COMPILATION_CACHE_DIR=caches[i]),
                                cwd=ROOT, stdout=logs[i], stderr=subprocess.STDOUT)
               for i in range(PROCESSES)]
    try:
        # The single-process sweep, on one device, while the workers run.
        one = run_sweep(settings(), str(tmp_path / "one"), progress=False,
                        devices=jax.devices()[:1], log=lambda *a: None)
        codes = _wait(workers, time.monotonic() + TIMEOUT)
    finally:
        for w in workers:
            if w.poll() is None:
                w.kill()
                w.wait()
    out = []
    for f in logs:
        f.seek(0)
        out.append(f.read())
        f.close()
    failed = [f"worker {i} " + (f"exit {code}" if code is not None else "killed, still running "
                                f"(after {TIMEOUT} s or beside a failed worker)")
              + f":\n{text[-4000:]}"
              for i, (code, text) in enumerate(zip(codes, out))
              if code != 0 or f"worker {i} ok" not in text]
    assert not failed, "\n\n".join(failed)

    assert one["device_count"] == 1
    with np.load(tmp_path / "one" / "results.npz") as z:
        ref = dict(z)
    per_process = []
    for i in range(PROCESSES):
        with np.load(tmp_path / f"p{i}" / "results.npz") as z:
            per_process.append(dict(z))
    got = per_process[0]
    assert sorted(got) == sorted(ref) and got["status"].shape == (10,)
    for k, v in ref.items():
        if v.dtype.kind in "fc":
            np.testing.assert_allclose(got[k], v, rtol=RTOL, atol=ATOL, err_msg=k)
        else:
            np.testing.assert_array_equal(got[k], v, err_msg=k)
    for other in per_process[1:]:  # every process gathered the same global arrays
        for k, v in got.items():
            np.testing.assert_array_equal(other[k], v, err_msg=k)
