"""Files: planned trajectories written and read back, and the atomic writes every file uses.

Every file jaxdp writes goes through `write_atomic`: the content is written to a new
temporary file in the destination's folder (``.<name>.<random>.tmp``, created exclusively by
`tempfile.mkstemp`, so a symlink planted at that name is never followed), flushed to disk
(fsync), and renamed over the destination, so a file is either whole or absent, even when the
process is killed or the disk fills. A failed write removes its temporary file and raises
`WriteError` (an `OSError` naming the file); a killed process may leave one, which
`remove_temporaries` clears (the commands and `jaxdp.batching.ChunkStore` call it before they
write into a folder again). The rename replaces a symlink at the destination itself, never the
file it points to.

A plan is stored twice, side by side:

* ``<stem>.npz``: the full arrays (states, held inputs, the quintic baseline,
  the maneuver, any extra arrays such as evaluation trajectories) and a JSON
  string of metadata. Loads with ``numpy.load(path)`` (no pickle) or
  `read_plan`.
* ``<stem>.csv``: one row per grid time t_k = k tf / N, k = 0 .. N (N + 1
  rows), columns `CSV_COLUMNS`: time, the four joint positions, rates and
  accelerations, the sway angles th5 and th6, then the same for the quintic
  baseline, prefixed ``quintic_``, for a person to read: degrees, deg/s and
  deg/s^2 for th1, th2, th3, th5, th6, m, m/s and m/s^2 for d4, seconds for t,
  each column's unit in its name (``t_s``, ``th1_deg``, ``th1_dot_deg_s``,
  ``d4_ddot_m_s2``, ``th5_deg``; `jaxdp.units`). The accelerations are the held
  inputs: row k holds u_k, applied over [t_k, t_{k+1}); the last row (t = tf,
  crane stopped) holds 0. The npz holds the same numbers in SI units.

Plain NumPy; nothing here calls JAX, so it runs on arrays fetched from any device.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import fnmatch
import io
import json
import os
import re
import tempfile
from collections.abc import Callable, Mapping
from typing import NamedTuple

import numpy as np

from . import units
from .model import state

__all__ = [
    "CSV_COLUMNS",
    "SavedPlan",
    "trajectory_table",
    "write_plan",
    "read_plan",
    "read_csv",
    "write_atomic",
    "WriteError",
    "remove_temporaries",
    "write_npz_atomic",
    "write_text_atomic",
    "write_json_atomic",
]

_ONE = (units.joint_keys("position") + units.joint_keys("rate")
        + units.joint_keys("acceleration") + units.sway_keys())
#: Header of the CSV file (29 columns).
CSV_COLUMNS = ("t_s",) + _ONE + tuple("quintic_" + c for c in _ONE)

_RESERVED = ("t", "us", "xs", "quintic_us", "quintic_xs", "q0", "qf", "tf", "sway0", "info_json")


class SavedPlan(NamedTuple):
    """A plan read back by `read_plan` (NumPy arrays, SI units).

    Attributes:
      t: grid times k tf / N, shape (N + 1,).
      us: planned held joint accelerations, shape (N, 4).
      xs: planned states (eq. 23) on the grid, shape (N + 1, 12).
      quintic_us, quintic_xs: the quintic baseline's, same shapes.
      q0, qf, tf, sway0: the maneuver (`jaxdp.Maneuver` fields).
      info: the metadata dict given to `write_plan`.
      arrays: the extra arrays given to `write_plan`, by name.
    """

    t: np.ndarray
    us: np.ndarray
    xs: np.ndarray
    quintic_us: np.ndarray
    quintic_xs: np.ndarray
    q0: np.ndarray
    qf: np.ndarray
    tf: np.ndarray
    sway0: np.ndarray
    info: dict
    arrays: dict


class WriteError(OSError):
    """A file could not be written (`write_atomic`): the message names the file and the
    reason ("No space left on device", "Permission denied", ...); `errno` and `filename` are
    those of the failure. Nothing is left at the destination's name but what was there."""

    def __str__(self) -> str:
        return f"cannot write {self.filename}: {self.strerror}"


