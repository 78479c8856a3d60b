"""The stages of one control tick of :class:`~robust_mpc.locomotion.walker.Walker`.

Each stage is a small function of explicit inputs (the mutable :class:`WalkState` where a
stage updates the walker's state), testable without a physics engine::

    fire_pushes        launch the projectile / apply the impulse when due
    filter_velocities  30 ms low-pass of the measured COM velocity (and of the model's)
    fall_reason        contact other than the soles, base too low or tilted
    feedback           X <- X + K (X_measured - X) on the cart-table state (open loop)
    measured_state     closed loop: the measured COM state and output the generator sees
    adapt              DCM error, dead bands, freeze time, rate limit (adapt_step), touch-downs
    generate           jerk of the generator; model_step / command_step advance the
                       commanded cart-table state
    swing_commands     the feet at t + Ts, swing re-planned towards the (moved) target
    stabilise          DCM/ZMP stabiliser (:mod:`.stabiliser`): COM, sole height and
                       sole rotation corrections of the IK targets
    ankle              foot damping of the stance ankle (without the stabiliser)
    (ik)               sole targets, IK, sole-residual correction (:mod:`.ik`)
    feed_forward, actuate  torque feed-forward, joint targets, advance the physics

Step adaptation (capture point / DCM). With ``omega = sqrt(g / zc)`` and the DCM
``xi = x + xdot / omega``, holding the ZMP on the stance foot for the time ``T`` left before
touch-down gives ``xi_td = p_s + (xi - p_s) exp(omega T)``. Keeping the nominal DCM offset at
touch-down moves the next footstep by ``exp(omega T) (xi - xi_nom)`` (eq. A2 of
:mod:`robust_mpc.walking.step_adaptation`). A soft dead band ``d`` keeps the nominal gait
when the robot is not disturbed: ``delta <- sign(delta) max(|delta| - d, 0)`` per axis. The
result is clipped in the stance frame by
:class:`~robust_mpc.walking.step_adaptation.StepLimits` and moves the target by at most
``max_rate`` per tick. The following footsteps are translated with the adapted one
(``shift_following``), so the step after it has the nominal length again.

The DCM error compared (:data:`~robust_mpc.walking.spec.ADAPTATION_REFERENCES`):
``"relative"`` (default) the measured DCM relative to the measured stance sole, rotated by
the planned minus the measured sole yaw, minus the model DCM relative to the planned stance
foot (the model velocity through the same low-pass as the measurement): the servos only see
joint angles, so a world offset of the real feet from the plan is no dynamic error;
``"model"`` the measured minus the model DCM in the world; ``"nominal"`` the measured DCM
relative to the measured stance sole minus the nominal gait's DCM relative to the nominal
stance foot. A soft dead band on the DCM error itself (``error_deadband``, before the
``exp(omega T)`` amplification) keeps the undisturbed gait nominal; the learned periodic
baseline (:class:`DcmBaseline`, ``baseline=True``) is off by default."""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import MeasurementError, ProblemDefinitionError
from ..walking.gait import GaitPlan, Phase
from ..walking.spec import ADAPTATION_REFERENCES, AdaptationSpec, AnkleSpec, FeedbackSpec
from ..walking.step_adaptation import (
    StepLimits,
    adapt_next_footstep,
    adapt_step_and_timing,
    crossing_free_width,
    path_correction,
    swing_clearance,
)
from ..walking.support import sole_corners, sole_gap
from .ik import SoleCorrection
from .options import (
    ImpulsePush,
    ProjectilePush,
)
from .swing import GroundFinder, SwingReplanner
from .windows import PlanWindows

__all__ = [
    "WalkState",
    "DcmBaseline",
    "fire_pushes",
    "filter_velocities",
    "fall_reason",
    "feedback",
    "dcm",
    "soft_deadband",
    "dcm_error",
    "adapt_step",
    "adapt_step_timing",
    "path_feedback",
    "crossing_safe",
    "adapt",
    "stepping_record",
    "generate",
    "measured_state",
    "filtered_state",
    "closed_loop_input",
    "command_step",
    "model_step",
    "swing_commands",
    "stance_foot",
    "stabilise",
    "ankle",
    "feed_forward",
    "actuate",
]


@dataclass
class WalkState:
    """The walker's state between ticks.

    Attributes
    ----------
    X : (2, 3) cart-table state ``[x, xdot, xddot]`` per axis
    v_filt, vm_filt : (2,) measured and model COM velocity through the low-pass [m/s]
    plan : current plan; ``plan_committed`` the plan at the start of the current swing
    current_swing : index of the footstep in swing (None in double support)
    tilt : (2, [roll, pitch]) ankle compliance rotations [rad]
    com_offset : (2,) stabiliser offset of the IK's COM target [m]
    sole_height : (2,) stabiliser offset of the sole heights (left, right) [m]
    stance_offset : (2,) measured minus planned stance sole position (held in double
        support) [m]
    sole_offset : (2, 2) horizontal sole target correction [m]
    q_prev_target : (n,) joint targets of the last tick [rad]
    windows : PlanWindows; ``swing`` SwingReplanner; ``baseline`` DcmBaseline
    xi_nominal : (Kn, 2) DCM of the nominal gait per tick [m]
    touchdowns : ``(t, index, x, y)`` of the touch-downs so far
    pushes : the pushes by time; ``done_push`` per push; ``push_info`` their record
    velocity_alpha : gain ``Ts / (tau + Ts)`` of the velocity low-pass
    correction : the sole-residual correction (:class:`~.ik.SoleCorrection`)
    log : per-tick records (:mod:`.recorder`); ``timing`` seconds per stage
    fall_time, fall_reason : set on a fall
    state_error : (2, 3) closed loop: the filtered measured-minus-model state error
        (:func:`filtered_state`)
    capture_gap_max : largest miss of the capture bound by the timing adaptation [m]
    lift_off : ``(j, gap, rn)`` of a lengthened double support before the swing to
        footstep ``j``: the smallest capture gap so far [m] and the model DCM relative to
        the stance foot at the nominal lift-off (2,) [m] (:func:`hold_double_support`)
    ground : the ground under the feet found by touch-down (:class:`~.swing.GroundFinder`)
    push_time : time of the last push the estimator detected [s] (NaN: none)
    """

    X: np.ndarray
    v_filt: np.ndarray
    vm_filt: np.ndarray
    plan: GaitPlan
    plan_committed: GaitPlan
    q_prev_target: np.ndarray
    windows: PlanWindows
    swing: SwingReplanner
    baseline: DcmBaseline
    xi_nominal: np.ndarray
    log: dict[str, np.ndarray]
    pushes: list
    velocity_alpha: float
    correction: SoleCorrection
    done_push: list[bool] = field(default_factory=list)
    current_swing: int | None = None
    tilt: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))
    com_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    sole_height: np.ndarray = field(default_factory=lambda: np.zeros(2))
    stance_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    sole_offset: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))
    touchdowns: list = field(default_factory=list)
    push_info: dict = field(default_factory=dict)
    timing: dict[str, float] = field(
        default_factory=lambda: dict.fromkeys(
            ("plan", "generator", "ik", "feedforward", "physics"), 0.0
        )
    )
    fall_time: float | None = None
    fall_reason: str = ""
    state_error: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    capture_gap_max: float = 0.0
    ground: GroundFinder = field(default_factory=GroundFinder)
    lift_off: tuple[int, float, np.ndarray] | None = None
    push_time: float = math.nan


