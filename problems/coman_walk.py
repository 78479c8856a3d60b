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
    terrain = terrain_of(sc, plan)
    physics = _physics(sc, robot, terrain)
    sim = Simulator(physics)
    jq = _joint_q_index(robot.model, physics.joint_names)
    q_start = _soles_on_slope(robot, q0, terrain.slope_deg)
    base0 = q_start[:3] + np.array([0.0, 0.0, _stance_lift(terrain, plan)])
    sim.set_configuration(base0, np.array([q0[6], q0[3], q0[4], q0[5]]), q_start[jq])
    base_height = float(sim.base_pose()[0][2]) - terrain.height_at(*base0[:2])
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
        q0=q_start,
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


def terrain_of(sc: WalkSpec, plan):
    """The :class:`~robust_mpc.physics.terrain.Terrain` of ``sc.terrain`` for ``plan``.

    A slope turns about the lateral axis through the start (the middle of footsteps 0 and
    1), uphill along the start heading. A floor step's edge is perpendicular to the heading
    of footstep ``j = floor_step_at`` (default: the middle footstep; the last footstep,
    beside the previous one, cannot be it), in the middle of the
    gap between the toe of footstep ``j - 1`` and the heel of footstep ``j`` (5 mm ahead of
    that toe when the soles overlap along the heading, short steps).
    """
    import math

    from robust_mpc.physics.terrain import Terrain

    ts, fs = sc.terrain, plan.footsteps
    if ts.floor_step != 0.0:
        n = len(fs)
        j = n // 2 if ts.floor_step_at is None else int(ts.floor_step_at)
        if not 2 <= j <= n - 2:  # the last footstep closes the stance beside the previous one
            raise ProblemDefinitionError(
                f"terrain.floor_step_at must be a footstep index in 2 .. {n - 2} of the plan "
                f"(got {j})"
            )
        normal = np.array([math.cos(fs[j].yaw), math.sin(fs[j].yaw)])
        lo_x, hi_x = plan.sole.local_box[:2]
        toe = float(np.array(fs[j - 1].pose[:2]) @ normal) + hi_x
        heel = float(np.array(fs[j].pose[:2]) @ normal) + lo_x
        along = 0.5 * (toe + heel) if heel > toe else toe + 0.005
        p = np.array(fs[j].pose[:2])
        edge = p + (along - float(p @ normal)) * normal
        return Terrain(step_height=ts.floor_step, edge_point=tuple(edge), edge_normal=tuple(normal))
    if ts.slope_deg != 0.0:
        heading = 0.5 * (fs[0].yaw + fs[1].yaw)
        origin = 0.5 * (np.array(fs[0].pose[:2]) + np.array(fs[1].pose[:2]))
        return Terrain(
            slope_deg=ts.slope_deg,
            origin=tuple(origin),
            direction=(math.cos(heading), math.sin(heading)),
        )
    return Terrain()


def _stance_lift(terrain, plan) -> float:
    """Height [m] to raise the robot so that its initial soles (footsteps 0 and 1; turned to
    a slope by :func:`_soles_on_slope`) rest on the terrain: the highest ground under their
    corners (under their origins on a slope)."""
    from robust_mpc.walking.support import sole_corners

    if terrain.flat:
        return 0.0
    if terrain.slope_deg != 0.0:
        pts = np.array([plan.footsteps[i].pose[:2] for i in (0, 1)])
    else:
        pts = np.vstack([sole_corners(*plan.footsteps[i].pose, plan.sole) for i in (0, 1)])
    return max(0.0, float(np.max(terrain.height_at(pts[:, 0], pts[:, 1]))))


def _soles_on_slope(robot, q0: np.ndarray, slope_deg: float) -> np.ndarray:
    """``q0`` with each sole pitched to a slope of ``slope_deg`` (uphill along the sole's
    x axis), the pelvis unchanged: the joint of its leg closest to the sole that pitches
    it, found by finite differences, turns by the difference."""
    import math

    import pinocchio as pin

    q = np.array(q0, dtype=float)
    if slope_deg == 0.0:
        return q
    model = robot.model
    data = model.createData()
    goal = -math.radians(slope_deg)  # Ry pitch of the sole: positive toe down

    def pitch(qq: np.ndarray, fid: int) -> float:
        pin.framesForwardKinematics(model, data, qq)
        R = data.oMf[fid].rotation
        return math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))

    for sole in (robot.left_sole, robot.right_sole):
        fid = model.getFrameId(sole)
        j = int(model.frames[fid].parentJoint)
        while j > 1:
            iq = model.joints[j].idx_q
            dq = q.copy()
            dq[iq] += 1e-4
            gain = (pitch(dq, fid) - pitch(q, fid)) / 1e-4
            if abs(gain) > 0.9:
                q[iq] += (goal - pitch(q, fid)) / gain
                break
            j = int(model.parents[j])
    return q


