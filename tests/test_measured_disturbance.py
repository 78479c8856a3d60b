"""Point-3 options: measured disturbances (feed-forward, preview), per-input / per-move
weights, terminal weight, soft input bounds, input bounds that vary over the horizon."""

from __future__ import annotations

import numpy as np
import pytest

from _systems import mimo, second_order
from robust_mpc import (
    Epsac,
    InfeasibleProblemError,
    LinearModel,
    MeasurementError,
    ProblemDefinitionError,
)


def _first_order(gain: float, tau: float, Ts: float = 0.1) -> LinearModel:
    return LinearModel.from_transfer_function([gain], [tau, 1.0], Ts=Ts)


def _delayed_first_order(gain: float, tau: float, k: int, Ts: float = 0.1) -> LinearModel:
    """``gain / (tau s + 1)`` (zero-order hold) behind ``k`` samples of input delay."""
    a = np.exp(-Ts / tau)
    A = np.zeros((k + 1, k + 1))
    B = np.zeros((k + 1, 1))
    C = np.zeros((1, k + 1))
    for i in range(1, k):
        A[i, i - 1] = 1.0  # the shift register u(t-1) .. u(t-k)
    B[0, 0] = 1.0
    A[k, k - 1], A[k, k] = gain * (1.0 - a), a
    C[0, k] = 1.0
    return LinearModel(A, B, C, np.zeros((1, 1)), Ts=Ts)


GU = _delayed_first_order(1.0, 1.0, 4)  # the input acts after 4 samples
GD = _first_order(0.8, 0.5)  # the disturbance acts at once


def _iae(ctrl: Epsac | None, *, preview: int = 0, steps: int = 80) -> float:
    """Plant y = GU u + GD d, set-point 0, a unit step of d at sample 20; returns the IAE."""
    xu, xd = np.zeros(GU.nx), np.zeros(GD.nx)
    d = np.where(np.arange(steps + 40) >= 20, 1.0, 0.0)
    iae = 0.0
    for t in range(steps):
        y = GU.output(xu) + GD.output(xd)
        iae += float(abs(y[0]))
        if ctrl is None:
            u = np.zeros(1)
        elif preview:
            u = ctrl.step(y, 0.0, d=d[t : t + preview, None]).u
        elif ctrl.measured_disturbance is not None:
            u = ctrl.step(y, 0.0, d=[d[t]]).u
        else:
            u = ctrl.step(y, 0.0).u
        xu, xd = GU.step(xu, u), GD.step(xd, [d[t]])
    return iae


def test_feed_forward_of_a_measured_step_disturbance_beats_feedback_only():
    kw = dict(input_weight=0.01)
    open_loop = _iae(None)
    feedback = _iae(Epsac(GU, 20, 10, **kw))
    ff = _iae(Epsac(GU, 20, 10, measured_disturbance=GD, **kw))
    preview = _iae(Epsac(GU, 20, 10, measured_disturbance=GD, **kw), preview=20)
    assert feedback < 0.2 * open_loop, (feedback, open_loop)
    # by numbers (about 4.4, 1.5 and 0.14 here): feed-forward of the measured value
    # removes most of what feedback leaves; with the preview the input acts 4 samples ahead
    assert ff < 0.5 * feedback, (ff, feedback)
    assert preview < 0.25 * ff, (preview, ff)


def test_measured_disturbance_validation_messages():
    Gu = _first_order(1.0, 1.0)
    with pytest.raises(ProblemDefinitionError, match="measured_disturbance must have ny=1"):
        Epsac(Gu, 10, 2, measured_disturbance=mimo())
    with pytest.raises(ProblemDefinitionError, match=r"measured_disturbance.Ts must equal .*0\.1"):
        Epsac(Gu, 10, 2, measured_disturbance=_first_order(1.0, 1.0, Ts=0.2))
    c = Epsac(Gu, 10, 2, measured_disturbance=_first_order(1.0, 1.0))
    with pytest.raises(MeasurementError, match=r"1 measured disturbance\(s\): pass d="):
        c.step(0.0, 1.0)
    with pytest.raises(MeasurementError, match=r"d must be \(1,\) or a preview \(n, 1\)"):
        c.step(0.0, 1.0, d=np.zeros((3, 2)))
    with pytest.raises(MeasurementError, match="d must be finite"):
        c.step(0.0, 1.0, d=[np.nan])
    with pytest.raises(ProblemDefinitionError, match="d .*needs measured_disturbance declared"):
        Epsac(Gu, 10, 2).step(0.0, 1.0, d=[1.0])


