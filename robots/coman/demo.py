"""A short built-in COMAN motion: a scripted walk turned into joints by the whole-body IK.

Used by ``robust-mpc replay --demo`` and by the replay tests. Until the gait planner and the
cart-table MPC produce the COM, the COM and feet come from
:func:`robust_mpc.kinematics.scripted.scripted_walk`.
"""

from __future__ import annotations

import numpy as np

from robust_mpc.kinematics.ik import IKTrajectory, WholeBodyIK
from robust_mpc.kinematics.motion import ExtraBody, Motion
from robust_mpc.kinematics.scripted import ScriptedWalk, scripted_walk

__all__ = ["demo_walk", "demo_motion", "projectile"]


def demo_walk(
    robot, *, steps: int = 3, step_length: float = 0.10, dt: float = 0.01, step_time: float = 0.6
) -> ScriptedWalk:
    """The scripted walk of the demo for a loaded registry robot (COM at its nominal height)."""
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.q_nominal)
    com0 = pin.centerOfMass(model, data, robot.q_nominal)
    ly = data.oMf[model.getFrameId(robot.left_sole)].translation[1]
    ry = data.oMf[model.getFrameId(robot.right_sole)].translation[1]
    return scripted_walk(
        com_height=float(com0[2]),
        foot_spacing=float(ly - ry),
        foot_length=robot.foot_length,
        foot_width=robot.foot_width,
        foot_center=robot.foot_center,
        steps=steps,
        step_length=step_length,
        dt=dt,
        step_time=step_time,
        com_offset=(float(com0[0]), float(com0[1])),
        smoothing=0.18,
        step_height=0.04,
    )


def projectile(
    times: np.ndarray,
    *,
    target,
    t_hit: float,
    speed: float = 11.0,
    from_direction=(-1.0, 0.0, 0.0),
    flight_time: float = 0.2,
) -> np.ndarray:
    """Positions (T, 3) of a ball flying at ``speed`` [m/s] to ``target`` at ``t_hit`` [s].

    It comes from ``from_direction`` (default: from behind, -x), appears ``flight_time`` [s]
    before the impact (NaN before: not in the scene), then drops from the impact point in
    free fall (display only: no physics).
    """
    d = np.asarray(from_direction, dtype=float)
    d /= np.linalg.norm(d)
    target = np.asarray(target, dtype=float)
    t = np.asarray(times, dtype=float)
    pos = np.empty((len(t), 3))
    before = t < t_hit
    pos[before] = target + np.outer((t_hit - t[before]) * speed, d)
    dt = t[~before] - t_hit
    after = target + np.outer(0.3 * dt, d)
    after[:, 2] = np.maximum(target[2] - 0.5 * 9.81 * dt**2, 0.04)
    pos[~before] = after
    pos[t < t_hit - flight_time] = np.nan
    return pos


def demo_motion(
    *, steps: int = 3, dt: float = 0.01, push: bool = True, robot=None, step_length: float = 0.10
) -> tuple[Motion, IKTrajectory]:
    """The demo: COMAN (or ``robot``) walks ``steps`` steps of ``step_length`` [m];
    optionally a 0.5 kg ball hits its back.

    Returns
    -------
    (Motion, IKTrajectory)
        the recording (with COM and ZMP traces, footsteps, support polygons, the ball) and
        the IK result it comes from.
    """
    import pinocchio as pin

    from ..registry import load

    robot = load("coman") if robot is None else robot
    walk = demo_walk(robot, steps=steps, dt=dt, step_length=step_length)
    ik = WholeBodyIK(
        robot.model,
        left_sole=robot.left_sole,
        right_sole=robot.right_sole,
        torso=robot.torso,
        q_nominal=robot.q_nominal,
    )
    traj = ik.track(walk.times, walk.com, walk.left, walk.right)
    data = robot.model.createData()
    com = np.array([pin.centerOfMass(robot.model, data, q) for q in traj.q])
    bodies = ()
    if push:
        t_hit = float(walk.times[len(walk.times) * 2 // 3])
        k = int(np.searchsorted(walk.times, t_hit))
        pin.framesForwardKinematics(robot.model, data, traj.q[k])
        back = data.oMf[robot.model.getFrameId(robot.torso)].translation + [-0.09, 0.0, -0.05]
        bodies = (
            ExtraBody("projectile", projectile(walk.times, target=back, t_hit=t_hit), radius=0.045),
        )
    motion = Motion(
        robot=robot.name,
        times=walk.times,
        q=traj.q,
        com=com,
        zmp=walk.zmp,
        footsteps=walk.footsteps,
        footstep_sides=walk.footstep_sides,
        support_polygons=walk.support_polygons,
        bodies=bodies,
        foot_size=(robot.foot_length, robot.foot_width),
        foot_center=robot.foot_center,
    )
    return motion, traj
