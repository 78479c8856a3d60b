"""Base tilt feedback (robust_mpc/locomotion/posture.py): the signs, deadband, rate filter
and saturation of the hip strategy, the sole strategy, and its spec section."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.locomotion.posture import PostureFeedback, small_tilt, tilt_rotation
from robust_mpc.walking.spec import PostureSpec, WalkSpec

TS = 0.005


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_tilt_rotation_and_small_tilt_are_inverse_for_small_angles():
    w = np.array([0.03, -0.02])
    R = tilt_rotation(w)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(small_tilt(R, np.eye(3)), w, rtol=1e-3)
    np.testing.assert_allclose(tilt_rotation(np.zeros(2)), np.eye(3))


def test_a_rolling_base_turns_the_torso_against_its_rate_beyond_the_deadband_only():
    spec = PostureSpec(enabled=True, rate_gain=0.1, tilt_gain=-0.3, deadband=0.02)
    fb = PostureFeedback(spec, Ts=TS)
    R0 = _rz(0.4) @ _rx(0.01)  # the reference: any heading, a small lean at the start
    out = fb.update(R0)
    assert np.all(out.torso == 0.0)
    # rolling about the heading-free world x axis at 0.5 rad/s
    angles, torso = [], []
    for k in range(1, 61):
        a = 0.5 * k * TS
        out = fb.update(_rx(a) @ R0)  # the tilt is measured from the reference, any yaw
        angles.append(a)
        torso.append(out.torso.copy())
    torso = np.array(torso)
    inside = np.array(angles) < spec.deadband
    assert np.all(torso[inside] == 0.0)  # within the deadband: nothing
    assert abs(out.tilt[0] - (angles[-1] - spec.deadband)) < 2e-3
    assert out.rate[0] == pytest.approx(0.5, rel=0.05)  # filtered rate settled
    assert abs(out.tilt[1]) < 1e-9 and abs(out.torso[1]) < 1e-9  # a roll only
    expected = -(spec.tilt_gain * out.tilt[0] + spec.rate_gain * out.rate[0])
    assert out.torso[0] == pytest.approx(expected)
    assert out.torso[0] < 0.0  # against the rate (its gain dominates here)


def test_the_torso_turn_saturates_and_the_soles_are_left_alone_without_their_gain():
    spec = PostureSpec(enabled=True, tilt_gain=2.0, max_angle=0.05)
    fb = PostureFeedback(spec, Ts=TS)
    fb.update(np.eye(3))
    out = fb.update(_rx(0.2), soles=(_rx(0.2), _rx(0.2)), contact=np.array([True, True]))
    assert out.torso[0] == pytest.approx(-0.05)
    assert np.all(out.soles == 0.0)


def test_a_sole_rolled_on_its_edge_is_turned_back_towards_flat_in_contact_only():
    spec = PostureSpec(enabled=True, sole_gain=20.0, sole_leak=0.5)
    fb = PostureFeedback(spec, Ts=TS)
    soles = (_rx(0.05), _rx(0.05))
    for _ in range(20):
        out = fb.update(np.eye(3), soles=soles, contact=np.array([True, False]))
    assert out.soles[0, 0] < 0.0 and abs(out.soles[0, 1]) < 1e-9  # against the roll
    assert np.all(out.soles[1] == 0.0)  # the swing foot: nothing
    # on the ground found (a slope) the sole's tilt from it is what counts
    fb2 = PostureFeedback(spec, Ts=TS)
    out = fb2.update(
        np.eye(3),
        soles=(_rx(0.05), _rx(0.05)),
        contact=np.array([True, True]),
        ground=np.array([[0.05, 0.0], [0.05, 0.0]]),
    )
    np.testing.assert_allclose(out.soles, 0.0, atol=1e-4)


def test_the_posture_section_is_validated_and_on_by_default_with_the_rate_feedback_only():
    from robust_mpc.robots.profiles import profile
    from robust_mpc.walking.spec import resolve_defaults

    p = WalkSpec().posture
    assert p.enabled and p.rate_gain > 0.0 and p.tilt_gain == 0.0 and p.sole_gain == 0.0
    # COMAN's default; the TALOS and G1 profiles turn it off, unless the user sets it
    for robot in ("talos", "g1"):
        spec = WalkSpec().with_values({"plant.robot": robot})
        assert not resolve_defaults(spec, profile(robot).spec).posture.enabled
        spec = WalkSpec().with_values({"plant.robot": robot, "posture.enabled": True})
        assert resolve_defaults(spec, profile(robot).spec).posture.enabled
    with pytest.raises(ProblemDefinitionError, match="rate_gain"):
        PostureSpec(rate_gain=3.0)
    with pytest.raises(ProblemDefinitionError, match="max_angle"):
        PostureSpec(max_angle=0.0)
    spec = WalkSpec().with_values({"posture.enabled": True, "posture.rate_gain": 0.1})
    assert spec.posture.rate_gain == 0.1
    with pytest.raises(ProblemDefinitionError, match="posture.enabled"):
        WalkSpec().with_values({"posture.enabled": False, "posture.rate_gain": 0.1})


@pytest.mark.physics
def test_the_rate_feedback_saves_a_side_push_in_early_single_support():
    """An 8-step walk, the paper's projectile (0.5 kg at 11 m/s) from the right (90 deg) at
    20 % of the middle single support: without the base tilt feedback the robot rolls over
    the edge of its stance sole and falls; with it (`posture.enabled`) it walks on (the 90 deg,
    early-single cell of ``problems/scenarios/paper_push_grid.toml`` on the default walk
    likewise)."""
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    values = {"gait.n_steps": 8, "push.direction_deg": 90.0, "push.phase": "early-single"}
    outcome = {}
    for enabled in (False, True):
        log, _, _ = cw.run(cw.DEFAULT.with_values({**values, "posture.enabled": enabled}))
        outcome[enabled] = (log.fallen, log.fall_time, log.push.get("hit_t"))
    fallen, t_fall, t_hit = outcome[False]
    assert fallen and t_fall > t_hit, f"without the posture feedback: {outcome}"
    assert not outcome[True][0], f"with the posture feedback it falls: {outcome}"
