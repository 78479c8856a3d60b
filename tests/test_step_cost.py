"""The cost matrices of a step (robust_mpc.step_cost): one product for the QP's Hessian
and the unconstrained gain."""

from __future__ import annotations

import numpy as np
import pytest

from robust_mpc.step_cost import NormalEquationsGain, StepCost


def _reference_gain(G, w, lam):
    """``pinv([W^1/2 G; Lambda^1/2])[:, :m] W^1/2``: the least-squares gain by the SVD."""
    sw = np.sqrt(w)
    A = np.vstack([sw[:, None] * G, np.diag(np.sqrt(lam))])
    return np.linalg.pinv(A)[:, : G.shape[0]] * sw[None, :]


@pytest.mark.parametrize("lam", [0.0, 0.3])
def test_the_gain_and_hessian_equal_the_least_squares_solution(lam):
    rng = np.random.default_rng(1)
    G = rng.standard_normal((40, 6))
    w = rng.uniform(0.5, 2.0, 40)
    lam_vec = np.full(6, lam)
    cost = StepCost(G, w, lam_vec)
    np.testing.assert_allclose(cost.hessian, G.T @ np.diag(w) @ G + np.diag(lam_vec), rtol=1e-12)
    assert not cost.hessian.flags.writeable
    K_ref = _reference_gain(G, w, lam_vec)
    e = rng.standard_normal(40)
    # the first applications solve with the Cholesky factor, later ones use the dense K
    for _ in range(3):
        np.testing.assert_allclose(cost.gain @ e, K_ref @ e, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.asarray(cost.gain), K_ref, rtol=1e-9, atol=1e-12)
    assert cost.gain.shape == (6, 40)


def test_an_ill_conditioned_or_rank_deficient_matrix_falls_back_to_the_pseudo_inverse():
    rng = np.random.default_rng(2)
    G = rng.standard_normal((30, 4))
    G[:, 3] = G[:, 2]  # rank 3: G'WG is singular
    w = np.ones(30)
    cost = StepCost(G, w, np.zeros(4))
    e = rng.standard_normal(30)
    np.testing.assert_allclose(cost.gain @ e, np.linalg.pinv(G) @ e, rtol=1e-8, atol=1e-10)
    # an input weight makes it regular again: the Cholesky path
    reg = StepCost(G, w, np.full(4, 1e-2))
    np.testing.assert_allclose(
        reg.gain @ e, _reference_gain(G, w, np.full(4, 1e-2)) @ e, rtol=1e-8, atol=1e-10
    )
    assert isinstance(reg.gain, NormalEquationsGain)
