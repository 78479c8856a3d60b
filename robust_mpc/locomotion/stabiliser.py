"""DCM/ZMP stabiliser for a position-controlled biped (the ``stabilise`` stage of the walker).

In the spirit of the stabiliser of mc_rtc's LIPM walking controller, adapted to joint
servos that take position targets: every output is a correction of the IK targets.
Per tick (``offset`` is zero with ``frame = "world"``; with ``"stance"`` it is the measured
stance sole minus the planned one, so that a slow drift of the real feet from the plan is
no error)::

    e      = clip(deadband(xi_measured - offset - xi_model), +-dcm_error_limit)  DCM error
    e_avg += Ts / T_avg (e - e_avg)                                       its moving average
    p_d    = clip_polygon(p_model + (1 + k_p / omega) e + (k_i / omega) e_avg)
    (f_i, c_i) = distribute(p_d)      the desired force and CoP of each foot in contact
    com    : dc/dt   = A_c (p_measured - p_d) - c / T_c                   COM admittance
    height : dz/dt   = K_f ((f_L - f_R) - (f_L,d - f_R,d)) / F - dz / T_f   (left +dz/2,
                                                           right -dz/2; double support)
    ankles : d(pitch_i)/dt = -A_p w_i e_x,i - pitch_i / T_p,
             d(roll_i)/dt  = +A_p w_i e_y,i - roll_i / T_p
             (e_i the measured minus the desired CoP of foot i in its frame, w_i = f_i / F)

each clipped to its saturation. With ``xi = x + xdot / omega`` and ``dxi/dt = omega (xi -
p)``, the ZMP ``p_d`` makes the DCM error decay at the rate ``k_p``; the measured CoP follows
``p_d`` through the ankle rotations (a sole commanded toe-down presses its toe: the CoP
moves forward) and the COM offset (a COM accelerated forward moves the ZMP back). In double
support the desired ZMP is split by :func:`distribute_wrench`, a six-variable QP that
minimises the ankle torques subject to the exact net force and moment and each CoP inside
its sole; in single support the stance foot takes it all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..qp import DenseQp
from ..walking.spec import StabiliserSpec
from ..walking.support import SoleGeometry, convex_hull

__all__ = [
    "StabiliserOutput",
    "Stabiliser",
    "WrenchSplit",
    "WrenchDistributor",
    "closest_point_in_polygon",
    "distribute_wrench",
    "shrunk_sole_corners",
]


def shrunk_sole_corners(pose: Any, sole: SoleGeometry, margin: float) -> np.ndarray:
    """Corners (4, 2) [m] of the sole at ``pose`` ``(x, y, yaw)`` shrunk by ``margin`` [m]
    (counter-clockwise; a margin larger than half the sole gives its centre line)."""
    x0, x1, y0, y1 = sole.local_box
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    x0, x1 = min(x0 + margin, cx), max(x1 - margin, cx)
    y0, y1 = min(y0 + margin, cy), max(y1 - margin, cy)
    local = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
    return local @ np.array([[c, s], [-s, c]]) + np.array([float(pose[0]), float(pose[1])])


def closest_point_in_polygon(polygon: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The point (2,) of the convex counter-clockwise ``polygon`` (m, 2) nearest to ``p``
    (``p`` itself when inside)."""
    poly = np.asarray(polygon, dtype=float)
    p = np.asarray(p, dtype=float)
    if len(poly) == 1:
        return poly[0].copy()
    a, b = poly, np.roll(poly, -1, axis=0)
    edge = b - a
    inside = edge[:, 0] * (p[1] - a[:, 1]) - edge[:, 1] * (p[0] - a[:, 0]) >= -1e-15
    if len(poly) > 2 and bool(np.all(inside)):
        return p.copy()
    den = np.maximum(np.einsum("ij,ij->i", edge, edge), 1e-30)
    u = np.clip(np.einsum("ij,ij->i", p - a, edge) / den, 0.0, 1.0)
    q = a + u[:, None] * edge
    return q[int(np.argmin(np.einsum("ij,ij->i", q - p, q - p)))].copy()


@dataclass(frozen=True)
class WrenchSplit:
    """The desired wrench split between the feet.

    Attributes
    ----------
    zmp : (2,) the desired ZMP after clipping to the support polygon [m]
    share : (2,) fraction of the total normal force of each foot (left, right), sums to 1
    cops : (2, 2) desired CoP of each foot [m] (NaN for a foot that carries nothing)
    status : ``"single"``, ``"qp"``, ``"fallback"`` (QP failed: the lever rule) or
        ``"none"`` (no foot in contact)
    """

    zmp: np.ndarray
    share: np.ndarray
    cops: np.ndarray
    status: str


