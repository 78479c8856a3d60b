"""Kalman filter and extended Kalman filter: optimality oracles, convergence, the DARE
gain, disturbance states, NaN measurements and argument validation."""

from __future__ import annotations

import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

from _systems import mimo, second_order
from robust_mpc import (
    ExtendedKalmanFilter,
    KalmanFilter,
    LinearModel,
    MeasurementError,
    NonlinearModel,
    ProblemDefinitionError,
)
from robust_mpc.observers import FilterSpec

DOCS = Path(__file__).resolve().parent.parent / "docs" / "observers.md"


def _pendulum(Ts: float = 0.05) -> NonlinearModel:
    """An undamped pendulum, angle measured: theta'' = -9.81 sin(theta) + u."""
    return NonlinearModel(
        lambda x, u: ca.vertcat(x[1], -9.81 * ca.sin(x[0]) + u[0]),
        lambda x, u: x[0],
        nx=2,
        nu=1,
        Ts=Ts,
        substeps=4,
    )


def _linear_truth(model: LinearModel, Q, R, x0, n: int, seed: int):
    """States, outputs ``y(t) = C x(t) + D u(t-1) + v`` and inputs of a noisy linear plant."""
    rng = np.random.default_rng(seed)
    X = np.empty((n, model.nx))
    Y = np.empty((n, model.ny))
    U = rng.standard_normal((n, model.nu))  # U[k] applied over [k, k+1]
    x, u_prev = np.asarray(x0, float), np.zeros(model.nu)
    for k in range(n):
        X[k] = x
        Y[k] = model.C @ x + model.D @ u_prev + rng.multivariate_normal(np.zeros(model.ny), R)
        x = model.step(x, U[k]) + rng.multivariate_normal(np.zeros(model.nx), Q)
        u_prev = U[k]
    return X, Y, U


# ----------------------------------------------------------------------------- oracles


def test_kalman_filter_equals_the_batch_posterior_mean():
    """For a linear Gaussian model x(t|t) is the mean of p(x(t) | y(0..t)): the weighted
    least-squares solution over the whole state trajectory (an independent computation)."""
    model = mimo()
    nx, ny = model.nx, model.ny
    Q = np.diag([0.02, 0.05, 0.01])
    R = np.array([[0.1, 0.02], [0.02, 0.2]])
    m0, P0 = np.array([0.5, -0.3, 0.2]), np.diag([1.0, 2.0, 0.5])
    T = 6
    _, Y, U = _linear_truth(model, Q, R, [1.0, 0.0, -1.0], T, seed=4)
    kf = KalmanFilter(model, Q=Q, R=R, x0=m0, P0=P0)
    u_prev = np.zeros(model.nu)
    for t in range(T):
        est = kf.update(Y[t], u_prev)
        # batch: unknowns x(0..t); residuals whitened by the inverse Cholesky factors
        n = (t + 1) * nx
        rows, rhs = [], []

        def add(block_cols, mat, vec, cov, rows=rows, rhs=rhs, n=n):
            W = np.linalg.inv(np.linalg.cholesky(cov))
            row = np.zeros((mat[0].shape[0], n))
            for col, M in zip(block_cols, mat, strict=True):
                row[:, col * nx : (col + 1) * nx] += M
            rows.append(W @ row)
            rhs.append(W @ vec)

        add([0], [np.eye(nx)], m0, P0)
        up = np.zeros(model.nu)
        for k in range(t + 1):
            add([k], [model.C], Y[k] - model.D @ up, R)
            if k < t:
                add([k + 1, k], [np.eye(nx), -model.A], model.B @ U[k], Q)
            up = U[k]
        sol = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
        np.testing.assert_allclose(est, sol[t * nx :], atol=1e-9)
        u_prev = U[t]
    assert ny == 2


