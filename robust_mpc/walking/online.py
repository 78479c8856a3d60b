"""Online walking: a cart-table gait generator closed on the measured COM, step adaptation,
swing re-planning and whole-body IK, driving a physics simulation.

One control tick (period ``Ts``, 5 ms) of :class:`OnlineWalker`::

    measure        COM position/velocity and CoP from the simulator
    feedback       X <- X + K (X_measured - X) on the cart-table state (position, velocity)
    step adaptation  (single support, not in the last ``freeze_time``)
                   f_j* = f_j + exp(omega T) (xi - xi_nom)       (DCM law, see below)
                   plan <- plan.with_footstep(j, f_j*, shift_following=True)
    generator      jerk from the ZMP reference/bounds windows of the (re-planned) plan
                   (preview control, or (Robust) EPSAC with the eq. 16 saturation)
    swing foot     minimum-jerk quintic from the current commanded foot state to the
                   (possibly moved) target at the touch-down time, re-planned every tick
    IK             joints for the COM (model state, constant height) and both soles
    servos         joint targets (ramped over the tick) and velocity feed-forward

Step adaptation (capture point / DCM). With ``omega = sqrt(g / zc)`` and the DCM
``xi = x + xdot / omega``, holding the ZMP on the stance foot for the time ``T`` left before
touch-down gives ``xi_td = p_s + (xi - p_s) exp(omega T)``. Keeping the nominal DCM offset at
touch-down moves the next footstep by ``exp(omega T) (xi - xi_nom)`` (eq. A2 of
:mod:`robust_mpc.walking.step_adaptation`), where ``xi_nom`` is the DCM of the undisturbed
gait (a nominal cart-table run on the nominal plan), both taken relative to their stance
foot, so that adjustments made at earlier touch-downs are no error. A soft dead band ``d`` keeps the nominal gait when the
robot is not disturbed: ``delta <- sign(delta) max(|delta| - d, 0)`` per axis. The result is
clipped in the stance frame by :class:`~robust_mpc.walking.step_adaptation.StepLimits`. The
following footsteps are translated with the adapted one, so the step after it has the
nominal length again: the gait returns to the periodic one.

The DCM error compared (``AdaptationOptions.reference="relative"``, the default) is the
measured DCM relative to the measured stance sole, rotated by the planned minus the measured
sole yaw, minus the model DCM relative to the planned stance foot (the model velocity
through the same 30 ms low-pass as the measurement). The servos only see joint angles, so a
world offset of the real feet from the plan (landing short after a push, slip, a slow turn)
is not a dynamic error; compared in the world (``"model"``), those offsets accumulated into
a 0.1-0.2 m error after the push and pulled the following steps back to ~0 m. A soft dead
band of 1 cm on the DCM error itself (``error_deadband``, before the ``exp(omega T)``
amplification) keeps the undisturbed gait nominal; the learned periodic baseline
(``baseline=True``) is off by default: with the relative error it set up a growing
left/right alternation of the step length (+-0.05 m) without any push.

Everything robot-specific comes in through the objects passed to :class:`OnlineWalker`:
a simulator with the :class:`~robust_mpc.physics.sim.Simulator` interface, a
:class:`~robust_mpc.kinematics.WholeBodyIK`, the map from physics joints to ``q`` indices.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError
from .cart_table import GRAVITY
from .gait import GaitPlan
from .generator import CartTableGenerator, nominal_com_trajectory
from .step_adaptation import StepLimits, adapt_next_footstep
from .support import convex_hull, polygon_violation, sole_corners

__all__ = [
    "SwingReplanner",
    "AdaptationOptions",
    "FeedbackOptions",
    "AnkleCompliance",
    "ProjectilePush",
    "ImpulsePush",
    "WalkLog",
    "OnlineWalker",
    "quintic_to_target",
    "contact_polygon_margins",
]


# ============================================================================ swing feet
def quintic_to_target(p0, v0, a0, target, T: float, t: float):
    """Minimum-jerk quintic from ``(p0, v0, a0)`` to ``(target, 0, 0)`` in ``T``, at time ``t``.

    Returns ``(p, v, a)`` (arrays like ``p0``). Re-planned every tick with a fixed target it
    reproduces the original quintic (Bellman consistency of minimum jerk).
    """
    p0, v0, a0, pf = (np.asarray(z, dtype=float) for z in (p0, v0, a0, target))
    if T <= 1e-9:
        return pf.copy(), np.zeros_like(pf), np.zeros_like(pf)
    t = min(max(t, 0.0), T)
    d = pf - p0 - v0 * T - 0.5 * a0 * T**2
    c3 = (10 * d - 4 * (0 - v0 - a0 * T) * T + 0.5 * (0 - a0) * T**2) / T**3
    c4 = (-15 * d + 7 * (0 - v0 - a0 * T) * T - (0 - a0) * T**2) / T**4
    c5 = (6 * d - 3 * (0 - v0 - a0 * T) * T + 0.5 * (0 - a0) * T**2) / T**5
    p = p0 + v0 * t + 0.5 * a0 * t**2 + c3 * t**3 + c4 * t**4 + c5 * t**5
    v = v0 + a0 * t + 3 * c3 * t**2 + 4 * c4 * t**3 + 5 * c5 * t**4
    a = a0 + 6 * c3 * t + 12 * c4 * t**2 + 20 * c5 * t**3
    return p, v, a


class SwingReplanner:
    """Horizontal swing-foot motion re-planned every tick towards a possibly moving target.

    The height profile stays the plan's (``64 h tau^3 (1 - tau)^3``); the horizontal
    position follows :func:`quintic_to_target` from the commanded state of the previous
    tick, so a target moved mid-swing changes the foot's path smoothly (no jump).
    """

    def __init__(self) -> None:
        self.state: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def command(
        self,
        foot: int,
        plan_feet_pos: np.ndarray,
        *,
        swinging: bool,
        target,
        t_touchdown: float,
        t: float,
        Ts: float,
    ) -> np.ndarray:
        """Commanded position (3,) of ``foot`` at ``t + Ts``.

        ``plan_feet_pos`` is the plan's position at ``t + Ts`` (its z is kept).
        """
        out = np.array(plan_feet_pos, dtype=float)
        if not swinging:
            self.state[foot] = (out[:2].copy(), np.zeros(2), np.zeros(2))
            return out
        p0, v0, a0 = self.state.get(foot, (out[:2].copy(), np.zeros(2), np.zeros(2)))
        p, v, a = quintic_to_target(
            p0, v0, a0, np.asarray(target, dtype=float)[:2], max(t_touchdown - t, 0.0), Ts
        )
        self.state[foot] = (p, v, a)
        out[:2] = p
        return out


# ============================================================================ options
@dataclass(frozen=True)
class AdaptationOptions:
    """Step adaptation (see the module docstring).

    Parameters
    ----------
    enabled : bool
    lateral : bool, also adapt the step width (y)
    deadband : float, soft dead band on the footstep change per axis [m]
    freeze_time : float, no change in the last part of the swing [s]
    limits : StepLimits, in the stance frame
    max_rate : float, largest change of the target per tick [m] (keeps the swing smooth)
    reference : {"relative", "model", "nominal"}, the DCM the measured one is compared
        with: ``"relative"`` the generator's model DCM relative to the planned stance foot
        against the measured DCM relative to the measured stance sole (the default: only
        what the servos control enters); ``"model"`` the model DCM in the world; or the
        nominal gait's DCM relative to the measured stance foot
    shift_following : bool, translate the later footsteps with the adapted one
    baseline : bool, subtract the learned periodic DCM-error baseline
    baseline_rate : float, update rate per step of the learned periodic DCM-error
        baseline (the first swing of each foot only learns)
    error_deadband : float, soft dead band on the DCM error itself, per axis, before the
        ``exp(omega T)`` amplification [m] (keeps the residual of the undisturbed gait
        from moving the steps)
    """

    enabled: bool = True
    lateral: bool = True
    deadband: float = 0.01
    freeze_time: float = 0.12
    limits: StepLimits = field(
        default_factory=lambda: StepLimits(
            max_step_length=0.40, min_step_length=-0.15, min_step_width=0.12, max_step_width=0.30
        )
    )
    max_rate: float = 0.01
    baseline: bool = False
    baseline_rate: float = 0.3
    error_deadband: float = 0.01
    reference: str = "relative"
    shift_following: bool = True


@dataclass(frozen=True)
class FeedbackOptions:
    """Measured-COM feedback into the cart-table state, per tick.

    ``X[0] += position_gain (x_measured - X[0])``, ``X[1] += velocity_gain (v_measured - X[1])``
    (x and y). 0 runs the generator open loop; 1 resets the state to the measurement
    (realigned model).
    """

    position_gain: float = 0.0
    velocity_gain: float = 0.0
    velocity_filter: float = 0.03  # time constant of the measured-velocity low-pass [s]


@dataclass(frozen=True)
class AnkleCompliance:
    """Foot damping control of the stance ankle (a CoP stabiliser for position servos).

    In single support the stance sole's target orientation is rotated by ``(roll, pitch)``
    with ``pitch_dot = -gain e_x - pitch / leak``, ``roll_dot = gain e_y - roll / leak``,
    ``e`` the measured CoP minus the model ZMP clipped to the sole (shrunk by ``margin``),
    in the foot frame: a CoP too far forward lifts the toe, too far out lifts the outer
    edge, which moves the CoP back (the servo's ankle torque changes by ``kp`` times the
    rotation). Otherwise (double support, swing) the rotations leak back to zero.

    Parameters
    ----------
    enabled : bool
    gain : [rad/s per m]
    leak : [s]
    max_angle : [rad]
    margin : [m]
    """

    enabled: bool = True
    gain: float = 5.0
    leak: float = 0.3
    max_angle: float = 0.1
    margin: float = 0.02


@dataclass(frozen=True)
class ProjectilePush:
    """A free body thrown at the robot.

    Parameters
    ----------
    t_hit : float, time of arrival at the target surface [s]
    height : float, height of its path [m]
    speed : float, horizontal speed [m/s] (paper: 11)
    direction : (2,) horizontal direction of flight (+x: from behind, pushing forward)
    body : str, body aimed at (its collision geoms' rear surface)
    flight_time : float, time between launch and arrival [s]
    """

    t_hit: float
    height: float
    speed: float = 11.0
    direction: tuple[float, float] = (1.0, 0.0)
    body: str = "DWYTorso"
    flight_time: float = 0.05


@dataclass(frozen=True)
class ImpulsePush:
    """An applied impulse on a body (constant force over ``duration``).

    ``impulse`` (3,) [N s], at ``t`` [s].
    """

    t: float
    impulse: tuple[float, float, float]
    body: str = "DWYTorso"
    duration: float = 0.01


# ============================================================================ results
@dataclass(frozen=True)
class WalkLog:
    """Per-tick records of a walk (arrays, leading axis time) and events.

    ``t`` (K,), ``com`` (K, 3) measured, ``com_velocity`` (K, 3), ``com_model`` (K, 2, 3)
    cart-table state, ``zmp_model`` (K, 2), ``zmp_reference`` (K, 2), ``cop`` (K, 2)
    measured, ``bounds`` (K, 4), ``cop_violation`` (K,) signed distance of the CoP to the
    planned support polygon (>0 outside), ``cop_edge_margin`` (K,) distance of the CoP
    inside the hull of the feet in contact (measured poses), ``support_violation`` (K,)
    signed distance of the CoP to the hull of the soles in planned contact at their measured
    poses (>0 outside), ``contact_planned`` (K, 2) planned contact flags (1 = in contact),
    ``sole_tilt`` (K, 2) angle of each sole's normal from the vertical [rad],
    ``sole_pose`` (K, 2, 3) measured sole ``(x, y, yaw)``, ``sole_correction`` (K, 2, 2)
    the horizontal offset added to each sole's IK target, ``foot_forces`` (K, 2),
    ``base_height`` (K,), ``base_tilt`` (K,), ``q_target`` / ``q_measured`` (K, n),
    ``feet_command`` (K, 2, 3), ``next_step_length`` (K,) and ``next_step_width`` (K,)
    of the footstep to land next relative to the stance foot, ``dcm`` (K, 2) measured,
    ``dcm_nominal`` (K, 2), ``q`` (K, nq) IK configuration,
    ``footsteps`` (F, 3) final plan, ``footsteps_nominal`` (F, 3), ``touchdowns`` list of
    ``(t, index, x, y)``, ``fallen`` / ``fall_time`` / ``fall_reason``, ``push`` dict,
    ``timing`` dict of seconds spent, ``joint_names``.
    """

    data: dict[str, np.ndarray]
    footsteps: np.ndarray
    footsteps_nominal: np.ndarray
    footstep_sides: np.ndarray
    touchdowns: list
    fallen: bool
    fall_time: float | None
    fall_reason: str
    push: dict
    timing: dict
    joint_names: tuple[str, ...]
    info: dict

    def measured_footsteps(self, settle: float = 0.05) -> dict[int, np.ndarray]:
        """Where the feet really landed: ``{footstep index: measured sole (x, y, yaw)}``.

        Each landed footstep is read ``settle`` seconds into the single support after its
        double support (the foot carries the load by then); footsteps 0 and 1, the initial
        stance, at the first tick. Footsteps without a finite measurement are left out."""
        t = np.asarray(self.data["t"])
        poses = np.asarray(self.data["sole_pose"])
        out: dict[int, np.ndarray] = {}
        if not len(t):
            return out
        side = [0 if s > 0 else 1 for s in self.footstep_sides]
        wait = float(self.info.get("double_support", 0.0)) + settle
        for j in (0, 1):
            if j < len(side) and np.all(np.isfinite(poses[0, side[j]])):
                out[j] = poses[0, side[j]].copy()
        for td in self.touchdowns:
            j = int(td[1])
            k = int(np.searchsorted(t, td[0] + wait))
            if k < len(t) and np.all(np.isfinite(poses[k, side[j]])):
                out[j] = poses[k, side[j]].copy()
        return dict(sorted(out.items()))

    def __getattr__(self, name: str) -> Any:
        d = object.__getattribute__(self, "data")
        if name in d:
            return d[name]
        raise AttributeError(name)


# ============================================================================ plan cache
class PlanWindows:
    """The plan's ZMP reference, ZMP bounds, feet and phase index on the tick grid,
    evaluated in one vectorised call per chunk of ticks and reused until the plan object
    changes (a re-plan) or the window leaves the chunk. Equal to evaluating the plan at
    every tick (tested): the plan is a pure function of time.

    Parameters
    ----------
    Ts : tick period [s]
    horizon : samples after the current one the windows need
    chunk : ticks covered by one evaluation beyond the horizon
    """

    def __init__(self, Ts: float, horizon: int, chunk: int = 200) -> None:
        self.Ts = float(Ts)
        self.H = int(horizon)
        self.chunk = int(chunk)
        self.plan: GaitPlan | None = None
        self.k0 = 0
        self.n = 0
        self.evaluations = 0
        self._hulls: dict[int, np.ndarray] = {}

    def _fill(self, plan: GaitPlan, k: int) -> None:
        n = self.H + self.chunk + 2
        t = (k + np.arange(n)) * self.Ts
        self.ref = plan.zmp_reference(t)
        self.bnd = plan.zmp_bounds(t)
        f = plan.feet(t)
        self.feet_pos, self.feet_yaw, self.feet_contact = f.position, f.yaw, f.contact
        self.phase = plan.phase_index(t)
        if plan is not self.plan:
            self._hulls = {}
        self.plan, self.k0, self.n = plan, int(k), n
        self.evaluations += 1

    def at(self, plan: GaitPlan, k: int) -> int:
        """Offset of tick ``k`` in the arrays (re-evaluates when needed)."""
        if plan is not self.plan or k < self.k0 or k + self.H + 1 >= self.k0 + self.n:
            self._fill(plan, k)
        return k - self.k0

    def windows(self, plan: GaitPlan, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(zmp_reference, zmp_bounds)`` at ticks ``k .. k + horizon``."""
        i = self.at(plan, k)
        return self.ref[i : i + self.H + 1], self.bnd[i : i + self.H + 1]

    def phase_at(self, plan: GaitPlan, k: int):
        i = self.at(plan, k)
        return plan.phases[int(self.phase[i])]

    def feet_at(self, plan: GaitPlan, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(position (2, 3), yaw (2,), contact (2,))`` at tick ``k``."""
        i = self.at(plan, k)
        return self.feet_pos[i], self.feet_yaw[i], self.feet_contact[i]

    def support_violation(self, plan: GaitPlan, k: int, p: np.ndarray) -> float:
        """Signed distance of ``p`` (2,) to the planned support polygon at tick ``k``."""
        i = self.at(plan, k)
        ip = int(self.phase[i])
        hull = self._hulls.get(ip)
        if hull is None:
            ph = plan.phases[ip]
            pts = np.vstack([sole_corners(*plan.footsteps[i].pose, plan.sole) for i in ph.contacts])
            hull = self._hulls[ip] = convex_hull(pts)
        return float(polygon_violation(hull, np.asarray(p, dtype=float)[None])[0])


def contact_polygon_margins(
    cop, foot_forces, sole_poses, contact_planned, sole, *, load_threshold: float = 5.0
) -> tuple[np.ndarray, np.ndarray]:
    """Where the measured CoP lies in the support polygons of the real feet, per sample.

    Parameters
    ----------
    cop : (K, 2) measured centre of pressure [m] (NaN when nothing touches)
    foot_forces : (K, 2) normal force on the left and right sole [N]
    sole_poses : (K, 2, 3) measured ``(x, y, yaw)`` of the left and right sole
    contact_planned : (K, 2) 1 where the plan has the sole in contact
    sole : SoleGeometry
    load_threshold : a sole carrying more than this is in contact [N]

    Returns
    -------
    edge_margin : (K,) distance of the CoP inside the hull of the soles carrying load
        (>= 0 by physics; near 0 the foot is about to roll over that edge)
    support_violation : (K,) signed distance of the CoP to the hull of the soles the *plan*
        has in contact, at their *measured* poses (> 0 outside): the support polygon of the
        gait where the robot really stands. It is positive only when the real contacts
        differ from the planned ones: a foot still loaded after its planned lift-off, or
        one landing before its planned touch-down.
    NaN where the CoP or the poses are not finite.
    """
    cop = np.asarray(cop, dtype=float)
    forces = np.asarray(foot_forces, dtype=float)
    poses = np.asarray(sole_poses, dtype=float)
    contact = np.asarray(contact_planned, dtype=float)
    K = len(cop)
    for name, arr, shape in (
        ("cop", cop, (K, 2)),
        ("foot_forces", forces, (K, 2)),
        ("sole_poses", poses, (K, 2, 3)),
        ("contact_planned", contact, (K, 2)),
    ):
        if arr.shape != shape:
            raise ProblemDefinitionError(f"{name} must have shape {shape} (got {arr.shape})")
    margin = np.full(K, np.nan)
    violation = np.full(K, np.nan)
    for k in range(K):
        if not np.all(np.isfinite(cop[k])) or not np.all(np.isfinite(poses[k])):
            continue
        corners = [sole_corners(*(float(v) for v in poses[k, f]), sole) for f in range(2)]
        loaded = [corners[f] for f in range(2) if forces[k, f] > load_threshold]
        if loaded:
            margin[k] = -float(polygon_violation(convex_hull(np.vstack(loaded)), cop[k][None])[0])
        planned = [corners[f] for f in range(2) if contact[k, f] > 0.5]
        if planned:
            violation[k] = float(
                polygon_violation(convex_hull(np.vstack(planned)), cop[k][None])[0]
            )
    return margin, violation


def fast_ik_solve(ik, q, *, com, left, right, max_iterations: int) -> np.ndarray:
    """``ik.solve(...).q`` without the error report: each iteration's box-bounded QP is
    solved by its unconstrained minimiser when that lies inside the box (then it is the
    QP's solution, the problem being convex), else by the IK's own QP solver."""
    import pinocchio as pin

    ik.set_targets(com=com, left=left, right=right)
    q = np.asarray(q, dtype=float).copy()
    tol = ik.options.step_tolerance
    for _ in range(int(max_iterations)):
        qp = ik.build_qp(q)
        try:
            dv = -np.linalg.solve(qp["H"], qp["g"])
            ok = bool(np.all(dv >= qp["lbx"]) and np.all(dv <= qp["ubx"]))
        except np.linalg.LinAlgError:
            ok = False
        if ok:
            q = pin.integrate(ik.model, q, dv)
        else:
            q, dv = ik.step(q)
        if np.max(np.abs(dv)) < tol:
            break
    return q


# ============================================================================ the loop
class OnlineWalker:
    """The closed loop of the module docstring.

    Parameters
    ----------
    simulator : Simulator-like (``measure``, ``set_targets``, ``advance``, ``t``, pushes)
    ik : WholeBodyIK
    plan : GaitPlan, the nominal plan (footsteps in the world, starting at ``t = 0``)
    generator : CartTableGenerator
    joint_q_index : (n,) int, index in the IK configuration ``q`` of each simulator joint
    q0 : (nq,) initial IK configuration (both soles on the footsteps 0 and 1)
    com_height : float, constant COM height commanded to the IK [m]
    foot_sides : (left index, right index) of the feet in :attr:`GaitPlan.feet` order
        (0, 1 for the gait module's left, right)
    sole_frame_offset : (2,) sole rectangle geometry from the plan is used for polygons
    feedback, adaptation : options
    pushes : sequence of ProjectilePush / ImpulsePush
    fall_height : float, base height under which the robot counts as fallen [m]
    fall_tilt : float, base tilt over which it counts as fallen [rad]
    foot_bodies : (left, right) simulator body names of the feet (for measured poses)
    torque_feedforward : :class:`~robust_mpc.kinematics.dynamics.TorqueFeedForward` or
        None; the servos then get the joint torques of the commanded motion (the IK
        configurations) as a feed-forward, so that they do not have to deflect to produce
        them (a sole carries load when it is within 1 mm of the floor in the IK
        configuration; a double support is split by the model ZMP)
    sole_correction : float in [0, 1], gain per tick of the compensation of the IK's
        horizontal sole residual: the IK is a weighted least-squares compromise with its
        posture task and leaves the soles a few millimetres off their targets (the swing
        sole 5-6 mm short of the plan at touch-down, which the real robot accumulates into a
        drift of the feet from the plan); each tick the last tick's residual (target minus
        the sole's position in the IK solution, x and y) is added to the next targets, an
        integrator that drives the residual to zero. 0 turns it off. The vertical residual is
        left alone (it is the swing foot's clearance).
    sole_correction_limit : bound of each component of the accumulated correction [m]
    """

    def __init__(
        self,
        simulator,
        ik,
        plan: GaitPlan,
        generator: CartTableGenerator,
        *,
        joint_q_index: Sequence[int],
        q0,
        com_height: float,
        feedback: FeedbackOptions | None = None,
        adaptation: AdaptationOptions | None = None,
        pushes: Sequence[ProjectilePush | ImpulsePush] = (),
        fall_height: float = 0.3,
        fall_tilt: float = 0.8,
        foot_bodies: tuple[str, str] = ("LFoot", "RFoot"),
        sole_bodies: tuple[str, str] | None = None,
        ik_iterations: int = 2,
        ankle: AnkleCompliance | None = None,
        fast_ik: bool = True,
        torque_feedforward=None,
        sole_correction: float = 1.0,
        sole_correction_limit: float = 0.02,
    ) -> None:
        sole_correction = float(sole_correction)
        if not 0.0 <= sole_correction <= 1.0:
            raise ProblemDefinitionError(
                f"sole_correction must be a gain in [0, 1] (got {sole_correction})"
            )
        sole_correction_limit = float(sole_correction_limit)
        if not (math.isfinite(sole_correction_limit) and sole_correction_limit > 0.0):
            raise ProblemDefinitionError(
                f"sole_correction_limit must be a positive length [m] (got {sole_correction_limit})"
            )
        self.sole_correction = sole_correction
        self.sole_correction_limit = sole_correction_limit
        self.fast_ik = bool(fast_ik)
        self.torque_ff = torque_feedforward
        self.ankle = ankle or AnkleCompliance()
        self.sim = simulator
        self.ik = ik
        self.plan0 = plan
        self.plan = plan
        self.gen = generator
        self.Ts = generator.Ts
        self.jq = np.asarray(joint_q_index, dtype=int)
        self.q = np.asarray(q0, dtype=float).copy()
        self.com_height = float(com_height)
        self.feedback = feedback or FeedbackOptions()
        self.adaptation = adaptation or AdaptationOptions()
        self.pushes = tuple(pushes)
        self.fall_height = float(fall_height)
        self.fall_tilt = float(fall_tilt)
        self.foot_bodies = foot_bodies
        self.sole_bodies = sole_bodies
        self.ik_iterations = int(ik_iterations)
        self.omega = math.sqrt(GRAVITY / generator.zc)

    # ------------------------------------------------------------------ helpers
    def _foot_pose(
        self, pos: np.ndarray, yaw: float, roll: float = 0.0, pitch: float = 0.0
    ) -> np.ndarray:
        T = np.eye(4)
        c, s = math.cos(yaw), math.sin(yaw)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        cp, sp = math.cos(pitch), math.sin(pitch)
        Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        cr, sr = math.cos(roll), math.sin(roll)
        Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
        T[:3, :3] = Rz @ Ry @ Rx
        T[:3, 3] = pos
        return T

    def _body_rotation(self, name: str) -> np.ndarray:
        mj = self.sim._mj
        return self.sim.data.xmat[
            mj.mj_name2id(self.sim.model, mj.mjtObj.mjOBJ_BODY, name)
        ].reshape(3, 3)

    def _body_yaw(self, name: str) -> float:
        R = self._body_rotation(name)
        return math.atan2(R[1, 0], R[0, 0])

    def _contact_margins(self, data: dict) -> None:
        """``cop_edge_margin`` and ``support_violation`` after the run
        (:func:`contact_polygon_margins`)."""
        margin, violation = contact_polygon_margins(
            data["cop"],
            data["foot_forces"],
            data["sole_pose"],
            data["contact_planned"],
            self.plan.sole,
        )
        data["cop_edge_margin"][:] = margin
        data["support_violation"][:] = violation

    def _measured_hull(self, meas) -> np.ndarray | None:
        if self.sole_bodies is None:
            return None
        pts = []
        for k, nm in enumerate(self.sole_bodies):
            if meas.foot_forces[k] > 5.0:
                p = self.sim.body_position(nm)
                R = self.sim.data.xmat[
                    self.sim._mj.mj_name2id(self.sim.model, self.sim._mj.mjtObj.mjOBJ_BODY, nm)
                ].reshape(3, 3)
                yaw = math.atan2(R[1, 0], R[0, 0])
                pts.append(sole_corners(float(p[0]), float(p[1]), yaw, self.plan.sole))
        if not pts:
            return None
        return convex_hull(np.vstack(pts))

    # ------------------------------------------------------------------ run
    def run(
        self,
        duration: float | None = None,
        *,
        progress: Callable[[float], None] | None = None,
        on_tick: Callable[[float, np.ndarray], None] | None = None,
    ) -> WalkLog:
        """Walk for ``duration`` [s] (default: the plan's duration); stops early on a fall."""
        Ts = self.Ts
        plan = self.plan
        dur = plan.duration if duration is None else float(duration)
        K = int(round(dur / Ts))
        gen = self.gen
        H = gen.horizon
        sim = self.sim
        n = len(self.jq)
        zc = gen.zc
        om = self.omega
        fb = self.feedback
        ad = self.adaptation

        meas = sim.measure()
        X = np.zeros((2, 3))
        X[:, 0] = meas.com[:2]
        com0 = X[:, 0].copy()
        nominal = nominal_com_trajectory(self.plan0, zc=zc, Ts=Ts, com0=com0)
        xi_nom_all = nominal[:, :, 0] + nominal[:, :, 1] / om
        Kn = len(nominal)
        gen.reset(X.copy(), plan.zmp_reference(np.arange(0, H + 1) * Ts))
        swing = SwingReplanner()
        v_filt = meas.com_velocity[:2].copy()
        vm_filt = X[:, 1].copy()  # model velocity through the same low-pass
        alpha_v = Ts / (fb.velocity_filter + Ts) if fb.velocity_filter > 0 else 1.0

        keys = {
            "t": (K,),
            "com": (K, 3),
            "com_velocity": (K, 3),
            "com_model": (K, 2, 3),
            "zmp_model": (K, 2),
            "zmp_reference": (K, 2),
            "cop": (K, 2),
            "bounds": (K, 4),
            "cop_violation": (K,),
            "cop_edge_margin": (K,),
            "foot_forces": (K, 2),
            "base_height": (K,),
            "base_tilt": (K,),
            "q_target": (K, n),
            "q_measured": (K, n),
            "feet_command": (K, 2, 3),
            "next_step_length": (K,),
            "next_step_width": (K,),
            "dcm": (K, 2),
            "dcm_nominal": (K, 2),
            "q": (K, self.q.size),
            "jerk": (K, 2),
            "double_support": (K,),
            "ankle_tilt": (K, 2, 2),
            "dcm_error": (K, 2),
            "base_pose": (K, 7),
            "projectile": (K, 3),
            "sole_pose": (K, 2, 3),
            "torque_ff": (K, n),
            "contact_planned": (K, 2),
            "sole_tilt": (K, 2),
            "support_violation": (K,),
            "sole_correction": (K, 2, 2),
        }
        pw = PlanWindows(Ts, H)
        log = {k: np.full(s, np.nan) for k, s in keys.items()}
        touchdowns: list = []
        plan_committed = plan  # plan at the start of the current swing
        current_swing: int | None = None
        pushes = sorted(self.pushes, key=lambda p: getattr(p, "t_hit", getattr(p, "t", 0.0)))
        done_push = [False] * len(pushes)
        push_info: dict = {}
        fallen, fall_t, reason = False, None, ""
        t_gen = t_ik = t_sim = t_plan = t_ff = 0.0
        q_prev_target = self.q[self.jq].copy()
        k_end = K
        fs_nominal = self.plan0.footstep_array.copy()
        ank = self.ankle
        nb = int(round(self.plan0.timing.single_support / Ts)) + 2
        baseline = np.zeros((2, nb, 2))
        seen = np.zeros((2, nb), dtype=int)
        tilt = np.zeros((2, 2))  # (foot, [roll, pitch]) ankle compliance rotations

        if self.torque_ff is not None:
            self.torque_ff.reset()
        import pinocchio as pin

        sole_offset = np.zeros((2, 2))  # accumulated horizontal sole target correction
        ik_model = self.ik.model
        ik_data = ik_model.createData()
        sole_frames = (self.ik.left_task.frame_id, self.ik.right_task.frame_id)
        t_loop0 = time.perf_counter()
        for k in range(K):
            t = k * Ts
            # ------------------------------------------------ pushes
            for i, p in enumerate(pushes):
                if done_push[i]:
                    continue
                if isinstance(p, ProjectilePush) and t >= p.t_hit - p.flight_time - 1e-9:
                    push_info.update(self._launch(p))
                    done_push[i] = True
                elif isinstance(p, ImpulsePush) and t >= p.t - 1e-9:
                    sim.apply_impulse(p.body, p.impulse, duration=p.duration)
                    push_info.update(
                        {
                            "kind": "impulse",
                            "t": t,
                            "impulse": list(p.impulse),
                            "body": p.body,
                            "duration": p.duration,
                        }
                    )
                    done_push[i] = True
            # ------------------------------------------------ measure
            meas = sim.measure()
            v_filt = v_filt + alpha_v * (meas.com_velocity[:2] - v_filt)
            vm_filt = vm_filt + alpha_v * (X[:, 1] - vm_filt)
            if (
                meas.other_contact
                or meas.base_height < self.fall_height
                or meas.base_tilt > self.fall_tilt
            ):
                fallen, fall_t = True, t
                reason = (
                    "contact other than the soles"
                    if meas.other_contact
                    else "base too low"
                    if meas.base_height < self.fall_height
                    else "base tilted"
                )
                k_end = k
                break
            # ------------------------------------------------ feedback
            X[:, 0] += fb.position_gain * (meas.com[:2] - X[:, 0])
            X[:, 1] += fb.velocity_gain * (v_filt - X[:, 1])
            xi = meas.com[:2] + v_filt / om
            kn = min(k, Kn - 1)
            xi_nom = xi_nom_all[kn]
            # ------------------------------------------------ step adaptation
            t0 = time.perf_counter()
            ph = pw.phase_at(plan, k)
            nxt = plan.next_touchdown(t)
            swinging = ph.swing is not None
            if swinging:
                j = ph.swing[1]
                if current_swing != j:
                    current_swing = j
                    plan_committed = plan
                t_td = ph.t_end
                T_left = t_td - t
                # DCM error relative to the stance foot (measured) against the nominal DCM
                # relative to the nominal stance foot: insensitive to drift of the walk
                side = plan.footsteps[j - 1].side.index
                yaw_meas = None
                if self.sole_bodies is not None:
                    s_meas = sim.body_position(self.sole_bodies[side])[:2]
                    yaw_meas = self._body_yaw(self.sole_bodies[side])
                else:
                    s_meas = np.array(plan.footsteps[j - 1].pose[:2])
                if ad.reference == "model":
                    raw_err = xi - (X[:, 0] + X[:, 1] / om)
                elif ad.reference == "relative":
                    # measured DCM relative to the measured stance sole against the model
                    # DCM relative to the planned stance foot: the servos only see joint
                    # angles, so a world offset of the real feet from the plan (slip,
                    # rolling, landing short after a push) is not a dynamic error
                    # (and in the stance foot's frame: the measured vector is rotated by
                    # the planned minus the measured sole yaw, so a slow turn of the real
                    # walk is no error either; the model velocity goes through the
                    # measurement's low-pass: no lag bias)
                    s_plan = np.array(plan.footsteps[j - 1].pose[:2])
                    rel = xi - s_meas
                    if yaw_meas is not None:
                        dpsi = float(plan.footsteps[j - 1].yaw) - yaw_meas
                        c_, s_ = math.cos(dpsi), math.sin(dpsi)
                        rel = np.array([c_ * rel[0] - s_ * rel[1], s_ * rel[0] + c_ * rel[1]])
                    raw_err = rel - (X[:, 0] + vm_filt / om - s_plan)
                else:
                    raw_err = (xi - s_meas) - (xi_nom - fs_nominal[j - 1, :2])
                # periodic baseline: the error pattern of the undisturbed gait (multibody
                # effects the cart-table does not model), learned per foot and per sample
                # of the swing over the previous steps
                ib = (side, min(int(round((t - ph.t_start) / Ts)), nb - 1))
                if ad.baseline:
                    err = raw_err - baseline[ib]
                    if seen[ib] == 0:
                        baseline[ib] = raw_err
                    else:
                        baseline[ib] += ad.baseline_rate * (raw_err - baseline[ib])
                    seen[ib] += 1
                    if seen[ib] < 2:
                        err = np.zeros(2)
                else:
                    err = raw_err.copy()
                if ad.error_deadband > 0:
                    err = np.sign(err) * np.maximum(np.abs(err) - ad.error_deadband, 0.0)
                log_err = err
                if ad.enabled and T_left > ad.freeze_time:
                    stance = np.array(plan_committed.footsteps[j - 1].pose[:2])
                    fn = stance + (fs_nominal[j, :2] - fs_nominal[j - 1, :2])
                    delta = math.exp(om * T_left) * err
                    delta = np.sign(delta) * np.maximum(np.abs(delta) - ad.deadband, 0.0)
                    if not ad.lateral:
                        delta[1] = 0.0
                    res = adapt_next_footstep(
                        np.zeros(2),
                        np.zeros(2),
                        stance=stance,
                        nominal_next=fn,
                        time_to_touchdown=0.0,
                        zc=zc,
                        dcm_offset=-(fn + delta),
                        stance_yaw=plan_committed.footsteps[j - 1].yaw,
                        limits=ad.limits,
                    )
                    target = np.asarray(res.footstep)
                    cur = np.array(plan.footsteps[j].pose[:2])
                    step = target - cur
                    nrm = float(np.linalg.norm(step))
                    if nrm > ad.max_rate:
                        step *= ad.max_rate / nrm
                    if nrm > 5e-4:
                        new = cur + step
                        plan = plan_committed.with_footstep(
                            j, x=float(new[0]), y=float(new[1]), shift_following=ad.shift_following
                        )
            else:
                log_err = np.full(2, np.nan)
            if not swinging and current_swing is not None:
                # touch-down of current_swing happened at the end of its swing phase
                j = current_swing
                touchdowns.append(
                    (ph.t_start, j, float(plan.footsteps[j].x), float(plan.footsteps[j].y))
                )
                current_swing = None
            ref, bnd = pw.windows(plan, k)
            t_plan += time.perf_counter() - t0
            # ------------------------------------------------ generator
            t0 = time.perf_counter()
            u = gen.jerk(X, ref, bnd)
            t_gen += time.perf_counter() - t0
            # ------------------------------------------------ log (state at t)
            log["t"][k] = t
            log["com"][k] = meas.com
            log["com_velocity"][k] = meas.com_velocity
            log["com_model"][k] = X
            log["zmp_model"][k] = gen.zmp(X)
            log["zmp_reference"][k] = ref[0]
            log["bounds"][k] = bnd[0]
            log["cop"][k] = meas.cop
            log["jerk"][k] = u
            log["double_support"][k] = 0.0 if swinging else 1.0
            if np.all(np.isfinite(meas.cop)):
                log["cop_violation"][k] = pw.support_violation(plan, k, meas.cop)
                if self.sole_bodies is not None:
                    for f_, nm in enumerate(self.sole_bodies):
                        R = self._body_rotation(nm)
                        log["sole_pose"][k, f_, :2] = sim.body_position(nm)[:2]
                        log["sole_pose"][k, f_, 2] = math.atan2(R[1, 0], R[0, 0])
                        log["sole_tilt"][k, f_] = math.acos(min(1.0, max(-1.0, float(R[2, 2]))))
            log["contact_planned"][k] = pw.feet_at(plan, k)[2]
            log["foot_forces"][k] = meas.foot_forces[:2]
            log["base_height"][k] = meas.base_height
            log["base_tilt"][k] = meas.base_tilt
            log["q_measured"][k] = sim.joint_positions()
            bp, bq = sim.base_pose()
            log["base_pose"][k, :3] = bp
            log["base_pose"][k, 3:] = bq
            pp = sim.projectile_position() if hasattr(sim, "projectile_position") else None
            if pp is not None and getattr(sim, "_proj_launched", False):
                log["projectile"][k] = pp
            log["dcm"][k] = xi
            log["dcm_nominal"][k] = xi_nom
            log["dcm_error"][k] = log_err
            if nxt is not None:
                jn = nxt[0]
                log["next_step_length"][k] = plan.footsteps[jn].x - plan.footsteps[jn - 1].x
                log["next_step_width"][k] = abs(plan.footsteps[jn].y - plan.footsteps[jn - 1].y)
            # ------------------------------------------------ model update
            X = X @ gen.model.Ad.T + u[:, None] * gen.model.Bd[:, 0]
            # ------------------------------------------------ feet at t + Ts
            t1 = t + Ts
            feet_position, feet_yaw, feet_contact = pw.feet_at(plan, k + 1)
            cmd = np.empty((2, 3))
            for f in range(2):
                if swinging and not feet_contact[f]:
                    jj = ph.swing[1]
                    cmd[f] = swing.command(
                        f,
                        feet_position[f],
                        swinging=True,
                        target=plan.footsteps[jj].pose[:2],
                        t_touchdown=ph.t_end,
                        t=t,
                        Ts=Ts,
                    )
                else:
                    cmd[f] = swing.command(
                        f,
                        feet_position[f],
                        swinging=False,
                        target=None,
                        t_touchdown=0.0,
                        t=t,
                        Ts=Ts,
                    )
            log["feet_command"][k] = cmd
            # ------------------------------------------------ ankle compliance
            if ank.enabled:
                stance_foot = None
                if swinging:
                    stance_foot = (
                        0
                        if bool(feet_contact[0]) and not bool(feet_contact[1])
                        else (1 if bool(feet_contact[1]) and not bool(feet_contact[0]) else None)
                    )
                for f in range(2):
                    if (
                        f == stance_foot
                        and np.all(np.isfinite(meas.cop))
                        and meas.foot_forces[f] > 0.5 * meas.normal_force
                    ):
                        fx, fy, fyaw = (float(v) for v in plan.footsteps[ph.contacts[0]].pose)
                        c, s_ = math.cos(fyaw), math.sin(fyaw)
                        rot = np.array([[c, s_], [-s_, c]])
                        zdes = rot @ (gen.zmp(X) - np.array([fx, fy]))
                        lo_x, hi_x, lo_y, hi_y = plan.sole.local_box
                        zdes[0] = min(max(zdes[0], lo_x + ank.margin), hi_x - ank.margin)
                        zdes[1] = min(max(zdes[1], lo_y + ank.margin), hi_y - ank.margin)
                        e = rot @ (meas.cop - np.array([fx, fy])) - zdes
                        tilt[f, 1] += Ts * (-ank.gain * e[0] - tilt[f, 1] / ank.leak)
                        tilt[f, 0] += Ts * (ank.gain * e[1] - tilt[f, 0] / ank.leak)
                        np.clip(tilt[f], -ank.max_angle, ank.max_angle, out=tilt[f])
                    else:
                        tilt[f] -= Ts * tilt[f] / ank.leak
            log["ankle_tilt"][k] = tilt
            # ------------------------------------------------ IK
            t0 = time.perf_counter()
            com_t = np.array([X[0, 0], X[1, 0], self.com_height])
            lpose = self._foot_pose(cmd[0], float(feet_yaw[0]), *tilt[0])
            rpose = self._foot_pose(cmd[1], float(feet_yaw[1]), *tilt[1])
            lpose[:2, 3] += sole_offset[0]
            rpose[:2, 3] += sole_offset[1]
            if self.fast_ik:
                self.q = fast_ik_solve(
                    self.ik,
                    self.q,
                    com=com_t,
                    left=lpose,
                    right=rpose,
                    max_iterations=self.ik_iterations,
                )
            else:
                self.q = self.ik.solve(
                    self.q, com=com_t, left=lpose, right=rpose, max_iterations=self.ik_iterations
                ).q
            log["sole_correction"][k] = sole_offset
            if self.sole_correction > 0.0:
                # integral action on the IK's horizontal sole residual (see the docstring)
                pin.forwardKinematics(ik_model, ik_data, self.q)
                for f, fid in enumerate(sole_frames):
                    pin.updateFramePlacement(ik_model, ik_data, fid)
                    res = cmd[f, :2] - ik_data.oMf[fid].translation[:2]
                    sole_offset[f] += self.sole_correction * res
                np.clip(
                    sole_offset,
                    -self.sole_correction_limit,
                    self.sole_correction_limit,
                    out=sole_offset,
                )
            t_ik += time.perf_counter() - t0
            qt = self.q[self.jq]
            log["q_target"][k] = qt
            log["q"][k] = self.q
            # ------------------------------------------------ physics
            tau = None
            t0 = time.perf_counter()
            if self.torque_ff is not None:
                # double support split by the model ZMP at t
                tau = self.torque_ff(self.q, log["zmp_model"][k])
                if tau is not None:
                    log["torque_ff"][k] = tau
            t_ff += time.perf_counter() - t0
            t0 = time.perf_counter()
            sim.set_targets(qt, (qt - q_prev_target) / Ts, torque=tau)
            q_prev_target = qt.copy()
            sim.advance(Ts)
            t_sim += time.perf_counter() - t0
            if progress is not None:
                progress(t1)
            if on_tick is not None:
                on_tick(t1, self.q)
        self.plan = plan
        if not fallen:
            k_end = K
        t_loop = time.perf_counter() - t_loop0
        t0 = time.perf_counter()
        data = {key: val[:k_end] for key, val in log.items()}
        self._contact_margins(data)
        t_post = time.perf_counter() - t0
        hit = getattr(sim, "projectile_hit", None)
        if hit is not None:
            push_info.update(
                {
                    "hit_t": hit.t,
                    "hit_speed": hit.speed,
                    "hit_velocity": hit.velocity.tolist(),
                    "hit_momentum": hit.momentum.tolist(),
                    "hit_position": hit.position.tolist(),
                }
            )
        return WalkLog(
            data=data,
            footsteps=plan.footstep_array.copy(),
            footsteps_nominal=fs_nominal,
            footstep_sides=np.array(
                [1.0 if f.side.value == "left" else -1.0 for f in plan.footsteps]
            ),
            touchdowns=touchdowns,
            fallen=fallen,
            fall_time=fall_t,
            fall_reason=reason,
            push=push_info,
            timing={
                "plan": t_plan,
                "generator": t_gen,
                "ik": t_ik,
                "feedforward": t_ff,
                "physics": t_sim,
                "loop": t_loop,
                "postprocess": t_post,
                "ticks": k_end,
                "plan_evaluations": pw.evaluations,
            },
            joint_names=tuple(getattr(sim.physics, "joint_names", ())),
            info={
                "generator": gen.name,
                "zc": zc,
                "Ts": Ts,
                "com_height": self.com_height,
                "double_support": float(self.plan0.timing.double_support),
            },
        )

    def _launch(self, p: ProjectilePush) -> dict:
        """Aim the projectile at the rear surface of ``p.body`` (predicted at arrival)."""
        from ..physics.sim import aim_projectile

        sim = self.sim
        mj = sim._mj
        bid = mj.mj_name2id(sim.model, mj.mjtObj.mjOBJ_BODY, p.body)
        if bid < 0:
            raise ProblemDefinitionError(f"push body {p.body!r} is not in the physics model")
        d = np.asarray(p.direction, dtype=float)
        d = d / np.linalg.norm(d)
        # rear surface along the direction of flight: min over the body's geoms' AABB corners
        rear = np.inf
        centre = sim.data.xpos[bid].copy()
        for g in range(sim.model.ngeom):
            if int(sim.model.geom_bodyid[g]) != bid:
                continue
            R = sim.data.geom_xmat[g].reshape(3, 3)
            c = sim.data.geom_xpos[g] + R @ sim.model.geom_aabb[g, :3]
            h = np.abs(R) @ sim.model.geom_aabb[g, 3:]
            rear = min(rear, float(c[:2] @ d - np.abs(h[:2]) @ np.abs(d)))
        vel = sim.body_velocity(p.body)
        r = sim.physics.projectile.radius
        rear_at = rear + float(vel[:2] @ d) * p.flight_time
        lateral = centre[:2] + vel[:2] * p.flight_time
        along = rear_at - r
        target_xy = lateral - (lateral @ d) * d + along * d
        pos, v = aim_projectile(
            [target_xy[0], target_xy[1], p.height],
            speed=p.speed,
            direction=d,
            flight_time=p.flight_time,
        )
        sim.launch_projectile(pos, v)
        return {
            "kind": "projectile",
            "launch_t": sim.t,
            "t_hit_planned": p.t_hit,
            "launch_position": pos.tolist(),
            "launch_velocity": v.tolist(),
            "height": p.height,
            "speed": p.speed,
            "mass": sim.physics.projectile.mass,
            "body": p.body,
        }