class WrenchDistributor:
    """Double-support split of a desired ZMP (the QP of :func:`distribute_wrench`).

    Variables ``z = [f_L, f_R, n_L (2), n_R (2)]``: each foot's share of the total normal
    force and its moment ``n_i = f_i (c_i - o_i)`` (world axes, per unit of total force)
    about its ankle projection ``o_i``, ``c_i`` its CoP. Constraints: the net force and
    moment, ``f_L + f_R = 1`` and ``sum_i f_i (o_i - r) + n_i = p_d - r`` (``r`` the middle
    of the ankles), ``0 <= f_i <= 1``, and each CoP inside its sole shrunk by the margin,
    ``f_i lo <= R_i^T n_i <= f_i hi``. Cost: the ankle torques ``sum_i ||n_i||^2`` plus
    ``1e-8 ||f||^2``. The matrices depend on the feet only (built once per double
    support); each tick changes the right-hand side ``p_d - r``. When the minimiser under
    the equalities alone (a linear map of ``p_d``, fixed per double support) satisfies the
    inequalities, it is the QP's solution and the back-end is not called.

    Parameters
    ----------
    sole : SoleGeometry
    margin : CoP margin inside the soles [m]
    solver : QP back-end (:data:`robust_mpc.qp.BACKENDS`)
    """

    def __init__(self, sole: SoleGeometry, *, margin: float, solver: str = "qpoases") -> None:
        self.sole = sole
        self.margin = float(margin)
        self.qp = DenseQp(6, 11, solver=solver)
        self._hulls: dict[tuple, np.ndarray] = {}
        x0, x1, y0, y1 = sole.local_box
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        self.lo = (min(x0 + margin, cx), min(y0 + margin, cy))
        self.hi = (max(x1 - margin, cx), max(y1 - margin, cy))
        self.H = np.diag([1e-8, 1e-8, 2.0, 2.0, 2.0, 2.0])
        self._feet_key: tuple | None = None
        self._changed = True
        self._K = np.zeros((6, 3))
        self._A = np.zeros((11, 6))
        self._r = np.zeros(2)
        self._lba = np.full(11, -np.inf)
        self._uba = np.full(11, np.inf)
        self._lba[0] = self._uba[0] = 1.0
        self._lba[3:5] = self._lba[7:9] = 0.0
        self._uba[5:7] = self._uba[9:11] = 0.0
        self._lbx = np.array([0.0, 0.0, -1.0, -1.0, -1.0, -1.0])
        self._ubx = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0])

    def hull(self, feet: tuple[tuple[float, ...], ...]) -> np.ndarray:
        """The support polygon of the shrunk soles at ``feet`` (cached)."""
        key = tuple(round(v, 9) for f in feet for v in f)
        h = self._hulls.get(key)
        if h is None:
            if len(self._hulls) > 64:
                self._hulls.clear()
            pts = np.vstack([shrunk_sole_corners(f, self.sole, self.margin) for f in feet])
            h = self._hulls[key] = convex_hull(pts)
        return h

    def _matrix(self, feet: tuple[Any, Any]) -> None:
        """The constraint matrix for the feet (left, right) ``(x, y, yaw)``."""
        key = tuple(float(v) for f in feet for v in f)
        if key == self._feet_key:
            return
        self._feet_key = key
        o = np.array([[float(f[0]), float(f[1])] for f in feet])
        self._r = 0.5 * (o[0] + o[1])
        A = np.zeros((11, 6))
        A[0, :2] = 1.0
        A[1:3, 0] = o[0] - self._r
        A[1:3, 1] = o[1] - self._r
        A[1:3, 2:4] = A[1:3, 4:6] = np.eye(2)
        for i, f in enumerate(feet):
            c, s = math.cos(float(f[2])), math.sin(float(f[2]))
            Rt = np.array([[c, s], [-s, c]])
            r = 3 + 4 * i
            A[r : r + 2, 2 + 2 * i : 4 + 2 * i] = Rt
            A[r + 2 : r + 4, 2 + 2 * i : 4 + 2 * i] = Rt
            A[r : r + 2, i] = (-self.lo[0], -self.lo[1])
            A[r + 2 : r + 4, i] = (-self.hi[0], -self.hi[1])
        self._A = A
        # the minimiser under the equalities only (rows 0-2): z = K [1, p_d - r]
        E, Hinv = A[:3], np.diag(1.0 / np.diag(self.H))
        self._K = Hinv @ E.T @ np.linalg.inv(E @ Hinv @ E.T)
        self._changed = True

    def split(self, p_d: np.ndarray, feet: tuple[Any, Any]) -> tuple[np.ndarray, np.ndarray, str]:
        """``(share (2,), cops (2, 2), status)`` for the desired ZMP ``p_d`` (2,) inside the
        support polygon of ``feet`` (left, right) ``(x, y, yaw)``."""
        self._matrix(feet)
        rhs = p_d - self._r
        z = self._K @ np.array([1.0, rhs[0], rhs[1]])
        rows = self._A[3:] @ z
        tol = 1e-12
        if not (  # the equality-constrained minimiser is feasible: it is the QP's solution
            np.all(z >= self._lbx - tol)
            and np.all(z <= self._ubx + tol)
            and np.all(rows[[0, 1, 4, 5]] >= -tol)
            and np.all(rows[[2, 3, 6, 7]] <= tol)
        ):
            self._lba[1:3] = self._uba[1:3] = rhs
            sol = self.qp.solve(
                np.zeros(6),
                self._lba,
                self._uba,
                self._lbx,
                self._ubx,
                H=self.H,
                A=self._A if self._changed else None,
            )
            self._changed = False
            if not sol.status.ok or not np.all(np.isfinite(sol.x)):
                return (*self._lever_rule(p_d, feet), "fallback")
            z = sol.x
        share = np.clip(z[:2], 0.0, 1.0)
        share /= max(float(share.sum()), 1e-12)
        cops = np.full((2, 2), np.nan)
        for i, f in enumerate(feet):
            if share[i] > 1e-5:  # below, the CoP of a foot that carries nothing is moot
                c = (float(f[0]), float(f[1])) + z[2 + 2 * i : 4 + 2 * i] / z[i]
                cops[i] = self.clip_to_sole(c, f)  # the QP's round-off over a small share
        return share, cops, "qp"

    def _lever_rule(self, p_d: np.ndarray, feet: tuple[Any, Any]) -> tuple[np.ndarray, np.ndarray]:
        """Shares by the projection of ``p_d`` on the line of the ankles, each CoP the
        nearest point of its sole to ``p_d`` (the fallback: the moment is not exact)."""
        o = np.array([[float(f[0]), float(f[1])] for f in feet])
        axis = o[0] - o[1]
        den = float(axis @ axis)
        a = 0.5 if den < 1e-12 else float(np.clip((p_d - o[1]) @ axis / den, 0.0, 1.0))
        cops = np.array(
            [
                closest_point_in_polygon(shrunk_sole_corners(f, self.sole, self.margin), p_d)
                for f in feet
            ]
        )
        return np.array([a, 1.0 - a]), cops

    def clip_to_sole(self, p: np.ndarray, foot: Any) -> np.ndarray:
        """The point of the shrunk sole at ``foot`` ``(x, y, yaw)`` nearest to ``p`` (2,)
        (a box clip in the foot frame)."""
        x, y, yaw = float(foot[0]), float(foot[1]), float(foot[2])
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = float(p[0]) - x, float(p[1]) - y
        u = min(max(c * dx + s * dy, self.lo[0]), self.hi[0])
        v = min(max(-s * dx + c * dy, self.lo[1]), self.hi[1])
        return np.array([x + c * u - s * v, y + s * u + c * v])


