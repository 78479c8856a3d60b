"""Push-recovery curve: the largest push survived, with and without step adaptation,
EPSAC vs Robust EPSAC (and preview control), over push directions.

    python scripts/push_sweep.py --out sweep.json [--impulses 1 2 3 4 5 6 8] \
        [--directions 0 90 180 270] [--controllers robust-epsac epsac preview] \
        [--mode impulse|projectile] [--steps 16] [--jobs N]

Each episode is one ``problems.coman_walk`` run (impulse mode by default: a constant force
on the torso for 10 ms; ``--mode projectile`` throws the 0.5 kg ball with the speed that
gives the impulse, ``speed = impulse / mass``). Episodes run in parallel over the cores
(``multiprocessing``). The JSON lists every episode (fallen, fall time, steps, largest
step change) and, per (controller, adaptation, direction), the largest impulse survived
with every smaller one survived too.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import time
from multiprocessing import Pool


def _episode(job):
    from robust_mpc.problems import coman_walk as cw

    ctrl, adapt, direction, impulse, mode, steps, push_time = job
    d = (math.cos(math.radians(direction)), math.sin(math.radians(direction)))
    kw = dict(
        controller=ctrl, adaptation=adapt, n_steps=steps, push_time=push_time, push_direction=d
    )
    if impulse <= 0:
        kw["push"] = "none"
    elif mode == "impulse":
        kw.update(push="impulse", push_impulse=impulse)
    else:
        kw.update(push="projectile", push_speed=impulse / 0.5, push_mass=0.5)
    t0 = time.perf_counter()
    log, ctx, wall = cw.run(cw.WalkScenario(**kw))
    m = cw.metrics(log, ctx, wall)
    return {
        "controller": ctrl,
        "adaptation": adapt,
        "direction_deg": direction,
        "impulse": impulse,
        "mode": mode,
        "fallen": m["fallen"],
        "fall_time": m["fall_time"],
        "steps_walked": m["steps_walked"],
        "step_length_change_max": m["step_length_change_max"],
        "wall_s": time.perf_counter() - t0,
    }


def summarise(results):
    out = []
    keys = sorted({(r["controller"], r["adaptation"], r["direction_deg"]) for r in results})
    for c, a, d in keys:
        rs = sorted(
            (
                r
                for r in results
                if (r["controller"], r["adaptation"], r["direction_deg"]) == (c, a, d)
            ),
            key=lambda r: r["impulse"],
        )
        best = 0.0
        for r in rs:
            if r["fallen"]:
                break
            best = r["impulse"]
        out.append(
            {
                "controller": c,
                "adaptation": a,
                "direction_deg": d,
                "largest_impulse_survived": best,
                "survived": [r["impulse"] for r in rs if not r["fallen"]],
                "fell": [r["impulse"] for r in rs if r["fallen"]],
            }
        )
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="push_sweep.json")
    p.add_argument("--impulses", type=float, nargs="+", default=[0, 2, 3, 4, 5.5, 7, 9])
    p.add_argument("--directions", type=float, nargs="+", default=[0.0])
    p.add_argument("--controllers", nargs="+", default=["robust-epsac", "epsac"])
    p.add_argument("--mode", choices=("impulse", "projectile"), default="impulse")
    p.add_argument("--steps", type=int, default=16)
    p.add_argument("--push-time", type=float, default=5.5)
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = p.parse_args(argv)
    jobs = [
        (c, a, d, i, args.mode, args.steps, args.push_time)
        for c, a, d, i in itertools.product(
            args.controllers, (True, False), args.directions, args.impulses
        )
    ]
    t0 = time.perf_counter()
    with Pool(args.jobs) as pool:
        results = pool.map(_episode, jobs)
    summary = summarise(results)
    doc = {
        "episodes": results,
        "summary": summary,
        "jobs": args.jobs,
        "wall_s": time.perf_counter() - t0,
        "args": vars(args),
    }
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=2)
    for s in summary:
        print(
            f"{s['controller']:13s} adaptation={str(s['adaptation']):5s} dir={s['direction_deg']:5.0f} "
            f"largest survived {s['largest_impulse_survived']:.1f} N s"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
