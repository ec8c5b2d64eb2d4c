"""Fault injection: what happens to files when something goes wrong.

A sweep killed (SIGKILL) or interrupted (SIGINT) at a random point resumes to the results of an
uninterrupted run, bit for bit; a full disk, a read-only folder, truncated, garbage, swapped,
duplicated or older chunk files and planted symlinks give a clear message and never a
half-written or silently wrong file. The sweeps are tiny (6 cases, N = 20, LNT) and run in
this process where they can (one compilation for the file); the signals need a subprocess.
"""

import errno
import json
import os
import random
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

from jaxdp import batching, cli, io
from jaxdp.fleet import sweep as fleet_sweep

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

N_CASES = 6
ARGS = ["sweep", "--n", str(N_CASES), "--steps", "20", "--method", "lnt", "--chunk-size", "1",
        "--no-progress", "--quiet"]  # fmt: skip
CHUNKS = [f"chunk_{i:06d}.npz" for i in range(N_CASES)]


def _results(folder) -> dict:
    with np.load(os.path.join(folder, "results.npz")) as z:
        return {k: z[k] for k in z.files}


def assert_bit_identical(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for k in a:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), k


def _temporaries(folder) -> list[str]:
    return sorted(os.path.relpath(os.path.join(d, n), folder) for d, _, names in os.walk(folder)
                  for n in names if ".tmp" in n)


def _sweep(out, capsys, *extra):
    """The sweep into `out` in this process: (exit code, summary or None, stderr)."""
    capsys.readouterr()
    rc = cli.main(ARGS + ["--out", str(out), "--json", "-", *extra])
    captured = capsys.readouterr()
    summary = json.loads(captured.out) if rc == 0 else None
    return rc, summary, captured.err


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    """An uninterrupted sweep: (folder, its results)."""
    out = tmp_path_factory.mktemp("faults") / "full"
    assert cli.main(ARGS + ["--out", str(out)]) == 0
    return out, _results(out)


@pytest.fixture
def copy(full, tmp_path):
    """A copy of the full sweep's folder to damage."""
    out = tmp_path / "copy"
    shutil.copytree(full[0], out, symlinks=True)
    return out


