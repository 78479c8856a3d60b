"""Per-step time of the constrained walking step (N2 = 400, Nu = 10) for every QP back-end.

Usage::

    python scripts/bench_walking.py --out FILE.json [--samples N] [--full-samples M] [--smoke]

One run, one machine, so that the ratios mean something:

1. a closed-loop walk of ``combo/feedforward+bounds+eq16`` (preview ``u_base``, the
   paper's 10 moves, 800 soft support-bound rows per axis, eq. 16) records the plant
   states; every controller below is replayed on those states, x axis, in order;
2. the EPSAC step (``Epsac.step``) of that problem for every available back-end, as the
   library stands (``library``) and with the unconstrained-first check
   (``unconstrained_first``, exact; see docs/walking_epsac.md), and the same for the
   paper's moves with the support bounds and the held base (``add/support-bounds``: the
   bounds are active, so the back-end is called at most steps; replayed on its own walk,
   recorded once with qpOASES);
3. Kajita's preview controller (``PreviewController.step``, both axes in one call);
4. the full-horizon QP: 400 free jerks (``EpsacMoves(400)``), the same 800 soft ZMP rows,
   on the first ``--full-samples`` samples of the walk.

Every case has a wall-time budget (``--budget``, 60 s): a back-end too slow for it reports
the samples it did (``complete: false``), so that one run covers every back-end.

Writes a JSON with medians, p99s and the ratios full-QP / EPSAC.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from robust_mpc.problems import cart_table as ct

import robust_mpc
from robust_mpc import available_backends
from robust_mpc.walking.zmp_mpc import simulate_walking


def _stats(times: np.ndarray) -> dict[str, float]:
    t = np.asarray(times) * 1e3
    return {
        "median_ms": float(np.median(t)),
        "p99_ms": float(np.percentile(t, 99)),
        "max_ms": float(t.max()),
        "samples": int(t.size),
    }


def replay(
    zmp_ctrl: Any, res: Any, traj: Any, n: int, budget: float = np.inf
) -> tuple[np.ndarray, dict[str, int]]:
    """Time the x-axis Epsac.step of ``zmp_ctrl`` replayed on the states of ``res``; stops
    after ``budget`` seconds of wall time (the times of the samples done are returned)."""
    zmp_ctrl.reset(np.asarray(res.state[0]))
    c = zmp_ctrl.controllers[0]
    times = np.empty(n)
    counts: dict[str, int] = {}
    orig = c.step

    def timed(*args: Any, **kw: Any) -> Any:
        t0 = time.perf_counter()
        r = orig(*args, **kw)
        timed.last = time.perf_counter() - t0  # type: ignore[attr-defined]
        counts[r.status.value] = counts.get(r.status.value, 0) + 1
        return r

    c.step = timed  # type: ignore[method-assign]
    t_end = time.perf_counter() + budget
    done = n
    try:
        for k in range(n):
            zmp_ctrl.step(k, np.asarray(res.state[k]), np.asarray(res.zmp[k]), traj)
            times[k] = timed.last  # type: ignore[attr-defined]
            if time.perf_counter() > t_end:
                done = k + 1
                break
    finally:
        del c.step
    return times[:done], {k: v for k, v in counts.items()}


def run(
    samples: int | None,
    full_samples: int,
    solvers: list[str],
    full_solvers: list[str] | None = None,
    budget: float = np.inf,
) -> dict[str, Any]:
    params = ct.PARAMS
    plan = ct.gait_plan(params)
    traj = plan.sample(params.Ts)
    cfg = ct.configuration("combo/feedforward+bounds+eq16")
    ref_res, _, _ = ct.run_configuration(cfg, "nominal", params)
    n = traj.n_samples if samples is None else min(samples, traj.n_samples)
    out: dict[str, Any] = {
        "machine": {
            "python": platform.python_version(),
            "platform": platform.platform(),
            "processor": platform.processor(),
            "robust_mpc": robust_mpc.__version__,
            "numpy": np.__version__,
        },
        "problem": {
            "N2": params.N2,
            "Nu": params.Nu,
            "Ts": params.Ts,
            "output_rows": 2 * params.N2,
            "soft": True,
            "replayed_samples": n,
            "axis": "x",
        },
        "epsac": {},
        "epsac_active_bounds": {},
    }
    # the paper's moves with the support bounds and the held base: bounds active at most
    # steps; its closed loop recorded once (qpOASES), every back-end replayed on it
    cfg2 = ct.configuration("add/support-bounds")
    ref_res2 = simulate_walking(
        ct.build_controller(cfg2, params, solver="qpoases"),
        traj,
        plant_zc=params.zc_model,
        n_samples=n,
    )
    for solver in solvers:
        for label, uf in (("library", False), ("unconstrained_first", True)):
            for key, conf, rec in (
                ("epsac", cfg, ref_res),
                ("epsac_active_bounds", cfg2, ref_res2),
            ):
                c = ct.build_controller(conf, params, solver=solver, unconstrained_first=uf)
                t, counts = replay(c, rec, traj, n, budget)
                out[key].setdefault(solver, {})[label] = {
                    **_stats(t),
                    "status_counts": counts,
                    "complete": bool(t.size == n),
                }
    # preview control
    gains = ct.preview_gains(params)
    tp = ct.preview_step_times(gains, ref_res, params)[:n]
    out["preview"] = {**_stats(tp), "note": "both axes in one call"}
    # the full-horizon QP: 400 free jerks, same soft ZMP rows
    full = ct.Configuration("full-horizon-qp", zmp_bounds="support")
    big = ct.with_params(Nu=params.N2)
    out["full_qp"] = {}
    for solver in full_solvers or solvers:
        c = ct.build_controller(full, big, solver=solver, unconstrained_first=False)
        t, counts = replay(c, ref_res, traj, min(full_samples, n), budget)
        out["full_qp"][solver] = {**_stats(t), "status_counts": counts}
    # ratios, same run
    best_full = min(v["median_ms"] for v in out["full_qp"].values())
    out["ratios"] = {
        solver: {
            label: {
                "full_qp_best_median_over_epsac_median": best_full / v["median_ms"],
                "full_qp_same_backend_median_over_epsac_median": out["full_qp"][solver]["median_ms"]
                / v["median_ms"]
                if solver in out["full_qp"]
                else None,
                "epsac_median_over_preview_median": v["median_ms"] / out["preview"]["median_ms"],
            }
            for label, v in d.items()
        }
        for solver, d in out["epsac"].items()
    }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    parser.add_argument(
        "--samples", type=int, default=None, help="replayed samples (default: the whole walk)"
    )
    parser.add_argument(
        "--full-samples", type=int, default=100, help="samples of the 400-variable QP"
    )
    parser.add_argument(
        "--solvers", default=None, help="comma-separated back-ends (default: all available)"
    )
    parser.add_argument(
        "--full-solvers",
        default=None,
        help="back-ends of the 400-variable QP (default: as --solvers)",
    )
    parser.add_argument(
        "--budget",
        type=float,
        default=60.0,
        help="wall-time budget per back-end and case [s]; a case that runs out reports the samples done",
    )
    parser.add_argument("--smoke", action="store_true", help="tiny run for CI")
    args = parser.parse_args(argv)
    solvers = args.solvers.split(",") if args.solvers else list(available_backends())
    samples, full = (args.samples, args.full_samples)
    if args.smoke:
        samples, full, solvers = 30, 3, (solvers if args.solvers else ["qpoases", "daqp"])
    if full < 1 or (samples is not None and samples < 1):
        parser.error("--samples and --full-samples must be >= 1")
    if not args.budget > 0:
        parser.error("--budget must be > 0 seconds")
    full_solvers = args.full_solvers.split(",") if args.full_solvers else None
    res = run(samples, full, solvers, full_solvers, args.budget)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2, sort_keys=True))
    print(
        f"{'back-end':10s} {'EPSAC lib med/p99 [ms]':>24s} {'uncons.-first med/p99':>24s} {'full QP med/p99':>20s}"
    )
    for s in solvers:
        e, u = res["epsac"][s]["library"], res["epsac"][s]["unconstrained_first"]
        f = res["full_qp"].get(s)
        fs = f"{f['median_ms']:9.2f}/{f['p99_ms']:<9.2f}" if f else "-"
        print(
            f"{s:10s} {e['median_ms']:11.3f}/{e['p99_ms']:<11.3f} {u['median_ms']:11.3f}/{u['p99_ms']:<11.3f} {fs}"
        )
    print(f"preview    {res['preview']['median_ms']:.4f}/{res['preview']['p99_ms']:.4f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
