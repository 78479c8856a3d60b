"""Survival rates of the shifted push grid: how far one push instant per cell can be trusted.

Reads the ``results.csv`` of ``robust-mpc bench run paper_push_grid_shifted`` (or of any
sweep over ``push.direction_deg`` x ``push.phase`` x ``push.phase_shift``), and prints per
cell (direction x phase) how many of its push instants the walk survives, the cells that
survive every instant, the runs survived in all and per direction the worst phase's rate. It
writes ``survival.json`` and ``survival.png`` (a heat map per run directory) next to the
first directory's results, or to ``--out``::

    robust-mpc bench run paper_push_grid_shifted --out bench_out/shifted -j 2
    python scripts/push_grid_survival.py bench_out/shifted
    python scripts/push_grid_survival.py bench_out/shifted bench_out/shifted_w2 \\
        --label default --label w_T=2

A run whose ``status`` is not ``ok`` (the walk raised) is an error, never a survival: the
script stops on it.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path
from typing import Any

PHASES = ("double-support", "early-single", "mid-single", "late-single")
COLUMNS = ("param.push.direction_deg", "param.push.phase", "fallen")


def read_runs(directory: Path) -> list[dict[str, Any]]:
    """The runs of ``directory/results.csv``: direction [deg], phase, shift, fallen, fall time."""
    path = directory / "results.csv"
    if not path.is_file():
        raise SystemExit(f"{path}: no results.csv (run `robust-mpc bench run ... --out DIR`)")
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise SystemExit(f"{path}: no runs")
    missing = [c for c in COLUMNS if c not in rows[0]]
    if missing:
        raise SystemExit(f"{path}: the columns {missing} are missing (a push-grid sweep?)")
    runs = []
    for r in rows:
        if r.get("status", "ok") != "ok":
            raise SystemExit(f"{path}: run {r.get('run_id', '?')} failed: {r.get('error', '')}")
        if r["param.push.phase"] not in PHASES:
            raise SystemExit(f"{path}: push.phase {r['param.push.phase']!r} is not one of {PHASES}")
        fallen = r["fallen"].strip().lower()
        if fallen not in ("true", "false"):
            raise SystemExit(f"{path}: fallen must be true or false (got {r['fallen']!r})")
        ft = r.get("fall_time_s", "")
        runs.append(
            {
                "direction_deg": float(r["param.push.direction_deg"]),
                "phase": r["param.push.phase"],
                "shift": float(r.get("param.push.phase_shift") or 0.0),
                "fallen": fallen == "true",
                "fall_time_s": float(ft) if ft not in ("", "None", "nan") else None,
            }
        )
    return runs


def survival(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Per cell the instants survived of those run, and the summary figures."""
    directions = sorted({r["direction_deg"] for r in runs})
    shifts = sorted({r["shift"] for r in runs})
    cells: dict[str, dict[str, Any]] = {}
    for d in directions:
        for ph in PHASES:
            mine = [r for r in runs if r["direction_deg"] == d and r["phase"] == ph]
            if not mine:
                continue
            at_zero = [r for r in mine if r["shift"] == 0.0]
            cells[f"{d:g}/{ph}"] = {
                "direction_deg": d,
                "phase": ph,
                "runs": len(mine),
                "survived": sum(not r["fallen"] for r in mine),
                "survived_at_phase_point": (not at_zero[0]["fallen"]) if at_zero else None,
                "fallen_shifts": [r["shift"] for r in mine if r["fallen"]],
            }
    per_direction = {}
    for d in directions:
        rates = [c["survived"] / c["runs"] for c in cells.values() if c["direction_deg"] == d]
        per_direction[f"{d:g}"] = min(rates)
    n_runs = sum(c["runs"] for c in cells.values())
    n_ok = sum(c["survived"] for c in cells.values())
    at_point = [c["survived_at_phase_point"] for c in cells.values()]
    return {
        "shifts": shifts,
        "cells": cells,
        "runs": n_runs,
        "survived": n_ok,
        "survival_rate": n_ok / n_runs,
        "cells_survived_at_every_instant": sum(c["survived"] == c["runs"] for c in cells.values()),
        "cells_survived_at_phase_point": (
            sum(bool(a) for a in at_point) if all(a is not None for a in at_point) else None
        ),
        "n_cells": len(cells),
        "worst_phase_rate_per_direction": per_direction,
    }


