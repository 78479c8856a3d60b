"""SVD conditioning (robust_mpc.conditioning): maps, Cp, hypersphere, properties."""

from __future__ import annotations

import numpy as np
import pytest

from robust_mpc import LinearModel
from robust_mpc.conditioning import (
    condition,
    condition_number,
    contribution_profile,
    contribution_profile_from_impulse,
    epsac_G,
    hypersphere_singular_values,
    map_singular_values,
    model_set,
    parameter_box,
    parameter_samples,
    set_singular_values,
    thin_svd,
)
from robust_mpc.exceptions import ProblemDefinitionError


def _random_model(rng: np.random.Generator, unstable: bool) -> LinearModel:
    nx = int(rng.integers(2, 5))
    A = rng.normal(size=(nx, nx))
    rho = np.max(np.abs(np.linalg.eigvals(A)))
    A = A / rho * (rng.uniform(1.02, 1.3) if unstable else rng.uniform(0.3, 0.95))
    B = rng.normal(size=(nx, 1))
    C = rng.normal(size=(1, nx))
    return LinearModel(A, B, C, Ts=0.1)


def _models(n: int = 24):
    rng = np.random.default_rng(1234)
    return [_random_model(rng, unstable=bool(i % 2)) for i in range(n)]


def test_cp_starts_at_one_and_does_not_increase():
    m = LinearModel.from_transfer_function([1.0], [1.0, 1.0, 0.0], Ts=0.1)
    G = epsac_G(m, N2=20, Nu=6)
    cp = contribution_profile(G)
    assert cp[0] == pytest.approx(1.0, abs=1e-15)
    assert np.all(np.diff(cp) <= 1e-15)
    h = m.impulse_response(20)[:, 0, 0]
    np.testing.assert_allclose(cp, contribution_profile_from_impulse(h, 6), rtol=1e-12)
    np.testing.assert_allclose(cp, abs(h[0]) / np.cumsum(np.abs(h[:6])), rtol=1e-12)


def test_affine_map_keeps_end_points_and_follows_cp():
    s = np.array([10.0, 5.0, 2.0, 1.0])
    cp = np.array([1.0, 0.5, 0.25, 0.2])
    sc = map_singular_values(s, cp)
    assert sc[0] == 10.0 and sc[-1] == 1.0
    np.testing.assert_allclose(sc[1:3], 1.0 + 9.0 * (cp[1:3] - 0.2) / 0.8)
    # the clamp never lowers a value
    sc2 = map_singular_values(s, np.array([1.0, 0.21, 0.205, 0.2]), clamp=True)
    assert np.all(sc2 >= s) and sc2[1] == 5.0


def test_nu_one_and_two_unchanged():
    np.testing.assert_array_equal(map_singular_values([3.0], [1.0]), [3.0])
    np.testing.assert_array_equal(map_singular_values([3.0, 1.0], [1.0, 0.4]), [3.0, 1.0])
    m = _models(1)[0]
    for Nu in (1, 2):
        c = condition(epsac_G(m, N2=8, Nu=Nu))
        np.testing.assert_allclose(c.sigma_C, c.sigma, rtol=1e-14)
        np.testing.assert_allclose(c.G_C, c.G, atol=1e-12 * np.abs(c.G).max())


def test_identity_map_returns_G_itself():
    G = epsac_G(_models(1)[0], N2=10, Nu=4)
    c = condition(G, sigma_map="identity")
    np.testing.assert_array_equal(c.G_C, G)
    assert c.cp is None


def test_flat_profile_keeps_inner_values():
    s = np.array([4.0, 3.0, 2.0])
    np.testing.assert_array_equal(map_singular_values(s, [1.0, 1.0, 1.0]), s)


def test_svd_of_G_C_returns_sigma_C_with_T_and_V_unchanged():
    for m in _models():
        G = epsac_G(m, N2=15, Nu=5)
        c = condition(G)
        s = np.linalg.svd(c.G_C, compute_uv=False)
        np.testing.assert_allclose(s, c.sigma_C, rtol=1e-9)
        # same singular vectors: G_C V = T diag(sigma_C) and T' G_C = diag(sigma_C) V'
        np.testing.assert_allclose(c.G_C @ c.V, c.T * c.sigma_C, atol=1e-10 * c.sigma_C[0])
        np.testing.assert_allclose(
            c.T.T @ c.G_C, c.sigma_C[:, None] * c.V.T, atol=1e-10 * c.sigma_C[0]
        )
        assert np.all(c.sigma_C > 0) and np.all(np.diff(c.sigma_C) <= 0)
        assert c.sigma_C[0] == c.sigma[0] and c.sigma_C[-1] == c.sigma[-1]


def test_property_random_systems_with_uncertainty_sets():
    """Seeded sampling of stable and unstable systems and perturbed sets."""
    rng = np.random.default_rng(7)
    for trial in range(20):
        m = _random_model(rng, unstable=bool(trial % 2))
        Nu = int(rng.integers(1, 7))
        N2 = int(rng.integers(Nu, 20))
        G = epsac_G(m, N2=N2, Nu=Nu)
        pert = [
            LinearModel(
                m.A * (1 + 0.05 * rng.normal()), m.B * (1 + 0.2 * rng.normal()), m.C, Ts=m.Ts
            )
            for _ in range(4)
        ]
        S = set_singular_values([epsac_G(p, N2=N2, Nu=Nu) for p in pert])
        for last in ("nominal", "max"):
            c = condition(G, sigma_set=S, last=last)
            assert np.all(c.sigma_C > 0)
            assert np.all(np.diff(c.sigma_C) <= 1e-15 * c.sigma_C[0])
            assert c.sigma_C[0] >= c.sigma[0]  # never shrinks
            assert c.sigma_C[0] == pytest.approx(max(c.sigma[0], S[:, 0].max()), rel=1e-14)
            np.testing.assert_allclose(np.linalg.svd(c.G_C, compute_uv=False), c.sigma_C, rtol=1e-8)
            T2, s2, V2 = thin_svd(G)
            np.testing.assert_array_equal(c.T, T2)
            np.testing.assert_array_equal(c.V, V2)
            if Nu > 1:
                expect_last = c.sigma[-1] if last == "nominal" else max(c.sigma[-1], S[:, -1].max())
                assert c.sigma_C[-1] == pytest.approx(expect_last, rel=1e-14)


