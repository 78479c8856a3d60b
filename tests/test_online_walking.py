"""Online walking pieces: swing re-planning, fast preview roll-out, step adaptation
direction and growth, and a short physics episode (stand + 2 steps) that must not fall."""

from __future__ import annotations

import numpy as np
import pytest


def test_quintic_to_target_meets_the_boundary_conditions_and_is_consistent():
    from robust_mpc.walking.online import quintic_to_target

    p0, v0, a0, tgt, T = np.array([0.1, 0.0]), np.array([0.3, -0.1]), np.array([1.0, 0.5]), np.array([0.5, 0.1]), 0.4
    p, v, a = quintic_to_target(p0, v0, a0, tgt, T, T)
    np.testing.assert_allclose(p, tgt, atol=1e-12)
    np.testing.assert_allclose(v, 0, atol=1e-12)
    np.testing.assert_allclose(a, 0, atol=1e-10)
    p1, v1, a1 = quintic_to_target(p0, v0, a0, tgt, T, 0.1)
    p2, _, _ = quintic_to_target(p1, v1, a1, tgt, T - 0.1, 0.1)   # re-plan from the middle
    p3, _, _ = quintic_to_target(p0, v0, a0, tgt, T, 0.2)
    np.testing.assert_allclose(p2, p3, atol=1e-12)


def test_fast_rollout_equals_preview_jerk_sequence():
    from robust_mpc.walking.online import PreviewRollout
    from robust_mpc.walking.preview import design_preview_controller, preview_jerk_sequence

    g = design_preview_controller(0.5, 0.005)
    rng = np.random.default_rng(3)
    X = rng.normal(size=(2, 3)) * 0.01
    ref = np.cumsum(rng.normal(size=(700, 2)) * 1e-3, axis=0)
    a = preview_jerk_sequence(g, X, ref, n_samples=400, error_integral=[0.01, -0.02], offset=[0.1, 0.2])
    b = PreviewRollout(g, 400)(X, ref, error_integral=np.array([0.01, -0.02]), offset=np.array([0.1, 0.2]))
    np.testing.assert_allclose(b, a, atol=1e-9 * np.abs(a).max())


@pytest.mark.parametrize("direction", [(1.0, 0.0), (0.0, -1.0), (-0.7, -0.7)])
def test_step_adaptation_moves_the_footstep_along_the_push_and_grows_with_it(direction):
    """The DCM law of the walker (A2): a COM velocity change dv moves the next footstep by
    exp(omega T) dv / omega (before the limits), along the push, more for a bigger push."""
    from robust_mpc.walking.step_adaptation import StepLimits, adapt_next_footstep

    d = np.asarray(direction) / np.linalg.norm(direction)
    zc, T = 0.5, 0.3
    om = np.sqrt(9.81 / zc)
    stance, nxt = np.array([0.0, 0.07]), np.array([0.25, -0.07])
    moves = []
    for dv in (0.05, 0.1, 0.2):
        res = adapt_next_footstep(np.array([0.05, 0.03]), np.array([0.4, -0.1]) + dv * d,
                                  stance=stance, nominal_next=nxt, time_to_touchdown=T, zc=zc,
                                  nominal_dcm=np.array([0.05, 0.03]) + np.array([0.4, -0.1]) / om,
                                  limits=StepLimits(max_step_length=2, min_step_length=-2,
                                                    min_step_width=0.0, max_step_width=2))
        move = np.asarray(res.footstep) - nxt
        moves.append(move)
        np.testing.assert_allclose(move, np.exp(om * T) * dv * d / om, atol=1e-9)
        assert move @ d > 0
    assert np.linalg.norm(moves[0]) < np.linalg.norm(moves[1]) < np.linalg.norm(moves[2])


@pytest.mark.physics
def test_short_physics_episode_stands_and_walks_two_steps():
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    sc = cw.WalkScenario(n_steps=2, push="none", controller="preview", duration=2.0)
    log, ctx, wall = cw.run(sc)
    m = cw.metrics(log, ctx, wall)
    assert not log.fallen, m["fall_reason"]
    assert m["steps_walked"] >= 2
    assert m["pelvis_height_min"] > cw.PELVIS_HEIGHT_THRESHOLD
    assert np.nanmax(log.base_tilt) < np.radians(10)
    assert log.com[-1, 0] > 0.2          # it moved forward


@pytest.mark.physics
def test_walker_adapts_the_step_after_a_push_in_its_direction():
    """In the loop: a forward impulse in single support lengthens the next adapted step.
    (The first swing of each foot only learns the DCM-error baseline, so the push is given
    during the third swing.) Measured: +0.036 m for 2 and for 4 N s alike (the closed-loop
    change does not grow with the push here; the open-loop law above does)."""
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    sc = cw.WalkScenario(n_steps=5, controller="preview", push="impulse", push_time=2.5,
                         push_impulse=4.0, duration=3.0)
    log, ctx, wall = cw.run(sc)
    d = np.diff(log.footsteps[:, 0]) - np.diff(log.footsteps_nominal[:, 0])
    assert not log.fallen
    assert d[3] > 0.01
