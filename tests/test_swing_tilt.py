"""The swing sole held in the world frame against the measured base tilt
(:class:`robust_mpc.locomotion.swing.SwingTilt`): the compensation, its ramp, its leak after
the touch-down, the tilt of the measured base against the IK's and the validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.locomotion.posture import small_tilt, tilt_rotation
from robust_mpc.locomotion.swing import SwingTilt, base_tilt_error
from robust_mpc.locomotion.walker import _check_swing_tilt

TS = 0.005


def _pose(x: float, y: float, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _turned_about(T: np.ndarray, d: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``T`` turned by the rotation vector ``(d, 0)`` about the point ``c``: where the real
    robot, tilted by ``d`` about its stance sole, puts a commanded pose."""
    R = tilt_rotation(d)
    out = T.copy()
    out[:3, :3] = R @ T[:3, :3]
    out[:3, 3] = c + R @ (T[:3, 3] - c)
    return out


@pytest.mark.parametrize("d", [(0.0, 0.14), (0.17, 0.0), (0.05, -0.08)])
def test_the_tilted_robot_puts_the_compensated_swing_sole_on_its_target(d):
    """Pitched forward (a hit high on the torso), rolled towards the swing foot's side:
    the command turned back about the stance sole, turned again by the tilt, is the
    plan's pose, position and orientation (flat on the floor)."""
    d = np.array(d)
    comp = SwingTilt(gain=1.0, ramp=0.3, leak=0.2, Ts=TS)
    left, right = _pose(0.0, 0.07), _pose(0.38, -0.07, 0.01)
    _, cmd = comp.apply((left, right), swing_foot=1, progress=0.8, tilt=(d[0], d[1]))
    real = _turned_about(cmd, d, left[:3, 3])
    np.testing.assert_allclose(real, right, atol=1e-12)
    # without the compensation the swing foot of a forward pitch lands low and short
    if d[1] > 0.1:
        bare = _turned_about(right, d, left[:3, 3])
        assert bare[2, 3] < right[2, 3] - 0.04
        assert bare[0, 3] < right[0, 3] - 0.002


def test_the_roll_is_compensated_only_where_it_raises_the_swing_sole():
    """Rolled towards the stance foot (over the outer edge of its sole) the real robot
    lifts its inner swing foot; turning it back would need a longer leg than it has, so
    the roll's part is left out there (the pitch's still acts). Rolled towards the swing
    foot, the foot that would strike the floor early is raised."""
    left, right = _pose(0.0, 0.07), _pose(0.3, -0.07, 0.01)
    for swing, d in ((1, (-0.1, 0.0)), (0, (0.1, 0.0))):  # towards the stance foot
        comp = SwingTilt(gain=1.0, ramp=0.3, leak=0.2, Ts=TS)
        out = comp.apply((left, right), swing_foot=swing, progress=0.8, tilt=d)
        np.testing.assert_array_equal(out[swing], (left, right)[swing])
        both = comp.apply((left, right), swing_foot=swing, progress=0.8, tilt=(d[0], 0.1))
        only_pitch = SwingTilt(gain=(0.0, 1.0), ramp=0.3, leak=0.2, Ts=TS).apply(
            (left, right), swing_foot=swing, progress=0.8, tilt=(d[0], 0.1)
        )
        np.testing.assert_allclose(both[swing], only_pitch[swing], atol=1e-12)
    for swing, d in ((1, (0.1, 0.0)), (0, (-0.1, 0.0))):  # towards the swing foot
        comp = SwingTilt(gain=1.0, ramp=0.3, leak=0.2, Ts=TS)
        out = comp.apply((left, right), swing_foot=swing, progress=0.8, tilt=d)
        assert out[swing][2, 3] > (left, right)[swing][2, 3] + 0.01


