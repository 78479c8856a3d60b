"""COMAN walking in MuJoCo with online step adaptation and push recovery (paper section 4.2).

The default walk (``robust-mpc walk``): COMAN (our description, 28.9 kg), the paper's
gait (step length 0.25 m, step cycle 0.6 s, 25 % double support, Ts = 5 ms), 16 steps
(about 10 s of walking), Robust EPSAC on the cart-table (N2 = 400, Nu = 10) with the preview
controller's roll-out as base input and the eq. (16) saturation, DCM step adaptation, and
the paper's push: a 0.5 kg ball at 11 m/s hitting the back of the torso mid-walk.

Heights. The COM is kept 0.50 m above the sole (knees bent 59 degrees; 0.41 m above the
ankle axes, the paper's zc in the reading of ``docs/robots_kinematics_replay.md``). The
cart-table model uses ``zc = 0.50`` m, the COM height above the floor, because the
measured CoP lives on the floor (``generator.model_zc`` selects another value, e.g. 0.41).

A walk is one :class:`~robust_mpc.walking.spec.WalkSpec` (``docs/walk_spec.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.walking.spec import CartTableSpec, WalkSpec

__all__ = [
    "CONTACT",
    "DEFAULT",
    "SERVO_GAINS",
    "Context",
    "build",
    "metrics",
    "resolved",
    "run",
]


def _servo_gains():
    from robust_mpc.robots.profiles import profile

    return profile("coman").servos


def _contact():
    from robust_mpc.physics.model import ContactParameters

    return ContactParameters()


SERVO_GAINS = _servo_gains
CONTACT = _contact


#: the default walk: the paper's gait, Robust EPSAC, the paper's push
DEFAULT = WalkSpec()


@dataclass
class Context:
    """What :func:`build` assembled."""

    spec: WalkSpec
    robot: Any
    physics: Any
    sim: Any
    ik: Any
    plan: Any
    generator: Any
    walker: Any
    push_height: float
    extras: dict = field(default_factory=dict)


def _make_generator(sc: WalkSpec):
    """The gait generator of ``sc.generator``."""
    return sc.generator.build()


def resolved(sc: WalkSpec) -> WalkSpec:
    """The spec with the defaults of ``sc.plant.robot`` in the fields the user did not set
    (:func:`robust_mpc.walking.spec.resolve_defaults`, the robot's
    :class:`~robust_mpc.robots.profiles.WalkProfile`)."""
    from robust_mpc.robots.profiles import profile
    from robust_mpc.walking.spec import resolve_defaults

    return resolve_defaults(sc, profile(sc.plant.robot).spec)


def build(sc: WalkSpec = DEFAULT) -> Context:
    """Robot, MuJoCo model, simulator, IK, gait plan, generator and the walker."""
    from robust_mpc.physics.sim import Simulator
    from robust_mpc.robots.physics import walking_robot
    from robust_mpc.robots.profiles import profile

    if sc.cart_table != CartTableSpec():
        raise ProblemDefinitionError(
            "the physics walk takes no cart_table.* values (they set up the cart-table "
            f"level; got {sc.cart_table})"
        )
    if sc.generator.terminal != "none":
        raise ProblemDefinitionError(
            "the physics walk takes generator.terminal='none': the walker gives the generator "
            f"no DCM reference of the whole plan (got terminal={sc.generator.terminal!r})"
        )
    prof = profile(sc.plant.robot)
    sc = resolved(sc)
    gen = _make_generator(sc)  # first: a generator the options refuse fails before the set-up
    robot = walking_robot(sc.plant.robot, com_height=sc.plant.com_height)
    q0 = np.array(robot.q_nominal)
    data = robot.model.createData()
    plan, com0 = _plan(sc, robot, data, q0)
    physics = _physics(sc, robot)
    sim = Simulator(physics)
    jq = _joint_q_index(robot.model, physics.joint_names)
    sim.set_configuration(q0[:3], np.array([q0[6], q0[3], q0[4], q0[5]]), q0[jq])
    base_height = float(sim.base_pose()[0][2])
    if sc.plant.fall_height >= base_height:
        raise ProblemDefinitionError(
            f"plant.fall_height must be below the starting pelvis height {base_height:.3f} m "
            f"(got {sc.plant.fall_height})"
        )
    ik = _ik(sc, robot, data, q0, base_link=prof.base_body)
    # push height: the middle of the torso collision box
    if sc.push.height is None:
        push_h = float(sim.body_geom_center(prof.torso_body)[2])
    else:
        push_h = float(sc.push.height)
    walker = _walker(
        sc,
        robot=robot,
        sim=sim,
        ik=ik,
        plan=plan,
        gen=gen,
        jq=jq,
        q0=q0,
        com_height=float(com0[2]),
        pushes=_pushes(sc, push_h, body=prof.torso_body, plan=plan),
        torque_ff=_torque_feedforward(sc, robot, physics.joint_names),
        sensing=_sensing(sc, robot=robot, sim=sim, jq=jq, q0=q0, zc=gen.zc),
    )
    return Context(
        spec=sc,
        robot=robot,
        physics=physics,
        sim=sim,
        ik=ik,
        plan=plan,
        generator=gen,
        walker=walker,
        push_height=push_h,
    )


def _joint_q_index(model, joint_names) -> np.ndarray:
    """Index in the Pinocchio configuration of each physics joint."""
    return np.array([model.joints[model.getJointId(n)].idx_q for n in joint_names])


def _plan(sc: WalkSpec, robot, data, q0: np.ndarray):
    """The nominal gait plan (feet width from the nominal posture unless given) and the
    COM of ``q0``; leaves the frames of ``q0`` in ``data``."""
    import pinocchio as pin

    from robust_mpc.walking.gait import GaitTiming, walking_plan
    from robust_mpc.walking.support import SoleGeometry

    model = robot.model
    pin.framesForwardKinematics(model, data, q0)
    lpos = data.oMf[model.getFrameId(robot.left_sole)].translation.copy()
    rpos = data.oMf[model.getFrameId(robot.right_sole)].translation.copy()
    width = float(lpos[1] - rpos[1]) if sc.gait.step_width is None else float(sc.gait.step_width)
    com0 = pin.centerOfMass(model, data, q0)
    sole = SoleGeometry(
        length=robot.foot_length,
        width=robot.foot_width,
        heel=0.5 * robot.foot_length - float(robot.foot_center[0]),
    )
    timing = GaitTiming(
        step_cycle=sc.gait.step_cycle, double_support_fraction=sc.gait.double_support_fraction
    )
    if sc.gait.command or sc.gait.path:
        return _steered_plan(sc, model, width, timing, sole), com0
    plan = walking_plan(
        sc.gait.n_steps,
        step_length=sc.gait.step_length,
        step_width=width,
        timing=timing,
        sole=sole,
        swing_height=sc.gait.swing_height,
    )
    return plan, com0


def _steered_plan(sc: WalkSpec, model, width: float, timing, sole):
    """The plan of ``gait.command`` or ``gait.path`` within the robot's footstep limits
    (:meth:`~robust_mpc.walking.planner.FootstepLimits.for_robot`, the leg from the hip
    pitch axis to the ankle with the knee straight)."""
    import math

    import pinocchio as pin

    from robust_mpc.robots.profiles import profile
    from robust_mpc.walking import planner

    prof = profile(sc.plant.robot)
    legs = prof.leg_joints[-1] if prof.leg_joints else ("RHipSag", "RKneeSag", "RAnkSag")
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    hip, ankle = (data.oMi[model.getJointId(n)].translation for n in (legs[0], legs[2]))
    limits = planner.FootstepLimits.for_robot(
        leg_length=float(np.linalg.norm(hip - ankle)), sole=sole, width=width
    )
    if sc.gait.command:
        try:
            return planner.command_plan(
                sc.gait.command,
                sc.gait.n_steps,
                timing=timing,
                limits=limits,
                swing_height=sc.gait.swing_height,
            )
        except ProblemDefinitionError as e:
            if str(e).startswith("command["):
                raise ProblemDefinitionError(f"gait.{e}") from None
            raise
    waypoints = [(x, y, math.radians(h)) for x, y, h in sc.gait.path]
    return planner.path_plan(
        waypoints, timing=timing, limits=limits, swing_height=sc.gait.swing_height
    )


def _physics(sc: WalkSpec, robot):
    """The MuJoCo model of the robot (collision geoms, floating base, servos of its
    profile) with the push object of the spec."""
    from robust_mpc.physics.model import ProjectileSpec
    from robust_mpc.robots.physics import physics_model

    projectile = ProjectileSpec(mass=sc.push.mass) if sc.push.kind == "projectile" else None
    return physics_model(robot, timestep=sc.plant.physics_dt, projectile=projectile)


def _ik(sc: WalkSpec, robot, data, q0: np.ndarray, *, base_link: str):
    """Whole-body IK with the scenario's weights (and the pelvis orientation task)."""
    from robust_mpc.kinematics.ik import IKWeights, WholeBodyIK

    model = robot.model
    ik = WholeBodyIK(
        model,
        left_sole=robot.left_sole,
        right_sole=robot.right_sole,
        torso=robot.torso,
        q_nominal=q0,
        weights=IKWeights(torso=sc.ik.torso_weight, posture=sc.ik.posture_weight),
    )
    if sc.ik.pelvis_weight > 0:
        # keep the pelvis upright too (the waist joints otherwise let it pitch and roll by
        # ~10 degrees while the torso stays upright): an extra orientation task
        from robust_mpc.kinematics.tasks import FrameOrientationTask

        fid = model.getFrameId(base_link)
        pelvis = FrameOrientationTask(
            model,
            base_link,
            target=data.oMf[fid].rotation.copy(),
            weight=sc.ik.pelvis_weight,
        )
        ik.tasks = (*ik.tasks, pelvis)
    return ik


