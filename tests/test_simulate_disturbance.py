"""``simulate`` with measured disturbances: the signal, its preview and how it reaches the
plant, against a hand-written loop."""

from __future__ import annotations

import numpy as np
import pytest

from robust_mpc import Epsac, KalmanFilter, LinearModel, ProblemDefinitionError, simulate


def _first_order(gain: float, tau: float, Ts: float = 0.1) -> LinearModel:
    return LinearModel.from_transfer_function([gain], [tau, 1.0], Ts=Ts)


GU = LinearModel.from_transfer_function(
    [1.0], [1.0, 1.0], Ts=0.1, delay=0.3
)  # 3 samples of dead time
GD = _first_order(0.8, 0.5)
STEPS = 60
D = np.where(np.arange(STEPS + 30) >= 20, 1.0, 0.0) + 0.3 * np.sin(0.2 * np.arange(STEPS + 30))


def _controller(**kw):
    return Epsac(GU, 20, 3, measured_disturbance=GD, input_weight=0.1, u_min=-3, u_max=3, **kw)


def _hand_loop(ctrl, *, preview, channel=GD, w=0.5):
    """y = GU u + channel d, measured exactly; the step gets d(t..t+preview)."""
    xu, xd = np.zeros(GU.nx), np.zeros(channel.nx)
    u_prev = ctrl.last_input
    U = []
    for t in range(STEPS):
        y = GU.output(xu, u_prev) + channel.output(xd, [D[t]])
        u = ctrl.step(y, w, d=D[t : t + preview + 1, None]).u
        xu, xd = GU.step(xu, u), channel.step(xd, [D[t]])
        U.append(u.copy())
        u_prev = u
    return np.array(U)


@pytest.mark.parametrize("preview", [0, 10])
def test_simulate_feeds_the_measured_disturbance_and_its_preview_like_a_hand_loop(preview):
    hand = _hand_loop(_controller(), preview=preview)
    run = simulate(
        _controller(),
        GU,
        steps=STEPS,
        setpoint=0.5,
        measured_disturbance=D[:, None],
        disturbance_preview=preview,
    )
    np.testing.assert_allclose(np.asarray(run.u), hand, rtol=0, atol=1e-12)
    # the preview changes the moves (feed-forward of the known future)
    if preview:
        no_preview = _hand_loop(_controller(), preview=0)
        assert np.max(np.abs(hand - no_preview)) > 1e-3


def test_a_plant_with_the_disturbance_as_inputs_gives_the_same_closed_loop():
    # [GU, GD] side by side as one plant with inputs (u, d)
    A = np.block([[GU.A, np.zeros((GU.nx, GD.nx))], [np.zeros((GD.nx, GU.nx)), GD.A]])
    B = np.block([[GU.B, np.zeros((GU.nx, 1))], [np.zeros((GD.nx, 1)), GD.B]])
    C = np.hstack([GU.C, GD.C])
    Dm = np.hstack([GU.D, GD.D])
    plant = LinearModel(A, B, C, Dm, Ts=0.1)
    kw = dict(steps=STEPS, setpoint=0.5, measured_disturbance=D[:, None], disturbance_preview=5)
    joint = simulate(_controller(), plant, **kw)
    apart = simulate(_controller(), GU, **kw)
    np.testing.assert_allclose(np.asarray(joint.u), np.asarray(apart.u), atol=1e-12)
    np.testing.assert_allclose(np.asarray(joint.y), np.asarray(apart.y), atol=1e-12)


def test_a_mismatched_disturbance_channel_and_a_function_of_time():
    true_channel = _first_order(1.2, 0.8)
    hand = _hand_loop(_controller(), preview=0, channel=true_channel)
    run = simulate(
        _controller(),
        GU,
        steps=STEPS,
        setpoint=0.5,
        measured_disturbance=lambda t: D[int(round(t / 0.1))],
        disturbance_plant=true_channel,
    )
    np.testing.assert_allclose(np.asarray(run.u), hand, atol=1e-12)
    # the loop still settles on the set-point (the output disturbance model removes offset)
    assert abs(float(np.asarray(run.y)[-1, 0]) - 0.5) < 0.05


def test_measured_disturbance_validation_messages():
    c = _controller()
    with pytest.raises(ProblemDefinitionError, match=r"has 1 measured disturbance\(s\): pass"):
        simulate(c, GU, steps=5, setpoint=0.0)
    plain = Epsac(GU, 20, 3)
    with pytest.raises(ProblemDefinitionError, match="needs a controller built with"):
        simulate(plain, GU, steps=5, setpoint=0.0, measured_disturbance=1.0)
    with pytest.raises(ProblemDefinitionError, match="disturbance_plant needs measured_dist"):
        simulate(plain, GU, steps=5, setpoint=0.0, disturbance_plant=GD)
    with pytest.raises(ProblemDefinitionError, match=r"disturbance_preview must be >= 0 \(got -1"):
        simulate(c, GU, steps=5, setpoint=0.0, measured_disturbance=1.0, disturbance_preview=-1)
    with pytest.raises(ProblemDefinitionError, match="disturbance_preview must be an integer"):
        simulate(c, GU, steps=5, setpoint=0.0, measured_disturbance=1.0, disturbance_preview=1.5)
    with pytest.raises(ProblemDefinitionError, match=r"measured_disturbance must be a constant"):
        simulate(c, GU, steps=5, setpoint=0.0, measured_disturbance=np.ones((5, 2)))
    with pytest.raises(ProblemDefinitionError, match="measured_disturbance must be finite"):
        simulate(c, GU, steps=5, setpoint=0.0, measured_disturbance=np.nan)
    two_out = LinearModel(GD.A, GD.B, np.vstack([GD.C, GD.C]), np.zeros((2, 1)), Ts=0.1)
    with pytest.raises(ProblemDefinitionError, match=r"disturbance_plant must have nu=1, ny=1"):
        simulate(c, GU, steps=5, setpoint=0.0, measured_disturbance=1.0, disturbance_plant=two_out)
    with pytest.raises(ProblemDefinitionError, match="disturbance_plant must be a LinearModel"):
        simulate(c, GU, steps=5, setpoint=0.0, measured_disturbance=1.0, disturbance_plant="GD")
    slow = _first_order(0.8, 0.5, Ts=0.2)
    with pytest.raises(ProblemDefinitionError, match=r"disturbance_plant.Ts must equal"):
        simulate(c, GU, steps=5, setpoint=0.0, measured_disturbance=1.0, disturbance_plant=slow)
    wide = LinearModel(np.eye(1) * 0.5, np.ones((1, 3)), np.ones((1, 1)), np.zeros((1, 3)), Ts=0.1)
    with pytest.raises(ProblemDefinitionError, match=r"nu=1 or nu=2 \(u, then the 1 measured"):
        simulate(c, wide, steps=5, setpoint=0.0, measured_disturbance=1.0)
    obs = KalmanFilter(GU, Q=np.eye(GU.nx), R=np.eye(1))
    cr = _controller(structure="realigned")
    with pytest.raises(ProblemDefinitionError, match="observer with measured_disturbance is not"):
        simulate(cr, GU, steps=5, setpoint=0.0, measured_disturbance=1.0, observer=obs)