class DcmBaseline:
    """Learned periodic DCM-error baseline, per foot and per sample of the swing.

    The error pattern of the undisturbed gait (multibody effects the cart-table does not
    model), learned over the previous steps: the first swing of each sample only learns
    (the corrected error is zero), later ones move the baseline by ``rate`` of the new
    error.

    Parameters
    ----------
    n_samples : samples of a swing (longer swings share the last one)
    """

    def __init__(self, n_samples: int) -> None:
        self.n = int(n_samples)
        self.values = np.zeros((2, self.n, 2))
        self.seen = np.zeros((2, self.n), dtype=int)

    def correct(self, raw_error: np.ndarray, *, side: int, sample: int, rate: float):
        """The error minus the baseline of ``(side, sample)`` (2,), and learn it."""
        ib = (side, min(sample, self.n - 1))
        err = raw_error - self.values[ib]
        if self.seen[ib] == 0:
            self.values[ib] = raw_error
        else:
            self.values[ib] += rate * (raw_error - self.values[ib])
        self.seen[ib] += 1
        if self.seen[ib] < 2:
            err = np.zeros(2)
        return err


# ============================================================================ pushes, measure
def fire_pushes(
    sim: Any, pushes: Sequence[Any], done: list[bool], t: float, plan: GaitPlan | None = None
) -> dict:
    """Launch the pushes that are due at ``t`` [s] (``done`` is updated); a push with a
    ``phase`` is due at that phase of ``plan`` (the walk's plan so far; None: its ``t_hit``
    or ``t``). Returns their record (``kind``, times, launch state or impulse)."""
    info: dict = {}
    for i, p in enumerate(pushes):
        if done[i]:
            continue
        due = p.t_hit if isinstance(p, ProjectilePush) else p.t
        if p.phase is not None and plan is not None:
            due = plan.phase_instant(*p.phase)
        if isinstance(p, ProjectilePush) and t >= due - p.flight_time - 1e-9:
            launch = sim.launch_projectile_at(
                p.body,
                height=p.height,
                speed=p.speed,
                direction=p.direction,
                flight_time=p.flight_time,
            )
            info.update(
                {
                    "kind": "projectile",
                    "launch_t": launch["launch_t"],
                    "t_hit_planned": due,
                    "launch_position": launch["launch_position"],
                    "launch_velocity": launch["launch_velocity"],
                    "height": p.height,
                    "speed": p.speed,
                    "mass": launch["mass"],
                    "body": p.body,
                }
            )
            done[i] = True
        elif isinstance(p, ImpulsePush) and t >= due - 1e-9:
            sim.apply_impulse(p.body, p.impulse, duration=p.duration)
            info.update(
                {
                    "kind": "impulse",
                    "t": t,
                    "impulse": list(p.impulse),
                    "body": p.body,
                    "duration": p.duration,
                }
            )
            done[i] = True
    return info


def filter_velocities(
    v_filt: np.ndarray,
    vm_filt: np.ndarray,
    measured: np.ndarray,
    model: np.ndarray,
    alpha: float,
) -> tuple[np.ndarray, np.ndarray]:
    """First-order low-pass (``alpha = Ts / (tau + Ts)``) of the measured COM velocity (2,)
    and, identically, of the model's, so that both carry the same lag [m/s]."""
    return v_filt + alpha * (measured - v_filt), vm_filt + alpha * (model - vm_filt)


def fall_reason(
    meas: Any, *, fall_height: float, fall_tilt: float, ground_height: float = 0.0
) -> str:
    """Why the robot counts as fallen ("" when it does not): a contact other than the soles,
    the base less than ``fall_height`` [m] above the ground under it (at ``ground_height``
    [m], :meth:`~robust_mpc.physics.terrain.Terrain.height_at` of the base), or tilted more
    than ``fall_tilt`` [rad] from the vertical."""
    if meas.other_contact:
        return "contact other than the soles"
    if meas.base_height - ground_height < fall_height:
        return "base too low"
    if meas.base_tilt > fall_tilt:
        return "base tilted"
    return ""


def feedback(
    X: np.ndarray, com: np.ndarray, velocity: np.ndarray, options: FeedbackSpec
) -> np.ndarray:
    """The cart-table state (2, 3) pulled towards the measured COM position ``com[:2]`` and
    (filtered) velocity (2,) by the gains of ``options`` (1: reset to the measurement)."""
    X = X.copy()
    X[:, 0] += options.position_gain * (com[:2] - X[:, 0])
    X[:, 1] += options.velocity_gain * (velocity - X[:, 1])
    return X


def dcm(com: np.ndarray, velocity: np.ndarray, omega: float) -> np.ndarray:
    """Divergent component of motion ``x + xdot / omega`` (2,) [m]."""
    return com[:2] + velocity / omega


