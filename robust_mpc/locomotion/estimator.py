"""The state estimator: base, COM and contacts of a position-controlled humanoid from its
sensors (:mod:`robust_mpc.physics.sensors`), contact-aided.

Everything the walking controller reads comes from :meth:`StateEstimator.update`, one call
per control tick (``docs/estimation.md``):

1. **Base orientation.** The gyro integrated on the estimate, ``q <- q (x) exp(w Ts)``, then
   pulled towards the IMU's orientation by ``orientation_gain`` per tick (a complementary
   filter: the gyro's noise is integrated away, its bias and the drift corrected by the
   orientation sensor).
2. **Leg kinematics.** One Pinocchio forward kinematics per tick of the encoder angles with
   the estimated base orientation and the base at the origin gives the sole frames
   ``r_i`` and the COM ``r_c`` relative to the base.
3. **Contacts** (:class:`~.contact.ContactDetector`) from the F/T normal forces. A foot in
   contact does not move: its world position is latched at touch-down, ``p_i = p_b + r_i``.
   It may turn, and then it turns about its centre of pressure (it rolls on its heel, its
   toe or the edge of a step, it yaws about the point it rests on): with
   ``pivot_on_cop`` the latch follows, ``p_i <- p_i + (R_i' - R_i) c_i`` with ``R_i'`` the
   sole rotation of the last tick and ``c_i`` the CoP in the sole frame, so that the CoP
   stays in place.
4. **Base position** ``p_b = sum_i w_i (p_i - r_i)`` over the feet in contact, weighted by
   their normal forces; the kinematic COM ``c_kin = p_b + r_c``.
5. **Centre of pressure** of each foot from its F/T wrench and the sole plane,
   ``p_x = -m_y / f_z``, ``p_y = m_x / f_z`` in the sole frame, turned into the world with the
   estimated sole pose; the total CoP is their force-weighted mean.
6. **COM Kalman filter** per horizontal axis over ``[c, cdot]`` with the LIPM
   ``cddot = omega^2 (c - p)`` (exact discretisation, the measured CoP ``p`` as input, a
   white acceleration as process noise) corrected by ``c_kin``. Both axes share the model,
   so one covariance serves both.
7. **Delay.** The filter runs at the time of the delivered samples; with ``predict_delay``
   the state is predicted over the sensor delay with the LIPM and the last CoP.
8. **Pushes.** The horizontal external force is what the momentum balance leaves,
   ``m a - sum_i f_i`` (the IMU's acceleration in the world for the COM's, the F/T forces
   for the contact forces). With ``push_force > 0`` a push is detected when it exceeds
   ``push_force`` while the detector is armed; it arms once the force stayed under
   ``push_force`` for ``push_rearm``, at the start and after each push (the disturbed
   steps after a push give peaks of their own).

The vertical COM is ``c_kin`` through a first-order low-pass, its velocity the filtered
difference; the base height and tilt and the heading come from the estimated base.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError
from ..physics.sensors import (
    SensorReadings,
    quaternion_matrix,
    quaternion_product,
    rotation_quaternion,
)
from .contact import ContactDetector

__all__ = ["Estimate", "Sensing", "StateEstimator", "lipm_matrices"]

_G = 9.81


@dataclass(frozen=True)
class Estimate:
    """The controller's view of the robot: the attributes of
    :class:`~robust_mpc.physics.sim.Measurement`, estimated, plus the contacts and poses.

    Attributes
    ----------
    t : time of the estimate [s]
    com, com_velocity : (3,) [m, m/s]
    cop : (2,) total centre of pressure [m] (NaN without force)
    normal_force : float [N]; foot_forces (n_feet,) [N]
    foot_wrenches : (n_feet, 6) world-frame force and moment about each foot (F/T) frame
        origin [N, N m]
    foot_cops : (n_feet, 2) [m] (NaN without force)
    base_height : float [m]; base_tilt : float [rad]
    other_contact : bool, always False (the F/T sensors see the feet only)
    foot_contacts : (n_feet,) bool, the detected contacts
    sole_poses : per foot ``(position (3,), rotation (3, 3))`` of the sole frame
    base_position : (3,) [m]; base_rotation : (3, 3); heading : base yaw [rad]
    com_kinematic : (3,) the COM of the leg kinematics (the filter's measurement) [m]
    external_force : (2,) the horizontal external force the momentum balance leaves,
        ``m a - sum_i f_i`` with ``a`` the IMU's acceleration (standing in for the COM's)
        and ``f_i`` the F/T forces [N]
    push_time : time of the last detected push [s] (NaN: none, or no push detection)
    """

    t: float
    com: np.ndarray
    com_velocity: np.ndarray
    cop: np.ndarray
    normal_force: float
    foot_forces: np.ndarray
    foot_wrenches: np.ndarray
    foot_cops: np.ndarray
    base_height: float
    base_tilt: float
    other_contact: bool
    foot_contacts: np.ndarray
    sole_poses: tuple[tuple[np.ndarray, np.ndarray], ...]
    base_position: np.ndarray
    base_rotation: np.ndarray
    heading: float
    com_kinematic: np.ndarray
    external_force: np.ndarray = field(default_factory=lambda: np.zeros(2))
    push_time: float = math.nan


def lipm_matrices(omega: float, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A (2, 2), B (2,))`` of ``x+ = A x + B p`` for ``x = [c, cdot]`` and the LIPM
    ``cddot = omega^2 (c - p)`` with the CoP ``p`` held over ``Ts``."""
    ch, sh = math.cosh(omega * Ts), math.sinh(omega * Ts)
    A = np.array([[ch, sh / omega], [omega * sh, ch]])
    return A, np.array([1.0 - ch, -omega * sh])


