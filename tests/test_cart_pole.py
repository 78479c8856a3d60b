"""The peer benchmark's cart-pole problem and the benchmark script's own parts (no peer
toolbox needed: those run only when installed)."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from robust_mpc import LinearModel, NonlinearModel, ProblemDefinitionError, SolveStatus
from robust_mpc.problems import cart_pole as cp

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    spec = importlib.util.spec_from_file_location(
        "bench_cartpole", ROOT / "scripts/bench_cartpole.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules["bench_cartpole"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_the_models_and_the_linearisation():
    nm = cp.nonlinear_model()
    assert isinstance(nm, NonlinearModel) and (nm.nx, nm.nu, nm.ny, nm.Ts) == (4, 1, 4, cp.TS)
    lin = cp.linear_model()
    assert isinstance(lin, LinearModel)
    # the linearisation is the Jacobian of the RK4 map: central differences agree
    eps = 1e-6
    A = np.column_stack(
        [(nm.step(eps * e, [0.0]) - nm.step(-eps * e, [0.0])) / (2 * eps) for e in np.eye(4)]
    )
    B = (nm.step(np.zeros(4), [eps]) - nm.step(np.zeros(4), [-eps])) / (2 * eps)
    np.testing.assert_allclose(lin.A, A, atol=1e-7)
    np.testing.assert_allclose(lin.B[:, 0], B, atol=1e-7)
    # upright is an unstable equilibrium: the pole falls away from a small tilt
    x = np.array([0.0, 0.0, 0.01, 0.0])
    for _ in range(20):
        x = nm.step(x, [0.0])
    assert x[2] > 0.02
    assert np.max(np.abs(np.linalg.eigvals(lin.A))) > 1.0


def test_parameters_and_scenario_are_validated():
    with pytest.raises(
        ProblemDefinitionError, match=r"CartPoleParams.m must be a finite number > 0"
    ):
        cp.CartPoleParams(m=0.0)
    with pytest.raises(
        ProblemDefinitionError, match=r"Scenario.steps must be an int >= 1 \(got 0\)"
    ):
        cp.Scenario(steps=0)
    with pytest.raises(ProblemDefinitionError, match=r"Scenario.t_kick must be an int >= 0"):
        cp.Scenario(t_kick=-1)
    with pytest.raises(ProblemDefinitionError, match=r"Scenario.kick must be finite"):
        cp.Scenario(kick=float("nan"))
    with pytest.raises(
        ProblemDefinitionError, match="kind must be one of 'epsac', 'nepsac', 'ipopt'"
    ):
        cp.controller("lqr")
    with pytest.raises(
        ProblemDefinitionError, match=r"closed_loop_cost needs X of shape \(251, 4\)"
    ):
        cp.closed_loop_cost(np.zeros((10, 4)), np.zeros(9))


def test_the_score_is_the_controllers_cost():
    r = cp.SCENARIO.reference()
    assert r[: cp.SCENARIO.t_ref].max() == 0.0 and r[cp.SCENARIO.t_ref :].min() == cp.SCENARIO.x_ref
    X = np.zeros((3, 4))
    X[1] = [0.5, 1.0, 0.1, -2.0]
    X[2] = [0.0, 0.0, 0.0, 0.0]
    U = np.array([2.0, -1.0])
    cost = cp.stage_cost(X[1:], U, np.array([0.5, 1.0]))
    np.testing.assert_allclose(cost, [1.0 + 0.01 + 4.0 + 0.04, 1.0 + 0.01])
    # EPSAC's predicted cost with u_base = 0 is the score over its horizon
    c = cp.controller("epsac")
    x0 = np.array([0.1, 0.0, 0.05, 0.0])
    res = c.step(x0, [0.5, 0, 0, 0], x=x0, u_base=cp.zero_base())
    pred = cp.stage_cost(res.y_pred, res.u_sequence[:, 0], np.full(cp.N, 0.5)).sum()
    assert res.cost == pytest.approx(pred, rel=1e-9)


def test_linear_epsac_balances_the_pole_through_the_scenario():
    loop = cp.run_closed_loop(cp.epsac_policy(cp.controller("epsac")))
    # the cart heads for its set-point before the kick (slowly: the cost weighs its speed as
    # much as its position); the pole stays up through the kick
    assert 0.2 < loop.X[cp.SCENARIO.t_kick, 0] < 0.5 and np.abs(loop.X[:, 2]).max() < 0.3
    assert np.abs(loop.X[-20:, 2]).max() < 0.02
    assert np.abs(loop.U).max() <= cp.F_MAX + 1e-9 and np.abs(loop.X[:, 0]).max() <= cp.X_MAX
    assert all(r.status.ok for r in loop.info) and np.isfinite(loop.cost)
    assert loop.times.shape == (cp.SCENARIO.steps,)


def test_the_benchmark_runs_its_own_controllers_and_writes_json(tmp_path):
    bench = _bench()
    out = tmp_path / "cp.json"
    assert bench.main(["--only", "epsac,epsac-qp,nepsac", "--steps", "20", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert set(report["results"]) == {"epsac", "epsac-qp", "nepsac"}
    for res in report["results"].values():
        assert res["median_ms"] > 0 and res["p95_ms"] >= res["median_ms"]
        assert np.isfinite(res["cost"]) and res["converged_every_step"]
    # the QP solved at every step gives the same closed loop as the shortcut
    assert report["results"]["epsac"]["cost"] == pytest.approx(
        report["results"]["epsac-qp"]["cost"], rel=1e-9
    )
    assert report["ratios"] == []  # no baseline asked for
    assert report["problem"]["N"] == cp.N and report["problem"]["steps"] == 20


def test_the_benchmark_ratios_and_its_choices():
    bench = _bench()
    fake = {
        "nepsac": {"median_ms": 2.0, "p95_ms": 4.0, "cpu_median_ms": 1.0, "cost": 10.0},
        "rockit": {"median_ms": 8.0, "p95_ms": 10.0, "cpu_median_ms": 3.0, "cost": 10.1},
    }
    (row,) = bench.ratios(fake)
    assert (row["controller"], row["baseline"]) == ("nepsac", "rockit")
    assert row["speedup_median"] == pytest.approx(4.0) and row["speedup_p95"] == pytest.approx(2.5)
    assert row["speedup_cpu_median"] == pytest.approx(3.0)
    assert row["cost_ratio"] == pytest.approx(10.0 / 10.1) and "warm-started" in row["relies_on"]
    assert bench.available("epsac") and set(bench.factories()) == set(bench.CONTROLLERS)
    with pytest.raises(SystemExit):
        bench.main(["--only", "acados"])
    with pytest.raises(SystemExit):
        bench.main(["--steps", "0"])


def test_the_benchmark_repeats_interleave_and_aggregate(tmp_path):
    bench = _bench()
    out = tmp_path / "cp.json"
    argv = ["--only", "epsac,epsac-qp", "--steps", "15", "--repeats", "2", "--out", str(out)]
    assert bench.main(argv) == 0
    report = json.loads(out.read_text())
    assert report["protocol"] == {"repeats": 2, "order": "interleaved"}
    res = report["results"]["epsac"]
    assert res["repeats"] == 2 and len(res["per_repeat"]) == 2
    lo, hi = res["median_ms_range"]
    assert lo <= res["median_ms"] <= hi
    assert res["cost_spread"] == 0.0  # the closed loop is deterministic
    # interleaving does not change a closed loop: the same cost as one controller alone
    scenario = cp.Scenario(steps=15)
    alone = bench.run_repeat(["epsac"], bench.factories(), scenario, order="sequential")
    assert alone["epsac"]["cost"] == res["cost"]
    # the ratios of every repeat, their median and range
    fake = [
        {"a": {"median_ms": m, "p95_ms": 2 * m, "p99_ms": 3 * m, "cpu_median_ms": m}}
        for m in (1.0, 2.0, 4.0)
    ]
    for run, base in zip(fake, (5.0, 8.0, 12.0), strict=True):
        run["a"].update(max_ms=5 * run["a"]["median_ms"], cost=1.0)
        run["rockit"] = dict(median_ms=base, p95_ms=base, p99_ms=base, cpu_median_ms=base)
        run["rockit"].update(max_ms=base, cost=1.0)
    bench_ratios = bench.RATIOS
    try:
        bench.RATIOS = (("a", "rockit", "test"),)
        (row,) = bench.aggregate_ratios(fake)
    finally:
        bench.RATIOS = bench_ratios
    assert row["speedup_median_per_repeat"] == [5.0, 4.0, 3.0]
    assert row["speedup_median"] == 4.0 and row["speedup_median_range"] == [3.0, 5.0]
    agg = bench.aggregate(fake)
    assert agg["a"]["median_ms"] == 2.0 and agg["a"]["median_ms_range"] == [1.0, 4.0]
    with pytest.raises(SystemExit):
        bench.main(["--repeats", "0"])
    with pytest.raises(SystemExit):
        bench.main(["--order", "random"])


def test_a_peer_that_is_not_installed_is_skipped(tmp_path, monkeypatch):
    bench = _bench()
    monkeypatch.setitem(bench.PEER_MODULES, "qpmpc", "no_such_module_for_the_test")
    out = tmp_path / "cp.json"
    assert bench.main(["--only", "epsac,qpmpc", "--steps", "5", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert "qpmpc" in report["skipped"] and "not installed" in report["skipped"]["qpmpc"]
    assert set(report["results"]) == {"epsac"}
    assert report["results"]["epsac"]["statuses"].keys() <= {
        SolveStatus.OPTIMAL.value,
        SolveStatus.UNCONSTRAINED.value,
    }
