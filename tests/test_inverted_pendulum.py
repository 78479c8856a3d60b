"""The cart-pendulum problem: eq. (13), its linearisation, and the closed loops."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.signal

from robust_mpc import LinearModel, simulate
from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.problems import inverted_pendulum as ip


def test_ode_satisfies_eq13_as_printed():
    p = ip.NOMINAL
    f = ip.ode(p)
    rng = np.random.default_rng(0)
    for _ in range(5):
        s = rng.normal(size=4)
        F = float(rng.normal() * 5)
        xd, phi, phid = s[1], s[2], s[3]
        d = np.asarray(f(s, F)).ravel()
        xdd, thdd = d[1], d[3]
        th = np.pi + phi
        r1 = (
            (p.M + p.m) * xdd
            + p.b * xd
            + p.m * p.l * thdd * np.cos(th)
            - p.m * p.l * phid**2 * np.sin(th)
            - F
        )
        r2 = (
            (p.I + p.m * p.l**2) * thdd
            + p.m * p.g * p.l * np.sin(th)
            + p.m * p.l * xdd * np.cos(th)
        )
        assert abs(r1) < 1e-10 and abs(r2) < 1e-10
        assert d[0] == xd and d[2] == phid


@pytest.mark.parametrize("params", [ip.NOMINAL, ip.MISMATCH])
def test_linearisation_matches_finite_differences(params):
    f = ip.ode(params)
    A, B, C, D = ip.continuous_linearisation(params)
    eps = 1e-6
    Afd = np.column_stack(
        [
            (np.asarray(f(eps * e, 0.0)) - np.asarray(f(-eps * e, 0.0))).ravel() / (2 * eps)
            for e in np.eye(4)
        ]
    )
    Bfd = (
        (np.asarray(f(np.zeros(4), eps)) - np.asarray(f(np.zeros(4), -eps))).ravel() / (2 * eps)
    )[:, None]
    np.testing.assert_allclose(Afd, A, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(Bfd, B, rtol=1e-7, atol=1e-8)
    # the prediction model is the ZOH of that linearisation
    lm = ip.linear_model(params, outputs="cart")
    ref = LinearModel.from_continuous(A, B, C, D, Ts=ip.TS)
    np.testing.assert_allclose(lm.A, ref.A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(lm.B, ref.B, rtol=1e-12, atol=1e-14)


def test_textbook_transfer_functions():
    A, B, C, D = ip.continuous_linearisation(ip.NOMINAL)
    tf = ip.transfer_functions(ip.NOMINAL)
    num, den = scipy.signal.ss2tf(A, B, C, D)
    for i, key in enumerate(("x", "phi")):
        n_ref, d_ref = tf[key]
        # compare as rational functions at a few points (ss2tf keeps the cancelled s factor)
        for s in (0.7 + 0.3j, 2.0 - 1.0j, 11.0 + 0j):
            got = np.polyval(num[i], s) / np.polyval(den, s)
            want = np.polyval(n_ref, s) / np.polyval(d_ref, s)
            assert got == pytest.approx(want, rel=1e-9)
    # Table 1 numbers: q = 0.0132, unstable pole ~ 5.6 rad/s,
    # non-minimum-phase zero of x/F ~ 4.95 rad/s
    assert ip.NOMINAL.q == pytest.approx(0.0132)
    # friction moves the unstable pole a little below sqrt((M + m) m g l / q) = 5.587 rad/s
    assert np.max(np.roots(tf["phi"][1]).real) == pytest.approx(
        np.sqrt(0.7 * 0.2 * 9.81 * 0.3 / 0.0132), rel=1e-2
    )
    assert np.max(np.roots(tf["x"][0]).real) == pytest.approx(
        np.sqrt(0.2 * 9.81 * 0.3 / 0.024), rel=1e-12
    )
    assert ip.oscillation_radius() == pytest.approx(0.4)


def test_centre_output_has_no_finite_zero():
    A, B, _, _ = ip.continuous_linearisation(ip.NOMINAL)
    C = ip.output_matrix("centre")[:1]
    num, _ = scipy.signal.ss2tf(A, B, C, np.zeros((1, 1)))
    assert np.allclose(np.trim_zeros(np.round(num[0], 12), "f")[:-1], 0.0)  # a constant numerator


def test_nonlinear_model_and_casadi_function():
    m = ip.nonlinear_model()
    x1 = m.step(np.array([0.0, 0.0, 0.01, 0.0]), [0.0])
    assert x1[2] > 0.01  # upright is unstable: the angle grows
    assert isinstance(ip.ode(), ca.Function)


def _nominal_run(kind, Nu):
    sc = ip.StudyScenario(duration=10.0)
    c = ip.controller(kind, Nu)
    res = simulate(c, ip.plant("nominal"), steps=sc.steps, setpoint=ip.reference(sc)[: sc.steps])
    return sc, res, ip.run_metrics(res, sc, c)


@pytest.mark.parametrize(
    ("kind", "Nu", "t_reach"), [("epsac", 1, 1.5), ("epsac", 5, 0.8), ("robust", 5, 0.8)]
)
def test_closed_loop_nominal(kind, Nu, t_reach):
    sc, res, m = _nominal_run(kind, Nu)
    assert m["upright"] and m["max_abs_phi_rad"] < 0.25
    assert m["u_violations"] == 0 and m["du_violations"] == 0
    u = res.u[:, 0]
    assert np.all(np.abs(u) <= ip.U_MAX + 1e-9)
    assert np.all(np.abs(np.diff(np.concatenate([[0.0], u]))) <= ip.DU_MAX + 1e-9)
    cart = res.x[1:, 0]
    t = res.t + ip.TS
    first = t[np.argmax(cart >= sc.x_final)] - sc.t_step
    assert 0 < first <= t_reach  # the cart reaches the set point
    if Nu == 5:
        assert m["settling_time_s"] <= 5.0  # 2 % band
        assert abs(cart[-1] - sc.x_final) < 1e-3
    else:  # slow, lightly damped: the error envelope decays
        err = np.abs(cart - sc.x_final)
        assert err[t > 8.0].max() < 0.75 * err[(t > 1.0) & (t < 3.0)].max()


def test_literal_outputs_fall_at_N2_10():
    sc = ip.StudyScenario(duration=4.0)
    c = ip.controller("epsac", 5, outputs="cart", solver="daqp", on_failure="fallback")
    res = simulate(
        c,
        ip.plant("nominal", outputs="cart"),
        steps=sc.steps,
        setpoint=ip.reference(sc)[: sc.steps],
    )
    assert not ip.run_metrics(res, sc, c)["upright"]


def test_uncertainty_set_vertices():
    box = ip.uncertainty_set()
    assert len(box) == 8
    c = ip.controller("robust", 5, uncertainty=box)
    assert c.robust_singular_values[0] >= c.singular_values[0]


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: ip.PendulumParams(M=0.0), r"PendulumParams.M must be a finite number > 0"),
        (lambda: ip.PendulumParams(b=-1.0), r"PendulumParams.b must be a finite number >= 0"),
        (lambda: ip.output_matrix("tip"), "outputs must be one of"),
        (lambda: ip.plant("heavy"), "plant kind must be one of"),
        (lambda: ip.controller("pid"), "kind must be one of"),
    ],
)
def test_validation(call, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        call()
