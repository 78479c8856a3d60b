"""RobustEpsac: the conditioning hook, oracle equalities with Epsac, back-ends, validation."""

from __future__ import annotations

import numpy as np
import pytest

from robust_mpc import Epsac, Laguerre, LinearModel, NonlinearModel, available_backends, simulate
from robust_mpc.exceptions import ProblemDefinitionError, StabilityWarning
from robust_mpc.robust_epsac import RobustEpsac

# an unstable, non-minimum-phase SISO plant and a stable one (Ts = 0.1 s)
UNSTABLE = LinearModel.from_transfer_function([-0.5, 1.0], [1.0, 0.5, -0.3], Ts=0.1)
STABLE = LinearModel.from_transfer_function([1.0], [1.0, 1.2, 0.5], Ts=0.1)
LIMITS = dict(u_min=-1.0, u_max=1.0, du_min=-0.3, du_max=0.3)


def _run(ctrl, plant, steps=60):
    return simulate(ctrl, plant, steps=steps, setpoint=1.0)


@pytest.mark.parametrize("mode", ["constrained", "clipping"])
@pytest.mark.parametrize("plant", [STABLE, UNSTABLE])
def test_identity_map_equals_epsac(mode, plant):
    kw = dict(alpha=0.7, mode=mode, structure="realigned", **LIMITS)
    a = _run(Epsac(plant, 12, 4, **kw), plant)
    b = _run(RobustEpsac(plant, 12, 4, sigma_map="identity", **kw), plant)
    np.testing.assert_allclose(b.u, a.u, atol=1e-10)
    np.testing.assert_allclose(b.y, a.y, atol=1e-10)


def test_affine_map_changes_only_the_cost():
    c = RobustEpsac(STABLE, 15, 5, alpha=0.5)
    e = Epsac(STABLE, 15, 5, alpha=0.5)
    np.testing.assert_array_equal(c.G, e.G)  # predictions keep the nominal G
    assert not np.allclose(c.cost_G, c.G)
    np.testing.assert_allclose(
        np.linalg.svd(c.cost_G, compute_uv=False), c.robust_singular_values, rtol=1e-10
    )
    np.testing.assert_allclose(c.hessian, c.cost_G.T @ c.cost_G, rtol=1e-12)
    np.testing.assert_allclose(c.singular_values, np.linalg.svd(c.G, compute_uv=False), rtol=1e-12)
    assert c.condition_number == pytest.approx(c.singular_values[0] / c.singular_values[-1])
    assert c.robust_condition_number == pytest.approx(
        c.robust_singular_values[0] / c.robust_singular_values[-1]
    )
    r = c.step(0.0, 1.0)
    np.testing.assert_allclose(r.y_pred[:, 0], r.y_base[:, 0] + c.G @ r.U, atol=1e-12)
    # unconstrained: the least-squares solution of the conditioned problem
    np.testing.assert_allclose(
        r.U, np.linalg.lstsq(c.cost_G, r.reference[:, 0] - r.y_base[:, 0], rcond=None)[0], rtol=1e-8
    )
    assert not np.allclose(r.U, e.step(0.0, 1.0).U)


def test_weighted_outputs_decompose_the_weighted_G():
    A = np.array([[0.9, 0.1], [0.0, 0.8]])
    m = LinearModel(A, [[0.0], [1.0]], np.eye(2), Ts=0.1)
    c = RobustEpsac(m, 10, 4, output_weights=[1.0, 9.0], alpha=[0.5, 0.5])
    sw = np.repeat([1.0, 3.0], 10)[:, None]
    np.testing.assert_allclose(
        np.linalg.svd(sw * c.cost_G, compute_uv=False), c.robust_singular_values, rtol=1e-10
    )
    np.testing.assert_allclose(
        np.linalg.svd(sw * c.G, compute_uv=False), c.singular_values, rtol=1e-12
    )