# ============================================================================ step adaptation
def soft_deadband(v: np.ndarray, width: float, *, yaw: float = 0.0) -> np.ndarray:
    """``sign(v) max(|v| - width, 0)`` per component of ``v`` (2,) in the frame turned by
    ``yaw`` [rad] (the stance foot's: forward and lateral), returned in the world frame."""
    if yaw == 0.0:
        return np.sign(v) * np.maximum(np.abs(v) - width, 0.0)
    local = _to_frame(v, yaw)
    return _from_frame(np.sign(local) * np.maximum(np.abs(local) - width, 0.0), yaw)


def _to_frame(v: np.ndarray, yaw: float) -> np.ndarray:
    """World vector (2,) in the frame turned by ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1]])


def _from_frame(v: np.ndarray, yaw: float) -> np.ndarray:
    """Vector (2,) of the frame turned by ``yaw`` in the world."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def dcm_error(
    reference: str,
    *,
    xi: np.ndarray,
    xi_nominal: np.ndarray,
    X: np.ndarray,
    vm_filt: np.ndarray,
    omega: float,
    stance_measured: np.ndarray,
    stance_yaw_measured: float | None,
    stance_planned: tuple[float, float, float],
    stance_nominal: np.ndarray,
) -> np.ndarray:
    """The DCM error (2,) [m] the footstep adaptation acts on (module docstring).

    ``stance_measured`` (2,) / ``stance_yaw_measured`` the measured stance sole (yaw None:
    not measured, no rotation), ``stance_planned`` its planned ``(x, y, yaw)``,
    ``stance_nominal`` (2,) the nominal plan's stance foot.
    """
    if reference == "model":
        return xi - (X[:, 0] + X[:, 1] / omega)
    if reference == "relative":
        s_plan = np.array(stance_planned[:2])
        rel = xi - stance_measured
        if stance_yaw_measured is not None:
            dpsi = float(stance_planned[2]) - stance_yaw_measured
            c_, s_ = math.cos(dpsi), math.sin(dpsi)
            rel = np.array([c_ * rel[0] - s_ * rel[1], s_ * rel[0] + c_ * rel[1]])
        return rel - (X[:, 0] + vm_filt / omega - s_plan)
    if reference == "nominal":
        return (xi - stance_measured) - (xi_nominal - stance_nominal)
    raise ProblemDefinitionError(
        f"adaptation reference must be one of {ADAPTATION_REFERENCES} (got {reference!r})"
    )


def adapt_step(
    plan: GaitPlan,
    committed: GaitPlan,
    j: int,
    error: np.ndarray,
    *,
    time_left: float,
    omega: float,
    zc: float,
    footsteps_nominal: np.ndarray,
    options: AdaptationSpec,
    released: bool = False,
) -> GaitPlan:
    """The DCM law on footstep ``j`` (in swing): ``plan`` with footstep ``j`` moved towards
    the committed stance foot plus the nominal step plus ``exp(omega T) error`` (soft dead
    band ``deadband`` and ``lateral`` in the stance foot's frame, clipped by ``limits`` in
    that frame), by at most ``max_rate``
    [m] per call; unchanged when disabled, within ``freeze_time`` [s] of the touch-down
    (unless ``released``, a push detected in that window: then sideways only), or for a move
    under 0.5 mm."""
    ad = options
    if not (ad.enabled and (time_left > ad.freeze_time or (released and time_left > 0.0))):
        return plan
    stance = np.array(committed.footsteps[j - 1].pose[:2])
    yaw = committed.footsteps[j - 1].yaw
    fn = _nominal_target(committed, j, footsteps_nominal, options)
    delta = math.exp(omega * time_left) * error
    delta = soft_deadband(delta, ad.deadband, yaw=yaw)
    if not ad.lateral:  # no move across the stance foot's heading
        delta = delta if yaw == 0.0 else _to_frame(delta, yaw)
        delta[1] = 0.0
        delta = delta if yaw == 0.0 else _from_frame(delta, yaw)
    res = adapt_next_footstep(
        np.zeros(2),
        np.zeros(2),
        stance=stance,
        nominal_next=fn,
        time_to_touchdown=0.0,
        zc=zc,
        dcm_offset=-(fn + delta),
        stance_yaw=committed.footsteps[j - 1].yaw,
        limits=_safe_limits(committed, ad),
    )
    target = crossing_safe(committed, j, np.asarray(res.footstep), options=ad)
    cur = np.array(plan.footsteps[j].pose[:2])
    if time_left <= ad.freeze_time:  # released: sideways only
        target = _sideways(committed, j, target, cur)
    step = target - cur
    nrm = float(np.linalg.norm(step))
    if nrm > ad.max_rate:
        step *= ad.max_rate / nrm
    if nrm > 5e-4:
        new = cur + step
        plan = committed.with_footstep(
            j, x=float(new[0]), y=float(new[1]), shift_following=ad.shift_following
        )
    return plan


def _sideways(committed: GaitPlan, j: int, target: np.ndarray, cur: np.ndarray) -> np.ndarray:
    """``target`` (2,) with its forward part (the stance foot's heading) put back to
    ``cur``'s: a released freeze moves a footstep sideways only. Late in a swing the foot
    cannot follow a long forward move, and the next step takes a forward error; a sideways
    one it may not (it cannot cross the stance foot)."""
    yaw = committed.footsteps[j - 1].yaw
    h = np.array([math.cos(yaw), math.sin(yaw)])
    return np.asarray(target, dtype=float) - float(h @ (np.asarray(target) - cur)) * h


def _nominal_target(
    committed: GaitPlan, j: int, footsteps_nominal: np.ndarray, options: AdaptationSpec
) -> np.ndarray:
    """The footstep ``j`` (2,) of no DCM error: the committed plan's (with
    ``shift_following`` it is the committed stance foot plus the nominal step, turned and
    moved by the path feedback), else the stance foot plus the nominal step."""
    if options.shift_following:
        return np.array(committed.footsteps[j].pose[:2])
    stance = np.array(committed.footsteps[j - 1].pose[:2])
    return stance + (footsteps_nominal[j, :2] - footsteps_nominal[j - 1, :2])


def _safe_limits(plan: GaitPlan, options: AdaptationSpec) -> StepLimits:
    """``options.limits`` with the smallest width raised to the crossing-free one."""
    return _crossing_free_limits(plan.sole.width, options)


