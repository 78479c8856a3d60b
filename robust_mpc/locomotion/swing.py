"""Swing feet: a minimum-jerk quintic re-planned every tick towards a possibly moving target,
the ground under the feet found by touch-down (:class:`GroundFinder`) and the swing sole
held in the world frame against the measured base tilt (:class:`SwingTilt`)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..exceptions import ProblemDefinitionError

__all__ = ["quintic_to_target", "SwingReplanner", "GroundFinder", "SwingTilt"]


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


class GroundFinder:
    """The ground under the feet, found by touch-down: the walker does not know the terrain.

    Each foot has the height of the ground under its footstep (``height``, 0 at the start),
    measured at its touch-down: the first tick past mid-swing at which its vertical force
    exceeds ``threshold``, the measured height of its sole (``measure``, e.g. from the joint
    encoders; without one the commanded height). The swing foot goes from its lift-off
    height to the expected height of its footstep along the blend of the swing, the plan's
    height bump on top: the last touch-down's height, extended along a slope when the last
    three touch-downs lie on one (their forward spread at least 0.1 m, the line within
    ``slope_tolerance`` of each and within ``slope_fit`` of the rise it spans, at most
    ``max_slope_deg`` steep). An early touch-down on
    higher ground stops the descent (the command is not lower than the height found); a
    foot that is then still more than ``relift_distance`` from its target lifts by
    ``relift`` over that height and finishes its horizontal motion above it, coming down
    on it at the end of the swing (a foot that stubs on the near edge of a step up does not
    stay there with its heel over the edge); a late one (no contact ``grace`` after the end
    of the swing) continues the descent at ``descent_speed``, at most ``max_descent`` below
    the expected height. A touch-down within ``snap`` of the expected height lands on it and
    the swing goes on as planned (the walk on a flat floor is the plan's). After a touch-down the
    commanded height moves to the measured one at ``settle_speed``. The support height
    ``level``, the mean height of the two footsteps through a first-order low-pass of
    ``level_filter`` [s], raises the commanded COM; ``pitch`` turns the soles to the slope
    found, at most ``pitch_rate``.

    Parameters
    ----------
    threshold : vertical force of a contact [N]
    descent_speed, settle_speed : speeds of a late descent and of the settling [m/s]
    grace : wait after the end of the swing before a late descent [s] (default: none; the
        walker's ground finder descends late only when given one, e.g. 0.04 s)
    max_descent : deepest late descent below the expected height [m]
    snap : tolerance of the expected height [m]
    slope_tolerance : largest distance of a touch-down from the slope's line [m]
    slope_fit : largest distance of a touch-down from the slope's line as a share of the
        rise of the line over the three touch-downs
    max_slope_deg : steepest slope followed [deg]
    level_filter : time constant of the support height [s]
    pitch_rate : largest change of the sole pitch [rad/s]
    relift : lift over the ground found after an early touch-down on higher ground more
        than ``relift_distance`` short of the target [m] (0: none)
    relift_distance : horizontal distance to the target under which a foot landed early
        stays down [m]
    relift_time : rise time of the relift [s]
    """

    def __init__(
        self,
        *,
        threshold: float = 20.0,
        descent_speed: float = 0.3,
        settle_speed: float = 0.1,
        grace: float = math.inf,
        max_descent: float = 0.1,
        snap: float = 0.004,
        slope_tolerance: float = 0.004,
        slope_fit: float = 0.2,
        max_slope_deg: float = 10.0,
        level_filter: float = 0.15,
        pitch_rate: float = 0.5,
        relift: float = 0.02,
        relift_distance: float = 0.01,
        relift_time: float = 0.02,
    ) -> None:
        self.threshold = float(threshold)
        self.descent_speed = float(descent_speed)
        self.settle_speed = float(settle_speed)
        self.grace = float(grace)
        self.max_descent = float(max_descent)
        self.snap = float(snap)
        self.slope_tolerance = float(slope_tolerance)
        self.slope_fit = float(slope_fit)
        self.max_slope = math.tan(math.radians(max_slope_deg))
        self.level_filter = float(level_filter)
        self.pitch_rate = float(pitch_rate)
        self.relift = float(relift)
        self.relift_distance = float(relift_distance)
        self.relift_time = float(relift_time)
        self.height = np.zeros(2)
        self.landings: list[tuple[float, float, float, float]] = []  # (t, x, y, z)
        self.level = 0.0
        self.pitch = 0.0
        self.slope = 0.0
        self._z = np.zeros(2)  # commanded ground part of each sole's height [m]
        self._out = np.zeros(2)  # last commanded sole heights [m]
        self._swing: dict[int, dict] = {}

    def start(self, sole_pitch: float, *, tolerance: float = 0.01) -> None:
        """The ground under the initial stance: its slope along the soles from their
        measured pitch [rad] (``Ry`` of the sole frame, positive toe down; a pitch under
        ``tolerance`` is a flat floor)."""
        if abs(sole_pitch) >= tolerance and abs(math.tan(sole_pitch)) <= self.max_slope:
            self.pitch = float(sole_pitch)
            self.slope = -math.tan(sole_pitch)

    def expected_height(self, target, heading: float) -> float:
        """Expected ground height [m] at ``target`` (x, y): the last touch-down's, along the
        slope found."""
        if not self.landings:
            return 0.0
        _, x, y, z = self.landings[-1]
        d = (math.cos(heading), math.sin(heading))
        return z + self.slope * ((target[0] - x) * d[0] + (target[1] - y) * d[1])

    def _fit_slope(self, heading: float) -> float:
        """Slope of the last three touch-downs along ``heading`` (0 when they are not on
        one line)."""
        if len(self.landings) < 3:
            return 0.0
        pts = np.array(self.landings[-3:])[:, 1:]
        u = pts[:, 0] * math.cos(heading) + pts[:, 1] * math.sin(heading)
        if np.ptp(u) < 0.1:
            return 0.0
        b, a = np.polyfit(u, pts[:, 2], 1)
        # the line must explain the rise: its largest miss within the tolerance and within
        # ``slope_fit`` of the rise it spans (one touch-down a few mm off the last two, a
        # kink, is not a slope: found, it would confirm itself at every landing within the
        # snap of it and walk the ground up a flat floor)
        miss = np.max(np.abs(a + b * u - pts[:, 2]))
        ok = miss <= min(self.slope_tolerance, self.slope_fit * abs(b) * np.ptp(u))
        return float(b) if ok and abs(b) <= self.max_slope else 0.0

    def _land(
        self,
        f: int,
        sw: dict,
        t: float,
        measure: Callable[[int], float] | None,
        *,
        swinging: bool,
    ) -> None:
        """Touch-down of foot ``f`` (``swinging``: before the end of its swing): its ground
        height measured, the slope refitted."""
        z = float(measure(f)) if measure is not None else float(self._out[f])
        sw["landed"] = True
        sw["hold"] = abs(z - sw["expected"]) >= self.snap  # on the expected ground: go on
        if not sw["hold"]:
            z = sw["expected"]
        elif swinging:  # the descent stops, the command not below the ground found
            self._z[f] = max(self._out[f], z)
        self.height[f] = z
        if swinging and sw["hold"] and z > sw["expected"]:  # higher ground, short of the target
            sw["relift"] = self.relift if self._short(sw) else 0.0
            sw["u_land"] = sw["u"]
        self.landings.append((t, float(sw["target"][0]), float(sw["target"][1]), z))
        self.slope = self._fit_slope(sw["heading"])

    def _settle(self, f: int, Ts: float) -> None:
        step = self.settle_speed * Ts
        self._z[f] += min(max(self.height[f] - self._z[f], -step), step)

    def commands(
        self,
        cmd: np.ndarray,
        *,
        swing_foot: int | None,
        target,
        t_lift: float,
        t_touchdown: float,
        forces: np.ndarray,
        t: float,
        Ts: float,
        measure: Callable[[int], float] | None = None,
    ) -> np.ndarray:
        """The sole commands ``cmd`` (2, 3) at ``t + Ts`` with their heights on the ground
        found (the plan's z, the swing bump, on top until a touch-down); ``target`` the
        swing footstep ``(x, y, yaw)``; ``measure(f)`` the measured height of sole ``f``."""
        if not self.landings:
            self.landings = [(t, float(c[0]), float(c[1]), 0.0) for c in cmd]
        out = np.array(cmd, dtype=float)
        for f in range(2):
            sw = self._swing.get(f)
            if f == swing_foot:
                if sw is None or sw["t_lift"] != t_lift:
                    sw = self._swing[f] = self._new_swing(f, target, t_lift, t_touchdown)
                sw["target"] = target
                sw["t_touchdown"] = t_touchdown  # the timing adaptation moves it
                tau = (t + Ts - t_lift) / max(t_touchdown - t_lift, Ts)
                if not sw["landed"] and tau > 0.5 and forces[f] > self.threshold:
                    self._land(f, sw, t, measure, swinging=True)
                sw["u"] = u = min(max(tau, 0.0), 1.0)
                sw["xy"] = cmd[f, :2]
                if sw["landed"] and sw["hold"]:
                    self._settle(f, Ts)
                    out[f, 2] = self._z[f] + self._relift_height(sw, u, Ts)
                else:  # the blend of walking.swing.quintic_blend
                    s = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
                    self._z[f] = sw["lift"] + s * (sw["expected"] - sw["lift"])
                    out[f, 2] = cmd[f, 2] + self._z[f]
            elif sw is not None and not sw["landed"]:  # late: descend until contact
                if forces[f] > self.threshold:
                    self._land(f, sw, t, measure, swinging=False)
                elif t >= sw["t_touchdown"] + self.grace:
                    sw["late"] = True
                    floor = sw["expected"] - self.max_descent
                    self._z[f] = max(floor, self._z[f] - self.descent_speed * Ts)
                out[f, 2] = self._z[f]
            else:
                self._settle(f, Ts)
                out[f, 2] = cmd[f, 2] + self._z[f]
        self._out = out[:, 2].copy()
        self._follow(Ts)
        return out

    def awaiting(self, foot: int, t_touchdown: float, force: float) -> bool:
        """Whether foot ``foot`` (0 left, 1 right), whose swing ended at ``t_touchdown`` [s],
        is late, descending (``grace`` past the end of its swing), and has still not touched
        down: no touch-down found and its normal ``force`` [N] at most the threshold (a foot
        whose swing is not the one that ended then: False)."""
        sw = self._swing.get(foot)
        if sw is None or abs(float(sw["t_touchdown"]) - t_touchdown) > 1e-9:
            return False
        return bool(sw.get("late")) and not sw["landed"] and not force > self.threshold

    def _short(self, sw: dict) -> bool:
        """Whether the swing foot of ``sw`` is more than ``relift_distance`` from its target."""
        xy = sw.get("xy")
        if xy is None:
            return False
        d = math.hypot(float(sw["target"][0]) - xy[0], float(sw["target"][1]) - xy[1])
        return d > self.relift_distance

    def _relift_height(self, sw: dict, u: float, Ts: float) -> float:
        """The lift over the ground found of an early touch-down short of the target: up to
        ``relift`` within ``relift_time``, back to 0 at the end of the swing (smoothstep
        of the remaining blend), so that the foot finishes its horizontal motion above the
        higher ground instead of dragging on it."""
        h = float(sw.get("relift", 0.0))
        if h <= 0.0:
            return 0.0
        sw["ramp"] = min(1.0, sw.get("ramp", 0.0) + Ts / max(self.relift_time, Ts))
        u0 = float(sw["u_land"])
        w = min(max((1.0 - u) / max(1.0 - u0, 1e-6), 0.0), 1.0)
        return h * sw["ramp"] * w * w * (3.0 - 2.0 * w)

    def _new_swing(self, f: int, target, t_lift: float, t_touchdown: float) -> dict:
        heading = float(target[2])
        return {
            "t_lift": t_lift,
            "t_touchdown": t_touchdown,
            "lift": float(self._z[f]),
            "expected": self.expected_height(target, heading),
            "target": target,
            "heading": heading,
            "landed": False,
            "hold": False,
        }

    def _follow(self, Ts: float) -> None:
        """Support height and sole pitch one tick on."""
        mean = 0.5 * (float(self.height[0]) + float(self.height[1]))
        self.level += Ts / (self.level_filter + Ts) * (mean - self.level)
        goal = -math.atan(self.slope)
        step = self.pitch_rate * Ts
        self.pitch += min(max(goal - self.pitch, -step), step)

    def sole_tilt(self) -> np.ndarray:
        """(2, [roll, pitch]) rotation of the soles to the slope found [rad]."""
        return np.array([[0.0, self.pitch], [0.0, self.pitch]])


def check_swing_tilt(
    roll_gain: float, pitch_gain: float, deadband: float, ramp: float, leak: float
) -> None:
    """Raise :class:`~robust_mpc.exceptions.ProblemDefinitionError` unless the options of
    :class:`SwingTilt` are valid: gains in [0, 1], a dead band in [0, pi) [rad], a ramp in
    (0, 1] and a finite leak >= 0 [s]."""
    for name, g in (("roll_gain", roll_gain), ("pitch_gain", pitch_gain)):
        if not 0.0 <= g <= 1.0:
            raise ProblemDefinitionError(f"swing_tilt {name} must be in [0, 1] (got {g})")
    if not 0.0 <= deadband < math.pi:
        raise ProblemDefinitionError(
            f"swing_tilt deadband must be an angle in [0, pi) [rad] (got {deadband})"
        )
    if not 0.0 < ramp <= 1.0:
        raise ProblemDefinitionError(f"swing_tilt ramp must be in (0, 1] (got {ramp})")
    if not (leak >= 0.0 and math.isfinite(leak)):
        raise ProblemDefinitionError(f"swing_tilt leak must be a finite time >= 0 [s] (got {leak})")


def _rotvec(ax: float, ay: float) -> np.ndarray:
    """The rotation (3, 3) by the rotation vector ``(ax, ay, 0)`` [rad]."""
    th = math.hypot(ax, ay)
    if th < 1e-12:
        return np.eye(3)
    kx, ky = ax / th, ay / th
    s, c1 = math.sin(th), 1.0 - math.cos(th)
    return np.array(
        [
            [1.0 - c1 * ky * ky, c1 * kx * ky, s * ky],
            [c1 * kx * ky, 1.0 - c1 * kx * kx, -s * kx],
            [-s * ky, s * kx, 1.0 - c1 * (kx * kx + ky * ky)],
        ]
    )


def base_tilt_error(R: np.ndarray, quat_xyzw: np.ndarray) -> tuple[float, float]:
    """The tilt ``(x, y)`` [rad] (world rotation vector, small angles, yaw kept out) of the
    measured base rotation ``R`` (3, 3) against the IK's base, given by its quaternion
    ``(x, y, z, w)`` (Pinocchio's free-flyer convention): ``R R_ik^T``."""
    x, y, z, w = (float(v) for v in quat_xyzw)
    # the rows of R_ik (the columns of R_ik^T)
    r0 = (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w))
    r1 = (2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w))
    r2 = (2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y))
    Rm = np.asarray(R, dtype=float)

    def e(i: int, rk: tuple[float, float, float]) -> float:  # (R R_ik^T)[i, k]
        return float(Rm[i, 0] * rk[0] + Rm[i, 1] * rk[1] + Rm[i, 2] * rk[2])

    return 0.5 * (e(2, r1) - e(1, r2)), 0.5 * (e(0, r2) - e(2, r0))


class SwingTilt:
    """The swing sole commanded in the world frame against the measured base tilt.

    The joint servos realise the IK configuration about the real base. When the robot
    tilts by ``d`` (the measured base rotation against the IK's, yaw left out) the swing foot
    ends up turned by ``d`` about the stance sole: a robot pitched forward by a hit high on
    the torso strikes the floor early and short, and one rolled over the outer edge of its
    stance sole holds its inner swing foot in the air. Each tick the swing sole target
    ``T`` (4, 4) is turned about the stance sole target ``c``::

        T' = rot(a) (T - c) + c,   a = -w(u) (g_x D(d_x), g_y D(d_y)),
        w(u) = smoothstep(min(u / ramp, 1)),   D(v) = sign(v) max(|v| - deadband, 0)

    with ``u`` the swing's progress (0 at lift-off): the foot lands where the plan puts it
    in the world, flat on the floor. The roll's part acts only where it raises the swing
    sole (the foot on the side the robot leans to, which would strike the floor early):
    where it would lower it, on the inner leg of a robot rolled over the outer edge of its
    stance sole, that leg lacks the reach and the roll's part is left out. After the
    touch-down (and in double support) a foot keeps its last turn, which leaks to none with
    the time constant ``leak``, so that a loaded foot is not pulled across the floor by a
    change of its target.

    Parameters
    ----------
    gain : (g_x, g_y) floats in [0, 1], shares of the roll and of the pitch compensated (a
        float: both)
    deadband : float >= 0, soft dead band on the tilt per axis [rad]: the tilt of an
        undisturbed walk is left to the stabiliser
    ramp : float in (0, 1], share of the swing over which the compensation comes in
    leak : float >= 0, time constant of the leak after the touch-down [s] (0: at once)
    Ts : control period [s]
    """

    def __init__(
        self,
        *,
        gain: float | tuple[float, float],
        ramp: float,
        leak: float,
        Ts: float,
        deadband: float = 0.0,
    ) -> None:
        gx, gy = (gain, gain) if isinstance(gain, (int, float)) else gain
        self.gain = (float(gx), float(gy))
        self.ramp = float(ramp)
        self.deadband = float(deadband)
        check_swing_tilt(*self.gain, self.deadband, self.ramp, float(leak))
        if not (float(Ts) > 0.0 and math.isfinite(float(Ts))):
            raise ProblemDefinitionError(f"SwingTilt: Ts must be a period > 0 [s] (got {Ts})")
        self.alpha = 1.0 if leak <= 0.0 else float(Ts) / (float(leak) + float(Ts))
        self.turn = np.zeros((2, 2))  # rotation vector (x, y) of each sole's turn [rad]
        self.held = np.zeros((2, 2))  # the turn kept from the last swing, leaking [rad]
        self.pivot = np.zeros((2, 3))  # the point each turn is about [m]
        self._swinging = [False, False]

    def apply(
        self,
        poses: tuple[np.ndarray, np.ndarray],
        *,
        swing_foot: int | None,
        progress: float,
        tilt: tuple[float, float],
    ) -> tuple[np.ndarray, np.ndarray]:
        """The sole targets ``poses`` (left, right; (4, 4) each) turned: the swing foot's
        (``swing_foot`` 0 or 1, None in double support) by the compensation of ``tilt``
        (:func:`base_tilt_error`) at the swing's ``progress`` in [0, 1], the others by
        the turn kept from their last swing, leaking."""
        db = self.deadband
        tx = math.copysign(max(abs(float(tilt[0])) - db, 0.0), float(tilt[0]))
        ty = math.copysign(max(abs(float(tilt[1])) - db, 0.0), float(tilt[1]))
        out = []
        for f in range(2):
            self.held[f] *= 1.0 - self.alpha
            if f == swing_foot:
                v = min(max(progress / self.ramp, 0.0), 1.0)
                w = v * v * (3.0 - 2.0 * v)
                # the turn kept from before fades out as the compensation comes in
                rx = -w * self.gain[0] * tx
                if rx * (float(poses[f][1, 3]) - float(poses[1 - f][1, 3])) < 0.0:
                    rx = 0.0  # the roll's turn would lower the foot: the inner leg lacks it
                self.turn[f, 0] = (1.0 - v) * self.held[f, 0] + rx
                self.turn[f, 1] = (1.0 - v) * self.held[f, 1] - w * self.gain[1] * ty
                self.pivot[f] = poses[1 - f][:3, 3]
                self._swinging[f] = True
            else:
                if self._swinging[f]:  # touched down: the last turn is kept
                    self.held[f] = self.turn[f]
                    self._swinging[f] = False
                self.turn[f] = self.held[f]
            ax, ay = float(self.turn[f, 0]), float(self.turn[f, 1])
            if abs(ax) + abs(ay) < 1e-9:
                out.append(poses[f])
                continue
            Rt = _rotvec(ax, ay)
            T = np.array(poses[f], dtype=float)
            c = self.pivot[f]
            T[:3, :3] = Rt @ T[:3, :3]
            T[:3, 3] = c + Rt @ (T[:3, 3] - c)
            out.append(T)
        return out[0], out[1]
