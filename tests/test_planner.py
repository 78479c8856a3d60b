"""The footstep planner: commands, schedules and paths within the robot's step limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.walking import planner as P
from robust_mpc.walking.gait import GaitPlan, GaitTiming, Side, footstep_sequence
from robust_mpc.walking.support import SoleGeometry, sole_corners, sole_gap, sole_inner_box

LIMITS = P.FootstepLimits()
TIMING = GaitTiming()
TC = TIMING.step_cycle
VX_MAX, VX_MIN, VY_MAX, WZ_MAX = LIMITS.speed_limits(TC)
#: a foot that would swing too close to the stance lands up to this much further out
WIDEN = P._WIDEN_MAX
#: a step moves along the command's heading (within half a turn of the feet's) and turns
#: about the centre frame: the foot reaches at most this much further forward or backward
TURN_REACH = (0.5 * LIMITS.width + WIDEN) * math.sin(LIMITS.max_turn) + (
    LIMITS.max_forward + LIMITS.max_lateral
) * math.sin(0.5 * LIMITS.max_turn)


def _assert_steps_within_limits(steps, limits=LIMITS):
    """Every step against its stance foot: turn, lateral distance, forward reach, clearance."""
    for j in range(2, len(steps)):
        stance, target = steps[j - 1], steps[j]
        assert stance.side != target.side
        fwd, lat, turn = P.step_geometry(stance, target)
        assert abs(turn) <= limits.max_turn + 1e-9, (j, turn)
        assert lat <= limits.width + limits.max_lateral + 2 * WIDEN + 1e-9, (j, lat)
        assert -limits.max_backward - TURN_REACH - 1e-9 <= fwd, (j, fwd)
        assert fwd <= limits.max_forward + TURN_REACH + 1e-9, (j, fwd)
        gap = sole_gap(
            sole_corners(*stance.pose, limits.sole), sole_corners(*target.pose, limits.sole)
        )
        assert gap >= limits.clearance - 1e-9, (j, gap)


def _assert_swings_clear(plan: GaitPlan, clearance: float):
    """Along every swing the swinging sole keeps ``clearance`` from the stance sole (the
    straight swing between two clear footsteps may pass a little closer than either)."""
    for ph in plan.phases:
        if ph.swing is None:
            continue
        a, b = ph.swing
        stance = plan.footsteps[b - 1]
        col = plan.footsteps[b].side.index
        t = np.linspace(ph.t_start, ph.t_end, 11)
        feet = plan.feet(t)
        for k in range(len(t)):
            x, y, _ = feet.position[k, col]
            swing = sole_corners(x, y, feet.yaw[k, col], plan.sole)
            gap = sole_gap(sole_corners(*stance.pose, plan.sole), swing)
            assert gap >= clearance - 1e-9, (a, b, t[k], gap)


commands = st.tuples(
    st.floats(VX_MIN, VX_MAX),
    st.floats(-VY_MAX, VY_MAX),
    st.floats(-WZ_MAX, WZ_MAX),
)


@settings(
    max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(cmd=commands, n=st.integers(1, 14))
def test_a_command_within_the_limits_gives_steps_within_them_and_its_pose(cmd, n):
    vx, vy, wz = cmd
    steps = P.command_footsteps([[0.0, vx, vy, wz]], n, timing=TIMING, limits=LIMITS)
    assert len(steps) in (n + 3, n + 4)
    _assert_steps_within_limits(steps)
    plan = GaitPlan(steps, timing=TIMING, sole=LIMITS.sole)  # sides alternate
    _assert_swings_clear(plan, 0.5 * LIMITS.clearance)
    # the plan's final stance against the exactly integrated command, within one step
    x, y, th = P.plan_pose(steps)
    xe, ye, the = P.integrate_command([[0.0, vx, vy, wz]], n * TC)
    assert abs(th - the) <= 0.5 * LIMITS.max_turn + 1e-9
    assert math.hypot(x - xe, y - ye) <= LIMITS.max_forward + LIMITS.max_lateral
    # the final stance: feet parallel, width apart
    fwd, lat, turn = P.step_geometry(steps[-2], steps[-1])
    assert (fwd, lat, turn) == pytest.approx((0.0, LIMITS.width, 0.0), abs=1e-9)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(
    rows=st.lists(commands, min_size=1, max_size=4),
    gaps=st.lists(st.floats(0.3, 3.0), min_size=4, max_size=4),
    n=st.integers(1, 16),
)
def test_a_command_schedule_keeps_every_step_within_the_limits(rows, gaps, n):
    times = np.concatenate([[0.0], np.cumsum(gaps)])[: len(rows)]
    schedule = [[float(t), *r] for t, r in zip(times, rows, strict=True)]
    steps = P.command_footsteps(schedule, n, timing=TIMING, limits=LIMITS)
    _assert_steps_within_limits(steps)
    x, y, th = P.plan_pose(steps)
    assert np.all(np.isfinite([x, y, th]))


def test_each_step_takes_the_command_of_its_lift_off_time():
    schedule = [[0.0, 0.3, 0.0, 0.0], [2.0, 0.0, 0.0, 0.0]]
    assert P.command_at(schedule, 1.99) == (0.3, 0.0, 0.0)
    assert P.command_at(schedule, 2.0) == (0.0, 0.0, 0.0)
    steps = P.command_footsteps(schedule, 6, timing=TIMING)
    # lift-offs at 0.65 + 0.6 k: steps 0..2 start before t = 2 s and advance 0.18 m, the
    # others do not; the centre between successive footsteps moves by half of that first
    xs = [0.5 * (steps[j].x + steps[j + 1].x) for j in range(len(steps) - 1)]
    assert np.diff(xs) == pytest.approx([0.09, 0.18, 0.18, 0.09, 0.0, 0.0, 0.0])


def test_a_straight_command_is_the_straight_walk():
    steps = P.command_footsteps([[0.0, 0.25 / TC, 0.0, 0.0]], 8, limits=LIMITS)
    ref = footstep_sequence(8, step_length=0.25, step_width=LIMITS.width)
    assert np.allclose([f.pose for f in steps], [f.pose for f in ref], atol=1e-12)
    assert [f.side for f in steps] == [f.side for f in ref]


def test_turning_in_place_alternates_opening_and_closing_steps():
    wz = math.radians(18.0) / (2 * TC)
    steps = P.command_footsteps([[0.0, 0.0, 0.0, wz]], 10)
    assert steps[2].side is Side.LEFT  # the first step opens towards the turn
    turns = [P.step_geometry(steps[j - 1], steps[j])[2] for j in range(2, len(steps))]
    assert turns == pytest.approx([math.radians(18.0), 0.0] * 5 + [0.0])
    assert P.plan_pose(steps) == pytest.approx((0.0, 0.0, math.pi / 2))
    # to the right: the right foot opens, clockwise
    steps = P.command_footsteps([[0.0, 0.0, 0.0, -wz]], 2)
    assert steps[2].side is Side.RIGHT and steps[2].yaw < 0.0


def test_side_steps_lead_with_the_foot_on_the_side_of_motion():
    for vy, side in ((VY_MAX, Side.LEFT), (-VY_MAX, Side.RIGHT)):
        steps = P.command_footsteps([[0.0, 0.0, vy, 0.0]], 10)
        assert steps[2].side is side
        widths = [P.step_geometry(steps[j - 1], steps[j])[1] for j in range(2, len(steps))]
        assert widths == pytest.approx(
            [LIMITS.width + LIMITS.max_lateral, LIMITS.width] * 5 + [LIMITS.width]
        )
        assert P.plan_pose(steps)[1] == pytest.approx(math.copysign(0.5, vy))


def test_a_full_circle_ends_where_it_started():
    wz = 2 * math.pi / (40 * TC)
    steps = P.command_footsteps([[0.0, wz * 1.0, 0.0, wz]], 40)
    x, y, th = P.plan_pose(steps)
    assert (x, y, th) == pytest.approx((0.0, 0.0, 2 * math.pi), abs=1e-9)
    centres = np.array(
        [[0.5 * (a.x + b.x), 0.5 * (a.y + b.y)] for a, b in zip(steps[:-1], steps[1:], strict=True)]
    )
    radius = np.hypot(centres[:, 0], centres[:, 1] - 1.0)
    assert radius == pytest.approx(1.0, abs=0.03)


# ------------------------------------------------------------------------------- paths
waypoint = st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi))


@settings(max_examples=40, deadline=None, derandomize=True)
@given(wps=st.lists(waypoint, min_size=1, max_size=3))
def test_a_path_reaches_its_last_waypoint_within_the_limits(wps):
    if all(math.hypot(x, y) <= 1.1e-3 and abs(h) <= 1.1e-3 for x, y, h in wps):
        return
    steps = P.path_footsteps(wps, limits=LIMITS)
    _assert_steps_within_limits(steps)
    x, y, th = P.plan_pose(steps)
    assert math.hypot(x - wps[-1][0], y - wps[-1][1]) <= 1e-3
    assert abs((th - wps[-1][2] + math.pi) % (2 * math.pi) - math.pi) <= 1e-3
    _assert_swings_clear(GaitPlan(steps, sole=LIMITS.sole), 0.5 * LIMITS.clearance)


def test_a_path_file_in_toml_or_csv(tmp_path):
    (tmp_path / "p.toml").write_text("waypoints = [[1.0, 0.0, 0.0], [1.0, 1.0, 90]]\n")
    (tmp_path / "p.csv").write_text("# an L\nx, y, heading_deg\n1.0, 0.0, 0.0\n1.0, 1.0, 90\n")
    a, b = P.load_path(tmp_path / "p.toml"), P.load_path(tmp_path / "p.csv")
    assert a.tolist() == b.tolist() == [[1.0, 0.0, 0.0], [1.0, 1.0, 90.0]]
    plan = P.path_plan(np.column_stack([a[:, :2], np.radians(a[:, 2])]))
    assert P.plan_pose(plan.footsteps) == pytest.approx((1.0, 1.0, math.pi / 2), abs=1e-3)


@pytest.mark.parametrize(
    ("name", "text", "match"),
    [
        ("missing.csv", None, "does not exist"),
        ("p.txt", "1, 2, 3\n", r"must be a \.toml or a \.csv file"),
        ("p.toml", "waypoints = [[1, 2]]\n", "waypoint 0 must be 3 numbers"),
        ("p.toml", "points = [[1, 2, 3]]\n", "must hold one key 'waypoints'"),
        ("p.toml", "waypoints = [[1, 2, 3]\n", "is not valid TOML"),
        ("p.csv", "1, 2, 3\n1, a, 3\n", "line 2 must hold three numbers"),
        ("p.csv", "1, 2\n", "waypoint 0 must be 3 numbers"),
        ("p.csv", "# nothing\n", "holds no waypoint"),
    ],
)
def test_a_bad_path_file_is_a_named_error(tmp_path, name, text, match):
    if text is not None:
        (tmp_path / name).write_text(text)
    with pytest.raises(ProblemDefinitionError, match=match):
        P.load_path(tmp_path / name)


# ------------------------------------------------------------------------------- limits
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"max_forward": 0.0}, "max_forward must be"),
        ({"max_backward": -0.1}, "max_backward must be"),
        ({"max_lateral": math.nan}, "max_lateral must be"),
        ({"max_turn": 2.0}, r"max_turn must satisfy 0 < max_turn <= pi/2"),
        ({"width": 0.10}, "width must leave the clearance"),
        ({"clearance": -0.01}, "clearance must be"),
        ({"sole": (0.2, 0.1)}, "sole must be a SoleGeometry"),
    ],
)
def test_bad_limits_are_named_errors(kwargs, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        P.FootstepLimits(**kwargs)


def test_the_limits_of_a_robot_come_from_its_leg_and_sole():
    lim = P.FootstepLimits.for_robot(leg_length=0.4268, sole=SoleGeometry(), width=0.146)
    assert (lim.max_forward, lim.max_backward, lim.max_lateral) == (0.25, 0.14, 0.10)
    assert lim.max_turn == pytest.approx(math.radians(20.0))
    with pytest.raises(ProblemDefinitionError, match="leg_length must be"):
        P.FootstepLimits.for_robot(leg_length=0.0, sole=SoleGeometry(), width=0.146)


@pytest.mark.parametrize(
    ("schedule", "match"),
    [
        ([[0.0, 1.0, 0.0, 0.0]], r"command\[0\] vx must satisfy -0.25 <= vx <= 0.4167"),
        ([[0.0, -0.3, 0.0, 0.0]], r"command\[0\] vx must satisfy"),
        ([[0.0, 0.0, 0.2, 0.0]], r"command\[0\] vy must satisfy \|vy\| <= 0.08333"),
        ([[0.0, 0.0, 0.0, 0.1], [1.0, 0.0, 0.0, -1.0]], r"command\[1\] wz must satisfy"),
        ([[1.0, 0.1, 0.0, 0.0]], "must start at t = 0 s"),
        ([[0.0, 0.1, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]], "times must increase"),
        ([], "at least one command"),
        ([[0.0, 0.1, 0.0]], "command schedule must have shape"),
        ([[0.0, math.nan, 0.0, 0.0]], "command schedule must"),
    ],
)
def test_a_bad_command_is_a_named_error(schedule, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        P.command_footsteps(schedule, 4)


def test_other_bad_planner_inputs_are_named_errors():
    with pytest.raises(ProblemDefinitionError, match="n_steps must be"):
        P.command_footsteps([[0.0, 0.1, 0.0, 0.0]], 0)
    with pytest.raises(ProblemDefinitionError, match="first_swing must be 'left' or 'right'"):
        P.command_footsteps([[0.0, 0.1, 0.0, 0.0]], 2, first_swing="middle")
    with pytest.raises(ProblemDefinitionError, match="start must have shape"):
        P.command_footsteps([[0.0, 0.1, 0.0, 0.0]], 2, start=(0.0, 0.0))
    with pytest.raises(ProblemDefinitionError, match="waypoints must hold at least one"):
        P.path_footsteps(np.zeros((0, 3)))
    with pytest.raises(ProblemDefinitionError, match="waypoints must have shape"):
        P.path_footsteps([[1.0, 2.0]])
    with pytest.raises(ProblemDefinitionError, match="every waypoint is the start pose"):
        P.path_footsteps([[0.0, 0.0, 0.0]])
    with pytest.raises(ProblemDefinitionError, match="is not reached within 400 steps"):
        P.path_footsteps([[200.0, 0.0, 0.0]])
    # limits too tight for the clearance: a tight width with turns is refused, not crossed
    tight = P.FootstepLimits(width=0.11, clearance=0.01, max_turn=math.radians(60.0))
    with pytest.raises(ProblemDefinitionError, match="would swing within 5 mm"):
        P.command_footsteps([[0.0, 0.0, 0.0, tight.max_turn / (2 * TC)]], 4, limits=tight)


# ------------------------------------------------------------------------ turned soles
def test_the_zmp_bounds_of_a_turned_foot_lie_inside_its_sole_and_hold_the_reference():
    steps = P.command_footsteps([[0.0, 0.2, 0.0, 0.2]], 12)
    plan = GaitPlan(steps, sole=LIMITS.sole)
    t = np.arange(0.0, plan.duration, 0.005)
    ref, bnd = plan.zmp_reference(t), plan.zmp_bounds(t)
    assert np.all(ref[:, 0] >= bnd[:, 0] - 1e-12) and np.all(ref[:, 0] <= bnd[:, 1] + 1e-12)
    assert np.all(ref[:, 1] >= bnd[:, 2] - 1e-12) and np.all(ref[:, 1] <= bnd[:, 3] + 1e-12)
    for k in range(0, len(t), 7):
        b = bnd[k]
        corners = np.array([[b[0], b[2]], [b[1], b[2]], [b[1], b[3]], [b[0], b[3]]])
        assert np.all(plan.support_violation(np.full(4, t[k]), corners) <= 1e-9)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(yaw=st.floats(-7.0, 7.0))
def test_the_inner_box_of_a_sole_is_inside_it_and_holds_the_ankle(yaw):
    sole = SoleGeometry()
    b = sole_inner_box(0.4, -0.3, yaw, sole)
    corners = np.array([[b[0], b[2]], [b[1], b[2]], [b[1], b[3]], [b[0], b[3]]])
    from robust_mpc.walking.support import point_in_polygon

    assert point_in_polygon(sole_corners(0.4, -0.3, yaw, sole), corners, tol=1e-9).all()
    assert b[0] + 0.01 < 0.4 < b[1] - 0.01 and b[2] + 0.01 < -0.3 < b[3] - 0.01


def test_the_gap_between_soles():
    sole = SoleGeometry()
    a = sole_corners(0.0, 0.073, 0.0, sole)
    assert sole_gap(a, sole_corners(0.0, -0.073, 0.0, sole)) == pytest.approx(0.046)
    assert sole_gap(a, sole_corners(0.0, 0.0, 0.0, sole)) == pytest.approx(-0.027)
    corner = sole_corners(0.3, 0.3, math.pi / 4, sole)  # a corner-to-corner distance
    assert sole_gap(a, corner) > 0.0
