"""The whole-body ZMP from centroidal momentum: static, translating and swinging robots."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.kinematics import multibody_zmp
from robust_mpc.robots import load


@pytest.fixture(scope="module")
def coman():
    return load("coman")


def _com(model, q):
    return pin.centerOfMass(model, model.createData(), q).copy()


def test_a_standing_robot_has_its_zmp_under_its_com(coman):
    q = np.tile(coman.q_nominal, (5, 1))
    res = multibody_zmp(coman.model, q, 0.005)
    c = _com(coman.model, coman.q_nominal)
    np.testing.assert_allclose(res.zmp, np.tile(c[:2], (5, 1)), atol=1e-12)
    np.testing.assert_allclose(res.angular_momentum_rate, 0.0, atol=1e-12)
    assert res.mass == pytest.approx(pin.computeTotalMass(coman.model))


def test_a_translating_robot_has_the_cart_table_zmp(coman):
    """The whole robot carried along x and y with constant acceleration: p = c - h cdd / g."""
    dt, K = 0.005, 40
    t = np.arange(K) * dt
    a = np.array([1.5, -0.8])
    Q = np.tile(coman.q_nominal, (K, 1))
    Q[:, 0] += 0.5 * a[0] * t**2  # free-flyer position, world frame
    Q[:, 1] += 0.5 * a[1] * t**2
    floor = -0.3
    res = multibody_zmp(coman.model, Q, dt, floor_height=floor)
    c = np.array([_com(coman.model, Q[k]) for k in range(K)])
    expected = c[:, :2] - (c[:, 2:3] - floor) * a[None, :] / 9.81
    np.testing.assert_allclose(res.com, c, atol=1e-12)
    np.testing.assert_allclose(res.com_acceleration[:, :2], np.tile(a, (K, 1)), atol=1e-6)
    np.testing.assert_allclose(res.zmp, expected, atol=1e-7)


def test_a_swinging_leg_moves_the_zmp_by_its_angular_momentum(coman):
    """A hip swinging forward and back on a robot held still: the COM barely moves but the
    leg's angular momentum rate shifts the ZMP, which the cart-table cannot see."""
    model = coman.model
    dt, K = 0.005, 120
    idx = model.joints[model.getJointId("LHipSag")].idx_q
    Q = np.tile(coman.q_nominal, (K, 1))
    Q[:, idx] += 0.3 * np.sin(2 * np.pi * np.arange(K) * dt / 0.6)
    res = multibody_zmp(model, Q, dt)
    point_mass = res.com[:, :2] - res.com[:, 2:3] * res.com_acceleration[:, :2] / (
        res.com_acceleration[:, 2:3] + 9.81
    )
    gap = np.abs(res.zmp - point_mass).max()
    assert gap > 0.01  # centimetres from the leg's angular momentum alone
    # the part from L is exactly the difference
    m = res.mass
    fz = res.com_acceleration[:, 2] + 9.81
    np.testing.assert_allclose(
        res.zmp[:, 0] - point_mass[:, 0], -res.angular_momentum_rate[:, 1] / (m * fz), atol=1e-12
    )


def test_bad_input_is_named(coman):
    q = np.tile(coman.q_nominal, (4, 1))
    with pytest.raises(ProblemDefinitionError, match=r"q must have shape \(K, "):
        multibody_zmp(coman.model, q[:, :-1], 0.005)
    with pytest.raises(ProblemDefinitionError, match="at least 3 samples"):
        multibody_zmp(coman.model, q[:2], 0.005)
    with pytest.raises(ProblemDefinitionError, match="dt must be a positive"):
        multibody_zmp(coman.model, q, 0.0)
    bad = q.copy()
    bad[1, 3] = np.nan
    with pytest.raises(ProblemDefinitionError, match="finite"):
        multibody_zmp(coman.model, bad, 0.005)
