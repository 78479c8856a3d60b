"""build_qp / parametric_qp: the controller's condensed QP as data, solved by other solvers."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.optimize

from _systems import mimo, second_order
from robust_mpc import (
    CondensedQp,
    Epsac,
    LinearModel,
    NonlinearModel,
    ProblemDefinitionError,
    RobustEpsac,
    build_qp,
    parametric_qp,
)
from robust_mpc.condensed_qp import PARAMETERS


def _solve_conic(qp: CondensedQp, plugin: str = "daqp") -> np.ndarray:
    """A CasADi conic built here (not the controller's DenseQp), dense, unscaled."""
    n, m = qp.nz, qp.A.shape[0]
    opts: dict = {}
    solver = ca.conic(
        "other", plugin, {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)}, opts
    )
    big = 1e20
    res = solver(
        h=qp.H,
        g=qp.g,
        a=qp.A,
        lba=np.clip(qp.lba, -big, big),
        uba=np.clip(qp.uba, -big, big),
        lbx=np.clip(qp.lbx, -big, big),
        ubx=np.clip(qp.ubx, -big, big),
    )
    return np.asarray(res["x"]).ravel()


def _solve_scipy(qp: CondensedQp) -> np.ndarray:
    cons = [scipy.optimize.LinearConstraint(qp.A, qp.lba, qp.uba)] if qp.A.shape[0] else []
    res = scipy.optimize.minimize(
        qp.cost,
        np.zeros(qp.nz),
        jac=lambda z: qp.H @ z + qp.g,
        hess=lambda z: qp.H,
        method="trust-constr",
        constraints=cons,
        bounds=scipy.optimize.Bounds(qp.lbx, qp.ubx),
        options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000},
    )
    return res.x


CASES = {
    "soft outputs, input and rate bounds": dict(
        u_min=-1, u_max=1, du_min=-0.3, du_max=0.3, y_min=-0.5, y_max=0.8
    ),
    "hard outputs": dict(u_min=-1, u_max=1, y_max=0.6, output_constraints="hard"),
    "soft inputs": dict(
        u_min=-0.5, u_max=0.5, input_constraints="soft", input_slack_weight=(10.0, 1.0)
    ),
    "horizon-varying inputs": dict(
        u_min=np.linspace(-1, -0.2, 30)[:, None], u_max=np.linspace(1, 0.2, 30)[:, None]
    ),
    "unconstrained": dict(),
}


def _double_integrator() -> LinearModel:
    return LinearModel.from_continuous([[0, 1], [0, -0.5]], [[0], [1]], [[1, 0]], Ts=0.1)


@pytest.mark.parametrize("case", sorted(CASES))
def test_build_qp_solved_elsewhere_gives_the_controllers_move(case):
    c = Epsac(_double_integrator(), 30, 4, input_weight=0.01, **CASES[case])
    active = 0
    for t in range(8):
        y = 0.06 * t
        qp = build_qp(c, y, 1.0)
        res = c.step(y, 1.0)
        z = _solve_conic(qp)
        assert qp.violation(z) <= 1e-8
        np.testing.assert_allclose(z[: qp.n_moves], res.U, atol=1e-8)
        k = qp.n_moves
        z_free = np.zeros(qp.nz)
        z_free[:k] = np.linalg.solve(qp.H[:k, :k], -qp.g[:k])  # the unconstrained moves
        active += int(qp.violation(z_free) > 1e-6)
    assert qp.variables[0] == "U[0,0]" and len(qp.variables) == qp.nz
    assert (active > 0) == (case != "unconstrained")  # the constraints did act
    if case != "unconstrained":
        # scipy (no CasADi at all) agrees to its own tolerance
        z_sp = _solve_scipy(qp)
        np.testing.assert_allclose(z_sp[: qp.n_moves], res.U, atol=1e-4)