@functools.lru_cache(maxsize=64)
def _crossing_free_limits(sole_width: float, options: AdaptationSpec) -> StepLimits:
    lim = options.limits
    w = crossing_free_width(lim.min_step_width, sole_width=sole_width, clearance=options.clearance)
    if w <= lim.min_step_width:
        return lim
    return StepLimits(
        max_step_length=lim.max_step_length,
        min_step_length=lim.min_step_length,
        min_step_width=w,
        max_step_width=max(lim.max_step_width, w),
    )


def crossing_safe(
    plan: GaitPlan, j: int, target: np.ndarray, *, options: AdaptationSpec
) -> np.ndarray:
    """``target`` (2,) of footstep ``j``, moved outwards (in the stance frame, by the missing
    gap) while the swing from footstep ``j - 2`` to it would pass the stance sole ``j - 1``
    closer than ``options.clearance``
    (:func:`~robust_mpc.walking.step_adaptation.swing_clearance`, the planner's
    :func:`~robust_mpc.walking.planner.swing_gap` vectorised). Parallel feet at the
    crossing-free width never need it: it is checked only when a turned sole comes near."""
    lift, stance, fj = plan.footsteps[j - 2], plan.footsteps[j - 1], plan.footsteps[j]
    lat = np.array([-math.sin(stance.yaw), math.cos(stance.yaw)]) * fj.side.sign
    out = np.asarray(target, dtype=float)
    # the soles cannot come closer than their lateral distance minus what the turn of
    # either sole brings its corners inwards
    turn = max(abs(lift.yaw - stance.yaw), abs(fj.yaw - stance.yaw))
    reach = plan.sole.width + options.clearance + 2.0 * plan.sole.length * math.sin(min(turn, 1.5))
    lateral = min((out - stance.pose[:2]) @ lat, (np.array(lift.pose[:2]) - stance.pose[:2]) @ lat)
    if lateral >= reach:
        return out
    sole = plan.sole
    box = (-sole.heel, sole.toe, -0.5 * sole.width, 0.5 * sole.width)
    for _ in range(5):
        pose = (float(out[0]), float(out[1]), fj.yaw)
        gap = swing_clearance(lift.pose, stance.pose, pose, sole_box=box)
        if gap >= options.clearance:
            break
        out = out + (options.clearance - gap + 1e-3) * lat
    return out


def path_feedback(
    plan: GaitPlan,
    j: int,
    stance_sole: tuple[np.ndarray, float],
    *,
    footsteps_nominal: np.ndarray,
    options: AdaptationSpec,
) -> GaitPlan:
    """At the lift-off of footstep ``j``: the plan from ``j`` on turned and moved so that the
    robot, drifting like its measured stance sole ``stance_sole`` (position (2,), yaw)
    shows, lands on the nominal footsteps
    (:func:`~robust_mpc.walking.step_adaptation.path_correction`)."""
    pos, yaw = stance_sole
    fs = path_correction(
        plan.footstep_array,
        footsteps_nominal,
        j,
        stance_measured=(float(pos[0]), float(pos[1]), float(yaw)),
        gain=options.path_gain,
        max_shift=options.path_max_shift,
        max_turn=options.path_max_turn,
    )
    if np.allclose(fs[j:], plan.footstep_array[j:], rtol=0.0, atol=1e-9):
        return plan
    return plan.with_poses({i: fs[i] for i in range(j, len(fs))})


#: smallest footstep move [m] the step-and-timing law re-plans for: a re-plan rebuilds the
#: plan and its windows, and the swing re-planner follows a target within this anyway
_REPLAN_MOVE = 2e-3


def _timing_bounds(plan: GaitPlan, j: int, elapsed: float, ad: AdaptationSpec) -> dict:
    """The bounds of :func:`adapt_step_timing`'s problem: remaining swing time, footstep
    box (crossing-free, stance frame), capture box (the next sole shrunk by the margin) and
    the stance sole's ZMP box (the same, about the measured stance sole)."""
    Tss = plan.timing.single_support
    lo = max(min(ad.min_swing_duration, Tss) - elapsed, ad.freeze_time)
    hi = max(max(ad.max_swing_duration or Tss, Tss) - elapsed, ad.freeze_time)
    lim = _safe_limits(plan, ad)
    w0, w1 = lim.min_step_width, lim.max_step_width
    wy = (w0, w1) if plan.footsteps[j].side.sign > 0 else (-w1, -w0)
    sole, m = plan.sole, ad.capture_margin
    box = (-sole.heel + m, sole.toe - m, -0.5 * sole.width + m, 0.5 * sole.width - m)
    return {
        "time_bounds": (lo, hi),
        "step_box": (lim.min_step_length, lim.max_step_length, *wy),
        "capture_box": box,
        "stance_box": box,
    }


def _retimed(dur: float, wanted: float, *, Tss: float, Ts: float) -> float:
    """The swing duration [s] one tick on from ``dur`` towards the ``wanted`` one: a soft
    dead band of two ticks about the nominal ``Tss`` that never moves the touch-down away
    from the wanted time (at the freeze bound the wanted remaining time stays put while the
    swing goes on, and the dead band alone would move the touch-down a tick later every
    tick), then at most two ticks per tick."""
    dev = wanted - Tss
    new = Tss + math.copysign(max(abs(dev) - 2.0 * Ts, 0.0), dev)
    if (new - dur) * (wanted - dur) <= 0.0 or abs(new - dur) <= 0.5 * Ts:
        return dur
    return dur + float(np.clip(new - dur, -2.0 * Ts, 2.0 * Ts))


