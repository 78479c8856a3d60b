"""EPSAC controller: optimality oracles, constraints, back-ends, NEPSAC, closed loop, errors."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.optimize

from _systems import cart_table, mimo, second_order
from robust_mpc import (
    DisturbanceModel,
    Epsac,
    InfeasibleProblemError,
    LinearModel,
    MeasurementError,
    NonlinearModel,
    ProblemDefinitionError,
    SolverError,
    SolverNotAvailableError,
    SolveStatus,
    available_backends,
    simulate,
)


def _kkt_check(qp: dict, z: np.ndarray, tol: float = 1e-6, stationarity: float = 1e-5) -> None:
    """Independent optimality check of ``min 0.5 z'Hz + g'z`` s.t. bounds and rows: primal
    feasibility, then non-negative multipliers of the active constraints (NNLS) that make
    the gradient vanish."""
    H, g, A = qp["H"], qp["g"], qp["A"]
    scale = 1.0 + np.abs(z).max()
    Az = A @ z
    assert np.all(Az >= qp["lba"] - tol * scale) and np.all(Az <= qp["uba"] + tol * scale)
    assert np.all(z >= qp["lbx"] - tol * scale) and np.all(z <= qp["ubx"] + tol * scale)
    grad = H @ z + g
    normals = []  # outward normals n of active constraints: grad + sum mu n = 0, mu >= 0
    atol = 1e-7 * scale
    for i in range(A.shape[0]):
        if Az[i] - qp["lba"][i] <= atol:
            normals.append(-A[i])
        if qp["uba"][i] - Az[i] <= atol:
            normals.append(A[i])
    for j in range(z.size):
        if z[j] - qp["lbx"][j] <= atol:
            normals.append(-np.eye(z.size)[j])
        if qp["ubx"][j] - z[j] <= atol:
            normals.append(np.eye(z.size)[j])
    if normals:
        N = np.array(normals).T
        mu, res = scipy.optimize.nnls(N, -grad, maxiter=5000)
        residual = res
    else:
        residual = np.linalg.norm(grad)
    assert residual <= stationarity * (1.0 + np.linalg.norm(g)), (
        f"stationarity residual {residual:g}"
    )


@pytest.mark.parametrize("weights", [None, "weighted"])
def test_unconstrained_epsac_is_the_least_squares_minimiser(weights):
    m = mimo()
    kw = {"output_weights": [2.0, 0.5], "input_weight": 0.3} if weights else {}
    c = Epsac(m, N2=25, Nu=4, alpha=[0.5, 0.2], **kw)
    c.step([0.1, -0.2], [1.0, 0.5])
    res = c.step([0.3, 0.1], [1.0, 0.5])
    e = (np.asarray(res.reference) - np.asarray(res.y_base)).T.reshape(-1)
    G = c.G
    if weights:
        sw = np.repeat(np.sqrt([2.0, 0.5]), 25)
        Aug = np.vstack([sw[:, None] * G, np.sqrt(0.3) * np.eye(G.shape[1])])
        rhs = np.concatenate([sw * e, np.zeros(G.shape[1])])
    else:
        Aug, rhs = G, e
    U_ls = np.linalg.lstsq(Aug, rhs, rcond=None)[0]
    np.testing.assert_allclose(res.U, U_ls, rtol=1e-9, atol=1e-10)
    assert res.status is SolveStatus.UNCONSTRAINED
    # the applied input is u_base(t|t) + U(1) per input
    np.testing.assert_allclose(res.u, np.asarray(res.u_base)[0] + U_ls[[0, 4]], atol=1e-12)


def _constrained_problem(solver="qpoases", screening=True, output_constraints="soft"):
    return Epsac(
        second_order(),
        N2=20,
        Nu=5,
        u_min=-1.5,
        u_max=1.5,
        du_min=-0.4,
        du_max=0.4,
        y_min=-0.2,
        y_max=1.02,
        output_constraints=output_constraints,
        solver=solver,
        screening=screening,
    )


@pytest.mark.parametrize("output_constraints", ["soft", "hard"])
def test_constrained_solution_satisfies_the_kkt_conditions(output_constraints):
    c = _constrained_problem(output_constraints=output_constraints)
    for y, w in [(0.0, 1.0), (0.05, 1.0), (0.2, 1.0)]:
        u_before = c.last_input[0]
        res = c.step(y, w)
        assert res.status is SolveStatus.OPTIMAL
        qp = c.last_qp()
        z = np.concatenate([res.U, res.slack])
        _kkt_check(qp, z)
        # input and rate bounds hold over the horizon
        useq = np.asarray(res.u_sequence)[:, 0]
        assert np.abs(np.diff(np.r_[u_before, useq])).max() <= 0.4 + 1e-9
        assert np.abs(useq).max() <= 1.5 + 1e-9


def test_every_back_end_agrees_on_the_same_problem():
    names = available_backends()
    assert {"qpoases", "osqp", "daqp", "proxqp", "qrqp", "hpipm"} <= set(names)
    sols = {}
    for name in names:
        if name == "qrqp":
            continue  # see test_qrqp_on_an_input_constrained_problem
        c = _constrained_problem(solver=name, screening=False)
        c.step(0.0, 1.0)
        res = c.step(0.05, 1.0)
        assert res.status is SolveStatus.OPTIMAL, (name, res.status_text)
        sols[name] = np.asarray(res.U)
        # proxqp (augmented Lagrangian) stops at eps_abs = 1e-9 on the scaled problem: a looser
        # stationarity residual, the same point to 2e-5
        _kkt_check(
            c.last_qp(),
            np.concatenate([res.U, res.slack]),
            tol=1e-5,
            stationarity=1e-3 if name == "proxqp" else 1e-5,
        )
    ref = sols["qpoases"]
    for name, U in sols.items():
        np.testing.assert_allclose(U, ref, atol=2e-5, err_msg=name)


def test_qrqp_on_an_input_constrained_problem():
    """qrqp (CasADi's own active-set solver) fails on the output-constrained problem above
    ("Failed to calculate search direction"); the failure is reported, never silent, and it
    agrees with qpOASES where it solves."""
    res = {}
    for name in ("qrqp", "qpoases"):
        c = Epsac(
            second_order(), N2=20, Nu=5, u_min=-1.5, u_max=1.5, du_min=-0.4, du_max=0.4, solver=name
        )
        c.step(0.0, 1.0)
        res[name] = c.step(0.05, 1.0)
        assert res[name].status is SolveStatus.OPTIMAL
    np.testing.assert_allclose(res["qrqp"].U, res["qpoases"].U, atol=1e-7)
    c = _constrained_problem(solver="qrqp", screening=False)
    with pytest.raises(SolverError, match="qrqp"):
        c.step(0.0, 1.0)
        c.step(0.05, 1.0)


def test_row_screening_gives_the_full_qp_solution():
    m = cart_table()
    t = np.arange(300) * m.Ts
    w = 0.04 * np.sign(np.sin(2 * np.pi * t / 1.2))
    W = np.concatenate([w, np.full(400, w[-1])])[:, None]
    runs = {}
    for screening in (True, False):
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
            screening=screening,
        )
        runs[screening] = simulate(c, m, steps=300, setpoint=W, preview=True)
    np.testing.assert_allclose(runs[True].u, runs[False].u, atol=1e-7)
    assert all(s is SolveStatus.OPTIMAL for s in runs[True].status)


@pytest.mark.parametrize("solver", ["qpoases", "daqp", "hpipm"])
def test_screening_overflow_swaps_rows_instead_of_solving_the_full_qp(solver, monkeypatch):
    """A step whose unconstrained optimum violates hundreds of rows at once (a tight band
    around a moving reference) overflows the working set; the screened solution still
    equals the full QP's (qpOASES without screening as the reference: DAQP's own full QP
    leaves 9e-7 of violation here), without the 800-row QP being called."""
    from robust_mpc import qp as qp_module

    m = cart_table()
    N2 = 400
    band = 0.02 + 0.02 * np.sin(np.arange(N2) / 40.0)
    kw = dict(N2=N2, Nu=10, y_min=-np.inf, y_max=np.inf, unconstrained_first=False)
    screened = Epsac(m, screening=True, solver=solver, **kw)
    reference = Epsac(m, screening=False, solver="qpoases", **kw)
    sizes = []
    orig = qp_module.DenseQp.solve

    def spy(self, *a, **k):
        sizes.append(self.m)
        return orig(self, *a, **k)

    for _ in range(3):
        monkeypatch.setattr(qp_module.DenseQp, "solve", spy)
        r_s = screened.step(0.0, 0.05, y_min=band - 0.005, y_max=band + 0.005)
        monkeypatch.undo()
        r_f = reference.step(0.0, 0.05, y_min=band - 0.005, y_max=band + 0.005)
        # G is badly conditioned: U is determined to the solvers' accuracy only along its
        # strong directions; the cost and the predicted outputs are what must agree
        assert r_s.cost == pytest.approx(r_f.cost, rel=1e-7)
        np.testing.assert_allclose(r_s.y_pred, r_f.y_pred, atol=1e-6)
        assert r_s.status.ok and r_f.status.ok
        assert sizes and max(sizes) < 2 * N2  # the 800-row QP was not needed
        sizes.clear()


def test_hard_infeasible_step_raises_softens_or_falls_back():
    kw = dict(N2=10, Nu=2, u_min=-0.1, u_max=0.1, y_min=0.5, output_constraints="hard")
    c = Epsac(second_order(), **kw)
    with pytest.raises(InfeasibleProblemError, match="infeasible") as info:
        c.step(0.0, 1.0)
    assert info.value.qp_data["A"].shape[0] >= 10 and info.value.solver == "qpoases"
    soft = Epsac(second_order(), on_infeasible="soften", **kw)
    res = soft.step(0.0, 1.0)
    assert (
        res.status is SolveStatus.OPTIMAL
        and res.slack.max() > 0.4
        and "softened" in res.status_text
    )
    assert abs(res.u[0]) <= 0.1 + 1e-9
    fb = Epsac(second_order(), on_infeasible="fallback", u0=0.3, **kw)
    res = fb.step(0.0, 1.0)
    assert res.fallback and res.status is SolveStatus.INFEASIBLE
    assert res.u[0] == pytest.approx(0.1)  # u_base = 0.3 saturated to u_max


def test_clipping_saturates_the_least_squares_move():
    c = Epsac(
        second_order(), N2=10, Nu=3, u_min=-0.5, u_max=0.5, du_min=-0.2, du_max=0.2, mode="clipping"
    )
    res = c.step(0.0, 1.0)
    assert res.clipped and res.u[0] == pytest.approx(0.2)  # rate limit from u(-1) = 0
    free = Epsac(second_order(), N2=10, Nu=3).step(0.0, 1.0)
    assert free.u[0] > 0.2 and res.status is SolveStatus.UNCONSTRAINED


def test_closed_loop_removes_a_constant_output_disturbance_only_with_the_integrating_noise_model():
    m = second_order()
    plant = LinearModel.from_transfer_function([1.3], [1.0, 1.0, 1.0], Ts=0.1)  # gain mismatch too
    runs = {}
    for name, dist in [
        ("integrated", DisturbanceModel()),
        ("white", DisturbanceModel.white_noise()),
    ]:
        c = Epsac(m, N2=15, Nu=2, disturbance=dist)
        runs[name] = simulate(
            c, plant, steps=250, setpoint=1.0, output_disturbance=lambda t: 0.4 if t >= 5 else 0.0
        )
    assert abs(runs["integrated"].y[-1, 0] - 1.0) < 1e-3
    assert abs(runs["white"].y[-1, 0] - 1.0) > 0.05


def test_step_result_is_frozen_and_read_only():
    res = Epsac(second_order(), N2=5, Nu=1).step(0.0, 1.0)
    with pytest.raises(AttributeError):
        res.u = np.zeros(1)  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        res.u_sequence[0, 0] = 1.0
    assert res.solve_time > 0 and res.iterations == 1


def test_nan_measurements_are_rejected_or_predicted():
    c = Epsac(second_order(), N2=10, Nu=1)
    with pytest.raises(MeasurementError, match="y must be finite"):
        c.step(np.nan, 1.0)
    with pytest.raises(MeasurementError, match="y must have 1 entries"):
        c.step([0.0, 1.0], 1.0)
    p = Epsac(second_order(), N2=10, Nu=1, nan_policy="predict")
    r = simulate(p, second_order(), steps=60, setpoint=1.0, nan_at=[10, 11, 12])
    assert (
        r.flags["measurement_replaced"][10:13].all()
        and not r.flags["measurement_replaced"][:10].any()
    )
    assert abs(r.y_true[-1, 0] - 1.0) < 1e-3
    with pytest.raises(MeasurementError, match="needs the measured plant state"):
        Epsac(second_order(), N2=10, structure="realigned").step(0.0, 1.0)
    with pytest.raises(MeasurementError, match="x must be finite"):
        Epsac(second_order(), N2=10, structure="realigned").step(0.0, 1.0, x=[np.inf, 0.0])


# ---------------------------------------------------------------------- NEPSAC


def _linear_as_nonlinear(lm: LinearModel) -> NonlinearModel:
    A, B, C, D = (ca.DM(x) for x in (lm.A, lm.B, lm.C, lm.D))
    return NonlinearModel(
        lambda x, u: A @ x + B @ u,
        lambda x, u: C @ x + D @ u,
        nx=lm.nx,
        nu=lm.nu,
        Ts=lm.Ts,
        discrete=True,
    )


@pytest.mark.parametrize("constrained", [False, True])
def test_nepsac_on_a_linear_model_equals_epsac(constrained):
    lm = mimo()
    nm = _linear_as_nonlinear(lm)
    kw = (
        dict(u_min=[-0.3, -1], u_max=[0.3, 1], du_min=-0.2, du_max=0.2, y_max=[0.9, 2.0])
        if constrained
        else {}
    )
    a, b = Epsac(lm, N2=12, Nu=3, **kw), Epsac(nm, N2=12, Nu=3, **kw)
    ra = simulate(a, lm, steps=20, setpoint=[1.0, -0.5])
    rb = simulate(b, lm, steps=20, setpoint=[1.0, -0.5])
    np.testing.assert_allclose(rb.u, ra.u, atol=1e-8)
    np.testing.assert_allclose(b.G, a.G, atol=1e-12)
    assert rb.iterations.max() <= 2  # one iteration, plus the check that U has vanished


def _tank() -> NonlinearModel:
    # a draining tank: h' = (u - 0.5 sqrt(h)) / 1.5, output the level
    return NonlinearModel(
        lambda x, u: (u[0] - 0.5 * ca.sqrt(ca.fmax(x[0], 1e-9))) / 1.5,
        lambda x, u: x[0],
        nx=1,
        nu=1,
        Ts=0.5,
    )


def test_nepsac_converges_on_a_nonlinear_model_and_matches_ipopt():
    nm = _tank()
    c = Epsac(nm, N2=20, Nu=3, x0=[0.2], u0=0.2236, nepsac_tol=1e-10)
    res = c.step(0.2, 1.0)
    assert 2 <= res.iterations < 20 and res.status.ok
    _, ysim = nm.simulate(np.vstack([res.u_sequence, res.u_sequence[-1:]]), [0.2])
    np.testing.assert_allclose(
        res.y_pred[:, 0], ysim[1:21, 0], atol=1e-9
    )  # converged prediction is exact
    ip = Epsac(nm, N2=20, Nu=3, x0=[0.2], u0=0.2236, solver="ipopt")
    rip = ip.step(0.2, 1.0)
    np.testing.assert_allclose(rip.U, res.U, rtol=1e-5, atol=1e-7)
    # with input bounds NEPSAC and IPOPT still agree
    kw = dict(x0=[0.2], u0=0.2236, u_min=0.0, u_max=0.6)
    r1 = Epsac(nm, N2=20, Nu=3, nepsac_tol=1e-10, **kw).step(0.2, 1.0)
    r2 = Epsac(nm, N2=20, Nu=3, solver="ipopt", **kw).step(0.2, 1.0)
    assert r1.u[0] == pytest.approx(0.6) and r2.u[0] == pytest.approx(0.6, abs=1e-6)
    np.testing.assert_allclose(r1.u_sequence, r2.u_sequence, atol=1e-5)


def test_nepsac_closed_loop_reaches_the_level():
    nm = _tank()
    c = Epsac(nm, N2=20, Nu=2, x0=[0.2], u0=0.2236, u_min=0.0, u_max=1.0)
    r = simulate(c, nm, steps=60, setpoint=1.0, x0=[0.2])
    assert abs(r.y[-1, 0] - 1.0) < 1e-4 and r.u.min() >= -1e-9 and r.u.max() <= 1.0 + 1e-9


# ---------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"N2": 10, "N1": 0}, ProblemDefinitionError, "N1 must be >= 1"),
        ({"N2": 3, "N1": 5}, ProblemDefinitionError, "N2 must be >= 5"),
        (
            {"N2": 10, "Nu": 12},
            ProblemDefinitionError,
            r"1 <= Nu <= N2 - N1 \+ 1 \(got Nu=12, N1=1, N2=10\)",
        ),
        ({"N2": 10, "Nu": 0}, ProblemDefinitionError, "got Nu=0"),
        ({"N2": 10, "N1": 4, "Nu": 8}, ProblemDefinitionError, "got Nu=8, N1=4, N2=10"),
        ({"N2": 10, "Nu": 2.5}, ProblemDefinitionError, "got Nu=2.5"),
        ({"N2": 10, "alpha": 1.0}, ProblemDefinitionError, r"alpha must lie in \[0, 1\)"),
        ({"N2": 10, "output_weights": [0.0]}, ProblemDefinitionError, "output_weights must be > 0"),
        (
            {"N2": 10, "input_weight": -1},
            ProblemDefinitionError,
            "input_weight must be a finite number >= 0",
        ),
        (
            {"N2": 10, "u_min": 1, "u_max": 0},
            ProblemDefinitionError,
            r"u_min must be <= u_max \(got u_min\[0\]=1",
        ),
        ({"N2": 10, "du_min": 1, "du_max": -1}, ProblemDefinitionError, "du_min must be <= du_max"),
        ({"N2": 10, "y_min": 2, "y_max": 1}, ProblemDefinitionError, "y_min must be <= y_max"),
        ({"N2": 10, "u_min": [0, 1]}, ProblemDefinitionError, "u_min must have 1 entries"),
        ({"N2": 10, "u_max": np.nan}, ProblemDefinitionError, "u_max must not contain NaN"),
        (
            {"N2": 10, "solver": "gurobi"},
            SolverNotAvailableError,
            "solver must be one of .*daqp.*qpoases",
        ),
        (
            {"N2": 10, "solver": "ipopt"},
            ProblemDefinitionError,
            "solver 'ipopt' is for NonlinearModel",
        ),
        (
            {"N2": 10, "mode": "fast"},
            ProblemDefinitionError,
            "mode must be one of 'constrained', 'clipping'",
        ),
        ({"N2": 10, "base": "zero"}, ProblemDefinitionError, "base must be one of"),
        ({"N2": 10, "structure": "kalman"}, ProblemDefinitionError, "structure must be one of"),
        (
            {"N2": 10, "output_constraints": "maybe"},
            ProblemDefinitionError,
            "output_constraints must be one of",
        ),
        (
            {"N2": 10, "on_infeasible": "ignore"},
            ProblemDefinitionError,
            "on_infeasible must be one of",
        ),
        ({"N2": 10, "on_failure": "ignore"}, ProblemDefinitionError, "on_failure must be one of"),
        ({"N2": 10, "nan_policy": "zero"}, ProblemDefinitionError, "nan_policy must be one of"),
        ({"N2": 10, "slack_weight": 5.0}, ProblemDefinitionError, "slack_weight must be a pair"),
        (
            {"N2": 10, "slack_weight": (0.0, 1.0)},
            ProblemDefinitionError,
            r"slack_weight\[0\] must be a positive",
        ),
        (
            {"N2": 10, "disturbance": [DisturbanceModel()] * 2},
            ProblemDefinitionError,
            "sequence of 1 of them",
        ),
        ({"N2": 10, "x0": [1.0]}, ProblemDefinitionError, "x0 must have 2 entries"),
        (
            {"N2": 10, "parameterization": "blocks"},
            ProblemDefinitionError,
            "parameterization must be an InputParameterization",
        ),
        ({"N2": 10, "nepsac_max_iter": 0}, ProblemDefinitionError, "nepsac_max_iter must be >= 1"),
    ],
)
def test_every_validation_branch(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        Epsac(second_order(), **kwargs)


def test_model_type_and_step_argument_errors():
    with pytest.raises(
        ProblemDefinitionError, match="model must be a LinearModel or a NonlinearModel"
    ):
        Epsac("model", N2=5)  # type: ignore[arg-type]
    c = Epsac(second_order(), N2=10, Nu=2)
    with pytest.raises(ProblemDefinitionError, match="w must be a scalar"):
        c.step(0.0, np.ones((3, 2)))
    with pytest.raises(
        ProblemDefinitionError, match=r"u_base must be a finite array of shape \(10, 1\)"
    ):
        c.step(0.0, 1.0, u_base=np.ones(4))
    with pytest.raises(ProblemDefinitionError, match="declared at construction"):
        c.step(0.0, 1.0, y_max=1.0)
    d = Epsac(second_order(), N2=10, Nu=2, y_max=np.inf)
    with pytest.raises(
        ProblemDefinitionError, match=r"y_min must be <= y_max at every predicted sample"
    ):
        d.step(0.0, 1.0, y_min=2.0, y_max=1.0)
    with pytest.raises(ProblemDefinitionError, match=r"y_max must be \(1,\) or \(10, 1\)"):
        d.step(0.0, 1.0, y_max=np.ones(3))
    with pytest.raises(
        ProblemDefinitionError, match=r"y_min must not contain NaN \(got NaN at row 3\)"
    ):
        d.step(0.0, 1.0, y_min=np.where(np.arange(10) == 3, np.nan, -1.0))
    with pytest.raises(ProblemDefinitionError, match=r"y_max must not contain NaN"):
        d.step(0.0, 1.0, y_max=np.nan)
    with pytest.raises(ProblemDefinitionError, match="no constrained QP"):
        c.last_qp()


def test_per_step_output_bounds_over_the_horizon_hold():
    m = cart_table()
    c = Epsac(
        m,
        N2=200,
        Nu=10,
        y_min=-np.inf,
        y_max=np.inf,
        output_constraints="hard",
        on_infeasible="soften",
    )
    lo = np.linspace(-0.02, 0.03, 200)
    res = c.step(0.0, 0.05, y_min=lo, y_max=lo + 0.04)
    yp = np.asarray(res.y_pred)[:, 0]
    s = res.slack.max(initial=0.0)
    assert np.all(yp >= lo - 1e-7 - s) and np.all(yp <= lo + 0.04 + 1e-7 + s)


def test_simulate_validates_its_arguments():
    c = Epsac(second_order(), N2=10)
    with pytest.raises(
        ProblemDefinitionError, match="plant must have the controller model's nu=1, ny=1"
    ):
        simulate(c, mimo(), steps=5, setpoint=1.0)
    with pytest.raises(ProblemDefinitionError, match="plant.Ts must equal"):
        simulate(c, second_order(Ts=0.2), steps=5, setpoint=1.0)
    with pytest.raises(ProblemDefinitionError, match="steps must be >= 1"):
        simulate(c, second_order(), steps=0, setpoint=1.0)
    with pytest.raises(ProblemDefinitionError, match="noise_std must be >= 0"):
        simulate(c, second_order(), steps=5, setpoint=1.0, noise_std=-1)
    with pytest.raises(ProblemDefinitionError, match="setpoint must be a constant"):
        simulate(c, second_order(), steps=5, setpoint=np.ones((2, 3)))


def test_closed_loop_result_exports(tmp_path):
    c = Epsac(second_order(), N2=10, Nu=2, u_min=-2, u_max=2)
    r = simulate(
        c,
        second_order(),
        steps=30,
        setpoint=1.0,
        noise_std=0.01,
        seed=4,
        output_names=["level"],
        input_names=["valve"],
    )
    import json

    data = json.loads(r.to_json(tmp_path / "r.json").read_text())
    assert data["outputs"] == ["level"] and len(data["u"]) == 30 and data["status"][0] == "optimal"
    lines = r.to_csv(tmp_path / "r.csv").read_text().splitlines()
    assert (
        lines[0].startswith("t,level,level_true,valve,level_setpoint,status") and len(lines) == 31
    )
    r2 = simulate(c, second_order(), steps=30, setpoint=1.0, noise_std=0.01, seed=4)
    np.testing.assert_array_equal(r.u, r2.u)  # seeded runs are reproducible
    assert set(r.timing()) == {"median_s", "p99_s", "max_s"}


@pytest.mark.parametrize("solver", available_backends())
def test_one_move_with_an_active_input_bound_on_every_backend(solver):
    """A one-variable QP without rows: CasADi's qpOASES ignores its variable bounds unless
    it gets a row (the controller gives it a free one)."""
    m = LinearModel.from_transfer_function([2.0], [10.0, 1.0], Ts=1.0)
    c = Epsac(m, N2=10, Nu=1, u_min=-1.0, u_max=1.0, solver=solver, unconstrained_first=False)
    res = c.step(0.0, 5.0)
    assert res.status.ok
    assert res.u[0] == pytest.approx(1.0, abs=1e-6)
