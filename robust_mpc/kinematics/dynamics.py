"""Inverse dynamics of a floating-base robot in contact: the joint torques of a motion.

For a floating-base robot, ``M(q) a + h(q, v) = S' tau + sum_i J_i(q)' f_i``: the six base
rows have no actuator, so the contact wrenches ``f_i`` must supply the base's rate of change
of momentum, and the joint torques follow from the remaining rows. With one contact the
wrench is unique (its 6x6 base block of ``J'`` is invertible away from singular legs);
with several it is not, and :func:`contact_inverse_dynamics` picks the one that gives each
contact a share of the load: the weighted least-norm solution with weights ``1 / share``
(a contact with share 0 takes no load).

:class:`TorqueFeedForward` applies this online to a sampled configuration trajectory (the
IK output of a walking loop): velocities and accelerations by backward differences on the
configuration manifold, the accelerations low-passed (a re-planned swing target makes the
second difference spike), and the torques of the actuated joints in a chosen order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robust_mpc.exceptions import ProblemDefinitionError

__all__ = ["ContactDynamics", "contact_inverse_dynamics", "TorqueFeedForward"]


@dataclass(frozen=True)
class ContactDynamics:
    """Result of :func:`contact_inverse_dynamics`.

    Attributes
    ----------
    tau : (nv - 6,) joint torques [N m] (the velocity order of the model after the base)
    wrenches : (n_contacts, 6) contact wrenches ``[force, moment]`` at the contact frames'
        origins, in world-aligned axes [N, N m]
    residual : float, ``|M a + h - S' tau - J' f|`` (0 up to round-off)
    """

    tau: np.ndarray
    wrenches: np.ndarray
    residual: float


def contact_inverse_dynamics(
    model, data, q, v, a, frames: Sequence[int], shares: Sequence[float] | np.ndarray
) -> ContactDynamics:
    """Joint torques and contact wrenches of the motion ``(q, v, a)`` of a free-flyer model.

    Parameters
    ----------
    model, data : Pinocchio model (free-flyer root joint) and its data
    q, v, a : configuration (nq,), velocity and acceleration (nv,)
    frames : frame ids of the contacts (e.g. the two soles)
    shares : (len(frames),) load share of each contact, >= 0, not all 0; a contact with
        share 0 carries no wrench (a swing foot)
    """
    import pinocchio as pin

    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    a = np.asarray(a, dtype=float)
    if q.shape != (model.nq,) or v.shape != (model.nv,) or a.shape != (model.nv,):
        raise ProblemDefinitionError(
            f"q, v, a must have shapes ({model.nq},), ({model.nv},), ({model.nv},) "
            f"(got {q.shape}, {v.shape}, {a.shape})"
        )
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
        raise ProblemDefinitionError("q, v and a must contain only finite numbers")
    s = np.asarray(shares, dtype=float).reshape(-1)
    if len(frames) == 0 or s.shape != (len(frames),):
        raise ProblemDefinitionError(
            f"shares must have one entry per contact frame ({len(frames)}) (got {s.shape})"
        )
    if not (np.all(np.isfinite(s)) and np.all(s >= 0) and s.sum() > 0):
        raise ProblemDefinitionError(f"shares must be >= 0 and not all 0 (got {s.tolist()})")
    tau_full = pin.rnea(model, data, q, v, a)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    active = [i for i in range(len(frames)) if s[i] > 0]
    J = [pin.getFrameJacobian(model, data, int(frames[i]), pin.LOCAL_WORLD_ALIGNED) for i in active]
    A = np.hstack([Ji[:, :6].T for Ji in J])  # 6 x 6m: base rows of J'
    w = np.concatenate([np.full(6, s[i]) for i in active])
    # min sum_i |f_i|^2 / s_i  s.t.  A f = (M a + h)_base
    f = w * (A.T @ np.linalg.solve((A * w) @ A.T, tau_full[:6]))
    Jc = np.vstack(J)
    gen = tau_full - Jc.T @ f
    wrenches = np.zeros((len(frames), 6))
    for n, i in enumerate(active):
        wrenches[i] = f[6 * n : 6 * n + 6]
    return ContactDynamics(
        tau=gen[6:].copy(), wrenches=wrenches, residual=float(np.linalg.norm(gen[:6]))
    )


class TorqueFeedForward:
    """Online joint-torque feed-forward of a sampled configuration trajectory.

    Each call adds one configuration (the IK output of a walking loop). Velocities and
    accelerations are backward differences on the configuration manifold, the
    accelerations low-passed (a re-planned swing target makes the second difference spike).
    A contact frame carries load when it is within ``contact_height`` of the floor in that
    configuration (so a swing foot that the IK has not yet brought down carries none); with
    two in contact the load is split by where ``zmp`` lies on the segment between them
    (clipped to [0.02, 0.98]), equally without a ``zmp``.

    Parameters
    ----------
    model : Pinocchio model with a free-flyer root
    frames : contact frame ids (soles)
    joint_v_index : (n,) velocity index of each actuated joint in the output order
    dt : sampling period of the configurations [s]
    accel_filter : time constant of the first-order low-pass on the accelerations [s]
        (0: none)
    contact_height : [m]
    floor_height : [m]
    """

    def __init__(
        self,
        model,
        frames: Sequence[int],
        joint_v_index: Sequence[int],
        dt: float,
        *,
        accel_filter: float = 0.02,
        contact_height: float = 1e-3,
        floor_height: float = 0.0,
    ) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ProblemDefinitionError(f"dt must be a positive period in seconds (got {dt!r})")
        if not (np.isfinite(accel_filter) and accel_filter >= 0):
            raise ProblemDefinitionError(f"accel_filter must be >= 0 s (got {accel_filter!r})")
        if not (np.isfinite(contact_height) and contact_height > 0):
            raise ProblemDefinitionError(f"contact_height must be > 0 m (got {contact_height!r})")
        if len(frames) == 0:
            raise ProblemDefinitionError("frames must name at least one contact frame")
        self.model = model
        self.data = model.createData()
        self.frames = tuple(int(f) for f in frames)
        self.vidx = np.asarray(joint_v_index, dtype=int)
        if np.any(self.vidx < 6) or np.any(self.vidx >= model.nv):
            raise ProblemDefinitionError("joint_v_index must index actuated joints (6 .. nv-1)")
        self.dt = float(dt)
        self.alpha = dt / (accel_filter + dt) if accel_filter > 0 else 1.0
        self.contact_height = float(contact_height)
        self.floor_height = float(floor_height)
        self.last_shares = np.zeros(len(self.frames))
        self.reset()

    def reset(self) -> None:
        self._q: list[np.ndarray] = []
        self._a: np.ndarray | None = None

    def shares(self, q, zmp=None) -> np.ndarray:
        """Load share of each contact frame in the configuration ``q``."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.model, self.data, q)
        pos = [self.data.oMf[f].translation for f in self.frames]
        s = np.array([1.0 if p[2] - self.floor_height < self.contact_height else 0.0 for p in pos])
        if s.sum() == 0:
            s[:] = 1.0  # nothing near the floor: let every frame share
        on = np.flatnonzero(s)
        if len(on) == 2 and zmp is not None and np.all(np.isfinite(zmp)):
            a_, b_ = pos[on[0]][:2], pos[on[1]][:2]
            d = a_ - b_
            nd = float(d @ d)
            if nd > 1e-12:
                w = float(np.clip((np.asarray(zmp, dtype=float)[:2] - b_) @ d / nd, 0.02, 0.98))
                s[on[0]], s[on[1]] = w, 1.0 - w
        return s

    def __call__(self, q, zmp=None) -> np.ndarray | None:
        """Add the configuration ``q`` of this sample; the joint torques (n,) of the motion
        at it, or None for the first two samples. ``zmp`` (2,) splits a double support."""
        import pinocchio as pin

        self._q.append(np.asarray(q, dtype=float).copy())
        if len(self._q) > 3:
            self._q.pop(0)
        if len(self._q) < 3:
            return None
        q2, q1, q0 = self._q
        v0 = pin.difference(self.model, q1, q0) / self.dt
        v1 = pin.difference(self.model, q2, q1) / self.dt
        a = (v0 - v1) / self.dt
        if self._a is None:
            self._a = a
        else:
            self._a = self._a + self.alpha * (a - self._a)
        self.last_shares = self.shares(q0, zmp)
        res = contact_inverse_dynamics(
            self.model, self.data, q0, v0, self._a, self.frames, self.last_shares
        )
        return res.tau[self.vidx - 6]
