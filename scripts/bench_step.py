"""Per-step time of one constrained EPSAC step, every QP back-end, in one process.

The problem is the issue's: a 3-state SISO model (the cart-table, zc = 0.41 m, Ts = 5 ms),
N2 = 400, Nu = 10, input, input-rate and output bounds over the horizon (soft output
bounds: 800 rows), tracking a square-wave set-point with preview. Each back-end runs the
same closed loop; the first 20 steps are warm-up. Prints median and p99 per step and the
ratio to the default back-end (qpOASES) with row screening, and writes JSON.

    python scripts/bench_step.py --steps 1200 --out bench_step.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

import robust_mpc
from robust_mpc import Epsac, LinearModel, SolverError, available_backends, simulate


def cart_table(zc: float = 0.41, Ts: float = 0.005) -> LinearModel:
    return LinearModel.from_continuous(
        [[0, 1, 0], [0, 0, 1], [0, 0, 0]], [[0], [0], [1]], [[1, 0, -zc / 9.81]], Ts=Ts
    )


def run(
    solver: str, screening: bool, steps: int, warmup: int = 20, unconstrained_first: bool = True
) -> dict:
    m = cart_table()
    # a failed step applies the documented safe action and is counted, so that every
    # back-end runs the same 1000+ steps
    c = Epsac(
        m,
        N2=400,
        Nu=10,
        u_min=-50,
        u_max=50,
        du_min=-10,
        du_max=10,
        y_min=-0.05,
        y_max=0.05,
        solver=solver,
        screening=screening,
        unconstrained_first=unconstrained_first,
        on_failure="fallback",
        on_infeasible="fallback",
    )
    t = np.arange(steps + warmup) * m.Ts
    w = 0.04 * np.sign(np.sin(2 * np.pi * t / 1.2))
    W = np.concatenate([w, np.full(400, w[-1])])[:, None]
    t0 = time.perf_counter()
    try:
        r = simulate(c, m, steps=steps + warmup, setpoint=W, preview=True)
    except SolverError as exc:
        return {"solver": solver, "screening": screening, "error": str(exc)}
    wall = time.perf_counter() - t0
    st = r.solve_time[warmup:]
    return {
        "solver": solver,
        "screening": screening,
        "steps": steps,
        "median_ms": float(np.median(st) * 1e3),
        "p99_ms": float(np.percentile(st, 99) * 1e3),
        "max_ms": float(st.max() * 1e3),
        "loop_wall_s": wall,
        "unconstrained_first": unconstrained_first,
        "zmp_max_abs_m": float(np.abs(r.y_true).max()),
        "statuses": sorted({s.value for s in r.status}),
        "failed_steps": int(np.sum(r.flags["fallback"])),
    }


def _run_in_child(queue, solver: str, screening: bool, steps: int, uf: bool) -> None:
    queue.put(run(solver, screening, steps, unconstrained_first=uf))


def run_with_timeout(
    solver: str, screening: bool, steps: int, timeout: float, uf: bool = True
) -> dict:
    """One case in a child process, so that a back-end that hangs is reported, not waited for."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_run_in_child, args=(queue, solver, screening, steps, uf))
    proc.start()
    proc.join(timeout)
    if proc.is_alive():
        proc.kill()
        proc.join()
        return {
            "solver": solver,
            "screening": screening,
            "error": f"timeout: more than {timeout:g} s for {steps} steps",
        }
    return (
        queue.get()
        if not queue.empty()
        else {"solver": solver, "screening": screening, "error": "child failed"}
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--steps", type=int, default=1200, help="timed steps per back-end (>= 1000 for the issue)"
    )
    ap.add_argument("--out", type=Path, default=Path("bench_step.json"))
    ap.add_argument("--solvers", nargs="*", default=None, help="back-ends (default: all available)")
    ap.add_argument(
        "--timeout",
        type=float,
        default=180.0,
        help="seconds per case before it is reported as hung",
    )
    args = ap.parse_args(argv)
    solvers = args.solvers or available_backends()
    print(
        f"{'solver':10s} {'screening':>9s} {'LS first':>8s} {'median ms':>10s} {'p99 ms':>8s}"
        f" {'x base':>7s} {'failed':>6s}  statuses",
        flush=True,
    )
    rows: list[dict] = []
    # the first row is the baseline of the ratios: the defaults (qpOASES, screening, LS first)
    cases = [("qpoases", True, True), ("qpoases", True, False), ("qpoases", False, False)]
    cases += [(s, scr, True) for s in solvers if s != "qpoases" for scr in (True, False)]
    # one untimed run of the baseline first: on this kind of VM the first case of a run was
    # 20-60 % slower than the same case repeated (0.20-0.27 against 0.16-0.17 ms)
    run_with_timeout(*cases[0][:2], min(args.steps, 300), args.timeout, cases[0][2])
    for solver, screening, uf in cases:
        r = run_with_timeout(solver, screening, args.steps, args.timeout, uf)
        rows.append(r)
        if "error" in r:
            print(
                f"{r['solver']:10s} {str(r['screening']):>9s} {str(uf):>8s}  "
                f"failed: {r['error'][:60]}",
                flush=True,
            )
            continue
        r["ratio_to_baseline"] = r["median_ms"] / rows[0]["median_ms"]
        print(
            f"{r['solver']:10s} {str(r['screening']):>9s} {str(uf):>8s} "
            f"{r['median_ms']:10.3f} {r['p99_ms']:8.3f} {r['ratio_to_baseline']:7.2f} "
            f"{r['failed_steps']:6d}  {','.join(r['statuses'])}",
            flush=True,
        )
    out = {
        "benchmark": "epsac_step_N2_400_Nu_10_constrained",
        "baseline": "qpoases with row screening and the unconstrained optimum first (the defaults)",
        "robust_mpc": robust_mpc.__version__,
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "system": platform.platform(),
        },
        "results": rows,
    }
    args.out.write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