class StateEstimator:
    """The estimator of the module docstring.

    Parameters
    ----------
    model : pinocchio.Model with a free-flyer base (e.g. the IK's)
    joint_q_index : (n,) index in ``q`` of each encoder (simulator joint order)
    sole_frames : (left, right) Pinocchio frames of the soles (bottom face, z up)
    sensor_frames : (left, right) Pinocchio frames of the F/T sensors (the foot bodies)
    Ts : control period [s]
    zc : COM height of the LIPM [m]
    options : :class:`~robust_mpc.walking.spec.EstimatorSpec`
    q_reference : (nq,) a configuration to measure the sole-to-sensor placements on (the
        estimator starts there; :meth:`reset` starts it elsewhere)
    """

    def __init__(
        self,
        model: Any,
        *,
        joint_q_index: Sequence[int],
        sole_frames: Sequence[str],
        sensor_frames: Sequence[str],
        Ts: float,
        zc: float,
        options: Any,
        q_reference: Any,
    ) -> None:
        import pinocchio as pin

        self._pin = pin
        self.model = model
        self.data = model.createData()
        self.jq = np.asarray(joint_q_index, dtype=int)
        self.Ts, self.zc = _positive("Ts", Ts), _positive("zc", zc)
        self.options = options
        self.omega = math.sqrt(_G / self.zc)
        self.sole_ids = [_frame(model, n) for n in sole_frames]
        sensor_ids = [_frame(model, n) for n in sensor_frames]
        q_ref = np.asarray(q_reference, dtype=float)
        if q_ref.shape != (model.nq,):
            raise ProblemDefinitionError(
                f"q_reference must have shape ({model.nq},) (got {q_ref.shape})"
            )
        pin.framesForwardKinematics(model, self.data, q_ref)
        self._R_sf, self._p_fs = [], []  # sensor frame in the sole frame
        for s, f in zip(self.sole_ids, sensor_ids, strict=True):
            M = self.data.oMf[s].actInv(self.data.oMf[f])
            self._R_sf.append(M.rotation.copy())
            self._p_fs.append(M.translation.copy())
        self.weight = float(sum(i.mass for i in model.inertias)) * _G
        self.detector = ContactDetector(
            self.weight,
            touchdown=options.touchdown_force,
            liftoff=options.liftoff_force,
            touchdown_ticks=options.touchdown_ticks,
            liftoff_ticks=options.liftoff_ticks,
            n_feet=len(self.sole_ids),
        )
        self.A, self.B = lipm_matrices(self.omega, self.Ts)
        sa = float(options.com_acceleration_noise)
        T = self.Ts
        self.Q = sa * sa * np.array([[T**4 / 4, T**3 / 2], [T**3 / 2, T * T]])
        self.R = float(options.com_position_noise) ** 2
        self._q = np.zeros(model.nq)
        self.reset(q_ref)

    # ------------------------------------------------------------------ start
    def reset(self, q0: Any, *, com_offset=(0.0, 0.0), velocity=(0.0, 0.0)) -> None:
        """Start at the configuration ``q0`` (nq,) (where the robot was placed), both feet
        latched; the filter at its kinematic COM plus ``com_offset`` (2,) [m] with the
        velocity ``velocity`` (2,) [m/s] (e.g. a wrong initial state, for tests)."""
        pin = self._pin
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (self.model.nq,) or not np.all(np.isfinite(q0)):
            raise ProblemDefinitionError(
                f"q0 must be {self.model.nq} finite numbers (got shape {q0.shape})"
            )
        x, y, z, w = q0[3:7]
        self.quat = np.array([w, x, y, z]) / np.linalg.norm(q0[3:7])
        self.p_base = q0[:3].copy()
        com = pin.centerOfMass(self.model, self.data, q0, False)
        self.latched = []
        for s in self.sole_ids:
            M = pin.updateFramePlacement(self.model, self.data, s)
            self.latched.append(M.translation.copy())
        self.detector.reset([True] * len(self.sole_ids))
        self.x = np.column_stack([com[:2] + np.asarray(com_offset, float), velocity])
        self.P = np.diag([self.R, 0.01])
        self._rot_prev: list[np.ndarray] | None = None
        self.cz, self.vz = float(com[2]), 0.0
        self._p_last = self.x[:, 0].copy()
        self.push_times: list[float] = []
        self._quiet_since = math.inf  # armed after push_rearm under the threshold
        self._armed = False

    # ------------------------------------------------------------------ tick
    def update(self, r: SensorReadings) -> Estimate:
        """The estimate of this tick from the readings ``r`` (see the module docstring)."""
        _check_readings(r, len(self.jq), len(self.sole_ids))
        R = self._orientation(r.orientation, r.gyro)
        rel, rot, r_com = self._kinematics(r.joint_positions, R)
        wrenches, fn = self._world_wrenches(r.ft_wrenches, rot)
        local = self._local_cops(r.ft_wrenches, fn)
        self._pivot(rot, local)
        self._base_position(rel, fn)
        for ev in self.detector.update(r.t, fn):
            if ev.kind == "touchdown":
                self.latched[ev.foot] = self.p_base + rel[ev.foot]
        soles = tuple((self.p_base + rel[i], rot[i]) for i in range(len(rel)))
        cops, cop, total = self._cops(local, soles, fn)
        c_kin = self.p_base + r_com
        f_ext = self._external_force(R, r.accelerometer, wrenches)
        self._detect_push(float(r.ft_time), f_ext)
        self._filter(c_kin, cop)
        lag = int(round((r.t - r.encoder_time) / self.Ts)) if self.options.predict_delay else 0
        xy = self._predict(lag)
        a = (
            1.0
            if self.options.vertical_filter <= 0
            else self.Ts / (self.options.vertical_filter + self.Ts)
        )
        cz = self.cz + a * (float(c_kin[2]) - self.cz)
        self.vz += a * ((cz - self.cz) / self.Ts - self.vz)
        self.cz = cz
        return Estimate(
            t=float(r.t),
            com=np.array([xy[0, 0], xy[1, 0], cz]),
            com_velocity=np.array([xy[0, 1], xy[1, 1], self.vz]),
            cop=cop,
            normal_force=total,
            foot_forces=fn,
            foot_wrenches=wrenches,
            foot_cops=cops,
            base_height=float(self.p_base[2]),
            base_tilt=float(math.acos(max(-1.0, min(1.0, R[2, 2])))),
            other_contact=False,
            foot_contacts=self.detector.contact.copy(),
            sole_poses=soles,
            base_position=self.p_base.copy(),
            base_rotation=R,
            heading=float(math.atan2(R[1, 0], R[0, 0])),
            com_kinematic=c_kin,
            external_force=f_ext,
            push_time=self.push_times[-1] if self.push_times else math.nan,
        )

    def _external_force(self, R: np.ndarray, accel: np.ndarray, wrenches: np.ndarray):
        """The horizontal external force (2,) [N] of the momentum balance (module docstring)."""
        a = R @ np.asarray(accel, dtype=float)  # specific force in the world
        return (self.weight / _G) * a[:2] - wrenches[:, :2].sum(axis=0)

    def _detect_push(self, t: float, f_ext: np.ndarray) -> None:
        """A push when the force exceeds ``push_force`` while armed; armed (at the start and
        after a push) once it stayed under ``push_force`` for ``push_rearm``."""
        thr = float(self.options.push_force)
        if thr <= 0.0:
            return
        if float(np.hypot(f_ext[0], f_ext[1])) > thr:
            if self._armed:
                self.push_times.append(t)
                self._armed = False
            self._quiet_since = math.inf
            return
        if self._quiet_since == math.inf:
            self._quiet_since = t
        if not self._armed and t - self._quiet_since >= float(self.options.push_rearm):
            self._armed = True

    def _orientation(self, imu_quat: np.ndarray, gyro: np.ndarray) -> np.ndarray:
        """Gyro integration corrected towards the IMU orientation; the rotation (3, 3)."""
        q = quaternion_product(self.quat, rotation_quaternion(gyro * self.Ts))
        conj = np.array([q[0], -q[1], -q[2], -q[3]])
        err = quaternion_product(conj, imu_quat)
        if err[0] < 0:
            err = -err
        q = quaternion_product(
            q, rotation_quaternion(2.0 * self.options.orientation_gain * err[1:])
        )
        self.quat = q / np.linalg.norm(q)
        return quaternion_matrix(self.quat)

    def _kinematics(self, joints: np.ndarray, R: np.ndarray):
        """One forward kinematics with the base at the origin: the soles' positions (relative
        to the base) and rotations, and the COM relative to the base."""
        pin, q = self._pin, self._q
        q[:3] = 0.0
        w, x, y, z = self.quat
        q[3:7] = (x, y, z, w)
        q[self.jq] = joints
        com = pin.centerOfMass(self.model, self.data, q, False)
        rel, rot = [], []
        for s in self.sole_ids:
            M = pin.updateFramePlacement(self.model, self.data, s)
            rel.append(M.translation.copy())
            rot.append(M.rotation.copy())
        return rel, rot, com.copy()

    def _world_wrenches(self, ft: np.ndarray, rot: list[np.ndarray]):
        """The F/T wrenches in the world (n_feet, 6) and the normal forces (n_feet,)."""
        out = np.empty((len(rot), 6))
        for i, Rs in enumerate(rot):
            out[i] = (ft[i].reshape(2, 3) @ (Rs @ self._R_sf[i]).T).reshape(6)
        return out, out[:, 2].copy()

    def _base_position(self, rel: list[np.ndarray], fn: np.ndarray) -> None:
        """Leg odometry from the feet in contact (weighted by their normal forces)."""
        c = self.detector.contact
        est, total = np.zeros(3), 0.0
        for i in range(len(rel)):
            if c[i]:
                w = max(float(fn[i]), 0.0) + 1e-3 * self.weight
                est += w * (self.latched[i] - rel[i])
                total += w
        if total > 0.0:
            self.p_base = est / total

    def _local_cops(self, ft: np.ndarray, fn: np.ndarray) -> np.ndarray:
        """The CoP of each foot in its sole frame (n_feet, 2) [m] from its F/T wrench (NaN
        without force or under 1 % of the weight: too little force for a CoP)."""
        out = np.full((len(self.sole_ids), 2), np.nan)
        for i in range(len(self.sole_ids)):
            if fn[i] <= 0.0:
                continue
            (fx, fy, fz), (mx, my, _) = (ft[i].reshape(2, 3) @ self._R_sf[i].T).tolist()
            if fz <= 0.01 * self.weight:
                continue
            rx, ry, rz = self._p_fs[i]  # moment about the sole origin: m + r x f
            mx += ry * fz - rz * fy
            my += rz * fx - rx * fz
            out[i] = (-my / fz, mx / fz)
        return out

    def _pivot(self, rot: list[np.ndarray], local: np.ndarray) -> None:
        """A foot in contact turns about its CoP, not about its sole origin: when its sole
        rotation changes from the last tick's, its latched origin moves so that the CoP
        (the point that rests on the ground: an edge it rolls on, the point it yaws about)
        stays where it is, ``p <- p + (R_prev - R) c`` with ``c`` the CoP in the sole frame.
        A flat foot at rest keeps its latch (``R = R_prev``)."""
        prev, self._rot_prev = self._rot_prev, rot
        if prev is None or not self.options.pivot_on_cop:
            return
        for i, c in enumerate(self.detector.contact):
            if c and math.isfinite(local[i, 0] + local[i, 1]):
                c = np.array([local[i, 0], local[i, 1], 0.0])
                self.latched[i] = self.latched[i] + (prev[i] - rot[i]) @ c

    def _cops(self, local: np.ndarray, soles, fn: np.ndarray):
        """Per-foot CoPs in the world (n_feet, 2), the total CoP (2,) and the total normal
        force, from the CoPs in the sole frames ``local`` (n_feet, 2)."""
        cops = np.full((len(soles), 2), np.nan)
        mom, total = np.zeros(2), 0.0
        for i, (p, Rs) in enumerate(soles):
            if not math.isfinite(local[i, 0] + local[i, 1]):
                continue
            cops[i] = p[:2] + Rs[:2, :2] @ local[i]
            mom += fn[i] * cops[i]
            total += float(fn[i])
        cop = mom / total if total > 0.0 else np.full(2, np.nan)
        return cops, cop, total

    def _filter(self, c_kin: np.ndarray, cop: np.ndarray) -> None:
        """One predict-correct step of the COM Kalman filter (both axes)."""
        p = cop if math.isfinite(cop[0] + cop[1]) else self.x[:, 0]
        A, P = self.A, self.P
        x = self.x @ A.T + np.outer(p, self.B)
        P = A @ P @ A.T + self.Q
        K = P[:, 0] / (P[0, 0] + self.R)
        self.x = x + np.outer(c_kin[:2] - x[:, 0], K)
        self.P = P - np.outer(K, P[0, :])
        self._p_last = p

    def _predict(self, ticks: int) -> np.ndarray:
        """The filter state predicted ``ticks`` ahead with the last CoP held (2, 2)."""
        x = self.x
        if ticks <= 0:
            return x.copy()
        p = self._p_last
        for _ in range(ticks):
            x = x @ self.A.T + np.outer(p, self.B)
        return x


