"""NEPSAC: the line-searched iteration, its status, the input weight, NaN models, IPOPT,
the base default, the least-squares gain and the BLAS-thread limit of a step."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest

from _systems import mimo, second_order
from robust_mpc import (
    Epsac,
    LinearModel,
    NonlinearModel,
    ProblemDefinitionError,
    SolverError,
    SolveStatus,
    simulate,
)
from robust_mpc.blas import (
    _blas_libraries,
    set_step_blas_threads,
    single_blas_thread,
    step_blas_threads,
)
from robust_mpc.conditioning import least_squares_gain
from robust_mpc.nepsac import NotConvergedWarning, check_on_not_converged
from robust_mpc.problems import cart_pole as cp
from robust_mpc.problems import cstr


def _as_nonlinear(lm: LinearModel) -> NonlinearModel:
    A, B, C, D = (ca.DM(x) for x in (lm.A, lm.B, lm.C, lm.D))
    return NonlinearModel(
        lambda x, u: A @ x + B @ u,
        lambda x, u: C @ x + D @ u,
        nx=lm.nx,
        nu=lm.nu,
        Ts=lm.Ts,
        discrete=True,
    )


def _tank() -> NonlinearModel:
    return NonlinearModel(
        lambda x, u: (u[0] - 0.5 * ca.sqrt(ca.fmax(x[0], 1e-9))) / 1.5,
        lambda x, u: x[0],
        nx=1,
        nu=1,
        Ts=0.5,
    )


# ---------------------------------------------------------------------- input weight


@pytest.mark.parametrize("input_weight", [0.0, 0.01, 0.3, 2.0, 25.0])
@pytest.mark.parametrize("constrained", [False, True])
def test_nepsac_equals_epsac_on_a_linear_model_with_any_input_weight(input_weight, constrained):
    lm = mimo()
    kw: dict = dict(input_weight=input_weight, base="hold")
    if constrained:
        kw.update(u_min=[-0.3, -1], u_max=[0.3, 1], du_min=-0.2, du_max=0.2, y_max=[0.9, 2.0])
    a, b = Epsac(lm, N2=12, Nu=3, **kw), Epsac(_as_nonlinear(lm), N2=12, Nu=3, **kw)
    ra = simulate(a, lm, steps=15, setpoint=[1.0, -0.5])
    rb = simulate(b, lm, steps=15, setpoint=[1.0, -0.5])
    np.testing.assert_allclose(rb.u, ra.u, atol=1e-8)
    assert set(rb.status) <= {SolveStatus.OPTIMAL, SolveStatus.UNCONSTRAINED}


def test_the_input_weight_acts_on_the_total_move_not_on_each_iteration():
    # one step from rest: EPSAC's weighted optimum, NEPSAC must return the same first move
    lm = LinearModel(np.array([[0.9]]), np.array([[0.1]]), np.array([[1.0]]), Ts=1.0)
    for w in (0.1, 1.0):
        ra = Epsac(lm, N2=10, Nu=3, input_weight=w).step(0.0, 1.0)
        rb = Epsac(_as_nonlinear(lm), N2=10, Nu=3, input_weight=w).step(0.0, 1.0)
        np.testing.assert_allclose(rb.U, ra.U, rtol=1e-9, atol=1e-10)
        assert rb.iterations <= 2 and rb.status is SolveStatus.UNCONSTRAINED


# ---------------------------------------------------------------------- status


def test_a_step_that_did_not_converge_says_so_warns_raises_or_is_accepted():
    kw = dict(nepsac_max_iter=1, output_weights=(1.0, 1e-4))
    x = np.array(cstr.STEADY_STATE)
    w = [0.2, cstr.steady_temperature(0.2)]
    with pytest.warns(NotConvergedWarning, match=r"did not converge in 1 iterations"):
        res = cstr.controller(**kw).step(x, w, x=x)
    assert res.status is SolveStatus.NOT_CONVERGED and res.status is not SolveStatus.OPTIMAL
    assert res.iterations == 1 and res.last_change > 1e-8
    assert "nepsac_max_iter=1" in res.status_text and "last change" in res.status_text
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet = cstr.controller(on_not_converged="accept", **kw).step(x, w, x=x)
    assert quiet.status is SolveStatus.NOT_CONVERGED
    np.testing.assert_allclose(quiet.u, res.u)
    with pytest.raises(SolverError, match=r"NEPSAC did not converge in 1 iterations.*"):
        cstr.controller(on_not_converged="raise", **kw).step(x, w, x=x)
    # with the default limit the same step converges and says so
    ok = cstr.controller().step(x, w, x=x)
    assert ok.status is SolveStatus.OPTIMAL and ok.last_change <= 1e-8
    assert "NEPSAC converged in" in ok.status_text


def test_on_not_converged_is_validated():
    with pytest.raises(
        ProblemDefinitionError,
        match=r"on_not_converged must be one of 'warn', 'raise', 'accept' \(got 'ignore'\)",
    ):
        Epsac(_tank(), N2=10, on_not_converged="ignore")
    assert check_on_not_converged("raise") == "raise"


# ---------------------------------------------------------------------- NaN models


def test_a_model_that_returns_nan_is_a_named_solver_error():
    bad = NonlinearModel(lambda x, u: -ca.sqrt(x[0] - 1.0) + u[0], nx=1, nu=1, Ts=0.1)
    with pytest.raises(SolverError, match=r"not finite \(output 0 at predicted sample 1") as exc:
        Epsac(bad, N2=10, Nu=2, x0=[0.5]).step(0.5, 1.0)
    assert "x = [0.5]" in str(exc.value) and exc.value.status == "non-finite model prediction"
    assert not isinstance(exc.value, np.linalg.LinAlgError)


def test_a_trial_point_with_nan_is_rejected_by_the_line_search():
    # finite at the base, NaN above u = 2: the line search backs off from the NaN trial
    # points and the applied input stays where the model is finite
    f = lambda x, u: ca.if_else(u[0] > 2.0, np.nan, -x[0] + u[0])  # noqa: E731
    m = NonlinearModel(f, nx=1, nu=1, Ts=0.1)
    res = Epsac(m, N2=10, Nu=2, u_max=2.9, on_not_converged="accept").step(0.0, 10.0)
    assert np.isfinite(res.u).all() and 1.0 < res.u[0] <= 2.0
    assert res.status in (SolveStatus.OPTIMAL, SolveStatus.NOT_CONVERGED)


# ---------------------------------------------------------------------- base default


def test_the_base_defaults_to_shifted_for_nonlinear_models_and_hold_for_linear():
    assert Epsac(_tank(), N2=10).base == "shifted"
    assert Epsac(second_order(), N2=10).base == "hold"
    assert Epsac(_tank(), N2=10, base="hold").base == "hold"
    with pytest.raises(ProblemDefinitionError, match="base must be one of"):
        Epsac(_tank(), N2=10, base="held")


# ---------------------------------------------------------------------- convergence


def test_nepsac_converges_at_every_step_on_the_cart_pole_and_matches_ipopt():
    scenario = cp.Scenario(steps=25, t_kick=12, kick=-1.5)
    ne = cp.run_closed_loop(cp.epsac_policy(cp.controller("nepsac")), scenario=scenario)
    ip = cp.run_closed_loop(cp.epsac_policy(cp.controller("ipopt")), scenario=scenario)
    assert all(r.status is SolveStatus.OPTIMAL for r in ne.info)
    assert max(r.last_change for r in ne.info) <= 1e-5
    np.testing.assert_allclose(ne.U, ip.U, atol=1e-4)
    assert ne.cost == pytest.approx(ip.cost, rel=1e-6)


def test_ipopt_is_warm_started_and_agrees_with_nepsac_on_the_tank_with_bounds():
    kw = dict(x0=[0.2], u0=0.2236, u_min=0.0, u_max=0.6)
    c = Epsac(_tank(), N2=20, Nu=3, solver="ipopt", **kw)
    n = Epsac(_tank(), N2=20, Nu=3, nepsac_tol=1e-10, **kw)
    r1, r2 = c.step(0.2, 1.0), n.step(0.2, 1.0)
    np.testing.assert_allclose(r1.u_sequence, r2.u_sequence, atol=1e-5)
    first = r1.qp_iterations
    again = c.step(0.2, 1.0)  # the same problem shifted: fewer IPOPT iterations warm
    assert again.status is SolveStatus.OPTIMAL and again.qp_iterations <= first


# ---------------------------------------------------------------------- linear algebra


def test_the_least_squares_gain_equals_the_pseudo_inverse():
    rng = np.random.default_rng(3)
    G = rng.standard_normal((30, 6))
    w = rng.uniform(0.5, 2.0, 30)
    A = np.vstack([np.sqrt(w)[:, None] * G, np.sqrt(0.1) * np.eye(6)])
    K_ref = np.linalg.pinv(A)[:, :30] * np.sqrt(w)[None, :]
    K = least_squares_gain(A, 30, np.sqrt(w))
    e = rng.standard_normal(30)
    np.testing.assert_allclose(K @ e, K_ref @ e, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(K @ e, K_ref @ e, rtol=1e-10, atol=1e-12)  # dense from now on
    np.testing.assert_allclose(np.asarray(K), K_ref, rtol=1e-10, atol=1e-12)
    # rank-deficient: the SVD path (minimum-norm solution)
    R = np.hstack([G[:, :3], G[:, :3]])
    np.testing.assert_allclose(
        np.asarray(least_squares_gain(R, 30)), np.linalg.pinv(R), rtol=1e-8, atol=1e-10
    )


def test_a_step_runs_with_one_blas_thread_and_restores_the_setting():
    libs = _blas_libraries()
    before = [lc.num_threads for lc in libs]
    with single_blas_thread():
        assert all(lc.num_threads == 1 for lc in libs)
    assert [lc.num_threads for lc in libs] == before
    assert hasattr(Epsac.step, "__wrapped__")  # Epsac.step runs inside single_blas_thread
    assert step_blas_threads() == 1
    try:
        set_step_blas_threads(None)
        with single_blas_thread():
            assert [lc.num_threads for lc in libs] == before
    finally:
        set_step_blas_threads(1)
    with pytest.raises(ProblemDefinitionError, match=r"int >= 1 or None \(got 0\)"):
        set_step_blas_threads(0)


@pytest.mark.parametrize("base", ["hold", "shifted"])
def test_a_base_outside_tightened_bounds_is_left_for_a_feasible_point(base):
    """The held or shifted base breaks this step's (tightened) input bound: NEPSAC takes
    the sub-problem's feasible point instead of declaring the infeasible start stationary."""
    from robust_mpc import Epsac, NonlinearModel

    nl = NonlinearModel(lambda x, u: -x + u, lambda x, u: x, nx=1, nu=1, Ts=0.1)
    c = Epsac(nl, 15, 4, u_min=-2.0, u_max=2.0, base=base)
    assert c.step(0.0, 1.0).u[0] > 0.5
    res = c.step(0.0, 1.0, u_max=0.2)
    assert res.status.ok
    assert np.all(np.asarray(res.u_sequence) <= 0.2 + 1e-9)
    assert res.u[0] == pytest.approx(0.2, abs=1e-9)
