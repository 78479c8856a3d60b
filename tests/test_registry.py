"""Robot registry: COMAN and the example-robot-data humanoids, with clear errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robust_mpc.exceptions import ProblemDefinitionError, RobotDescriptionError
from robust_mpc.robots import available, load
from robust_mpc.robots.registry import load_urdf, measure_footprint


@pytest.fixture(scope="module", params=["coman", "talos", "icub", "g1"])
def robot(request):
    return load(request.param)


def test_registry_lists_coman_and_the_example_robot_data_humanoids():
    assert {"coman", "talos", "talos_full", "icub", "g1"} <= set(available())


def test_each_robot_has_a_free_flyer_soles_on_the_ground_and_a_foot_size(robot):
    model = robot.model
    assert model.joints[1].shortname() == "JointModelFreeFlyer"
    assert [model.joints[j].shortname() for j in range(2, model.njoints)].count(
        "JointModelFreeFlyer"
    ) == 0
    assert robot.q_nominal.shape == (model.nq,)
    assert not robot.q_nominal.flags.writeable
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.q_nominal)
    left = data.oMf[model.getFrameId(robot.left_sole)].translation
    right = data.oMf[model.getFrameId(robot.right_sole)].translation
    assert 0.5 * (left + right) == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    assert abs(left[2] - right[2]) < 1e-3
    assert left[1] - right[1] > 0.05  # left is +y
    assert model.existFrame(robot.torso)
    com = pin.centerOfMass(model, data, robot.q_nominal)
    assert 0.3 < com[2] < 1.2
    assert 0.05 < robot.foot_width < 0.2 and 0.05 < robot.foot_length < 0.3


def test_foot_size_matches_the_collision_geometry(robot):
    lo, hi = measure_footprint(robot, "left")
    length, width = hi - lo
    centre = 0.5 * (lo + hi)
    assert length == pytest.approx(robot.foot_length, abs=0.01)
    assert width == pytest.approx(robot.foot_width, abs=0.01)
    assert centre == pytest.approx(robot.foot_center, abs=0.01)


def test_masses_of_the_registry(robot):
    expected = {"coman": 28.893, "talos": 90.27, "icub": 28.35, "g1": 33.34}[robot.name]
    assert robot.mass == pytest.approx(expected, rel=0.01)


def test_coman_options_reach_the_model():
    from robust_mpc.robots.coman import COMAN, variant

    r = load("coman", com_height=0.45, params=variant(COMAN, mass_scale={"Waist": 2.0}))
    data = r.model.createData()
    assert pin.centerOfMass(r.model, data, r.q_nominal)[2] == pytest.approx(0.45, abs=1e-6)
    assert r.mass == pytest.approx(28.893 + 1.8008695, abs=1e-3)
    assert r.info["knee"] > 0.5


def test_unknown_robot_name_is_refused():
    with pytest.raises(RobotDescriptionError, match=r"robot name must be one of \['coman'"):
        load("asimo")


def test_bad_options_are_refused():
    with pytest.raises(ProblemDefinitionError, match="options of 'coman' are"):
        load("coman", height=0.4)
    with pytest.raises(ProblemDefinitionError, match="robot 'talos' takes no options"):
        load("talos", com_height=0.4)
    with pytest.raises(ProblemDefinitionError, match="com_height must be within"):
        load("coman", com_height=0.2)


def test_missing_and_broken_urdf_files_are_refused(tmp_path):
    with pytest.raises(RobotDescriptionError, match="URDF file must exist"):
        load_urdf(tmp_path / "nope.urdf")
    text = tmp_path / "text.urdf"
    text.write_text("hello")
    with pytest.raises(RobotDescriptionError, match=r"must contain a <robot> element"):
        load_urdf(text)
    broken = tmp_path / "broken.urdf"
    broken.write_text(
        '<robot name="x"><link name="a"/><joint name="j" type="revolute">'
        '<parent link="a"/><child link="missing"/></joint></robot>'
    )
    with pytest.raises(RobotDescriptionError, match="is not valid"):
        load_urdf(broken)
    binary = tmp_path / "binary.urdf"
    binary.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(RobotDescriptionError, match="cannot be read|must contain"):
        load_urdf(binary)


def test_generated_coman_urdf_loads_through_load_urdf(tmp_path):
    from robust_mpc.robots.coman import write_urdf

    model, visual, _ = load_urdf(write_urdf(tmp_path / "coman.urdf"))
    assert (model.nq, model.nv) == (30, 29)
    assert pin.computeTotalMass(model) == pytest.approx(28.893, rel=1e-4)
    assert len(visual.geometryObjects) > 30
    assert np.isfinite(pin.computeTotalMass(model))


def test_a_robot_without_its_sole_frames_is_refused(monkeypatch):
    import dataclasses

    from robust_mpc.robots import registry

    entry = dataclasses.replace(registry._ERD["talos"], left_sole="left_sole_frame")
    monkeypatch.setitem(registry._ERD, "talos", entry)
    with pytest.raises(RobotDescriptionError) as err:
        load("talos")
    assert str(err.value) == (
        "talos: frame 'left_sole_frame' is missing from talos_data/robots/talos_reduced.urdf"
    )


def test_every_sole_is_longer_than_wide_along_the_sole_frame(robot):
    # iCub's foot mesh is a Y_UP Collada file: turned z up, its long side is along x
    assert robot.foot_length > 1.5 * robot.foot_width
    lo, hi = measure_footprint(robot, "right")
    assert hi[0] - lo[0] == pytest.approx(robot.foot_length, abs=0.01)
