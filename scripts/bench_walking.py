"""Per-step time of the constrained walking step (N2 = 400, Nu = 10) per QP back-end.

Usage::

    python scripts/bench_walking.py [--out bench_walking.json] [--samples N] [--full-samples M]
                                    [--solvers a,b | --all-backends] [--full-solvers a,b]
                                    [--budget S] [--smoke]

The default run (qpOASES and DAQP, 800 replayed samples, 40 samples of the 400-jerk QP)
takes about a minute on 2 cores; ``--all-backends`` sweeps every available back-end (long:
some back-ends need the whole budget per case). One run, one machine, so that the ratios
mean something:

1. a closed-loop walk of ``combo/feedforward+bounds+eq16`` (preview ``u_base``, the
   paper's 10 moves, 800 soft support-bound rows per axis, eq. 16) records the plant
   states; every generator below is replayed on those states and its x-axis EPSAC step
   (``Epsac.step``) is timed (the y-axis step is skipped);
2. per back-end, that EPSAC step with the QP solved at every step (``qp_every_step``,
   ``unconstrained_first=False``) and with the unconstrained-first shortcut
   (``unconstrained_first``: the unconstrained optimum is returned when it satisfies every
   row, exact; the library's default), and the same for the paper's moves with the
   support bounds and the held base (``add/support-bounds``: the bounds are active, so the
   back-end is called at most steps; replayed on its own walk, recorded with qpOASES);
3. Kajita's preview control (the preview generator's ``jerk``, both axes in one call);
4. the full-horizon QP: 400 free jerks (``EpsacMoves(400)``), the same 800 soft ZMP rows,
   on the first ``--full-samples`` samples of the walk, also both ways.

Every case has a wall-time budget (``--budget``): a back-end too slow for it reports the
samples it did (``complete: false``). Prints medians and p99s and writes them to JSON with
the ratios 400-jerk QP / EPSAC, each naming the shortcut it relies on.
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

import robust_mpc
from robust_mpc import available_backends
from robust_mpc.problems import cart_table as ct
from robust_mpc.walking.loop import WalkingResult, simulate

DEFAULT_SOLVERS = ("qpoases", "daqp")
MODES = (("qp_every_step", False), ("unconstrained_first", True))


def _stats(times: np.ndarray) -> dict[str, float]:
    t = np.asarray(times) * 1e3
    return {
        "median_ms": float(np.median(t)),
        "p99_ms": float(np.percentile(t, 99)),
        "max_ms": float(t.max()),
        "samples": int(t.size),
    }


def replay(
    gen: Any, res: WalkingResult, ref: Any, n: int, budget: float = np.inf
) -> tuple[np.ndarray, dict[str, int]]:
    """Time the x-axis Epsac.step of generator ``gen`` replayed on the states of ``res``
    (windows from the reference ``ref``); stops after ``budget`` seconds of wall time (the
    times of the samples done are returned)."""
    H = gen.horizon
    pad = lambda a: np.vstack([a, np.repeat(a[-1:], H + 1, axis=0)])  # noqa: E731
    rp, bp = pad(ref.zmp_reference), pad(ref.zmp_bounds)
    gen.reset(np.asarray(res.state[0]))
    c, cy = gen.controllers
    times = np.empty(n)
    counts: dict[str, int] = {}
    orig = c.step
    last: list[Any] = [0.0, None]

    def timed(*args: Any, **kw: Any) -> Any:
        t0 = time.perf_counter()
        r = orig(*args, **kw)
        last[0] = time.perf_counter() - t0
        last[1] = r
        counts[r.status.value] = counts.get(r.status.value, 0) + 1
        return r

    # instrumentation: a built controller refuses attribute writes, its step is wrapped here
    object.__setattr__(c, "step", timed)
    # the y axis is not timed: it returns the x axis' result (the replayed states are recorded,
    # the jerks are not applied), which halves the run
    object.__setattr__(cy, "step", lambda *args, **kw: last[1])
    t_end = time.perf_counter() + budget
    done = n
    try:
        for k in range(n):
            X, z = np.asarray(res.state[k]), np.asarray(res.zmp[k])
            gen.jerk(X, rp[k : k + H + 1], bp[k : k + H + 1], zmp=z)
            times[k] = last[0]
            if time.perf_counter() > t_end:
                done = k + 1
                break
    finally:
        del c.step, cy.step
    return times[:done], dict(counts)


def _case(gen: Any, res: WalkingResult, ref: Any, n: int, budget: float) -> dict[str, Any]:
    t, counts = replay(gen, res, ref, n, budget)
    first = float(t[0] * 1e3) if t.size else None
    return {**_stats(t), "first_ms": first, "status_counts": counts, "complete": bool(t.size == n)}


def _ratios(out: dict[str, Any]) -> dict[str, Any]:
    """400-jerk QP median over EPSAC median, per back-end, naming the shortcut used."""
    full = out["full_qp"]
    ratios: dict[str, Any] = {}
    for solver, d in out["epsac"].items():
        if solver not in full:
            continue
        f = full[solver]
        ratios[solver] = {}
        for name, fk, ek, shortcut in (
            ("every_step_over_epsac_every_step", "qp_every_step", "qp_every_step",
             "none: the QP is solved at every step on both sides"),
            ("every_step_over_epsac_unconstrained_first", "qp_every_step",
             "unconstrained_first", "unconstrained-first on the EPSAC side only"),
            ("unconstrained_first_over_epsac_unconstrained_first", "unconstrained_first",
             "unconstrained_first", "unconstrained-first on both sides"),
        ):  # fmt: skip
            ratios[solver]["full_qp_" + name] = {
                "value": f[fk]["median_ms"] / d[ek]["median_ms"],
                "shortcut": shortcut,
                "complete": f[fk]["complete"] and d[ek]["complete"],
            }
    return ratios


def run(
    samples: int | None,
    full_samples: int,
    solvers: list[str],
    full_solvers: list[str] | None = None,
    budget: float = np.inf,
) -> dict[str, Any]:
    params = ct.PARAMS
    plan = ct.gait_plan(params)
    ref = plan.reference(params.Ts)
    n = ref.n_samples if samples is None else min(samples, ref.n_samples)
    cfg = ct.configuration("combo/feedforward+bounds+eq16")
    rec, _, _ = ct.run_configuration(cfg, "nominal", params, n_samples=n)
    cfg2 = ct.configuration("add/support-bounds")
    rec2 = simulate(
        ct.build_controller(cfg2, params, solver="qpoases"),
        ref,
        plant_zc=params.model_zc,
        n_samples=n,
    )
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
            "full_qp_samples": min(full_samples, n),
            "axis": "x",
            "budget_s": budget,
        },
        "epsac": {},
        "epsac_active_bounds": {},
        "full_qp": {},
    }
    for solver in solvers:
        for label, uf in MODES:
            for key, conf, walk in (("epsac", cfg, rec), ("epsac_active_bounds", cfg2, rec2)):
                gen = ct.build_controller(conf, params, solver=solver, unconstrained_first=uf)
                out[key].setdefault(solver, {})[label] = _case(gen, walk, ref, n, budget)
    pv = simulate(ct.build_preview(params), ref, plant_zc=params.model_zc, n_samples=n)
    out["preview"] = {**_stats(pv.step_time), "note": "the preview generator, both axes"}
    full = ct.Configuration("full-horizon-qp", zmp_bounds="support")
    big = ct.with_params(Nu=params.N2)
    for solver in full_solvers or solvers:
        for label, uf in MODES:
            gen = ct.build_controller(full, big, solver=solver, unconstrained_first=uf)
            out["full_qp"].setdefault(solver, {})[label] = _case(
                gen, rec, ref, min(full_samples, n), budget
            )
    out["ratios"] = _ratios(out)
    return out


def _print(res: dict[str, Any], solvers: list[str]) -> None:
    def cell(d: dict[str, Any] | None) -> str:
        if d is None:
            return f"{'-':>19s}"
        star = "" if d.get("complete", True) else "*"
        return f"{d['median_ms']:9.3f}/{d['p99_ms']:<8.3f}{star:1s}"

    print("median/p99 [ms] of the x-axis EPSAC step (* = stopped by the budget)")
    head = f"{'back-end':9s} {'EPSAC, QP every step':>19s} {'EPSAC, uncons.-first':>19s}"
    print(head + f" {'active bds, QP every':>19s} {'active, uncons.-1st':>19s}")
    for s in solvers:
        e, a = res["epsac"][s], res["epsac_active_bounds"][s]
        print(
            f"{s:9s} {cell(e['qp_every_step'])} {cell(e['unconstrained_first'])} "
            f"{cell(a['qp_every_step'])} {cell(a['unconstrained_first'])}"
        )
    print(f"preview   {res['preview']['median_ms']:.4f}/{res['preview']['p99_ms']:.4f} (both axes)")
    print("400-jerk QP (same 800 soft rows):")
    for s, d in res["full_qp"].items():
        print(
            f"{s:9s} QP every step {cell(d['qp_every_step'])}   "
            f"uncons.-first {cell(d['unconstrained_first'])}"
        )
    print("ratios 400-jerk QP median / EPSAC median:")
    for s, d in res["ratios"].items():
        for name, r in d.items():
            warn = "" if r["complete"] else "  (a case stopped by the budget: not meaningful)"
            print(f"{s:9s} {r['value']:8.1f}x  {name}  [{r['shortcut']}]{warn}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=Path("bench_walking.json"), help="JSON file to write"
    )
    parser.add_argument("--samples", type=int, default=800, help="replayed samples (800)")
    parser.add_argument(
        "--full-samples", type=int, default=40, help="samples of the 400-variable QP (40)"
    )
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--solvers", default=None, help="comma-separated back-ends (default: qpoases,daqp)"
    )
    group.add_argument(
        "--all-backends", action="store_true", help="every available back-end (long)"
    )
    parser.add_argument(
        "--full-solvers", default=None, help="back-ends of the 400-variable QP (default: qpoases)"
    )
    parser.add_argument(
        "--budget",
        type=float,
        default=30.0,
        help="wall-time budget per back-end and case [s] (30); a case that runs out reports "
        "the samples done",
    )
    parser.add_argument("--smoke", action="store_true", help="tiny run for CI")
    args = parser.parse_args(argv)
    avail = list(available_backends())
    if args.all_backends:
        solvers = avail
    elif args.solvers:
        solvers = args.solvers.split(",")
    else:
        solvers = [s for s in DEFAULT_SOLVERS if s in avail]
    unknown = sorted(set(solvers) - set(avail))
    if unknown:
        parser.error(f"unknown or unavailable back-ends {unknown}; available: {avail}")
    samples, full = args.samples, args.full_samples
    if args.smoke:
        samples, full = 30, 3
    if full < 1 or samples < 1:
        parser.error("--samples and --full-samples must be >= 1")
    if not args.budget > 0:
        parser.error("--budget must be > 0 seconds")
    full_solvers = args.full_solvers.split(",") if args.full_solvers else ["qpoases"]
    t0 = time.perf_counter()
    res = run(samples, full, solvers, full_solvers, args.budget)
    res["wall_s"] = time.perf_counter() - t0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2, sort_keys=True))
    _print(res, solvers)
    print(f"wrote {args.out} ({res['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
