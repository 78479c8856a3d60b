"""Per-tick cost of the physics walk, per stage, against a baseline in the same session.

Usage::

    python scripts/bench_walk_tick.py [--runs N] [--steps N] [--baseline-python PATH]
                                      [--configs default,stabiliser] [--out FILE]

Every run is one walk of the default plan without a push (``push.kind = "none"``), in a
fresh process, through ``Walker.run`` (as ``robust-mpc walk`` runs it), its stage timers
read after every tick so that each stage's time is known per tick (the stages of
``metrics.json`` ``ms_per_tick``: plan,
generator, IK, feed-forward, physics, estimator, stabiliser; ``other`` is the rest of the
tick: the measurement, the fall check, the log, the swing). Two configurations: the
default walk (``default``) and the default walk with the stabiliser on (``stabiliser``).

The baseline:

* ``--baseline-python PATH``: the Python of another environment with the baseline
  library installed (e.g. a virtual environment of ``main``); its runs alternate with
  this library's (``ABBA`` order), so that a change of the machine's load hits both;
* without it, the baseline is this library's plain generator path
  (``CartTableGenerator(precompute_base=False)``: each axis controller filters its own
  base response) in the same alternation. Everything else is the same code then, so the
  ratio shows the precomputed base response only; the output says which baseline it is.

Prints, per configuration and variant, the median and p99 over all ticks of the ms per
tick of each stage, the mean ms per tick (what ``metrics.json`` reports; median over the
runs), the post-processing of the log per tick, the real-time factor (simulated time over
the wall time of ``Walker.run``, as ``robust-mpc walk`` reports it, and of the loop
alone; medians over the runs) and the ratio to the baseline; the largest difference of
the final joint configuration between the two variants (the numbers must agree: the
speed-ups do not change what the controller does), and ``uptime``. Writes everything to
JSON. With no options (3 runs of each, 16 steps) it takes a few minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

STAGES = (
    "plan",
    "generator",
    "ik",
    "feedforward",
    "physics",
    "estimator",
    "stabiliser",
    "other",
    "loop",
)
CONFIGS = {
    "default": {},
    "stabiliser": {"stabiliser.enabled": True},
}


# ---------------------------------------------------------------------- one walk (worker)
def walk(values: dict[str, Any], *, plain: bool) -> dict[str, Any]:
    """One walk tick by tick; the per-tick time of each stage [ms] and the final state."""
    from robust_mpc.problems import coman_walk
    from robust_mpc.walking.spec import WalkSpec

    sc = coman_walk.resolved(WalkSpec().with_values(values))
    ctx = coman_walk.build(sc)
    w = ctx.walker
    if plain:
        gen = w.gen
        if not hasattr(gen, "precompute_base"):
            raise SystemExit("the plain path needs a generator with precompute_base")
        gen.precompute_base = False
    duration = ctx.plan.duration if sc.plant.duration is None else sc.plant.duration
    K = int(round(duration / w.Ts))
    keys = [k for k in STAGES if k not in ("other", "loop")]
    per_tick = {k: np.zeros(K) for k in STAGES}
    seen: dict[str, Any] = {"n": 0}
    start = w.start

    def started(n: int) -> Any:  # Walker.run's state, read after every tick
        seen["state"] = start(n)
        seen["before"] = [0.0] * len(keys)
        seen["t"] = time.perf_counter()
        return seen["state"]

    def on_tick(t: float, q: Any) -> None:
        now = time.perf_counter()
        k, timing = seen["n"], seen["state"].timing
        dt = now - seen["t"]
        staged = 0.0
        for i, s in enumerate(keys):
            v = timing.get(s, 0.0)
            per_tick[s][k] = 1e3 * (v - seen["before"][i])
            staged += v - seen["before"][i]
            seen["before"][i] = v
        per_tick["loop"][k] = 1e3 * dt
        per_tick["other"][k] = 1e3 * (dt - staged)
        seen["n"], seen["t"] = k + 1, time.perf_counter()

    w.start = started  # type: ignore[method-assign]
    t0 = time.perf_counter()
    log = w.run(sc.plant.duration, on_tick=on_tick)
    wall = time.perf_counter() - t0
    ticks = seen["n"]
    return {
        "ticks": ticks,
        "fell": bool(log.fallen),
        "wall_s": wall,
        "loop_s": float(log.timing["loop"]),
        "postprocess_s": float(log.timing.get("postprocess", 0.0)),
        "simulated_s": ticks * w.Ts,
        "per_tick_ms": {k: v[:ticks].tolist() for k, v in per_tick.items()},
        "q_final": np.asarray(w.q).tolist(),
    }


# ---------------------------------------------------------------------- driver
def _run_worker(python: str, values: dict[str, Any], plain: bool) -> dict[str, Any]:
    cmd = [python, str(Path(__file__).resolve()), "--worker", json.dumps(values)]
    if plain:
        cmd.append("--plain")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd="/", env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for s in STAGES:
        pooled = np.concatenate([np.asarray(r["per_tick_ms"][s]) for r in runs])
        means = [float(np.mean(r["per_tick_ms"][s])) for r in runs]
        out[s] = {
            "median_ms": float(np.median(pooled)),
            "p99_ms": float(np.percentile(pooled, 99)),
            "mean_ms": float(np.median(means)),
        }
    rtf = [r["simulated_s"] / r["wall_s"] for r in runs]
    rtf_loop = [r["simulated_s"] / r["loop_s"] for r in runs]
    post = [1e3 * r["postprocess_s"] / max(1, r["ticks"]) for r in runs]
    return {
        "stages": out,
        "postprocess_ms_per_tick": float(np.median(post)),
        "real_time_factor": float(np.median(rtf)),
        "real_time_factor_runs": rtf,
        "real_time_factor_loop": float(np.median(rtf_loop)),
        "fell": [r["fell"] for r in runs],
    }


def run(
    *,
    runs: int,
    steps: int | None,
    configs: list[str],
    baseline_python: str | None,
) -> dict[str, Any]:
    """Interleaved runs of this library and the baseline; the summary per configuration."""
    me = sys.executable
    base = baseline_python or me
    plain = baseline_python is None
    result: dict[str, Any] = {
        "baseline": (
            f"the library of {baseline_python}"
            if baseline_python
            else "this library's plain path (precompute_base=False): same process image, "
            "no same-process baseline of another version"
        ),
        "runs": runs,
        "steps": steps,
        "python": sys.version.split()[0],
        "machine": platform.platform(),
        "configs": {},
    }
    for name in configs:
        values: dict[str, Any] = {"push.kind": "none", **CONFIGS[name]}
        if steps is not None:
            values["gait.n_steps"] = steps
        got: dict[str, list[dict[str, Any]]] = {"this": [], "baseline": []}
        for i in range(runs):
            order = ("this", "baseline") if i % 2 == 0 else ("baseline", "this")
            for who in order:
                if who == "this":
                    got[who].append(_run_worker(me, values, False))
                else:
                    got[who].append(_run_worker(base, values, plain))
                print(f"  {name}: {who} run {i + 1}/{runs} done", file=sys.stderr, flush=True)
        q_this = np.asarray(got["this"][0]["q_final"])
        q_base = np.asarray(got["baseline"][0]["q_final"])
        summ = {who: _summary(r) for who, r in got.items()}
        summ["ratio_loop_mean"] = (
            summ["this"]["stages"]["loop"]["mean_ms"]
            / summ["baseline"]["stages"]["loop"]["mean_ms"]
        )
        summ["q_final_max_difference"] = (
            float(np.max(np.abs(q_this - q_base))) if q_this.shape == q_base.shape else None
        )
        result["configs"][name] = {"values": values, **summ}
    result["uptime"] = _uptime()
    return result


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return ""


def _print(res: dict[str, Any]) -> None:
    print(f"baseline: {res['baseline']}; {res['runs']} runs each, interleaved")
    for name, c in res["configs"].items():
        print(f"\n[{name}] {c['values']}")
        print(f"{'stage':<12}" + "".join(f"{h:>28}" for h in ("this", "baseline", "ratio")))
        print(f"{'':<12}" + f"{'median / p99 / mean ms':>28}" * 2 + f"{'(mean)':>28}")
        for s in STAGES:
            a, b = c["this"]["stages"][s], c["baseline"]["stages"][s]
            cell = lambda d: f"{d['median_ms']:.3f} / {d['p99_ms']:.3f} / {d['mean_ms']:.3f}"  # noqa: E731
            ratio = a["mean_ms"] / b["mean_ms"] if b["mean_ms"] > 0 else float("nan")
            print(f"{s:<12}{cell(a):>28}{cell(b):>28}{ratio:>28.3f}")
        a, b = c["this"], c["baseline"]
        print(
            f"{'postprocess':<12}{a['postprocess_ms_per_tick']:>28.3f}"
            f"{b['postprocess_ms_per_tick']:>28.3f}"
            f"{a['postprocess_ms_per_tick'] / max(1e-12, b['postprocess_ms_per_tick']):>28.3f}"
        )
        print(
            f"real-time factor (Walker.run, as robust-mpc walk): this "
            f"{a['real_time_factor']:.2f}, baseline {b['real_time_factor']:.2f}; loop only: "
            f"this {a['real_time_factor_loop']:.2f}, baseline {b['real_time_factor_loop']:.2f}"
        )
        print(
            f"fell: this "
            f"{c['this']['fell']}, baseline {c['baseline']['fell']}; final q max difference "
            f"{c['q_final_max_difference']}"
        )
    print(f"\nuptime: {res['uptime']}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="runs per variant (3)")
    parser.add_argument("--steps", type=int, default=None, help="gait.n_steps (the default)")
    parser.add_argument(
        "--baseline-python", default=None, help="Python of the baseline environment"
    )
    parser.add_argument(
        "--configs", default="default,stabiliser", help="comma-separated: default,stabiliser"
    )
    parser.add_argument("--out", default="bench_walk_tick.json", help="JSON output")
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--plain", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker is not None:
        print(json.dumps(walk(json.loads(args.worker), plain=args.plain)))
        return 0
    configs = [c for c in args.configs.split(",") if c]
    bad = [c for c in configs if c not in CONFIGS]
    if bad or args.runs < 1:
        parser.error(f"--configs must be among {sorted(CONFIGS)} and --runs >= 1 (got {bad})")
    res = run(
        runs=args.runs, steps=args.steps, configs=configs, baseline_python=args.baseline_python
    )
    _print(res)
    Path(args.out).write_text(json.dumps(res, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
