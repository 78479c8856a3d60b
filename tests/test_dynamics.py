"""Contact inverse dynamics and the servo torque feed-forward: statics of a standing COMAN,
single and double support, the online form, and the feed-forward in MuJoCo."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.kinematics import TorqueFeedForward, contact_inverse_dynamics
from robust_mpc.robots import load


@pytest.fixture(scope="module")
def coman():
    return load("coman")


def _frames(robot):
    m = robot.model
    return (m.getFrameId(robot.left_sole), m.getFrameId(robot.right_sole))


def _weight(model):
    return sum(model.inertias[i].mass for i in range(model.njoints)) * 9.81


def test_standing_wrenches_carry_the_weight_and_follow_the_shares(coman):
    m = coman.model
    q = np.array(coman.q_nominal)
    z = np.zeros(m.nv)
    W = _weight(m)
    for shares in ((0.5, 0.5), (0.8, 0.2), (1.0, 0.0)):
        r = contact_inverse_dynamics(m, m.createData(), q, z, z, _frames(coman), shares)
        assert r.residual < 1e-9
        assert r.wrenches[:, 2].sum() == pytest.approx(W, rel=1e-9)
        # the split of the vertical load follows the shares (least norm weighted by them)
        assert r.wrenches[0, 2] / W == pytest.approx(shares[0], abs=0.05)
    # single support: the swing foot carries nothing, and the stance foot the whole weight
    r = contact_inverse_dynamics(m, m.createData(), q, z, z, _frames(coman), (0.0, 1.0))
    assert np.all(r.wrenches[0] == 0.0)
    assert r.wrenches[1, 2] == pytest.approx(W, rel=1e-9)


def test_the_torques_satisfy_the_equations_of_motion(coman):
    m = coman.model
    d = m.createData()
    rng = np.random.default_rng(3)
    q = np.array(coman.q_nominal)
    v = 0.3 * rng.standard_normal(m.nv)
    a = 2.0 * rng.standard_normal(m.nv)
    fr = _frames(coman)
    r = contact_inverse_dynamics(m, d, q, v, a, fr, (0.3, 0.7))
    # M a + h = S' tau + sum J_i' f_i, checked with an independent evaluation
    lhs = pin.rnea(m, m.createData(), q, v, a)
    d2 = m.createData()
    pin.computeJointJacobians(m, d2, q)
    pin.updateFramePlacements(m, d2)
    rhs = np.concatenate([np.zeros(6), r.tau])
    for f, w in zip(fr, r.wrenches, strict=True):
        rhs += pin.getFrameJacobian(m, d2, f, pin.LOCAL_WORLD_ALIGNED).T @ w
    np.testing.assert_allclose(lhs, rhs, atol=1e-8)


def test_bad_input_is_named(coman):
    m = coman.model
    q = np.array(coman.q_nominal)
    z = np.zeros(m.nv)
    fr = _frames(coman)
    with pytest.raises(ProblemDefinitionError, match="shapes"):
        contact_inverse_dynamics(m, m.createData(), q[:-1], z, z, fr, (1, 1))
    with pytest.raises(ProblemDefinitionError, match="finite"):
        contact_inverse_dynamics(m, m.createData(), q, z + np.nan, z, fr, (1, 1))
    with pytest.raises(ProblemDefinitionError, match="not all 0"):
        contact_inverse_dynamics(m, m.createData(), q, z, z, fr, (0, 0))
    with pytest.raises(ProblemDefinitionError, match="one entry per contact"):
        contact_inverse_dynamics(m, m.createData(), q, z, z, fr, (1,))
    with pytest.raises(ProblemDefinitionError, match="dt"):
        TorqueFeedForward(m, fr, [6, 7], 0.0)
    with pytest.raises(ProblemDefinitionError, match="joint_v_index"):
        TorqueFeedForward(m, fr, [0, 7], 0.005)


def test_online_feed_forward_of_a_still_configuration_is_the_static_torque(coman):
    m = coman.model
    q = np.array(coman.q_nominal)
    fr = _frames(coman)
    vidx = np.arange(6, m.nv)
    ff = TorqueFeedForward(m, fr, vidx, 0.005)
    assert ff(q) is None and ff(q) is None  # needs three samples
    tau = ff(q, zmp=None)
    assert ff.last_shares[0] == ff.last_shares[1] > 0  # both soles on the floor, no ZMP: equal
    z = np.zeros(m.nv)
    ref = contact_inverse_dynamics(m, m.createData(), q, z, z, fr, (0.5, 0.5)).tau
    np.testing.assert_allclose(tau, ref, atol=1e-9)
    # a ZMP under the left sole moves the load to it (clipped at 0.98)
    d = m.createData()
    pin.framesForwardKinematics(m, d, q)
    left = d.oMf[fr[0]].translation[:2]
    ff(q, zmp=left)
    assert ff.last_shares[0] == pytest.approx(0.98)
    # soles above the contact height carry nothing (here: both, then all share equally)
    high = TorqueFeedForward(m, fr, vidx, 0.005, floor_height=-0.01)
    assert high.shares(q).tolist() == [1.0, 1.0]


@pytest.mark.physics
def test_feed_forward_removes_the_servo_deflection_of_a_standing_robot():
    """MuJoCo: COMAN standing on both soles with its position servos; with the feed-forward
    torques of the (still) commanded posture the joints sag much less from their targets."""
    from robust_mpc.problems import coman_walk as cw

    errs = {}
    for on in (False, True):
        ctx = cw.build(cw.DEFAULT.with_values({"push.kind": "none"}))
        sim, w = ctx.sim, ctx.walker
        qt = w.q[w.jq]
        m = ctx.robot.model
        ff = TorqueFeedForward(
            m,
            _frames(ctx.robot),
            [m.joints[m.getJointId(n)].idx_v for n in ctx.physics.joint_names],
            0.005,
        )
        for _ in range(200):  # 1 s
            tau = ff(w.q)
            sim.set_targets(qt, np.zeros_like(qt), torque=tau if on else None)
            sim.advance(0.005)
        legs = [
            i
            for i, n in enumerate(ctx.physics.joint_names)
            if any(k in n for k in ("Hip", "Knee", "Ank"))
        ]
        errs[on] = float(np.max(np.abs(sim.joint_positions()[legs] - qt[legs])))
        assert not sim.measure().other_contact
    assert errs[True] < 0.3 * errs[False], errs
    assert errs[False] > 1e-3  # the servos do deflect without it


def test_simulator_torque_input_is_validated():
    from robust_mpc.problems import coman_walk as cw

    ctx = cw.build(cw.DEFAULT.with_values({"push.kind": "none"}))
    n = len(ctx.physics.joint_names)
    with pytest.raises(ProblemDefinitionError, match="torque"):
        ctx.sim.set_targets(np.zeros(n), None, torque=np.zeros(n - 1))
    with pytest.raises(ProblemDefinitionError, match="torque"):
        ctx.sim.set_targets(np.zeros(n), None, torque=np.full(n, np.nan))
