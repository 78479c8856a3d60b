"""Steering the walk: gait.command / gait.path in the spec and on the command line, turned
feet through the stages, and a short turn in place in physics."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.walking import spec as ws


# ------------------------------------------------------------------------------- spec
@pytest.mark.parametrize(
    ("values", "match"),
    [
        (
            {"command": ((0.0, 0.1, 0.0, 0.0),), "path": ((1.0, 0.0, 0.0),)},
            "gait.command and gait.path exclude each other",
        ),
        (
            {"command": ((0.0, 0.1, 0.0, 0.0),), "step_length": 0.3},
            "gait.step_length acts only without gait.command",
        ),
        (
            {"path": ((1.0, 0.0, 0.0),), "step_length": 0.3},
            "gait.step_length acts only without gait.path",
        ),
        ({"path": ((1.0, 0.0, 0.0),), "n_steps": 4}, "gait.n_steps acts only without gait.path"),
        ({"command": ((0.5, 0.1, 0.0, 0.0),)}, r"gait.command must start at t = 0 s"),
        (
            {"command": ((0.0, 0.1, 0.0, 0.0), (2.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))},
            r"gait.command times must increase \(got t=1.0 after t=2.0 in row 2\)",
        ),
        ({"command": ((0.0, 0.1, 0.0),)}, "gait.command must be a list of rows of 4"),
        ({"path": [[1.0, "a", 0.0]]}, r"gait.path must be rows of finite numbers"),
        ({"command": "0 0.1 0 0"}, "gait.command must be a list of rows of 4"),
    ],
)
def test_bad_steering_fields_are_named_errors(values, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        ws.GaitSpec(**values)


def test_a_steered_spec_goes_through_toml_and_json(tmp_path):
    spec = ws.WalkSpec().with_values(
        {"gait.command": [[0, 0.2, 0, 0], [3, 0, 0, 0.2]], "gait.n_steps": 12}
    )
    assert spec.gait.command == ((0.0, 0.2, 0.0, 0.0), (3.0, 0.0, 0.0, 0.2))
    path = tmp_path / "walk.toml"
    path.write_text(spec.to_toml())
    assert ws.WalkSpec.from_toml(path) == spec
    assert ws.WalkSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    path_spec = ws.WalkSpec().with_values({"gait.path": [[1.0, 0.0, 0.0], [1.0, 1.0, 90.0]]})
    path.write_text(path_spec.to_toml())
    assert ws.WalkSpec.from_toml(path) == path_spec


def _walk(argv, capsys):
    from robust_mpc.cli import main

    rc = main(["walk", *argv])
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


def test_the_command_and_path_flags_fill_the_spec(tmp_path, capsys):
    from robust_mpc.cli import main

    assert main(["walk", "--command", "0", "0", "0.2", "--print-spec"]) == 0
    out = capsys.readouterr().out
    assert "command = [[0.0, 0.0, 0.0, 0.2]]" in out
    f = tmp_path / "l.csv"
    f.write_text("x, y, heading_deg\n1, 0, 0\n1, 1, 90\n")
    assert main(["walk", "--path", str(f), "--print-spec"]) == 0
    assert "path = [[1.0, 0.0, 0.0], [1.0, 1.0, 90.0]]" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--command", "1", "0", "0"], "gait.command[0] vx must satisfy"),
        (["--command", "0", "0.5", "0"], "gait.command[0] vy must satisfy |vy| <="),
        (["--command", "0", "0", "3"], "gait.command[0] wz must satisfy |wz| <="),
        (
            ["--command", "0", "0", "0", "--gait.command", "0", "0", "0", "0"],
            "--command and --gait.command exclude each other",
        ),
        (["--path", "no-such-path.csv"], "path file 'no-such-path.csv' does not exist"),
        (["--command", "0", "0", "0.1", "--gait.step_length", "0.3"], "acts only without"),
    ],
)
def test_a_bad_steering_flag_is_one_error_line(tmp_path, capsys, argv, needle):
    pytest.importorskip("pinocchio")
    rc, err = _walk([*argv, "--out", str(tmp_path / "o"), "--no-html"], capsys)
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("robust-mpc: error: "), err
    assert needle in err[0], err


# ------------------------------------------------------------------ turned feet, stages
def test_the_dead_band_and_the_lateral_switch_act_in_the_stance_frame():
    from robust_mpc.locomotion import stages as st

    v = np.array([0.0, 0.05])
    # a stance turned by 90 deg: world y is its forward axis
    assert st.soft_deadband(v, 0.02, yaw=math.pi / 2) == pytest.approx([0.0, 0.03])
    assert st.soft_deadband(v, 0.02) == pytest.approx([0.0, 0.03])
    v = np.array([0.04, 0.03])
    got = st.soft_deadband(v, 0.01, yaw=math.pi / 4)
    c = math.sqrt(0.5)
    local = np.array([c * 0.07, c * -0.01])
    local = np.sign(local) * np.maximum(np.abs(local) - 0.01, 0.0)
    assert got == pytest.approx([c * local[0] - c * local[1], c * local[0] + c * local[1]])


def test_adaptation_without_lateral_moves_along_the_turned_stance_foot_only():
    from robust_mpc.locomotion import stages as st
    from robust_mpc.walking import planner as P
    from robust_mpc.walking.gait import GaitPlan

    steps = P.command_footsteps([[0.0, 0.0, 0.0, 0.25]], 6)
    steps = P.command_footsteps([[0.0, 0.2, 0.0, 0.0]], 4, start=P.plan_pose(steps))
    plan = GaitPlan(steps)
    j = 4
    yaw = plan.footsteps[j - 1].yaw
    opts = ws.AdaptationSpec(lateral=False, deadband=0.0, max_rate=1.0, freeze_time=0.0)
    new = st.adapt_step(
        plan,
        plan,
        j,
        np.array([0.01, 0.01]),
        time_left=0.2,
        omega=4.4,
        zc=0.5,
        footsteps_nominal=plan.footstep_array,
        options=opts,
    )
    d = np.array(new.footsteps[j].pose[:2]) - np.array(plan.footsteps[j].pose[:2])
    assert np.linalg.norm(d) > 1e-3
    lateral = -math.sin(yaw) * d[0] + math.cos(yaw) * d[1]
    assert lateral == pytest.approx(0.0, abs=1e-12)


def test_the_swing_foot_turns_smoothly_from_its_lift_off_to_its_target_yaw():
    from robust_mpc.walking import planner as P

    plan = P.command_plan([[0.0, 0.0, 0.0, 0.25]], 4)
    ph = plan.swing_phase(2)
    col = plan.footsteps[2].side.index
    t = np.linspace(ph.t_start, ph.t_end, 201)
    yaw = plan.feet(t).yaw[:, col]
    assert yaw[0] == pytest.approx(plan.footsteps[0].yaw)
    assert yaw[-1] == pytest.approx(plan.footsteps[2].yaw)
    assert np.all(np.diff(yaw) >= -1e-12)  # monotonic
    rate = np.diff(yaw) / np.diff(t)
    assert abs(rate[0]) < 0.02 * rate.max() and abs(rate[-1]) < 0.02 * rate.max()


def test_the_default_walk_keeps_its_straight_plan():
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw
    from robust_mpc.walking.gait import walking_plan

    ctx = cw.build(cw.DEFAULT)
    ref = walking_plan(16, step_length=0.25, step_width=2 * abs(ctx.plan.footsteps[0].y))
    assert np.allclose(ctx.plan.footstep_array, ref.footstep_array, atol=1e-12)
    assert len(ctx.walker.heading_tasks) == 1  # the pelvis orientation task follows the feet


# ------------------------------------------------------------------------------ physics
@pytest.fixture(scope="module")
def turn_walk():
    """COMAN turning in place by 36 deg in 4 steps, in MuJoCo: (log, context, wall time)."""
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    wz = math.radians(18.0) / (2 * 0.6)  # 18 deg per opening step
    spec = cw.DEFAULT.with_values(
        {"gait.command": [[0.0, 0.0, 0.0, wz]], "gait.n_steps": 4, "push.kind": "none"}
    )
    return cw.run(spec)


@pytest.mark.physics
def test_coman_turns_in_place_without_falling(turn_walk):
    from robust_mpc.problems import coman_walk as cw

    log, ctx, wall = turn_walk
    m = cw.metrics(log, ctx, wall)
    assert m["fallen"] is False and m["steps_walked"] == 5
    assert m["commanded_final_heading_deg"] == pytest.approx(36.0, abs=1e-6)
    assert abs(m["final_heading_error_deg"]) < 5.0
    assert m["final_position_error_m"] < 0.05
    assert m["turning_rate_commanded_deg_s"] == pytest.approx(36.0 / (4 * 0.6 - 0.15), rel=0.2)
    assert abs(m["turning_rate_deg_s"] - m["turning_rate_commanded_deg_s"]) < 3.0
    assert len(m["footstep_errors_robot_frame"]) == 5
    assert m["footstep_error_yaw_max_deg"] < 5.0
    # the pelvis turned with the feet
    w, x, y, z = log.base_pose[-1, 3:]
    pelvis_yaw = math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    assert pelvis_yaw == pytest.approx(36.0, abs=5.0)


@pytest.mark.physics
@pytest.mark.browser
def test_the_replay_of_the_turn_keeps_the_robot_in_frame(turn_walk, chromium_path, tmp_path):
    """The HTML replay of the physics turn, as `robust-mpc walk` writes it: the robot is
    drawn in the middle of the picture, head and feet inside, at the start and the end."""
    from test_replay import H, W, changed, screenshot

    from robust_mpc.commands.walk import motion_from_log
    from robust_mpc.viz.replay import export_html

    log, ctx, _ = turn_walk
    motion = motion_from_log(log, ctx)
    page = export_html(motion, ctx.robot.model, ctx.robot.visual_model, tmp_path / "turn.html")
    for label, t in (("start", 0.05), ("end", float(motion.times[-1]) - 0.05)):
        a = screenshot(chromium_path, page, f"t={t}&controls=0", tmp_path / f"{label}.png")
        bg = screenshot(chromium_path, page, f"t={t}&controls=0&robot=0", tmp_path / "bg.png")
        px = changed(a, bg)
        ys, xs = np.nonzero(px)
        assert px.sum() > 0.02 * W * H, label  # drawn, not tiny
        assert W * 0.3 < xs.mean() < W * 0.7 and H * 0.2 < ys.mean() < H * 0.8, label
        assert ys.min() > 0 and ys.max() < H - 1, label  # head and feet in the picture


def test_a_robot_table_leaves_the_fields_a_command_replaces():
    """TALOS's table sets gait.step_length and gait.n_steps; with a walking command the
    step length is the command's, with a path also the number of steps."""
    from robust_mpc.robots.profiles import profile
    from robust_mpc.walking.spec import WalkSpec, resolve_defaults

    table = profile("talos").spec
    turned = resolve_defaults(
        WalkSpec.from_dict({"plant": {"robot": "talos"}, "gait": {"command": [[0, 0, 0, 0.2]]}}),
        table,
    )
    assert turned.gait.step_length == WalkSpec().gait.step_length
    assert turned.gait.n_steps == table["gait.n_steps"]
    pathed = resolve_defaults(
        WalkSpec.from_dict({"plant": {"robot": "talos"}, "gait": {"path": [[1.0, 0.0, 0.0]]}}),
        table,
    )
    assert pathed.gait.n_steps == WalkSpec().gait.n_steps
    assert pathed.plant.com_height == table["plant.com_height"]
