"""Footstep planning from walking commands and waypoint paths.

A walking command is a velocity ``(vx, vy, wz)`` [m/s, m/s, rad/s] in the robot's frame
(x forward, y left, yaw counter-clockwise); a command schedule holds commands that change
at given times. A path is a list of waypoints ``(x, y, heading)`` in the world. Both are
turned into footsteps, and :func:`command_plan` / :func:`path_plan` give the
:class:`~robust_mpc.walking.gait.GaitPlan` on them.

The planner moves a *centre frame* ``C = (x, y, heading)``, the frame half-way between the
feet, and places each footstep ``width / 2`` to its side of ``C``::

    C <- C (+) (dx, dy, dtheta)           (translation in C's frame, then the rotation)
    footstep = C (+) (0, +-width / 2, 0)  (+ left foot, - right foot)

* Forward (``dx``): every step, ``dx = vx Tc`` (``Tc`` the step cycle): a straight walk at
  ``vx`` has the footsteps of :func:`~robust_mpc.walking.gait.footstep_sequence` with
  ``step_length = vx Tc``. The translation of a step follows the command's own heading at
  mid-step (integrated every step), so the centre stays on the commanded path while the
  feet turn every other step.
* Lateral (``dy``) and turning (``dtheta``) alternate an *opening* and a *closing* step:
  the foot on the side of the motion (the left foot for ``vy > 0`` or ``wz > 0``) opens by
  ``2 vy Tc`` and ``2 wz Tc``, the other foot then closes beside it (zero increment), so the
  feet never cross. The first step of a walk is taken by the foot on the side of the
  motion.
* Clearance: every footstep keeps ``clearance`` from the stance sole, and every swing
  (a straight line, the yaw blended along it) keeps half of it; a foot that would swing
  closer (past the inward heel of a foot that has just turned, walking fast while turning)
  lands further out, in steps of 2.5 mm.
* Start: the two feet stand ``width`` apart about the start pose; stop: one closing step
  (zero increment) brings the last foot beside the other, and a second one squares the
  other foot when it still stands out of its place: feet parallel, ``width`` apart.

Every step respects the :class:`FootstepLimits` of the robot (step length forward and
backward, lateral opening, turn per step, and a clearance between the two soles checked on
the sole rectangles), and commands beyond them are refused with the limit they exceed.
"""

from __future__ import annotations

import csv
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError
from . import _validate as _v
from .gait import Footstep, GaitPlan, GaitTiming, Side
from .support import SoleGeometry, sole_corners, sole_gap

if sys.version_info >= (3, 11):
    import tomllib as _toml
else:  # pragma: no cover - Python 3.10
    import tomli as _toml

__all__ = [
    "FootstepLimits",
    "command_at",
    "command_footsteps",
    "command_plan",
    "integrate_command",
    "load_path",
    "path_footsteps",
    "path_plan",
    "plan_pose",
    "step_geometry",
    "swing_gap",
]

_MAX_PATH_STEPS = 400  # a path that needs more steps is refused

Pose = tuple[float, float, float]


def _pose(name: str, value: Sequence[float]) -> Pose:
    x, y, th = (float(v) for v in _v.finite_array(name, value, shape=(3,)))
    return (x, y, th)


