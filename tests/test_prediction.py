"""G and the base response: finite differences, superposition, move parameterisations."""

from __future__ import annotations

import numpy as np
import pytest

from _systems import cart_table, mimo, second_order
from robust_mpc import (
    DisturbanceModel,
    Epsac,
    Laguerre,
    LinearModel,
    MoveBlocking,
    ProblemDefinitionError,
)
from robust_mpc.prediction import EpsacMoves, ForcedResponse


def _response_to(model, useq, x0):
    """y(t+1..t+N) of a full simulation under useq (N, nu) from x0, last input held."""
    N = useq.shape[0]
    u_ext = np.vstack([useq, useq[-1:]])
    _, y = model.simulate(u_ext, x0)
    return y[1 : N + 1]


@pytest.mark.parametrize("N1", [1, 3])
def test_G_columns_are_the_responses_to_pulses_and_a_final_step(N1):
    m = second_order()
    N2, Nu = 15, 4
    c = Epsac(m, N2=N2, Nu=Nu, N1=N1)
    G = c.G
    assert G.shape == (N2 - N1 + 1, Nu)
    zero = np.zeros((N2, 1))
    for j in range(Nu):
        u = zero.copy()
        if j < Nu - 1:
            u[j] = 1.0  # a pulse
        else:
            u[j:] = 1.0  # the last move is held
        y = _response_to(m, u, np.zeros(m.nx))[N1 - 1 :, 0]
        np.testing.assert_allclose(G[:, j], y, atol=1e-12)
    # the conventions' closed form: G[k, j] = h_(k-j+1), last column g_(k-Nu+1)
    h = m.impulse_response(N2).ravel()
    g = m.step_response(N2).ravel()
    for k in range(N1, N2 + 1):
        for j in range(1, Nu + 1):
            idx = k - j + 1 if j < Nu else k - Nu + 1
            want = 0.0 if idx < 1 else (h[idx - 1] if j < Nu else g[idx - 1])
            assert G[k - N1, j - 1] == pytest.approx(want, abs=1e-14)
    if N1 == 1:  # lower triangular
        assert np.allclose(np.triu(G[:Nu, :], 1), 0.0)


@pytest.mark.parametrize(
    "param",
    [None, MoveBlocking((2, 3, 5, 20)), MoveBlocking.spread(5, 30, growth=1.5), Laguerre(4, 0.7)],
    ids=["epsac", "blocking", "spread", "laguerre"],
)
@pytest.mark.parametrize("base", ["hold", "shifted"])
def test_superposition_ybase_plus_GU_equals_full_simulation(param, base):
    m = mimo()
    rng = np.random.default_rng(1)
    c = Epsac(
        m,
        N2=30,
        Nu=3,
        parameterization=param,
        base=base,
        x0=rng.normal(size=3),
        u0=[0.3, -0.2],
        disturbance=DisturbanceModel.white_noise(),
    )
    # a few steps so that the model state and the shifted base sequence are non-trivial
    for k in range(4):
        y = m.output(c.model_state, c.last_input)  # the plant equals the model: n = 0
        res = c.step(y, [np.sin(k), 1.0])
    x_now = c.model_state
    y = m.output(x_now, c.last_input)
    res = c.step(y, [0.5, -0.5])
    full = _response_to(m, np.asarray(res.u_sequence), x_now)
    np.testing.assert_allclose(res.y_pred, full, atol=1e-10)
    base_only = _response_to(m, np.asarray(res.u_base), x_now)
    np.testing.assert_allclose(res.y_base, base_only, atol=1e-10)
    # and the G of the controller carries the difference
    np.testing.assert_allclose((c.G @ res.U).reshape(2, -1).T, full - base_only, atol=1e-10)


def test_feedforward_u_base_is_used():
    m = second_order()
    c = Epsac(m, N2=20, Nu=2, disturbance=DisturbanceModel.white_noise())
    ub = np.linspace(0, 1, 20)[:, None]
    res = c.step(0.0, 0.0, u_base=ub)
    np.testing.assert_allclose(res.u_base, ub)
    np.testing.assert_allclose(res.y_base, _response_to(m, ub, np.zeros(m.nx)), atol=1e-12)


def test_reference_trajectory_alpha():
    m = second_order()
    c = Epsac(m, N2=10, Nu=1, alpha=0.8)
    res = c.step(0.2, 1.0)
    k = np.arange(1, 11)
    np.testing.assert_allclose(res.reference.ravel(), 1.0 + (0.2 - 1.0) * 0.8**k, atol=1e-12)