def adapt_step_timing(
    plan: GaitPlan,
    committed: GaitPlan,
    j: int,
    error: np.ndarray,
    *,
    dcm_model: np.ndarray,
    t: float,
    phase: Phase,
    Ts: float,
    omega: float,
    footsteps_nominal: np.ndarray,
    options: AdaptationSpec,
    released: bool = False,
) -> tuple[GaitPlan, GaitPlan, float]:
    """Footstep ``j`` and the remaining swing time together
    (:func:`~robust_mpc.walking.step_adaptation.adapt_step_and_timing`, stance frame):
    ``dcm_model`` (2,) the model DCM relative to the committed stance foot, ``error`` (2,)
    the DCM error. The step moves by at most ``max_rate`` per tick, the touch-down time by
    at most ``2 Ts``. The timing is searched only when the footstep alone cannot do it (at
    a kinematic limit or outside the capture bound) or the swing is re-timed already.
    Within ``freeze_time`` of the touch-down nothing changes, unless ``released`` (a push
    detected in that window): then the footstep moves sideways and the timing stays.
    Returns the plan, the committed plan (with the new timing) and the capture gap [m]."""
    ad = options
    time_left = phase.t_end - t
    frozen = time_left <= ad.freeze_time
    if not (ad.enabled and (not frozen or (released and time_left > 0.0))):
        return plan, committed, 0.0
    if (
        not np.any(error)
        and plan is committed
        and phase.duration == committed.timing.single_support
    ):
        return plan, committed, 0.0  # undisturbed: the nominal step and timing
    st_ = committed.footsteps[j - 1]
    c, s_ = math.cos(st_.yaw), math.sin(st_.yaw)
    R = np.array([[c, -s_], [s_, c]])
    stance = np.array(st_.pose[:2])
    fn = R.T @ (_nominal_target(committed, j, footsteps_nominal, ad) - stance)
    rn = R.T @ dcm_model
    elapsed = t - phase.t_start
    Tss = committed.timing.single_support
    bounds = _timing_bounds(committed, j, elapsed, ad)
    full = bounds["time_bounds"]
    kw: dict[str, Any] = {
        "time_left": time_left,
        "time_reference": Tss - elapsed,
        "omega": omega,
        "timing_weight": ad.timing_weight,
        "offset_weight": ad.offset_weight,
        "swing_duration": Tss,
    }
    bounds["time_bounds"] = (time_left, time_left)
    res = adapt_step_and_timing(rn + R.T @ error, rn, fn, **kw, **bounds)
    box = np.array(bounds["step_box"]).reshape(2, 2)
    at_limit = np.any(np.isclose(np.asarray(res.step)[:, None], box, rtol=0.0, atol=1e-9))
    if not frozen and (res.capture_gap > 0.0 or at_limit or abs(phase.duration - Tss) > 1e-9):
        # the footstep alone cannot do it (or the swing is re-timed): search the timing
        bounds["time_bounds"] = full
        res = adapt_step_and_timing(rn + R.T @ error, rn, fn, **kw, **bounds)
    d = soft_deadband(np.asarray(res.step) - fn, ad.deadband)
    target = crossing_safe(committed, j, stance + R @ (fn + d), options=ad)
    if frozen:  # released: sideways only, the next step takes the forward error
        target = _sideways(committed, j, target, np.array(plan.footsteps[j].pose[:2]))
    dur = _retimed(phase.duration, elapsed + res.time_left, Tss=Tss, Ts=Ts)
    if dur != phase.duration:
        committed = committed.with_swing_duration(j, dur)
        plan = plan.with_swing_duration(j, dur)
    cur = np.array(plan.footsteps[j].pose[:2])
    step = target - cur
    nrm = float(np.linalg.norm(step))
    if nrm > ad.max_rate:
        step *= ad.max_rate / nrm
    if nrm > _REPLAN_MOVE:
        new = cur + step
        plan = committed.with_footstep(
            j, x=float(new[0]), y=float(new[1]), shift_following=ad.shift_following
        )
    return plan, committed, res.capture_gap


def _lift_off_gap(
    plan: GaitPlan, j: int, r: np.ndarray, rn: np.ndarray, *, omega: float, ad: AdaptationSpec
) -> float:
    """The sideways capture gap [m] of the swing to footstep ``j`` if it lifted off now:
    the problem of :func:`adapt_step_timing` at its lift-off with the ZMP on the stance
    point, for the DCM ``r`` (2,) and the nominal one ``rn`` (2,) relative to the stance
    foot in its frame [m], the sideways error only (the soft dead band ``error_deadband``;
    waiting does not help forward, the next step does)."""
    st_ = plan.footsteps[j - 1]
    c, s_ = math.cos(st_.yaw), math.sin(st_.yaw)
    R = np.array([[c, -s_], [s_, c]])
    Tss = plan.swing_duration(j)
    e = soft_deadband(np.array([0.0, r[1] - rn[1]]), ad.error_deadband)
    res = adapt_step_and_timing(
        rn + e,
        rn,
        R.T @ (np.array(plan.footsteps[j].pose[:2]) - st_.pose[:2]),
        time_left=Tss,
        omega=omega,
        timing_weight=ad.timing_weight,
        offset_weight=ad.offset_weight,
        swing_duration=Tss,
        **{**_timing_bounds(plan, j, 0.0, ad), "stance_box": (0.0, 0.0, 0.0, 0.0)},
    )
    return res.capture_gap


def hold_double_support(
    state: WalkState,
    *,
    phase: Phase,
    t: float,
    Ts: float,
    xi: np.ndarray,
    omega: float,
    options: AdaptationSpec,
) -> None:
    """The double-support timing. At the last tick of a nominal double support: when the
    swing after it could not bring the DCM inside the capture bound sideways whatever its
    footstep and timing (:func:`_lift_off_gap`, against the model DCM now) while the DCM
    ``xi`` (2,) [m] is between the two feet sideways, the double support is lengthened to
    ``max_double_support`` (``state.plan``): the ZMP stays on the foot that lifts off next,
    and the DCM moves towards the stance foot. As soon as the gap is closed or stops
    shrinking, the ZMP moves to the stance foot in a nominal double support and the swing
    starts."""
    ad = options
    if not (ad.enabled and ad.timing and ad.double_support_timing) or phase.label != "double":
        return
    plan = state.plan
    j = phase.contacts[1] + 1  # the swing after this double support reaches footstep j
    nominal = plan.timing.double_support
    longer = phase.duration > nominal + 0.5 * Ts
    if ad.max_double_support < nominal + Ts or not (longer or t + 1.5 * Ts >= phase.t_end):
        return
    if longer and t + nominal >= phase.t_end - 0.5 * Ts:
        return  # released: the ZMP moves to the stance foot
    st_ = plan.footsteps[j - 1]
    c, s_ = math.cos(st_.yaw), math.sin(st_.yaw)
    R = np.array([[c, -s_], [s_, c]])
    r = R.T @ (xi - st_.pose[:2])
    y0 = float(R[:, 1] @ (np.array(plan.footsteps[j - 2].pose[:2]) - st_.pose[:2]))
    inside = min(r[1] - min(y0, 0.0), max(y0, 0.0) - r[1])  # > 0: between the feet
    if not longer:
        rn = R.T @ (state.X[:, 0] + state.vm_filt / omega - st_.pose[:2])
        gap = _lift_off_gap(plan, j, r, rn, omega=omega, ad=ad)
        if gap > 0.0 and inside > 0.0:
            state.plan = plan.with_double_support_duration(j, ad.max_double_support)
            state.lift_off = (j, gap, rn)
        return
    if state.lift_off is None or state.lift_off[0] != j:
        return
    _, prev, rn = state.lift_off
    gap = _lift_off_gap(plan, j, r, rn, omega=omega, ad=ad)
    state.lift_off = (j, min(gap, prev), rn)
    over = abs(r[1]) <= 0.5 * plan.sole.width - ad.capture_margin  # the DCM over the sole
    if (gap <= 0.0 and over) or gap > prev + 1e-3 or inside < 0.0:
        # the ZMP moves to the stance foot from now, in a nominal double support
        state.plan = plan.with_double_support_duration(j, t - phase.t_start + nominal)