def _weighted_ls(G, e, row_w, move_w):
    A = np.vstack([np.sqrt(row_w)[:, None] * G, np.diag(np.sqrt(move_w))])
    return np.linalg.lstsq(
        A, np.concatenate([np.sqrt(row_w) * e, np.zeros(G.shape[1])]), rcond=None
    )[0]


@pytest.mark.parametrize(
    "weight",
    [[5.0, 0.01], np.array([[0.1, 2.0], [1.0, 0.5], [3.0, 0.0]])],
    ids=["per-input", "profile"],
)
def test_per_input_and_per_move_weights_are_the_weighted_least_squares(weight):
    c = Epsac(mimo(), 20, 3, input_weight=weight)
    c.step([0.0, 0.0], [1.0, 0.5])
    res = c.step([0.2, 0.1], [1.0, 0.5])
    e = (np.asarray(res.reference) - np.asarray(res.y_base)).T.reshape(-1)
    w = np.asarray(weight, dtype=float)
    move_w = np.repeat(w, 3) if w.ndim == 1 else w.T.reshape(-1)
    np.testing.assert_allclose(
        res.U, _weighted_ls(c.G, e, np.ones(40), move_w), rtol=1e-8, atol=1e-10
    )


def test_a_heavier_weight_on_one_input_moves_it_less():
    a = Epsac(mimo(), 20, 3, input_weight=[10.0, 0.01]).step([0.0, 0.0], [1.0, 0.5])
    b = Epsac(mimo(), 20, 3, input_weight=[0.01, 10.0]).step([0.0, 0.0], [1.0, 0.5])
    assert abs(a.u[0]) < 0.5 * abs(b.u[0]) and abs(b.u[1]) < 0.5 * abs(a.u[1])


def test_terminal_weight_is_a_weight_on_the_last_predicted_error():
    m = second_order()
    c = Epsac(m, 15, 2, input_weight=0.5, terminal_weight=50.0)
    res = c.step(0.0, 1.0)
    e = (np.asarray(res.reference) - np.asarray(res.y_base)).ravel()
    row_w = np.ones(15)
    row_w[-1] += 50.0
    np.testing.assert_allclose(res.U, _weighted_ls(c.G, e, row_w, np.full(2, 0.5)), rtol=1e-8)
    plain = Epsac(m, 15, 2, input_weight=0.5).step(0.0, 1.0)
    last = lambda r: abs(1.0 - float(np.asarray(r.y_pred)[-1, 0]))  # noqa: E731
    assert last(res) < 0.5 * last(plain), (last(res), last(plain))


def test_soft_input_bounds_give_way_where_hard_ones_make_the_step_infeasible():
    m = second_order()
    # at rest at y = 1 under u = 1; y must stay >= 0.9 (hard) while u <= 0.5 pulls it down
    x_ss = np.linalg.solve(np.eye(m.nx) - m.A, m.B @ [1.0])
    kw = dict(u_min=-0.5, u_max=0.5, y_min=0.9, output_constraints="hard", x0=x_ss, u0=1.0)
    with pytest.raises(InfeasibleProblemError):
        Epsac(m, 20, 2, **kw).step(1.0, 1.0)
    soft = Epsac(m, 20, 2, input_constraints="soft", input_slack_weight=(100.0, 1.0), **kw)
    res = soft.step(1.0, 1.0)
    assert res.status.ok and res.u[0] > 0.5 + 1e-3  # the input bound gave way
    assert np.asarray(res.y_pred).min() >= 0.9 - 1e-7  # the hard output bound held
    # without a conflict the slack stays 0: the same move as hard bounds
    a = Epsac(m, 20, 2, u_min=-0.5, u_max=0.5).step(0.0, 1.0)
    b = Epsac(m, 20, 2, u_min=-0.5, u_max=0.5, input_constraints="soft").step(0.0, 1.0)
    assert a.u[0] == pytest.approx(0.5) and b.u[0] == pytest.approx(0.5, abs=1e-4)
    # a smaller slack weight lets the input go further
    loose = Epsac(
        m, 20, 2, u_min=-0.5, u_max=0.5, input_constraints="soft", input_slack_weight=(1.0, 0.0)
    )
    assert loose.step(0.0, 1.0).u[0] > 0.6


