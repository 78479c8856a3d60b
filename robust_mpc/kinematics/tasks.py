"""Kinematic tasks of the whole-body IK: a residual ``r(q)`` and its Jacobian ``J(q)``.

Every task is a small class with a weight; the IK (:mod:`.ik`) assembles
``min sum_i w_i |J_i dv + r_i|^2`` over the tangent step ``dv`` (nv), with
``q_next = integrate(q, dv)``. Jacobians are with respect to ``dv`` in Pinocchio's
convention (free-flyer velocity in the base frame), so that
``r(integrate(q, eps e_k)) = r(q) + eps J[:, k] + O(eps^2)``; tests check this by finite
differences.

Tasks read the kinematics from ``data`` after :func:`update_kinematics` (one call per IK
iteration for all tasks).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..exceptions import ProblemDefinitionError

__all__ = [
    "Task",
    "ComTask",
    "FramePoseTask",
    "FrameOrientationTask",
    "PostureTask",
    "update_kinematics",
    "yaw_rotation",
]


def update_kinematics(model, data, q: np.ndarray) -> None:
    """Joint placements, joint Jacobians, frame placements, COM and its Jacobian at ``q``."""
    import pinocchio as pin

    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    pin.jacobianCenterOfMass(model, data, True)


def yaw_rotation(yaw: float) -> np.ndarray:
    """Rotation matrix (3, 3) about the world z axis by ``yaw`` [rad]."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _frame_id(model, name: str) -> int:
    if not model.existFrame(name):
        raise ProblemDefinitionError(f"frame {name!r} must exist in model {model.name!r}")
    return int(model.getFrameId(name))


class Task(ABC):
    """A weighted least-squares task.

    Parameters
    ----------
    weight : float
        cost weight ``w`` (> 0) of ``w |J dv + r|^2``.
    """

    name: str = "task"
    dim: int = 0

    def __init__(self, weight: float) -> None:
        if not (np.isfinite(weight) and weight > 0):
            raise ProblemDefinitionError(f"{self.name} weight must be > 0 (got {weight!r})")
        self.weight = float(weight)

    @abstractmethod
    def residual(self, model, data) -> np.ndarray:
        """``r(q)`` (dim,) from the kinematics in ``data``."""

    @abstractmethod
    def jacobian(self, model, data) -> np.ndarray:
        """``dr/dv`` (dim, nv) from the kinematics in ``data``."""


class ComTask(Task):
    """Centre of mass at ``target`` [m] (world). Residual ``com(q) - target``."""

    name = "com"
    dim = 3

    def __init__(self, target=(0.0, 0.0, 0.0), *, weight: float = 1.0) -> None:
        super().__init__(weight)
        self.target = np.asarray(target, dtype=float).reshape(3)

    def residual(self, model, data) -> np.ndarray:
        return data.com[0] - self.target

    def jacobian(self, model, data) -> np.ndarray:
        return data.Jcom


class FramePoseTask(Task):
    """Frame pose equal to ``target`` (4x4 homogeneous, world).

    Residual ``log6(target^-1 oMf(q))`` = (linear [m], angular [rad]) in the frame; Jacobian
    ``Jlog6 J_local``.
    """

    dim = 6

    def __init__(self, model, frame: str, target=None, *, weight: float = 1.0) -> None:
        self.name = f"pose:{frame}"
        super().__init__(weight)
        self.frame = frame
        self.frame_id = _frame_id(model, frame)
        self.set_target(np.eye(4) if target is None else target)

    def set_target(self, target) -> None:
        import pinocchio as pin

        t = np.asarray(target, dtype=float)
        if t.shape != (4, 4):
            raise ProblemDefinitionError(
                f"{self.name} target must be a 4x4 homogeneous matrix (got shape {t.shape})"
            )
        self.target = pin.SE3(t)
        self._target_inv = self.target.inverse()

    def _error(self, data):
        return self._target_inv * data.oMf[self.frame_id]

    def residual(self, model, data) -> np.ndarray:
        import pinocchio as pin

        return pin.log6(self._error(data)).vector

    def jacobian(self, model, data) -> np.ndarray:
        import pinocchio as pin

        j = pin.getFrameJacobian(model, data, self.frame_id, pin.ReferenceFrame.LOCAL)
        return pin.Jlog6(self._error(data)) @ j

    def position_error(self, data) -> float:
        """Distance between the frame and its target [m]."""
        return float(np.linalg.norm(data.oMf[self.frame_id].translation - self.target.translation))

    def rotation_error(self, data) -> float:
        """Angle between the frame and its target orientation [rad]."""
        import pinocchio as pin

        r = self.target.rotation.T @ data.oMf[self.frame_id].rotation
        return float(np.linalg.norm(pin.log3(r)))


class FrameOrientationTask(Task):
    """Frame orientation equal to ``target`` (3x3, world): residual ``log3(R_t' R)``."""

    dim = 3

    def __init__(self, model, frame: str, target=None, *, weight: float = 1.0) -> None:
        self.name = f"orientation:{frame}"
        super().__init__(weight)
        self.frame = frame
        self.frame_id = _frame_id(model, frame)
        self.set_target(np.eye(3) if target is None else target)

    def set_target(self, target) -> None:
        t = np.asarray(target, dtype=float)
        if t.shape != (3, 3):
            raise ProblemDefinitionError(
                f"{self.name} target must be a 3x3 rotation (got shape {t.shape})"
            )
        self.target = t

    def residual(self, model, data) -> np.ndarray:
        import pinocchio as pin

        return pin.log3(self.target.T @ data.oMf[self.frame_id].rotation)

    def jacobian(self, model, data) -> np.ndarray:
        import pinocchio as pin

        j = pin.getFrameJacobian(model, data, self.frame_id, pin.ReferenceFrame.LOCAL)
        r = self.target.T @ data.oMf[self.frame_id].rotation
        return pin.Jlog3(r) @ j[3:, :]

    def rotation_error(self, data) -> float:
        return float(np.linalg.norm(self.residual(None, data)))


class PostureTask(Task):
    """Actuated joints near ``q_ref``: residual ``difference(q_ref, q)[6:]``.

    The Jacobian ``[0 | I]`` is exact for revolute and prismatic joints; the free-flyer
    base is not regularised.
    """

    name = "posture"

    def __init__(self, model, q_ref, *, weight: float = 1e-5) -> None:
        super().__init__(weight)
        q_ref = np.asarray(q_ref, dtype=float)
        if q_ref.shape != (model.nq,):
            raise ProblemDefinitionError(
                f"posture q_ref must have shape ({model.nq},) (got {q_ref.shape})"
            )
        self.q_ref = q_ref
        self.dim = model.nv - 6
        self._jac = np.hstack([np.zeros((self.dim, 6)), np.eye(self.dim)])
        self._q = q_ref.copy()

    def residual(self, model, data) -> np.ndarray:
        import pinocchio as pin

        return pin.difference(model, self.q_ref, self._q)[6:]

    def jacobian(self, model, data) -> np.ndarray:
        return self._jac

    def set_configuration(self, q: np.ndarray) -> None:
        """The posture residual needs ``q`` itself (the other tasks read ``data``)."""
        self._q = q