def test_ekf_on_a_linear_model_is_the_kalman_filter():
    lin = mimo()
    A, B, C, D = (np.asarray(m) for m in (lin.A, lin.B, lin.C, lin.D))
    nl = NonlinearModel(
        lambda x, u: ca.mtimes(A, x) + ca.mtimes(B, u),
        lambda x, u: ca.mtimes(C, x) + ca.mtimes(D, u),
        nx=3,
        nu=2,
        Ts=lin.Ts,
        discrete=True,
    )
    Q, R = 0.01, [0.1, 0.2]
    _, Y, U = _linear_truth(lin, 0.01 * np.eye(3), np.diag(R), [1, 2, 3], 30, seed=1)
    for dist in ("none", "input", "output"):
        extra = {} if dist == "none" else {"disturbance": dist, "disturbance_noise": 0.003}
        kf = KalmanFilter(lin, Q=Q, R=R, **extra)
        ekf = ExtendedKalmanFilter(nl, Q=Q, R=R, **extra)
        u_prev = np.zeros(2)
        for k in range(30):
            np.testing.assert_allclose(
                ekf.update(Y[k], u_prev), kf.update(Y[k], u_prev), atol=1e-10
            )
            u_prev = U[k]
        np.testing.assert_allclose(ekf.P, kf.P, atol=1e-10)


# ----------------------------------------------------------------------------- convergence


def test_kalman_estimate_converges_from_a_wrong_state_and_stays_consistent():
    model = mimo()
    Q = np.diag([1e-3, 2e-3, 1e-3])
    R = np.diag([0.01, 0.02])
    n = 3000
    X, Y, U = _linear_truth(model, Q, R, [3.0, -2.0, 1.0], n, seed=7)
    kf = KalmanFilter(model, Q=Q, R=R, x0=np.zeros(3), P0=10.0)
    err = np.empty((n, 3))
    nees = np.empty(n)
    u_prev = np.zeros(2)
    for k in range(n):
        err[k] = kf.update(Y[k], u_prev) - X[k]
        nees[k] = err[k] @ np.linalg.solve(kf.P, err[k])
        u_prev = U[k]
    assert np.abs(err[0]).max() > 0.5  # started wrong
    sd = np.sqrt(np.diag(kf.P))
    # after 50 samples: bounded by 6 standard deviations at every one of the 2950 samples
    assert np.all(np.abs(err[50:]) < 6 * sd)
    # consistent: the normalised error squared averages nx = 3 (chi-square); the sample
    # mean of 2950 correlated values lies well inside [2, 4.5]
    assert 2.0 < nees[50:].mean() < 4.5
    # the empirical error covariance matches the filter's within 30 %
    emp = np.sqrt(np.mean(err[50:] ** 2, axis=0))
    np.testing.assert_allclose(emp, sd, rtol=0.3)


