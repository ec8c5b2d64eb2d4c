"""The batching engine: many independent cases in chunks, over a device mesh, resumably.

Everything in jaxdp that runs many cases is built on `map_chunks`: batch planning
(`jaxdp.fleet.plan_batch`), the minimum-tf search and its grid (`jaxdp.search`), the MJX batch
execution (`jaxdp.simulator.execute`) and sweeps (`jaxdp.fleet.run_sweep`). It

* cuts the batch (any pytree whose leaves carry a leading case axis) into chunks of one size
  (`chunking`: at most the batch, a multiple of the device count), so one compilation serves
  every chunk; the last chunk is padded by repeating its first case and cut back;
* puts each chunk on a 1-D mesh named "batch" over the devices (`batch_mesh`), split along
  the case axis (with one device, a plain transfer), its leaves converted to NumPy first so
  that every chunk has the same (strong) types, whatever arrays the caller built;
* shows a progress bar over the chunks (tqdm on stderr): progress is reported from the host
  between chunks, never from inside a vmapped computation;
* optionally keeps each finished chunk in a `ChunkStore` (one ``.npz`` file a chunk, written
  whole or not at all, recording what it holds), so that a run interrupted at any point
  resumes and loses nothing: the chunks found are verified and kept, the missing or invalid
  ones computed.

Multi-host runs, one process a host (tested with two CPU processes on one machine,
tests/test_multihost.py and its worker tests/multihost_worker.py): every process calls, before
any JAX computation, ``jax.distributed.initialize(coordinator_address="host0:12345",
num_processes=P, process_id=i)`` (process 0's host and a free port; without arguments on a
cluster whose environment JAX reads), CPU processes with
``JAX_CPU_COLLECTIVES_IMPLEMENTATION=gloo`` in their environment (the cross-process
collectives; the default of JAX 0.10 and 0.11). Then every process makes the same call on the
same cases (the same seed) with ``devices=jax.devices()``, all processes' devices:
``plan_batch(scenarios, config, devices=jax.devices())``, or `jaxdp.fleet.run_sweep` into a
folder of each process's own. Each chunk is then one global array over all the devices: a
process places only its own devices' cases (`shard`), and the chunk's results are gathered from
every process (`to_host`), so every process returns the whole batch. `map_chunks` first checks
that the processes hold the same cases (a checksum of the batch, compared across them) and
refuses otherwise; with a `ChunkStore` (one a process) it reads only the chunks every process's
store holds and computes the others on all of them (a chunk one process read and another
computed would leave the other waiting).
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from collections.abc import Callable
from typing import NamedTuple

import jax
import numpy as np

from . import validation
from .io import remove_temporaries, write_npz_atomic

__all__ = [
    "Chunking",
    "ChunkStore",
    "ChunkInvalid",
    "CHUNK_FORMAT",
    "array_checksum",
    "provenance",
    "batch_mesh",
    "chunking",
    "take",
    "shard",
    "replicate",
    "to_host",
    "progress_bar",
    "map_chunks",
    "free_memory_bytes",
    "host_memory_bytes",
    "chunk_for_memory",
]


def batch_mesh(devices=None) -> jax.sharding.Mesh:
    """A 1-D mesh named "batch" over `devices` (default all local devices)."""
    devices = jax.local_devices() if devices is None else list(devices)
    if not devices:
        raise validation.SettingError("devices", "devices must hold at least one device")
    return jax.sharding.Mesh(np.array(devices), ("batch",))


class Chunking(NamedTuple):
    """How a batch of `total` cases is cut (see `chunking`).

    Attributes:
      size: cases a chunk (every chunk is computed at this size; the last is padded).
      count: number of chunks.
      total: cases in the batch.
    """

    size: int
    count: int
    total: int

    def bounds(self, c: int) -> tuple[int, int]:
        """Cases [lo, hi) of chunk c."""
        lo = c * self.size
        return lo, min(lo + self.size, self.total)

    def index(self, c: int) -> np.ndarray:
        """The case indices of chunk c, padded to `size` with its first case."""
        lo, hi = self.bounds(c)
        return np.concatenate([np.arange(lo, hi), np.full(self.size - (hi - lo), lo)])


def chunking(total: int, chunk_size, n_devices: int = 1) -> Chunking:
    """Chunks of at most `chunk_size` cases (at most the batch), rounded up to a multiple of
    `n_devices`, for a batch of `total` cases. A batch smaller than a chunk is one chunk of its
    own size (no padding to `chunk_size`)."""
    validation.integer("chunk_size", chunk_size, 1)
    total = validation.integer("cases", total, 1)
    size = -(-min(int(chunk_size), total) // n_devices) * n_devices
    return Chunking(size, -(-total // size), total)


def take(tree, index):
    """The cases `index` (an integer array or a slice) of a batch pytree."""
    return jax.tree.map(lambda v: v[index], tree)


def shard(tree, mesh: jax.sharding.Mesh):
    """A batch pytree on `mesh`, split along its leading (case) axis. On a mesh over several
    processes' devices (multi-host) each process holds the whole batch and places only its
    own devices' cases (`jax.make_array_from_callback`): the result is one global array."""
    spec = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    if spec.is_fully_addressable:
        return jax.device_put(tree, spec)
    return jax.tree.map(lambda v: jax.make_array_from_callback(
        np.shape(v), spec, lambda index: np.asarray(v)[index]), tree)


