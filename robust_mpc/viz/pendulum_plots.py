"""Figures of the cart-pendulum study (matplotlib, any backend; no import of problems/).

Each function takes plain arrays and writes one PNG.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["PendulumRun", "plot_pendulum_runs", "plot_singular_values"]


@dataclass(frozen=True)
class PendulumRun:
    """One closed-loop run to draw.

    Attributes
    ----------
    label : legend text.
    t : (n,) times [s].
    cart : (n,) cart position [m].
    angle : (n,) pendulum angle from upright [rad].
    u : (n,) force [N].
    """

    label: str
    t: np.ndarray
    cart: np.ndarray
    angle: np.ndarray
    u: np.ndarray


def plot_pendulum_runs(
    runs: Sequence[PendulumRun],
    path: str | Path,
    *,
    setpoint: tuple[np.ndarray, np.ndarray] | None = None,
    u_limit: float | None = None,
    title: str = "",
    angle_limit: float | None = None,
) -> Path:
    """Cart position, angle, force and force increments of several runs, stacked."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(8.5, 9.5), sharex=True)
    if setpoint is not None:
        axes[0].step(setpoint[0], setpoint[1], "k--", where="post", lw=1.0, label="set-point")
    for run in runs:
        axes[0].plot(run.t, run.cart, lw=1.3, label=run.label)
        axes[1].plot(run.t, np.degrees(run.angle), lw=1.3, label=run.label)
        axes[2].step(run.t, run.u, where="post", lw=1.0, label=run.label)
        du = np.diff(np.concatenate([[0.0], np.asarray(run.u, dtype=float)]))
        axes[3].step(run.t, du, where="post", lw=0.8, label=run.label)
    if u_limit is not None:
        for s in (-1, 1):
            axes[2].axhline(s * u_limit, color="grey", lw=0.8, ls=":")
    if angle_limit is not None:
        lim = np.degrees(angle_limit)
        for ax in (axes[1],):
            ax.set_ylim(max(ax.get_ylim()[0], -1.2 * lim), min(ax.get_ylim()[1], 1.2 * lim))
    axes[0].set_ylabel("cart x [m]")
    axes[1].set_ylabel("angle from upright [deg]")
    axes[2].set_ylabel("force u [N]")
    axes[3].set_ylabel("du per sample [N]")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_singular_values(
    curves: Mapping[str, np.ndarray],
    path: str | Path,
    *,
    sets: Mapping[str, np.ndarray] | None = None,
    title: str = "",
) -> Path:
    """Singular values against their index (log scale); ``sets`` draws every row of an
    (n_models, Nu) array as a thin grey line."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, S in (sets or {}).items():
        S = np.atleast_2d(S)
        for i, row in enumerate(S):
            ax.semilogy(
                np.arange(1, row.size + 1),
                row,
                color="grey",
                lw=0.7,
                alpha=0.6,
                label=name if i == 0 else None,
            )
    markers = "osD^v"
    for i, (name, s) in enumerate(curves.items()):
        s = np.asarray(s, dtype=float)
        ax.semilogy(
            np.arange(1, s.size + 1), s, marker=markers[i % len(markers)], lw=1.4, label=name
        )
    ax.set_xlabel("index i")
    ax.set_ylabel("singular value sigma_i")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
