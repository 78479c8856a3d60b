"""Gait figures (matplotlib, headless: figures are built without ``pyplot``).

* :func:`plot_gait_top_view`: footsteps as sole rectangles, the support polygons of the
  double-support phases, the ZMP reference, and optionally ZMP and COM traces.
* :func:`plot_zmp_time`: ZMP reference of x and y against time with the per-axis
  support bounds, and optionally the ZMP and COM traces.

Both return a :class:`matplotlib.figure.Figure`; save it with ``fig.savefig(path)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from ..walking.gait import GaitPlan, Side, SupportKind
from ..walking.support import sole_corners

__all__ = ["plot_gait_top_view", "plot_zmp_time"]

_FOOT_COLOURS = {Side.LEFT: "tab:blue", Side.RIGHT: "tab:red"}


def _axes(ax: Axes | None, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    if ax is not None:
        fig = ax.figure
        assert isinstance(fig, Figure)
        return fig, ax
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot(1, 1, 1)


def plot_gait_top_view(
    plan: GaitPlan,
    *,
    Ts: float = 0.005,
    zmp: np.ndarray | None = None,
    com: np.ndarray | None = None,
    show_support: bool = True,
    ax: Axes | None = None,
    title: str | None = None,
) -> Figure:
    """Top view of a gait plan.

    Parameters
    ----------
    plan : GaitPlan
    Ts : float, sampling period of the drawn ZMP reference [s]
    zmp : (K, 2) array or None, ZMP trace [m]
    com : (K, 2) array or None, COM trace [m]
    show_support : bool, shade the support polygon of every double-support phase
    ax : Axes or None, draw into these axes (else a new figure)
    title : str or None

    Returns
    -------
    Figure
    """
    fig, ax = _axes(ax, (10.0, 4.0))
    for i, f in enumerate(plan.footsteps):
        corners = sole_corners(f.x, f.y, f.yaw, plan.sole)
        ax.add_patch(
            Polygon(
                corners,
                closed=True,
                fill=False,
                lw=1.2,
                ec=_FOOT_COLOURS[f.side],
                label=f"{f.side.value} sole" if i < 2 else None,
            )
        )
        ax.plot(f.x, f.y, "+", color=_FOOT_COLOURS[f.side], ms=6)
    if show_support:
        first = True
        for ph in plan.phases:
            if ph.kind is SupportKind.DOUBLE and ph.label in ("double", "start", "stop"):
                poly = plan.support_polygon(0.5 * (ph.t_start + ph.t_end))
                ax.add_patch(
                    Polygon(
                        poly,
                        closed=True,
                        alpha=0.12,
                        fc="tab:green",
                        ec="none",
                        label="double-support polygon" if first else None,
                    )
                )
                first = False
    ref = plan.sample(Ts).zmp_reference
    ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.0, label="ZMP reference")
    if zmp is not None:
        z = np.asarray(zmp, dtype=float)
        ax.plot(z[:, 0], z[:, 1], color="tab:orange", lw=1.2, label="ZMP")
    if com is not None:
        c = np.asarray(com, dtype=float)
        ax.plot(c[:, 0], c[:, 1], color="tab:purple", lw=1.2, label="COM")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.autoscale_view()
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), fontsize=7, ncol=5, frameon=False)
    if title:
        ax.set_title(title)
    return fig


def plot_zmp_time(
    plan: GaitPlan,
    *,
    Ts: float = 0.005,
    zmp: np.ndarray | None = None,
    com: np.ndarray | None = None,
    title: str | None = None,
    **fig_kw: Any,
) -> Figure:
    """ZMP reference against time, per axis, with the support bounds.

    Parameters
    ----------
    plan : GaitPlan
    Ts : float, sampling period [s]; traces are taken at ``t_k = k Ts``
    zmp : (K, 2) array or None, ZMP trace [m]
    com : (K, 2) array or None, COM trace [m]
    title : str or None
    **fig_kw : passed to :class:`~matplotlib.figure.Figure`

    Returns
    -------
    Figure with two axes (x above, y below)
    """
    traj = plan.sample(Ts)
    fig = Figure(figsize=fig_kw.pop("figsize", (9.0, 5.0)), layout="constrained", **fig_kw)
    axes = fig.subplots(2, 1, sharex=True)
    for a, (ax, name) in enumerate(zip(axes, ("x", "y"), strict=True)):
        lo, hi = traj.zmp_bounds[:, 2 * a], traj.zmp_bounds[:, 2 * a + 1]
        ax.fill_between(traj.t, lo, hi, color="tab:green", alpha=0.15, lw=0, label="support bounds")
        ax.plot(traj.t, traj.zmp_reference[:, a], "k--", lw=1.0, label="ZMP reference")
        if zmp is not None:
            z = np.asarray(zmp, dtype=float)
            ax.plot(np.arange(len(z)) * Ts, z[:, a], color="tab:orange", lw=1.0, label="ZMP")
        if com is not None:
            c = np.asarray(com, dtype=float)
            ax.plot(np.arange(len(c)) * Ts, c[:, a], color="tab:purple", lw=1.0, label="COM")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(True, lw=0.3)
    axes[0].legend(loc="upper left", fontsize=7, ncol=4)
    axes[-1].set_xlabel("t [s]")
    if title:
        axes[0].set_title(title)
    return fig