def test_the_step_result_reports_the_input_slacks_of_soft_input_bounds():
    m = second_order()
    x_ss = np.linalg.solve(np.eye(m.nx) - m.A, m.B @ [1.0])
    kw = dict(u_min=-0.5, u_max=0.5, y_min=0.9, output_constraints="hard", x0=x_ss, u0=1.0)
    soft = Epsac(m, 20, 2, input_constraints="soft", input_slack_weight=(100.0, 1.0), **kw)
    res = soft.step(1.0, 1.0)
    assert res.input_slack.shape == (1,) and not res.input_slack.flags.writeable
    # the largest excursion of the optimised sequence past u_max = 0.5
    over = float(np.asarray(res.u_sequence)[:, 0].max()) - 0.5
    assert over > 1e-3 and res.input_slack[0] == pytest.approx(over, abs=1e-9)
    # it is the QP's own slack variable (the last of z = [U, slacks])
    z_slack = soft.last_qp()["lbx"].size - 1
    qp = soft.last_qp()
    assert qp["lbx"][z_slack] == 0.0  # a slack, bounded below by 0
    assert res.input_slack[0] == pytest.approx(float(soft._z_prev[z_slack]), abs=1e-6)
    # bounds that hold: slack 0; hard input bounds: no slack at all
    quiet = Epsac(m, 20, 2, u_min=-5.0, u_max=5.0, input_constraints="soft").step(0.0, 1.0)
    np.testing.assert_array_equal(quiet.input_slack, [0.0])
    assert Epsac(m, 20, 2, u_min=-0.5, u_max=0.5).step(0.0, 1.0).input_slack.shape == (0,)
    # per-step and horizon-varying bounds are the ones measured against
    per = Epsac(
        m,
        20,
        2,
        u_min=-5.0,
        u_max=5.0,
        input_constraints="soft",
        **{k: kw[k] for k in ("y_min", "output_constraints", "x0", "u0")},
    )
    r = per.step(1.0, 1.0, u_max=0.5)
    assert r.input_slack[0] == pytest.approx(
        float(np.asarray(r.u_sequence)[:, 0].max()) - 0.5, abs=1e-9
    )
    assert r.input_slack[0] > 1e-3


def test_input_bounds_that_vary_over_the_horizon_hold_sample_by_sample():
    m = second_order()
    N2 = 20
    u_max = np.full((N2, 1), 1.0)
    u_max[:3] = 0.2
    c = Epsac(m, N2, 6, u_min=-1.0, u_max=u_max)
    res = c.step(0.0, 1.0)
    useq = np.asarray(res.u_sequence)[:, 0]
    assert res.u[0] == pytest.approx(0.2)
    assert np.all(useq <= u_max[:, 0] + 1e-9)
    assert useq[3:].max() > 0.2 + 1e-3  # later samples use their looser bound
    # the same bounds given per step
    d = Epsac(m, N2, 6, u_min=-1.0, u_max=1.0)
    r2 = d.step(0.0, 1.0, u_max=u_max)
    np.testing.assert_allclose(np.asarray(r2.u_sequence), np.asarray(res.u_sequence), atol=1e-8)
    r3 = d.step(0.0, 1.0, u_max=0.1)
    assert r3.u[0] <= 0.1 + 1e-12


def test_per_step_input_bound_messages():
    m = second_order()
    with pytest.raises(
        ProblemDefinitionError, match="per-step u_min/u_max need input bounds declared"
    ):
        Epsac(m, 10, 2).step(0.0, 1.0, u_max=1.0)
    c = Epsac(m, 10, 2, u_max=np.inf)
    with pytest.raises(ProblemDefinitionError, match=r"u_max must be \(1,\) or \(10, 1\)"):
        c.step(0.0, 1.0, u_max=np.ones((4, 1)))
    with pytest.raises(ProblemDefinitionError, match="u_min must be <= u_max at every sample"):
        c.step(0.0, 1.0, u_min=2.0, u_max=1.0)
    assert c.step(0.0, 1.0, u_max=0.3).u[0] <= 0.3 + 1e-12


def test_nepsac_takes_horizon_varying_bounds_the_terminal_weight_and_retune():
    from robust_mpc import NonlinearModel

    nl = NonlinearModel(lambda x, u: -x + u, lambda x, u: x, nx=1, nu=1, Ts=0.1)
    u_max = np.full((15, 1), 2.0)
    u_max[:2] = 0.3
    c = Epsac(nl, 15, 4, u_min=-2.0, u_max=u_max, terminal_weight=5.0)
    res = c.step(0.0, 1.0)
    useq = np.asarray(res.u_sequence)[:, 0]
    assert res.status.ok and res.u[0] == pytest.approx(0.3, abs=1e-9)
    assert np.all(useq <= u_max[:, 0] + 1e-9) and useq[2:].max() > 0.3 + 1e-3
    c.retune(u_max=0.2)
    assert c.step(0.0, 1.0).u[0] == pytest.approx(0.2, abs=1e-9)