def test_the_compensation_comes_in_over_the_ramp_and_leaves_the_stance_foot_alone():
    comp = SwingTilt(gain=1.0, ramp=0.3, leak=0.2, Ts=TS)
    left, right = _pose(0.0, 0.07), _pose(0.3, -0.07, 0.03)
    tilt = (0.0, 0.1)
    z = []
    for u in np.linspace(0.0, 1.0, 41):
        lo, ro = comp.apply((left, right), swing_foot=1, progress=float(u), tilt=tilt)
        np.testing.assert_array_equal(lo, left)  # the stance foot is not moved
        z.append(ro[2, 3])
    z = np.array(z)
    assert z[0] == pytest.approx(right[2, 3], abs=1e-12)  # nothing at the lift-off
    assert np.all(np.diff(z[:13]) >= -1e-12)  # comes in monotonically over the ramp
    assert np.ptp(z[13:]) < 1e-12  # then the whole compensation
    assert z[-1] == pytest.approx(right[2, 3] + 0.3 * math.sin(0.1), abs=2e-3)


def test_after_the_touch_down_the_last_turn_leaks_to_none():
    leak = 0.2
    comp = SwingTilt(gain=1.0, ramp=0.3, leak=leak, Ts=TS)
    left, right = _pose(0.0, 0.07), _pose(0.3, -0.07)
    _, landed = comp.apply((left, right), swing_foot=1, progress=1.0, tilt=(0.0, 0.1))
    off0 = landed[2, 3] - right[2, 3]
    assert off0 > 0.02
    # double support, then the other foot swings: the landed foot keeps its turn, leaking
    _, ro = comp.apply((left, right), swing_foot=None, progress=0.0, tilt=(0.0, 0.0))
    assert ro[2, 3] - right[2, 3] == pytest.approx(off0, rel=0.05)
    n = int(round(1.0 / TS))
    for _ in range(n):
        _, ro = comp.apply((left, right), swing_foot=0, progress=0.5, tilt=(0.0, 0.0))
    assert abs(ro[2, 3] - right[2, 3]) < off0 * 2.0 * math.exp(-1.0 / leak)


def test_a_turn_kept_from_the_last_swing_fades_out_without_a_jump_at_the_lift_off():
    comp = SwingTilt(gain=1.0, ramp=0.3, leak=0.2, Ts=TS)
    left, right = _pose(0.0, 0.07), _pose(0.3, -0.07)
    comp.apply((left, right), swing_foot=1, progress=1.0, tilt=(0.0, 0.1))
    _, before = comp.apply((left, right), swing_foot=None, progress=0.0, tilt=(0.0, 0.0))
    _, first = comp.apply((left, right), swing_foot=1, progress=0.0, tilt=(0.0, 0.0))
    assert abs(first[2, 3] - before[2, 3]) < 1e-3  # the leak of one tick only
    for u in np.linspace(0.0, 0.3, 20):
        _, ro = comp.apply((left, right), swing_foot=1, progress=float(u), tilt=(0.0, 0.0))
    np.testing.assert_allclose(ro, right, atol=1e-12)


def test_gain_zero_is_the_identity():
    comp = SwingTilt(gain=0.0, ramp=0.3, leak=0.2, Ts=TS)
    left, right = _pose(0.0, 0.07), _pose(0.3, -0.07, 0.02)
    lo, ro = comp.apply((left, right), swing_foot=1, progress=0.7, tilt=(0.1, 0.2))
    np.testing.assert_array_equal(lo, left)
    np.testing.assert_array_equal(ro, right)


def test_the_base_tilt_error_is_the_measured_rotation_against_the_ik_base():
    pin = pytest.importorskip("pinocchio")
    ik = tilt_rotation(np.array([0.01, -0.02])) @ pin.utils.rpyToMatrix(0.0, 0.0, 0.7)
    q = np.array(pin.Quaternion(ik).coeffs())  # x, y, z, w
    for a in ([0.05, 0.08], [-0.1, 0.0], [0.0, 0.0]):
        measured = tilt_rotation(np.array(a)) @ ik
        np.testing.assert_allclose(base_tilt_error(measured, q), a, atol=2e-4)
        np.testing.assert_allclose(
            base_tilt_error(measured, q), small_tilt(measured, ik), atol=1e-12
        )
    # a turn about the vertical is no tilt
    turned = pin.utils.rpyToMatrix(0.0, 0.0, 0.3) @ ik
    assert np.abs(base_tilt_error(turned, q)).max() < 1e-12


