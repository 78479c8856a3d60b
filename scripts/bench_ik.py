"""Time per tick of the whole-body IK on the 10 s scripted COMAN walk at 5 ms.

The scripted walk of ``robust-mpc replay --demo`` with 16 steps (about 10.6 s, 2100 ticks
at Ts = 5 ms) is tracked by :class:`~robust_mpc.kinematics.WholeBodyIK` (COM, both soles,
upright torso, posture, joint limits). The first tick starts from the nominal posture and
is excluded from the statistics (it may take ``first_iterations``). Prints median, p99 and
max per tick, the fraction of ticks over the 5 ms sampling period and the tracking errors,
and writes JSON. Real time at 5 ms needs the median (and ideally the p99) below 5 ms.

    python scripts/bench_ik.py --repeat 3 --out bench_ik.json
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import numpy as np

import robust_mpc
from robust_mpc.kinematics import WholeBodyIK
from robust_mpc.robots import load
from robust_mpc.robots.coman.demo import demo_walk


def run(*, steps: int, dt: float, repeat: int) -> dict:
    robot = load("coman")
    walk = demo_walk(robot, steps=steps, dt=dt)
    ticks = []
    worst_com = worst_foot = 0.0
    for _ in range(repeat):
        ik = WholeBodyIK(
            robot.model,
            left_sole=robot.left_sole,
            right_sole=robot.right_sole,
            torso=robot.torso,
            q_nominal=robot.q_nominal,
        )
        traj = ik.track(walk.times, walk.com, walk.left, walk.right)
        ticks.append(np.asarray(traj.seconds)[1:])
        worst_com = max(worst_com, traj.worst_com_error)
        worst_foot = max(worst_foot, traj.worst_foot_error)
    ms = 1e3 * np.concatenate(ticks)
    return {
        "benchmark": "whole_body_ik_coman_scripted_walk",
        "robust_mpc": robust_mpc.__version__,
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "system": platform.platform(),
        },
        "walk": {"steps": steps, "dt_s": dt, "duration_s": float(walk.times[-1])},
        "repeat": repeat,
        "ticks_timed": int(ms.size),
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "max_ms": float(ms.max()),
        "mean_ms": float(ms.mean()),
        "fraction_over_dt": float(np.mean(ms > 1e3 * dt)),
        "worst_com_error_m": worst_com,
        "worst_foot_error_m": worst_foot,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=16, help="steps of the scripted walk")
    ap.add_argument("--dt", type=float, default=0.005, help="IK sampling period [s]")
    ap.add_argument("--repeat", type=int, default=3, help="runs of the whole walk")
    ap.add_argument("--out", type=Path, default=Path("bench_ik.json"), help="JSON results")
    args = ap.parse_args(argv)
    if args.steps < 1 or args.repeat < 1 or not args.dt > 0:
        ap.error(
            "--steps and --repeat must be >= 1 and --dt > 0 "
            f"(got steps={args.steps}, repeat={args.repeat}, dt={args.dt})"
        )
    r = run(steps=args.steps, dt=args.dt, repeat=args.repeat)
    print(
        f"{r['ticks_timed']} IK ticks ({r['walk']['duration_s']:.2f} s walk x {r['repeat']}): "
        f"median {r['median_ms']:.3f} ms, p99 {r['p99_ms']:.3f} ms, max {r['max_ms']:.3f} ms, "
        f"{100 * r['fraction_over_dt']:.2f} % over {1e3 * args.dt:g} ms; worst COM error "
        f"{1e3 * r['worst_com_error_m']:.4f} mm, worst foot error "
        f"{1e3 * r['worst_foot_error_m']:.4f} mm"
    )
    args.out.write_text(json.dumps(r, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
