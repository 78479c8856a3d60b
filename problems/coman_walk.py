"""COMAN walking in MuJoCo with online step adaptation and push recovery (paper section 4.2).

The default scenario (``robust-mpc walk``): COMAN (our description, 28.9 kg), the paper's
gait (step length 0.25 m, step cycle 0.6 s, 25 % double support, Ts = 5 ms), 16 steps
(about 10 s of walking), Robust EPSAC on the cart-table (N2 = 400, Nu = 10) with the preview
controller's roll-out as base input and the eq. (16) saturation, DCM step adaptation, and
the paper's push: a 0.5 kg ball at 11 m/s hitting the back of the torso mid-walk.

Heights. The COM is kept 0.50 m above the sole (knees bent 59 degrees; 0.41 m above the
ankle axes, the paper's zc in the reading of ``docs/robots_kinematics_replay.md``). The
cart-table model uses ``zc = 0.50`` m, the COM height above the floor, because the
measured CoP lives on the floor (``zc_model`` selects another value, e.g. 0.41).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robust_mpc.exceptions import ProblemDefinitionError

__all__ = [
    "WalkScenario",
    "DEFAULT",
    "build",
    "run",
    "metrics",
    "CONTROLLERS",
    "PELVIS_HEIGHT_THRESHOLD",
    "SERVO_GAINS",
    "CONTACT",
]

CONTROLLERS = ("robust-epsac", "epsac", "preview")

#: the robot counts as fallen when the pelvis (base) origin is below this height [m]
#: (nominal 0.459 m in the half sitting with the COM 0.50 m above the sole)
PELVIS_HEIGHT_THRESHOLD = 0.30


def _servo_gains():
    from robust_mpc.physics.model import ServoGains

    # legs stiff, upper body softer; armature ~ rotor inertia x gear ratio^2
    return ServoGains(
        kp=1500.0,
        kd=30.0,
        armature=0.1,
        damping=0.5,
        overrides={
            "Waist": (800.0, 20.0),
            "RSh": (300.0, 6.0),
            "LSh": (300.0, 6.0),
            "RElb": (300.0, 6.0),
            "LElb": (300.0, 6.0),
        },
    )


def _contact():
    from robust_mpc.physics.model import ContactParameters

    return ContactParameters()


SERVO_GAINS = _servo_gains
CONTACT = _contact


@dataclass(frozen=True)
class WalkScenario:
    """Everything that defines a walking episode.

    Parameters
    ----------
    robot : str, registry name (only ``"coman"`` has the physics description)
    n_steps : int, advancing steps of the plan (16: about 10 s)
    step_length, step_width : [m]; ``step_width=None`` uses the nominal feet distance
    step_cycle : [s]
    swing_height : [m]
    com_height : COM height above the sole [m]
    zc_model : cart-table height of the generator [m]
    Ts : control period [s]; ``physics_dt`` physics step [s]
    controller : "robust-epsac", "epsac" or "preview"
    epsac_base : "preview", "shifted" or "hold" (EPSAC base input)
    N2, Nu : EPSAC horizons
    adaptation : bool, DCM step adaptation
    feedback_position, feedback_velocity : COM feedback gains per tick
    push : "projectile", "impulse" or "none"
    push_time : time the push arrives [s]
    push_height : height of the projectile path / impulse point above the floor [m]
        (None: the middle of the torso box)
    push_speed, push_mass : projectile [m/s], [kg]
    push_impulse : impulse magnitude [N s] (impulse mode)
    push_direction : horizontal direction of the push (+x = from behind)
    duration : [s], None = the plan's duration
    torque_feedforward : bool, servo torque feed-forward from the inverse dynamics of the
        commanded motion (:class:`~robust_mpc.kinematics.dynamics.TorqueFeedForward`)
    feedforward_accel_filter : low-pass time constant of its accelerations [s]
    sole_correction : gain of the compensation of the IK's horizontal sole residual (0: off;
        see :class:`~robust_mpc.locomotion.Walker`)
    """

    robot: str = "coman"
    n_steps: int = 16
    step_length: float = 0.25
    step_width: float | None = None
    step_cycle: float = 0.6
    swing_height: float = 0.04
    com_height: float = 0.50
    zc_model: float = 0.50
    Ts: float = 0.005
    physics_dt: float = 0.001
    controller: str = "robust-epsac"
    epsac_base: str = "preview"
    N2: int = 400
    Nu: int = 10
    adaptation: bool = True
    adaptation_reference: str = "relative"
    adaptation_lateral: bool = True
    adaptation_error_deadband: float = 0.01
    adaptation_baseline: bool = False
    shift_following: bool = True
    feedback_position: float = 0.0
    feedback_velocity: float = 0.0
    push: str = "projectile"
    push_time: float = 5.5
    push_height: float | None = None
    push_speed: float = 11.0
    push_mass: float = 0.5
    push_impulse: float = 5.5
    push_direction: tuple[float, float] = (1.0, 0.0)
    duration: float | None = None
    ik_iterations: int = 2
    ankle_gain: float = 2.0
    ik_posture_weight: float = 1e-3
    ik_torso_weight: float = 1e-1
    ik_pelvis_weight: float = 1e-1
    torque_feedforward: bool = True
    feedforward_accel_filter: float = 0.02
    sole_correction: float = 1.0

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ProblemDefinitionError(
                f"controller must be one of {CONTROLLERS} (got {self.controller!r})"
            )
        if self.push not in ("projectile", "impulse", "none"):
            raise ProblemDefinitionError(
                f"push must be 'projectile', 'impulse' or 'none' (got {self.push!r})"
            )
        if self.robot != "coman":
            raise ProblemDefinitionError(
                f"robot must be 'coman' for physics walking (got {self.robot!r}): the other "
                "registry robots have no MuJoCo description here"
            )
        if not 0 < self.physics_dt <= 0.001 + 1e-12:
            raise ProblemDefinitionError(
                f"physics_dt must be in (0, 1 ms] (got {self.physics_dt!r})"
            )
        if not 0.0 <= self.sole_correction <= 1.0:
            raise ProblemDefinitionError(
                f"sole_correction must be a gain in [0, 1] (got {self.sole_correction!r})"
            )

    def replace(self, **changes: Any) -> WalkScenario:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


DEFAULT = WalkScenario()


@dataclass
class Context:
    """What :func:`build` assembled."""

    scenario: WalkScenario
    robot: Any
    physics: Any
    sim: Any
    ik: Any
    plan: Any
    generator: Any
    walker: Any
    push_height: float
    extras: dict = field(default_factory=dict)


def _make_generator(sc: WalkScenario):
    from robust_mpc.walking.generator import EpsacGenerator, PreviewGenerator

    if sc.controller == "preview":
        return PreviewGenerator(sc.zc_model, sc.Ts)
    return EpsacGenerator(
        sc.zc_model,
        sc.Ts,
        N2=sc.N2,
        Nu=sc.Nu,
        robust=sc.controller == "robust-epsac",
        base=sc.epsac_base,
    )


def build(sc: WalkScenario = DEFAULT) -> Context:
    """Robot, MuJoCo model, simulator, IK, gait plan, generator and the walker."""
    from robust_mpc.physics.sim import Simulator
    from robust_mpc.robots import load

    robot = load(sc.robot, com_height=sc.com_height)
    q0 = np.array(robot.q_nominal)
    data = robot.model.createData()
    plan, com0 = _plan(sc, robot, data, q0)
    physics = _physics(sc, robot.info["params"])
    sim = Simulator(physics)
    jq = _joint_q_index(robot.model, physics.joint_names)
    sim.set_configuration(q0[:3], np.array([q0[6], q0[3], q0[4], q0[5]]), q0[jq])
    ik = _ik(sc, robot, data, q0)
    gen = _make_generator(sc)
    # push height: the middle of the torso collision box
    if sc.push_height is None:
        push_h = float(sim.body_geom_center("DWYTorso")[2])
    else:
        push_h = float(sc.push_height)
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
        pushes=_pushes(sc, push_h),
        torque_ff=_torque_feedforward(sc, robot, physics.joint_names),
    )
    return Context(
        scenario=sc,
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


def _plan(sc: WalkScenario, robot, data, q0: np.ndarray):
    """The nominal gait plan (feet width from the nominal posture unless given) and the
    COM of ``q0``; leaves the frames of ``q0`` in ``data``."""
    import pinocchio as pin

    from robust_mpc.walking.gait import GaitTiming, walking_plan
    from robust_mpc.walking.support import SoleGeometry

    model = robot.model
    pin.framesForwardKinematics(model, data, q0)
    lpos = data.oMf[model.getFrameId(robot.left_sole)].translation.copy()
    rpos = data.oMf[model.getFrameId(robot.right_sole)].translation.copy()
    width = float(lpos[1] - rpos[1]) if sc.step_width is None else float(sc.step_width)
    com0 = pin.centerOfMass(model, data, q0)
    sole = SoleGeometry(
        length=robot.foot_length,
        width=robot.foot_width,
        heel=-float(robot.info["params"].sole_x_min),
    )
    plan = walking_plan(
        sc.n_steps,
        step_length=sc.step_length,
        step_width=width,
        timing=GaitTiming(step_cycle=sc.step_cycle),
        sole=sole,
        swing_height=sc.swing_height,
    )
    return plan, com0


def _physics(sc: WalkScenario, params):
    """The MuJoCo model of COMAN (all collision geoms, floating base) with its servos."""
    from robust_mpc.physics.model import ProjectileSpec, build_model
    from robust_mpc.robots.coman import build_urdf

    projectile = ProjectileSpec(mass=sc.push_mass) if sc.push == "projectile" else None
    return build_model(
        build_urdf(params, collision="all", floating_base=True),
        base_body=params.base_link,
        foot_bodies=("LFoot", "RFoot"),
        timestep=sc.physics_dt,
        servos=_servo_gains(),
        contact=_contact(),
        projectile=projectile,
    )


def _ik(sc: WalkScenario, robot, data, q0: np.ndarray):
    """Whole-body IK with the scenario's weights (and the pelvis orientation task)."""
    from robust_mpc.kinematics.ik import IKWeights, WholeBodyIK

    model = robot.model
    ik = WholeBodyIK(
        model,
        left_sole=robot.left_sole,
        right_sole=robot.right_sole,
        torso=robot.torso,
        q_nominal=q0,
        weights=IKWeights(torso=sc.ik_torso_weight, posture=sc.ik_posture_weight),
    )
    if sc.ik_pelvis_weight > 0:
        # keep the pelvis upright too (the waist joints otherwise let it pitch and roll by
        # ~10 degrees while the torso stays upright): an extra orientation task
        from robust_mpc.kinematics.tasks import FrameOrientationTask

        base_link = robot.info["params"].base_link
        fid = model.getFrameId(base_link)
        pelvis = FrameOrientationTask(
            model,
            base_link,
            target=data.oMf[fid].rotation.copy(),
            weight=sc.ik_pelvis_weight,
        )
        ik.tasks = (*ik.tasks, pelvis)
    return ik


