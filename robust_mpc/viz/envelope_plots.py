"""The polar plot of a push envelope (:func:`robust_mpc.bench.envelope.envelope_result`).

``polar_envelope`` draws, for each controller, a ring: the largest impulse survived [N s]
(with every smaller rung survived) per push direction at the worst gait phase. The view is
from above with the robot walking up the page; the angle is the direction the push acts
in: 0 deg (a push from behind, pushing forward) points up, 90 deg (towards +y, the robot's
left: a push from its right) points left.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["polar_envelope"]

_STYLES = (("-", "o"), ("--", "s"), ("-.", "^"), (":", "D"))


def _styles(env: Mapping[str, Any]) -> tuple[dict[str, str], dict[str, tuple[str, str]]]:
    """A colour per value of the controllers' first dotted value (e.g. the generator) and a
    line style and marker per combination of the others (e.g. step adaptation on / off)."""

    def split(e: Mapping[str, Any]) -> tuple[str, str]:
        items = list(e.get("values", {}).items())
        return (repr(items[:1]), repr(items[1:]))

    firsts = list(dict.fromkeys(split(e)[0] for e in env.values()))
    rests = list(dict.fromkeys(split(e)[1] for e in env.values()))
    colors = {lab: f"C{firsts.index(split(e)[0]) % 10}" for lab, e in env.items()}
    styles = {lab: _STYLES[rests.index(split(e)[1]) % len(_STYLES)] for lab, e in env.items()}
    return colors, styles


def polar_envelope(
    result: Mapping[str, Any],
    path: str | os.PathLike[str],
    *,
    marks: Sequence[float] = (5.5, 11.0),
    title: str = "",
) -> Path:
    """Write the polar envelope of ``result`` to ``path`` (PNG); returns the path.

    Parameters
    ----------
    result : the JSON table of :func:`~robust_mpc.bench.envelope.envelope_result`
    path : the figure file
    marks : impulses [N s] drawn as dashed circles (the paper's 5.5 N s and 11 N s)
    title : figure title (default: the number of ladders and runs)
    """
    import matplotlib.pyplot as plt

    env = result["envelope"]
    rungs = [r for ld in result.get("ladders", ()) for r in ld.get("rungs_Ns", ())]
    top = max([*rungs, *marks, 1.0])
    fig = plt.figure(figsize=(8.2, 7.0))
    ax: Any = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(1)
    circle = [2 * math.pi * i / 180 for i in range(181)]
    for m in marks:
        ax.plot(circle, [m] * len(circle), color="0.35", ls=(0, (4, 3)), lw=1.0)
        ax.annotate(f"{m:g} N s", (math.radians(340), m), color="0.3", fontsize=8)
    colors, styles = _styles(env)
    for i, (label, e) in enumerate(env.items()):
        by_dir = e["by_direction_worst_phase_Ns"]
        deg = [float(d) for d in by_dir]
        val = [float(v) for v in by_dir.values()]
        th = [math.radians(d) for d in deg]
        if len(th) > 2:  # a closed ring
            th, val = [*th, th[0]], [*val, val[0]]
        ls, marker = styles[label]
        ax.plot(
            th,
            val,
            marker=marker,
            ms=max(3.0, 7.0 - 0.5 * i),
            lw=max(1.0, 3.2 - 0.35 * i),  # the rings drawn first are wider: overlaps show
            color=colors[label],
            ls=ls,
            alpha=0.9,
            label=f"{label} (worst {e['worst_Ns']:g} N s)",
        )
    ax.set_rmax(top * 1.05)
    ax.set_rlabel_position(160)
    ax.set_xticks([math.radians(d) for d in range(0, 360, 45)])
    ax.set_xticklabels(
        [
            "0: pushed forward\n(from behind)",
            "45",
            "90: pushed left\n(from the right)",
            "135",
            "180: pushed back\n(from the front)",
            "225",
            "270: pushed right\n(from the left)",
            "315",
        ],
        fontsize=8,
    )
    meta = result.get("meta", {})
    ax.set_title(
        title
        or (
            "largest impulse survived [N s] per push direction, worst phase\n"
            f"({meta.get('ladders', 0)} ladders, {meta.get('runs', 0)} runs)"
        ),
        fontsize=10,
    )
    ax.legend(loc="upper left", bbox_to_anchor=(0.88, 1.08), fontsize=7, frameon=False)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out