# --- interrupted runs ------------------------------------------------------------------------


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_a_sweep_killed_at_a_random_point_resumes_bit_identically(full, tmp_path, capsys, sig):
    """The subprocess is signalled when a randomly chosen chunk file appears (or, for 0, at a
    random moment of its start-up and compilation); the resumed run equals the uninterrupted
    one bit for bit and leaves no temporary file."""
    seed = random.randrange(2**32)
    rng = random.Random(seed)
    when = rng.randrange(N_CASES)  # signal once this many chunk files exist
    out = tmp_path / "killed"
    # a compilation cache of its own: a process killed while JAX writes an entry (in place, not
    # atomically) leaves it half-written, and the worker's later compilations would read it
    cache = str(tmp_path / "compile-cache")
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1", JAXDP_CACHE_DIR=cache,
               JAX_COMPILATION_CACHE_DIR=cache)
    # Ctrl-C raises KeyboardInterrupt in the child even where this process ignores SIGINT (a
    # background job of a non-interactive shell passes SIG_IGN on to its children)
    code = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "from jaxdp.cli.main import main; sys.exit(main(sys.argv[1:]))")
    proc = subprocess.Popen([sys.executable, "-c", code, *ARGS, "--out", str(out)], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    chunks = out / "chunks"
    began = time.monotonic()
    delay = rng.uniform(0.5, 4.0)
    try:
        while proc.poll() is None and time.monotonic() - began < 300:
            written = len([n for n in os.listdir(chunks) if n.endswith(".npz")]
                          ) if chunks.is_dir() else 0
            if (when and written >= when) or (not when and time.monotonic() - began > delay):
                time.sleep(rng.uniform(0, 0.005))
                proc.send_signal(sig)
                break
            time.sleep(0.001)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    what = f"{signal.Signals(sig).name} at {when} chunks (seed {seed}): rc {proc.returncode}, {err}"
    if sig == signal.SIGINT and proc.returncode != 0:
        if out.exists():  # interrupted in the sweep: a message, no traceback, nothing half-written
            assert proc.returncode == 130, what
            assert "interrupted" in err and "Traceback" not in err, what
            assert _temporaries(out) == [], what
    else:
        assert proc.returncode in (0, -signal.SIGKILL), what

    left = _temporaries(out)
    rc, summary, err = _sweep(out, capsys)
    assert rc == 0, err
    print(f"{what.split(':')[0]}: rc {proc.returncode}, {summary['chunks_kept']} chunks kept, "
          f"temporaries left {left}")
    assert_bit_identical(_results(out), full[1])
    assert _temporaries(out) == []
    assert summary["chunks_rejected"] == []
    assert summary["planned_this_run"] == N_CASES - summary["chunks_kept"]


# --- damaged chunks --------------------------------------------------------------------------


def _rewrite(path, change):
    """Write the chunk file `path` again with `change(arrays)` applied to its entries."""
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    np.savez(path, **arrays)


def _record(path) -> dict:
    with np.load(path) as z:
        return json.loads(str(z["record"]))


@pytest.fixture(scope="module")
def other_run(full, tmp_path_factory):
    """Another run's folder: the same settings but another seed."""
    out = tmp_path_factory.mktemp("faults") / "seed1"
    assert cli.main(ARGS + ["--seed", "1", "--out", str(out)]) == 0
    return out


def _truncate(chunks, other):
    data = (chunks / CHUNKS[2]).read_bytes()
    (chunks / CHUNKS[2]).write_bytes(data[: len(data) // 2])
    return [CHUNKS[2]]


def _garbage(chunks, other):
    (chunks / CHUNKS[2]).write_bytes(np.random.default_rng(0).bytes(3000))
    return [CHUNKS[2]]


def _empty(chunks, other):
    (chunks / CHUNKS[2]).write_bytes(b"")
    return [CHUNKS[2]]


def _duplicated(chunks, other):
    shutil.copy(chunks / CHUNKS[1], chunks / CHUNKS[2])
    return [CHUNKS[2]]


def _swapped(chunks, other):
    os.replace(chunks / CHUNKS[1], chunks / "x")
    os.replace(chunks / CHUNKS[4], chunks / CHUNKS[1])
    os.replace(chunks / "x", chunks / CHUNKS[4])
    return [CHUNKS[1], CHUNKS[4]]


def _another_run(chunks, other):
    shutil.copy(other / "chunks" / CHUNKS[3], chunks / CHUNKS[3])
    return [CHUNKS[3]]


def _older_format(chunks, other):
    _rewrite(chunks / CHUNKS[0], lambda a: a.pop("record"))
    return [CHUNKS[0]]


def _altered(chunks, other):
    def change(a):
        a["residual_sway"] = a["residual_sway"] * 0.5
    _rewrite(chunks / CHUNKS[5], change)
    return [CHUNKS[5]]


def _other_bounds(chunks, other):
    def change(a):
        a["hi"] = a["hi"] + 1
    _rewrite(chunks / CHUNKS[2], change)
    return [CHUNKS[2]]


#: Each damage and what the warning says of the (first) file it damages.
DAMAGE = {"truncated": (_truncate, "unreadable (BadZipFile"),
          "garbage": (_garbage, "unreadable ("), "empty": (_empty, "unreadable ("),
          "duplicated": (_duplicated, "holds chunk 1 (a copy of chunk_000001.npz), not chunk 2"),
          "swapped": (_swapped, "holds chunk 4 (a copy of chunk_000004.npz), not chunk 1"),
          "another_run": (_another_run, "belongs to another run (settings hash "),
          "older_format": (_older_format, "written by an older jaxdp, without the record"),
          "altered": (_altered, "its arrays do not match their checksum"),
          "other_bounds": (_other_bounds, "its bounds do not match its record")}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_damaged_chunk_is_named_and_planned_again(copy, other_run, capsys, full, damage):
    damage, reason = DAMAGE[damage]
    bad = damage(copy / "chunks", other_run)
    rc, summary, err = _sweep(copy, capsys)
    assert rc == 0, err
    assert "Traceback" not in err
    lines = [next((ln for ln in err.splitlines() if name in ln), "") for name in bad]
    for line in lines:
        assert line.startswith("jaxdp: warning:") and "computed again" in line, err
    assert reason in lines[0], err
    assert summary["chunks_rejected"] == bad
    assert summary["planned_this_run"] == len(bad)
    assert_bit_identical(_results(copy), full[1])
    # the chunks planned again are this run's now: a rerun keeps every one, silently
    rc, summary, err = _sweep(copy, capsys)
    assert rc == 0 and summary["planned_this_run"] == 0 and "warning" not in err, err


def test_load_sweep_stops_at_a_damaged_chunk(copy, capsys):
    _garbage(copy / "chunks", None)
    r = fleet_sweep.load_sweep(str(copy))
    assert r["status"].shape == (2,) and r["q0"].shape == (2, 4)
    assert CHUNKS[2] in capsys.readouterr().err


def test_chunks_of_another_version_or_platform_are_kept_with_a_warning(copy, capsys, full):
    def change(a):
        rec = json.loads(str(a["record"]))
        rec.update(jaxdp_version="0.0.1", platform="gpu (NVIDIA H100) x 8")
        a["record"] = np.asarray(json.dumps(rec))
    _rewrite(copy / "chunks" / CHUNKS[0], change)
    rc, summary, err = _sweep(copy, capsys)
    assert rc == 0 and summary["planned_this_run"] == 0 and summary["chunks_rejected"] == []
    warning = [ln for ln in err.splitlines() if ln.startswith("jaxdp: warning:")]
    assert len(warning) == 1 and "jaxdp version 0.0.1" in warning[0], err
    assert "gpu (NVIDIA H100) x 8" in warning[0]
    assert_bit_identical(_results(copy), full[1])


def test_each_chunk_records_what_it_holds(full):
    for c, name in enumerate(CHUNKS):
        rec = _record(full[0] / "chunks" / name)
        meta = json.loads((full[0] / "meta.json").read_text())
        assert rec["index"] == c and (rec["lo"], rec["hi"]) == (c, c + 1)
        assert rec["run_id"] == meta["settings_hash"] == fleet_sweep.settings_hash(meta)
        assert rec["jaxdp_version"] == meta["jaxdp_version"]
        assert {"checksum", "jax_version", "platform"} <= set(rec)
        store = batching.ChunkStore(str(full[0] / "chunks"), run_id=rec["run_id"])
        assert batching.array_checksum(store.read(c, c, c + 1)) == rec["checksum"]


def test_a_damaged_meta_json_is_a_clear_error(copy, capsys):
    (copy / "meta.json").write_text("{not json")
    rc, _, err = _sweep(copy, capsys)
    assert rc == 2 and "meta.json is not a sweep's record" in err and "Traceback" not in err


def test_leftover_temporaries_are_removed_when_resuming(copy, capsys):
    planted = [copy / "chunks" / ".chunk_000001.npz.abcd1234.tmp",  # killed while writing
               copy / "chunks" / "chunk_000002.npz.tmp4242",  # older versions' name
               copy / ".summary.json.zz99yy88.tmp", copy / ".results.npz.q1w2e3r4.tmp"]
    for p in planted:
        p.write_bytes(b"")
    foreign = copy / ".notes.txt.abcdefgh.tmp"  # not a sweep's file: left alone
    foreign.write_bytes(b"mine")
    rc, summary, err = _sweep(copy, capsys)
    assert rc == 0 and summary["planned_this_run"] == 0, err
    assert not any(p.exists() for p in planted)
    assert foreign.read_bytes() == b"mine"


def test_a_sweep_says_when_it_draws_many_cases(copy, capsys, monkeypatch):
    monkeypatch.setattr(fleet_sweep, "DRAW_NOTICE", N_CASES)
    capsys.readouterr()
    assert cli.main(ARGS[:-1] + ["--out", str(copy), "--json", "-"]) == 0
    assert f"drawing {N_CASES} random maneuvers" in capsys.readouterr().err


# --- full disk, read-only folders ------------------------------------------------------------


def _fail_regular_fsync(monkeypatch, after: int):
    """os.fsync of a regular file fails with ENOSPC from the (after + 1)-th call on."""
    real, calls = os.fsync, []

    def fsync(fd):
        if stat.S_ISREG(os.fstat(fd).st_mode):
            calls.append(fd)
            if len(calls) > after:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)


def test_a_full_disk_mid_sweep_is_a_clear_error_and_resumes(full, tmp_path, capsys, monkeypatch):
    out = tmp_path / "full_disk"
    _fail_regular_fsync(monkeypatch, after=2)  # meta.json, chunk 0 written; chunk 1 fails
    rc, _, err = _sweep(out, capsys)
    monkeypatch.undo()
    assert rc == 1 and "Traceback" not in err
    assert f"cannot write {out / 'chunks' / CHUNKS[1]}: No space left on device" in err
    assert sorted(os.listdir(out / "chunks")) == [CHUNKS[0]] and _temporaries(out) == []
    rc, summary, err = _sweep(out, capsys)
    assert rc == 0 and summary["chunks_kept"] == 1, err
    assert_bit_identical(_results(out), full[1])


def test_a_write_that_fails_midway_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "a.json"
    path.write_text("old")

    def half(f):
        f.write(b"partial content")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with pytest.raises(io.WriteError, match="cannot write .*a.json: No space left") as e:
        io.write_atomic(path, half)
    assert e.value.errno == errno.ENOSPC and isinstance(e.value, OSError)
    assert path.read_text() == "old" and os.listdir(tmp_path) == ["a.json"]


def test_a_plan_on_a_full_disk_leaves_no_partial_file(tmp_path, monkeypatch):
    n = 5
    us, xs = np.zeros((n, 4)), np.zeros((n + 1, 12))
    m = (np.zeros(4), np.ones(4), np.asarray(3.5), np.zeros(4))
    _fail_regular_fsync(monkeypatch, after=0)
    with pytest.raises(io.WriteError, match="trajectory.npz: No space left on device"):
        io.write_plan(tmp_path / "trajectory", us, xs, m, us, xs)
    monkeypatch.undo()
    assert os.listdir(tmp_path) == []
    # the files get the usual mode (mkstemp alone would leave them 0600)
    npz, _ = io.write_plan(tmp_path / "trajectory", us, xs, m, us, xs)
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(os.stat(npz).st_mode) == 0o666 & ~mask


@pytest.fixture
def read_only(tmp_path, monkeypatch):
    """A folder that cannot be written: its mode (or, for root, whom modes do not stop, what
    os.access reports, the way a read-only file system reports it)."""
    folder = tmp_path / "ro"
    folder.mkdir()
    (folder / "old.json").write_text("{}")
    if os.geteuid() == 0:
        real = os.access
        under = lambda p: os.path.abspath(p).startswith(str(folder))
        monkeypatch.setattr(os, "access", lambda p, mode, **kw: (
            False if under(p) and mode & os.W_OK else real(p, mode, **kw)))
    else:
        folder.chmod(0o555)
    yield folder
    folder.chmod(0o755)


@pytest.mark.parametrize("command", [
    ["sweep", "--n", "4"], ["plan", "--maneuver", "B"], ["tf-search", "--maneuver", "A"],
    ["evaluate", "--maneuver", "B"]])  # fmt: skip
@pytest.mark.parametrize("where", ["out", "inside", "json", "json_file"])
def test_a_read_only_folder_is_refused_before_any_work(read_only, command, where, capsys):
    flag, path = {"out": ("--out", read_only), "inside": ("--out", read_only / "new" / "dir"),
                  "json": ("--json", read_only / "s.json"),
                  "json_file": ("--json", read_only / "old.json")}[where]
    began = time.perf_counter()
    assert cli.main(command + [flag, str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"jaxdp: error: {flag} ") and "not writable" in err, err
    assert len(err.strip().splitlines()) == 1 and time.perf_counter() - began < 5


def test_a_write_into_a_read_only_folder_is_a_write_error(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes into any folder")
    tmp_path.chmod(0o555)
    try:
        with pytest.raises(io.WriteError, match="Permission denied"):
            io.write_text_atomic(tmp_path / "x.txt", "x")
    finally:
        tmp_path.chmod(0o755)


# --- output paths ----------------------------------------------------------------------------


@pytest.fixture
def no_work(monkeypatch):
    """Planning, sweeping or searching fails the test: the refusal must come before."""
    def never(*a, **k):
        raise AssertionError("work started")

    from jaxdp.cli import plan, tf_search

    monkeypatch.setattr(plan, "plan_summary", never)
    monkeypatch.setattr(fleet_sweep, "run_sweep", never)
    monkeypatch.setattr(tf_search, "search_tf_batch", never, raising=False)


@pytest.mark.parametrize("case, flag, message", [
    ("out_is_a_file", "--out", "is a file, not a folder"),
    ("out_under_a_file", "--out", "cannot be created: "),
    ("json_under_a_file", "--json", "its folder "),
    ("json_is_a_folder", "--json", "must be a file name or '-', got the folder"),
    ("out_broken_symlink", "--out", "is a broken symlink"),
])  # fmt: skip
def test_bad_output_paths_are_refused_before_any_work(tmp_path, capsys, no_work, case, flag,
                                                      message):
    f = tmp_path / "file"
    f.write_text("x")
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    value = {"out_is_a_file": f, "out_under_a_file": f / "sub", "json_under_a_file": f / "s.json",
             "json_is_a_folder": tmp_path, "out_broken_symlink": tmp_path / "link"}[case]
    for command in (["plan", "--maneuver", "B"], ["sweep", "--n", "4"]):
        assert cli.main(command + [flag, str(value)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"jaxdp: error: {flag} ") and message in err, err


def _fake_outputs(folder, command):
    folder.mkdir(parents=True)
    for name in {"plan": ("trajectory.npz", "trajectory.csv", "sway_joints.png"),
                 "evaluate": ("command.csv", "simulation.npz", "sway_joints.png"),
                 "tf-search": ("results.npz", "search_progress.png")}[command]:
        (folder / name).write_bytes(b"theirs")
    (folder / "summary.json").write_text(json.dumps({"command": command}))


@pytest.mark.parametrize("command, owner", [
    (["plan", "--maneuver", "B"], "sweep"), (["tf-search", "--maneuver", "A"], "sweep"),
    (["sweep", "--n", "6"], "plan"), (["evaluate", "--maneuver", "B"], "plan"),
    (["plan", "--maneuver", "B"], "evaluate"), (["sweep", "--n", "6"], "tf-search"),
    (["plan", "--maneuver", "B"], "unknown")])  # fmt: skip
def test_another_commands_outputs_are_never_overwritten(full, tmp_path, capsys, no_work, command,
                                                        owner):
    if owner == "sweep":
        folder = full[0]
    elif owner == "unknown":  # a summary.json jaxdp did not write
        folder = tmp_path / "theirs"
        folder.mkdir()
        (folder / "summary.json").write_text("[1, 2]")
    else:
        folder = tmp_path / "theirs"
        _fake_outputs(folder, owner)
    before = {n: (folder / n).read_bytes() for n in os.listdir(folder) if (folder / n).is_file()}
    assert cli.main(command + ["--out", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"jaxdp: error: --out {folder} holds ") and "--force" in err, err
    assert ("jaxdp " + owner) in err or owner == "unknown"
    assert before == {n: (folder / n).read_bytes() for n in before}


def test_force_writes_into_another_commands_folder(tmp_path, capsys, full):
    folder = tmp_path / "plan_B"
    _fake_outputs(folder, "plan")
    rc, summary, err = _sweep(folder, capsys, "--force")
    assert rc == 0, err
    assert (folder / "trajectory.npz").read_bytes() == b"theirs"  # only same names replaced
    assert json.loads((folder / "summary.json").read_text())["command"] == "sweep"
    assert_bit_identical(_results(folder), full[1])


def test_force_is_documented_in_every_writing_commands_help(capsys):
    for command in ("plan", "evaluate", "sweep", "tf-search"):
        assert cli.main([command, "--help"]) == 0
        assert "--force" in capsys.readouterr().out, command


# --- symlinks ---------------------------------------------------------------------------------


def test_a_symlink_at_an_output_name_is_replaced_not_followed(copy, tmp_path, capsys, full):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    for name in ("summary.json", "results.npz"):
        os.remove(copy / name)
        (copy / name).symlink_to(victim)
    json_link = tmp_path / "s.json"
    json_link.symlink_to(victim)
    capsys.readouterr()
    assert cli.main(ARGS + ["--out", str(copy), "--json", str(json_link)]) == 0
    assert victim.read_text() == "precious"
    for p in (copy / "summary.json", copy / "results.npz", json_link):
        assert not p.is_symlink() and p.is_file()
    assert_bit_identical(_results(copy), full[1])


def test_a_symlink_at_a_would_be_temporary_name_is_never_followed(tmp_path, monkeypatch):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    names = ["aaaaaaaa", "bbbbbbbb"]
    planted = tmp_path / f".out.json.{names[0]}.tmp"
    planted.symlink_to(victim)
    monkeypatch.setattr(tempfile, "_get_candidate_names", lambda: iter(list(names)))
    io.write_json_atomic(tmp_path / "out.json", {"a": 1})
    assert victim.read_text() == "precious" and planted.is_symlink()
    assert json.loads((tmp_path / "out.json").read_text()) == {"a": 1}
    monkeypatch.undo()
    # a leftover temporary that is a symlink is removed itself, its target kept
    assert io.remove_temporaries(tmp_path, "out.json") == [planted.name]
    assert victim.read_text() == "precious"


# --- resources -------------------------------------------------------------------------------


@pytest.fixture
def small_machine(monkeypatch):
    """16 GB free on the device and the host, whatever this machine has."""
    monkeypatch.setattr(batching, "free_memory_bytes", lambda d: 16 * 10**9)
    monkeypatch.setattr(batching, "host_memory_bytes", lambda: 16 * 10**9)


@pytest.mark.parametrize("argv, flag", [
    (["plan", "--maneuver", "B", "--steps", "10000000"], "--steps"),
    (["evaluate", "--maneuver", "B", "--steps", "10000000"], "--steps"),
    (["sweep", "--n", "1000000000"], "--n"),
    (["sweep", "--n", "4096", "--steps", "35000"], "--chunk-size"),
    (["sweep", "--n", "4", "--steps", "10000000", "--chunk-size", "auto"], "--steps"),
    (["tf-search", "--n", "1000", "--steps", "35000"], "--chunk-size"),
])  # fmt: skip
def test_work_that_cannot_fit_memory_is_refused_before_it_starts(argv, flag, small_machine,
                                                                 no_work, tmp_path, capsys):
    began = time.perf_counter()
    assert cli.main(argv + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"jaxdp: error: {flag} ") and "needs at least" in err, err
    assert time.perf_counter() - began < 5 and not (tmp_path / "o").exists()


def test_the_memory_estimate_is_a_lower_bound():
    """`check_memory` refuses only what cannot fit: its estimate of a plan is at most XLA's
    own account of the jitted planner (N = 100; Euler LNT, the unfused setting that takes
    least a step; the others were measured once, `PLAN_FLOATS_PER_STEP`)."""
    import jax

    import jaxdp
    from jaxdp.cli.args import plan_bytes_lower_bound
    from jaxdp.planning import planner

    config = jaxdp.PlannerConfig(steps=100, method="lnt", discretization="euler").validate()
    lowered = jax.jit(lambda m, p: planner.plan(m, p, config)).lower(jaxdp.maneuver("B"),
                                                                     jaxdp.CraneParams())
    ma = lowered.compile().memory_analysis()
    used = ma.temp_size_in_bytes + ma.argument_size_in_bytes + ma.output_size_in_bytes
    _, estimate = plan_bytes_lower_bound(config, "float64")
    assert 0.5 * used < estimate <= used


def test_a_second_sweep_on_the_same_folder_at_the_same_time_is_refused(copy, capsys):
    """Its start would remove the first one's temporary files and mix their writes."""
    from jaxdp.fleet.sweep import _only_sweep_in

    with _only_sweep_in(str(copy)):  # as if another process held it
        rc, _, err = _sweep(copy, capsys)
    assert rc == 2 and "is in use by another sweep running now" in err, err
    rc, summary, err = _sweep(copy, capsys)  # released: the sweep resumes
    assert rc == 0 and summary["planned_this_run"] == 0, err


def test_a_terminated_sweep_stops_like_an_interrupted_one(full, tmp_path, capsys, monkeypatch):
    """SIGTERM (kill, timeout, a batch scheduler) while chunk 2 is being written: exit code 143,
    one line, the chunk's temporary file removed, the finished chunks kept."""
    out = tmp_path / "terminated"
    real = io.write_atomic

    def write(path, fill):
        if os.path.basename(path) == CHUNKS[2]:
            def fill_then_terminate(f):
                fill(f)
                os.kill(os.getpid(), signal.SIGTERM)
            return real(path, fill_then_terminate)
        return real(path, fill)

    monkeypatch.setattr(io, "write_atomic", write)
    rc, _, err = _sweep(out, capsys)
    monkeypatch.undo()
    assert rc == 143 and err.strip().splitlines()[-1].startswith("jaxdp: error: terminated"), err
    assert sorted(os.listdir(out / "chunks")) == CHUNKS[:2] and _temporaries(out) == []
    rc, summary, err = _sweep(out, capsys)
    assert rc == 0 and summary["chunks_kept"] == 2, err
    assert_bit_identical(_results(out), full[1])
