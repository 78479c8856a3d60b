"""Whole-body IK of one tick: sole targets, the fast solve, the sole-residual correction."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["fast_ik_solve", "foot_pose", "solve_ik", "sole_targets", "SoleCorrection"]


def fast_ik_solve(
    ik, q, *, com, left, right, max_iterations: int, torso_turn: np.ndarray | None = None
) -> np.ndarray:
    """``ik.solve(...).q`` without the error report: each iteration's box-bounded QP is
    solved by its unconstrained minimiser when that lies inside the box (then it is the
    QP's solution, the problem being convex), else by the IK's own QP solver. The torso
    target is turned by the world rotation vector ``(torso_turn[0], torso_turn[1], 0)``
    [rad] when given."""
    import pinocchio as pin

    ik.set_targets(com=com, left=left, right=right)
    if torso_turn is not None:
        from .posture import tilt_rotation

        ik.torso_task.set_target(tilt_rotation(torso_turn) @ ik.torso_task.target)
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


def foot_pose(pos: np.ndarray, yaw: float, roll: float = 0.0, pitch: float = 0.0) -> np.ndarray:
    """Homogeneous (4, 4) sole pose at ``pos`` (3,) [m], rotated ``Rz(yaw) Ry(pitch) Rx(roll)``
    [rad]."""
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


def sole_targets(
    command: np.ndarray, yaw: np.ndarray, tilt: np.ndarray, offset: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """IK targets (4, 4) of the left and right sole: the commanded positions ``command``
    (2, 3) [m] with the plan's ``yaw`` (2,), the ankle ``tilt`` (2, [roll, pitch]) [rad] and
    the horizontal sole correction ``offset`` (2, 2) [m] added."""
    lpose = foot_pose(command[0], float(yaw[0]), *tilt[0])
    rpose = foot_pose(command[1], float(yaw[1]), *tilt[1])
    lpose[:2, 3] += offset[0]
    rpose[:2, 3] += offset[1]
    return lpose, rpose


def solve_ik(
    ik: Any,
    q: np.ndarray,
    *,
    com: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    iterations: int,
    fast: bool = True,
    torso_turn: np.ndarray | None = None,
) -> np.ndarray:
    """The IK configuration for the COM target (3,) and both sole poses, from ``q``
    (:func:`fast_ik_solve` or the IK's own solve; ``torso_turn`` needs the fast one)."""
    if fast:
        return fast_ik_solve(
            ik,
            q,
            com=com,
            left=left,
            right=right,
            max_iterations=iterations,
            torso_turn=torso_turn,
        )
    return ik.solve(q, com=com, left=left, right=right, max_iterations=iterations).q


class SoleCorrection:
    """Integral action on the IK's horizontal sole residual.

    Each tick the residual of the last solution (the commanded sole position minus the
    sole's position in the IK configuration, x and y) times ``gain`` is added to the
    correction, which is clipped to ``+-limit`` [m] per component and added to the next
    sole targets (:func:`sole_targets`).

    Parameters
    ----------
    ik : WholeBodyIK (its Pinocchio model and sole frames)
    gain : float in [0, 1] per tick
    limit : float [m]
    """

    def __init__(self, ik: Any, *, gain: float, limit: float) -> None:
        self.model = ik.model
        self.frame_data = self.model.createData()
        self.frames = (ik.left_task.frame_id, ik.right_task.frame_id)
        self.gain = float(gain)
        self.limit = float(limit)

    def update(self, q: np.ndarray, command: np.ndarray, offset: np.ndarray) -> np.ndarray:
        """The new correction (2, 2) after the IK solution ``q`` for the commanded sole
        positions ``command`` (2, 3) with the correction ``offset`` (2, 2)."""
        import pinocchio as pin

        offset = np.array(offset, dtype=float)
        pin.forwardKinematics(self.model, self.frame_data, q)
        for f, fid in enumerate(self.frames):
            pin.updateFramePlacement(self.model, self.frame_data, fid)
            res = command[f, :2] - self.frame_data.oMf[fid].translation[:2]
            offset[f] += self.gain * res
        np.clip(offset, -self.limit, self.limit, out=offset)
        return offset