def _heading_tasks(ik) -> list:
    """The IK's orientation tasks other than the torso's (the pelvis task): their yaw
    follows the feet."""
    from robust_mpc.kinematics.tasks import FrameOrientationTask

    return [t for t in ik.tasks if isinstance(t, FrameOrientationTask) and t is not ik.torso_task]


def _pushes(sc: WalkSpec, push_h: float, *, body: str, plan) -> list:
    """The scenario's push (none, a projectile at ``push_h`` [m], or an impulse), arriving
    at ``sc.push.arrival_time(plan)`` (``push.time`` or the gait phase of ``push.phase``)."""
    from robust_mpc.locomotion import ImpulsePush, ProjectilePush

    if sc.push.kind == "none":
        return []
    t_push = sc.push.arrival_time(plan)
    d = np.asarray(sc.push.direction, dtype=float)
    d = d / np.linalg.norm(d)
    pushes: list = []
    if sc.push.kind == "projectile":
        pushes.append(
            ProjectilePush(
                t_hit=t_push,
                height=push_h,
                speed=sc.push.speed,
                direction=(float(d[0]), float(d[1])),
                body=body,
            )
        )
    elif sc.push.kind == "impulse":
        pushes.append(
            ImpulsePush(
                t=t_push,
                impulse=(float(sc.push.impulse * d[0]), float(sc.push.impulse * d[1]), 0.0),
                body=body,
            )
        )
    return pushes


