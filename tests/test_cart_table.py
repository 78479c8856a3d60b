"""Cart-table model: exact discretisation, transfer function, non-minimum phase, eq. (16)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.walking.cart_table import (
    GRAVITY,
    CartTable,
    acceleration_bounds,
    jerk_bounds,
    simulate,
)


@pytest.mark.parametrize("Ts", [0.005, 0.01, 0.1, 1.3])
@pytest.mark.parametrize("zc", [0.38, 0.41])
def test_discrete_matrices_equal_cont2discrete_and_expm(Ts, zc):
    ct = CartTable(zc)
    d = ct.discretize(Ts)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((ct.A, ct.B, ct.C, ct.D), Ts, method="zoh")
    np.testing.assert_allclose(d.Ad, Ad, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.Bd, Bd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.Cd, Cd, rtol=0, atol=1e-15)
    np.testing.assert_allclose(d.Dd, Dd, rtol=0, atol=1e-15)
    M = np.zeros((4, 4))
    M[:3, :3], M[:3, 3:] = ct.A, ct.B
    E = scipy.linalg.expm(M * Ts)
    np.testing.assert_allclose(d.Ad, E[:3, :3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.Bd, E[:3, 3:], rtol=0, atol=1e-12)


def test_continuous_matrices_and_zmp_output():
    ct = CartTable(0.41)
    np.testing.assert_array_equal(ct.A, [[0, 1, 0], [0, 0, 1], [0, 0, 0]])
    np.testing.assert_array_equal(ct.B, [[0], [0], [1]])
    np.testing.assert_allclose(ct.C, [[1, 0, -0.41 / 9.81]])
    assert not ct.A.flags.writeable
    d = ct.discretize(0.005)
    assert d.zmp(np.array([0.1, 2.0, 1.0])) == pytest.approx(0.1 - 0.41 / 9.81)


@pytest.mark.filterwarnings("ignore:Badly conditioned filter coefficients")
def test_transfer_function_zeros_match_the_paper():
    ct = CartTable(0.41)
    z, p, k = ct.zeros_poles_gain()
    np.testing.assert_allclose(np.sort(z), [-4.892, 4.892], atol=5e-4)
    assert k == pytest.approx(-0.041794, abs=5e-7)
    np.testing.assert_array_equal(p, 0.0)
    # against scipy's state-space -> zpk conversion
    zs, ps, ks = scipy.signal.ss2zpk(ct.A, ct.B, ct.C, ct.D)
    np.testing.assert_allclose(np.sort(zs.real), np.sort(z), atol=1e-9)
    np.testing.assert_allclose(ps, 0.0, atol=1e-6)
    assert ks == pytest.approx(k, rel=1e-9)
    num, den = ct.transfer_function()
    s = 1.7 + 0.3j
    C = ct.C[0]
    H = C @ np.linalg.solve(s * np.eye(3) - ct.A, ct.B[:, 0])
    assert np.polyval(num, s) / np.polyval(den, s) == pytest.approx(H)
    for zc in (0.2, 0.38, 0.8):
        np.testing.assert_allclose(
            np.abs(CartTable(zc).zeros_poles_gain()[0]), math.sqrt(9.81 / zc)
        )


@pytest.mark.parametrize("zc", [0.38, 0.41])
def test_step_response_is_non_minimum_phase(zc):
    Ts = 0.005
    model = CartTable(zc).discretize(Ts)
    K = 400
    traj = simulate(model, np.zeros(3), np.ones(K))
    p = traj.zmp
    assert p[1] < 0.0 and p[-1] > 0.0
    neg = np.flatnonzero(p[1:] < 0.0) + 1
    assert np.all(np.diff(neg) == 1)  # a single negative stretch from the start
    duration = (neg[-1] + 1) * Ts  # first sample at which p >= 0 again
    expected = CartTable(zc).non_minimum_phase_time()
    assert duration == pytest.approx(expected, abs=Ts)
    # ZOH of a step input is exact: the samples lie on t^3/6 - (zc/g) t
    t = traj.t
    np.testing.assert_allclose(p, t**3 / 6 - zc / GRAVITY * t, atol=1e-12)
    if zc == 0.41:
        assert duration == pytest.approx(0.50, abs=0.006)  # the paper says 0.475 s; see docs


def test_simulate_two_axes_equals_one_by_one():
    model = CartTable(0.41).discretize(0.01)
    rng = np.random.default_rng(1)
    u = rng.normal(size=(50, 2))
    x0 = rng.normal(size=(2, 3))
    both = simulate(model, x0, u)
    for a in range(2):
        one = simulate(model, x0[a], u[:, a])
        np.testing.assert_allclose(both.state[:, a], one.state, atol=1e-13)
        np.testing.assert_allclose(both.zmp[:, a], one.zmp, atol=1e-13)
    assert both.state.shape == (51, 2, 3) and not both.state.flags.writeable


def test_acceleration_bounds_eq16_keep_the_zmp_in_the_support():
    zc = 0.41
    x = np.array([0.0, 0.05, 0.2])
    lo, hi = -0.07, 0.13
    amin, amax = acceleration_bounds(x, lo, hi, zc=zc)
    np.testing.assert_allclose(amin, (x - hi) * GRAVITY / zc)
    np.testing.assert_allclose(amax, (x - lo) * GRAVITY / zc)
    # the ZMP of the bound accelerations is exactly on the support edges
    np.testing.assert_allclose(x - zc / GRAVITY * amin, hi)
    np.testing.assert_allclose(x - zc / GRAVITY * amax, lo)
    assert np.all(amin < amax)


def test_jerk_bounds_put_the_next_acceleration_on_the_eq16_edges():
    """Eq. (16) as read in docs/conventions.md: the bound jerks give a next acceleration
    xddot + Ts u whose "ZMP" with the current x, x - (zc/g) xddot(k+1), is on the edges;
    the exact next-sample ZMP differs from it by Ts xdot + Ts^2 xddot / 2 + Ts^3 u / 6."""
    zc, Ts = 0.41, 0.005
    model = CartTable(zc).discretize(Ts)
    X = np.array([[0.02, 0.3, -1.0], [0.0, -0.1, 0.5]])
    umin, umax = jerk_bounds(X, [-0.05, -0.02], [0.05, 0.08], zc=zc, Ts=Ts)
    assert umin.shape == (2,) and np.all(umin < umax)
    for u, edge in ((umin, [0.05, 0.08]), (umax, [-0.05, -0.02])):
        acc = X[:, 2] + Ts * u
        np.testing.assert_allclose(X[:, 0] - zc / GRAVITY * acc, edge, atol=1e-12)
        nxt = X @ model.Ad.T + u[:, None] * model.Bd[:, 0]
        shift = Ts * X[:, 1] + Ts**2 * X[:, 2] / 2 + Ts**3 * u / 6
        np.testing.assert_allclose(model.zmp(nxt), np.asarray(edge) + shift, atol=1e-12)
    with pytest.raises(ProblemDefinitionError, match=r"state must have shape \(\.\.\., 3\)"):
        jerk_bounds(np.zeros(2), -0.1, 0.1, zc=zc, Ts=Ts)
    with pytest.raises(ProblemDefinitionError, match=r"Ts must be > 0 s"):
        jerk_bounds(np.zeros(3), -0.1, 0.1, zc=zc, Ts=0.0)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: CartTable(0.0), r"zc must be > 0 m \(got 0.0\)"),
        (lambda: CartTable(-0.41), r"zc must be > 0 m \(got -0.41\)"),
        (lambda: CartTable(float("nan")), r"zc must be finite \(got nan\)"),
        (lambda: CartTable(0.41, g=0.0), r"g must be > 0 m/s\^2 \(got 0.0\)"),
        (lambda: CartTable(0.41).discretize(0.0), r"Ts must be > 0 s \(got 0.0\)"),
        (lambda: CartTable(0.41).discretize(-0.005), r"Ts must be > 0 s \(got -0.005\)"),
        (lambda: CartTable(0.41).discretize(float("nan")), r"Ts must be finite \(got nan\)"),
        (lambda: acceleration_bounds(0.0, 0.1, -0.1, zc=0.41), r"zmp_min must be <= zmp_max"),
        (lambda: acceleration_bounds(float("nan"), -0.1, 0.1, zc=0.41), r"x must be finite"),
        (lambda: acceleration_bounds(0.0, -0.1, 0.1, zc=0.0), r"zc must be > 0 m"),
        (
            lambda: simulate(CartTable(0.41).discretize(0.005), np.zeros(2), np.ones(3)),
            r"x0 must have shape \(3,\) or \(n_axes, 3\) \(got \(2,\)\)",
        ),
        (
            lambda: simulate(CartTable(0.41).discretize(0.005), np.zeros(3), [1.0, np.nan]),
            r"jerk must be finite",
        ),
    ],
)
def test_cart_table_validation(call, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        call()