def test_build_qp_leaves_the_controller_state_alone():
    kw = dict(u_min=-1, u_max=1, y_max=0.9)
    a, b = Epsac(mimo(), 20, 3, **kw), Epsac(mimo(), 20, 3, **kw)
    for k in range(6):
        y = [0.1 * k, -0.05 * k]
        qp = a.build_qp(y, [1.0, 0.5])
        assert isinstance(qp, CondensedQp)
        np.testing.assert_array_equal(a.step(y, [1.0, 0.5]).u, b.step(y, [1.0, 0.5]).u)
    with pytest.raises(ValueError, match="read-only"):
        qp.H[0, 0] = 1.0


@pytest.mark.parametrize("case", sorted(CASES))
def test_parametric_form_evaluated_at_the_steps_numbers_is_the_steps_qp(case):
    c = Epsac(_double_integrator(), 30, 4, input_weight=0.01, **CASES[case])
    pq = parametric_qp(c)
    assert [p for p, _ in pq.parameters] == [p for p in PARAMETERS if p not in ("x_d", "d")]
    for t in range(8):
        y = 0.06 * t
        x, u_prev = c.model_state, c.last_input
        res = c.step(y, 1.0)
        ybase_free = pq.base_response(
            x=x, u_prev=u_prev, n=np.zeros(30), r=np.zeros(30)
        )  # the model's free response only
        n = np.asarray(res.y_base).T.reshape(-1) - ybase_free
        r = np.asarray(res.reference).T.reshape(-1)
        qp = pq.evaluate(x=x, u_prev=u_prev, n=n, r=r)
        z = _solve_conic(qp)
        np.testing.assert_allclose(z[: qp.n_moves], res.U, atol=1e-8)
        if case == "unconstrained":
            np.testing.assert_allclose(pq.K @ (r - (ybase_free + n)), res.U, atol=1e-10)


def test_parametric_form_with_a_measured_disturbance_and_robust_epsac():
    m = second_order()
    md = LinearModel.from_transfer_function([0.5], [1.0, 1.0], Ts=0.1)
    c = Epsac(m, 20, 3, u_min=-2, u_max=2, measured_disturbance=md)
    pq = c.parametric_qp()
    names = [p for p, _ in pq.parameters]
    assert names[-2:] == ["x_d", "d"]
    for k in range(6):
        d = [0.0] if k < 2 else [1.0]
        x, u_prev, xd = c.model_state, c.last_input, c._xd.copy()
        res = c.step(0.1 * k, 1.0, d=d)
        dseq = np.full(20, d[0])
        free = pq.base_response(x=x, u_prev=u_prev, n=np.zeros(20), r=np.zeros(20), x_d=xd, d=dseq)
        n = np.asarray(res.y_base).ravel() - free
        qp = pq.evaluate(
            x=x, u_prev=u_prev, n=n, r=np.asarray(res.reference).ravel(), x_d=xd, d=dseq
        )
        np.testing.assert_allclose(_solve_conic(qp)[:3], res.U, atol=1e-8)
    r = RobustEpsac(m, 20, 3, u_min=-2, u_max=2)
    rq = r.parametric_qp()
    np.testing.assert_allclose(rq.H[:3, :3], 2 * r.hessian)


def test_refusals_name_the_reason():
    nl = NonlinearModel(lambda x, u: -x + u, lambda x, u: x, nx=1, nu=1, Ts=0.1)
    c = Epsac(nl, 10, 2)
    with pytest.raises(
        ProblemDefinitionError, match="build_qp needs a controller of a LinearModel"
    ):
        build_qp(c, 0.0, 1.0)
    s = Epsac(second_order(), 10, 2, base="shifted")
    with pytest.raises(ProblemDefinitionError, match="parametric_qp needs base='hold'"):
        parametric_qp(s)
    pq = parametric_qp(Epsac(second_order(), 10, 2))
    with pytest.raises(ProblemDefinitionError, match="parameter 'x' .* is missing"):
        pq.evaluate(u_prev=[0.0], n=np.zeros(10), r=np.zeros(10))
    with pytest.raises(ProblemDefinitionError, match="parameter 'r' must have 10 entries"):
        pq.evaluate(x=[0.0, 0.0], u_prev=[0.0], n=np.zeros(10), r=np.zeros(3))
    with pytest.raises(ProblemDefinitionError, match="unknown parameter.*'w'"):
        pq.evaluate(w=1.0)
