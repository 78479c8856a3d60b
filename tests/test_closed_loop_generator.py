"""The gait generator closed on the measured COM state (``feedback.closed_loop``).

Cart-table loops written out here (a few hundred samples, short horizons) so that the open
loop (the generator on its own model state) and the closed loop (the generator on the
plant's measured state and output) see exactly the same plant; the walker's closed-loop
stages are checked on plain arrays; one short physics walk checks the closed loop walks.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from robust_mpc.disturbance import DisturbanceModel
from robust_mpc.exceptions import MeasurementError, ProblemDefinitionError
from robust_mpc.locomotion import stages as st
from robust_mpc.walking.generator import CartTableGenerator
from robust_mpc.walking.spec import FeedbackSpec, WalkSpec

ZC, TS, G = 0.41, 0.005, 9.81


def _generator(kind: str = "robust-epsac", **kw) -> CartTableGenerator:
    opts = dict(base="preview", zmp_bounds="none", saturation="none", N2=120, Nu=5)
    opts.update(kw)
    return CartTableGenerator(ZC, TS, kind=kind, **opts)


def _reference(K: int, H: int) -> np.ndarray:
    """Stand, then shift the ZMP 4 cm forward and 3 cm sideways at 0.5 s (padded)."""
    ref = np.zeros((K + H + 1, 2))
    ref[100:] = [0.04, 0.03]
    return ref


def _loop(gen: CartTableGenerator, *, closed: bool, force_acc: float, K: int = 500):
    """ZMP error (K, 2) of the plant with a constant extra COM acceleration ``force_acc``
    (a constant horizontal force over the mass) [m/s^2] from sample 50 on. Open loop: the
    generator runs on its own model state; closed: on the plant's state and ZMP."""
    H = gen.horizon
    ref = _reference(K, H)
    bnd = np.tile([-1.0, 1.0, -1.0, 1.0], (H + 1, 1))
    gen.reset(np.zeros((2, 3)))
    Ad, Bd = gen.model.Ad, gen.model.Bd
    Xp = np.zeros((2, 3))  # plant: [x, xdot, xddot of the jerk]
    Xg = np.zeros((2, 3))  # the generator's own model state (open loop)
    err = np.empty((K, 2))
    for k in range(K):
        a_ext = force_acc if k >= 50 else 0.0
        Xmeas = Xp.copy()
        Xmeas[:, 2] += a_ext  # the measured acceleration includes the force
        zmp = Xmeas[:, 0] - ZC / G * Xmeas[:, 2]
        err[k] = zmp - ref[k]
        if closed:
            u = gen.jerk(Xmeas, ref[k : k + H + 1], bnd, zmp=zmp)
        else:
            u = gen.jerk(Xg, ref[k : k + H + 1], bnd)
            Xg = st.model_step(Xg, u, Ad, Bd)
        Xp = st.model_step(Xp, u, Ad, Bd)
        Xp[:, 1] += a_ext * TS  # the force's effect on the plant
        Xp[:, 0] += 0.5 * a_ext * TS**2
    return err


@pytest.mark.parametrize("kind", ["robust-epsac", "preview"])
def test_closed_loop_removes_a_constant_force_that_the_open_loop_does_not(kind):
    """A constant force (0.3 m/s^2 on the COM): the open-loop generator never sees it and
    the plant's ZMP runs away; on the measured state the error settles to zero. (Plain
    EPSAC on this short 0.6 s horizon is not stable in closed loop: not checked here.)"""
    kw = {"saturation": "none"} if kind == "preview" else {}
    e_open = _loop(_generator(kind, **kw), closed=False, force_acc=0.3)
    e_closed = _loop(_generator(kind, **kw), closed=True, force_acc=0.3)
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    assert np.max(np.abs(e_closed[-50:])) < 2e-4, e_closed[-50:].max()  # no offset [m]
    assert rms(e_closed) < 0.2 * rms(e_open), (rms(e_closed), rms(e_open))
    assert np.max(np.abs(e_open[-50:])) > 0.05  # the open loop's offset grows