def markdown(summary: dict[str, Any], label: str) -> str:
    """The per-cell table (survived / run) and the summary line of one run directory."""
    dirs = sorted({c["direction_deg"] for c in summary["cells"].values()})
    lines = [
        f"{label}: {summary['survived']} of {summary['runs']} runs survived "
        f"({100 * summary['survival_rate']:.0f} %); cells surviving every instant: "
        f"{summary['cells_survived_at_every_instant']} of {summary['n_cells']}; at the phase "
        f"point: {summary['cells_survived_at_phase_point']} of {summary['n_cells']}",
        "",
        "| direction [deg] | " + " | ".join(PHASES) + " | worst |",
        "| --- |" + " --- |" * (len(PHASES) + 1),
    ]
    for d in dirs:
        row = []
        for ph in PHASES:
            c = summary["cells"].get(f"{d:g}/{ph}")
            row.append("" if c is None else f"{c['survived']}/{c['runs']}")
        worst = summary["worst_phase_rate_per_direction"][f"{d:g}"]
        lines.append(f"| {d:g} | " + " | ".join(row) + f" | {100 * worst:.0f} % |")
    return "\n".join(lines)


def plot(summaries: list[tuple[str, dict[str, Any]]], path: Path) -> None:
    """One heat map (direction x phase, survival rate) per run directory."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(
        1,
        len(summaries),
        figsize=(3.6 * len(summaries) + 1.2, 4.2),
        squeeze=False,
        layout="constrained",
    )
    im = None
    for ax, (label, s) in zip(axes[0], summaries, strict=False):
        dirs = sorted({c["direction_deg"] for c in s["cells"].values()})
        grid = np.full((len(dirs), len(PHASES)), math.nan)
        for i, d in enumerate(dirs):
            for j, ph in enumerate(PHASES):
                c = s["cells"].get(f"{d:g}/{ph}")
                if c is not None:
                    grid[i, j] = c["survived"] / c["runs"]
                    ax.text(j, i, f"{c['survived']}/{c['runs']}", ha="center", va="center")
        im = ax.imshow(grid, vmin=0.0, vmax=1.0, cmap="RdYlGn", aspect="auto")
        ax.set_xticks(range(len(PHASES)), [p.replace("-", "\n") for p in PHASES], fontsize=8)
        ax.set_yticks(range(len(dirs)), [f"{d:g}" for d in dirs])
        ax.set_ylabel("push from [deg]")
        ax.set_title(f"{label}: {s['survived']}/{s['runs']}", fontsize=10)
    if im is not None:
        fig.colorbar(im, ax=axes[0].tolist(), label="survival rate over the instants")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dirs", nargs="+", type=Path, help="run directories of the shifted grid")
    ap.add_argument("--label", action="append", default=[], help="a label per directory")
    ap.add_argument("--out", type=Path, default=None, help="output directory (default: the first)")
    a = ap.parse_args(argv)
    if a.label and len(a.label) != len(a.dirs):
        ap.error(f"give one --label per directory (got {len(a.label)} for {len(a.dirs)})")
    labels = a.label or [d.name for d in a.dirs]
    summaries = [(lab, survival(read_runs(d))) for lab, d in zip(labels, a.dirs, strict=True)]
    for lab, s in summaries:
        print(markdown(s, lab))
        print()
    out = a.out or a.dirs[0]
    out.mkdir(parents=True, exist_ok=True)
    (out / "survival.json").write_text(json.dumps(dict(summaries), indent=2))
    plot(summaries, out / "survival.png")
    print(f"wrote {out / 'survival.json'} and {out / 'survival.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
