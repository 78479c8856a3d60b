"""Whole-body inverse kinematics with Pinocchio and a small CasADi QP per iteration.

Formulation (one Gauss-Newton iteration at configuration ``q``)::

    min_dv   sum_i w_i |J_i(q) dv + r_i(q)|^2 + mu |dv|^2
    s.t.     q_lo - q <= dv_j <= q_hi - q      for every bounded 1-dof joint j
             |dv|_inf <= max_step
    q  <-  integrate(q, dv)

with the tasks of :mod:`.tasks`: COM position (3), left and right sole poses (6 + 6), torso
orientation (3, upright with the requested yaw) and a posture regularisation to the nominal
configuration (nv - 6). Weights default to 1 for the COM and the feet, 1e-2 for the torso
and 1e-6 for the posture, so that the COM and the feet are met to well under a millimetre
while the torso and posture use the remaining freedom. Iterations stop when the step is
below ``step_tolerance`` or after ``max_iterations``; each tick starts from the previous
solution, so a 5 ms trajectory needs one to three iterations per tick.

The QP is built once with :func:`casadi.conic` (qpOASES by default): only ``H``, ``g`` and
the bounds change per iteration. :meth:`WholeBodyIK.build_qp` exposes the numbers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError, SolverError
from ..qp import _quiet_stdout
from .tasks import (
    ComTask,
    FrameOrientationTask,
    FramePoseTask,
    PostureTask,
    Task,
    update_kinematics,
    yaw_rotation,
)

__all__ = ["IKWeights", "IKOptions", "IKTick", "IKTrajectory", "WholeBodyIK", "feet_yaw"]


@dataclass(frozen=True)
class IKWeights:
    """Task weights of the IK cost (dimensionless; residuals in m and rad).

    Parameters
    ----------
    com, feet, torso, posture : float
        weights of the COM, sole-pose, torso-orientation and posture tasks (> 0).
    damping : float
        ``mu`` of the step regularisation ``mu |dv|^2`` (>= 0).
    """

    com: float = 1.0
    feet: float = 1.0
    torso: float = 1e-2
    posture: float = 1e-6
    damping: float = 1e-8

    def __post_init__(self) -> None:
        for name in ("com", "feet", "torso", "posture"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ProblemDefinitionError(f"IKWeights.{name} must be > 0 (got {v!r})")
        if not (np.isfinite(self.damping) and self.damping >= 0):
            raise ProblemDefinitionError(f"IKWeights.damping must be >= 0 (got {self.damping!r})")


@dataclass(frozen=True)
class IKOptions:
    """Iteration options.

    Parameters
    ----------
    max_iterations : int
        Gauss-Newton iterations per tick (>= 1).
    first_iterations : int
        iterations allowed on the first tick of a trajectory (from the nominal posture).
    step_tolerance : float
        stop when ``|dv|_inf`` is below this [rad or m].
    max_step : float
        bound on ``|dv|_inf`` per iteration [rad or m].
    limit_margin : float
        a joint closer than this to a bound counts as "at the limit" [rad].
    solver : str
        CasADi conic plug-in (``"qpoases"``, ``"osqp"``, ...).
    """

    max_iterations: int = 4
    first_iterations: int = 50
    step_tolerance: float = 1e-4
    max_step: float = 0.3
    limit_margin: float = 1e-6
    solver: str = "qpoases"

    def __post_init__(self) -> None:
        if int(self.max_iterations) < 1 or int(self.first_iterations) < 1:
            raise ProblemDefinitionError(
                f"max_iterations and first_iterations must be >= 1 (got "
                f"{self.max_iterations}, {self.first_iterations})"
            )
        if not self.max_step > 0:
            raise ProblemDefinitionError(f"max_step must be > 0 (got {self.max_step!r})")


@dataclass(frozen=True)
class IKTick:
    """Result of one IK tick.

    Attributes
    ----------
    q : numpy.ndarray
        configuration (nq,).
    com_error, left_error, right_error : float
        distance to the COM and sole targets [m].
    left_rotation_error, right_rotation_error, torso_error : float
        orientation errors [rad].
    iterations : int
        Gauss-Newton iterations used.
    limits_hit : tuple of str
        joints at a bound.
    seconds : float
        wall time of the tick [s].
    """

    q: np.ndarray
    com_error: float
    left_error: float
    right_error: float
    left_rotation_error: float
    right_rotation_error: float
    torso_error: float
    iterations: int
    limits_hit: tuple[str, ...]
    seconds: float


def _ro(a: np.ndarray, dtype=float) -> np.ndarray:
    a = np.array(a, dtype=dtype)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class IKTrajectory:
    """Joint trajectory from :meth:`WholeBodyIK.track` and its per-tick errors.

    Arrays are read-only; errors in m (positions) and rad (orientations), times in s.
    """

    times: np.ndarray
    q: np.ndarray
    com_error: np.ndarray
    left_error: np.ndarray
    right_error: np.ndarray
    left_rotation_error: np.ndarray
    right_rotation_error: np.ndarray
    torso_error: np.ndarray
    iterations: np.ndarray
    seconds: np.ndarray
    at_limit: np.ndarray  # (T, n_bounded) bool
    bounded_joints: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    q_index: np.ndarray  # index in q of each bounded joint
    extra: dict = field(default_factory=dict)

    @property
    def worst_com_error(self) -> float:
        return float(self.com_error.max())

    @property
    def worst_foot_error(self) -> float:
        return float(max(self.left_error.max(), self.right_error.max()))

    @property
    def worst_foot_rotation_error(self) -> float:
        return float(max(self.left_rotation_error.max(), self.right_rotation_error.max()))

    @property
    def joints_at_limits(self) -> tuple[str, ...]:
        """Joints that touched a bound at some tick."""
        hit = np.any(self.at_limit, axis=0).reshape(-1)
        return tuple(n for n, h in zip(self.bounded_joints, hit, strict=True) if h)

    @property
    def limit_violation(self) -> float:
        """Largest excursion beyond a joint bound [rad] (0 when the limits hold)."""
        qj = self.q[:, self.q_index]
        return float(max(0.0, (self.lower - qj).max(), (qj - self.upper).max()))

    @property
    def mean_tick_seconds(self) -> float:
        return float(self.seconds.mean())

    def summary(self) -> dict[str, float | int | tuple[str, ...]]:
        """The figures worth printing."""
        return {
            "ticks": len(self.times),
            "worst_com_error_m": self.worst_com_error,
            "worst_foot_error_m": self.worst_foot_error,
            "worst_foot_rotation_error_rad": self.worst_foot_rotation_error,
            "worst_torso_error_rad": float(self.torso_error.max()),
            "limit_violation_rad": self.limit_violation,
            "joints_at_limits": self.joints_at_limits,
            "mean_tick_ms": 1e3 * self.mean_tick_seconds,
            "max_tick_ms": 1e3 * float(self.seconds.max()),
            "mean_iterations": float(self.iterations.mean()),
        }


def feet_yaw(left: np.ndarray, right: np.ndarray) -> float:
    """Yaw [rad] of the mean heading of two sole rotations (3x3 each)."""
    x = left[:2, 0] + right[:2, 0]
    return float(np.arctan2(x[1], x[0]))


class WholeBodyIK:
    """COM + both soles + upright torso + posture, within joint limits.

    Parameters
    ----------
    model : pinocchio.Model
        a model with a free-flyer first joint.
    left_sole, right_sole, torso : str
        frame names.
    q_nominal : array (nq,)
        nominal posture: regularisation target, start of trajectories; its torso
        orientation (yaw removed) defines "upright".
    weights : IKWeights
    options : IKOptions
    """

    def __init__(
        self,
        model,
        *,
        left_sole: str,
        right_sole: str,
        torso: str,
        q_nominal,
        weights: IKWeights | None = None,
        options: IKOptions | None = None,
    ) -> None:
        import casadi as ca
        import pinocchio as pin

        self.model = model
        self.data = model.createData()
        self.weights = weights or IKWeights()
        self.options = options or IKOptions()
        if model.njoints < 2 or model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ProblemDefinitionError(
                "model must have a free-flyer first joint (build it with pin.JointModelFreeFlyer())"
            )
        q_nominal = np.asarray(q_nominal, dtype=float)
        if q_nominal.shape != (model.nq,):
            raise ProblemDefinitionError(
                f"q_nominal must have shape ({model.nq},) (got {q_nominal.shape})"
            )
        self.q_nominal = q_nominal.copy()
        w = self.weights
        self.com_task = ComTask(weight=w.com)
        self.left_task = FramePoseTask(model, left_sole, weight=w.feet)
        self.right_task = FramePoseTask(model, right_sole, weight=w.feet)
        self.torso_task = FrameOrientationTask(model, torso, weight=w.torso)
        self.posture_task = PostureTask(model, self.q_nominal, weight=w.posture)
        self.tasks: tuple[Task, ...] = (
            self.com_task,
            self.left_task,
            self.right_task,
            self.torso_task,
            self.posture_task,
        )
        # "upright": the nominal torso orientation with its yaw removed
        pin.framesForwardKinematics(model, self.data, self.q_nominal)
        r0 = self.data.oMf[self.torso_task.frame_id].rotation
        self._torso_upright = yaw_rotation(-np.arctan2(r0[1, 0], r0[0, 0])) @ r0
        # bounded 1-dof joints
        names, iq, iv = [], [], []
        for j in range(2, model.njoints):
            jm = model.joints[j]
            if jm.nq == 1 and jm.nv == 1:
                lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
                if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
                    names.append(model.names[j])
                    iq.append(jm.idx_q)
                    iv.append(jm.idx_v)
        self.bounded_joints = tuple(names)
        self._iq = np.array(iq, dtype=int)
        self._iv = np.array(iv, dtype=int)
        self.lower = model.lowerPositionLimit[self._iq].copy()
        self.upper = model.upperPositionLimit[self._iq].copy()
        nv = model.nv
        opts: dict[str, Any] = {"error_on_fail": False}
        if self.options.solver == "qpoases":
            opts.update({"printLevel": "none", "sparse": False})
        elif self.options.solver == "osqp":
            opts.update({"osqp": {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10}})
        self._banner = self.options.solver == "qpoases"
        try:
            with _quiet_stdout(self._banner):
                self._qp = ca.conic(
                    "wbik",
                    self.options.solver,
                    {"h": ca.Sparsity.dense(nv, nv), "a": ca.Sparsity(0, nv)},
                    opts,
                )
        except RuntimeError as err:
            raise ProblemDefinitionError(
                f"solver must be a CasADi conic plug-in available here (got "
                f"{self.options.solver!r}): {err}"
            ) from err

    # ------------------------------------------------------------------ targets
    def set_targets(self, *, com, left, right, torso_yaw: float | None = None) -> None:
        """COM target (3,) [m], sole targets (4x4 world poses), torso yaw [rad].

        ``torso_yaw`` defaults to the mean heading of the two soles.
        """
        self.com_task.target = np.asarray(com, dtype=float).reshape(3)
        self.left_task.set_target(left)
        self.right_task.set_target(right)
        if torso_yaw is None:
            torso_yaw = feet_yaw(self.left_task.target.rotation, self.right_task.target.rotation)
        self.torso_task.set_target(yaw_rotation(torso_yaw) @ self._torso_upright)

    # ------------------------------------------------------------------ numbers
    def _update(self, q: np.ndarray) -> None:
        update_kinematics(self.model, self.data, q)
        self.posture_task.set_configuration(q)

    def residuals(self, q) -> dict[str, np.ndarray]:
        """Each task's residual at ``q``."""
        self._update(np.asarray(q, dtype=float))
        return {t.name: np.array(t.residual(self.model, self.data)) for t in self.tasks}

    def jacobians(self, q) -> dict[str, np.ndarray]:
        """Each task's Jacobian (dim, nv) at ``q``."""
        self._update(np.asarray(q, dtype=float))
        return {t.name: np.array(t.jacobian(self.model, self.data)) for t in self.tasks}

    def build_qp(self, q) -> dict[str, np.ndarray]:
        """The QP of one iteration at ``q``: ``H``, ``g``, ``lbx``, ``ubx``.

        ``min 1/2 dv' H dv + g' dv`` s.t. ``lbx <= dv <= ubx``.
        """
        q = np.asarray(q, dtype=float)
        self._update(q)
        nv = self.model.nv
        h = np.zeros((nv, nv))
        g = np.zeros(nv)
        model, data = self.model, self.data
        for t in self.tasks:
            r = t.residual(model, data)
            if type(t) is PostureTask:
                # J = [0 | I]: J'J is 1 on the joints' diagonal, J'r is [0, r] (the same
                # numbers as the products, without them)
                h.flat[6 * (nv + 1) :: nv + 1] += 2.0 * t.weight
                g[6:] += (2.0 * t.weight) * r
                continue
            j = t.jacobian(model, data)
            h += (2.0 * t.weight) * (j.T @ j)
            g += (2.0 * t.weight) * (j.T @ r)
        h.flat[:: nv + 1] += 2.0 * self.weights.damping
        step = self.options.max_step
        lbx = np.full(nv, -step)
        ubx = np.full(nv, step)
        qj = q[self._iq]
        lbx[self._iv] = np.clip(self.lower - qj, -step, 0.0)
        ubx[self._iv] = np.clip(self.upper - qj, 0.0, step)
        return {"H": h, "g": g, "lbx": lbx, "ubx": ubx}

    def step(self, q) -> tuple[np.ndarray, np.ndarray]:
        """One iteration: ``(q_next, dv)``."""
        import pinocchio as pin

        qp = self.build_qp(q)
        with _quiet_stdout(self._banner):  # qpOASES prints its licence at the first solve
            sol = self._qp(h=qp["H"], g=qp["g"], lbx=qp["lbx"], ubx=qp["ubx"])
        self._banner = False
        stats = self._qp.stats()
        if not stats.get("success", False):
            raise SolverError(
                f"IK QP failed ({stats.get('return_status', '?')})",
                solver=self.options.solver,
                status=str(stats.get("return_status", "")),
                qp_data=qp,
            )
        dv = np.asarray(sol["x"]).ravel()
        # the QP may end a hair outside a bound: project
        dv = np.clip(dv, qp["lbx"], qp["ubx"])
        return pin.integrate(self.model, np.asarray(q, dtype=float), dv), dv

    def solve(
        self,
        q,
        *,
        com,
        left,
        right,
        torso_yaw: float | None = None,
        max_iterations: int | None = None,
    ) -> IKTick:
        """Iterate from ``q`` towards the targets; errors measured at the result."""
        t0 = time.perf_counter()
        self.set_targets(com=com, left=left, right=right, torso_yaw=torso_yaw)
        q = np.asarray(q, dtype=float).copy()
        n = int(max_iterations or self.options.max_iterations)
        it = 0
        while it < n:
            q, dv = self.step(q)
            it += 1
            if np.max(np.abs(dv)) < self.options.step_tolerance:
                break
        # errors at the final q
        self._update(q)
        d = self.data
        qj = q[self._iq]
        m = self.options.limit_margin
        hits = tuple(
            nm
            for nm, x, lo, hi in zip(self.bounded_joints, qj, self.lower, self.upper, strict=True)
            if x <= lo + m or x >= hi - m
        )
        return IKTick(
            q=q,
            com_error=float(np.linalg.norm(self.com_task.residual(self.model, d))),
            left_error=self.left_task.position_error(d),
            right_error=self.right_task.position_error(d),
            left_rotation_error=self.left_task.rotation_error(d),
            right_rotation_error=self.right_task.rotation_error(d),
            torso_error=self.torso_task.rotation_error(d),
            iterations=it,
            limits_hit=hits,
            seconds=time.perf_counter() - t0,
        )

    # ------------------------------------------------------------------ trajectories
    @staticmethod
    def _poses(name: str, a, n: int) -> np.ndarray:
        a = np.asarray(a, dtype=float)
        if a.shape == (n, 3):
            out = np.tile(np.eye(4), (n, 1, 1))
            out[:, :3, 3] = a
            return out
        if a.shape == (n, 4, 4):
            return a
        raise ProblemDefinitionError(
            f"{name} must have shape ({n}, 3) (positions, flat soles) or ({n}, 4, 4) "
            f"(poses) to match times (got {a.shape})"
        )

    def track(self, times, com, left, right, *, torso_yaw=None, q0=None) -> IKTrajectory:
        """Joint trajectory following COM and sole trajectories.

        Parameters
        ----------
        times : array (T,)
            strictly increasing [s].
        com : array (T, 3)
            COM targets [m].
        left, right : array (T, 3) or (T, 4, 4)
            sole targets: positions (flat soles, zero yaw) or homogeneous poses [m].
        torso_yaw : array (T,), optional
            torso yaw [rad]; defaults to the mean heading of the soles.
        q0 : array (nq,), optional
            start configuration (default ``q_nominal``).

        Raises
        ------
        ProblemDefinitionError
            mismatched shapes, non-increasing times.
        """
        times = np.asarray(times, dtype=float)
        if times.ndim != 1 or len(times) < 1:
            raise ProblemDefinitionError(
                f"times must be a 1-D array of length >= 1 (got shape {times.shape})"
            )
        n = len(times)
        if n > 1 and not np.all(np.diff(times) > 0):
            raise ProblemDefinitionError("times must be strictly increasing")
        com = np.asarray(com, dtype=float)
        if com.shape != (n, 3):
            raise ProblemDefinitionError(
                f"com must have shape ({n}, 3) to match times (got {com.shape})"
            )
        lp = self._poses("left", left, n)
        rp = self._poses("right", right, n)
        if torso_yaw is not None:
            torso_yaw = np.asarray(torso_yaw, dtype=float)
            if torso_yaw.shape != (n,):
                raise ProblemDefinitionError(
                    f"torso_yaw must have shape ({n},) to match times (got {torso_yaw.shape})"
                )
        q = self.q_nominal.copy() if q0 is None else np.asarray(q0, dtype=float).copy()
        if q.shape != (self.model.nq,):
            raise ProblemDefinitionError(f"q0 must have shape ({self.model.nq},) (got {q.shape})")
        nb = len(self.bounded_joints)
        out_q = np.empty((n, self.model.nq))
        errs = np.empty((n, 6))
        iters = np.empty(n, dtype=int)
        secs = np.empty(n)
        at_limit = np.zeros((n, nb), dtype=bool)
        index = {nm: k for k, nm in enumerate(self.bounded_joints)}
        for k in range(n):
            tick = self.solve(
                q,
                com=com[k],
                left=lp[k],
                right=rp[k],
                torso_yaw=None if torso_yaw is None else torso_yaw[k],
                max_iterations=self.options.first_iterations if k == 0 else None,
            )
            q = tick.q
            out_q[k] = q
            errs[k] = (
                tick.com_error,
                tick.left_error,
                tick.right_error,
                tick.left_rotation_error,
                tick.right_rotation_error,
                tick.torso_error,
            )
            iters[k] = tick.iterations
            secs[k] = tick.seconds
            for nm in tick.limits_hit:
                at_limit[k, index[nm]] = True
        return IKTrajectory(
            times=_ro(times),
            q=_ro(out_q),
            com_error=_ro(errs[:, 0]),
            left_error=_ro(errs[:, 1]),
            right_error=_ro(errs[:, 2]),
            left_rotation_error=_ro(errs[:, 3]),
            right_rotation_error=_ro(errs[:, 4]),
            torso_error=_ro(errs[:, 5]),
            iterations=_ro(iters, int),
            seconds=_ro(secs),
            at_limit=_ro(at_limit, bool),
            bounded_joints=self.bounded_joints,
            lower=_ro(self.lower),
            upper=_ro(self.upper),
            q_index=_ro(self._iq, int),
        )
