"""Dead time in linear models: validation, exact discretisation, the structure the prediction
uses, EPSAC on a first-order process with dead time, and the examples of docs/delays.md."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from robust_mpc import Epsac, LinearModel, ProblemDefinitionError, simulate
from robust_mpc.prediction import EpsacMoves, build_G
from robust_mpc.problems import fopdt

ROOT = Path(__file__).resolve().parent.parent


def _fine_reference(A, B, C, D, Ts, u, *, in_delay, out_delay=None, sub=200):
    """Continuous ``xdot = A x + B u(t - in_delay)``, ``y_i(t) = (C x + D u_del)(t - out_i)``
    under the ZOH input ``u`` (n, nu), sampled at ``k Ts``: a fine-grid ZOH simulation (exact
    when every delay is a multiple of ``Ts / sub``)."""
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, D))
    n, nu = u.shape
    ny = C.shape[0]
    dt = Ts / sub
    in_delay = np.broadcast_to(np.asarray(in_delay, float), (nu,))
    out_delay = np.zeros(ny) if out_delay is None else np.broadcast_to(out_delay, (ny,))
    extra = int(round(max(out_delay) / dt)) + 1
    tf = np.arange(n * sub + extra) * dt
    udel = np.zeros((tf.size, nu))
    for j in range(nu):
        k = np.floor((tf - in_delay[j]) / Ts + 1e-9).astype(int)
        ok = (k >= 0) & (k < n)
        udel[ok, j] = u[k[ok], j]
    _, _, x = scipy.signal.lsim((A, B, C, D), udel, tf, interp=False)
    x = np.reshape(x, (tf.size, -1))
    p = x @ C.T + udel @ D.T  # the undelayed outputs on the fine grid
    y = np.zeros((n, ny))
    for i in range(ny):
        idx = np.arange(n) * sub - int(round(out_delay[i] / dt))
        ok = idx >= 0
        y[ok, i] = p[idx[ok], i]
    return y


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    "delay, match",
    [
        (-1.0, r"delay must be >= 0 s \(got delay\[0, 0\]=-1\)"),
        (np.nan, "delay must contain only finite numbers of s"),
        (np.inf, "delay must contain only finite numbers of s"),
        ([1.0, 2.0, 3.0], r"delay must be a scalar or an array of shape \(2, 2\) \(got shape"),
        ("3", "delay must be a number of s"),
        (True, r"delay must be a number of s \(got True\)"),
        ([[1, 2], [3, 1e9]], "delay must be at most 1000 samples, each a state of the model"),
    ],
)
def test_transfer_function_delay_is_validated(delay, match):
    num = [[[1.0], [1.0]], [[1.0], [1.0]]]
    den = [[[1.0, 1.0]] * 2] * 2
    with pytest.raises(ProblemDefinitionError, match=match):
        LinearModel.from_transfer_function(num, den, Ts=1.0, delay=delay)


def test_a_discrete_delay_counts_whole_samples_and_the_message_names_both_units():
    with pytest.raises(
        ProblemDefinitionError,
        match=r"delay of a discrete model counts samples and must be a whole number "
        r"\(got delay\[0, 0\]=2.5 samples, i.e. 0.25 s at Ts=0.1 s\)",
    ):
        LinearModel.from_transfer_function([1.0], [1.0, -0.5], Ts=0.1, domain="z", delay=2.5)
    with pytest.raises(ProblemDefinitionError, match=r"input_delay of a discrete model .*1.5"):
        LinearModel.from_discrete([[0.5]], [[1.0]], [[1.0]], Ts=1.0, input_delay=1.5)
    with pytest.raises(ProblemDefinitionError, match=r"output_delay of a discrete model .*0.2"):
        LinearModel([[0.5]], [[1.0]], [[1.0]], Ts=1.0, output_delay=0.2)


def test_a_delay_needs_a_sampling_time():
    with pytest.raises(ProblemDefinitionError, match=r"delay needs the sampling period: Ts"):
        LinearModel.from_transfer_function([2.0], [10.0, 1.0], Ts=None, delay=3.0)  # type: ignore[arg-type]
    with pytest.raises(ProblemDefinitionError, match=r"input_delay needs the sampling period"):
        LinearModel.from_continuous([[-1.0]], [[1.0]], [[1.0]], Ts=None, input_delay=1.0)  # type: ignore[arg-type]
    with pytest.raises(ProblemDefinitionError, match="Ts must be a positive finite number"):
        LinearModel.from_transfer_function([2.0], [10.0, 1.0], Ts=-1.0, delay=3.0)


def test_state_space_delay_arguments_are_validated():
    A, B, C = [[-1.0, 0.0], [0.0, -2.0]], [[1.0, 0.0], [0.0, 1.0]], [[1.0, 1.0]]
    with pytest.raises(ProblemDefinitionError, match=r"input_delay must be a scalar or an array"):
        LinearModel.from_continuous(A, B, C, Ts=0.1, input_delay=[0.1, 0.2, 0.3])
    with pytest.raises(ProblemDefinitionError, match=r"output_delay must be >= 0 s"):
        LinearModel.from_continuous(A, B, C, Ts=0.1, output_delay=-0.1)
    with pytest.raises(ProblemDefinitionError, match="delay is a shorthand for input_delay"):
        LinearModel.from_continuous(A, B, C, Ts=0.1, delay=0.1, input_delay=0.2)
    with pytest.raises(ProblemDefinitionError, match="delay of a state-space model must be a"):
        LinearModel.from_continuous(A, B, C, Ts=0.1, delay=[[0.1, 0.2]])
    with pytest.raises(ProblemDefinitionError, match=r"input_delay must be >= 0 samples"):
        LinearModel.from_discrete(A, B, C, Ts=0.1, input_delay=[1, -1])


def test_a_delay_within_rounding_of_whole_samples_is_whole():
    m = LinearModel.from_transfer_function([1.0], [1.0, 1.0], Ts=0.1, delay=0.3)
    assert m.delay.tolist() == [[3.0]]  # 0.3 / 0.1 = 2.9999999999999996
    assert m.delay_lines == ((3,), (0,))
    np.testing.assert_allclose(m.dead_time, [[0.3]], rtol=1e-12)


def test_no_delay_changes_nothing():
    m = LinearModel.from_transfer_function([2.0], [10.0, 1.0], Ts=1.0)
    z = LinearModel.from_transfer_function([2.0], [10.0, 1.0], Ts=1.0, delay=0.0)
    assert not m.has_delay and not z.has_delay and m.delay_free is m
    assert m.nx == z.nx == 1
    np.testing.assert_array_equal(m.A, z.A)
    assert m.min_dead_time().tolist() == [0] and m.response_onset().tolist() == [1]


# ------------------------------------------------------------------ exactness
@pytest.mark.parametrize("d", [1, 3, 7])
def test_integer_delay_shifts_the_step_response_by_d_samples(d):
    free = LinearModel.from_transfer_function([2.0], [10.0, 1.0, 0.0][:2], Ts=1.0)
    m = LinearModel.from_transfer_function([2.0], [10.0, 1.0], Ts=1.0, delay=float(d))
    g0, g = free.step_response(40).ravel(), m.step_response(40 + d).ravel()
    assert np.all(g[:d] == 0.0)  # exact leading zeros
    np.testing.assert_allclose(g[d:], g0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        m.impulse_response(40 + d).ravel()[d:], free.impulse_response(40).ravel(), atol=1e-15
    )
    assert m.min_dead_time().tolist() == [d] and m.response_onset().tolist() == [d + 1]


@pytest.mark.parametrize("theta", [0.4, 2.5, 3.7])
def test_fractional_delay_matches_a_fine_step_simulation_of_the_continuous_system(theta):
    Ts = 1.0
    m = LinearModel.from_transfer_function([2.0], [10.0, 1.0], Ts=Ts, delay=theta)
    rng = np.random.default_rng(1)
    u = rng.standard_normal((30, 1))
    _, y = m.simulate(u)
    ref = _fine_reference([[-0.1]], [[0.2]], [[1.0]], [[0.0]], Ts, u, in_delay=theta, sub=100)
    np.testing.assert_allclose(y, ref, atol=1e-9)
    # the step response against the closed form K (1 - e^(-(t - theta)/tau)) for t > theta
    t = np.arange(1, 21) * Ts
    exact = np.where(t > theta, 2.0 * (1.0 - np.exp(-(t - theta) / 10.0)), 0.0)
    np.testing.assert_allclose(m.step_response(20).ravel(), exact, atol=1e-14)
    assert m.min_dead_time().tolist() == [int(np.floor(theta))]


def test_fractional_delay_of_a_second_order_model_with_feedthrough():
    Ts, theta = 0.5, 0.7
    num, den = [1.0, 0.5, 2.0], [1.0, 0.8, 2.0]
    m = LinearModel.from_transfer_function(num, den, Ts=Ts, delay=theta)
    a, b, c, d = scipy.signal.tf2ss(num, den)
    u = np.random.default_rng(2).standard_normal((25, 1))
    ref = _fine_reference(a, b, c, d, Ts, u, in_delay=theta, sub=100)
    np.testing.assert_allclose(m.simulate(u)[1], ref, atol=1e-9)
    # the delayed feedthrough shows one sample after the whole dead time
    assert m.response_onset().tolist() == [2]


def test_state_space_input_and_output_delays_match_the_continuous_system():
    A = np.array([[-0.5, 0.2], [0.1, -0.3]])
    B = np.array([[1.0, 0.0], [0.3, 0.8]])
    C = np.array([[1.0, 0.0], [0.5, 1.0]])
    D = np.array([[0.0, 0.1], [0.0, 0.0]])
    Ts = 0.5
    u = np.random.default_rng(3).standard_normal((30, 2))
    # fractional input delays
    m = LinearModel.from_continuous(A, B, C, D, Ts=Ts, input_delay=[0.3, 1.2])
    ref = _fine_reference(A, B, C, D, Ts, u, in_delay=[0.3, 1.2], sub=100)
    np.testing.assert_allclose(m.simulate(u)[1], ref, atol=1e-9)
    np.testing.assert_allclose(m.delay, [[0.6, 2.4], [0.6, 2.4]], atol=1e-12)
    # fractional output delays with whole-sample input delays
    m = LinearModel.from_continuous(
        A, B, C, D, Ts=Ts, input_delay=[0.5, 0.0], output_delay=[0.2, 0.85]
    )
    ref = _fine_reference(A, B, C, D, Ts, u, in_delay=[0.5, 0.0], out_delay=[0.2, 0.85], sub=100)
    np.testing.assert_allclose(m.simulate(u)[1], ref, atol=1e-9)
    assert m.delay_lines == ((1, 0), (1, 2))
    assert m.min_dead_time().tolist() == [0, 1]


@pytest.mark.parametrize(
    "in_delay, out_delay",
    [([0.3, 1.2], [0.2, 0.85]), ([0.4, 0.0], [0.35, 0.6]), ([0.25, 0.1], [0.25, 0.0])],
)
def test_fractional_input_and_output_delays_together(in_delay, out_delay):
    A = np.array([[-0.5, 0.2], [0.1, -0.3]])
    B = np.array([[1.0, 0.0], [0.3, 0.8]])
    C = np.array([[1.0, 0.0], [0.5, 1.0]])
    D = np.array([[0.2, 0.1], [0.0, 0.3]])
    Ts = 0.5
    u = np.random.default_rng(4).standard_normal((30, 2))
    m = LinearModel.from_continuous(A, B, C, D, Ts=Ts, input_delay=in_delay, output_delay=out_delay)
    ref = _fine_reference(A, B, C, D, Ts, u, in_delay=in_delay, out_delay=out_delay, sub=100)
    np.testing.assert_allclose(m.simulate(u)[1], ref, atol=1e-9)
    np.testing.assert_allclose(m.dead_time, np.add.outer(out_delay, in_delay), atol=1e-12)


def test_discrete_state_space_delays_shift_each_channel():
    A = np.array([[0.9, 0.1], [0.0, 0.7]])
    B = np.array([[1.0, 0.0], [0.0, 1.0]])
    C = np.array([[1.0, 0.0], [0.0, 1.0]])
    free = LinearModel(A, B, C, Ts=1.0)
    m = LinearModel(A, B, C, Ts=1.0, input_delay=[2, 0], output_delay=[0, 3])
    np.testing.assert_array_equal(m.delay, [[2, 0], [5, 3]])
    h0, h = free.impulse_response(30), m.impulse_response(40)
    for i in range(2):
        for j in range(2):
            d = int(m.delay[i, j])
            assert np.all(h[:d, i, j] == 0.0)
            np.testing.assert_allclose(h[d : d + 30, i, j], h0[:, i, j], atol=1e-15)
    assert m.delay_free is free or np.array_equal(m.delay_free.A, A)


def test_mimo_transfer_matrix_delays_per_channel():
    num = [[[12.8], [-18.9]], [[6.6], [-19.4]]]
    den = [[[16.7, 1], [21, 1]], [[10.9, 1], [14.4, 1]]]
    delay = [[1, 3], [7, 3]]
    m = LinearModel.from_transfer_function(num, den, Ts=1.0, delay=delay)
    free = LinearModel.from_transfer_function(num, den, Ts=1.0)
    g0, g = free.step_response(60), m.step_response(67)
    for i in range(2):
        for j in range(2):
            d = delay[i][j]
            assert np.all(g[:d, i, j] == 0.0)
            np.testing.assert_allclose(g[d : d + 60, i, j], g0[:, i, j], atol=1e-13)
    assert m.min_dead_time().tolist() == [1, 3]
    assert m.response_onset().tolist() == [2, 4]
    assert m.delay_lines == ((7, 3), (0, 0)) and m.nx == free.nx + 10
    assert "delay=[[1.0, 3.0], [7.0, 3.0]]" in repr(m)


# ------------------------------------------------------------------ the prediction
def test_the_free_response_carries_the_inputs_sent_but_not_yet_seen():
    m = fopdt.model()  # 3 samples of dead time
    x = np.zeros(m.nx)
    sent = [1.0, -0.5, 2.0]
    for u in sent:
        x = m.step(x, [u])
    x_free, lines, _ = m.split_state(x)
    np.testing.assert_array_equal(x_free, [0.0])  # nothing has reached the lag yet
    np.testing.assert_array_equal(lines[0], sent[::-1])  # u(t-1), u(t-2), u(t-3)
    Obs, _ = m.free_response_matrices(10)
    y_free = Obs @ x  # zero future inputs
    _, y_true = m.simulate(np.zeros((11, 1)), x0=x)
    np.testing.assert_allclose(y_free, y_true[1:, 0], atol=1e-14)
    # y(t+1) is the answer of the lag to u(t-3) = 1 alone
    np.testing.assert_allclose(y_free[0], 2.0 * (1.0 - np.exp(-0.1)) * sent[0], rtol=1e-12)


def test_epsac_G_has_exact_zero_rows_over_the_dead_time():
    m = fopdt.model()
    ctrl = Epsac(m, N2=10, Nu=2)
    G = ctrl.G
    assert np.all(G[:3] == 0.0)  # y(t+1..t+3) cannot see a move
    assert np.all(G[3:, 0] != 0.0)
    onset = m.response_onset()
    assert int(onset[0]) == 4  # the controller needs N2 >= 4 to see a move


def test_delayed_state_is_the_equilibrium_of_a_held_input():
    m = LinearModel.from_continuous(
        [[-0.5]], [[0.5]], [[1.0]], Ts=0.5, input_delay=1.3, output_delay=0.0
    )
    u = np.array([0.7])
    x_eq = m.delayed_state([0.7], u)
    np.testing.assert_allclose(m.step(x_eq, u), x_eq, atol=1e-14)
    np.testing.assert_allclose(m.output(x_eq), [0.7], atol=1e-14)
    d = LinearModel([[0.5]], [[1.0]], [[1.0]], Ts=1.0, output_delay=2)
    x2 = d.delayed_state([2.0], [1.0])
    np.testing.assert_allclose(d.step(x2, [1.0]), x2, atol=1e-14)
    with pytest.raises(ProblemDefinitionError, match="u_past must have 1 entries"):
        d.delayed_state([2.0], [1.0, 2.0])


def test_epsac_on_fopdt_with_the_dead_time_in_its_model_tracks_without_offset_or_oscillation():
    good = fopdt.metrics(fopdt.run(delay_in_model=True))
    bad = fopdt.metrics(fopdt.run(delay_in_model=False))
    assert good["offset"] < 1e-6
    assert good["overshoot"] < 1e-6 and good["crossings"] == 0
    assert good["settling_time_s"] <= 15.0
    # the same controller on the delay-free lag overshoots by 30 % and oscillates
    assert bad["overshoot"] > 0.25 and bad["crossings"] >= 3
    assert bad["settling_time_s"] > 2 * good["settling_time_s"]


def test_epsac_with_more_moves_is_unstable_without_the_dead_time():
    plant = fopdt.plant()
    for delay, ok in ((True, True), (False, False)):
        ctrl = Epsac(fopdt.model(delay=delay), N2=10, Nu=2)
        run = simulate(ctrl, plant, steps=80, setpoint=1.0)
        assert bool(abs(run.y[-1, 0] - 1.0) < 1e-6) is ok


def test_a_delayed_plant_and_model_in_the_realigned_structure():
    m = fopdt.model()
    ctrl = Epsac(m, N2=8, Nu=1, structure="realigned")
    run = simulate(ctrl, m, steps=40, setpoint=1.0)
    assert abs(run.y[-1, 0] - 1.0) < 1e-6


# ------------------------------------------------------------------ the page
DOC = ROOT / "docs" / "delays.md"
BLOCKS = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S) if DOC.exists() else []


@pytest.mark.parametrize("code", BLOCKS, ids=[f"delays.md-{i}" for i in range(len(BLOCKS))])
def test_the_examples_of_the_delays_page_run(code):
    exec(compile(code, "<docs/delays.md>", "exec"), {"__name__": "__docs__"})


def test_the_delays_page_has_examples_and_figures():
    assert len(BLOCKS) >= 2
    text = DOC.read_text()
    for rel in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        path = ROOT / "docs" / rel
        assert path.exists(), rel
        assert path.stat().st_size < 150_000, rel


def test_check_horizon_refuses_a_window_that_cannot_see_a_move():
    m = fopdt.model()  # 3 samples of dead time: a move shows first in y(t+4)
    m.check_horizon(4)
    with pytest.raises(
        ProblemDefinitionError,
        match=r"N2 >= 4 for output 0 \(dead time 3 samples, a move shows first in y\(t\+4\)\) "
        r"\(got N2=3\)",
    ):
        m.check_horizon(3)
    from robust_mpc.problems import wood_berry

    wb = wood_berry.model()
    wb.check_horizon(4)
    with pytest.raises(ProblemDefinitionError, match=r"N2 >= 4 for output 1 .*\(got N2=3\)"):
        wb.check_horizon(3)
    with pytest.raises(ProblemDefinitionError, match="N2 must be >= 1"):
        wb.check_horizon(0)
    # without dead time every horizon sees the moves
    fopdt.model(delay=False).check_horizon(1)


def test_moves_past_the_horizon_minus_the_dead_time_are_exact_zero_columns_of_G():
    # the G-column check a controller can make for any move parameterisation
    _, T = fopdt.model().free_response_matrices(10)
    for Nu, blind in ((8, [7]), (7, [])):  # u(t+7) shows first at y(t+11)
        G = build_G(T, EpsacMoves(Nu).basis(10), ny=1, nu=1, N1=1, N2=10)
        assert np.flatnonzero(~np.any(G != 0.0, axis=0)).tolist() == blind


def test_split_state_gives_the_past_outputs_of_an_output_line():
    free = LinearModel([[0.5]], [[1.0]], [[2.0]], Ts=1.0)
    m = LinearModel([[0.5]], [[1.0]], [[2.0]], Ts=1.0, output_delay=2)
    u = np.array([[1.0], [0.0], [3.0], [-1.0]])
    X, Y = m.simulate(u)
    _, Yf = free.simulate(np.vstack([u, [[0.0]]]))
    x_f, lines_in, lines_out = m.split_state(X[-1])
    assert len(lines_in) == 1 and lines_in[0].size == 0
    np.testing.assert_allclose(lines_out[0], [Yf[3, 0], Yf[2, 0]])  # p(t-1), p(t-2)
    np.testing.assert_allclose(Y[2:, 0], Yf[:2, 0])  # y(t) = p(t-2)
    assert np.all(Y[:2] == 0.0)
    with pytest.raises(ProblemDefinitionError, match="x must have 3 entries"):
        m.split_state([0.0])


def test_a_one_input_transfer_matrix_takes_a_plain_list_of_delays():
    num, den = [[1.0], [2.0]], [[1.0, 1.0], [1.0, 2.0]]  # two outputs, one input
    m = LinearModel.from_transfer_function(num, den, Ts=1.0, delay=[1, 3])
    assert m.delay.tolist() == [[1.0], [3.0]] and m.min_dead_time().tolist() == [1, 3]
    with pytest.raises(ProblemDefinitionError, match=r"shape \(2, 1\) \(got shape \(1, 2\)\)"):
        LinearModel.from_transfer_function(num, den, Ts=1.0, delay=[[1, 3]])


def test_the_state_space_delay_shorthand_is_an_input_delay_on_every_channel():
    A, B, C = [[-1.0, 0.0], [0.0, -2.0]], [[1.0, 0.0], [0.0, 1.0]], [[1.0, 1.0]]
    a = LinearModel.from_continuous(A, B, C, Ts=0.1, delay=0.25)
    b = LinearModel.from_continuous(A, B, C, Ts=0.1, input_delay=[0.25, 0.25])
    np.testing.assert_array_equal(a.A, b.A)
    np.testing.assert_array_equal(a.B, b.B)
    np.testing.assert_allclose(a.delay, [[2.5, 2.5]], rtol=1e-12)
    d = LinearModel.from_discrete([[0.5]], [[1.0]], [[1.0]], Ts=1.0, delay=2)
    assert d.delay.tolist() == [[2.0]] and d.delay_lines == ((2,), (0,))
    np.testing.assert_array_equal(d.impulse_response(4).ravel(), [0.0, 0.0, 1.0, 0.5])


def test_an_uncertain_dead_time_in_a_robust_epsac_model_set():
    from robust_mpc.conditioning import model_set
    from robust_mpc.robust_epsac import RobustEpsac

    models = model_set(
        lambda K, theta: LinearModel.from_transfer_function([K], [10.0, 1.0], Ts=1.0, delay=theta),
        [{"K": k, "theta": th} for k in (1.6, 2.4) for th in (2.5, 3.5)],
    )
    assert [m.delay_lines for m in models] == [((3,), (0,)), ((4,), (0,))] * 2
    ctrl = RobustEpsac(fopdt.model(), N2=10, Nu=2, N1=4, uncertainty=models)
    run = simulate(ctrl, fopdt.plant(), steps=60, setpoint=1.0)
    assert abs(run.y[-1, 0] - 1.0) < 1e-6


def _numeric_onset(m):
    h = np.concatenate([m.D[None], m.impulse_response(m.nx + 1)], axis=0)
    nz = np.any(h != 0.0, axis=2)
    return [int(np.argmax(nz[:, i])) if nz[:, i].any() else -1 for i in range(m.ny)]


@pytest.mark.parametrize(
    "make",
    [
        lambda: LinearModel.from_transfer_function([2.0], [10.0, 1.0], Ts=1.0, delay=2.5),
        lambda: LinearModel.from_transfer_function([1.0, 0.5], [1.0, 1.0], Ts=0.5, delay=1.0),
        lambda: LinearModel.from_transfer_function([1.0, 0.5], [1.0, 1.0], Ts=0.5, delay=0.7),
        lambda: LinearModel(
            [[0.5, 0.0], [1.0, 0.2]], [[1.0], [0.0]], [[0.0, 1.0]], Ts=1.0, input_delay=2
        ),  # discrete relative degree 2
        lambda: LinearModel.from_transfer_function(
            [[[1.0], [0.0]], [[0.0], [3.0]], [[0.0], [0.0]]],
            [[[1.0, 1.0], [1.0, 1.0]], [[1.0, 2.0], [1.0, 2.0]], [[1.0, 1.0], [1.0, 1.0]]],
            Ts=0.2,
            delay=[[0.3, 0.0], [0.0, 0.5], [1.0, 1.0]],
        ),  # zero channels and an output no input moves
        lambda: LinearModel.from_continuous(
            [[-1.0]],
            [[1.0, 2.0]],
            [[1.0], [2.0]],
            [[0.0, 0.5], [0.0, 0.0]],
            Ts=0.5,
            input_delay=[0.25, 1.0],
            output_delay=[0.5, 0.3],
        ),
    ],
)
@pytest.mark.filterwarnings("ignore:Badly conditioned filter coefficients")  # zero channels
def test_the_structural_onset_is_the_first_nonzero_impulse_coefficient(make):
    m = make()
    assert m.response_onset().tolist() == _numeric_onset(m)


def test_the_controller_refuses_a_window_or_a_move_that_the_dead_time_hides():
    from robust_mpc import Epsac, RobustEpsac

    m = LinearModel.from_transfer_function([2.0], [10.0, 1.0], Ts=1.0, delay=3.0)
    with pytest.raises(
        ProblemDefinitionError,
        match=r"prediction horizon must reach past the dead time: N2 >= 4 .*\(got N2=3\)",
    ):
        Epsac(m, N2=3, Nu=1)
    with pytest.raises(
        ProblemDefinitionError,
        match=r"move 2 of input 0 comes too late: with the dead time \[3\] samples .*N2=5.*Nu=3",
    ):
        Epsac(m, N2=5, Nu=3)
    with pytest.raises(ProblemDefinitionError, match="choose N1 at least the dead time"):
        RobustEpsac(m, N2=8, Nu=3)  # eq. 12 reads h_N1
    assert Epsac(m, N2=8, Nu=2).G.shape == (8, 2)