def _file_mode() -> int:
    """The mode a new file gets from open(): 0o666 less the process's umask (mkstemp alone
    would give 0o600)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def write_atomic(path, write: Callable) -> str:
    """Write a file whole or not at all: `write(f)` fills a binary file object, which is a new
    temporary file in the folder of `path` (``.<name>.<random>.tmp``, created exclusively:
    never through a symlink), synced and renamed to `path` (a symlink at `path` is replaced, its
    target untouched). The folder must exist. The file gets the usual mode (0o666 less the
    umask). Returns `path`.

    Raises:
      WriteError: the write failed (disk full, permission denied, a missing folder, ...); the
        temporary file is removed and `path` is as it was.
    """
    path = os.fspath(path)
    folder = os.path.dirname(path) or "."
    try:
        fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp",
                                   dir=folder)
    except OSError as e:
        raise WriteError(e.errno, e.strerror or str(e), path) from e
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), _file_mode())
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(e, OSError) and not isinstance(e, WriteError):
            raise WriteError(e.errno or errno.EIO, e.strerror or str(e), path) from e
        raise
    with contextlib.suppress(OSError):  # the rename itself, on file systems that allow it
        dir_fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    return path


#: A temporary file of `write_atomic` (``.<name>.<8 random characters>.tmp``), and the
#: ``<name>.tmp<PID>`` of older versions.
_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]{8}\.tmp$|^(?P<old>.+)\.tmp[0-9]+$")


def remove_temporaries(folder, patterns=("*",)) -> list[str]:
    """Remove the temporary files `write_atomic` left in `folder` (a process killed while
    writing) for the destinations whose names match one of `patterns` (globs, or one glob;
    default all); returns the names removed. Only regular files and symlinks are removed (the
    links themselves, never followed); a missing folder holds none."""
    folder = os.fspath(folder)
    patterns = (patterns,) if isinstance(patterns, str) else tuple(patterns)
    try:
        entries = list(os.scandir(folder))
    except (FileNotFoundError, NotADirectoryError):
        return []
    removed = []
    for entry in entries:
        m = _TEMPORARY.match(entry.name)
        name = m and (m.group("name") or m.group("old"))
        if m is None or not any(fnmatch.fnmatchcase(name, p) for p in patterns):
            continue
        if entry.is_dir(follow_symlinks=False):
            continue
        with contextlib.suppress(FileNotFoundError):
            os.unlink(entry.path)
            removed.append(entry.name)
    return sorted(removed)


def write_npz_atomic(path, **arrays) -> str:
    """`numpy.savez` of `arrays` to `path`, atomically (`write_atomic`)."""
    return write_atomic(path, lambda f: np.savez(f, **arrays))


def write_text_atomic(path, text: str) -> str:
    """`text` (UTF-8) to `path`, atomically (`write_atomic`)."""
    return write_atomic(path, lambda f: f.write(text.encode("utf-8")))


def write_json_atomic(path, obj) -> str:
    """`obj` as indented JSON (and a newline) to `path`, atomically (`write_atomic`)."""
    return write_text_atomic(path, json.dumps(obj, indent=2) + "\n")


def _one_table(xs, us):
    """Joints, rates, held accelerations and sway angles of one plan, in the CSV's units."""
    held = np.concatenate([us, np.zeros((1, us.shape[1]), us.dtype)], axis=0)
    scale = units.joint_scale()
    return np.concatenate([state.joints(xs) * scale, state.joint_rates(xs) * scale,
                           held * scale, state.sway_angles(xs) * units.DEG_PER_RAD], axis=1)