def wait_for_touchdown(
    state: WalkState, *, phase: Phase, t: float, Ts: float, forces: np.ndarray, max_wait: float
) -> bool:
    """The lift-off waits for the touch-down. In a double support whose new foot (the one
    whose swing ended at the phase's start) has not touched down yet
    (:meth:`~.swing.GroundFinder.awaiting`: no contact found, its measured normal force
    ``forces`` (2,) [N] at most the threshold), the double support is lengthened to end a
    nominal double support after the next tick, at most ``max_wait`` [s] beyond the nominal
    one: the ZMP reference and bounds stay on the old stance foot until the contact
    (:meth:`~robust_mpc.walking.gait.GaitPlan.with_double_support_duration`) while the
    late foot descends (the ground finder's late descent). A foot that lands late, say
    because the base rolled over the outer edge of the stance sole and lifted it, no longer
    leaves the robot with both feet off the floor. Returns whether the plan changed."""
    if max_wait <= 0.0 or phase.label != "double":
        return False
    plan = state.plan
    j = phase.contacts[1]  # the footstep the last swing reached; the next swing reaches j + 1
    if not 1 <= j <= len(plan.footsteps) - 2:
        return False
    foot = plan.footsteps[j].side.index
    if not state.ground.awaiting(foot, phase.t_start, float(forces[foot])):
        return False
    nominal = plan.timing.double_support
    want = min(t - phase.t_start + Ts + nominal, nominal + max_wait)
    if want <= phase.duration + 1e-9:
        return False
    state.plan = plan.with_double_support_duration(j + 1, want)
    return True


def _move_step(
    state: WalkState,
    j: int,
    err: np.ndarray,
    *,
    phase: Phase,
    t: float,
    Ts: float,
    omega: float,
    zc: float,
    footsteps_nominal: np.ndarray,
    options: AdaptationSpec,
) -> None:
    """The DCM error ``err`` on footstep ``j`` (and the timing with ``options.timing``);
    with ``options.push_release`` a push detected inside this swing's freeze window (its
    last ``freeze_time``) lifts the freeze."""
    frozen_from = max(phase.t_start, phase.t_end - options.freeze_time)
    released = bool(options.push_release and frozen_from <= state.push_time <= t)
    if options.timing:
        s_plan = np.array(state.plan_committed.footsteps[j - 1].pose[:2])
        state.plan, state.plan_committed, gap = adapt_step_timing(
            state.plan,
            state.plan_committed,
            j,
            err,
            dcm_model=state.X[:, 0] + state.vm_filt / omega - s_plan,
            t=t,
            phase=phase,
            Ts=Ts,
            omega=omega,
            footsteps_nominal=footsteps_nominal,
            options=options,
            released=released,
        )
        state.capture_gap_max = max(state.capture_gap_max, gap)
    else:
        state.plan = adapt_step(
            state.plan,
            state.plan_committed,
            j,
            err,
            time_left=phase.t_end - t,
            omega=omega,
            zc=zc,
            footsteps_nominal=footsteps_nominal,
            options=options,
            released=released,
        )


def stepping_record(state: WalkState, plan0: GaitPlan) -> dict:
    """Metrics of the stepping strategy: the swing durations of the final plan and their
    largest change from the nominal one [ms], the largest miss of the capture bound [mm]
    and the smallest gap between the soles of consecutive footsteps of the final plan
    [mm] (crossing-free: at least the clearance)."""
    plan = state.plan
    n = plan.n_steps
    durs = [plan.swing_duration(j) for j in range(2, n + 2)]
    nominal = [plan0.swing_duration(j) for j in range(2, n + 2)]
    corners = [sole_corners(*f.pose, plan.sole) for f in plan.footsteps]
    gaps = [sole_gap(corners[j - 1], corners[j]) for j in range(2, len(corners))]
    return {
        "swing_durations_s": durs,
        "swing_duration_change_max_ms": 1e3
        * max(abs(a - b) for a, b in zip(durs, nominal, strict=True)),
        "capture_gap_max_mm": 1e3 * state.capture_gap_max,
        "adapted_sole_gap_min_mm": 1e3 * min(gaps),
    }