@pytest.mark.parametrize("kind", ["robust-epsac", "preview"])
def test_closed_loop_on_a_perfect_model_equals_the_open_loop(kind):
    e_open = _loop(_generator(kind), closed=False, force_acc=0.0, K=300)
    e_closed = _loop(_generator(kind), closed=True, force_acc=0.0, K=300)
    np.testing.assert_allclose(e_closed, e_open, atol=1e-9)


def test_the_model_zmp_output_ignores_the_measured_zmp():
    g1, g2 = _generator(output="model-zmp"), _generator()
    H = g1.horizon
    X = np.array([[0.01, 0.1, 0.2], [-0.02, 0.0, 0.1]])
    ref, bnd = np.zeros((H + 1, 2)), np.tile([-1.0, 1.0, -1.0, 1.0], (H + 1, 1))
    for g in (g1, g2):
        g.reset(X)
    u1 = g1.jerk(X, ref, bnd, zmp=np.array([0.5, 0.5]))
    u2 = g2.jerk(X, ref, bnd)  # default: the model ZMP of the state
    np.testing.assert_allclose(u1, u2, rtol=1e-12, atol=1e-12)


def test_the_disturbance_model_is_the_one_asked_for():
    g = _generator(disturbance_pole=0.9, disturbance_period=3)
    for c in g.controllers:
        assert c.disturbance[0].D == (1.0, 0.0, 0.0, -0.9)
        assert c.disturbance[0].C == (1.0,)
    assert _generator().controllers[0].disturbance[0].D == (1.0, -1.0)


@pytest.mark.parametrize(
    ("kw", "word"),
    [
        ({"disturbance_pole": 1.5}, "disturbance_pole"),
        ({"disturbance_pole": math.nan}, "disturbance_pole"),
        ({"disturbance_period": 0}, "disturbance_period"),
        ({"output": "cop"}, "output"),
    ],
)
def test_bad_closed_loop_generator_options_are_named(kw, word):
    with pytest.raises(ProblemDefinitionError, match=word):
        _generator(**kw)


# ---------------------------------------------------------------- the walker's stages
def _meas(com=(0.1, 0.02, 0.5), cop=(0.09, 0.0)):
    return SimpleNamespace(com=np.array(com, dtype=float), cop=np.array(cop, dtype=float))


def test_the_measured_state_of_a_robot_on_its_model_is_the_model_state():
    X = np.array([[0.1, 0.3, 0.5], [0.02, -0.1, 0.2]])
    fb = FeedbackSpec(closed_loop=True)
    Xm, y = st.measured_state(
        _meas(com=(0.1, 0.02, 0.5)),
        np.array([0.29, -0.1]),
        X,
        model_velocity=np.array([0.29, -0.1]),
        zc=ZC,
        g=G,
        options=fb,
    )
    np.testing.assert_allclose(Xm, X)
    Xp, y, err = st.closed_loop_input(X, Xm, y, np.zeros((2, 3)), zc=ZC, g=G, Ts=TS, options=fb)
    np.testing.assert_allclose(Xp, X)
    np.testing.assert_allclose(y, X[:, 0] - ZC / G * X[:, 2])
    np.testing.assert_allclose(err, 0.0)


def test_the_cop_acceleration_and_output_come_from_the_measured_cop():
    X = np.zeros((2, 3))
    fb = FeedbackSpec(closed_loop=True, acceleration="cop", output="cop", velocity="measured")
    Xm, y = st.measured_state(
        _meas(), np.array([0.2, 0.0]), X, model_velocity=np.zeros(2), zc=ZC, g=G, options=fb
    )
    np.testing.assert_allclose(Xm[:, 2], G / ZC * (np.array([0.1, 0.02]) - [0.09, 0.0]))
    np.testing.assert_allclose(Xm[:, 1], [0.2, 0.0])
    np.testing.assert_allclose(y, [0.09, 0.0])
    # no contact (NaN CoP): the model acceleration and the model ZMP
    Xm, y = st.measured_state(
        _meas(cop=(math.nan, math.nan)),
        np.zeros(2),
        X,
        model_velocity=np.zeros(2),
        zc=ZC,
        g=G,
        options=fb,
    )
    assert np.all(np.isfinite(y)) and np.all(Xm[:, 2] == 0.0)


