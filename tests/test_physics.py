"""MuJoCo model from the COMAN URDF: mass, standing, contacts only on the soles, CoP,
projectile speed and momentum at the hit, impulse push."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytestmark = pytest.mark.physics


@pytest.fixture(scope="module")
def coman():
    from robust_mpc.robots import load
    from robust_mpc.robots.coman import build_urdf

    robot = load("coman")
    return robot, build_urdf(robot.info["params"], collision="all", floating_base=True)


def _sim(coman, projectile=None):
    from robust_mpc.physics.model import build_model
    from robust_mpc.physics.sim import Simulator
    from robust_mpc.problems.coman_walk import SERVO_GAINS

    robot, urdf = coman
    pm = build_model(
        urdf,
        base_body="Waist",
        foot_bodies=("LFoot", "RFoot"),
        servos=SERVO_GAINS(),
        projectile=projectile,
    )
    sim = Simulator(pm)
    m = robot.model
    q = robot.q_nominal
    jq = [m.joints[m.getJointId(n)].idx_q for n in pm.joint_names]
    sim.set_configuration(q[:3], [q[6], q[3], q[4], q[5]], q[jq])
    return sim


def test_model_keeps_the_description_numbers(coman):
    from robust_mpc.physics.model import build_model

    _, urdf = coman
    pm = build_model(urdf, base_body="Waist", foot_bodies=("LFoot", "RFoot"))
    assert pm.robot_mass == pytest.approx(28.8934, abs=1e-3)
    assert len(pm.joint_names) == 23
    assert pm.timestep <= 0.001
    assert len(pm.foot_geoms) == 2


def test_standing_contacts_only_soles_and_cop_under_com(coman):
    sim = _sim(coman)
    for _ in range(200):
        sim.advance(0.005)
    m = sim.measure()
    assert not m.other_contact
    assert m.normal_force == pytest.approx(28.8934 * 9.81, rel=0.02)
    assert m.foot_forces.min() > 0.4 * m.normal_force
    assert np.linalg.norm(m.cop - m.com[:2]) < 0.01  # static: CoP under the COM
    assert m.base_height > 0.45 and m.base_tilt < 0.02


def test_foot_wrenches_balance_the_weight_and_their_cops_lie_under_each_sole(coman):
    sim = _sim(coman)
    for _ in range(200):
        sim.advance(0.005)
    m = sim.measure()
    w = m.foot_wrenches
    assert w.shape == (2, 6) and m.foot_cops.shape == (2, 2)
    np.testing.assert_allclose(w[:, 2], m.foot_forces, rtol=1e-9)
    # standing still: the contact forces carry the weight, the horizontal ones cancel
    assert w[:, 2].sum() == pytest.approx(28.8934 * 9.81, rel=0.02)
    assert abs(w[:, 0].sum()) < 2.0 and abs(w[:, 1].sum()) < 2.0
    # the vertical-force-weighted mean of the two foot CoPs is the total CoP
    mean = (m.foot_cops * m.foot_forces[:, None]).sum(axis=0) / m.foot_forces.sum()
    np.testing.assert_allclose(mean, m.cop, atol=1e-9)
    for k, body in enumerate(("LFoot", "RFoot")):
        origin = sim.body_position(body)
        assert np.linalg.norm(m.foot_cops[k] - origin[:2]) < 0.08  # under its own sole
        # moment about the foot origin of the vertical load at the CoP (horizontal parts)
        r = np.array([*m.foot_cops[k], 0.0]) - origin
        expected = np.cross(r, w[k, :3])
        np.testing.assert_allclose(w[k, 3:5], expected[:2], atol=0.5)
    sim.set_configuration([0.0, 0.0, 2.0], [1.0, 0.0, 0.0, 0.0], sim.joint_positions())
    sim.advance(0.005)
    m = sim.measure()  # in the air: no wrench, no CoP
    assert not m.foot_wrenches.any() and np.isnan(m.foot_cops).all()


def test_projectile_reaches_the_robot_with_the_requested_speed_and_momentum(coman):
    from robust_mpc.physics.model import ProjectileSpec
    from robust_mpc.physics.sim import aim_projectile

    sim = _sim(coman, ProjectileSpec(mass=0.5))
    sim.advance(0.05)
    p_before = sim.robot_momentum()
    back = sim.body_position("DWYTorso")
    pos, vel = aim_projectile(back + [-0.15, 0, 0], speed=11.0, direction=(1, 0), flight_time=0.05)
    sim.launch_projectile(pos, vel)
    for _ in range(40):
        sim.advance(0.005)
        if sim.projectile_hit is not None:
            break
    hit = sim.projectile_hit
    assert hit is not None
    assert hit.velocity[0] == pytest.approx(11.0, abs=1e-6)  # horizontal speed kept
    assert hit.speed == pytest.approx(11.0, abs=0.01)
    assert hit.momentum[0] == pytest.approx(5.5, abs=1e-5)
    sim.advance(0.02)
    dp = sim.robot_momentum() - p_before
    # momentum transferred to the robot: between a perfectly inelastic and elastic hit
    assert 2.0 < dp[0] < 11.5


def test_impulse_push_changes_the_robot_momentum(coman):
    sim = _sim(coman)
    sim.advance(0.05)
    p0 = sim.robot_momentum()
    sim.apply_impulse("DWYTorso", [3.0, 0.0, 0.0], duration=0.01)
    sim.advance(0.01)
    dp = sim.robot_momentum() - p0
    # the feet push back through friction during the 10 ms: most of it remains
    assert 1.5 < dp[0] < 3.2


def test_simulator_implements_the_walking_interface(coman):
    from robust_mpc.physics.interface import WalkingSimulator

    sim = _sim(coman)
    assert isinstance(sim, WalkingSimulator)
    assert sim.joint_names == sim.physics.joint_names
    assert not sim.projectile_launched and sim.projectile_hit is None


def test_body_pose_yaw_and_geom_centre(coman):
    from robust_mpc.exceptions import ProblemDefinitionError

    sim = _sim(coman)
    p, R = sim.body_pose("LFoot")
    np.testing.assert_array_equal(p, sim.body_position("LFoot"))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert sim.body_yaw("LFoot") == pytest.approx(np.arctan2(R[1, 0], R[0, 0]))
    R[:] = 0.0  # a copy: the simulator's state is untouched
    assert np.linalg.det(sim.body_pose("LFoot")[1]) == pytest.approx(1.0)
    c = sim.body_geom_center("DWYTorso")
    torso = sim.body_position("DWYTorso")
    assert c.shape == (3,) and 0.0 < c[2] - torso[2] < 0.4  # the box above the torso joint
    with pytest.raises(ProblemDefinitionError, match="'Nope'"):
        sim.body_pose("Nope")


def test_launch_projectile_at_hits_the_body_at_the_planned_time(coman):
    from robust_mpc.exceptions import ProblemDefinitionError
    from robust_mpc.physics.model import ProjectileSpec

    with pytest.raises(ProblemDefinitionError, match="no projectile"):
        _sim(coman).launch_projectile_at("DWYTorso", height=0.8, speed=11.0)
    sim = _sim(coman, ProjectileSpec(mass=0.5))
    sim.advance(0.05)
    h = float(sim.body_geom_center("DWYTorso")[2])
    rec = sim.launch_projectile_at("DWYTorso", height=h, speed=11.0, flight_time=0.05)
    assert sim.projectile_launched
    assert rec["launch_t"] == pytest.approx(0.05) and rec["mass"] == 0.5
    assert rec["launch_velocity"][0] == pytest.approx(11.0)
    for _ in range(30):
        sim.advance(0.005)
        if sim.projectile_hit is not None:
            break
    hit = sim.projectile_hit
    assert hit is not None
    assert hit.t == pytest.approx(0.10, abs=0.003)  # launch + flight time
    assert hit.position[2] == pytest.approx(h, abs=0.01)
    with pytest.raises(ProblemDefinitionError, match="'Nope'"):
        sim.launch_projectile_at("Nope", height=h, speed=11.0)