def test_hypersphere_never_below_nominal():
    s = np.array([2.0, 1.0, 0.5])
    sc = hypersphere_singular_values(s, np.array([[1.0, 0.5, 0.2]]), [1.0, 0.5, 0.3])
    assert sc[0] == 2.0  # smaller set models do not shrink sigma_C1
    sc = hypersphere_singular_values(s, np.array([[3.0, 1.5, 0.9]]), [1.0, 0.5, 0.3], last="max")
    assert sc[0] == 3.0 and sc[-1] == 0.9
    assert sc[1] == pytest.approx(0.9 + 2.1 * (0.5 - 0.3) / 0.7)


def test_multi_output_cp_uses_norm_over_outputs():
    G = np.array([[3.0, 0.0], [1.0, 3.0], [4.0, 0.0], [2.0, 4.0]])  # 2 outputs x 2 rows
    cp = contribution_profile(G, ny=2)
    assert cp[1] == pytest.approx(5.0 / (np.hypot(1.0, 2.0) + 5.0))


def test_condition_number():
    assert condition_number([4.0, 2.0]) == 2.0
    assert condition_number([4.0, 0.0]) == float("inf")


def test_parameter_box_and_samples():
    box = parameter_box({"a": 1.0, "b": 2.0, "c": 3.0}, {"a": (0.5, 1.5), "b": (2.0, 4.0)})
    assert len(box) == 4 and all(p["c"] == 3.0 for p in box)
    assert {(p["a"], p["b"]) for p in box} == {(0.5, 2.0), (0.5, 4.0), (1.5, 2.0), (1.5, 4.0)}
    smp = parameter_samples({"a": 1.0}, {"a": (0.0, 2.0)}, 50, seed=3)
    assert len(smp) == 50 and all(0.0 <= p["a"] <= 2.0 for p in smp)
    assert smp == parameter_samples({"a": 1.0}, {"a": (0.0, 2.0)}, 50, seed=3)
    models = model_set(lambda a, b, c: LinearModel([[0.5]], [[a]], [[b]], Ts=0.1), box)
    assert [float(m.B[0, 0]) for m in models] == [p["a"] for p in box]


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: thin_svd(np.ones((2, 3))), "rows >= columns"),
        (lambda: thin_svd([[np.nan]]), "finite"),
        (lambda: contribution_profile(np.array([[0.0], [1.0]])), "non-zero first impulse"),
        (
            lambda: contribution_profile(np.ones((3, 1)), ny=2),
            "ny must be a positive integer dividing",
        ),
        (lambda: contribution_profile(np.ones((4, 3)), ny=2), "at least Nu rows"),
        (lambda: contribution_profile_from_impulse([1.0, 2.0], 3), "1 <= Nu <= len"),
        (lambda: contribution_profile_from_impulse([0.0, 2.0], 2), "non-zero first impulse"),
        (lambda: map_singular_values([1.0, 2.0], [1.0, 0.5]), "decreasing"),
        (lambda: map_singular_values([2.0, 1.0], [1.0]), "one entry per singular value"),
        (lambda: map_singular_values([2.0, 1.0], [1.0, 1.5]), "non-increasing"),
        (lambda: map_singular_values([2.0, 1.0], [1.0, 0.5], first=0.5), "0 <= last <= first"),
        (
            lambda: hypersphere_singular_values([2.0, 1.0], np.ones((2, 3)), [1.0, 0.5]),
            "sigma_set must have shape",
        ),
        (
            lambda: hypersphere_singular_values([2.0, 1.0], -np.ones((1, 2)), [1.0, 0.5]),
            "finite singular values",
        ),
        (
            lambda: hypersphere_singular_values(
                [2.0, 1.0], np.ones((1, 2)), [1.0, 0.5], last="min"
            ),
            "last must be",
        ),
        (lambda: condition(np.eye(2), sigma_map="log"), "sigma_map must be one of"),
        (
            lambda: condition(np.eye(2), sigma_map="identity", sigma_set=np.ones((1, 2))),
            "needs sigma_map='affine'",
        ),
        (lambda: condition_number([]), "at least one singular value"),
        (lambda: epsac_G("model", N2=3), "must be a LinearModel"),
        (
            lambda: epsac_G(
                LinearModel([[0.5]], [[1.0]], [[1.0]], Ts=1.0), N2=3, output_weights=[0.0]
            ),
            "output_weights must hold 1 positive",
        ),
        (lambda: set_singular_values([]), "at least one model"),
        (lambda: set_singular_values([np.ones((3, 2)), np.ones((4, 2))]), "same shape"),
        (lambda: parameter_box({"a": 1.0}, {"b": (0.0, 1.0)}), "absent from nominal"),
        (lambda: parameter_box({"a": 1.0}, {"a": (2.0, 1.0)}), "lo <= hi"),
        (lambda: parameter_samples({"a": 1.0}, {"a": (0.0, 1.0)}, 0), "n must be an integer >= 1"),
        (lambda: model_set(3, [{}]), "factory must be callable"),
    ],
)
def test_validation(call, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        call()