def _pushes(sc: WalkScenario, push_h: float) -> list:
    """The scenario's push (none, a projectile at ``push_h`` [m], or an impulse)."""
    from robust_mpc.locomotion import ImpulsePush, ProjectilePush

    d = np.asarray(sc.push_direction, dtype=float)
    d = d / np.linalg.norm(d)
    pushes: list = []
    if sc.push == "projectile":
        pushes.append(
            ProjectilePush(
                t_hit=sc.push_time,
                height=push_h,
                speed=sc.push_speed,
                direction=(float(d[0]), float(d[1])),
            )
        )
    elif sc.push == "impulse":
        pushes.append(
            ImpulsePush(
                t=sc.push_time,
                impulse=(float(sc.push_impulse * d[0]), float(sc.push_impulse * d[1]), 0.0),
            )
        )
    return pushes


def _torque_feedforward(sc: WalkScenario, robot, joint_names):
    """The servo torque feed-forward of the commanded motion, or None."""
    if not sc.torque_feedforward:
        return None
    from robust_mpc.kinematics.dynamics import TorqueFeedForward

    model = robot.model
    return TorqueFeedForward(
        model,
        (model.getFrameId(robot.left_sole), model.getFrameId(robot.right_sole)),
        [model.joints[model.getJointId(n)].idx_v for n in joint_names],
        sc.Ts,
        accel_filter=sc.feedforward_accel_filter,
    )