def test_steady_state_gain_is_the_dare_solution_and_the_time_varying_gain_converges():
    model = second_order()
    Q, R = np.diag([1e-3, 5e-4]), 0.04
    kss = KalmanFilter(model, Q=Q, R=R, steady_state=True)
    A, C = np.asarray(model.A), np.asarray(model.C)
    P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, np.array([[R]]))
    K = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    np.testing.assert_allclose(kss.K, K, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(kss.P_stationary, P, rtol=1e-10, atol=1e-14)
    # P solves the filter Riccati equation
    S = C @ P @ C.T + R
    resid = A @ P @ A.T - A @ P @ C.T @ np.linalg.solve(S, C @ P @ A.T) + Q - P
    assert np.abs(resid).max() < 1e-12
    # the time-varying filter's gain reaches it
    kf = KalmanFilter(model, Q=Q, R=R, P0=5.0)
    for _ in range(400):
        kf.update([0.0], [0.0])
    np.testing.assert_allclose(kf.gain, K, rtol=1e-8)
    # the stationary filter uses that gain from the first sample on
    kss.update([1.0], [0.0])
    np.testing.assert_allclose(kss.gain, K)
    np.testing.assert_allclose(kss.x, K.ravel() * 1.0)


def test_steady_state_filter_converges():
    model = mimo()
    Q, R = 1e-3 * np.eye(3), np.diag([0.01, 0.02])
    X, Y, U = _linear_truth(model, Q, R, [2.0, -2.0, 2.0], 400, seed=2)
    kf = KalmanFilter(model, Q=Q, R=R, steady_state=True)
    u_prev, err = np.zeros(2), []
    for k in range(400):
        err.append(kf.update(Y[k], u_prev) - X[k])
        u_prev = U[k]
    err = np.array(err)
    sd = np.sqrt(np.diag(kf.P))
    assert np.abs(err[0]).max() > 1.0
    assert np.all(np.abs(err[60:]) < 6 * sd)


@pytest.mark.parametrize("kind", ["input", "output"])
def test_disturbance_states_estimate_a_constant_disturbance_without_bias(kind):
    model = second_order()
    d = 0.4
    kf = KalmanFilter(model, Q=1e-6, R=1e-4, disturbance=kind, disturbance_noise=1e-3)
    plain = KalmanFilter(model, Q=1e-6, R=1e-4)
    rng = np.random.default_rng(5)
    x, u_prev = np.zeros(2), np.zeros(1)
    est, innov, innov_plain = [], [], []
    for k in range(600):
        y = model.output(x) + (d if kind == "output" else 0.0) + 0.01 * rng.standard_normal()
        kf.update(y, u_prev)
        plain.update(y, u_prev)
        est.append(kf.disturbance_estimate[0])
        innov.append(kf.innovation[0])
        innov_plain.append(plain.innovation[0])
        u = np.array([np.sin(0.02 * k)])
        x = model.step(x, u + (d if kind == "input" else 0.0))
        u_prev = u
    assert kf.nx == 3 and kf.nd == 1 and kf.model.nx == 3
    assert abs(np.mean(est[-200:]) - d) < 0.02
    # the augmented filter's innovations have zero mean; the plain filter's are biased
    assert abs(np.mean(innov[-200:])) < 0.003
    assert abs(np.mean(innov_plain[-200:])) > 0.01


def test_ekf_converges_on_a_swinging_pendulum():
    pend = _pendulum()
    ekf = ExtendedKalmanFilter(pend, Q=np.diag([1e-8, 1e-6]), R=1e-4, x0=[0.5, 0.0], P0=1.0)
    rng = np.random.default_rng(11)
    x, u = np.array([1.5, 2.0]), np.zeros(1)  # a large swing: strongly nonlinear
    err = []
    for _ in range(400):
        y = pend.output(x) + 0.01 * rng.standard_normal(1)
        err.append(ekf.update(y, u) - x)
        x = pend.step(x, u)
    err = np.abs(np.array(err))
    assert err[0, 1] > 1.9  # the first update fixes the angle, not the rate
    assert err[100:, 0].max() < 0.02  # rad
    assert err[100:, 1].max() < 0.1  # rad/s


def test_ekf_with_an_integrator_inside_the_model():
    """A CVODES model: the Jacobians are built on MX symbols."""
    tank = NonlinearModel(
        lambda x, u: (u[0] - 0.5 * ca.sqrt(ca.fmax(x[0], 1e-9))) / 1.5,
        nx=1,
        nu=1,
        Ts=0.5,
        integrator="cvodes",
    )
    ekf = ExtendedKalmanFilter(tank, Q=1e-6, R=1e-4, x0=[0.5], P0=1.0)
    x, u = np.array([1.0]), np.array([0.5])
    for _ in range(30):
        ekf.update(tank.output(x), u)
        x = tank.step(x, u)
    assert abs(ekf.x[0] - x[0]) < 1e-3


def test_ekf_with_disturbance_states_builds_an_augmented_model():
    ekf = ExtendedKalmanFilter(
        _pendulum(), Q=1e-6, R=1e-4, disturbance="input", disturbance_noise=1e-4
    )
    aug = ekf.model
    assert isinstance(aug, NonlinearModel) and aug.nx == 3 and aug.nu == 1 and aug.ny == 1
    # the input disturbance adds to u; it is held constant
    x_next = aug.step([0.1, 0.0, 0.5], [0.2])
    np.testing.assert_allclose(x_next[:2], _pendulum().step([0.1, 0.0], [0.7]))
    assert x_next[2] == 0.5


# ----------------------------------------------------------------------------- NaN, API


def test_nan_measurement_skip_uses_the_finite_outputs_and_flags_it():
    model = mimo()
    kf = KalmanFilter(model, Q=0.01, R=[0.1, 0.1], nan_policy="skip")
    ref = KalmanFilter(model, Q=0.01, R=[0.1, 0.1])
    kf.update([1.0, 2.0], [0.0, 0.0])
    ref.update([1.0, 2.0], [0.0, 0.0])
    assert not kf.skipped
    # every output NaN: the prediction stands
    prior = ref.predict([0.5, 0.0])
    np.testing.assert_allclose(kf.update([np.nan, np.nan], [0.5, 0.0]), prior)
    assert kf.skipped and np.isnan(kf.innovation).all()
    np.testing.assert_allclose(kf.P, ref.P)
    # one output NaN: the update uses the other one (a filter of output 1 alone)
    one = KalmanFilter(
        LinearModel(model.A, model.B, model.C[1:], model.D[1:], Ts=model.Ts), Q=0.01, R=0.1
    )
    one.reset(x0=kf.x, P0=kf.P)
    one._posterior = True
    est = kf.update([np.nan, 0.3], [0.0, 0.0])
    np.testing.assert_allclose(est, one.update([0.3], [0.0, 0.0]), atol=1e-12)
    assert kf.skipped and kf.gain.shape == (3, 1)


def test_nan_measurement_raises_by_default():
    kf = KalmanFilter(second_order(), Q=0.01, R=0.1)
    with pytest.raises(MeasurementError, match=r"y must be finite .*nan_policy='skip'"):
        kf.update([np.nan], [0.0])


def test_predict_correct_and_update_agree_and_reset_returns_to_the_prior():
    model = mimo()
    a = KalmanFilter(model, Q=0.01, R=0.1, x0=[1, 2, 3])
    b = KalmanFilter(model, Q=0.01, R=0.1, x0=[1, 2, 3])
    assert not a.is_posterior
    a.correct([0.1, 0.2], [0.0, 0.0])
    a.predict([1.0, -1.0])
    x = a.correct([0.3, 0.1], [1.0, -1.0])
    b.update([0.1, 0.2], [0.0, 0.0])
    np.testing.assert_allclose(b.update([0.3, 0.1], [1.0, -1.0]), x)
    assert b.is_posterior
    b.reset()
    np.testing.assert_allclose(b.x, [1, 2, 3])
    np.testing.assert_allclose(b.P, np.eye(3))
    assert not b.is_posterior


def test_spec_is_frozen_and_attributes_are_read_only():
    kf = KalmanFilter(second_order(), Q=[0.1, 0.2], R=0.3)
    assert isinstance(kf.spec, FilterSpec)
    np.testing.assert_allclose(kf.spec.Q, np.diag([0.1, 0.2]))
    with pytest.raises(AttributeError):
        kf.spec.Q = np.eye(2)  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        kf.spec.R[0, 0] = 1.0
    with pytest.raises(AttributeError, match=r"KalmanFilter.K is read-only: build a new filter"):
        kf.K = np.zeros((2, 1))
    x = kf.x
    x[0] = 99.0
    assert kf.x[0] == 0.0


def test_estimate_for_picks_the_whole_estimate_or_the_plant_states():
    kf = KalmanFilter(
        second_order(), Q=0.01, R=0.1, x0=[1, 2, 3], disturbance="output", disturbance_noise=0.1
    )
    np.testing.assert_allclose(kf.estimate_for(3), [1, 2, 3])
    np.testing.assert_allclose(kf.estimate_for(2), [1, 2])
    with pytest.raises(
        ProblemDefinitionError, match=r"2 plant states, 1 disturbance states\); a model with nx=4"
    ):
        kf.estimate_for(4)


# ----------------------------------------------------------------------------- validation

_SO = second_order()  # nx=2, nu=1, ny=1


_CASES = [
    (
        {"Q": np.eye(3)},
        r"Q must be a number, a vector of 2 variances or a \(2, 2\) matrix "
        r"\(got shape \(3, 3\)\)",
    ),
    ({"Q": [[1.0, np.nan], [np.nan, 1.0]]}, r"Q must contain only finite numbers"),
    ({"Q": [[1.0, 0.5], [0.0, 1.0]]}, r"Q must be symmetric \(got max \|Q - Q'\| = 0.5\)"),
    (
        {"Q": [[1.0, 0.0], [0.0, -0.1]]},
        r"Q must be symmetric positive semi-definite \(got smallest eigenvalue -0.1\)",
    ),
    (
        {"Q": "big"},
        r"Q must be a number, a vector of 2 variances or a \(2, 2\) matrix \(got 'big'\)",
    ),
    ({"R": 0.0}, r"R must be symmetric positive definite \(got smallest eigenvalue 0\)"),
    (
        {"R": [0.1, 0.2]},
        r"R must be a number, a vector of 1 variances or a \(1, 1\) matrix "
        r"\(got shape \(2,\)\)",
    ),
    (
        {"P0": -1.0},
        r"P0 must be symmetric positive semi-definite \(got smallest eigenvalue -1\)",
    ),
    ({"P0": np.eye(3)}, r"P0 must be .*\(2, 2\) matrix \(got shape \(3, 3\)\)"),
    ({"x0": [1.0, 2.0, 3.0]}, r"x0 must have 2 entries \(got 3\)"),
    ({"x0": [1.0, np.nan]}, r"x0 must contain only finite numbers"),
    (
        {"disturbance": "inputs"},
        r"disturbance must be one of 'none', 'input', 'output' \(got 'inputs'\)",
    ),
    (
        {"disturbance": "input"},
        r"disturbance_noise is required with disturbance='input'.*\(got None\)",
    ),
    (
        {"disturbance_noise": 0.1},
        r"disturbance_noise needs disturbance='input' or 'output' "
        r"\(got disturbance='none', disturbance_noise=0.1\)",
    ),
    (
        {"disturbance": "output", "disturbance_noise": 0.0},
        r"disturbance_noise must be symmetric positive definite \(got smallest eigenvalue 0\)",
    ),
    (
        {"disturbance": "output", "disturbance_noise": 0.1, "x0": [1.0]},
        r"x0 must have 2 or 3 entries \(got 1\)",
    ),
    ({"steady_state": 1}, r"steady_state must be True or False \(got 1\)"),
    ({"nan_policy": "ignore"}, r"nan_policy must be one of 'raise', 'skip' \(got 'ignore'\)"),
]


@pytest.mark.parametrize(("kwargs", "message"), _CASES)
def test_kalman_filter_validation(kwargs, message):
    args = {"Q": 0.01, "R": 0.1, **kwargs}
    with pytest.raises(ProblemDefinitionError, match=message):
        KalmanFilter(_SO, **args)


@pytest.mark.parametrize(
    ("kwargs", "message"), [case for case in _CASES if "steady_state" not in case[0]]
)
def test_extended_kalman_filter_validation(kwargs, message):
    """The same arguments, the same messages (the pendulum has the sizes of _SO)."""
    args = {"Q": 0.01, "R": 0.1, **kwargs}
    with pytest.raises(ProblemDefinitionError, match=message):
        ExtendedKalmanFilter(_pendulum(), **args)


def test_model_types_are_checked():
    with pytest.raises(
        ProblemDefinitionError,
        match=r"model must be a LinearModel \(use ExtendedKalmanFilter\) \(got NonlinearModel\)",
    ):
        KalmanFilter(_pendulum(), Q=0.1, R=0.1)
    with pytest.raises(
        ProblemDefinitionError,
        match=r"model must be a NonlinearModel \(use KalmanFilter\) \(got LinearModel\)",
    ):
        ExtendedKalmanFilter(_SO, Q=0.1, R=0.1)
    with pytest.raises(ProblemDefinitionError, match=r"model must be a LinearModel \(got str\)"):
        KalmanFilter("plant", Q=0.1, R=0.1)  # type: ignore[arg-type]
    with pytest.raises(
        ProblemDefinitionError, match=r"model must be a NonlinearModel \(got dict\)"
    ):
        ExtendedKalmanFilter({}, Q=0.1, R=0.1)  # type: ignore[arg-type]


def test_ekf_validation_names_the_parameter():
    with pytest.raises(ProblemDefinitionError, match=r"R must be symmetric positive definite"):
        ExtendedKalmanFilter(_pendulum(), Q=0.1, R=-1.0)
    with pytest.raises(ProblemDefinitionError, match=r"disturbance must be one of"):
        ExtendedKalmanFilter(_pendulum(), Q=0.1, R=0.1, disturbance="state")
    with pytest.raises(ProblemDefinitionError, match=r"nan_policy must be one of 'raise', 'skip'"):
        ExtendedKalmanFilter(_pendulum(), Q=0.1, R=0.1, nan_policy="drop")


def test_undetectable_models_are_refused():
    # a second integrator the output does not see
    model = LinearModel([[1.0, 0.0], [0.0, 1.0]], [[1.0], [1.0]], [[1.0, 0.0]], Ts=1.0)
    with pytest.raises(
        ProblemDefinitionError,
        match=r"\(A, C\) must be detectable: the mode at 1 is on or outside the unit circle",
    ):
        KalmanFilter(model, Q=0.1, R=0.1)
    # an input disturbance on a plant with a differentiating zero at 1 (no static gain)
    diff = LinearModel([[0.5]], [[1.0]], [[-0.5]], [[1.0]], Ts=1.0)  # (z - 1)/(z - 0.5)
    with pytest.raises(
        ProblemDefinitionError, match=r"the model with its disturbance states must be detectable"
    ):
        KalmanFilter(diff, Q=0.1, R=0.1, disturbance="input", disturbance_noise=0.1)


def test_steady_state_without_a_stabilising_dare_solution_is_refused():
    # an unstable mode without process noise still has a stabilising solution (the
    # estimate of a noise-free unstable mode converges)
    model = LinearModel([[1.2]], [[1.0]], [[1.0]], Ts=1.0)
    kf = KalmanFilter(model, Q=0.0, R=0.1, steady_state=True)
    assert np.abs(1.2 * (1 - kf.K[0, 0])) < 1.0
    # an integrator without process noise has none: the gain would decay to zero
    unit = LinearModel([[1.0]], [[1.0]], [[1.0]], Ts=1.0)
    with pytest.raises(
        ProblemDefinitionError,
        match=r"steady_state=True needs a stabilising solution of the DARE .*"
        r"give Q a component on every mode on the unit circle",
    ):
        KalmanFilter(unit, Q=0.0, R=0.1, steady_state=True)


def test_step_arguments_are_checked():
    kf = KalmanFilter(mimo(), Q=0.01, R=0.1)
    with pytest.raises(MeasurementError, match=r"y must have 2 entries \(got shape \(3,\)\)"):
        kf.correct([1.0, 2.0, 3.0])
    with pytest.raises(MeasurementError, match=r"y must not be infinite \(got \[inf, 0.0\]\)"):
        kf.correct([np.inf, 0.0])
    with pytest.raises(MeasurementError, match=r"y must be numeric \(got 'a'\)"):
        kf.correct("a")
    with pytest.raises(
        ProblemDefinitionError, match=r"u must be a finite vector of 2 entries \(got \[1.0\]\)"
    ):
        kf.predict([1.0])
    with pytest.raises(ProblemDefinitionError, match=r"u must be a finite vector of 2 entries"):
        kf.update([0.0, 0.0], [np.nan, 0.0])
    with pytest.raises(ProblemDefinitionError, match=r"x0 must have 3 entries \(got 2\)"):
        kf.reset(x0=[1.0, 2.0])
    with pytest.raises(ProblemDefinitionError, match=r"P0 must be symmetric"):
        kf.reset(P0=[[1, 2, 0], [0, 1, 0], [0, 0, 1]])


def test_a_model_that_returns_nan_is_a_named_error():
    bad = NonlinearModel(lambda x, u: ca.sqrt(x[0]) + u[0], nx=1, nu=1, Ts=1.0, discrete=True)
    ekf = ExtendedKalmanFilter(bad, Q=0.1, R=0.1, x0=[-1.0])
    with pytest.raises(
        ProblemDefinitionError,
        match=r"the model's transition returned non-finite values at x=\[-1.0\]",
    ):
        ekf.predict([0.0])


# ----------------------------------------------------------------------------- docs


def _doc_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOCS.read_text(), re.S)


@pytest.mark.parametrize("index", range(len(_doc_blocks())))
def test_the_examples_of_the_observers_page_run(index):
    code = _doc_blocks()[index]
    exec(compile(code, "<docs/observers.md>", "exec"), {"__name__": "__docs__"})


def test_the_observers_page_has_examples():
    assert len(_doc_blocks()) >= 2