def test_the_state_error_filter_is_the_predictor_of_its_disturbance_model():
    """``C/D = (1 - c q^-1)/(1 - q^-1)``: its k-step predictor is the exponential smoothing
    that :func:`filtered_state` runs (the same number for every k)."""
    fb = FeedbackSpec(closed_loop=True, error_filter=0.05)
    c = 0.05 / (0.05 + TS)
    pred = DisturbanceModel((1.0, -c), (1.0, -1.0)).predictor(5)
    rng = np.random.default_rng(3)
    err = np.zeros((2, 3))
    X = np.zeros((2, 3))
    for _ in range(40):
        n = rng.normal(size=(2, 3))
        Xp, err = st.filtered_state(X, X + n, err, Ts=TS, options=fb)
        pred.update(float(n[0, 0]))
        np.testing.assert_allclose(pred.predict(), err[0, 0], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(Xp, X + err)


@pytest.mark.parametrize(
    ("com", "vel", "word"),
    [
        ((math.nan, 0.0, 0.5), (0.0, 0.0), "meas.com"),
        ((0.0, 0.5), (0.0, 0.0), "meas.com"),
        ((0.0, 0.0, 0.5), (math.inf, 0.0), "velocity"),
        ((0.0, 0.0, 0.5), (0.0, 0.0, 0.0), "velocity"),
    ],
)
def test_the_measured_state_path_names_a_bad_measurement(com, vel, word):
    with pytest.raises(MeasurementError, match=word):
        st.measured_state(
            SimpleNamespace(com=np.array(com), cop=np.zeros(2)),
            np.array(vel),
            np.zeros((2, 3)),
            model_velocity=np.zeros(2),
            zc=ZC,
            g=G,
            options=FeedbackSpec(closed_loop=True),
        )


def test_a_nan_measured_zmp_is_a_named_error():
    g = _generator()
    H = g.horizon
    with pytest.raises(MeasurementError, match="zmp"):
        g.jerk(np.zeros((2, 3)), np.zeros((H + 1, 2)), np.zeros((H + 1, 4)), zmp=[math.nan, 0])


@pytest.mark.parametrize("field", ["state", "output", "velocity", "acceleration", "command"])
def test_closed_loop_choices_are_validated(field):
    with pytest.raises(ProblemDefinitionError, match=f"feedback.{field}"):
        FeedbackSpec(closed_loop=True, **{field: "nonsense"})


def test_closed_loop_options_need_the_closed_loop():
    with pytest.raises(ProblemDefinitionError, match="closed_loop"):
        WalkSpec.from_dict({"feedback": {"output": "cop"}})


# ---------------------------------------------------------------- physics
@pytest.mark.physics
def test_the_closed_loop_walks_a_short_plan_without_falling():
    """The generator on the measured COM state (filtered error, model command) walks four
    steps without a push and ends on the plan (the undisturbed closed loop is stable)."""
    import dataclasses

    from robust_mpc.problems import coman_walk as cw

    sc = cw.DEFAULT
    sc = dataclasses.replace(
        sc,
        gait=dataclasses.replace(sc.gait, n_steps=4),
        push=dataclasses.replace(sc.push, kind="none"),
        feedback=dataclasses.replace(sc.feedback, closed_loop=True),
    )
    log, ctx, wall = cw.run(sc)
    m = cw.metrics(log, ctx, wall)
    assert not m["fallen"], m["fall_reason"]
    assert m["final_position_error_m"] < 0.05
