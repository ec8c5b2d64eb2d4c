"""Matplotlib figures of planned maneuvers (no computation here, only drawing).

Figures are built on `matplotlib.figure.Figure` with the Agg canvas, never
through `pyplot`, so nothing global (backend, current figure) changes and
they render headless; in a notebook a returned `Figure` displays itself.

Every function takes trajectories "by label": a mapping from a legend label
to either a state array of shape (T, 12) (eq. 23, sampled at the times `t`)
or anything with fields ``t`` (T,) and ``x`` (T, 12), such as
`jaxdp.metrics.Trajectory`. Angles are drawn in degrees, d4 in metres.

Examples:
  >>> import numpy as np
  >>> from jaxdp.plotting import plot_sway
  >>> t = np.linspace(0.0, 9.5, 200)
  >>> fig = plot_sway(t, {"quintic": np.zeros((200, 12))}, tf=3.5)
  >>> len(fig.axes)
  2
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_sway", "plot_joints", "plot_plan", "plot_ratio_histograms", "plot_cycle",
           "save_figure", "JOINT_LABELS", "SWAY_LABELS"]

_DEG = 180.0 / math.pi
#: (state index, axis label, scale) of the actuated joints, in eq. 23's order.
JOINT_LABELS = (
    (0, r"$\theta_1$ [deg]", _DEG),
    (2, r"$\theta_2$ [deg]", _DEG),
    (4, r"$\theta_3$ [deg]", _DEG),
    (6, r"$d_4$ [m]", 1.0),
)
#: The same for the joint rates.
RATE_LABELS = (
    (1, r"$\dot\theta_1$ [deg/s]", _DEG),
    (3, r"$\dot\theta_2$ [deg/s]", _DEG),
    (5, r"$\dot\theta_3$ [deg/s]", _DEG),
    (7, r"$\dot d_4$ [m/s]", 1.0),
)
#: The same for the sway angles.
SWAY_LABELS = ((8, r"$\theta_5$ [deg]", _DEG), (10, r"$\theta_6$ [deg]", _DEG))

# Line colours and styles, in the order of the by-label mapping.
_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2")
_STYLES = ("-", "-", "--", "-.", ":", "-", "--")


def _series(t, xs_by_label: Mapping):
    """[(label, t (T,), x (T, 12))] from the by-label mapping."""
    out = []
    for label, v in xs_by_label.items():
        if hasattr(v, "t") and hasattr(v, "x"):
            tt, x = np.asarray(v.t), np.asarray(v.x)
        else:
            if t is None:
                raise ValueError(f"t is None, so {label!r} must carry its own t and x")
            tt, x = np.asarray(t), np.asarray(v)
        if x.ndim != 2 or x.shape[0] != tt.shape[0] or x.shape[1] < 11:
            raise ValueError(
                f"{label!r}: states must have shape (T, 12) with T = len(t) = {tt.shape[0]}, "
                f"got {x.shape}"
            )
        out.append((str(label), tt, x))
    return out


def _new_axes(axes, rows: int, cols: int, size):
    if axes is not None:
        axes = list(np.ravel(axes))
        if len(axes) != rows * cols:
            raise ValueError(f"axes must hold {rows * cols} Axes, got {len(axes)}")
        return axes[0].figure, axes
    fig = Figure(figsize=size, layout="constrained")
    return fig, list(np.ravel(fig.subplots(rows, cols, squeeze=False, sharex=True)))


def _draw(axes, series, channels, tf, t_end):
    for ax, (idx, ylabel, scale) in zip(axes, channels):
        for i, (label, tt, x) in enumerate(series):
            ax.plot(
                tt,
                x[:, idx] * scale,
                _STYLES[i % len(_STYLES)],
                color=_COLORS[i % len(_COLORS)],
                lw=1.6 if i else 1.3,
                label=label,
            )
        if tf is not None:
            ax.axvline(float(tf), color="k", ls="--", lw=0.9)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if t_end is not None:
            ax.set_xlim(0.0, float(t_end))
    for ax in axes[-min(2, len(axes)) :]:
        ax.set_xlabel("time [s]")


def _finish(fig, path, title):
    if title:
        fig.suptitle(title)
    if path is not None:
        save_figure(fig, path)
    return fig


def save_figure(fig: Figure, path, dpi: int = 130) -> str:
    """Write `fig` to `path` (format from the suffix, default png), creating the folder, whole
    or not at all (`jaxdp.io.write_atomic`); returns the path."""
    from .io import write_atomic

    path = os.fspath(path)
    folder = os.path.dirname(path)
    if folder:
        os.makedirs(folder, exist_ok=True)
    fmt = os.path.splitext(path)[1][1:].lower() or "png"
    return write_atomic(path, lambda f: fig.savefig(f, format=fmt, dpi=dpi))


def plot_sway(
    t,
    xs_by_label: Mapping,
    tf=None,
    path=None,
    *,
    axes: Sequence | None = None,
    t_end=None,
    title: str | None = None,
) -> Figure:
    """Sway angles th5 and th6 [deg] against time, one panel each (the paper's Figs. 4, 6, 8).

    Args:
      t: sample times, shape (T,), or None if every entry carries its own t.
      xs_by_label: {label: states (T, 12) or Trajectory}.
      tf: maneuver end, drawn as a dashed vertical line (None: no line).
      path: write the figure there (PNG, PDF, ... by suffix) if given.
      axes: two Axes to draw into instead of a new figure.
      t_end: right end of the time axis (default: the data's).
      title: figure title.

    Returns:
      The `Figure`.
    """
    series = _series(t, xs_by_label)
    fig, axes = _new_axes(axes, 1, 2, (10.0, 3.6))
    _draw(axes, series, SWAY_LABELS, tf, t_end)
    axes[0].legend(loc="best", fontsize="small")
    return _finish(fig, path, title)


def plot_joints(
    t,
    xs_by_label: Mapping,
    tf=None,
    path=None,
    *,
    axes: Sequence | None = None,
    t_end=None,
    rates: bool = False,
    title: str | None = None,
) -> Figure:
    """The four actuated joints against time, 2 x 2 panels (the paper's Figs. 5, 7, 9).

    Args:
      t, xs_by_label, tf, path, t_end, title: as in `plot_sway`.
      axes: four Axes to draw into instead of a new figure.
      rates: draw the joint rates [deg/s, m/s] instead of the positions.

    Returns:
      The `Figure`.
    """
    series = _series(t, xs_by_label)
    fig, axes = _new_axes(axes, 2, 2, (10.0, 6.0))
    _draw(axes, series, RATE_LABELS if rates else JOINT_LABELS, tf, t_end)
    axes[0].legend(loc="best", fontsize="small")
    return _finish(fig, path, title)


def plot_plan(
    t,
    xs_by_label: Mapping,
    tf=None,
    path=None,
    *,
    sway_t_end=None,
    joints_t_end=None,
    title: str | None = None,
) -> Figure:
    """One figure: sway angles (top row) over their window and the four joints below.

    Args:
      t, xs_by_label, tf, path, title: as in `plot_sway`.
      sway_t_end: right end of the sway panels' time axis (default: the data's).
      joints_t_end: right end of the joint panels' time axis (default: the data's).

    Returns:
      The `Figure` (3 x 2 panels). Its margins are fixed rather than left to a layout engine:
      every ``jaxdp plan`` draws this figure, and a layout engine would double the time.
    """
    series = _series(t, xs_by_label)
    fig = Figure(figsize=(11.0, 9.0))
    top = 0.95 - 0.025 * (title.count("\n") + 1) if title else 0.96
    fig.subplots_adjust(left=0.075, right=0.98, bottom=0.06, top=top, hspace=0.42, wspace=0.2)
    grid = fig.subplots(3, 2, squeeze=False)
    sway_axes = list(grid[0])
    joint_axes = list(np.ravel(grid[1:]))
    _draw(sway_axes, series, SWAY_LABELS, tf, sway_t_end)
    _draw(joint_axes, series, JOINT_LABELS, tf, joints_t_end)
    sway_axes[0].set_xlabel("time [s]")
    sway_axes[1].set_xlabel("time [s]")
    joint_axes[0].sharex(joint_axes[2])
    joint_axes[1].sharex(joint_axes[3])
    sway_axes[0].set_title("grapple sway (dashed line: $t_f$)", fontsize="medium", loc="left")
    joint_axes[0].set_title("actuated joints", fontsize="medium", loc="left")
    sway_axes[1].legend(loc="upper right", fontsize="small")
    return _finish(fig, path, title)


def plot_ratio_histograms(results: Mapping, method: str = "", simulator: str | None = None):
    """Histograms of log10(DP / quintic residual sway) over a sweep's ok cases, th5 and th6:
    on the equations and, where `results` has "sim_ratio", in the simulator.

    Args:
      results: arrays by name (`jaxdp.fleet.load_sweep`): "ratio" (B, 2), "status" (B,) and
        optionally "sim_ratio" (B, 2).
      method: the planner's method, for the titles.
      simulator: the simulator's name, for the second panel's title.

    Returns:
      The `Figure`.
    """
    ok = np.asarray(results["status"]) == 0
    panels = [("ratio", "equations")] + ([("sim_ratio", f"simulator ({simulator})")]
                                         if "sim_ratio" in results else [])
    fig = Figure(figsize=(5.0 * len(panels) + 1, 3.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(panels)))
    for ax, (key, where) in zip(axes, panels):
        v = np.asarray(results[key])[ok]
        for j, name in enumerate(("th5", "th6")):
            x = np.log10(np.clip(v[:, j], 1e-12, None))
            if x.size:
                ax.hist(x, bins=40, alpha=0.6, label=rf"$\theta_{5 + j}$")
        ax.set(xlabel="log10(DP residual / quintic residual)", ylabel="cases",
               title=f"{where}: {int(ok.sum())} ok of {ok.size}, {method}")
        ax.legend()
    return fig


def _box_corners(center, half_size, yaw) -> np.ndarray:
    """The 8 corners (8, 3) of an upright box turned by `yaw` about z_0."""
    signs = np.array([[sx, sy, sz] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)])
    local = signs * np.asarray(half_size, float)
    c, s = math.cos(float(yaw)), math.sin(float(yaw))
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ turn.T + np.asarray(center, float)


# The six faces of `_box_corners`' boxes, by corner index.
_BOX_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))


def _site_boxes(site) -> list[tuple[str, np.ndarray]]:
    """(name, corners (8, 3)) of every box of a `jaxdp.cycle.site.Site`: the bunk floor, the
    headboard, the cab and the piles (read from the site's fields with NumPy)."""
    ls = site.load_space
    floor_z, depth = float(ls.floor_z), float(ls.floor_depth)
    x_min, x_max, half_width = float(ls.x_min), float(ls.x_max), float(ls.half_width)
    boxes = [("bunk floor", _box_corners([(x_min + x_max) / 2, 0.0, floor_z - depth / 2],
                                         [(x_max - x_min) / 2, half_width, depth / 2], 0.0))]
    for name, box in (("headboard", site.headboard), ("cab", site.cab)):
        boxes.append((name, _box_corners(box.center, box.half_size, box.yaw)))
    centers = np.asarray(site.piles.center, float).reshape(-1, 3)
    sizes = np.asarray(site.piles.half_size, float).reshape(-1, 3)
    for i, (c, h, y) in enumerate(zip(centers, sizes, np.asarray(site.piles.yaw, float).ravel())):
        boxes.append((f"pile {i}", _box_corners(c, h, y)))
    return boxes


def plot_cycle(
    site,
    bodies_by_label: Mapping,
    via_points=None,
    path=None,
    *,
    swing_lines: int = 12,
    view: tuple[float, float] = (28.0, -140.0),
    title: str | None = None,
) -> Figure:
    """A work-cycle move in 3-D (F_0, metres): the site's boxes and stakes, the global path's
    via-points, and the boom tip and the swinging grapple and payload along the plan.

    Args:
      site: the work site (`jaxdp.cycle.site.Site`, one site).
      bodies_by_label: {label: body positions (T, 3, 3)}: at each of T times the boom tip,
        the grapple's m0 and the payload's m (rows in the order of
        `jaxdp.cycle.site.BODY_NAMES`; `jaxdp.cycle.site.body_positions` of the plan's
        states). The first entry's boom tip, grapple and payload are drawn, with the rope from
        the tip to the payload at `swing_lines` instants; the others' payload only (the same
        move with another payload, say).
      via_points: the payload hanging still at the global path's via-points, shape (K, 3), or
        None.
      path: write the figure there (PNG, PDF, ... by suffix) if given.
      swing_lines: how many ropes of the first entry to draw, >= 0.
      view: the camera's elevation and azimuth [deg] (`Axes3D.view_init`); the default looks
        from behind the load space's far end, beside the +y_0 side.
      title: figure title.

    Returns:
      The `Figure` (one 3-D Axes).
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = Figure(figsize=(9.0, 7.5))
    ax = fig.add_subplot(projection="3d")
    points = []
    for name, corners in _site_boxes(site):
        faces = [[corners[i] for i in face] for face in _BOX_FACES]
        color = "#8c564b" if name.startswith("pile") else "#7f7f7f"
        ax.add_collection3d(Poly3DCollection(faces, facecolor=color, edgecolor="k",
                                             linewidths=0.4, alpha=0.18))
        points.append(corners)
    ls = site.load_space
    floor_z, top = float(ls.floor_z), float(ls.floor_z) + float(ls.stake_height)
    for i, x in enumerate(np.asarray(ls.stake_x, float).ravel()):
        for y in (float(ls.half_width), -float(ls.half_width)):
            ax.plot([x, x], [y, y], [floor_z, top], color="#444444", lw=3.0,
                    label="stakes" if i == 0 and y > 0 else None)
    series = [(str(k), np.asarray(v, float)) for k, v in bodies_by_label.items()]
    for i, (label, b) in enumerate(series):
        if b.ndim != 3 or b.shape[1:] != (3, 3):
            raise ValueError(f"{label!r}: body positions must have shape (T, 3, 3), got {b.shape}")
        color = _COLORS[i % len(_COLORS)]
        if i == 0:
            ax.plot(*b[:, 0].T, color="k", lw=1.4, label="boom tip")
            ax.plot(*b[:, 1].T, color=color, lw=0.8, alpha=0.6, label="grapple ($m_0$)")
            for k in np.linspace(0, len(b) - 1, max(int(swing_lines), 0)).round().astype(int):
                ax.plot(*np.stack([b[k, 0], b[k, 2]]).T, color=color, lw=0.6, alpha=0.5)
            ax.scatter(*b[0, 2], color="#2ca02c", s=40, depthshade=False, label="pick")
            ax.scatter(*b[-1, 2], color="#d62728", s=40, depthshade=False, label="drop")
        ax.plot(*b[:, 2].T, color=color, lw=1.8 if i == 0 else 1.1,
                label=f"payload ($m$), {label}" if label else "payload ($m$)")
        points.append(b.reshape(-1, 3))
    if via_points is not None:
        v = np.asarray(via_points, float).reshape(-1, 3)
        ax.plot(*v.T, "o--", color="#9467bd", lw=1.0, ms=4,
                label="global path (payload hanging still)")
        points.append(v)
    ground = float(site.ground_z)
    allp = np.concatenate(points + [np.array([[0.0, 0.0, ground]])])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    lo[2] = ground
    pad = 0.05 * float(np.max(hi - lo))
    lo, hi = lo - pad, hi + pad
    lo[2] = ground
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo))
    ax.set(xlabel="$x_0$ [m]", ylabel="$y_0$ [m]", zlabel="$z_0$ [m]")
    ax.view_init(elev=float(view[0]), azim=float(view[1]))
    ax.legend(loc="upper left", fontsize="small")
    return _finish(fig, path, title)