def replicate(tree, mesh: jax.sharding.Mesh):
    """A pytree copied to every device of `mesh`."""
    return jax.device_put(tree, jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec()))


def to_host(tree):
    """A pytree's arrays as NumPy arrays on this host; an array over several processes'
    devices (multi-host) is gathered from all of them first
    (`jax.experimental.multihost_utils.process_allgather`), so every process gets the whole."""

    def one(v):
        if isinstance(v, jax.Array) and not v.is_fully_addressable:
            from jax.experimental import multihost_utils

            return np.asarray(multihost_utils.process_allgather(v, tiled=True))
        return np.asarray(v)

    return jax.tree.map(one, tree)


def _check_same_cases(cases) -> None:
    """Refuse a multi-host batch whose cases differ between the processes (each process
    would place its own on its devices: a silent mix)."""
    from jax.experimental import multihost_utils

    leaves = {f"{i:06d}": v for i, v in enumerate(jax.tree.leaves(cases))}
    digest = np.frombuffer(bytes.fromhex(array_checksum(leaves)), np.uint8)
    every = np.asarray(multihost_utils.process_allgather(digest))
    if not (every == digest).all():
        differ = [i for i in range(every.shape[0]) if not (every[i] == every[0]).all()]
        raise validation.SettingError(
            "cases", f"the processes hold different cases (process {differ[0]}'s differ from "
            "process 0's): every process of a multi-host run must pass the same cases (the "
            "same scenarios, the same seed)")


def _kept_by_all(kept: dict, count: int) -> dict:
    """The chunks of `kept` that every process's store holds (multi-host): a chunk one
    process would read and another compute would leave the other waiting for it."""
    from jax.experimental import multihost_utils

    mask = np.zeros(count, bool)
    mask[list(kept)] = True
    common = np.asarray(multihost_utils.process_allgather(mask)).all(axis=0)
    return {c: v for c, v in kept.items() if common[c]}


def free_memory_bytes(device) -> int:
    """Free memory of one device [bytes]: the allocator's limit less its use where the backend
    reports them (GPU, TPU), else the host's available physical memory shared by the local
    devices of that platform (the CPU)."""
    try:
        stats = device.memory_stats()
    except Exception:  # not every backend reports memory
        stats = None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
    peers = [d for d in jax.local_devices() if d.platform == device.platform]
    return host_memory_bytes() // max(1, len(peers))


