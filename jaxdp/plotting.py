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

__all__ = ["plot_sway", "plot_joints", "plot_plan", "plot_ratio_histograms", "save_figure",
           "JOINT_LABELS", "SWAY_LABELS"]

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
