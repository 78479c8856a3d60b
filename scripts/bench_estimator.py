"""Per-tick cost of the sensors, the state estimator and the contact detection.

Runs a short walk of the default spec (no push) and times, every tick, the sensor model
(``Sensors.read``) and the estimator with its contact detector (``StateEstimator.update``)
as the walker calls them. Prints the median and the 99th percentile per tick [ms] and
writes them to a JSON file.

    python scripts/bench_estimator.py [--steps 4] [--out estimator_cost.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4, help="advancing steps of the walk")
    parser.add_argument("--out", default="estimator_cost.json", help="JSON file written")
    args = parser.parse_args()

    from robust_mpc.problems import coman_walk
    from robust_mpc.walking.spec import WalkSpec

    ctx = coman_walk.build(
        WalkSpec().with_values({"gait.n_steps": args.steps, "push.kind": "none"})
    )
    sensing = ctx.walker.sensing
    read, update = sensing.sensors.read, sensing.estimator.update
    cost: dict[str, list[float]] = {"sensors": [], "estimator": []}

    def timed_read(truth):
        t0 = time.perf_counter()
        out = read(truth)
        cost["sensors"].append(time.perf_counter() - t0)
        return out

    def timed_update(readings):
        t0 = time.perf_counter()
        out = update(readings)
        cost["estimator"].append(time.perf_counter() - t0)
        return out

    sensing.sensors.read = timed_read
    sensing.estimator.update = timed_update
    log = ctx.walker.run()
    total = np.array(cost["sensors"]) + np.array(cost["estimator"])
    result = {"ticks": len(total), "fallen": bool(log.fallen)}
    for name, values in (*cost.items(), ("total", total)):
        v = 1e3 * np.asarray(values)
        result[f"{name}_median_ms"] = float(np.median(v))
        result[f"{name}_p99_ms"] = float(np.percentile(v, 99))
    result["walk_ms_per_tick"] = {
        k: 1e3 * v / max(1, log.timing["ticks"])
        for k, v in log.timing.items()
        if k not in ("ticks", "plan_evaluations")
    }
    # the machine's load in the same run: the IK's share (0.59 ms per tick on an idle core)
    ik = result["walk_ms_per_tick"].get("ik")
    if ik:
        result["total_over_ik_mean"] = float(np.mean(total) * 1e3 / ik)
        print(f"sensors + estimator per tick / IK per tick: {result['total_over_ik_mean']:.2f}")
    for key in ("sensors", "estimator", "total"):
        print(
            f"{key:9s} median {result[f'{key}_median_ms']:.3f} ms, "
            f"p99 {result[f'{key}_p99_ms']:.3f} ms per tick"
        )
    with open(args.out, "w") as fh:
        json.dump(result, fh, indent=2)
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