def _positive(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v > 0.0):
        raise ProblemDefinitionError(f"{name} must be a positive number (got {value!r})")
    return v


def _frame(model: Any, name: str) -> int:
    if not model.existFrame(name):
        raise ProblemDefinitionError(f"no frame {name!r} in the Pinocchio model")
    return int(model.getFrameId(name))


def _check_readings(r: Any, n_joints: int, n_feet: int) -> None:
    """Named errors for readings of the wrong type, shape or with NaN."""
    if not isinstance(r, SensorReadings):
        raise ProblemDefinitionError(f"readings must be SensorReadings (got {type(r).__name__})")
    shapes = {
        "orientation": (4,),
        "gyro": (3,),
        "accelerometer": (3,),
        "joint_positions": (n_joints,),
        "joint_velocities": (n_joints,),
        "ft_wrenches": (n_feet, 6),
    }
    total = 0.0
    for name, shape in shapes.items():
        v = getattr(r, name)
        if np.shape(v) != shape:
            raise ProblemDefinitionError(
                f"readings.{name} must have shape {shape} (got {np.shape(v)})"
            )
        total += float(np.sum(v))
    if math.isfinite(total):
        return
    for name in shapes:
        v = np.asarray(getattr(r, name), dtype=float)
        if not np.all(np.isfinite(v)):
            raise ProblemDefinitionError(f"readings.{name} has NaN or infinite entries ({v!r})")


class Sensing:
    """The sensors and the estimator of a walk, as the walker's "measure" stage.

    Parameters
    ----------
    sensors : :class:`~robust_mpc.physics.sensors.Sensors`
    estimator : StateEstimator
    """

    def __init__(self, sensors: Any, estimator: StateEstimator) -> None:
        self.sensors = sensors
        self.estimator = estimator

    def start(self, q0: Any, truth: Any) -> Estimate:
        """Reset both at the configuration ``q0`` (where the robot stands) and give the
        first estimate (``truth``: the simulator's :class:`~robust_mpc.physics.sim.Measurement`
        now, for the contact wrenches the F/T sensors read)."""
        self.sensors.reset()
        self.estimator.reset(q0)
        return self.measure(truth)

    def measure(self, truth: Any) -> Estimate:
        """The estimate of this tick."""
        return self.estimator.update(self.sensors.read(truth))

    def events(self) -> list[list]:
        """The detected contact events ``[t, foot, kind]``."""
        return [[e.t, e.foot, e.kind] for e in self.estimator.detector.events]
