"""The stabiliser on and off: falls, CoP tracking and cost for a list of pushes, and the
figure of docs/stabiliser.md.

Each case runs the default physics walk (``robust_mpc.problems.coman_walk``) with the
given spec values, once with ``stabiliser.enabled`` true and once false, in a process
pool; prints a Markdown table (one row per case and setting) and writes JSON::

    python scripts/stabiliser_study.py --out bench_out/stabiliser
    python scripts/stabiliser_study.py --out D --cases front,right --workers 2

With ``--figure`` it also plots the measured and desired ZMP and the base tilt of the
front push on and off (``stabiliser_front_push.png``).
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

#: case -> spec values (the paper's projectile, 5.5 N s, unless changed)
CASES: dict[str, dict] = {
    "none": {"push.kind": "none"},
    "behind": {},
    "behind-11Ns": {"push.speed": 22.0},
    "front": {"push.direction_deg": 180.0},
    "front-6.6Ns": {"push.direction_deg": 180.0, "push.speed": 13.2},
    "front-right": {"push.direction_deg": 210.0},
    "right": {"push.direction_deg": 90.0},
    "right-double-support": {"push.direction_deg": 90.0, "push.time": 5.35},
    "left-double-support": {"push.direction_deg": -90.0, "push.time": 5.95},
}


def run_case(args: tuple[str, dict, bool]) -> dict:
    """One walk; returns its figures (and the arrays of the figure's case)."""
    name, values, enabled = args
    from robust_mpc.problems import coman_walk as cw

    sc = cw.resolved(cw.DEFAULT.with_values({**values, "stabiliser.enabled": enabled}))
    log, ctx, wall = cw.run(sc)
    m = cw.metrics(log, ctx, wall)
    out = {
        "case": name,
        "values": values,
        "stabiliser": enabled,
        "fallen": m["fallen"],
        "fall_time": m["fall_time"],
        "cop_tracking_rms_mm": m["cop_tracking_rms_mm"],
        "stabiliser_zmp_tracking_rms_mm": m.get("stabiliser_zmp_tracking_rms_mm"),
        "ms_per_tick": m["ms_per_tick"],
    }
    if name == "front":
        d = log.data
        out["series"] = {
            k: d[k].tolist() for k in ("t", "cop", "zmp_model", "zmp_desired", "base_tilt")
        }
    return out


def figure(rows: list[dict], path: Path) -> None:
    """Measured CoP x against the desired and model ZMP, and the base tilt, front push."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for r in rows:
        s = r.get("series")
        if s is None:
            continue
        t = np.asarray(s["t"])
        label = "stabiliser on" if r["stabiliser"] else "stabiliser off ([ankle])"
        window = (t > 5.0) & (t < 7.5)
        cop = np.asarray(s["cop"])
        axes[0].plot(t[window], 1e3 * cop[window, 0], label=f"CoP x, {label}")
        if r["stabiliser"]:
            zd = np.asarray(s["zmp_desired"])
            axes[0].plot(t[window], 1e3 * zd[window, 0], "--", label="desired ZMP x")
        else:
            zm = np.asarray(s["zmp_model"])
            axes[0].plot(t[window], 1e3 * zm[window, 0], ":", label="model ZMP x")
        axes[1].plot(t, np.degrees(np.asarray(s["base_tilt"])), label=label)
    axes[0].set_ylabel("x [mm]")
    axes[0].legend(fontsize=7)
    axes[1].set_ylabel("base tilt [deg]")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(fontsize=7)
    axes[0].set_title("front push, 5.5 N s at 5.5 s")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--figure", action="store_true")
    a = ap.parse_args()
    names = [c for c in a.cases.split(",") if c]
    unknown = sorted(set(names) - set(CASES))
    if unknown:
        ap.error(f"unknown cases {unknown} (cases: {', '.join(CASES)})")
    jobs = [(n, CASES[n], on) for n in names for on in (False, True)]
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        rows = list(pool.map(run_case, jobs))
    a.out.mkdir(parents=True, exist_ok=True)
    if a.figure:
        figure(rows, a.out / "stabiliser_front_push.png")
    for r in rows:
        r.pop("series", None)
    (a.out / "stabiliser_study.json").write_text(json.dumps(rows, indent=1))
    print("| case | stabiliser | outcome | cop_tracking_rms_mm (x, y) | stabiliser ms/tick |")
    print("| --- | --- | --- | --- | --- |")
    for r in rows:
        outcome = f"falls at {r['fall_time']:.2f} s" if r["fallen"] else "walks"
        x, y = r["cop_tracking_rms_mm"]
        ms = r["ms_per_tick"].get("stabiliser")
        cost = f"{ms:.3f}" if ms is not None else "-"
        on = "on" if r["stabiliser"] else "off"
        print(f"| {r['case']} | {on} | {outcome} | {x:.1f}, {y:.1f} | {cost} |")


if __name__ == "__main__":
    main()