def host_memory_bytes() -> int:
    """The host's available physical memory [bytes]."""
    return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def chunk_for_memory(bytes_per_case: float, budget_bytes: float, n_dev: int, batch: int,
                     max_per_device: int = 65536, multiple: int = 64) -> int:
    """The largest chunk whose buffers fit `budget_bytes` on each of `n_dev` devices.

    Per device floor(budget / bytes_per_case) cases, at least 1, at most `max_per_device` and
    the batch's share ceil(batch / n_dev); below the share and above `multiple`, rounded down
    to a multiple of it (fewer distinct shapes to compile). Returns the chunk (all devices).
    """
    validation.number("bytes_per_case", bytes_per_case, above=0)
    validation.number("budget_bytes", budget_bytes, at_least=0)
    share = -(-int(batch) // int(n_dev))
    per = max(1, min(int(budget_bytes // bytes_per_case), share, int(max_per_device)))
    if multiple < per < share:
        per -= per % multiple
    return per * int(n_dev)


class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


def progress_bar(total: int, enabled: bool, desc: str, unit: str = "chunk"):
    """A tqdm bar over `total` host-side steps on stderr, or a silent stand-in."""
    if not enabled or total <= 0:
        return _NoBar()
    from tqdm.auto import tqdm

    return tqdm(total=total, unit=unit, desc=desc, file=sys.stderr, dynamic_ncols=True)


#: The version of a chunk file's record (the ``record`` entry of each file); files without a
#: record were written by older versions of jaxdp.
CHUNK_FORMAT = 2

#: Names a chunk's arrays must not use (the file's own entries).
_CHUNK_RESERVED = ("lo", "hi", "record")

#: `ChunkStore.scan` names at most this many rejected files one by one.
_WARN_FILES = 5


class ChunkInvalid(ValueError):
    """A chunk file that is not the chunk it should be: unreadable (truncated, garbage),
    without a record (older jaxdp), another index's or another run's, or with arrays that do
    not match their checksum. `path` is the file, `reason` says what is wrong."""

    def __init__(self, path: str, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = path, reason


def array_checksum(arrays: dict) -> str:
    """SHA-256 of a flat dict of arrays: each array's name, dtype, shape and bytes, in the
    order of the names (hex)."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(repr((name, a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def provenance() -> dict:
    """What computed a chunk: the jaxdp and JAX versions and the platform (the first device's
    platform and kind, and the device count)."""
    from ._version import __version__

    dev = jax.devices()[0]
    return {"jaxdp_version": __version__, "jax_version": jax.__version__,
            "platform": f"{dev.platform} ({dev.device_kind}) x {jax.device_count()}"}


def _warn(message: str) -> None:
    print(f"jaxdp: warning: {message}", file=sys.stderr, flush=True)


class ChunkStore:
    """A folder of finished chunks, ``chunk_NNNNNN.npz``, for resumable runs.

    Each file holds one chunk's arrays (a flat dict of NumPy arrays, leading axis the chunk's
    cases), its bounds ``lo`` and ``hi``, and a ``record`` (a JSON string): the chunk's index
    and bounds, the run's identity `run_id` (a hash of the settings that determine the
    results), a checksum of the arrays (`array_checksum`), and the jaxdp and JAX versions and
    the platform that computed it (`provenance`). It is written to a temporary file and renamed
    (`jaxdp.io.write_npz_atomic`), so a file is whole or absent.

    `scan` reads and verifies the files present: a chunk that cannot be read (truncated,
    garbage), has no record (older jaxdp), is another index's (a copy), another run's (another
    `run_id`, or other bounds) or does not match its checksum is reported with its file name
    (`warn`) and left out, so that it is computed again and never used; chunks computed by
    another jaxdp or JAX version or on another platform are kept, with one warning.

    Args:
      folder: the folder (created on the first write).
      run_id: the run's identity, recorded in each chunk and required of the chunks read; None
        checks no identity (the index, bounds and checksum still are).
      warn: called with each warning (str); default one ``jaxdp: warning: ...`` line on stderr.
    """

    FORMAT = "chunk_{:06d}.npz"

    def __init__(self, folder: str, run_id: str | None = None, warn: Callable | None = None):
        self.folder = os.fspath(folder)
        self.run_id = run_id
        self.warn = _warn if warn is None else warn
        #: The files `scan` rejected (names), in order.
        self.rejected: list[str] = []
        self._scanned = None
        self._records: dict = {}  # the records of the chunks read, by index

    def path(self, c: int) -> str:
        return os.path.join(self.folder, self.FORMAT.format(c))

    def done(self, count: int) -> int:
        """How many chunk files, from the first on, are present (of `count`; not verified:
        `scan` verifies them)."""
        n = 0
        while n < count and os.path.isfile(self.path(n)):
            n += 1
        return n

    def write(self, c: int, lo: int, hi: int, arrays: dict) -> None:
        """Keep chunk c (cases [lo, hi)): its arrays and its record."""
        clash = sorted(set(arrays) & set(_CHUNK_RESERVED))
        if clash:
            raise ValueError(f"a chunk's arrays must not use the names {clash}")
        arrays = {k: np.asarray(v) for k, v in arrays.items()}
        record = {"format": CHUNK_FORMAT, "index": int(c), "lo": int(lo), "hi": int(hi),
                  "run_id": self.run_id, "checksum": array_checksum(arrays), **provenance()}
        os.makedirs(self.folder, exist_ok=True)
        write_npz_atomic(self.path(c), lo=lo, hi=hi, record=np.asarray(json.dumps(record)),
                         **arrays)

    def _load(self, c: int) -> tuple[dict, dict | None]:
        path = self.path(c)
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            lo, hi = int(arrays.pop("lo")), int(arrays.pop("hi"))
            record = arrays.pop("record", None)
            record = None if record is None else json.loads(str(record))
            if record is not None and not isinstance(record, dict):
                raise ValueError("its record is not a JSON object")
        except FileNotFoundError:
            raise
        except Exception as e:  # zipfile, numpy, JSON: any of them means an unreadable file
            raise ChunkInvalid(path, f"unreadable ({type(e).__name__}: {e})") from None
        return {"lo": lo, "hi": hi, **arrays}, record

    def read(self, c: int, lo: int | None = None, hi: int | None = None) -> dict:
        """Chunk c's arrays, verified (its record, index, run, checksum; with `lo`, `hi` given,
        its bounds must be these). Raises `ChunkInvalid` naming the file."""
        arrays, record = self._load(c)
        path = self.path(c)
        stored = (arrays.pop("lo"), arrays.pop("hi"))
        if record is None:
            raise ChunkInvalid(path, "written by an older jaxdp, without the record of what it "
                               "holds")
        if record.get("index") != c:
            other = record.get("index")
            raise ChunkInvalid(path, f"holds chunk {other} (a copy of "
                               f"{self.FORMAT.format(other) if isinstance(other, int) else '?'}"
                               f"), not chunk {c}")
        if self.run_id is not None and record.get("run_id") != self.run_id:
            raise ChunkInvalid(path, f"belongs to another run (settings hash "
                               f"{record.get('run_id')}, this run's {self.run_id})")
        if (record.get("lo"), record.get("hi")) != stored:
            raise ChunkInvalid(path, "its bounds do not match its record (altered)")
        if lo is not None and stored != (lo, hi):
            raise ChunkInvalid(path, f"holds cases {stored[0]}..{stored[1]}, not {lo}..{hi}: "
                               "it belongs to another run")
        if record.get("checksum") != array_checksum(arrays):
            raise ChunkInvalid(path, "its arrays do not match their checksum (damaged or "
                               "altered)")
        rows = {np.shape(v)[0] if np.ndim(v) else None for v in arrays.values()}
        if rows - {stored[1] - stored[0]}:
            raise ChunkInvalid(path, f"its arrays do not hold {stored[1] - stored[0]} cases")
        self._records[c] = record
        return arrays

    def scan(self, plan: Chunking) -> dict[int, dict]:
        """The verified chunks of `plan` present in the folder, {index: arrays}: leftover
        temporary files are removed first, each invalid file is warned about by name (and
        listed in `rejected`), never returned; a difference of versions or platform from this
        process's is warned about once. The answer is kept: a second call for the same plan
        reads nothing."""
        if self._scanned is not None and self._scanned[0] == plan:
            return dict(self._scanned[1])
        remove_temporaries(self.folder, "chunk_*.npz")
        kept, rejected = {}, []
        for c in range(plan.count):
            if not os.path.lexists(self.path(c)):
                continue
            try:
                kept[c] = self.read(c, *plan.bounds(c))
            except FileNotFoundError:
                continue
            except ChunkInvalid as e:
                rejected.append(e)
        for e in rejected[:_WARN_FILES]:
            self.warn(f"{e.path}: {e.reason}; not used, its cases are computed again")
        if len(rejected) > _WARN_FILES:
            self.warn(f"... and {len(rejected) - _WARN_FILES} more chunk files in {self.folder} "
                      "not used, their cases computed again")
        self.rejected = [os.path.basename(e.path) for e in rejected]
        self._warn_provenance(kept)
        self._scanned = (plan, kept)
        return dict(kept)

    def _warn_provenance(self, kept) -> None:
        if not kept:
            return
        now = provenance()
        other = {}
        for c in kept:
            rec = self._records.get(c, {})
            for k, v in now.items():
                if rec.get(k) != v:
                    other.setdefault(k, set()).add(str(rec.get(k)))
        if other:
            was = "; ".join(f"{k.replace('_', ' ')} {', '.join(sorted(v))} (now {now[k]})"
                            for k, v in other.items())
            self.warn(f"chunks in {self.folder} were computed with another {was}: they are "
                      "kept; results may differ from this run's in the last digits")


def map_chunks(
    fn: Callable,
    cases,
    *,
    chunk_size,
    devices=None,
    progress: bool = True,
    desc: str = "",
    finish: Callable | None = None,
    on_chunk: Callable | None = None,
    store: ChunkStore | None = None,
):
    """fn over the batch `cases` chunk by chunk; the chunks' outputs concatenated.

    Args:
      fn: chunk (the cases of one chunk, on the mesh) -> pytree of arrays with a leading axis
        of the chunk's size (jitted device code, or host code such as C MuJoCo).
      cases: pytree whose leaves have a leading axis of B cases.
      chunk_size: cases a chunk (see `chunking`).
      devices: the devices each chunk is spread over (default all local devices; multi-host:
        ``jax.devices()``, every process calling with the same cases, see the module
        docstring).
      progress: a progress bar over the chunks computed.
      desc: the progress bar's label.
      finish: host-side work on each chunk's real cases (the padding dropped), before it is
        kept: finish(lo, hi, out) -> out, out fn's output as NumPy arrays (a simulation of the
        chunk's plans in C MuJoCo, say).
      on_chunk: called as on_chunk(lo, hi, out) after each chunk computed, out the chunk's
        output as NumPy arrays cut to its cases.
      store: a `ChunkStore`: the valid chunks already in it are read instead of computed
        (`ChunkStore.scan`: invalid files are warned about and computed again), each chunk
        computed is written to it (fn must then return a flat dict of arrays).

    Returns:
      fn's output structure with NumPy leaves of leading axis B.
    """
    mesh = batch_mesh(devices)
    leaves = jax.tree.leaves(cases)
    if not leaves:
        raise validation.SettingError("cases", "cases must hold at least one array")
    plan = chunking(int(np.shape(leaves[0])[0]), chunk_size, mesh.devices.size)
    multi_process = len({d.process_index for d in mesh.devices.flat}) > 1
    if multi_process:
        _check_same_cases(cases)
    kept = store.scan(plan) if store is not None else {}
    if multi_process and store is not None:
        kept = _kept_by_all(kept, plan.count)
    parts = []
    bar = progress_bar(plan.count - len(kept), progress, f"{desc} ({plan.size} cases a chunk)")
    for c in range(plan.count):
        if c in kept:
            parts.append(kept.pop(c))
            continue
        lo, hi = plan.bounds(c)
        chunk = shard(jax.tree.map(np.asarray, take(cases, plan.index(c))), mesh)
        out = jax.tree.map(lambda v: v[: hi - lo], to_host(fn(chunk)))
        if finish is not None:
            out = finish(lo, hi, out)
        if store is not None:
            store.write(c, lo, hi, out)
        parts.append(out)
        if on_chunk is not None:
            on_chunk(lo, hi, out)
        bar.update(1)
    bar.close()
    return jax.tree.map(lambda *v: np.concatenate(v), *parts)
