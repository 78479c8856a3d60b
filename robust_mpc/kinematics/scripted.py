"""A scripted walking motion (COM, feet, ZMP reference) to develop the IK and replay against.

Not a gait planner (that is :mod:`robust_mpc.walking`): the ZMP reference is piecewise
linear (on the stance foot in single support, moving to the next foot in double support, as
in the paper's gait), the COM is that reference smoothed by a zero-phase Gaussian filter at
a constant height, and the swing foot follows a smooth arc. The COM therefore is not
dynamically consistent with the ZMP; it is a kinematic test input.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError
from .motion import SupportPolygon

__all__ = ["ScriptedWalk", "scripted_walk", "convex_hull"]


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (K, 2) of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted({(float(x), float(y)) for x, y in np.asarray(points, dtype=float)})
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


@dataclass(frozen=True)
class ScriptedWalk:
    """COM and feet trajectories of :func:`scripted_walk` (arrays read-only).

    Attributes
    ----------
    times : (T,) [s]; com : (T, 3) [m]; left, right : (T, 4, 4) sole poses;
    zmp : (T, 2) ZMP reference [m]; footsteps : (F, 3) ``x, y, yaw``;
    footstep_sides : (F,) +1 left / -1 right; support_polygons : tuple of SupportPolygon.
    """

    times: np.ndarray
    com: np.ndarray
    left: np.ndarray
    right: np.ndarray
    zmp: np.ndarray
    footsteps: np.ndarray
    footstep_sides: np.ndarray
    support_polygons: tuple[SupportPolygon, ...]


def _smoothstep(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def scripted_walk(
    *,
    com_height: float,
    foot_spacing: float,
    foot_length: float,
    foot_width: float,
    foot_center: tuple[float, float] = (0.0, 0.0),
    steps: int = 4,
    step_length: float = 0.10,
    step_time: float = 0.6,
    double_support: float = 0.25,
    step_height: float = 0.03,
    start_time: float = 0.6,
    end_time: float = 0.6,
    dt: float = 0.005,
    com_offset: tuple[float, float] = (0.0, 0.0),
    smoothing: float = 0.10,
) -> ScriptedWalk:
    """Straight walk in +x: ``steps`` steps starting with the left foot, feet together at the end.

    Parameters
    ----------
    com_height : float
        COM height above the ground [m].
    foot_spacing : float
        lateral distance between the sole centres [m].
    foot_length, foot_width : float
        sole rectangle [m]; ``foot_center`` its centre in the sole frame [m].
    steps : int
        number of steps (>= 1); the last one brings the feet together.
    step_length : float
        forward advance of each swing foot past the stance foot [m].
    step_time : float
        step cycle [s]; ``double_support`` its fraction spent in double support.
    step_height : float
        swing-foot apex [m].
    start_time, end_time : float
        double-support time before the first and after the last step [s].
    dt : float
        sample time [s].
    com_offset : (dx, dy)
        constant COM offset from the smoothed ZMP reference [m] (e.g. the COM x of the
        nominal posture above the ankle).
    smoothing : float
        standard deviation of the Gaussian filter from ZMP reference to COM [s].
    """
    if steps < 1:
        raise ProblemDefinitionError(f"steps must be >= 1 (got {steps})")
    if not 0.0 < double_support < 1.0:
        raise ProblemDefinitionError(f"double_support must be in (0, 1) (got {double_support})")
    if not dt > 0 or not step_time > 10 * dt:
        raise ProblemDefinitionError(
            f"dt must be > 0 and step_time > 10 dt (got dt={dt}, step_time={step_time})"
        )
    half = 0.5 * foot_spacing
    t_ss = (1.0 - double_support) * step_time
    t_ds = double_support * step_time
    # footholds: initial two, then one per step
    feet = {+1: np.array([0.0, half]), -1: np.array([0.0, -half])}
    holds = [(+1, feet[+1].copy()), (-1, feet[-1].copy())]
    swing = +1
    # (t0, t1, kind, data): data is (a, b) for "ds", (swing, start, target, stance) for "ss"
    phases: list[tuple[float, float, str, tuple[Any, ...]]] = []
    t = start_time
    phases.append((0.0, t, "ds", (np.zeros(2), feet[-swing].copy())))
    for k in range(steps):
        stance = -swing
        start = feet[swing].copy()
        x_new = feet[stance][0] + (step_length if k < steps - 1 else 0.0)
        target = np.array([x_new, swing * half])
        phases.append((t, t + t_ss, "ss", (swing, start, target, feet[stance].copy())))
        t += t_ss
        feet[swing] = target
        holds.append((swing, target.copy()))
        if k < steps - 1:
            phases.append((t, t + t_ds, "ds", (feet[stance].copy(), target.copy())))
            t += t_ds
        swing = -swing
    last = feet[-swing].copy()
    mid = 0.5 * (feet[+1] + feet[-1])
    phases.append((t, t + end_time, "ds", (last, mid)))
    t_end = t + end_time

    times = np.arange(0.0, t_end + 0.5 * dt, dt)
    n = len(times)
    zmp = np.zeros((n, 2))
    pos = {+1: np.zeros((n, 3)), -1: np.zeros((n, 3))}
    cur = {+1: holds[0][1].copy(), -1: holds[1][1].copy()}
    fc = np.asarray(foot_center, dtype=float)
    k_phase = 0
    for i, ti in enumerate(times):
        while k_phase < len(phases) - 1 and ti >= phases[k_phase][1]:
            ph = phases[k_phase]
            if ph[2] == "ss":
                cur[ph[3][0]] = ph[3][2].copy()
            k_phase += 1
        t0, t1, kind, d = phases[k_phase]
        s = (ti - t0) / max(t1 - t0, 1e-12)
        for side in (+1, -1):
            pos[side][i, :2] = cur[side]
        if kind == "ds":
            a, b = d
            # the first phase starts from the midpoint of the feet, the last one ends there;
            # otherwise the ZMP reference sits on the sole centres (foot_center)
            a = a if t0 == 0.0 else a + fc
            b = b if t1 == t_end else b + fc
            zmp[i] = a + (b - a) * _smoothstep(np.array(s))
        else:
            side, start, target, stance_xy = d
            zmp[i] = stance_xy + fc
            h = _smoothstep(np.array(s))
            pos[side][i, :2] = start + (target - start) * h
            pos[side][i, 2] = step_height * 0.5 * (1.0 - np.cos(2.0 * np.pi * np.clip(s, 0, 1)))
    # COM: Gaussian-smoothed ZMP reference (edge-padded), constant height
    sig = max(smoothing / dt, 1e-9)
    half_w = int(4 * sig) + 1
    kern = np.exp(-0.5 * (np.arange(-half_w, half_w + 1) / sig) ** 2)
    kern /= kern.sum()
    com = np.empty((n, 3))
    for ax in range(2):
        padded = np.pad(zmp[:, ax], half_w, mode="edge")
        com[:, ax] = np.convolve(padded, kern, mode="valid") + com_offset[ax]
    com[:, 2] = com_height

    def poses(p: np.ndarray) -> np.ndarray:
        out = np.tile(np.eye(4), (n, 1, 1))
        out[:, :3, 3] = p
        return out

    # support polygons
    corners = (
        np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]) * [foot_length, foot_width]
        + fc
    )
    polys = []
    cur = {+1: holds[0][1].copy(), -1: holds[1][1].copy()}
    for t0, t1, kind, d in phases:
        if kind == "ss":
            side, start, target, stance_xy = d
            polys.append(SupportPolygon(t0, t1, corners + stance_xy))
            cur[side] = target.copy()
        else:
            polys.append(
                SupportPolygon(
                    t0, t1, convex_hull(np.vstack([corners + cur[+1], corners + cur[-1]]))
                )
            )
    steps_arr = np.array([[p[0], p[1], 0.0] for _, p in holds])
    sides = np.array([s for s, _ in holds], dtype=float)
    walk = ScriptedWalk(
        times=times,
        com=com,
        left=poses(pos[+1]),
        right=poses(pos[-1]),
        zmp=zmp,
        footsteps=steps_arr,
        footstep_sides=sides,
        support_polygons=tuple(polys),
    )
    for a in (walk.times, walk.com, walk.left, walk.right, walk.zmp):
        a.setflags(write=False)
    walk.footsteps.setflags(write=False)
    walk.footstep_sides.setflags(write=False)
    return walk
