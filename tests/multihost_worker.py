"""One process of tests/test_multihost.py's two-process run (not a test itself).

    python tests/multihost_worker.py PORT PROCESS_ID NUM_PROCESSES OUT_DIR

Joins the run through `jax.distributed.initialize` (coordinator on localhost:PORT, process 0
hosting it), then on all processes' CPU devices (``devices=jax.devices()``):

1. `run_sweep(SETTINGS, OUT_DIR/p<i>)`, each process its own folder: every process writes
   the whole sweep;
2. the same sweep again after process 1 has lost one chunk file: every process computes that
   chunk again and writes it (a chunk only some processes hold is computed by all), nothing
   is left waiting, and the results are the first run's, bit for bit;
3. `map_chunks` over cases that differ between the processes: refused on every process.

Run with ``JAX_PLATFORMS=cpu``, ``JAX_CPU_COLLECTIVES_IMPLEMENTATION=gloo`` and
``XLA_FLAGS=--xla_force_host_platform_device_count=2`` (the test sets them). Prints one
``worker <i> ok`` line at the end.
"""

import os
import sys


def settings():
    """The sweep both the workers and the test's single-process run compute."""
    import jaxdp
    from jaxdp.fleet.scenarios import RandomScenarios
    from jaxdp.fleet.sweep import SweepSettings

    return SweepSettings(RandomScenarios(n=10, seed=5),
                         jaxdp.PlannerConfig(steps=30, method="lnt"),
                         chunk_size=4, check_dt=0.1)


def main(port: int, process_id: int, num_processes: int, out_dir: str) -> None:
    import jax

    jax.config.update("jax_enable_x64", True)
    jax.distributed.initialize(coordinator_address=f"localhost:{port}",
                               num_processes=num_processes, process_id=process_id,
                               initialization_timeout=60)
    import numpy as np
    from jax.experimental import multihost_utils

    from jaxdp import batching
    from jaxdp.fleet.sweep import run_sweep
    from jaxdp.validation import SettingError

    assert jax.process_count() == num_processes, jax.process_count()
    assert len(jax.devices()) == num_processes * jax.local_device_count(), jax.devices()
    quiet = lambda *a, **k: None
    mine = os.path.join(out_dir, f"p{process_id}")
    first = run_sweep(settings(), mine, progress=False, devices=jax.devices(), log=quiet)
    assert first["device_count"] == len(jax.devices()), first["device_count"]

    results = os.path.join(mine, "results.npz")
    with np.load(results) as z:
        before = dict(z)
    lost = os.path.join(mine, "chunks", "chunk_000001.npz")
    written = os.stat(lost).st_mtime_ns
    if process_id == 1:
        os.remove(lost)
    multihost_utils.sync_global_devices("chunk removed")
    run_sweep(settings(), mine, progress=False, devices=jax.devices(), log=quiet)
    assert os.stat(lost).st_mtime_ns != written, "chunk 1 was not computed again"
    with np.load(results) as z:  # the same program on the same devices: the same bits
        for k, v in before.items():
            np.testing.assert_array_equal(z[k], v, err_msg=k)

    cases = {"x": np.arange(8.0) + process_id}
    try:
        batching.map_chunks(lambda c: c, cases, chunk_size=8, devices=jax.devices(),
                            progress=False)
    except SettingError as e:
        assert "the processes hold different cases" in str(e), e
    else:
        raise AssertionError("different cases on the processes were not refused")
    jax.distributed.shutdown()
    print(f"worker {process_id} ok", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4])