@dataclass(frozen=True)
class FootstepLimits:
    """Kinematic limits of one step of a robot, in the stance foot's frame.

    Parameters
    ----------
    max_forward : float, largest step length forward (centre advance per step) [m], > 0
    max_backward : float, largest step length backward [m], > 0
    max_lateral : float, largest lateral opening of a side step (the feet are then
        ``width + max_lateral`` apart) [m], > 0
    max_turn : float, largest turn of an opening step [rad], in (0, pi / 2]
    width : float, lateral distance between the feet standing parallel [m]; the soles must
        keep ``clearance`` between them there
    clearance : float, smallest gap between the two sole rectangles of a planned step [m],
        >= 0
    sole : SoleGeometry, the sole rectangle (for the clearance)

    Notes
    -----
    :meth:`for_robot` derives them from the leg length and the sole; the defaults are
    COMAN's (leg 0.430 m from the hip pitch axis to the ankle with the knee straight, sole
    0.20 x 0.10 m, feet 0.145 m apart in its walking posture): 0.25 m forward (0.6 leg, the
    paper's step), 0.15 m backward (0.35 leg), 0.10 m lateral opening (one sole width),
    20 deg per opening step (a 90 deg turn in 10 steps; the hip yaw joints reach 50 deg)
    and 1 cm of clearance between the soles.
    """

    max_forward: float = 0.25
    max_backward: float = 0.15
    max_lateral: float = 0.10
    max_turn: float = math.radians(20.0)
    width: float = 0.145
    clearance: float = 0.01
    sole: SoleGeometry = field(default_factory=SoleGeometry)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "max_forward", _v.positive("max_forward", self.max_forward, " m"))
        set_(self, "max_backward", _v.positive("max_backward", self.max_backward, " m"))
        set_(self, "max_lateral", _v.positive("max_lateral", self.max_lateral, " m"))
        turn = _v.positive("max_turn", self.max_turn, " rad")
        if turn > math.pi / 2:
            raise ProblemDefinitionError(
                f"max_turn must satisfy 0 < max_turn <= pi/2 [rad] (got {self.max_turn!r})"
            )
        set_(self, "max_turn", turn)
        set_(self, "width", _v.positive("width", self.width, " m"))
        set_(self, "clearance", _v.non_negative("clearance", self.clearance, " m"))
        if not isinstance(self.sole, SoleGeometry):
            raise ProblemDefinitionError(
                f"sole must be a SoleGeometry (got {type(self.sole).__name__})"
            )
        if self.width < self.sole.width + self.clearance:
            raise ProblemDefinitionError(
                "width must leave the clearance between parallel soles: width >= sole width "
                f"+ clearance = {self.sole.width + self.clearance:g} m (got {self.width:g})"
            )

    @classmethod
    def for_robot(
        cls,
        *,
        leg_length: float,
        sole: SoleGeometry,
        width: float,
        max_turn_deg: float = 20.0,
        clearance: float = 0.01,
    ) -> FootstepLimits:
        """Limits from the robot's size: ``max_forward = 0.6 leg_length`` (rounded down to
        the centimetre), ``max_backward = 0.35 leg_length``, ``max_lateral`` one sole width.

        Parameters
        ----------
        leg_length : float, hip to ankle with the knee straight [m], > 0
        sole : SoleGeometry
        width : float, lateral distance between the feet [m]
        max_turn_deg : float, turn of an opening step [deg]
        clearance : float, gap between the soles [m]
        """
        leg = _v.positive("leg_length", leg_length, " m")
        return cls(
            max_forward=math.floor(60.0 * leg) / 100.0,
            max_backward=math.floor(35.0 * leg) / 100.0,
            max_lateral=sole.width,
            max_turn=math.radians(_v.finite("max_turn_deg", max_turn_deg)),
            width=width,
            clearance=clearance,
            sole=sole,
        )

    def speed_limits(self, step_cycle: float) -> tuple[float, float, float, float]:
        """``(vx_max, vx_min, vy_max, wz_max)`` [m/s, m/s, m/s, rad/s] of a step cycle [s]:
        ``max_forward / Tc``, ``-max_backward / Tc``, ``max_lateral / (2 Tc)``,
        ``max_turn / (2 Tc)`` (the side and turning steps alternate opening and closing)."""
        Tc = _v.positive("step_cycle", step_cycle, " s")
        return (
            self.max_forward / Tc,
            -self.max_backward / Tc,
            self.max_lateral / (2.0 * Tc),
            self.max_turn / (2.0 * Tc),
        )

    def check_command(self, vx: float, vy: float, wz: float, *, step_cycle: float, name: str):
        """A named error when the command ``(vx, vy, wz)`` exceeds the limits (``name``
        labels it in the message, e.g. ``gait.command[1]``)."""
        hi, lo, vy_max, wz_max = self.speed_limits(step_cycle)
        vx, vy, wz = float(vx), float(vy), float(wz)
        tol = 1e-9
        if not lo - tol <= vx <= hi + tol:
            raise ProblemDefinitionError(
                f"{name} vx must satisfy {lo:.4g} <= vx <= {hi:.4g} [m/s] (steps of "
                f"{self.max_backward:g} m back to {self.max_forward:g} m forward every "
                f"{step_cycle:g} s; got vx={vx!r})"
            )
        if abs(vy) > vy_max + tol:
            raise ProblemDefinitionError(
                f"{name} vy must satisfy |vy| <= {vy_max:.4g} [m/s] (side steps open by at "
                f"most {self.max_lateral:g} m every other step; got vy={vy!r})"
            )
        if abs(wz) > wz_max + tol:
            raise ProblemDefinitionError(
                f"{name} wz must satisfy |wz| <= {wz_max:.4g} [rad/s] (turning steps open by "
                f"at most {math.degrees(self.max_turn):.4g} deg every other step; got wz={wz!r})"
            )