def test_disturbance_predictors():
    ar = DisturbanceModel(C=(1.0,), D=(1.0, -0.8)).predictor(5)
    ar.update(0.0)
    ar.update(1.0)
    np.testing.assert_allclose(ar.predict(), 0.8 ** np.arange(1, 6))
    integ = DisturbanceModel().predictor(4)
    integ.update(0.3)
    np.testing.assert_allclose(integ.predict(), 0.3)
    white = DisturbanceModel.white_noise().predictor(3)
    white.update(5.0)
    np.testing.assert_allclose(white.predict(), 0.0)
    # C(q^-1) = 1 + 0.5 q^-1 with an integrator: n(t+k|t) = n(t) + 0.5 e(t) for all k
    cm = DisturbanceModel(C=(1.0, 0.5), D=(1.0, -1.0)).predictor(3)
    cm.update(1.0)  # e(0) = 1
    np.testing.assert_allclose(cm.predict(), 1.5)


def test_disturbance_model_errors():
    with pytest.raises(ProblemDefinitionError, match="C must be a monic polynomial"):
        DisturbanceModel(C=(2.0, 1.0))
    with pytest.raises(ProblemDefinitionError, match="D must be a monic polynomial"):
        DisturbanceModel(D=(0.5, -1.0))
    with pytest.raises(ProblemDefinitionError, match="roots inside the unit circle"):
        DisturbanceModel(C=(1.0, -2.0))


def test_parameterization_errors():
    with pytest.raises(ProblemDefinitionError, match="Laguerre pole a"):
        Laguerre(3, 1.0)
    with pytest.raises(ProblemDefinitionError, match="blocks must hold at least one"):
        MoveBlocking(())
    with pytest.raises(ProblemDefinitionError, match=r"blocks\[1\] must be >= 1"):
        MoveBlocking((2, 0))
    with pytest.raises(ProblemDefinitionError, match="move blocks must start inside the horizon"):
        Epsac(second_order(), N2=5, parameterization=MoveBlocking((3, 3, 1)))
    with pytest.raises(ProblemDefinitionError, match="Nu <= N2"):
        EpsacMoves(6).basis(5)


def test_cart_table_G_is_ill_conditioned_as_the_paper_says():
    c = Epsac(cart_table(), N2=400, Nu=10)
    s = np.linalg.svd(c.G, compute_uv=False)
    assert s[0] / s[-1] > 1e4  # the SVD approach exists because of this
    assert np.linalg.cond(c.hessian) > 1e8


@pytest.mark.parametrize(
    "system,N2",
    [(mimo, 30), (cart_table, 400), (second_order, 50)],
    ids=["mimo", "cart-table", "second-order"],
)
def test_forced_response_equals_the_toeplitz_product(system, N2):
    m = system()
    _, T = m.free_response_matrices(N2)
    fr = ForcedResponse.build(m.A, m.B, m.C, m.D, T, N2)
    assert fr is not None
    rng = np.random.default_rng(5)
    for u in (rng.standard_normal((N2, m.nu)), np.cumsum(rng.standard_normal((N2, m.nu)), axis=0)):
        exact = T @ u.T.reshape(-1)
        np.testing.assert_allclose(
            fr(u), exact, rtol=0, atol=1e-9 * np.abs(T).max() * np.abs(u).sum()
        )


def _clustered(nx: int) -> LinearModel:
    """A chain of nx identical poles at 0.999: its characteristic polynomial has binomial
    coefficients that the recursion cannot reproduce over a long horizon."""
    A = 0.999 * np.eye(nx) + 0.01 * np.eye(nx, k=1)
    B = np.zeros((nx, 1))
    B[-1] = 1.0
    C = np.zeros((1, nx))
    C[0, 0] = 1.0
    return LinearModel(A, B, C, Ts=0.01)


def test_forced_response_declines_what_it_cannot_reproduce_and_epsac_keeps_the_product():
    m = _clustered(8)  # docs/benchmarks.md: 8 poles over 400 samples already fail
    N2 = 400
    _, T = m.free_response_matrices(N2)
    assert ForcedResponse.build(m.A, m.B, m.C, m.D, T, N2) is None
    m3 = _clustered(3)  # the same chain, short: reproduced
    assert (
        ForcedResponse.build(m3.A, m3.B, m3.C, m3.D, m3.free_response_matrices(N2)[1], N2)
        is not None
    )
    # the controller falls back to T vec(u): its base response still equals a simulation
    rng = np.random.default_rng(2)
    x0 = rng.normal(size=m.nx)
    c = Epsac(m, N2=N2, Nu=3, x0=x0, disturbance=DisturbanceModel.white_noise())
    ub = np.sin(np.arange(N2) / 20.0)[:, None]
    res = c.step(m.output(x0), 1.0, u_base=ub)
    np.testing.assert_allclose(
        res.y_base, _response_to(m, ub, x0), rtol=0, atol=1e-8 * np.abs(res.y_base).max()
    )