def trajectory_table(t, xs, us, quintic_xs, quintic_us) -> np.ndarray:
    """The CSV's rows as an array, shape (N + 1, len(CSV_COLUMNS)), in the CSV's units
    (degrees and deg/s for the angles; see the module docstring).

    Args:
      t: grid times, shape (N + 1,).
      xs, quintic_xs: states, shape (N + 1, 12).
      us, quintic_us: held inputs, shape (N, 4).
    """
    arrays = (t, xs, us, quintic_xs, quintic_us)
    t, xs, us, qxs, qus = (np.asarray(a, dtype=np.float64) for a in arrays)
    n = us.shape[0]
    for name, a, shape in (
        ("t", t, (n + 1,)),
        ("xs", xs, (n + 1, 12)),
        ("quintic_xs", qxs, (n + 1, 12)),
        ("quintic_us", qus, (n, 4)),
    ):
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape} (us has {us.shape}), got {a.shape}")
    return np.concatenate([t[:, None], _one_table(xs, us), _one_table(qxs, qus)], axis=1)


def _stem(path) -> str:
    path = os.fspath(path)
    root, ext = os.path.splitext(path)
    return root if ext in (".npz", ".csv") else path


def write_plan(
    path,
    us,
    xs,
    maneuver,
    quintic_us,
    quintic_xs,
    *,
    info: Mapping | None = None,
    arrays: Mapping | None = None,
) -> tuple[str, str]:
    """Write a plan to ``<stem>.npz`` and ``<stem>.csv``.

    Args:
      path: file stem (a ``.npz`` or ``.csv`` suffix is dropped); its folder
        is created if needed.
      us: planned held joint accelerations, shape (N, 4).
      xs: planned states on the grid, shape (N + 1, 12).
      maneuver: the `jaxdp.Maneuver` (q0, qf, tf, sway0) planned for.
      quintic_us, quintic_xs: the quintic baseline on the same grid.
      info: JSON-serialisable metadata (method, settings, metrics), stored in
        the npz as the string ``info_json``.
      arrays: extra arrays to store in the npz (names must not clash with
        the fields above), e.g. evaluation trajectories.

    Returns:
      (npz_path, csv_path).
    """
    stem = _stem(path)
    folder = os.path.dirname(stem)
    if folder:
        os.makedirs(folder, exist_ok=True)
    q0, qf, tf, sway0 = (np.asarray(v) for v in maneuver)
    us, xs = np.asarray(us), np.asarray(xs)
    n = us.shape[0]
    t = np.arange(n + 1, dtype=np.float64) * (float(tf) / n)
    table = trajectory_table(t, xs, us, quintic_xs, quintic_us)

    extra = {k: np.asarray(v) for k, v in (arrays or {}).items()}
    clash = sorted(set(extra) & set(_RESERVED))
    if clash:
        raise ValueError(f"arrays must not use the reserved names {clash}")
    npz_path, csv_path = stem + ".npz", stem + ".csv"
    write_npz_atomic(
        npz_path,
        t=t,
        us=us,
        xs=xs,
        quintic_us=np.asarray(quintic_us),
        quintic_xs=np.asarray(quintic_xs),
        q0=q0,
        qf=qf,
        tf=tf,
        sway0=sway0,
        info_json=np.asarray(json.dumps(dict(info or {}))),
        **extra,
    )
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(CSV_COLUMNS)
    for row in table:
        writer.writerow([repr(float(v)) for v in row])
    write_text_atomic(csv_path, text.getvalue())
    return npz_path, csv_path


def read_plan(path) -> SavedPlan:
    """Read a plan written by `write_plan` (give the ``.npz`` path or the stem)."""
    with np.load(_stem(path) + ".npz", allow_pickle=False) as data:
        fields = {k: data[k] for k in data.files}
    info = json.loads(str(fields.pop("info_json")))
    named = {k: fields.pop(k) for k in SavedPlan._fields if k in fields}
    return SavedPlan(**named, info=info, arrays=fields)


def read_csv(path) -> tuple[tuple[str, ...], np.ndarray]:
    """Read a CSV written by `write_plan`: (column names, data of shape (N + 1, columns)), the
    values as written (each column's unit is in its name)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = tuple(rows[0])
    data = np.array([[float(v) for v in r] for r in rows[1:]], dtype=np.float64)
    return header, data.reshape(len(rows) - 1, len(header))