def _walker(sc: WalkScenario, *, robot, sim, ik, plan, gen, jq, q0, com_height, pushes, torque_ff):
    """The :class:`~robust_mpc.locomotion.Walker` with the scenario's options."""
    from robust_mpc.locomotion import AdaptationOptions, AnkleCompliance, FeedbackOptions, Walker

    return Walker(
        sim,
        ik,
        plan,
        gen,
        joint_q_index=jq,
        q0=q0,
        com_height=com_height,
        feedback=FeedbackOptions(
            position_gain=sc.feedback_position, velocity_gain=sc.feedback_velocity
        ),
        adaptation=AdaptationOptions(
            enabled=sc.adaptation,
            reference=sc.adaptation_reference,
            lateral=sc.adaptation_lateral,
            error_deadband=sc.adaptation_error_deadband,
            baseline=sc.adaptation_baseline,
            shift_following=sc.shift_following,
        ),
        pushes=pushes,
        fall_height=PELVIS_HEIGHT_THRESHOLD,
        sole_bodies=(robot.left_sole, robot.right_sole),
        ik_iterations=sc.ik_iterations,
        ankle=AnkleCompliance(enabled=sc.ankle_gain > 0, gain=max(sc.ankle_gain, 1e-9)),
        torque_feedforward=torque_ff,
        sole_correction=sc.sole_correction,
    )


def run(sc: WalkScenario = DEFAULT, *, progress=None, on_tick=None):
    """Build and run; returns ``(log, context, wall_seconds)``."""
    import time

    ctx = build(sc)
    t0 = time.perf_counter()
    log = ctx.walker.run(sc.duration, progress=progress, on_tick=on_tick)
    wall = time.perf_counter() - t0
    return log, ctx, wall


def metrics(log, ctx: Context, wall: float) -> dict:
    """The numbers of the success criteria (see ``docs/walking_physics.md``;
    :func:`robust_mpc.locomotion.recorder.walk_metrics`)."""
    from robust_mpc.locomotion.recorder import walk_metrics

    sc = ctx.scenario
    return walk_metrics(
        log,
        Ts=sc.Ts,
        wall=wall,
        scenario=sc.to_dict(),
        pelvis_height_threshold=PELVIS_HEIGHT_THRESHOLD,
        generator=ctx.generator,
        robot_model=ctx.robot.model,
    )
