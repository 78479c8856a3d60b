"""Step adaptation from the DCM / capture point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.walking.step_adaptation import (
    StepLimits,
    adapt_next_footstep,
    divergent_component,
    periodic_dcm_offset,
    predict_dcm,
)

ZC, G = 0.41, 9.81
OMEGA = math.sqrt(G / ZC)
T_STEP = 0.6
STANCE = np.array([0.5, 0.075])  # left stance foot
NEXT = np.array([0.75, -0.075])  # right foot lands next


def _lipm(x0, v0, p, t):
    """Closed-form LIPM: COM position and velocity after t with the ZMP held at p."""
    c, s = math.cosh(OMEGA * t), math.sinh(OMEGA * t)
    return p + (x0 - p) * c + v0 / OMEGA * s, (x0 - p) * OMEGA * s + v0 * c


def _periodic_state(t_in_step):
    """COM state of the periodic LIPM gait, t_in_step after the stance foot touched down."""
    b = periodic_dcm_offset(NEXT - STANCE, step_duration=T_STEP, zc=ZC)
    # at touch-down on the stance foot the DCM sits at stance + b_prev, b_prev = (bx, -by)
    xi0 = STANCE + np.array([b[0], -b[1]])
    xi = predict_dcm(xi0, STANCE, t_in_step, zc=ZC)
    # choose the COM on the orbit through this DCM (any split works for the DCM law);
    # take the velocity of the LIPM started at rest offset
    x = STANCE + 0.5 * (xi - STANCE)
    v = (xi - x) * OMEGA
    return x, v


def test_dcm_prediction_matches_the_lipm_closed_form():
    x0, v0, p = np.array([0.1, -0.02]), np.array([0.4, 0.1]), np.array([0.05, 0.0])
    for t in (0.0, 0.1, 0.37):
        x, v = _lipm(x0, v0, p, t)
        np.testing.assert_allclose(
            divergent_component(x, v, zc=ZC),
            predict_dcm(divergent_component(x0, v0, zc=ZC), p, t, zc=ZC),
            atol=1e-12,
        )


def test_periodic_gait_keeps_the_nominal_footstep():
    for t in (0.0, 0.2, 0.45):
        x, v = _periodic_state(t)
        res = adapt_next_footstep(
            x,
            v,
            stance=STANCE,
            nominal_next=NEXT,
            time_to_touchdown=T_STEP - t,
            zc=ZC,
            step_duration=T_STEP,
        )
        np.testing.assert_allclose(res.footstep, NEXT, atol=1e-12)
        assert not res.clipped
        # and the DCM at touch-down is at the periodic offset from it
        np.testing.assert_allclose(res.dcm_touchdown - NEXT, res.dcm_offset, atol=1e-12)


@pytest.mark.parametrize(
    "direction", [np.array([1.0, 0.0]), np.array([0.0, -1.0]), np.array([0.6, -0.8])]
)
def test_next_footstep_moves_with_the_push_and_grows_with_it(direction):
    x, v = _periodic_state(0.2)
    T = T_STEP - 0.2
    moves = []
    for dv in (0.0, 0.05, 0.1, 0.2):
        res = adapt_next_footstep(
            x,
            v + dv * direction,
            stance=STANCE,
            nominal_next=NEXT,
            time_to_touchdown=T,
            zc=ZC,
            limits=StepLimits(max_step_length=1.0, max_step_width=1.0),
        )
        moves.append(res.footstep - NEXT)
    moves = np.array(moves)
    np.testing.assert_allclose(moves[0], 0.0, atol=1e-12)
    # along the push, by exp(omega T) dv / omega, strictly growing
    along = moves @ direction
    np.testing.assert_allclose(
        along, math.exp(OMEGA * T) / OMEGA * np.array([0.0, 0.05, 0.1, 0.2]), rtol=1e-9, atol=1e-12
    )
    assert np.all(np.diff(along) > 0)
    np.testing.assert_allclose(moves - along[:, None] * direction, 0.0, atol=1e-12)


def test_nominal_dcm_form_equals_the_deviation_law():
    xi_nom = np.array([0.55, 0.06])
    push = np.array([0.03, -0.01])
    x = np.array([0.52, 0.05])
    v = (xi_nom + push - x) * OMEGA
    res = adapt_next_footstep(
        x, v, stance=STANCE, nominal_next=NEXT, time_to_touchdown=0.3, zc=ZC, nominal_dcm=xi_nom
    )
    np.testing.assert_allclose(res.footstep, NEXT + math.exp(OMEGA * 0.3) * push, atol=1e-12)


def test_limits_clip_a_large_push():
    x, v = _periodic_state(0.2)
    lim = StepLimits(max_step_length=0.35, min_step_width=0.1, max_step_width=0.25)
    big = adapt_next_footstep(
        x,
        v + np.array([1.0, 0.0]),
        stance=STANCE,
        nominal_next=NEXT,
        time_to_touchdown=0.4,
        zc=ZC,
        limits=lim,
    )
    assert big.clipped and big.footstep[0] == pytest.approx(STANCE[0] + 0.35)
    assert big.unclipped[0] > big.footstep[0]
    # a push towards the stance foot cannot make the legs cross
    inward = adapt_next_footstep(
        x,
        v + np.array([0.0, 1.0]),
        stance=STANCE,
        nominal_next=NEXT,
        time_to_touchdown=0.4,
        zc=ZC,
        limits=lim,
    )
    assert inward.clipped and STANCE[1] - inward.footstep[1] == pytest.approx(0.1)
    cap = adapt_next_footstep(
        x,
        v + np.array([0.5, 0.0]),
        stance=STANCE,
        nominal_next=NEXT,
        time_to_touchdown=0.4,
        zc=ZC,
        limits=StepLimits(max_step_length=2.0, max_adjustment=0.05),
    )
    assert np.linalg.norm(cap.footstep - NEXT) == pytest.approx(0.05)


def test_turned_stance_frame_limits():
    yaw = math.pi / 2  # walking along +y; the next (right) foot is at +x of the stance
    stance = np.array([0.0, 0.0])
    nominal = np.array([0.15, 0.25])
    res = adapt_next_footstep(
        stance,
        np.array([0.0, 3.0]),
        stance=stance,
        nominal_next=nominal,
        time_to_touchdown=0.4,
        zc=ZC,
        stance_yaw=yaw,
        limits=StepLimits(max_step_length=0.4),
    )
    assert res.clipped and res.footstep[1] == pytest.approx(0.4)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"zc": 0.0}, r"zc must be > 0 m \(got 0.0\)"),
        ({"time_to_touchdown": -0.1}, r"time_to_touchdown must be >= 0 s \(got -0.1\)"),
        ({"com_position": [np.nan, 0.0]}, r"com_position must be finite \(got nan"),
        ({"com_velocity": [0.0]}, r"com_velocity must have shape \(2\)"),
        ({"step_duration": 0.0}, r"step_duration must be > 0 s \(got 0.0\)"),
        ({"nominal_dcm": [0.0, np.inf]}, r"nominal_dcm must be finite"),
        ({"limits": {"max_step_length": 0.3}}, r"limits must be a StepLimits"),
    ],
)
def test_adaptation_validation(kwargs, match):
    args = {
        "com_position": [0.5, 0.0],
        "com_velocity": [0.3, 0.0],
        "stance": STANCE,
        "nominal_next": NEXT,
        "time_to_touchdown": 0.3,
        "zc": ZC,
    } | kwargs
    x, v = args.pop("com_position"), args.pop("com_velocity")
    with pytest.raises(ProblemDefinitionError, match=match):
        adapt_next_footstep(x, v, **args)


def test_limits_validation():
    with pytest.raises(
        ProblemDefinitionError,
        match=r"min_step_length must be <= max_step_length \(got 0.5 and 0.4\)",
    ):
        StepLimits(min_step_length=0.5)
    with pytest.raises(ProblemDefinitionError, match=r"min_step_width must be >= 0 m \(got -0.1\)"):
        StepLimits(min_step_width=-0.1)
    with pytest.raises(ProblemDefinitionError, match=r"max_adjustment must be > 0 m \(got 0.0\)"):
        StepLimits(max_adjustment=0.0)
    with pytest.raises(ProblemDefinitionError, match=r"max_step_length must be finite \(got nan\)"):
        StepLimits(max_step_length=float("nan"))
