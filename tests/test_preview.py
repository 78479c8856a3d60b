"""Kajita's ZMP preview control: gains, optimality, walking tracking, robustness, feed-forward."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.walking.gait import GaitTiming, ZmpReference, walking_plan
from robust_mpc.walking.generator import CartTableGenerator
from robust_mpc.walking.loop import simulate
from robust_mpc.walking.preview import (
    PreviewController,
    closed_loop_eigenvalues,
    design_preview_controller,
    preview_jerk_sequence,
    start_offset,
)

TS = 0.005


def simulate_preview(gains, zmp_reference, *, plant_zc=None, **design):
    """Preview control in the one closed loop (kind="preview" generator with ``gains``'
    design) on a (K,) or (K, 2) reference with wide bounds."""
    ref = np.asarray(zmp_reference, dtype=float)
    if ref.ndim == 1:
        ref = np.column_stack([ref, ref])
    gen = CartTableGenerator(
        gains.model.zc,
        gains.Ts,
        kind="preview",
        saturation="none",
        Qe=gains.Qe,
        R=gains.R,
        Qx=gains.Qx,
        preview_time=gains.preview_time,
    )
    np.testing.assert_array_equal(gen.preview_gains.Gd, gains.Gd)
    wide = np.column_stack([ref[:, 0] - 1, ref[:, 0] + 1, ref[:, 1] - 1, ref[:, 1] + 1])
    zr = ZmpReference(gains.Ts, ref, wide)
    return simulate(gen, zr, plant_zc=gains.model.zc if plant_zc is None else plant_zc, **design)


@pytest.fixture(scope="module")
def gains():
    return design_preview_controller(0.41, TS, Qe=1.0, R=1e-6, preview_time=1.6)


@pytest.fixture(scope="module")
def walk():
    plan = walking_plan(10, step_length=0.25, timing=GaitTiming(step_cycle=0.6))
    return plan, plan.sample(TS)


def test_gains_against_an_independent_riccati_solution(gains):
    A, B, C = gains.model.Ad, gains.model.Bd, gains.model.Cd
    # augmented incremental system written out element by element
    At = np.zeros((4, 4))
    At[0, 0] = 1.0
    At[0, 1:] = (C @ A)[0]
    At[1:, 1:] = A
    Bt = np.concatenate([(C @ B)[0], B[:, 0]])[:, None]
    Q = np.diag([1.0, 0.0, 0.0, 0.0])
    P = scipy.linalg.solve_discrete_are(At, Bt, Q, np.array([[1e-6]]))
    np.testing.assert_allclose(gains.P, P, rtol=1e-9)
    K = np.linalg.solve(1e-6 + Bt.T @ P @ Bt, Bt.T @ P @ At)[0]
    np.testing.assert_allclose([gains.Gi, *gains.Gx], K, rtol=1e-9)
    # the augmented closed loop is stable
    assert np.abs(np.linalg.eigvals(At - Bt @ K[None, :])).max() < 1.0
    assert gains.NL == 320 and gains.preview_time == pytest.approx(1.6)


def test_preview_gains_decay_to_zero_by_the_end_of_the_preview(gains):
    Gd = np.abs(gains.Gd)
    assert gains.Gd[0] == pytest.approx(-gains.Gi)
    assert Gd[-1] / Gd.max() < 2e-3  # ~0 at 1.6 s
    assert Gd[160] / Gd.max() < 0.1
    # a unit reference held over the whole window is (almost) fully accounted for:
    # Gx[0] + sum Gd = 0 is the steady-state condition u = 0 for X = [r, 0, 0]
    assert abs(gains.Gx[0] + gains.Gd.sum()) / gains.Gx[0] < 1e-3


def test_closed_loop_equals_the_batch_least_squares_optimum():
    """Preview control is the exact infinite-horizon optimum when the reference is constant
    after the preview: compare the whole closed-loop input with a batch solution."""
    g = design_preview_controller(
        0.41, TS, Qe=1.0, R=1e-5, Qx=np.diag([0.0, 0.0, 1e-3]), preview_time=0.5
    )
    A, B, C = g.model.Ad, g.model.Bd, g.model.Cd
    N, s = 300, 30
    r = np.zeros(N + 1)
    r[s:] = 0.1
    At = np.block([[np.eye(1), C @ A], [np.zeros((3, 1)), A]])
    Bt = np.vstack([C @ B, B])
    It = np.array([1.0, 0.0, 0.0, 0.0])
    # X(k) = sum_{i<k} At^(k-1-i) (Bt du(i) - It dr(i+1)), X(0) = 0
    Gam = np.zeros((N + 1, 4, N))
    d = np.zeros((N + 1, 4))
    dr = np.diff(r)
    for k in range(1, N + 1):
        Gam[k] = At @ Gam[k - 1]
        Gam[k][:, k - 1] = Bt[:, 0]
        d[k] = At @ d[k - 1] - It * dr[k - 1]
    q = np.sqrt(np.array([g.Qe, *np.diag(g.Qx)]))
    L = np.linalg.cholesky(g.P).T  # P = L' L
    rows = [q[:, None] * Gam[k] for k in range(N)] + [L @ Gam[N], np.sqrt(g.R) * np.eye(N)]
    rhs = [-q * d[k] for k in range(N)] + [-L @ d[N], np.zeros(N)]
    du = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    u_batch = np.cumsum(du)
    res = simulate_preview(g, r[:N])  # nominal plant: the measured ZMP is the model's
    np.testing.assert_allclose(res.jerk[:, 0], u_batch, atol=1e-7 * np.abs(u_batch).max())


def test_straight_walk_tracking_on_the_nominal_plant(gains, walk):
    plan, traj = walk
    res = simulate_preview(gains, traj.zmp_reference)
    rms, mx = res.rms_error, res.max_error
    # measured: rms (0.96, 1.15) mm, max (6.3, 8.0) mm (docs/walking_gait.md)
    assert np.all(rms < 2e-3) and np.all(mx < 12e-3)
    assert np.all(rms > 1e-4)  # not trivially zero
    viol = plan.support_violation(res.t, res.zmp)
    assert viol.max() < -0.03  # >= 3 cm inside the support polygon at every sample
    b = traj.zmp_bounds
    assert np.all((res.zmp >= b[:, [0, 2]]) & (res.zmp <= b[:, [1, 3]]))
    # the COM ends at rest between the feet
    np.testing.assert_allclose(res.com[-1], [2.5, 0.0], atol=5e-3)  # settling, 0.5 s after the stop


def test_the_start_constant_removes_the_kick_of_the_plain_law(gains, walk):
    """Kajita's plain law (no start constant, as if it had run under a constant reference)
    kicks when the first window holds a reference change; the start constant removes it."""
    plan, traj = walk
    rest = simulate_preview(gains, traj.zmp_reference)
    ctrl = PreviewController(gains, n_axes=2)
    NL, m = gains.NL, gains.model
    ref = traj.zmp_reference
    pad = np.vstack([ref, np.repeat(ref[-1:], NL + 1, axis=0)])
    X = np.zeros((2, 3))
    X[:, 0] = ref[0]
    ctrl.reset()
    ctrl.offset = np.zeros(2)
    zmp = np.empty_like(ref)
    for k in range(len(ref)):
        zmp[k] = m.zmp(X)
        u = ctrl.step(X, zmp[k], pad[k : k + NL + 1])
        X = X @ m.Ad.T + u[:, None] * m.Bd[:, 0]
    plain_err = np.abs(zmp - ref).max(axis=0)
    assert plain_err[1] > 0.05 > 0.01 > rest.max_error[1]
    # once the start transient is gone they coincide
    np.testing.assert_allclose(zmp[-200:], rest.zmp[-200:], atol=1e-3)


def test_robust_to_plant_com_height_0p38_with_design_0p41(gains, walk):
    plan, traj = walk
    for zc in (0.38, 0.41, 0.45):
        assert np.abs(closed_loop_eigenvalues(gains, plant_zc=zc)).max() < 1.0
    res = simulate_preview(gains, traj.zmp_reference, plant_zc=0.38)
    # measured: rms (5.4, 4.2) mm, max (19.3, 13.2) mm
    assert np.all(res.rms_error < 8e-3) and np.all(res.max_error < 0.03)
    assert plan.support_violation(res.t, res.zmp).max() < -0.02
    assert np.all(np.isfinite(res.state)) and np.abs(res.com[-1] - [2.5, 0.0]).max() < 0.01
    # mismatch costs accuracy: the error is larger than on the nominal plant
    nominal = simulate_preview(gains, traj.zmp_reference)
    assert np.all(res.rms_error > 2 * nominal.rms_error)


def test_eigenvalues_on_the_design_plant_match_the_augmented_closed_loop(gains):
    ev_loop = np.sort_complex(closed_loop_eigenvalues(gains))
    ev_aug = np.sort_complex(np.linalg.eigvals(gains.Ac))
    np.testing.assert_allclose(np.abs(ev_loop), np.abs(ev_aug), atol=1e-6)


def test_stateful_controller_and_feedforward_agree_with_the_simulation(gains, walk):
    _, traj = walk
    ref = traj.zmp_reference[:500]
    res = simulate_preview(gains, ref)
    ctrl = PreviewController(gains, n_axes=2)
    NL = gains.NL
    padded = np.vstack([ref, np.repeat(ref[-1:], NL + 1, axis=0)])
    X = res.state[0].copy()
    m = gains.model
    for k in range(200):
        u = ctrl.step(X, m.zmp(X), padded[k : k + NL + 1])
        np.testing.assert_allclose(u, res.jerk[k], rtol=1e-9, atol=1e-9)
        X = X @ m.Ad.T + u[:, None] * m.Bd[:, 0]
    # the feed-forward from sample 200 reproduces the next 100 closed-loop jerks
    seq = ctrl.rollout(X, padded[200:], n_samples=100)
    np.testing.assert_allclose(seq, res.jerk[200:300], rtol=1e-8, atol=1e-8)
    esum = (res.zmp[:200] - ref[:200]).sum(axis=0)
    seq2 = preview_jerk_sequence(
        gains,
        res.state[200],
        ref[200:],
        n_samples=100,
        error_integral=esum,
        offset=start_offset(gains, res.state[0], ref),
    )
    np.testing.assert_allclose(seq2, res.jerk[200:300], rtol=1e-8, atol=1e-8)
    one = preview_jerk_sequence(gains, res.state[0, 1], ref[:, 1], n_samples=50)
    np.testing.assert_allclose(one, res.jerk[:50, 1], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"zc": 0.0}, r"zc must be > 0 m \(got 0.0\)"),
        ({"zc": float("nan")}, r"zc must be finite \(got nan\)"),
        ({"Ts": 0.0}, r"Ts must be > 0 s \(got 0.0\)"),
        ({"Ts": -1.0}, r"Ts must be > 0 s \(got -1.0\)"),
        ({"Qe": 0.0}, r"Qe must be > 0 \(got 0.0\)"),
        ({"R": -1e-6}, r"R must be > 0 \(got -1e-06\)"),
        ({"R": float("nan")}, r"R must be finite \(got nan\)"),
        (
            {"preview_time": 0.001},
            r"preview_time must be >= Ts \(got preview_time=0.001, Ts=0.005\)",
        ),
        ({"preview_time": 0.0}, r"preview_time must be > 0 s \(got 0.0\)"),
        ({"Qx": -np.eye(3)}, r"Qx must be symmetric positive semi-definite"),
        ({"Qx": np.eye(2)}, r"Qx must have shape \(3, 3\) \(got \(2, 2\)\)"),
    ],
)
def test_design_validation(kwargs, match):
    args = {"zc": 0.41, "Ts": TS} | kwargs
    zc, Ts = args.pop("zc"), args.pop("Ts")
    with pytest.raises(ProblemDefinitionError, match=match):
        design_preview_controller(zc, Ts, **args)


def test_feedforward_validation(gains):
    with pytest.raises(
        ProblemDefinitionError, match=r"n_samples must be an integer >= 1 \(got 0\)"
    ):
        preview_jerk_sequence(gains, np.zeros(3), np.zeros(5), n_samples=0)
    with pytest.raises(ProblemDefinitionError, match=r"zmp_reference must have shape \(M, 2\)"):
        preview_jerk_sequence(gains, np.zeros((2, 3)), np.zeros(5), n_samples=3)
    with pytest.raises(ProblemDefinitionError, match=r"plant_zc must be finite \(got nan\)"):
        closed_loop_eigenvalues(gains, plant_zc=float("nan"))
    with pytest.raises(ProblemDefinitionError, match=r"n_axes must be an integer >= 1 \(got 0\)"):
        PreviewController(gains, n_axes=0)