# ============================================================================ geometry
def _compose(c: Pose, d: Pose) -> Pose:
    """``c (+) d``: ``d``'s translation in ``c``'s frame, then its rotation."""
    x, y, th = c
    dx, dy, dth = d
    cs, sn = math.cos(th), math.sin(th)
    return (x + cs * dx - sn * dy, y + sn * dx + cs * dy, th + dth)


def _advance(c: Pose, heading: float, d: Pose, max_lag: float) -> Pose:
    """``c`` moved by ``d``: its translation along ``heading`` (the command's heading at
    mid-step, within ``max_lag`` of ``c``'s), then its rotation. The centre then follows the
    integrated command while the feet turn only on their opening steps."""
    x, y, th = c
    dx, dy, dth = d
    mid = th + max(-max_lag, min(max_lag, heading - th))
    cs, sn = math.cos(mid), math.sin(mid)
    return (x + cs * dx - sn * dy, y + sn * dx + cs * dy, th + dth)


def _place(c: Pose, side: Side, width: float) -> Footstep:
    x, y, th = _compose(c, (0.0, side.sign * width / 2.0, 0.0))
    return Footstep(x, y, th, side)


def step_geometry(stance: Footstep, target: Footstep) -> tuple[float, float, float]:
    """``(forward, lateral, turn)`` of ``target`` in ``stance``'s frame [m, m, rad]; the
    lateral distance is positive on the target's own side (left for a left foot)."""
    dx, dy = target.x - stance.x, target.y - stance.y
    c, s = math.cos(stance.yaw), math.sin(stance.yaw)
    fwd, lat = c * dx + s * dy, -s * dx + c * dy
    return fwd, target.side.sign * lat, target.yaw - stance.yaw


def plan_pose(footsteps: Sequence[Footstep]) -> tuple[float, float, float]:
    """The centre frame of the last two footsteps ``(x, y, heading)`` [m, m, rad]: the
    mid-point and the mean heading (the final stance of a plan)."""
    a, b = footsteps[-1], footsteps[-2]
    return (0.5 * (a.x + b.x), 0.5 * (a.y + b.y), 0.5 * (a.yaw + b.yaw))


def swing_gap(lift: Footstep, stance: Footstep, target: Footstep, sole: SoleGeometry) -> float:
    """Smallest gap [m] between the stance sole and the swing sole on its way from ``lift``
    to ``target`` (the swing of :class:`GaitPlan`: a straight line, the yaw blended along
    it), sampled at 21 points."""
    fixed = sole_corners(*stance.pose, sole)
    dyaw = (target.yaw - lift.yaw + math.pi) % (2.0 * math.pi) - math.pi
    gap = math.inf
    for u in np.linspace(0.0, 1.0, 21):
        x = lift.x + u * (target.x - lift.x)
        y = lift.y + u * (target.y - lift.y)
        gap = min(gap, sole_gap(fixed, sole_corners(x, y, lift.yaw + u * dyaw, sole)))
    return gap


_WIDEN_STEP = 0.0025  # [m] steps of the widening of a swing that passes too close
_WIDEN_MAX = 0.05  # [m] largest widening


def _clear_swing(steps: list[Footstep], c: Pose, side: Side, limits: FootstepLimits):
    """The footstep of ``side`` beside the centre ``c``, moved outwards (in steps of
    2.5 mm, up to 5 cm) while its swing from ``steps[-2]`` would pass the stance foot
    ``steps[-1]`` closer than half the clearance. This happens when a foot swings past a
    foot that has just turned towards it (its heel swings inwards): walking fast while
    turning."""
    target = _place(c, side, limits.width)
    if len(steps) < 2:
        return target
    extra = 0.0
    while swing_gap(steps[-2], steps[-1], target, limits.sole) < 0.5 * limits.clearance:
        extra += _WIDEN_STEP
        if extra > _WIDEN_MAX + 1e-12:
            raise ProblemDefinitionError(
                f"step {len(steps) - 2} would swing within {0.5e3 * limits.clearance:g} mm "
                f"of the stance sole even {1e3 * _WIDEN_MAX:g} mm wider (footstep "
                f"{target.pose} next to {steps[-1].pose})"
            )
        target = _place(c, side, limits.width + 2.0 * extra)
    return target


