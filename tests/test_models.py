"""Models: discretisation, transfer functions, responses, nonlinear models and linearisation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.signal

from robust_mpc import LinearModel, NonlinearModel, ProblemDefinitionError


def test_zoh_of_first_order_lag_matches_closed_form():
    Ts, tau = 0.1, 0.5
    m = LinearModel.from_continuous([[-1 / tau]], [[1 / tau]], [[1.0]], Ts=Ts)
    a = np.exp(-Ts / tau)
    h = m.impulse_response(5).ravel()
    np.testing.assert_allclose(h, (1 - a) * a ** np.arange(5), rtol=1e-12)
    np.testing.assert_allclose(m.step_response(5).ravel(), 1 - a ** np.arange(1, 6), rtol=1e-12)


def test_zoh_matches_scipy_cont2discrete_for_a_mimo_model():
    rng = np.random.default_rng(3)
    A, B, C, D = (
        rng.normal(size=(4, 4)),
        rng.normal(size=(4, 2)),
        rng.normal(size=(3, 4)),
        rng.normal(size=(3, 2)),
    )
    m = LinearModel.from_continuous(A, B, C, D, Ts=0.05)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), 0.05, method="zoh")
    np.testing.assert_allclose(m.A, Ad, atol=1e-12)
    np.testing.assert_allclose(m.B, Bd, atol=1e-12)
    assert (m.nx, m.nu, m.ny) == (4, 2, 3)
    h = m.impulse_response(3)
    np.testing.assert_allclose(h[2], Cd @ Ad @ Ad @ Bd, atol=1e-12)
    np.testing.assert_allclose(m.step_response(3)[2], Dd + h.sum(axis=0), atol=1e-12)


def test_transfer_function_siso_and_mimo():
    Ts = 0.1
    m = LinearModel.from_transfer_function([1.0], [0.5, 1.0], Ts=Ts)  # 1 / (0.5 s + 1)
    a = np.exp(-Ts / 0.5)
    np.testing.assert_allclose(
        m.impulse_response(4).ravel(), (1 - a) * a ** np.arange(4), rtol=1e-10
    )
    # 2 outputs x 2 inputs, one of them with a direct feedthrough
    num = [[[1.0], [2.0]], [[1.0, 0.0], [3.0]]]
    den = [[[1.0, 1.0], [1.0, 2.0]], [[1.0, 3.0], [1.0]]]
    mm = LinearModel.from_transfer_function(num, den, Ts=Ts)
    assert (mm.ny, mm.nu) == (2, 2)
    g = mm.step_response(400)[-1]
    np.testing.assert_allclose(g, [[1.0, 1.0], [0.0, 3.0]], atol=1e-6)  # DC gains
    np.testing.assert_allclose(mm.D, [[0.0, 0.0], [1.0, 3.0]], atol=1e-12)
    # discrete z-domain: y(t) = 0.5 y(t-1) + u(t-1)
    md = LinearModel.from_transfer_function([1.0], [1.0, -0.5], Ts=1.0, domain="z")
    np.testing.assert_allclose(md.impulse_response(4).ravel(), 0.5 ** np.arange(4), atol=1e-12)


def test_simulate_matches_impulse_convolution():
    m = LinearModel.from_transfer_function([1.0, 2.0], [1.0, 3.0, 2.0], Ts=0.05)
    u = np.sin(np.arange(60) * 0.3)
    _, y = m.simulate(u[:, None])
    h = np.concatenate([[0.0], m.impulse_response(59).ravel()])
    np.testing.assert_allclose(y.ravel(), np.convolve(u, h)[:60], atol=1e-12)


def test_nonlinear_model_rk4_and_linearisation_against_finite_differences():
    def f(x, u):
        return ca.vertcat(x[1], -9.81 * ca.sin(x[0]) - 0.2 * x[1] + u[0])

    nm = NonlinearModel(f, lambda x, u: x[0], nx=2, nu=1, Ts=0.01, substeps=4)
    x0, u0 = np.array([0.3, -0.1]), np.array([0.5])
    lin = nm.linearize(x0, u0)
    eps = 1e-6
    J = np.column_stack(
        [(nm.step(x0 + eps * e, u0) - nm.step(x0 - eps * e, u0)) / (2 * eps) for e in np.eye(2)]
    )
    np.testing.assert_allclose(lin.A, J, atol=1e-8)
    Bfd = (nm.step(x0, u0 + eps) - nm.step(x0, u0 - eps)) / (2 * eps)
    np.testing.assert_allclose(lin.B.ravel(), Bfd, atol=1e-8)
    np.testing.assert_allclose(lin.C, [[1.0, 0.0]])
    # RK4 against a fine CVODES integration of the same ODE
    nc = NonlinearModel(f, nx=2, nu=1, Ts=0.01, integrator="cvodes")
    np.testing.assert_allclose(nm.step(x0, u0), nc.step(x0, u0), atol=1e-8)


def test_prediction_function_and_jacobian():
    nm = NonlinearModel(
        lambda x, u: ca.vertcat(x[1], -(x[0] ** 3) + u[0]), lambda x, u: x[0], nx=2, nu=1, Ts=0.05
    )
    fun = nm.prediction_function(6)
    x0 = np.array([0.2, 0.0])
    useq = np.linspace(-1, 1, 6)
    Y, J = fun(x0, useq)
    _, ysim = nm.simulate(useq[:, None], x0)
    X, _ = nm.simulate(useq[:, None], x0)
    np.testing.assert_allclose(np.asarray(Y).ravel(), X[1:, 0], atol=1e-12)
    eps = 1e-6
    Jfd = np.column_stack(
        [
            (
                np.asarray(fun(x0, useq + eps * e)[0]) - np.asarray(fun(x0, useq - eps * e)[0])
            ).ravel()
            / (2 * eps)
            for e in np.eye(6)
        ]
    )
    np.testing.assert_allclose(np.asarray(J), Jfd, atol=1e-7)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"A": [[1, 0]], "B": [[1]], "C": [[1]]}, "A must be square"),
        ({"A": [[1]], "B": [[1], [2]], "C": [[1]]}, r"B must have shape \(1, any\)"),
        ({"A": [[1]], "B": [[1]], "C": [[1, 2]]}, r"C must have shape \(any, 1\)"),
        ({"A": [[1]], "B": [[1]], "C": [[1]], "D": [[1, 2]]}, r"D must have shape \(1, 1\)"),
        ({"A": [[np.nan]], "B": [[1]], "C": [[1]]}, "A must contain only finite"),
        ({"A": "abc", "B": [[1]], "C": [[1]]}, "A must be a numeric matrix"),
    ],
)
def test_linear_model_shape_errors(kwargs, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        LinearModel(**kwargs, Ts=0.1)


@pytest.mark.parametrize("Ts", [0.0, -0.1, np.nan, np.inf, "x"])
def test_sampling_time_must_be_positive(Ts):
    with pytest.raises(ProblemDefinitionError, match="Ts must be a positive"):
        LinearModel([[1]], [[1]], [[1]], Ts=Ts)
    with pytest.raises(ProblemDefinitionError, match="Ts must be a positive"):
        NonlinearModel(lambda x, u: -x + u, nx=1, nu=1, Ts=Ts)


def test_transfer_function_errors():
    with pytest.raises(ProblemDefinitionError, match="must be proper"):
        LinearModel.from_transfer_function([1.0, 0.0, 0.0], [1.0, 1.0], Ts=0.1)
    with pytest.raises(ProblemDefinitionError, match="leading coefficient"):
        LinearModel.from_transfer_function([1.0], [0.0, 1.0], Ts=0.1)
    with pytest.raises(ProblemDefinitionError, match="same"):
        LinearModel.from_transfer_function([[[1.0], [1.0]]], [[[1.0, 1.0]]], Ts=0.1)
    with pytest.raises(ProblemDefinitionError, match="domain must be one of"):
        LinearModel.from_transfer_function([1.0], [1.0, 1.0], Ts=0.1, domain="w")


@pytest.mark.filterwarnings("ignore::FutureWarning")
def test_nonlinear_model_errors():
    with pytest.raises(ProblemDefinitionError, match="must return a vector of length 2"):
        NonlinearModel(lambda x, u: x[0] + u, nx=2, nu=1, Ts=0.1)
    with pytest.raises(ProblemDefinitionError, match="could not be evaluated"):
        NonlinearModel(lambda x, u: np.linalg.inv(x), nx=2, nu=1, Ts=0.1)
    with pytest.raises(ProblemDefinitionError, match="integrator must be one of"):
        NonlinearModel(lambda x, u: -x + u, nx=1, nu=1, Ts=0.1, integrator="euler")
    with pytest.raises(ProblemDefinitionError, match="nx must be >= 1"):
        NonlinearModel(lambda x, u: -x + u, nx=0, nu=1, Ts=0.1)
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    with pytest.raises(ProblemDefinitionError, match=r"inputs must be x \(3,\)"):
        NonlinearModel(ca.Function("f", [x, u], [x]), nx=3, nu=1, Ts=0.1)
