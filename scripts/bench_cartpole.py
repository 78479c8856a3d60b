"""The peer benchmark: the cart-pole of ``robust_mpc.problems.cart_pole`` under every
controller, in one process.

Problem (see the module docstring of ``problems/cart_pole.py``): N = 50, Ts = 20 ms,
|F| <= 5 N, |x| <= 1 m, RK4 plant, 250 steps with a set-point change of the cart and a
kick on the pole; one quadratic cost (``Q |s - s_ref|^2 + R_F F^2``) that every
controller optimises over its horizon and that scores every closed loop.

Controllers (each gets the same model, horizon, bounds, weights and plant):

* ``epsac``: linear EPSAC on the exact linearisation about the upright (qpOASES, the
  unconstrained optimum tried first: the QP is skipped when it satisfies every bound);
* ``epsac-qp``: the same, with the QP solved at every step (``unconstrained_first=False``);
* ``nepsac``: NEPSAC on the nonlinear RK4 model (line-searched Gauss-Newton, warm-started
  from the previous solution, ``nepsac_tol=1e-4`` N);
* ``nepsac-tight``: the same with ``nepsac_tol=1e-8`` N;
* ``ipopt``: robust-mpc's ``solver="ipopt"`` (values-only single shooting, warm-started);
* ``qpmpc``: qpmpc's condensed QP of the same linear model, rebuilt and solved each step
  (``solve_mpc`` with DAQP, else quadprog), hard bounds;
* ``rockit``: rockit, multiple shooting on the same discrete RK4 map, IPOPT, compiled
  with ``to_function`` (expanded), warm-started with the previous solution;
* ``do-mpc``: do-mpc with the same discrete map (a discrete do-mpc model), IPOPT, its own
  warm start.

The peers run only when installed (``pip install -e ".[peers]"``); missing ones are
listed as skipped. The process uses one BLAS/OpenMP thread (set below before numpy is
imported, as docs/nepsac.md recommends for small problems on a shared machine).
Each of ``--repeats`` runs (default 5) builds the controllers anew and, with
``--order interleaved`` (the default), interleaves their closed loops sample by sample (at
each sample every controller steps once, the order reversed every other sample), so that
a burst of load from other processes hits all of them; ``--order sequential`` runs one
whole loop after the other. Prints, per controller, the median over the runs of the
per-step median (with its range), p95, p99, the CPU median and the closed-loop cost, and
the ratios against the baselines taken within each run (median and range over the runs),
and writes JSON::

    python scripts/bench_cartpole.py                       # bench_out/bench_cartpole.json
    python scripts/bench_cartpole.py --only epsac,nepsac --steps 60 --out /tmp/cp.json
    python scripts/bench_cartpole.py --repeats 3 --order sequential
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import importlib.metadata  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

import robust_mpc  # noqa: E402
from robust_mpc.problems import cart_pole as cp  # noqa: E402

#: every controller of the benchmark, in run order
CONTROLLERS = (
    "epsac",
    "epsac-qp",
    "nepsac",
    "nepsac-tight",
    "ipopt",
    "qpmpc",
    "rockit",
    "do-mpc",
)
#: the Python module each peer needs
PEER_MODULES = {"qpmpc": "qpmpc", "rockit": "rockit", "do-mpc": "do_mpc"}
#: (controller, baseline, what the ratio relies on)
RATIOS = (
    (
        "epsac",
        "qpmpc",
        "linear path; EPSAC skips the QP when the unconstrained optimum holds every bound "
        "(unconstrained-first), qpmpc rebuilds and solves its QP every step",
    ),
    ("epsac-qp", "qpmpc", "linear path, the QP solved at every step on both sides"),
    (
        "nepsac",
        "rockit",
        "nonlinear path; both warm-started from the previous solution; NEPSAC stops at "
        "max|dU| <= 1e-4 N, IPOPT at its tol 1e-8",
    ),
    ("nepsac-tight", "rockit", "as nepsac, NEPSAC stopping at max|dU| <= 1e-8 N"),
    ("nepsac", "do-mpc", "nonlinear path, as against rockit"),
    ("ipopt", "rockit", "both IPOPT, multiple shooting on the same map (robust-mpc at tol 1e-10)"),
)

Policy = Callable[[np.ndarray, float], tuple[float, Any]]


# ---------------------------------------------------------------------------- robust-mpc
def _epsac(kind: str, **options: Any) -> Callable[[], Policy]:
    def make() -> Policy:
        return cp.epsac_policy(cp.controller(kind, **options))

    return make


def _epsac_info(info: list[Any]) -> dict[str, Any]:
    statuses: dict[str, int] = {}
    for r in info:
        statuses[r.status.value] = statuses.get(r.status.value, 0) + 1
    its = np.array([r.iterations for r in info])
    last = np.array([r.last_change for r in info])
    return {
        "statuses": statuses,
        "converged_every_step": all(r.status.value != "not_converged" for r in info),
        "iterations_max": int(its.max()),
        "iterations_mean": float(its.mean()),
        "last_change_max": float(last.max()),
        "qp_iterations_mean": float(np.mean([max(r.qp_iterations, 0) for r in info])),
    }


# ---------------------------------------------------------------------------- peers
def _qpmpc() -> Policy:
    from qpmpc import MPCProblem, solve_mpc
    from qpsolvers import available_solvers

    solver = "daqp" if "daqp" in available_solvers else "quadprog"
    lin = cp.linear_model()
    A, B = np.asarray(lin.A), np.asarray(lin.B)
    C = np.array([[1.0, 0, 0, 0], [-1.0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]])
    D = np.array([[0.0], [0.0], [1.0], [-1.0]])
    e = np.array([cp.X_MAX, cp.X_MAX, cp.F_MAX, cp.F_MAX])
    N = cp.N
    # qpmpc's cost: w_u |U|^2 + w_x sum_{k<N} |x_k - ref|^2 + w_t |x_N - ref|^2 (x_0 fixed),
    # half of the benchmark's cost over s(t+1..t+N) and F(t..t+N-1) plus a constant

    def policy(x: np.ndarray, x_ref: float) -> tuple[float, Any]:
        goal = np.array([x_ref, 0.0, 0.0, 0.0])
        problem = MPCProblem(
            transition_state_matrix=A,
            transition_input_matrix=B,
            ineq_state_matrix=C,
            ineq_input_matrix=D,
            ineq_vector=e,
            nb_timesteps=N,
            terminal_cost_weight=cp.Q,
            stage_state_cost_weight=cp.Q,
            stage_input_cost_weight=cp.R_F,
            initial_state=x,
            goal_state=goal,
            target_states=np.tile(goal, N),
        )
        plan = solve_mpc(problem, solver=solver)
        if plan.inputs is None:
            raise RuntimeError("qpmpc found no solution")
        return float(plan.first_input[0]), solver

    return policy


def _discrete_map() -> ca.Function:
    return cp.nonlinear_model().F


def _rockit() -> Policy:
    import rockit

    F_map = _discrete_map()
    N = cp.N
    ocp = rockit.Ocp(T=N * cp.TS)
    s = ocp.state(4)
    F = ocp.control()
    s0 = ocp.parameter(4)
    ref = ocp.parameter()
    ocp.set_next(s, F_map(s, F))
    sref = ca.vertcat(ref, 0, 0, 0)
    # sum over the control grid k = 0..N-1 (s_0 is fixed) plus the terminal state
    ocp.add_objective(ocp.sum(cp.Q * ca.sumsqr(s - sref) + cp.R_F * F**2))
    ocp.add_objective(ocp.at_tf(cp.Q * ca.sumsqr(s - sref)))
    ocp.subject_to(-cp.F_MAX <= (F <= cp.F_MAX))
    ocp.subject_to(-cp.X_MAX <= (s[0] <= cp.X_MAX), include_first=False)
    ocp.subject_to(ocp.at_t0(s) == s0)
    ocp.solver(
        "ipopt",
        {"expand": True, "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"},
    )
    ocp.method(rockit.MultipleShooting(N=N))
    ocp.set_value(s0, np.zeros(4))
    ocp.set_value(ref, 0.0)
    fun = ocp.to_function(
        "rockit_mpc",
        [
            ocp.value(s0),
            ocp.value(ref),
            ocp.sample(s, grid="control")[1],
            ocp.sample(F, grid="control-")[1],
        ],
        [ocp.sample(s, grid="control")[1], ocp.sample(F, grid="control-")[1]],
    )
    guess = {"s": np.zeros((4, N + 1)), "F": np.zeros((1, N))}

    def policy(x: np.ndarray, x_ref: float) -> tuple[float, Any]:
        S, U = fun(x, x_ref, guess["s"], guess["F"])
        S, U = np.asarray(S), np.asarray(U).reshape(1, -1)
        guess["s"] = np.hstack([S[:, 1:], S[:, -1:]])
        guess["F"] = np.hstack([U[:, 1:], U[:, -1:]])
        return float(U[0, 0]), None

    return policy


def _do_mpc() -> Policy:
    import do_mpc

    F_map = _discrete_map()
    model = do_mpc.model.Model("discrete", "SX")
    s = model.set_variable("_x", "s", (4, 1))
    F = model.set_variable("_u", "F")
    ref = model.set_variable("_tvp", "ref")
    model.set_rhs("s", F_map(s, F))
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = cp.N
    mpc.settings.t_step = cp.TS
    mpc.settings.store_full_solution = False
    mpc.settings.nlpsol_opts = {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
    }
    sref = ca.vertcat(ref, 0, 0, 0)
    # lterm at k = 0..N-1 (s_0 fixed) plus mterm at N: the benchmark's cost + a constant
    mpc.set_objective(
        lterm=cp.Q * ca.sumsqr(s - sref) + cp.R_F * F**2, mterm=cp.Q * ca.sumsqr(s - sref)
    )
    mpc.set_rterm(F=0.0)
    mpc.bounds["lower", "_u", "F"] = -cp.F_MAX
    mpc.bounds["upper", "_u", "F"] = cp.F_MAX
    lo = np.array([-cp.X_MAX, -np.inf, -np.inf, -np.inf])
    hi = np.array([cp.X_MAX, np.inf, np.inf, np.inf])
    mpc.bounds["lower", "_x", "s"] = lo
    mpc.bounds["upper", "_x", "s"] = hi
    tvp = mpc.get_tvp_template()
    current = {"ref": 0.0}

    def tvp_fun(t_now: float) -> Any:
        tvp["_tvp", :, "ref"] = current["ref"]
        return tvp

    mpc.set_tvp_fun(tvp_fun)
    mpc.setup()
    first = {"done": False}

    def policy(x: np.ndarray, x_ref: float) -> tuple[float, Any]:
        current["ref"] = x_ref
        if not first["done"]:
            mpc.x0 = x
            mpc.set_initial_guess()
            first["done"] = True
        u = mpc.make_step(x.reshape(-1, 1))
        return float(np.asarray(u).ravel()[0]), None

    return policy


# ---------------------------------------------------------------------------- the run
def factories() -> dict[str, Callable[[], Policy]]:
    return {
        "epsac": _epsac("epsac"),
        "epsac-qp": _epsac("epsac", unconstrained_first=False),
        "nepsac": _epsac("nepsac", nepsac_tol=1e-4),
        "nepsac-tight": _epsac("nepsac", nepsac_tol=1e-8),
        "ipopt": _epsac("ipopt"),
        "qpmpc": _qpmpc,
        "rockit": _rockit,
        "do-mpc": _do_mpc,
    }


def available(name: str) -> bool:
    mod = PEER_MODULES.get(name)
    return mod is None or importlib.util.find_spec(mod) is not None


class _Loop:
    """One controller's closed loop, advanced one sample at a time (so that the loops of
    several controllers can be interleaved): the same plant, kick and clipping as
    :func:`robust_mpc.problems.cart_pole.run_closed_loop`."""

    def __init__(self, policy: Policy, scenario: cp.Scenario, plant: Any) -> None:
        self.policy = policy
        self.scenario = scenario
        self.plant = plant
        self.ref = scenario.reference()
        n = scenario.steps
        self.X = np.zeros((n + 1, 4))
        self.U = np.zeros(n)
        self.wall = np.zeros(n)
        self.cpu = np.zeros(n)
        self.info: list[Any] = []
        self.warnings = 0

    def step(self, t: int) -> None:
        sc = self.scenario
        if t == sc.t_kick:
            self.X[t, 3] += sc.kick
        x = self.X[t].copy()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            c0 = time.process_time()
            w0 = time.perf_counter()
            F, extra = self.policy(x, float(self.ref[t]))
            self.wall[t] = time.perf_counter() - w0
            self.cpu[t] = time.process_time() - c0
        self.warnings += len(caught)
        self.U[t] = float(np.clip(F, -cp.F_MAX, cp.F_MAX))
        self.info.append(extra)
        self.X[t + 1] = self.plant.step(self.X[t], [self.U[t]])


def _summary(name: str, loop: _Loop) -> dict[str, Any]:
    t = loop.wall * 1e3
    cost = cp.closed_loop_cost(loop.X, loop.U, loop.scenario)
    out: dict[str, Any] = {
        "median_ms": float(np.median(t)),
        "p95_ms": float(np.percentile(t, 95)),
        "p99_ms": float(np.percentile(t, 99)),
        "max_ms": float(t.max()),
        # CPU time of the process per step: the wall time less the waits for a loaded CPU
        "cpu_median_ms": float(np.median(loop.cpu) * 1e3),
        "first_ms": float(t[0]),
        "cost": cost,
        "max_abs_theta_rad": float(np.abs(loop.X[:, 2]).max()),
        "max_abs_x_m": float(np.abs(loop.X[:, 0]).max()),
        "final_x_m": float(loop.X[-1, 0]),
        "warnings": loop.warnings,
    }
    if name in ("epsac", "epsac-qp", "nepsac", "nepsac-tight", "ipopt"):
        out.update(_epsac_info(loop.info))
    if name == "qpmpc":
        out["qp_solver"] = loop.info[0]
    return out


def run_repeat(
    names: list[str],
    make: dict[str, Callable[[], Policy]],
    scenario: cp.Scenario,
    *,
    order: str = "interleaved",
) -> dict[str, dict[str, Any]]:
    """One run of every controller in ``names`` (each built anew, on its own plant).

    ``order="interleaved"``: at each sample every controller takes its step, the order
    reversed every other sample (A B C, C B A, ...), so that a burst of load from other
    processes hits every controller alike; ``"sequential"``: all steps of one controller,
    then the next.
    """
    plant = cp.nonlinear_model()
    loops = {n: _Loop(make[n](), scenario, plant) for n in names}
    if order == "interleaved":
        for t in range(scenario.steps):
            for n in names if t % 2 == 0 else names[::-1]:
                loops[n].step(t)
    else:
        for n in names:
            for t in range(scenario.steps):
                loops[n].step(t)
    return {n: _summary(n, loop) for n, loop in loops.items()}


def run_one(name: str, make: Callable[[], Policy], scenario: cp.Scenario) -> dict[str, Any]:
    """One controller alone (a repeat of :func:`run_repeat` with one name)."""
    return run_repeat([name], {name: make}, scenario)[name]


#: the per-step figures aggregated over repeats (median of the repeats, and their range)
_TIMES = ("median_ms", "p95_ms", "p99_ms", "cpu_median_ms")


def aggregate(runs: list[dict[str, dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    """Per controller: the first repeat's figures, with every timing replaced by the
    median over the repeats and its range (``<figure>_range``: [min, max]), the costs of
    the repeats (``cost_spread``: max - min; the runs are deterministic) and the
    per-repeat timings."""
    out: dict[str, dict[str, Any]] = {}
    for name in runs[0]:
        rows = [r[name] for r in runs]
        res = dict(rows[0])
        for key in _TIMES:
            vals = [row[key] for row in rows]
            res[key] = float(np.median(vals))
            res[f"{key}_range"] = [float(min(vals)), float(max(vals))]
        res["max_ms"] = float(max(row["max_ms"] for row in rows))
        costs = [row["cost"] for row in rows]
        res["cost_spread"] = float(max(costs) - min(costs))
        res["repeats"] = len(rows)
        res["per_repeat"] = [{k: row[k] for k in _TIMES} for row in rows]
        out[name] = res
    return out


def aggregate_ratios(runs: list[dict[str, dict[str, Any]]]) -> list[dict[str, Any]]:
    """The ratios of every repeat (:func:`ratios`, numbers of the same repeat), as the
    median over the repeats with the range (``<ratio>_range``) and the per-repeat values."""
    per = [ratios(r) for r in runs]
    out = []
    for i, row in enumerate(per[0]):
        agg = dict(row)
        for key in ("speedup_median", "speedup_p95", "speedup_cpu_median"):
            vals = [p[i][key] for p in per]
            agg[key] = float(np.median(vals))
            agg[f"{key}_range"] = [float(min(vals)), float(max(vals))]
            agg[f"{key}_per_repeat"] = [float(x) for x in vals]
        out.append(agg)
    return out


def ratios(results: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    for a, b, note in RATIOS:
        if a in results and b in results:
            ra, rb = results[a], results[b]
            rows.append(
                {
                    "controller": a,
                    "baseline": b,
                    "speedup_median": rb["median_ms"] / ra["median_ms"],
                    "speedup_p95": rb["p95_ms"] / ra["p95_ms"],
                    "speedup_cpu_median": rb["cpu_median_ms"] / ra["cpu_median_ms"],
                    "cost_ratio": ra["cost"] / rb["cost"],
                    "relies_on": note,
                }
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("bench_out") / "bench_cartpole.json")
    ap.add_argument(
        "--only",
        default=",".join(CONTROLLERS),
        help=f"comma-separated controllers among {', '.join(CONTROLLERS)}",
    )
    ap.add_argument("--steps", type=int, default=cp.SCENARIO.steps)
    ap.add_argument(
        "--repeats",
        type=int,
        default=5,
        help="runs of the whole set (medians over them are reported, with their range)",
    )
    ap.add_argument(
        "--order",
        choices=("interleaved", "sequential"),
        default="interleaved",
        help="interleaved: every controller steps at each sample, in alternating order",
    )
    args = ap.parse_args(argv)
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in CONTROLLERS]
    if unknown:
        ap.error(f"unknown controller(s) {unknown}; choose among {', '.join(CONTROLLERS)}")
    if args.steps < 1:
        ap.error(f"--steps must be >= 1 (got {args.steps})")
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1 (got {args.repeats})")
    scenario = cp.Scenario(steps=args.steps)
    make = factories()
    skipped: dict[str, str] = {}
    run_names = []
    for name in names:
        if not available(name):
            skipped[name] = f"{PEER_MODULES[name]} is not installed (pip install -e '.[peers]')"
            print(f"{name:13s} skipped: {skipped[name]}", flush=True)
        else:
            run_names.append(name)
    runs = []
    for k in range(args.repeats):
        runs.append(run_repeat(run_names, make, scenario, order=args.order))
        line = "  ".join(f"{n} {r['median_ms']:.3f}" for n, r in runs[-1].items())
        print(f"repeat {k + 1}/{args.repeats} ({args.order}), median ms: {line}", flush=True)
    results = aggregate(runs) if runs and run_names else {}
    for name, res in results.items():
        conv = ""
        if "statuses" in res:
            conv = f"  statuses {res['statuses']}  iterations mean {res['iterations_mean']:.2f}"
        lo, hi = res["median_ms_range"]
        print(
            f"{name:13s} median {res['median_ms']:8.3f} ms [{lo:.3f}, {hi:.3f}]  "
            f"p95 {res['p95_ms']:8.3f}  p99 {res['p99_ms']:8.3f}  "
            f"CPU median {res['cpu_median_ms']:8.3f}  cost {res['cost']:10.4f}{conv}",
            flush=True,
        )
    rat = aggregate_ratios(runs) if results else []
    for r in rat:
        lo, hi = r["speedup_median_range"]
        print(
            f"{r['controller']} vs {r['baseline']}: {r['speedup_median']:.2f}x faster (median "
            f"of {args.repeats} repeats, range {lo:.2f}-{hi:.2f}x), {r['speedup_p95']:.2f}x "
            f"(p95), {r['speedup_cpu_median']:.2f}x (CPU median), cost ratio "
            f"{r['cost_ratio']:.7f}  [{r['relies_on']}]"
        )
    versions = {"robust_mpc": robust_mpc.__version__, "casadi": ca.__version__}
    for dist in ("qpmpc", "rockit-meco", "do-mpc", "daqp", "quadprog"):
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            pass
    report = {
        "problem": {
            "N": cp.N,
            "Ts": cp.TS,
            "F_max": cp.F_MAX,
            "x_max": cp.X_MAX,
            "steps": scenario.steps,
            "params": cp.NOMINAL.__dict__,
            "Q": cp.Q,
            "R_F": cp.R_F,
            "scenario": scenario.__dict__,
        },
        "protocol": {"repeats": args.repeats, "order": args.order},
        "machine": {
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "blas_threads_env": {v: os.environ.get(v) for v in ("OPENBLAS_NUM_THREADS",)},
        },
        "versions": versions,
        "results": results,
        "skipped": skipped,
        "ratios": rat,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