def _stop(steps: list[Footstep], c: Pose, side: Side, limits: FootstepLimits):
    """The stop: a closing step of ``side`` beside the last foot, and a second one of the
    other foot when that one still stands out of its place beside the centre ``c`` (after
    an opening step), so that the walk ends with the feet parallel, ``width`` apart."""
    for s in (side, side.other):
        if s is side.other and steps[-2].pose == _place(c, s, limits.width).pose:
            break
        steps.append(_place(c, s, limits.width))
        _check_clear(steps[-2], steps[-1], limits, len(steps) - 3)
    return tuple(steps)


def _check_clear(stance: Footstep, target: Footstep, limits: FootstepLimits, k: int) -> None:
    gap = sole_gap(sole_corners(*stance.pose, limits.sole), sole_corners(*target.pose, limits.sole))
    if gap < limits.clearance - 1e-9:
        raise ProblemDefinitionError(
            f"step {k} would bring the soles {1e3 * gap:.1f} mm apart, under the clearance "
            f"{1e3 * limits.clearance:g} mm (footstep {target.pose} next to {stance.pose})"
        )


# ============================================================================ commands
def _schedule(schedule: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    if len(schedule) == 0:
        raise ProblemDefinitionError("command schedule must hold at least one command (got 0)")
    arr = _v.finite_array("command schedule", schedule, shape=(None, 4))
    if arr[0, 0] != 0.0:
        raise ProblemDefinitionError(
            f"command schedule must start at t = 0 s (got t={arr[0, 0]!r} for the first command)"
        )
    if np.any(np.diff(arr[:, 0]) <= 0.0):
        i = int(np.flatnonzero(np.diff(arr[:, 0]) <= 0.0)[0]) + 1
        raise ProblemDefinitionError(
            f"command schedule times must increase (got t={arr[i, 0]!r} after "
            f"t={arr[i - 1, 0]!r} at row {i})"
        )
    return arr


def command_at(schedule: Sequence[Sequence[float]] | np.ndarray, t: float) -> Pose:
    """The command ``(vx, vy, wz)`` of a schedule of rows ``(t0, vx, vy, wz)`` at time ``t``
    [s] (the last row with ``t0 <= t``)."""
    arr = _schedule(schedule)
    i = int(np.searchsorted(arr[:, 0], float(t) + 1e-9, side="right")) - 1
    vx, vy, wz = arr[max(i, 0), 1:]
    return float(vx), float(vy), float(wz)


def _lift_off_times(n_steps: int, timing: GaitTiming) -> np.ndarray:
    """Times of the ``n_steps`` lift-offs of a plan [s] (see :class:`GaitPlan`)."""
    return timing.hold_start + timing.start + np.arange(n_steps) * timing.step_cycle


def _first_side(vy: float, wz: float, default: Side) -> Side:
    if vy != 0.0:
        return Side.LEFT if vy > 0 else Side.RIGHT
    if wz != 0.0:
        return Side.LEFT if wz > 0 else Side.RIGHT
    return default


def command_footsteps(
    schedule: Sequence[Sequence[float]],
    n_steps: int,
    *,
    timing: GaitTiming | None = None,
    limits: FootstepLimits | None = None,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    first_swing: Side | str = Side.RIGHT,
) -> tuple[Footstep, ...]:
    """The footsteps of a command schedule (module docstring).

    Parameters
    ----------
    schedule : rows ``(t0, vx, vy, wz)`` [s, m/s, m/s, rad/s], ``t0`` from the start of the
        plan, the first at 0, increasing; each step takes the command of its lift-off time
    n_steps : int, steps under command (>= 1); a closing step follows
    timing : GaitTiming (default timing)
    limits : FootstepLimits (defaults)
    start : (x, y, heading) of the start centre frame [m, m, rad]
    first_swing : the first foot when the first command moves neither sideways nor turns

    Returns
    -------
    tuple of Footstep: the two initial feet, the ``n_steps`` steps, one or two stop steps
    """
    n_steps = _v.integer_at_least("n_steps", n_steps, 1)
    timing = timing or GaitTiming()
    limits = limits or FootstepLimits()
    arr = _schedule(schedule)
    for i, (_, vx, vy, wz) in enumerate(arr):
        limits.check_command(vx, vy, wz, step_cycle=timing.step_cycle, name=f"command[{i}]")
    try:
        default = Side(first_swing)
    except ValueError:
        raise ProblemDefinitionError(
            f"first_swing must be 'left' or 'right' (got {first_swing!r})"
        ) from None
    c = _pose("start", start)
    Tc, w = timing.step_cycle, limits.width
    cmds = [command_at(arr, t) for t in _lift_off_times(n_steps, timing)]
    side = _first_side(cmds[0][1], cmds[0][2], default)
    steps = [_place(c, side, w), _place(c, side.other, w)]
    heading = c[2]  # the command's heading, integrated every step
    for k, (vx, vy, wz) in enumerate(cmds):
        dy = 2.0 * vy * Tc if vy * side.sign > 0.0 else 0.0
        dth = 2.0 * wz * Tc if wz * side.sign > 0.0 else 0.0
        c = _advance(c, heading + 0.5 * wz * Tc, (vx * Tc, dy, dth), limits.max_turn)
        heading += wz * Tc
        steps.append(_clear_swing(steps, c, side, limits))
        _check_clear(steps[-2], steps[-1], limits, k)
        side = side.other
    return _stop(steps, c, side, limits)


def integrate_command(
    schedule: Sequence[Sequence[float]],
    t_end: float,
    *,
    t_start: float = 0.0,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    dt: float = 1e-3,
) -> tuple[float, float, float]:
    """The pose ``(x, y, heading)`` [m, m, rad] reached by following a command schedule
    exactly (a unicycle with a lateral velocity) from ``t_start`` to ``t_end`` [s]: the
    pose a footstep plan of the schedule approximates within one step."""
    arr = _schedule(schedule)
    x, y, th = (float(v) for v in start)
    n = max(1, int(math.ceil((float(t_end) - float(t_start)) / dt)))
    h = (float(t_end) - float(t_start)) / n
    for i in range(n):
        vx, vy, wz = command_at(arr, t_start + (i + 0.5) * h)
        thm = th + 0.5 * wz * h
        x += h * (math.cos(thm) * vx - math.sin(thm) * vy)
        y += h * (math.sin(thm) * vx + math.cos(thm) * vy)
        th += wz * h
    return x, y, th


# ============================================================================ paths
def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _path_increment(c: Pose, wp: Pose, side: Side, limits: FootstepLimits) -> Pose:
    """The increment of one step towards the waypoint ``wp`` from the centre ``c``: face the
    waypoint while it is more than a step away, then take its heading; turn and side steps
    on the opening foot only, forward steps once facing the way to go."""
    cs, sn = math.cos(c[2]), math.sin(c[2])
    ex = cs * (wp[0] - c[0]) + sn * (wp[1] - c[1])
    ey = -sn * (wp[0] - c[0]) + cs * (wp[1] - c[1])
    dist = math.hypot(ex, ey)
    far = dist > limits.max_forward
    turn = math.atan2(ey, ex) if far else _wrap(wp[2] - c[2])
    dth = max(-limits.max_turn, min(limits.max_turn, turn)) if turn * side.sign > 0 else 0.0
    if far and abs(turn) > limits.max_turn:
        return 0.0, 0.0, dth  # turn in place towards the waypoint first
    dx = max(-limits.max_backward, min(limits.max_forward, ex))
    dy = max(-limits.max_lateral, min(limits.max_lateral, ey)) if ey * side.sign > 0 else 0.0
    return dx, dy, dth


def path_footsteps(
    waypoints: Sequence[Sequence[float]],
    *,
    limits: FootstepLimits | None = None,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    first_swing: Side | str = Side.RIGHT,
    tolerance: float = 1e-3,
) -> tuple[Footstep, ...]:
    """The footsteps of a walk through waypoints (each reached in turn, module docstring).

    Parameters
    ----------
    waypoints : rows ``(x, y, heading)`` [m, m, rad], at least one
    limits : FootstepLimits (defaults)
    start : (x, y, heading) of the start centre frame [m, m, rad]
    first_swing : the first foot
    tolerance : distance [m] and angle [rad] within which a waypoint is reached

    Returns
    -------
    tuple of Footstep: two initial feet, the steps, a closing step
    """
    if len(waypoints) == 0:
        raise ProblemDefinitionError("waypoints must hold at least one (x, y, heading) (got 0)")
    wps = _v.finite_array("waypoints", waypoints, shape=(None, 3))
    limits = limits or FootstepLimits()
    tol = _v.positive("tolerance", tolerance, "")
    try:
        side = Side(first_swing)
    except ValueError:
        raise ProblemDefinitionError(
            f"first_swing must be 'left' or 'right' (got {first_swing!r})"
        ) from None
    c = _pose("start", start)
    w = limits.width
    steps = [_place(c, side, w), _place(c, side.other, w)]
    for i, wp in enumerate(wps):
        goal = (float(wp[0]), float(wp[1]), float(wp[2]))
        while True:  # the heading is reached modulo a full turn, turning the shorter way
            e = math.hypot(goal[0] - c[0], goal[1] - c[1])
            if e <= tol and abs(_wrap(goal[2] - c[2])) <= tol:
                break
            if len(steps) - 2 >= _MAX_PATH_STEPS:
                raise ProblemDefinitionError(
                    f"waypoints[{i}] {tuple(float(v) for v in wp)} is not reached within "
                    f"{_MAX_PATH_STEPS} steps"
                )
            d = _path_increment(c, goal, side, limits)
            c = _compose(c, d)
            steps.append(_clear_swing(steps, c, side, limits))
            _check_clear(steps[-2], steps[-1], limits, len(steps) - 3)
            side = side.other
    if len(steps) == 2:
        raise ProblemDefinitionError(
            "waypoints must take the robot somewhere: every waypoint is the start pose"
        )
    return _stop(steps, c, side, limits)


def load_path(path: str | Path) -> np.ndarray:
    """Waypoints ``(x [m], y [m], heading [deg])`` from a CSV file (one waypoint a line,
    ``#`` comments and a header line of names allowed) or a TOML file
    (``waypoints = [[x, y, heading_deg], ...]``); returns an (n, 3) array with the heading
    in degrees."""
    p = Path(path)
    if not p.is_file():
        raise ProblemDefinitionError(f"path file {str(p)!r} does not exist")
    text = p.read_text()
    if p.suffix.lower() == ".toml":
        try:
            data = _toml.loads(text)
        except _toml.TOMLDecodeError as e:
            raise ProblemDefinitionError(f"path file {str(p)!r} is not valid TOML: {e}") from None
        if set(data) != {"waypoints"}:
            raise ProblemDefinitionError(
                f"path file {str(p)!r} must hold one key 'waypoints' = [[x, y, heading_deg], "
                f"...] (got keys {sorted(data)})"
            )
        rows = data["waypoints"]
    elif p.suffix.lower() == ".csv":
        rows = []
        header = False  # one header line of names may come before the numbers
        for n, line in enumerate(csv.reader(text.splitlines()), start=1):
            cells = [c.strip() for c in line if c.strip()]
            if not cells or cells[0].startswith("#"):
                continue
            try:
                rows.append([float(c) for c in cells])
            except ValueError:
                if rows or header:
                    raise ProblemDefinitionError(
                        f"path file {str(p)!r} line {n} must hold three numbers x, y, "
                        f"heading_deg (got {','.join(line)!r})"
                    ) from None
                header = True
    else:
        raise ProblemDefinitionError(f"path file must be a .toml or a .csv file (got {str(p)!r})")
    for i, r in enumerate(rows):
        if not isinstance(r, list) or len(r) != 3:
            raise ProblemDefinitionError(
                f"path file {str(p)!r} waypoint {i} must be 3 numbers x, y, heading_deg (got {r!r})"
            )
    if not rows:
        raise ProblemDefinitionError(f"path file {str(p)!r} holds no waypoint")
    return _v.finite_array(f"waypoints of {str(p)!r}", rows, shape=(None, 3))


# ============================================================================ plans
def command_plan(
    schedule: Sequence[Sequence[float]],
    n_steps: int,
    *,
    timing: GaitTiming | None = None,
    limits: FootstepLimits | None = None,
    **options: Any,
) -> GaitPlan:
    """The :class:`GaitPlan` on :func:`command_footsteps` (``options``: the other plan
    fields, ``swing_height``, ``zmp_offset``, ``zmp_transition``, ``bounds_mode``)."""
    timing = timing or GaitTiming()
    limits = limits or FootstepLimits()
    steps = command_footsteps(schedule, n_steps, timing=timing, limits=limits)
    return GaitPlan(steps, timing=timing, sole=limits.sole, **options)


def path_plan(
    waypoints: Sequence[Sequence[float]],
    *,
    timing: GaitTiming | None = None,
    limits: FootstepLimits | None = None,
    **options: Any,
) -> GaitPlan:
    """The :class:`GaitPlan` on :func:`path_footsteps` (waypoint headings in rad)."""
    limits = limits or FootstepLimits()
    steps = path_footsteps(waypoints, limits=limits)
    return GaitPlan(
        steps,
        timing=timing or GaitTiming(),
        sole=limits.sole,
        **options,
    )
