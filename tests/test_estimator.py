"""The state estimator: the LIPM of its Kalman filter, its input checks, convergence from
a wrong initial state and a bounded error during a walk under the documented noise."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from _sensing import floor_step_walk, short_walk, standing

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.locomotion.estimator import lipm_matrices


def test_the_lipm_matrices_are_the_exact_discretisation():
    from scipy.linalg import expm

    omega, Ts = math.sqrt(9.81 / 0.5), 0.005
    A, B = lipm_matrices(omega, Ts)
    # x = [c, cdot, p] with p constant: the exponential of the augmented system
    M = np.array([[0.0, 1.0, 0.0], [omega**2, 0.0, -(omega**2)], [0.0, 0.0, 0.0]])
    E = expm(M * Ts)
    assert np.allclose(A, E[:2, :2], atol=1e-12)
    assert np.allclose(B, E[:2, 2], atol=1e-12)


@pytest.mark.physics
def test_bad_readings_get_named_errors():
    ctx = standing()
    sensing = ctx.walker.sensing
    meas = ctx.sim.measure()
    sensing.estimator.reset(ctx.walker.q)
    r = sensing.sensors.read(meas)
    bad = dataclasses.replace(r, gyro=np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ProblemDefinitionError, match=r"readings\.gyro has NaN"):
        sensing.estimator.update(bad)
    bad = dataclasses.replace(r, ft_wrenches=np.zeros((2, 3)))
    with pytest.raises(
        ProblemDefinitionError, match=r"readings\.ft_wrenches must have shape \(2, 6\)"
    ):
        sensing.estimator.update(bad)
    with pytest.raises(ProblemDefinitionError, match="readings must be SensorReadings"):
        sensing.estimator.update(meas)
    with pytest.raises(ProblemDefinitionError, match="q0 must be"):
        sensing.estimator.reset(np.zeros(3))


@pytest.mark.physics
def test_the_estimate_converges_to_the_truth_from_a_wrong_initial_state():
    """COM 3 cm off and its velocity 0.1 m/s off per axis at the start: after 0.3 s the
    position error stays below 3 mm and the velocity error below 35 mm/s RMS and 80 mm/s
    at most (the robot standing, the documented noise and delay)."""
    ctx = standing()
    sim, sensing, Ts = ctx.sim, ctx.walker.sensing, ctx.spec.generator.Ts
    state = (sim.data.qpos.copy(), sim.data.qvel.copy(), sim.data.time)
    sensing.sensors.reset()
    sensing.estimator.reset(ctx.walker.q, com_offset=(0.03, -0.03), velocity=(0.1, -0.1))
    start = sensing.estimator.x.copy()  # (axis, [c, cdot])
    truth0 = sim.measure()
    assert np.linalg.norm(start[:, 0] - truth0.com[:2]) > 0.04  # it does start wrong
    assert np.linalg.norm(start[:, 1] - truth0.com_velocity[:2]) > 0.13
    errors = []
    try:
        for _ in range(100):
            truth = sim.measure()
            est = sensing.measure(truth)
            errors.append(
                (
                    np.linalg.norm(est.com[:2] - truth.com[:2]),
                    np.linalg.norm(est.com_velocity[:2] - truth.com_velocity[:2]),
                )
            )
            sim.advance(Ts)
    finally:
        sim.data.qpos[:], sim.data.qvel[:], sim.data.time = state
        mujoco.mj_forward(sim.model, sim.data)
    e = np.array(errors)
    late = e[int(0.3 / Ts) :]
    assert late[:, 0].max() < 0.003, late[:, 0].max()
    assert np.sqrt(np.mean(late[:, 1] ** 2)) < 0.035, late[:, 1]
    assert late[:, 1].max() < 0.080, late[:, 1].max()


@pytest.mark.physics
def test_the_estimation_error_stays_bounded_during_a_walk_with_the_documented_noise():
    """Against the simulator's truth over a 3-step walk: horizontal COM error RMS below
    4 mm and max below 10 mm, velocity error RMS below 50 mm/s, the contacts detected
    agreeing with the true ones on at least 97 % of the ticks."""
    log, ctx = short_walk()
    assert not log.fallen
    ep = np.linalg.norm(log.est_com[:, :2] - log.com[:, :2], axis=1)
    ev = np.linalg.norm(log.est_com_velocity[:, :2] - log.com_velocity[:, :2], axis=1)
    assert np.sqrt(np.mean(ep**2)) < 0.004 and ep.max() < 0.010, (ep.mean(), ep.max())
    assert np.sqrt(np.mean(ev**2)) < 0.050, np.sqrt(np.mean(ev**2))
    agree = (log.contact_detected > 0.5) == (np.nan_to_num(log.foot_forces) > 0.0)
    assert agree.mean() > 0.97
    from robust_mpc.problems import coman_walk

    m = coman_walk.metrics(log, ctx, 1.0)
    assert m["estimator"] and m["touchdowns_missed"] == 0
    assert m["com_estimate_error_max_mm"] == pytest.approx(1e3 * ep.max())


@pytest.mark.physics
def test_the_truth_source_builds_no_estimator():
    from robust_mpc.problems import coman_walk
    from robust_mpc.walking.spec import WalkSpec

    ctx = coman_walk.build(
        WalkSpec().with_values({"gait.n_steps": 1, "push.kind": "none", "sensors.source": "truth"})
    )
    assert ctx.walker.sensing is None
    assert standing().walker.sensing is not None


@pytest.mark.physics
@pytest.mark.parametrize("height", [0.02, -0.02])
def test_the_latched_sole_height_after_a_touch_down_on_a_floor_step_is_the_real_floor(height):
    """A 6-step walk over an edge before footstep 3 (real MuJoCo contact, the documented
    noise and delay): 10 ms after each touch-down while the other foot stands, the height
    of the estimator's latched foot above the other one's is the real one to 4 mm (the
    ground finder measures the ground from such heights; the odometry's drift cancels),
    across the edge (``height``) and on either level (0)."""
    log, ctx, rows = floor_step_walk(height)
    assert not log.fallen, log.fall_reason
    levels = []
    for dz, sole, other in rows:
        assert dz == pytest.approx(sole[2] - other[2], abs=0.004), (dz, sole, other)
        levels.append(tuple(ctx.physics.terrain.height_at(p[0], p[1]) for p in (sole, other)))
    assert (height, 0.0) in levels and (height, height) in levels, levels
