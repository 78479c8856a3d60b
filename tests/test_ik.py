"""Whole-body IK: Jacobians by finite differences, tracking, limits, errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.kinematics import IKOptions, WholeBodyIK
from robust_mpc.robots import load
from robust_mpc.robots.coman.demo import demo_walk


@pytest.fixture(scope="module")
def coman():
    return load("coman")


def make_ik(robot, **kw):
    return WholeBodyIK(
        robot.model,
        left_sole=robot.left_sole,
        right_sole=robot.right_sole,
        torso=robot.torso,
        q_nominal=robot.q_nominal,
        **kw,
    )


def poses(robot, q):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    com = pin.centerOfMass(robot.model, data, q).copy()
    left = data.oMf[robot.model.getFrameId(robot.left_sole)].homogeneous.copy()
    right = data.oMf[robot.model.getFrameId(robot.right_sole)].homogeneous.copy()
    return com, left, right


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_task_jacobians_match_finite_differences(coman, seed):
    rng = np.random.default_rng(seed)
    model = coman.model
    ik = make_ik(coman)
    # random configuration inside the limits, random base pose, off-target targets
    q = pin.randomConfiguration(
        model, model.lowerPositionLimit.clip(-1, 1), model.upperPositionLimit.clip(-1, 1)
    )
    q[:3] = rng.normal(size=3) * 0.1
    com, left, right = poses(coman, coman.q_nominal)
    ik.set_targets(com=com + rng.normal(size=3) * 0.05, left=left, right=right, torso_yaw=0.3)
    jac = ik.jacobians(q)
    eps = 1e-6
    for k in range(model.nv):
        dv = np.zeros(model.nv)
        dv[k] = eps
        rp = ik.residuals(pin.integrate(model, q, dv))
        rm = ik.residuals(pin.integrate(model, q, -dv))
        for name, j in jac.items():
            fd = (rp[name] - rm[name]) / (2 * eps)
            assert fd == pytest.approx(j[:, k], abs=1e-6), (name, k)


def test_tracks_a_scripted_walk_within_a_millimetre_and_the_limits(coman):
    walk = demo_walk(coman, steps=3, dt=0.01)
    traj = make_ik(coman).track(walk.times, walk.com, walk.left, walk.right)
    assert traj.q.shape == (len(walk.times), coman.model.nq)
    assert traj.worst_com_error < 1e-3
    assert traj.worst_foot_error < 1e-3
    assert traj.worst_foot_rotation_error < 1e-3
    assert float(traj.torso_error.max()) < 1e-2
    assert traj.limit_violation == 0.0
    # the achieved motion, checked independently with Pinocchio
    data = coman.model.createData()
    for k in range(0, len(walk.times), 25):
        pin.framesForwardKinematics(coman.model, data, traj.q[k])
        c = pin.centerOfMass(coman.model, data, traj.q[k])
        assert np.linalg.norm(c - walk.com[k]) < 1e-3
        lf = data.oMf[coman.model.getFrameId("l_sole")].translation
        assert np.linalg.norm(lf - walk.left[k][:3, 3]) < 1e-3
    assert not traj.q.flags.writeable


def test_unreachable_com_stops_at_the_knee_limit_and_reports_it(coman):
    com, left, right = poses(coman, coman.q_nominal)
    n = 40
    times = np.arange(n) * 0.01
    target = np.tile(com, (n, 1))
    target[:, 2] = np.linspace(com[2], 0.30, n)  # below what the legs reach (0.40 m)
    traj = make_ik(coman).track(times, target, np.tile(left, (n, 1, 1)), np.tile(right, (n, 1, 1)))
    assert traj.limit_violation <= 1e-12
    assert {"LKneeSag", "RKneeSag"} <= set(traj.joints_at_limits)
    assert traj.com_error[-1] > 0.03  # reported, not hidden
    knee = traj.q[-1, coman.model.joints[coman.model.getJointId("LKneeSag")].idx_q]
    assert knee == pytest.approx(
        coman.model.upperPositionLimit[
            coman.model.joints[coman.model.getJointId("LKneeSag")].idx_q
        ],
        abs=1e-6,
    )


def test_mismatched_trajectory_shapes_are_refused(coman):
    ik = make_ik(coman)
    com, left, right = poses(coman, coman.q_nominal)
    t = np.arange(5) * 0.01
    c = np.tile(com, (5, 1))
    feet = np.tile(left, (5, 1, 1))
    with pytest.raises(ProblemDefinitionError, match=r"com must have shape \(5, 3\)"):
        ik.track(t, c[:, :2], feet, feet)
    with pytest.raises(ProblemDefinitionError, match=r"left must have shape \(5, 3\)"):
        ik.track(t, c, feet[:4], feet)
    with pytest.raises(ProblemDefinitionError, match=r"torso_yaw must have shape \(5,\)"):
        ik.track(t, c, feet, feet, torso_yaw=np.zeros(4))
    with pytest.raises(ProblemDefinitionError, match="times must be strictly increasing"):
        ik.track(t[::-1], c, feet, feet)
    with pytest.raises(ProblemDefinitionError, match=r"q0 must have shape \(30,\)"):
        ik.track(t, c, feet, feet, q0=np.zeros(29))


def test_bad_ik_construction_is_refused(coman):
    with pytest.raises(ProblemDefinitionError, match="frame 'nose' must exist"):
        WholeBodyIK(
            coman.model,
            left_sole="nose",
            right_sole="r_sole",
            torso="torso",
            q_nominal=coman.q_nominal,
        )
    with pytest.raises(ProblemDefinitionError, match=r"q_nominal must have shape \(30,\)"):
        make_ik(type("R", (), {**coman.__dict__, "q_nominal": np.zeros(3)})())
    fixed = pin.buildModelFromXML(
        '<robot name="arm"><link name="a"/><link name="b"/><joint name="j" type="revolute">'
        '<parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(ProblemDefinitionError, match="free-flyer first joint"):
        WholeBodyIK(fixed, left_sole="b", right_sole="b", torso="b", q_nominal=pin.neutral(fixed))
    with pytest.raises(ProblemDefinitionError, match="max_iterations"):
        IKOptions(max_iterations=0)


def test_generic_ik_on_talos(coman):
    talos = load("talos")
    com, left, right = poses(talos, talos.q_nominal)
    n = 20
    t = np.arange(n) * 0.005
    target = np.tile(com, (n, 1))
    target[:, 1] += np.linspace(0.0, 0.05, n)
    traj = make_ik(talos).track(t, target, np.tile(left, (n, 1, 1)), np.tile(right, (n, 1, 1)))
    assert traj.worst_com_error < 1e-3 and traj.worst_foot_error < 1e-3
    assert traj.limit_violation == 0.0


def test_ten_seconds_of_walking_at_5_ms_are_tracked_within_limits(coman):
    # the time per tick is measured by scripts/bench_ik.py, not asserted here
    walk = demo_walk(coman, steps=16, dt=0.005)
    assert walk.times[-1] >= 10.0
    ik = make_ik(coman)
    traj = ik.track(walk.times, walk.com, walk.left, walk.right)
    assert len(traj.times) == len(walk.times)
    assert traj.worst_com_error < 1e-3 and traj.worst_foot_error < 1e-3
    assert traj.worst_foot_rotation_error < 1e-3
    assert traj.limit_violation == 0.0
    assert np.all(np.isfinite(traj.q))
    assert float(traj.torso_error.max()) < 1e-3
    # warm-started from the previous tick, every tick after the first stops on the step
    # tolerance (2 or 3 Gauss-Newton iterations), never on the max_iterations cap
    assert traj.iterations[1:].max() < ik.options.max_iterations
