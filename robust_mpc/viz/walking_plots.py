"""Figures of the cart-table walking study (paper Figs. 5-12), built without ``pyplot``.

Every function returns a :class:`matplotlib.figure.Figure` (save it with
``fig.savefig(path)``); inputs are plain arrays (:class:`WalkingTrace`), so nothing here
depends on the controllers or on ``problems/``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure

__all__ = [
    "WalkingTrace",
    "plot_control_effort",
    "plot_singular_values",
    "plot_step_response",
    "plot_zmp_errors",
    "plot_zmp_responses",
]

_AXES = ("x", "y")


@dataclass(frozen=True)
class WalkingTrace:
    """One closed-loop run to draw.

    Attributes
    ----------
    label : legend text
    t : (K,) times [s]
    zmp : (K, 2) ZMP [m]
    zmp_reference : (K, 2) [m]
    jerk : (K, 2) applied jerk [m/s^3]
    diverged : the run stopped early
    """

    label: str
    t: np.ndarray
    zmp: np.ndarray
    zmp_reference: np.ndarray
    jerk: np.ndarray
    diverged: bool = False

    @property
    def name(self) -> str:
        return self.label + (" (diverged)" if self.diverged else "")


def _fig(rows: int, figsize: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=figsize, layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, 1, sharex=True))
    return fig, axes


def plot_step_response(
    t: np.ndarray,
    zmp: np.ndarray,
    *,
    nmp_time: float,
    nmp_time_discrete: float | None = None,
    title: str | None = None,
) -> Figure:
    """ZMP response of the cart-table to a unit jerk step (Fig. 5), with the
    non-minimum-phase interval shaded.

    Parameters
    ----------
    t : (n,) times [s]
    zmp : (n,) ZMP [m]
    nmp_time : float, computed end of the negative part ``sqrt(6 zc / g)`` [s]
    nmp_time_discrete : float or None, the same read on the sampled response [s]
    """
    fig, (ax,) = _fig(1, (7.0, 3.6))
    ax.plot(t, zmp, color="tab:blue", lw=1.4, label="ZMP (unit jerk step)")
    ax.axvspan(
        0.0,
        nmp_time,
        color="tab:red",
        alpha=0.12,
        label=f"non-minimum phase: sqrt(6 zc/g) = {nmp_time:.3f} s",
    )
    if nmp_time_discrete is not None:
        ax.axvline(
            nmp_time_discrete,
            color="tab:red",
            lw=0.8,
            ls=":",
            label=f"last negative sample: {nmp_time_discrete:.3f} s",
        )
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("ZMP [m]")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8, loc="upper left")
    if title:
        ax.set_title(title)
    return fig


def plot_control_effort(traces: Sequence[WalkingTrace], *, title: str | None = None) -> Figure:
    """Applied jerk per axis (Fig. 6)."""
    fig, axes = _fig(2, (9.0, 5.0))
    for tr in traces:
        for a, ax in enumerate(axes):
            ax.plot(tr.t, tr.jerk[:, a], lw=0.9, label=tr.name)
    for a, ax in enumerate(axes):
        ax.set_ylabel(f"jerk {_AXES[a]} [m/s^3]")
        ax.grid(True, lw=0.3)
    axes[0].legend(fontsize=7, loc="upper left", ncol=2)
    axes[-1].set_xlabel("t [s]")
    if title:
        axes[0].set_title(title)
    return fig


def plot_zmp_responses(
    traces: Sequence[WalkingTrace],
    *,
    t: np.ndarray,
    zmp_reference: np.ndarray,
    zmp_bounds: np.ndarray | None = None,
    ylim_margin: float = 0.15,
    title: str | None = None,
) -> Figure:
    """ZMP per axis against the reference and the support bounds (Figs. 7, 10, 11).

    Diverging traces are clipped to the reference range +/- ``ylim_margin`` [m].
    """
    fig, axes = _fig(2, (9.0, 5.2))
    for a, ax in enumerate(axes):
        if zmp_bounds is not None:
            ax.fill_between(
                t,
                zmp_bounds[:, 2 * a],
                zmp_bounds[:, 2 * a + 1],
                color="tab:green",
                alpha=0.13,
                lw=0,
                label="support bounds",
            )
        ax.plot(t, zmp_reference[:, a], "k--", lw=1.0, label="ZMP reference")
        for tr in traces:
            ax.plot(tr.t, tr.zmp[:, a], lw=0.9, label=tr.name)
        lo, hi = float(np.min(zmp_reference[:, a])), float(np.max(zmp_reference[:, a]))
        ax.set_ylim(lo - ylim_margin, hi + ylim_margin)
        ax.set_ylabel(f"ZMP {_AXES[a]} [m]")
        ax.grid(True, lw=0.3)
    axes[0].legend(fontsize=7, loc="upper left", ncol=3)
    axes[-1].set_xlabel("t [s]")
    if title:
        axes[0].set_title(title)
    return fig


def plot_zmp_errors(
    traces: Sequence[WalkingTrace],
    *,
    band: float | None = 0.03,
    ylim: float = 0.2,
    title: str | None = None,
) -> Figure:
    """ZMP error ``p - p_ref`` per axis (Figs. 8, 12), with the +/- ``band`` bound [m]."""
    fig, axes = _fig(2, (9.0, 5.0))
    for a, ax in enumerate(axes):
        if band is not None:
            ax.axhspan(-band, band, color="tab:green", alpha=0.12, label=f"+/-{band:g} m")
        for tr in traces:
            ax.plot(tr.t, tr.zmp[:, a] - tr.zmp_reference[:, a], lw=0.9, label=tr.name)
        ax.set_ylim(-ylim, ylim)
        ax.set_ylabel(f"error {_AXES[a]} [m]")
        ax.grid(True, lw=0.3)
    if len(traces) > 4:  # long names: one legend below the axes instead of over the curves
        fig.legend(
            *axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=2, fontsize=7
        )
    else:
        axes[0].legend(fontsize=7, loc="upper left", ncol=3)
    axes[-1].set_xlabel("t [s]")
    if title:
        axes[0].set_title(title)
    return fig


def plot_singular_values(values: Mapping[str, np.ndarray], *, title: str | None = None) -> Figure:
    """Singular values (log scale) of ``G`` and ``G_C`` (Fig. 9)."""
    fig, (ax,) = _fig(1, (6.5, 3.8))
    markers = "osd^v"
    for i, (label, s) in enumerate(values.items()):
        s = np.asarray(s, dtype=float)
        ax.semilogy(
            np.arange(1, s.size + 1), s, marker=markers[i % len(markers)], lw=1.0, label=label
        )
    ax.set_xlabel("index")
    ax.set_ylabel("singular value")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return fig