def distribute_wrench(
    zmp_desired: np.ndarray,
    *,
    feet: tuple[Any, Any],
    contact: tuple[bool, bool],
    distributor: WrenchDistributor,
) -> WrenchSplit:
    """Split the desired ZMP ``zmp_desired`` (2,) [m] between the feet in contact.

    ``feet`` are the (left, right) poses ``(x, y, yaw)`` and ``contact`` which of them are
    in contact. The ZMP is first clipped to the support polygon (the shrunk soles in
    contact); in single support the stance foot takes the whole force at that point, in
    double support :meth:`WrenchDistributor.split` solves the QP."""
    p = np.asarray(zmp_desired, dtype=float)
    on = [i for i in range(2) if contact[i]]
    if not on:
        return WrenchSplit(p.copy(), np.zeros(2), np.full((2, 2), np.nan), "none")
    if len(on) == 1:
        p = distributor.clip_to_sole(p, feet[on[0]])
        share, cops = np.zeros(2), np.full((2, 2), np.nan)
        share[on[0]] = 1.0
        cops[on[0]] = p
        return WrenchSplit(p, share, cops, "single")
    hull = distributor.hull(tuple(tuple(float(v) for v in feet[i]) for i in on))
    p = closest_point_in_polygon(hull, p)
    share, cops, status = distributor.split(p, feet)
    return WrenchSplit(p, share, cops, status)