def adapt(
    state: WalkState,
    *,
    phase: Phase,
    t: float,
    Ts: float,
    xi: np.ndarray,
    xi_nominal: np.ndarray,
    stance_sole: tuple[np.ndarray, float] | None,
    footsteps_nominal: np.ndarray,
    options: AdaptationSpec,
    omega: float,
    zc: float,
) -> np.ndarray:
    """The step-adaptation stage at ``t`` [s]: in single support the DCM error (dead band,
    baseline) moves the swing footstep (:func:`adapt_step`; ``state.plan``); at the end of
    a swing its touch-down is recorded. ``stance_sole`` is the measured stance sole
    ``(position (2,), yaw)`` (None: the plan's). Returns the DCM error (2,) (NaN in double
    support)."""
    err = np.full(2, np.nan)
    if phase.swing is not None:
        j = phase.swing[1]
        if state.current_swing != j:
            state.current_swing = j
            if options.enabled and options.path_feedback and stance_sole is not None:
                state.plan = path_feedback(
                    state.plan,
                    j,
                    stance_sole,
                    footsteps_nominal=footsteps_nominal,
                    options=options,
                )
            state.plan_committed = state.plan
        stance = state.plan.footsteps[j - 1]
        s_meas, yaw_meas = (np.array(stance.pose[:2]), None) if stance_sole is None else stance_sole
        raw_err = dcm_error(
            options.reference,
            xi=xi,
            xi_nominal=xi_nominal,
            X=state.X,
            vm_filt=state.vm_filt,
            omega=omega,
            stance_measured=s_meas,
            stance_yaw_measured=yaw_meas,
            stance_planned=stance.pose,
            stance_nominal=footsteps_nominal[j - 1, :2],
        )
        if options.baseline:
            sample = int(round((t - phase.t_start) / Ts))
            err = state.baseline.correct(
                raw_err, side=stance.side.index, sample=sample, rate=options.baseline_rate
            )
        else:
            err = raw_err.copy()
        if options.error_deadband > 0:
            err = soft_deadband(err, options.error_deadband, yaw=stance.yaw)
        _move_step(
            state,
            j,
            err,
            phase=phase,
            t=t,
            Ts=Ts,
            omega=omega,
            zc=zc,
            footsteps_nominal=footsteps_nominal,
            options=options,
        )
    elif state.current_swing is not None:
        # touch-down of current_swing happened at the end of its swing phase
        j = state.current_swing
        fs = state.plan.footsteps[j]
        state.touchdowns.append((phase.t_start, j, float(fs.x), float(fs.y)))
        state.current_swing = None
    if phase.swing is None:
        hold_double_support(state, phase=phase, t=t, Ts=Ts, xi=xi, omega=omega, options=options)
    return err


# ============================================================================ generator
def generate(
    generator: Any,
    X: np.ndarray,
    reference: np.ndarray,
    bounds: np.ndarray,
    *,
    zmp: np.ndarray | None = None,
):
    """Jerk (2,) of the gait generator for the state (2, 3) and the ZMP reference
    (H+1, 2) and bounds (H+1, 4) windows; ``zmp`` (2,) the measured output (None: the
    model ZMP of ``X``)."""
    return generator.jerk(X, reference, bounds, zmp=zmp)


def measured_state(
    meas: Any,
    velocity: np.ndarray,
    X: np.ndarray,
    *,
    model_velocity: np.ndarray,
    zc: float,
    g: float,
    options: FeedbackSpec,
) -> tuple[np.ndarray, np.ndarray]:
    """The closed loop's cart-table state (2, 3) and measured output (2,) [m].

    The state is the measured COM position ``meas.com[:2]``, the velocity of
    ``options.velocity`` (the filtered measured ``velocity`` (2,), or the model's ``X[:, 1]``
    plus ``velocity - model_velocity``, the filtered model velocity: the same low-pass on
    both, so its lag cancels and only the error is fed back) and the acceleration of
    ``options.acceleration``: the model's
    (``X[:, 2]``, the commanded one) or ``g / zc (x - p_CoP)`` of the measured CoP. The
    output is the model ZMP ``x - zc / g xddot`` of that state (``"model-zmp"``) or the
    measured CoP (``"cop"``). Raises :class:`~robust_mpc.exceptions.MeasurementError` for a
    COM or velocity that is not finite or of the wrong shape; a CoP that is not finite (no
    contact) falls back to the model ZMP."""
    com = np.asarray(meas.com, dtype=float)
    vel = np.asarray(velocity, dtype=float)
    if com.shape != (3,) or not np.all(np.isfinite(com)):
        raise MeasurementError(f"meas.com must be 3 finite numbers [m] (got {com!r})")
    if vel.shape != (2,) or not np.all(np.isfinite(vel)):
        raise MeasurementError(f"the COM velocity must be 2 finite numbers [m/s] (got {vel!r})")
    cop = np.asarray(meas.cop, dtype=float)
    has_cop = cop.shape == (2,) and bool(np.all(np.isfinite(cop)))
    Xm = np.empty((2, 3))
    Xm[:, 0] = com[:2]
    if options.velocity == "lag-matched":
        Xm[:, 1] = X[:, 1] + (vel - model_velocity)
    else:
        Xm[:, 1] = vel
    if options.acceleration == "cop" and has_cop:
        Xm[:, 2] = (g / zc) * (com[:2] - cop)
    else:
        Xm[:, 2] = X[:, 2]
    if options.output == "cop" and has_cop:
        return Xm, cop.copy()
    return Xm, Xm[:, 0] - (zc / g) * Xm[:, 2]


def filtered_state(
    X: np.ndarray, Xm: np.ndarray, error: np.ndarray, *, Ts: float, options: FeedbackSpec
) -> tuple[np.ndarray, np.ndarray]:
    """The state the closed-loop generator predicts from (2, 3) and the filtered error.

    The state error ``n = Xm - X`` (measured minus model) is a disturbance of the model
    state; ``C/D = (1 - c q^-1)/(1 - q^-1)`` is its EPSAC disturbance model (integrated
    white noise seen through the robustness filter ``C``), whose optimal predictor
    ``n(t+k|t)`` is the exponential smoothing ``n_f <- c n_f + (1 - c) n`` for every ``k``,
    ``c = tau / (tau + Ts)`` with ``tau = options.error_filter`` [s]. Returns
    ``(X + n_f, n_f)``; ``tau = 0`` gives the measured state itself."""
    tau = options.error_filter
    if tau <= 0.0:
        return Xm, Xm - X
    c = tau / (tau + Ts)
    nf = c * error + (1.0 - c) * (Xm - X)
    return X + nf, nf


