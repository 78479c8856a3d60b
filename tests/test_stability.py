"""Closed-loop poles of the unconstrained law (robust_mpc.stability) and the Robust EPSAC
safeguard built on them."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from robust_mpc import DisturbanceModel, Epsac, LinearModel, RobustEpsac, simulate
from robust_mpc.exceptions import ProblemDefinitionError, StabilityWarning
from robust_mpc.stability import closed_loop_matrix, closed_loop_poles

MODEL = LinearModel.from_transfer_function([0.5], [4.0, 1.0], Ts=1.0)
PLANT = LinearModel.from_transfer_function([0.8], [6.0, 1.0], Ts=1.0)
MIMO = LinearModel(
    [[0.9, 0.1], [0.0, 0.7]], [[1.0, 0.0], [0.2, 0.5]], [[1.0, 0.0], [0.0, 1.0]], Ts=1.0
)
MIMO_PLANT = LinearModel(
    [[0.85, 0.1], [0.0, 0.75]], [[1.2, 0.0], [0.2, 0.4]], [[1.0, 0.0], [0.0, 1.0]], Ts=1.0
)
# a second-order model whose uncertainty set makes Robust EPSAC's law unstable against
# `FAST` while plain EPSAC stays stable (found by a random search over such sets)
NOMINAL = LinearModel.from_transfer_function([1.0], [1.0, 1.2, 0.5], Ts=0.1)
FAST = LinearModel.from_transfer_function([1.5], [1.0, 1.2, 0.5], Ts=0.1)
SLOW = LinearModel.from_transfer_function([0.8], [1.0, 1.2, 0.5], Ts=0.1)


def _predicted_inputs(ctrl, plant, x0, steps):
    """Inputs of the loop iterated with closed_loop_matrix from the reset state."""
    A = closed_loop_matrix(ctrl, plant)
    n_model = 0 if ctrl.structure == "realigned" else ctrl.model.nx
    z = np.zeros(A.shape[0])
    z[: plant.nx] = x0
    out = []
    for _ in range(steps):
        z = A @ z
        start = plant.nx + n_model
        out.append(z[start : start + ctrl.nu])
    return np.array(out)


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"base": "shifted"},
        {"alpha": 0.7},
        {"structure": "realigned"},
        {"disturbance": DisturbanceModel((1.0, -0.6), (1.0, -1.0))},
        {"disturbance": DisturbanceModel((1.0,), (1.0, -1.6, 0.6))},
        {"input_weight": 0.3, "Nu": 3},
    ],
    ids=["hold", "shifted", "alpha", "realigned", "C", "D2", "weighted"],
)
@pytest.mark.parametrize("plant", [MODEL, PLANT], ids=["model", "mismatch"])
def test_matrix_reproduces_the_simulated_loop(kwargs, plant):
    kw = dict(kwargs)
    ctrl = Epsac(MODEL, 10, kw.pop("Nu", 2), **kw)
    x0 = np.full(plant.nx, 1.0)
    res = simulate(ctrl, plant, steps=15, setpoint=0.0, x0=x0)
    np.testing.assert_allclose(_predicted_inputs(ctrl, plant, x0, 15), res.u, atol=1e-10)


@pytest.mark.parametrize("base", ["hold", "shifted"])
def test_matrix_reproduces_a_mimo_loop(base):
    ctrl = Epsac(MIMO, 8, 3, base=base, alpha=[0.5, 0.2], output_weights=[1.0, 3.0])
    x0 = np.array([1.0, -0.5])
    res = simulate(ctrl, MIMO_PLANT, steps=12, setpoint=[0.0, 0.0], x0=x0)
    np.testing.assert_allclose(_predicted_inputs(ctrl, MIMO_PLANT, x0, 12), res.u, atol=1e-10)


def test_the_spectral_radius_predicts_divergence():
    robust = RobustEpsac(NOMINAL, 12, 4, uncertainty=[FAST, SLOW], stability_check="off")
    plain = Epsac(NOMINAL, 12, 4)
    assert not closed_loop_poles(robust, FAST).stable
    assert closed_loop_poles(plain, FAST).stable
    x0 = np.array([0.1, 0.0])
    grows = simulate(robust, FAST, steps=400, setpoint=0.0, x0=x0)
    holds = simulate(plain, FAST, steps=400, setpoint=0.0, x0=x0)
    assert np.abs(grows.u[-20:]).max() > 100 * np.abs(grows.u[:20]).max()
    assert np.abs(holds.u[-20:]).max() < 1e-3 * np.abs(holds.u[:20]).max()


def test_robust_epsac_refuses_a_law_that_the_conditioning_destabilises():
    with pytest.raises(
        ProblemDefinitionError,
        match=r"unstable where plain EPSAC with the same settings is stable "
        r"\(uncertainty\[0\]: spectral radius 1\.\d+ \(plain EPSAC 0\.\d+\)\).*"
        r"stability_check='warn' or 'off'",
    ):
        RobustEpsac(NOMINAL, 12, 4, uncertainty=[FAST, SLOW])


def test_robust_epsac_warns_or_stays_silent_when_asked():
    with pytest.warns(StabilityWarning, match="uncertainty\\[0\\]"):
        c = RobustEpsac(NOMINAL, 12, 4, uncertainty=[FAST, SLOW], stability_check="warn")
    nominal, member = c.stability[0], c.stability[1]
    assert nominal[0].plant == "nominal" and nominal[0].stable
    assert not member[0].stable and member[1].stable
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        off = RobustEpsac(NOMINAL, 12, 4, uncertainty=[FAST, SLOW], stability_check="off")
    assert off.stability == ()


def test_a_stable_robust_law_passes_and_records_its_poles():
    c = RobustEpsac(NOMINAL, 30, 2, uncertainty=[SLOW])
    assert [r.plant for r, _ in c.stability] == ["nominal", "uncertainty[0]"]
    assert all(r.stable for r, _ in c.stability)
    assert 0.0 < c.stability[0][0].spectral_radius < 1.0


def test_stability_check_is_validated():
    with pytest.raises(ProblemDefinitionError, match="stability_check must be one of"):
        RobustEpsac(NOMINAL, 12, 4, stability_check="warning")


def test_closed_loop_poles_validate_their_inputs():
    ctrl = Epsac(MODEL, 10, 2)
    with pytest.raises(ProblemDefinitionError, match="plant must be a LinearModel"):
        closed_loop_poles(ctrl, "plant")
    with pytest.raises(ProblemDefinitionError, match=r"plant must have the model's nu=1, ny=1"):
        closed_loop_poles(ctrl, MIMO)
    realigned = Epsac(MODEL, 10, 2, structure="realigned")
    with pytest.raises(ProblemDefinitionError, match="realigned structure needs a plant state"):
        closed_loop_poles(realigned, NOMINAL)


def test_an_unstable_noise_model_is_refused():
    with pytest.raises(
        ProblemDefinitionError, match=r"D must have its roots inside or on the unit"
    ):
        DisturbanceModel((1.0,), (1.0, -1.2))
    DisturbanceModel((1.0,), (1.0, -2.0, 1.0))  # a double integrator is allowed


@pytest.mark.parametrize(
    ("C", "D"), [((1.0,), (1.0, -1.0)), ((1.0, -0.5), (1.0, -1.5, 0.5)), ((1.0, 0.3), (1.0,))]
)
def test_the_predictor_linear_form_matches_the_predictor(C, D):
    pred = DisturbanceModel(C, D).predictor(7)
    A, B, P = pred.linear_form()
    s = np.zeros(A.shape[0])
    for n in np.random.default_rng(0).standard_normal(25):
        pred.update(float(n))
        s = A @ s + B * n
        np.testing.assert_allclose(P @ s, pred.predict(), atol=1e-12)


def test_retune_runs_the_check_and_a_refused_change_leaves_the_controller():
    c = RobustEpsac(NOMINAL, 12, 4, uncertainty=[FAST, SLOW], input_weight=0.01)
    before = [r.spectral_radius for r, _ in c.stability]
    assert all(r.stable for r, _ in c.stability)
    with pytest.raises(ProblemDefinitionError, match=r"uncertainty\[0\]: spectral radius 1\.1"):
        c.retune(input_weight=0.0)
    assert c.input_weight == 0.01
    assert [r.spectral_radius for r, _ in c.stability] == before
    c.retune(input_weight=0.1)
    assert c.stability[1][0].spectral_radius > before[1]


@pytest.mark.parametrize(
    ("N2", "Nu", "robust", "plain", "warns"),
    [(200, 5, 1.001, 0.981, True), (400, 10, 0.9992, 0.9857, False)],
)
def test_the_cart_table_figures_of_the_docs(N2, Nu, robust, plain, warns):
    """docs/robust_epsac.md: the walking generator's Robust EPSAC with the held base, on the
    cart-table at 5 ms, against plain EPSAC (spectral radii of the nominal loop)."""
    from robust_mpc.walking.generator import CartTableGenerator

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gen = CartTableGenerator(0.41, 0.005, N2=N2, Nu=Nu, kind="robust-epsac", base="hold")
    assert any(issubclass(w.category, StabilityWarning) for w in caught) is warns
    r, p = gen.controllers[0].stability[0]
    assert r.spectral_radius == pytest.approx(robust, abs=5e-4)
    assert p.spectral_radius == pytest.approx(plain, abs=5e-4)