@dataclass
class StabiliserOutput:
    """The corrections of one tick.

    Attributes
    ----------
    com_offset : (2,) horizontal offset of the IK's COM target [m]
    sole_height : (2,) vertical offset of each sole target (left, right) [m]
    tilt : (2, [roll, pitch]) rotation of each sole target [rad]
    zmp_desired : (2,) desired ZMP (clipped, plan frame) [m]
    force_share : (2,) desired share of the normal force of each foot
    dcm_error : (2,) DCM error (clipped, plan frame) [m]
    """

    com_offset: np.ndarray
    sole_height: np.ndarray
    tilt: np.ndarray
    zmp_desired: np.ndarray
    force_share: np.ndarray
    dcm_error: np.ndarray


@dataclass
class _State:
    dcm_average: np.ndarray = field(default_factory=lambda: np.zeros(2))
    com_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    height_difference: float = 0.0
    tilt: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))


class Stabiliser:
    """The stabiliser of the module docstring, one :meth:`update` per control tick.

    Parameters
    ----------
    spec : StabiliserSpec (gains, leaks, saturations, contact threshold, QP back-end)
    sole : SoleGeometry of both feet
    omega : LIPM natural frequency ``sqrt(g / zc)`` [1/s]
    Ts : control period [s]
    """

    def __init__(self, spec: StabiliserSpec, *, sole: SoleGeometry, omega: float, Ts: float):
        self.spec = spec
        self.sole = sole
        self.omega = float(omega)
        self.Ts = float(Ts)
        self.distributor = WrenchDistributor(sole, margin=spec.cop_margin, solver=spec.solver)
        self.state = _State()

    def contacts(self, meas: Any, planned: np.ndarray) -> tuple[bool, bool]:
        """The feet in contact: planned and detected (``meas.foot_contacts`` when the
        measurement has it, else a normal force above ``contact_force``)."""
        detected = getattr(meas, "foot_contacts", None)
        if detected is None:
            detected = np.asarray(meas.foot_forces[:2]) > self.spec.contact_force
        return bool(planned[0] and detected[0]), bool(planned[1] and detected[1])

    def desired_zmp(self, dcm_error: np.ndarray, zmp_model: np.ndarray) -> np.ndarray:
        """DCM feedback (unclipped): the model ZMP plus the gains times the DCM error (2,)
        (the moving average updated)."""
        sp, st = self.spec, self.state
        st.dcm_average += (self.Ts / sp.dcm_average_time) * (dcm_error - st.dcm_average)
        w = self.omega
        return (
            np.asarray(zmp_model, dtype=float)
            + (1.0 + sp.dcm_gain / w) * dcm_error
            + (sp.dcm_integral_gain / w) * st.dcm_average
        )

    def update(
        self,
        meas: Any,
        *,
        dcm: np.ndarray,
        dcm_model: np.ndarray,
        zmp_model: np.ndarray,
        feet: np.ndarray,
        planned_contact: np.ndarray,
        offset: np.ndarray | None = None,
    ) -> StabiliserOutput:
        """One tick.

        Parameters
        ----------
        meas : the measurement (``cop``, ``normal_force``, ``foot_forces``, ``foot_cops``
            and optionally ``foot_contacts``)
        dcm : (2,) measured DCM [m]; ``dcm_model`` (2,) the generator model's DCM
        zmp_model : (2,) the generator model's ZMP [m]
        feet : (2, 3) planned (left, right) sole poses ``(x, y, yaw)`` [m, rad]
        planned_contact : (2,) bool, the feet the plan has on the ground
        offset : (2,) measured minus planned stance sole position [m] (None: zero)
        """
        sp, st = self.spec, self.state
        ox, oy = (0.0, 0.0) if offset is None else (float(offset[0]), float(offset[1]))
        lim, band = sp.dcm_error_limit, sp.dcm_deadband
        err = np.array(
            [
                _clip(_deadband(float(dcm[0]) - ox - float(dcm_model[0]), band), lim),
                _clip(_deadband(float(dcm[1]) - oy - float(dcm_model[1]), band), lim),
            ]
        )
        contact = self.contacts(meas, planned_contact)
        split = distribute_wrench(
            self.desired_zmp(err, zmp_model),
            feet=(feet[0], feet[1]),
            contact=contact,
            distributor=self.distributor,
        )
        total = float(meas.normal_force)
        loaded = (contact[0] or contact[1]) and total > sp.contact_force
        cop = (float(meas.cop[0]) - ox, float(meas.cop[1]) - oy)
        self._com_admittance(cop, split.zmp, active=loaded)
        share = (float(split.share[0]), float(split.share[1]))
        forces = (float(meas.foot_forces[0]), float(meas.foot_forces[1]))
        both = contact[0] and contact[1] and loaded
        self._force_difference(forces, share, total, active=both)
        for i in range(2):
            c = (float(meas.foot_cops[i][0]) - ox, float(meas.foot_cops[i][1]) - oy)
            d = (float(split.cops[i][0]), float(split.cops[i][1]))
            ok = contact[i] and loaded and _finite(c) and _finite(d)
            ok = ok and (sp.cop_double_support or not both)
            self._ankle(i, c, d, forces[i] / max(total, 1e-9), float(feet[i][2]), active=ok)
        dz = st.height_difference
        return StabiliserOutput(
            com_offset=st.com_offset.copy(),
            sole_height=np.array([0.5 * dz, -0.5 * dz]),
            tilt=st.tilt.copy(),
            zmp_desired=split.zmp,
            force_share=split.share,
            dcm_error=err,
        )

    def _com_admittance(self, cop: tuple[float, float], zmp_desired: np.ndarray, *, active: bool):
        """COM offset: rate ``com_gain (cop - zmp_desired) - offset / com_leak``, clipped."""
        sp, c = self.spec, self.state.com_offset
        act = active and _finite(cop)
        for a in range(2):
            rate = -c[a] / sp.com_leak
            if act:
                rate += sp.com_gain * (cop[a] - float(zmp_desired[a]))
            c[a] = _clip(c[a] + self.Ts * rate, sp.com_max_offset)

    def _force_difference(
        self,
        forces: tuple[float, float],
        share: tuple[float, float],
        total: float,
        *,
        active: bool,
    ) -> None:
        """Sole height difference (left minus right): a foot with more than its desired
        share of the force is raised relative to the other."""
        sp, st = self.spec, self.state
        rate = -st.height_difference / sp.force_leak
        if active:
            measured = (forces[0] - forces[1]) / total
            rate += sp.force_gain * (measured - (share[0] - share[1]))
        st.height_difference = _clip(st.height_difference + self.Ts * rate, sp.force_max_offset)

    def _ankle(
        self,
        i: int,
        cop: tuple[float, float],
        cop_desired: tuple[float, float],
        weight: float,
        yaw: float,
        *,
        active: bool,
    ) -> None:
        """Sole rotation of foot ``i``: a CoP in front of the desired one pitches the sole
        toe-up (the heel presses: the CoP moves back), one on its left rolls it left edge
        up; the rate scales with the foot's share ``weight`` of the load."""
        sp = self.spec
        tilt = self.state.tilt[i]
        roll_rate, pitch_rate = -tilt[0] / sp.cop_leak, -tilt[1] / sp.cop_leak
        if active:
            c, s = math.cos(yaw), math.sin(yaw)
            dx, dy = cop[0] - cop_desired[0], cop[1] - cop_desired[1]
            g = sp.cop_gain * min(max(weight, 0.0), 1.0)
            roll_rate += g * (-s * dx + c * dy)
            pitch_rate -= g * (c * dx + s * dy)
        tilt[0] = _clip(tilt[0] + self.Ts * roll_rate, sp.cop_max_angle)
        tilt[1] = _clip(tilt[1] + self.Ts * pitch_rate, sp.cop_max_angle)


def _clip(v: float, limit: float) -> float:
    """``v`` clipped to ``[-limit, limit]``."""
    return -limit if v < -limit else (limit if v > limit else v)


def _deadband(v: float, width: float) -> float:
    """``sign(v) max(|v| - width, 0)``."""
    return v - width if v > width else (v + width if v < -width else 0.0)


def _finite(v: tuple[float, float]) -> bool:
    return math.isfinite(v[0]) and math.isfinite(v[1])