def closed_loop_input(
    X: np.ndarray,
    Xm: np.ndarray,
    y: np.ndarray,
    error: np.ndarray,
    *,
    zc: float,
    g: float,
    Ts: float,
    options: FeedbackSpec,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the closed-loop generator gets: ``(state (2, 3), output (2,), filtered error)``.

    ``options.state == "measured"``: the model state realigned on the filtered measured
    state (:func:`filtered_state`), the output of ``options.output`` of that state (the
    model ZMP) or the measured CoP ``y``. ``"model"``: the model's own state ``X`` (the
    commanded one); the measurement enters only through the output (the model ZMP of the
    measured state ``Xm``, or the CoP ``y``) and so through EPSAC's disturbance
    ``n = y - x`` and its model ``C/D``."""
    if options.state == "model":
        return X, (y if options.output == "cop" else Xm[:, 0] - (zc / g) * Xm[:, 2]), error
    Xp, nf = filtered_state(X, Xm, error, Ts=Ts, options=options)
    return Xp, (y if options.output == "cop" else Xp[:, 0] - (zc / g) * Xp[:, 2]), nf


def command_step(
    X: np.ndarray,
    Xm: np.ndarray,
    u: np.ndarray,
    Ad: np.ndarray,
    Bd: np.ndarray,
    *,
    options: FeedbackSpec,
) -> np.ndarray:
    """The commanded cart-table state after the tick (2, 3): the model ``X`` advanced by
    the jerk ``u`` (2,) (``options.command == "model"``, continuous for the IK) or the
    measured state ``Xm`` advanced by it (``"measured"``)."""
    return model_step(Xm if options.command == "measured" else X, u, Ad, Bd)


def model_step(X: np.ndarray, u: np.ndarray, Ad: np.ndarray, Bd: np.ndarray) -> np.ndarray:
    """Cart-table state after one tick of jerk ``u`` (2,): ``X Ad^T + u Bd^T``."""
    return X @ Ad.T + u[:, None] * Bd[:, 0]


# ============================================================================ feet
def swing_commands(
    swing: SwingReplanner,
    plan: GaitPlan,
    phase: Phase,
    feet_position: np.ndarray,
    feet_contact: np.ndarray,
    *,
    t: float,
    Ts: float,
) -> np.ndarray:
    """Commanded sole positions (2, 3) at ``t + Ts``: the plan's ``feet_position``, the
    swing foot re-planned towards its (possibly moved) footstep at the touch-down."""
    cmd = np.empty((2, 3))
    for f in range(2):
        if phase.swing is not None and not feet_contact[f]:
            cmd[f] = swing.command(
                f,
                feet_position[f],
                swinging=True,
                target=plan.footsteps[phase.swing[1]].pose[:2],
                t_touchdown=phase.t_end,
                t=t,
                Ts=Ts,
            )
        else:
            cmd[f] = swing.command(
                f, feet_position[f], swinging=False, target=None, t_touchdown=0.0, t=t, Ts=Ts
            )
    return cmd


def stance_foot(swinging: bool, feet_contact: np.ndarray) -> int | None:
    """The only foot in contact in single support (None otherwise)."""
    if not swinging:
        return None
    left, right = bool(feet_contact[0]), bool(feet_contact[1])
    return 0 if left and not right else (1 if right and not left else None)


def stabilise(stabiliser: Any, meas: Any, **inputs: Any) -> Any:
    """One tick of the DCM/ZMP stabiliser (:class:`~.stabiliser.Stabiliser`, its
    ``update(meas, dcm=, dcm_model=, zmp_model=, feet=, planned_contact=, offset=)``):
    the corrections of the IK targets (:class:`~.stabiliser.StabiliserOutput`)."""
    return stabiliser.update(meas, **inputs)


def ankle(
    tilt: np.ndarray,
    *,
    stance: int | None,
    meas: Any,
    zmp_model: np.ndarray,
    stance_pose: tuple[float, float, float],
    sole_box: tuple[float, float, float, float],
    options: AnkleSpec,
    Ts: float,
) -> np.ndarray:
    """Ankle compliance (:class:`~robust_mpc.walking.spec.AnkleSpec`): the new rotations (2, [roll,
    pitch]) [rad] from the measured CoP against the model ZMP (2,) in the frame of the
    loaded ``stance`` foot at ``stance_pose`` (planned ``(x, y, yaw)``), the model ZMP
    clipped to the sole's ``local_box`` shrunk by the margin; the other foot leaks back."""
    ank = options
    tilt = np.array(tilt, dtype=float)
    for f in range(2):
        if (
            f == stance
            and np.all(np.isfinite(meas.cop))
            and meas.foot_forces[f] > 0.5 * meas.normal_force
        ):
            fx, fy, fyaw = (float(v) for v in stance_pose)
            c, s_ = math.cos(fyaw), math.sin(fyaw)
            rot = np.array([[c, s_], [-s_, c]])
            zdes = rot @ (zmp_model - np.array([fx, fy]))
            lo_x, hi_x, lo_y, hi_y = sole_box
            zdes[0] = min(max(zdes[0], lo_x + ank.margin), hi_x - ank.margin)
            zdes[1] = min(max(zdes[1], lo_y + ank.margin), hi_y - ank.margin)
            e = rot @ (meas.cop - np.array([fx, fy])) - zdes
            tilt[f, 1] += Ts * (-ank.gain * e[0] - tilt[f, 1] / ank.leak)
            tilt[f, 0] += Ts * (ank.gain * e[1] - tilt[f, 0] / ank.leak)
            np.clip(tilt[f], -ank.max_angle, ank.max_angle, out=tilt[f])
        else:
            tilt[f] -= Ts * tilt[f] / ank.leak
    return tilt


# ============================================================================ actuation
def feed_forward(torque_ff: Any, q: np.ndarray, zmp_model: np.ndarray) -> np.ndarray | None:
    """Joint torques (n,) [N m] of the commanded motion (double support split by the model
    ZMP), or None without a feed-forward."""
    if torque_ff is None:
        return None
    return torque_ff(q, zmp_model)


def actuate(
    sim: Any, q_target: np.ndarray, q_prev_target: np.ndarray, tau: Any, *, Ts: float
) -> np.ndarray:
    """Joint targets (velocity: their difference over ``Ts``) and torque to the servos, one
    tick of physics; returns the targets (the next tick's previous ones)."""
    sim.set_targets(q_target, (q_target - q_prev_target) / Ts, torque=tau)
    q_prev = q_target.copy()
    sim.advance(Ts)
    return q_prev