def _physics(sc: WalkSpec, robot, terrain=None):
    """The MuJoCo model of the robot (collision geoms, floating base, servos of its
    profile) with the push object, the terrain, friction and mass scale of the spec."""
    from robust_mpc.physics.model import ProjectileSpec
    from robust_mpc.robots.physics import physics_model

    projectile = ProjectileSpec(mass=sc.push.mass) if sc.push.kind == "projectile" else None
    return physics_model(
        robot,
        timestep=sc.plant.physics_dt,
        projectile=projectile,
        terrain=terrain,
        friction=sc.terrain.friction,
        mass_scale=sc.plant.mass_scale,
    )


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
        weights=IKWeights(
            torso=sc.ik.torso_weight, posture=sc.ik.posture_weight, feet=sc.ik.feet_weight
        ),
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
    phase = sc.push.phase_point(plan)  # None: at push.time; else it follows the walk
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
                phase=phase,
            )
        )
    elif sc.push.kind == "impulse":
        pushes.append(
            ImpulsePush(
                t=t_push,
                impulse=(float(sc.push.impulse * d[0]), float(sc.push.impulse * d[1]), 0.0),
                body=body,
                phase=phase,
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
        posture=sc.posture,
        torque_feedforward=torque_ff,
        sole_correction=sc.ik.sole_correction,
        sole_correction_limit=sc.ik.sole_correction_limit,
        swing_tilt=(
            sc.ik.swing_roll_gain,
            sc.ik.swing_pitch_gain,
            sc.ik.swing_tilt_deadband,
            sc.ik.swing_tilt_ramp,
            sc.ik.swing_tilt_leak,
        ),
        touchdown_wait=sc.gait.touchdown_wait,
        heading_tasks=_heading_tasks(ik),
        sensing=sensing,
        terrain=sim.physics.terrain,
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
    out = walk_metrics(
        log,
        Ts=sc.generator.Ts,
        wall=wall,
        spec=sc.to_dict(),
        fall_height=sc.plant.fall_height,
        generator=ctx.generator,
        robot_model=ctx.robot.model,
    )
    out["perturbations"] = perturbations(ctx)
    out["outcome"] = outcome(log, out, terrain=ctx.physics.terrain)
    return out


def perturbations(ctx: Context) -> dict:
    """Every perturbation of the walk (terrain, friction, mass scale, the sensor fields of
    the spec when it has them), SI units with the unit in the names."""
    sc, physics = ctx.spec, ctx.physics
    out = physics.terrain.describe()
    if sc.terrain.floor_step != 0.0:
        at = sc.terrain.floor_step_at
        out["floor_step_at"] = len(ctx.plan.footsteps) // 2 if at is None else at
    out["friction"] = float(physics.contact.friction[0])
    out["mass_scale"] = float(sc.plant.mass_scale)
    out["robot_mass_kg"] = physics.robot_mass
    out["push"] = sc.push.kind
    sensors = getattr(sc, "sensors", None)
    if sensors is not None:
        for key in ("noise_scale", "delay"):
            if hasattr(sensors, key):
                out[f"sensor_{key}" + ("_s" if key == "delay" else "")] = getattr(sensors, key)
    return out


def outcome(log, m: dict, *, terrain=None) -> dict:
    """The outcome of a walk: fallen, fall time [s] and reason, final pose error [m, deg],
    the largest slip of a stance foot [mm]
    (:func:`~robust_mpc.locomotion.recorder.stance_slip_mm`), the lowest pelvis height
    above the ground under it [m] (``terrain``: the walk's
    :class:`~robust_mpc.physics.terrain.Terrain`, None: the floor ``z = 0``)."""
    from robust_mpc.locomotion.recorder import stance_slip_mm

    base = np.asarray(log.base_pose)[:, :3]
    ground = 0.0 if terrain is None else terrain.height_at(base[:, 0], base[:, 1])
    return {
        "pelvis_height_above_ground_min_m": float(np.nanmin(base[:, 2] - ground)),
        "fallen": bool(log.fallen),
        "fall_time_s": log.fall_time,
        "fall_reason": log.fall_reason,
        "final_position_error_m": m.get("final_position_error_m"),
        "final_heading_error_deg": m.get("final_heading_error_deg"),
        "stance_slip_max_mm": stance_slip_mm(log),
    }
