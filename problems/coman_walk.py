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
        see :class:`~robust_mpc.walking.online.OnlineWalker`)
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
    from robust_mpc.walking.generator import CartTableGenerator

    if sc.controller == "preview":
        return CartTableGenerator(sc.zc_model, sc.Ts, kind="preview", saturation="none")
    # Robust EPSAC (or EPSAC), preview base, soft support bounds in the QP, eq. (16)
    return CartTableGenerator(
        sc.zc_model,
        sc.Ts,
        kind=sc.controller,
        base=sc.epsac_base,
        zmp_bounds="support",
        bound_constraints="soft",
        saturation="eq16",
        N2=sc.N2,
        Nu=sc.Nu,
    )


def build(sc: WalkScenario = DEFAULT) -> Context:
    """Robot, MuJoCo model, simulator, IK, gait plan, generator and the online walker."""
    import pinocchio as pin
    from robust_mpc.robots import load
    from robust_mpc.robots.coman import build_urdf

    from robust_mpc.kinematics.ik import IKWeights, WholeBodyIK
    from robust_mpc.physics.model import ProjectileSpec, build_model
    from robust_mpc.physics.sim import Simulator
    from robust_mpc.walking.gait import GaitTiming, walking_plan
    from robust_mpc.walking.online import (
        AdaptationOptions,
        AnkleCompliance,
        FeedbackOptions,
        ImpulsePush,
        OnlineWalker,
        ProjectilePush,
    )
    from robust_mpc.walking.support import SoleGeometry

    robot = load(sc.robot, com_height=sc.com_height)
    params = robot.info["params"]
    model = robot.model
    q0 = np.array(robot.q_nominal)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    lpos = data.oMf[model.getFrameId(robot.left_sole)].translation.copy()
    rpos = data.oMf[model.getFrameId(robot.right_sole)].translation.copy()
    width = float(lpos[1] - rpos[1]) if sc.step_width is None else float(sc.step_width)
    com0 = pin.centerOfMass(model, data, q0)
    sole = SoleGeometry(
        length=robot.foot_length, width=robot.foot_width, heel=-float(params.sole_x_min)
    )
    plan = walking_plan(
        sc.n_steps,
        step_length=sc.step_length,
        step_width=width,
        timing=GaitTiming(step_cycle=sc.step_cycle),
        sole=sole,
        swing_height=sc.swing_height,
    )
    projectile = ProjectileSpec(mass=sc.push_mass) if sc.push == "projectile" else None
    physics = build_model(
        build_urdf(params, collision="all", floating_base=True),
        base_body=params.base_link,
        foot_bodies=("LFoot", "RFoot"),
        timestep=sc.physics_dt,
        servos=_servo_gains(),
        contact=_contact(),
        projectile=projectile,
    )
    sim = Simulator(physics)
    jq = np.array([model.joints[model.getJointId(n)].idx_q for n in physics.joint_names])
    sim.set_configuration(q0[:3], np.array([q0[6], q0[3], q0[4], q0[5]]), q0[jq])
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

        fid = model.getFrameId(params.base_link)
        pelvis = FrameOrientationTask(
            model,
            params.base_link,
            target=data.oMf[fid].rotation.copy(),
            weight=sc.ik_pelvis_weight,
        )
        ik.tasks = (*ik.tasks, pelvis)
    gen = _make_generator(sc)
    # push height: the middle of the torso collision box
    if sc.push_height is None:
        mj = sim._mj
        bid = mj.mj_name2id(physics.model, mj.mjtObj.mjOBJ_BODY, "DWYTorso")
        g = [i for i in range(physics.model.ngeom) if physics.model.geom_bodyid[i] == bid][0]
        push_h = float(sim.data.geom_xpos[g][2])
    else:
        push_h = float(sc.push_height)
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
    tff = None
    if sc.torque_feedforward:
        from robust_mpc.kinematics.dynamics import TorqueFeedForward

        tff = TorqueFeedForward(
            model,
            (model.getFrameId(robot.left_sole), model.getFrameId(robot.right_sole)),
            [model.joints[model.getJointId(n)].idx_v for n in physics.joint_names],
            sc.Ts,
            accel_filter=sc.feedforward_accel_filter,
        )
    walker = OnlineWalker(
        sim,
        ik,
        plan,
        gen,
        joint_q_index=jq,
        q0=q0,
        com_height=float(com0[2]),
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
        torque_feedforward=tff,
        sole_correction=sc.sole_correction,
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


def run(sc: WalkScenario = DEFAULT, *, progress=None, on_tick=None):
    """Build and run; returns ``(log, context, wall_seconds)``."""
    import time

    ctx = build(sc)
    t0 = time.perf_counter()
    log = ctx.walker.run(sc.duration, progress=progress, on_tick=on_tick)
    wall = time.perf_counter() - t0
    return log, ctx, wall


def metrics(log, ctx: Context, wall: float) -> dict:
    """The numbers of the success criteria (see ``docs/walking_physics.md``)."""
    sc = ctx.scenario
    t = log.t
    sim_time = float(len(t) * sc.Ts)
    fs, fs0 = log.footsteps, log.footsteps_nominal
    steps_done = [td for td in log.touchdowns]
    viol = log.cop_violation
    ok = np.isfinite(viol)
    outside = ok & (viol > 0.0)
    ds = log.double_support > 0.5
    # transients: the 30 ms after each planned contact change (touch-down or lift-off) and
    # the 0.3 s after the push
    trans = np.zeros(len(t), dtype=bool)
    for td in log.touchdowns:
        trans |= (t >= td[0]) & (t < td[0] + 0.03)
    contact = np.asarray(log.contact_planned)
    if len(t) > 1:
        changed = np.flatnonzero(np.any(contact[1:] != contact[:-1], axis=1)) + 1
        for k in changed:
            trans |= (t >= t[k]) & (t < t[k] + 0.03)
    tp = log.push.get("hit_t", log.push.get("t"))
    if tp is not None:
        trans |= (t >= tp) & (t < tp + 0.3)
    lengths = np.diff(fs[:, 0])
    lengths0 = np.diff(fs0[:, 0])
    changes = lengths - lengths0
    first_pushed = None
    if tp is not None:
        for td in log.touchdowns:
            if td[0] > tp:
                first_pushed = td[1]
                break
    margin = log.cop_edge_margin
    # the support polygon as the robot stands: the soles in planned contact at their
    # measured poses (``cop_violation`` above compares with the plan's world poses, which
    # the real feet drift away from; see docs/walking_physics.md)
    sup = log.support_violation
    sup_ok = np.isfinite(sup)
    sup_out = sup_ok & (sup > 0.0)
    # tilt of the main stance sole (carrying more than half the load): a rolling foot
    forces = np.asarray(log.foot_forces)
    tilt = np.asarray(log.sole_tilt)
    total = forces.sum(axis=1)
    main = (forces > 0.5 * total[:, None]) & (total[:, None] > 5.0) & np.isfinite(tilt)
    tilts = tilt[main]
    ss_edge = (~ds) & np.isfinite(margin)
    out = {
        "scenario": sc.to_dict(),
        "fallen": bool(log.fallen),
        "fall_time": log.fall_time,
        "fall_reason": log.fall_reason,
        "simulated_s": sim_time,
        "wall_s": wall,
        "real_time_factor": sim_time / wall if wall > 0 else None,
        "steps_walked": len(steps_done),
        "pelvis_height_min": float(np.nanmin(log.base_height)) if len(t) else None,
        "pelvis_height_threshold": PELVIS_HEIGHT_THRESHOLD,
        "base_tilt_max_deg": float(np.degrees(np.nanmax(log.base_tilt))) if len(t) else None,
        "cop_samples": int(ok.sum()),
        "cop_outside_planned_polygon": int(outside.sum()),
        "cop_outside_planned_polygon_not_transient": int((outside & ~trans).sum()),
        "cop_outside_max_mm": float(1e3 * np.nanmax(viol)) if ok.any() else None,
        "cop_outside_max_not_transient_mm": float(
            1e3 * np.max(np.where(outside & ~trans, viol, 0.0))
        )
        if ok.any()
        else None,
        "cop_outside_support_polygon": int(sup_out.sum()),
        "cop_outside_support_polygon_not_transient": int((sup_out & ~trans).sum()),
        "cop_outside_support_polygon_max_mm": float(1e3 * np.max(np.where(sup_ok, sup, -np.inf)))
        if sup_ok.any()
        else None,
        "cop_outside_support_polygon_max_not_transient_mm": float(
            1e3 * np.max(np.where(sup_out & ~trans, sup, 0.0))
        )
        if sup_ok.any()
        else None,
        "cop_edge_margin_min_mm": float(1e3 * np.nanmin(margin))
        if np.isfinite(margin).any()
        else None,
        "single_support_samples": int(ss_edge.sum()),
        "single_support_cop_within_2mm_of_edge": int((margin[ss_edge] < 2e-3).sum()),
        "stance_sole_tilt_max_deg": float(np.degrees(tilts.max())) if tilts.size else None,
        "stance_sole_tilt_p99_deg": float(np.degrees(np.percentile(tilts, 99)))
        if tilts.size
        else None,
        "cop_tracking_rms_mm": [
            float(1e3 * np.sqrt(np.nanmean((log.cop[:, i] - log.zmp_reference[:, i]) ** 2)))
            for i in range(2)
        ],
        "com_tracking_rms_mm": [
            float(1e3 * np.sqrt(np.nanmean((log.com[:, i] - log.com_model[:, i, 0]) ** 2)))
            for i in range(2)
        ],
        "joint_tracking_rms_deg": float(
            np.degrees(np.sqrt(np.nanmean((log.q_target - log.q_measured) ** 2)))
        ),
        "joint_tracking_max_deg": float(
            np.degrees(np.nanmax(np.abs(log.q_target - log.q_measured)))
        ),
        "step_lengths": lengths.tolist(),
        "step_lengths_nominal": lengths0.tolist(),
        "step_length_change_max": float(np.max(np.abs(changes))) if len(changes) else 0.0,
        "first_step_after_push": first_pushed,
        "step_widths": np.abs(np.diff(fs[:, 1])).tolist(),
        "push": log.push,
        "timing_s": log.timing,
        "ms_per_tick": {
            k: 1e3 * v / max(1, log.timing["ticks"])
            for k, v in log.timing.items()
            if k not in ("ticks", "plan_evaluations")
        },
        "real_time_factor_loop": (sim_time / log.timing["loop"])
        if log.timing.get("loop")
        else None,
        "generator": log.info.get("generator"),
    }
    out.update(_measured_footsteps(log))
    out["zmp_by_phase_mm"] = _zmp_by_phase(log, ctx)
    gen = ctx.generator
    for key in ("saturated", "fallbacks"):
        if hasattr(gen, key):
            out[f"generator_{key}"] = int(getattr(gen, key))
    if first_pushed is not None:
        # steps of the walk after the push and their change from nominal
        idx = np.arange(len(changes))
        after = idx >= first_pushed - 1
        out["step_length_changes_after_push"] = changes[after].tolist()
        rec = None
        for i in range(first_pushed, len(changes)):
            if np.all(np.abs(changes[i:]) < 0.02):
                rec = i - first_pushed + 1
                break
        out["steps_to_recover"] = rec
    return out


def _measured_footsteps(log) -> dict:
    """Where the feet really landed (:meth:`WalkLog.measured_footsteps`), their error from
    the final plan [mm] and the measured step lengths [m]."""
    measured = log.measured_footsteps()
    fs = log.footsteps
    idx = list(measured)
    err = [(1e3 * (measured[j][:2] - fs[j, :2])).tolist() for j in idx]
    lengths = [
        float(measured[j][0] - measured[j - 1][0]) for j in idx if j >= 2 and j - 1 in measured
    ]
    return {
        "footsteps_measured": [[j, *measured[j].tolist()] for j in idx],
        "footstep_placement_error_mm": err,
        "footstep_placement_error_last_mm": err[-1] if err else None,
        "step_lengths_measured": lengths,
    }


def _zmp_by_phase(log, ctx: Context) -> dict:
    """Where the CoP error comes from, per support phase: the whole-body ZMP of the
    commanded motion (IK configurations, :func:`robust_mpc.kinematics.multibody_zmp`)
    against the cart-table model's ZMP, and the measured CoP against both. Median of the
    absolute difference, mean and RMS per axis [mm], the 0.1 s at either end left out."""
    from robust_mpc.kinematics import multibody_zmp

    q = np.asarray(log.data["q"])
    K = len(q)
    if K < 60:
        return {}
    mb = multibody_zmp(ctx.robot.model, q, ctx.scenario.Ts).zmp
    model_zmp = np.asarray(log.zmp_model)
    cop = np.asarray(log.cop)
    ds = np.asarray(log.double_support) > 0.5
    keep = np.zeros(K, dtype=bool)
    keep[20 : K - 20] = True
    out: dict = {}
    for name, diff in (
        ("multibody_commanded_minus_model", mb - model_zmp),
        ("cop_minus_model", cop - model_zmp),
        ("cop_minus_multibody_commanded", cop - mb),
    ):
        out[name] = {}
        for phase, mask in (("single_support", keep & ~ds), ("double_support", keep & ds)):
            d = diff[mask & np.all(np.isfinite(diff), axis=1)]
            if not len(d):
                continue
            out[name][phase] = {
                "median_abs": (1e3 * np.median(np.abs(d), axis=0)).tolist(),
                "mean": (1e3 * d.mean(axis=0)).tolist(),
                "rms": (1e3 * np.sqrt((d**2).mean(axis=0))).tolist(),
                "samples": int(len(d)),
            }
    return out
