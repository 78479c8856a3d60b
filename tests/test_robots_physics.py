"""TALOS and G1 in MuJoCo: their models, walk defaults, clear errors and short walks."""

from __future__ import annotations

import numpy as np
import pytest

from robust_mpc.exceptions import ProblemDefinitionError, RobotDescriptionError
from robust_mpc.robots import load
from robust_mpc.robots.physics import physics_model, walking_robot
from robust_mpc.robots.profiles import COMAN_MASS, profile, walkable
from robust_mpc.walking.spec import ROBOTS, WalkSpec, resolve_defaults

#: the ``robust-mpc`` command in a subprocess
CLI = "import sys; from robust_mpc.cli import main; sys.exit(main(sys.argv[1:]))"


def test_the_walkable_robots_are_the_plant_choices():
    assert walkable() == ROBOTS == ("coman", "talos", "g1")
    with pytest.raises(ProblemDefinitionError, match=r"plant.robot must be one of"):
        WalkSpec().with_values({"plant.robot": "icub"})


def test_a_robot_without_a_physics_model_is_a_one_line_error():
    with pytest.raises(RobotDescriptionError) as err:
        profile("icub")
    msg = str(err.value)
    assert "\n" not in msg
    assert msg == (
        "robot 'icub' has no physics model: the robots that walk in physics are coman, talos, g1"
    )


def test_robot_defaults_fill_the_fields_the_user_left():
    talos = profile("talos").spec
    sc = resolve_defaults(WalkSpec().with_values({"plant.robot": "talos"}), talos)
    assert sc.gait.step_length == talos["gait.step_length"] == 0.20
    assert sc.plant.com_height == sc.generator.model_zc == talos["plant.com_height"]
    assert sc.gait.n_steps == 10
    # a field set explicitly keeps its value, even the COMAN default
    user = WalkSpec().with_values({"plant.robot": "talos", "gait.step_length": 0.25})
    assert resolve_defaults(user, talos).gait.step_length == 0.25
    from_toml = WalkSpec.from_dict({"plant": {"robot": "g1"}, "gait": {"step_cycle": 0.6}})
    assert "gait.step_cycle" in from_toml.explicit
    # push fields the push kind does not use are left alone
    none = WalkSpec().with_values({"plant.robot": "talos", "push.kind": "none"})
    assert resolve_defaults(none, talos).push.mass == 0.5
    with pytest.raises(ProblemDefinitionError, match="'gait.stride' is not a walk spec field"):
        resolve_defaults(WalkSpec(), {"gait.stride": 0.3})


def test_pushes_give_every_robot_the_papers_com_velocity_change():
    dv = 0.5 * 11.0 / COMAN_MASS
    for name in ("talos", "g1"):
        spec, mass = profile(name).spec, load(name).mass
        assert spec["push.mass"] * 11.0 / mass == pytest.approx(dv, rel=0.01)
        assert spec["push.impulse"] / mass == pytest.approx(dv, rel=0.01)


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_the_mujoco_model_has_sole_boxes_servos_and_the_robots_mass(name):
    import mujoco

    robot = load(name)
    pm = physics_model(robot)
    assert pm.robot_mass == pytest.approx(robot.mass, rel=1e-3)
    m = pm.model
    assert m.jnt_type[m.body_jntadr[pm.base_body]] == mujoco.mjtJoint.mjJNT_FREE
    assert len(pm.joint_names) == robot.model.nv - 6
    for body, sole in zip(pm.foot_bodies, robot.sole_frames, strict=True):
        geoms = [g for g in pm.foot_geoms if m.geom_bodyid[g] == body]
        assert len(geoms) == 1 and mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body) == sole
        half = m.geom_size[geoms[0]]
        assert 2 * half[:2] == pytest.approx([robot.foot_length, robot.foot_width])
    assert len(pm.robot_geoms) > 10  # the other links' boxes, for the fall test
    assert np.all(pm.kp > 0) and np.all(pm.kd > 0)
    assert "mesh" not in pm.xml


def test_the_standing_posture_bends_the_knees_to_the_com_height():
    import pinocchio as pin

    robot = walking_robot("talos", com_height=0.80)
    com = pin.centerOfMass(robot.model, robot.model.createData(), robot.q_nominal)
    assert com[2] == pytest.approx(0.80, abs=1e-6)
    assert robot.info["knee"] > load("talos").q_nominal[10]
    with pytest.raises(ProblemDefinitionError, match=r"plant.com_height must be within \["):
        walking_robot("g1", com_height=1.5)


def _walk(name: str, values: dict):
    from robust_mpc.problems import coman_walk

    sc = WalkSpec().with_values({"plant.robot": name, "push.kind": "none", **values})
    log, ctx, wall = coman_walk.run(sc)
    return coman_walk.metrics(log, ctx, wall), ctx


#: two steps, then 1.5 s standing (the plan lasts about 3 s). G1's default 30 % double
#: support (chosen for the pushes of the 10-step walk) tips the 2-step walk over 0.15 s
#: after its end; the episode uses 25 %, with which G1 stands (docs/walking_physics.md).
_TWO_STEPS = {
    "talos": {"gait.n_steps": 2, "plant.duration": 4.5},
    "g1": {"gait.n_steps": 2, "plant.duration": 4.5, "gait.double_support_fraction": 0.25},
}


@pytest.mark.physics
@pytest.mark.parametrize("name", ["talos", "g1"])
def test_two_steps_and_standing_without_falling(name):
    m, ctx = _walk(name, _TWO_STEPS[name])
    print(f"\n{name}: {m['steps_walked']} steps, tilt max {m['base_tilt_max_deg']:.1f} deg")
    assert ctx.spec.gait.step_length == profile(name).spec["gait.step_length"]
    assert ctx.spec.plant.com_height == profile(name).spec["plant.com_height"]
    assert not m["fallen"]
    assert m["simulated_s"] == pytest.approx(4.5)
    assert m["steps_walked"] >= 2
    assert m["base_tilt_max_deg"] < 10.0


@pytest.mark.physics
@pytest.mark.parametrize("name", ["talos", "g1"])
def test_the_robots_default_walk_without_a_push_does_not_fall(name):
    """The robot's whole default walk (its profile's 10 steps) on the default controller
    (state estimate, stepping strategy, stabiliser) stands up to its end."""
    m, ctx = _walk(name, {})
    assert ctx.spec.gait.n_steps == profile(name).spec["gait.n_steps"]
    assert not m["fallen"], m["fall_reason"]
    assert m["steps_walked"] >= ctx.spec.gait.n_steps


def test_walk_refuses_a_robot_without_physics_in_one_line(tmp_path):
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", CLI, "walk", "--robot", "icub", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert lines == [
        "robust-mpc: error: plant.robot must be one of 'coman', 'talos', 'g1' (got 'icub')"
    ]
    assert "Traceback" not in out.stderr


def test_print_spec_shows_the_robots_defaults_under_the_users_flags(tmp_path):
    import subprocess
    import sys

    out = subprocess.run(
        [
            sys.executable,
            "-c",
            CLI,
            "walk",
            "--robot",
            "g1",
            "--gait.step_cycle",
            "0.7",
            "--print-spec",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert "step_cycle = 0.7\n" in out.stdout and "step_width = 0.18\n" in out.stdout
    assert 'robot = "g1"' in out.stdout and "com_height = 0.66\n" in out.stdout