def _torque_feedforward(sc: WalkSpec, robot, joint_names):
    """The servo torque feed-forward of the commanded motion, or None."""
    if not sc.ik.torque_feedforward:
        return None
    from robust_mpc.kinematics.dynamics import TorqueFeedForward

    model = robot.model
    return TorqueFeedForward(
        model,
        (model.getFrameId(robot.left_sole), model.getFrameId(robot.right_sole)),
        [model.joints[model.getJointId(n)].idx_v for n in joint_names],
        sc.generator.Ts,
        accel_filter=sc.ik.feedforward_accel_filter,
    )


def _sensing(sc: WalkSpec, *, robot, sim, jq, q0, zc: float):
    """The sensors and the state estimator of ``sc.sensors`` (None: the controller reads
    the simulator's truth)."""
    if sc.sensors.source == "truth":
        return None
    from robust_mpc.locomotion.estimator import Sensing, StateEstimator
    from robust_mpc.physics.sensors import SensorParameters, Sensors
    from robust_mpc.robots.profiles import profile

    sensors = Sensors(sim, SensorParameters.from_spec(sc.sensors), Ts=sc.generator.Ts)
    estimator = StateEstimator(
        robot.model,
        joint_q_index=jq,
        sole_frames=(robot.left_sole, robot.right_sole),
        sensor_frames=profile(sc.plant.robot).foot_bodies,
        Ts=sc.generator.Ts,
        zc=zc,
        options=sc.estimator,
        q_reference=q0,
    )
    return Sensing(sensors, estimator)


def _walker(
    sc: WalkSpec, *, robot, sim, ik, plan, gen, jq, q0, com_height, pushes, torque_ff, sensing
):
    """The :class:`~robust_mpc.locomotion.Walker` with the scenario's options."""
    from robust_mpc.locomotion import Walker

    return Walker(
        sim,
        ik,
        plan,
        gen,
        joint_q_index=jq,
        q0=q0,
        com_height=com_height,
        feedback=sc.feedback,
        adaptation=sc.adaptation,
        pushes=pushes,
        fall_height=sc.plant.fall_height,
        sole_bodies=(robot.left_sole, robot.right_sole),
        ik_iterations=sc.ik.iterations,
        ankle=sc.ankle,
        stabiliser=sc.stabiliser,
        torque_feedforward=torque_ff,
        sole_correction=sc.ik.sole_correction,
        sole_correction_limit=sc.ik.sole_correction_limit,
        heading_tasks=_heading_tasks(ik),
        sensing=sensing,
    )


def run(sc: WalkSpec = DEFAULT, *, progress=None, on_tick=None):
    """Build and run; returns ``(log, context, wall_seconds)``."""
    import time

    ctx = build(sc)
    t0 = time.perf_counter()
    log = ctx.walker.run(sc.plant.duration, progress=progress, on_tick=on_tick)
    wall = time.perf_counter() - t0
    return log, ctx, wall


def metrics(log, ctx: Context, wall: float) -> dict:
    """The numbers of the success criteria (see ``docs/walking_physics.md``;
    :func:`robust_mpc.locomotion.recorder.walk_metrics`)."""
    from robust_mpc.locomotion.recorder import walk_metrics

    sc = ctx.spec
    return walk_metrics(
        log,
        Ts=sc.generator.Ts,
        wall=wall,
        spec=sc.to_dict(),
        fall_height=sc.plant.fall_height,
        generator=ctx.generator,
        robot_model=ctx.robot.model,
    )