def test_the_roll_and_the_pitch_have_their_own_gains():
    comp = SwingTilt(gain=(0.0, 1.0), ramp=0.3, leak=0.2, Ts=TS)
    left, right = _pose(0.0, 0.07), _pose(0.3, -0.07)
    _, ro = comp.apply((left, right), swing_foot=1, progress=0.9, tilt=(0.2, 0.1))
    real = _turned_about(ro, np.array([0.0, 0.1]), left[:3, 3])  # the roll is left alone
    np.testing.assert_allclose(real, right, atol=1e-12)


def test_a_tilt_inside_the_dead_band_is_left_alone_and_the_rest_compensated():
    comp = SwingTilt(gain=1.0, ramp=0.3, leak=0.2, Ts=TS, deadband=0.035)
    left, right = _pose(0.0, 0.07), _pose(0.3, -0.07)
    _, ro = comp.apply((left, right), swing_foot=1, progress=0.9, tilt=(0.02, -0.03))
    np.testing.assert_array_equal(ro, right)
    _, ro = comp.apply((left, right), swing_foot=1, progress=0.9, tilt=(0.0, 0.135))
    real = _turned_about(ro, np.array([0.0, 0.1]), left[:3, 3])  # 0.135 - 0.035
    np.testing.assert_allclose(real, right, atol=1e-12)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ((1.5, 1.0, 0.0, 0.3, 0.2), "roll_gain must be in"),
        ((0.0, -0.1, 0.0, 0.3, 0.2), "pitch_gain must be in"),
        ((0.0, 1.0, -0.01, 0.3, 0.2), "deadband must be"),
        ((0.0, 1.0, math.nan, 0.3, 0.2), "deadband must be"),
        ((0.0, 1.0, 0.0, 0.0, 0.2), "ramp must be in"),
        ((0.0, 1.0, 0.0, 1.2, 0.2), "ramp must be in"),
        ((0.0, 1.0, 0.0, 0.3, -1.0), "leak must be"),
        ((0.0, 1.0, 0.0, 0.3, math.inf), "leak must be"),
        ((1.0, 0.3, 0.2, 0.1), "five numbers"),
        ("abcde", "five numbers"),
        (None, "five numbers"),
    ],
)
def test_the_walker_refuses_bad_swing_tilt_options(options, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        _check_swing_tilt(options)


@pytest.mark.physics
def test_the_default_walk_survives_a_hit_from_behind_that_pitches_it_forward():
    """9.5 N s from behind at the middle of the torso (the paper's ball at 19 m/s) pitches
    COMAN forward by several degrees; with the swing foot held in the world frame the
    default walk walks on and its base stays within 10 degrees of upright (without the
    compensation this walk falls at 7.2 s, docs/stabiliser.md)."""
    from robust_mpc.problems import coman_walk
    from robust_mpc.walking.spec import WalkSpec

    sc = WalkSpec().with_values({"push.speed": 19.0})
    assert sc.ik.swing_pitch_gain == 1.0
    log, ctx, wall = coman_walk.run(sc)
    m = coman_walk.metrics(log, ctx, wall)
    assert m["push"]["hit_momentum"][0] == pytest.approx(9.5, rel=0.02)
    assert not m["fallen"], (m["fall_time"], m["fall_reason"])
    assert m["base_tilt_max_deg"] < 10.0
    assert m["steps_walked"] >= ctx.spec.gait.n_steps


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"gain": 1.5}, "gain must be in"),
        ({"gain": (0.0, -1.0)}, "pitch_gain must be in"),
        ({"ramp": 0.0}, "ramp must be in"),
        ({"leak": -0.1}, "leak must be"),
        ({"deadband": -0.01}, "deadband must be"),
        ({"Ts": 0.0}, "Ts must be"),
    ],
)
def test_swing_tilt_refuses_bad_arguments_at_construction(kw, match):
    args = {"gain": 1.0, "ramp": 0.3, "leak": 0.2, "Ts": TS, "deadband": 0.0, **kw}
    with pytest.raises(ProblemDefinitionError, match=match):
        SwingTilt(**args)