def test_uncertainty_set_raises_first_singular_value():
    fast = LinearModel.from_transfer_function([1.5], [1.0, 1.2, 0.5], Ts=0.1)
    slow = LinearModel.from_transfer_function([0.8], [1.0, 1.2, 0.5], Ts=0.1)
    # this set destabilises the loop against `fast` (see test_stability_check_*)
    with pytest.warns(StabilityWarning, match=r"uncertainty\[0\]: spectral radius 1\.1"):
        c = RobustEpsac(STABLE, 12, 4, uncertainty=[fast, slow], stability_check="warn")
    S = c.uncertainty_singular_values
    assert S.shape == (2, 4)
    assert c.robust_singular_values[0] == pytest.approx(max(S[:, 0].max(), c.singular_values[0]))
    assert c.robust_singular_values[0] > c.singular_values[0]
    assert c.robust_singular_values[-1] == pytest.approx(c.singular_values[-1])
    cm = RobustEpsac(
        STABLE, 12, 4, uncertainty=[fast, slow], last_singular_value="max", stability_check="off"
    )
    assert cm.robust_singular_values[-1] == pytest.approx(S[:, -1].max())
    assert RobustEpsac(STABLE, 12, 4).uncertainty_singular_values is None


def test_clamp_never_lowers():
    c = RobustEpsac(UNSTABLE, 20, 6, clamp=True)
    assert np.all(c.robust_singular_values >= c.singular_values)


@pytest.mark.parametrize("solver", available_backends())
def test_every_backend_agrees(solver):
    kw = dict(alpha=0.6, structure="realigned", u_min=-0.3, u_max=0.3, du_min=-0.05, du_max=0.05)
    ref = _run(RobustEpsac(UNSTABLE, 10, 3, **kw), UNSTABLE, steps=25)
    # proxqp: the core's default eps_abs = 1e-11 hits its iteration limit here (plain Epsac too)
    opts = {"proxqp": {"eps_abs": 1e-9, "max_iter": 10000}} if solver == "proxqp" else None
    got = _run(
        RobustEpsac(UNSTABLE, 10, 3, solver=solver, solver_options=opts, **kw), UNSTABLE, steps=25
    )
    assert np.max(np.abs(np.diff(ref.u[:, 0]))) == pytest.approx(0.05)  # the rate bound is active
    assert np.all(np.abs(got.u) <= 0.3 + 1e-6)
    np.testing.assert_allclose(got.u, ref.u, atol=2e-4)


def test_a_nonlinear_model_is_refused_with_the_remedy():
    f = lambda x, u: [x[1], -0.5 * x[1] - x[0] + u[0] - 0.1 * x[0] ** 3]  # noqa: E731
    nl = NonlinearModel(f, lambda x, u: x[0], nx=2, nu=1, Ts=0.1)
    with pytest.raises(
        ProblemDefinitionError,
        match=r"RobustEpsac needs a LinearModel \(got NonlinearModel\).*model\.linearize",
    ):
        RobustEpsac(nl, 10, 4, alpha=0.5, **LIMITS)
    lin = nl.linearize([0.0, 0.0], [0.0])
    c = RobustEpsac(lin, 10, 4, alpha=0.5, **LIMITS)
    assert c.robust_singular_values.shape == (4,)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(sigma_map="square"), "sigma_map must be one of"),
        (dict(clamp=1), "clamp must be a bool"),
        (dict(last_singular_value="min"), "last_singular_value must be one of"),
        (dict(parameterization=Laguerre(3, 0.5)), "assumes the paper's moves"),
        (dict(sigma_map="identity", uncertainty=[STABLE]), "needs sigma_map='affine'"),
        (dict(uncertainty=[]), "at least one LinearModel"),
        (dict(uncertainty=["model"]), r"uncertainty\[0\] must be a LinearModel"),
        (
            dict(uncertainty=[LinearModel(np.eye(2) * 0.5, np.ones((2, 1)), np.eye(2), Ts=0.1)]),
            "must have nu=1, ny=1",
        ),
        (
            dict(uncertainty=[LinearModel([[0.5]], [[1.0]], [[1.0]], Ts=0.2)]),
            r"Ts must equal the model's Ts=0.1",
        ),
    ],
)
def test_validation(kwargs, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        RobustEpsac(STABLE, 10, 3, **kwargs)


def test_multi_input_needs_identity():
    m = LinearModel(np.eye(2) * 0.5, np.eye(2), np.eye(2), Ts=0.1)
    with pytest.raises(ProblemDefinitionError, match="single-input model"):
        RobustEpsac(m, 10, 3)
    c = RobustEpsac(m, 10, 3, sigma_map="identity")
    np.testing.assert_array_equal(c.cost_G, c.G)
