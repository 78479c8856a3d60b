"""Base tilt feedback (the ``posture`` stage of the walker): hip and ankle strategies.

A hit high on the torso gives the robot a roll or pitch rate that the LIPM of the gait
generator does not model: the whole robot rotates about the edge of its stance sole. Per
tick, from the estimated base rotation ``R`` (never the simulator's truth)::

    w      = small-angle tilt (roll, pitch) of R R_0^T, yaw removed     (R_0 at the start)
    w_f    = deadband(w, deadband)
    wdot  += (Ts / (T_f + Ts)) ((w_f - w_f,prev) / Ts - wdot)           filtered tilt rate
    torso  = clip(-(k_t w_f + k_r wdot), +-max_angle)   turn of the torso and pelvis targets
    d(s_i)/dt = -k_s sigma_i - s_i / T_s                 sole i in contact (else the leak only)

with ``sigma_i`` the estimated tilt (roll, pitch in the sole's heading frame) of sole ``i``
from the ground found, and ``s_i`` (clipped to ``+-max_angle``) added to its target's
(roll, pitch).

The torso (and pelvis) targets of the IK are turned by ``torso`` about the world's
horizontal axes (a hip strategy: positive gains counter-rotate the upper body against the
tilt, negative ones lean it into the tilt, a flywheel that pushes the legs back); the soles
in contact are turned back towards flat when they roll over an edge (an ankle strategy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..walking.spec import PostureSpec

__all__ = [
    "PostureCorrection",
    "PostureFeedback",
    "small_tilt",
    "tilt_rotation",
]


def small_tilt(R: np.ndarray, R0: np.ndarray) -> np.ndarray:
    """The tilt (2,) [rad] of the rotation ``R`` (3, 3) from ``R0`` with the yaw removed:
    the world x and y components of the rotation vector of ``R R0^T`` (small angles)."""
    E = np.asarray(R, dtype=float) @ np.asarray(R0, dtype=float).T
    return np.array([0.5 * (E[2, 1] - E[1, 2]), 0.5 * (E[0, 2] - E[2, 0])])


def tilt_rotation(angles: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) by the rotation vector ``(angles[0], angles[1], 0)`` [rad]."""
    wx, wy = float(angles[0]), float(angles[1])
    th = math.hypot(wx, wy)
    if th < 1e-12:
        return np.eye(3)
    kx, ky = wx / th, wy / th
    K = np.array([[0.0, 0.0, ky], [0.0, 0.0, -kx], [-ky, kx, 0.0]])
    return np.eye(3) + math.sin(th) * K + (1.0 - math.cos(th)) * (K @ K)


def _yaw_free(R: np.ndarray) -> np.ndarray:
    """``R`` (3, 3) with its yaw (of its x axis) removed."""
    yaw = math.atan2(R[1, 0], R[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ R


def _tilt_under_yaw(R: np.ndarray, R0: np.ndarray) -> tuple[float, float]:
    """:func:`small_tilt` of ``R`` from ``Rz(yaw of R) R0`` (the reference turned to the
    present heading), in scalars."""
    yaw = math.atan2(float(R[1, 0]), float(R[0, 0]))
    c, s = math.cos(yaw), math.sin(yaw)
    r = R.tolist()
    m0 = R0.tolist()
    # the rows of M = Rz(yaw) R0
    m = (
        [c * m0[0][j] - s * m0[1][j] for j in range(3)],
        [s * m0[0][j] + c * m0[1][j] for j in range(3)],
        m0[2],
    )

    def e(i: int, j: int) -> float:  # (R M^T)[i, j]
        return r[i][0] * m[j][0] + r[i][1] * m[j][1] + r[i][2] * m[j][2]

    return 0.5 * (e(2, 1) - e(1, 2)), 0.5 * (e(0, 2) - e(2, 0))


@dataclass(frozen=True)
class PostureCorrection:
    """The corrections of one tick.

    Attributes
    ----------
    tilt : (2,) the base tilt after the deadband (world roll, pitch) [rad]
    rate : (2,) its filtered rate [rad/s]
    torso : (2,) rotation vector (world x, y) of the torso and pelvis targets [rad]
    soles : (2, [roll, pitch]) rotation of the sole targets (left, right) [rad]
    """

    tilt: np.ndarray
    rate: np.ndarray
    torso: np.ndarray
    soles: np.ndarray

    @property
    def turns_torso(self) -> bool:
        """Whether the torso and pelvis targets are turned at all."""
        return bool(self.torso[0] != 0.0 or self.torso[1] != 0.0)

    @property
    def turns_soles(self) -> bool:
        """Whether a sole target is turned at all."""
        return bool(np.any(self.soles != 0.0))


@dataclass
class _State:
    reference: np.ndarray | None = None
    tilt: np.ndarray = field(default_factory=lambda: np.zeros(2))
    rate: np.ndarray = field(default_factory=lambda: np.zeros(2))
    soles: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))


class PostureFeedback:
    """The feedback of the module docstring, one :meth:`update` per control tick.

    Parameters
    ----------
    spec : PostureSpec (gains, rate filter, deadband, saturation)
    Ts : control period [s]
    """

    def __init__(self, spec: PostureSpec, *, Ts: float) -> None:
        self.spec = spec
        self.Ts = float(Ts)
        self.state = _State()

    def update(
        self,
        base_rotation: np.ndarray,
        *,
        soles: tuple[np.ndarray, np.ndarray] | None = None,
        contact: np.ndarray | None = None,
        ground: np.ndarray | None = None,
    ) -> PostureCorrection:
        """One tick from the estimated base rotation (3, 3) (world from base); the first
        call sets the reference (the upright posture). ``soles`` are the estimated sole
        rotations (left, right) (3, 3), ``contact`` (2,) bool the feet in contact and
        ``ground`` (2, [roll, pitch]) the tilt of the ground found under each sole [rad]
        (None: flat)."""
        sp, st = self.spec, self.state
        R = np.asarray(base_rotation, dtype=float)
        if st.reference is None:
            st.reference = _yaw_free(R)
        wx, wy = _tilt_under_yaw(R, st.reference)
        band = sp.deadband
        wx = math.copysign(max(abs(wx) - band, 0.0), wx)
        wy = math.copysign(max(abs(wy) - band, 0.0), wy)
        a = 1.0 if sp.rate_filter <= 0.0 else self.Ts / (sp.rate_filter + self.Ts)
        rate, prev = st.rate, st.tilt
        rx = float(rate[0]) + a * ((wx - float(prev[0])) / self.Ts - float(rate[0]))
        ry = float(rate[1]) + a * ((wy - float(prev[1])) / self.Ts - float(rate[1]))
        st.rate = np.array([rx, ry])
        st.tilt = np.array([wx, wy])
        m = sp.max_angle
        tx = min(max(-(sp.tilt_gain * wx + sp.rate_gain * rx), -m), m)
        ty = min(max(-(sp.tilt_gain * wy + sp.rate_gain * ry), -m), m)
        torso = np.array([tx, ty])
        self._soles(soles, contact, ground)
        return PostureCorrection(tilt=st.tilt, rate=st.rate, torso=torso, soles=st.soles.copy())

    def _soles(self, soles: Any, contact: Any, ground: Any) -> None:
        """The sole rotations' update (module docstring)."""
        sp, st = self.spec, self.state
        if sp.sole_gain <= 0.0 or soles is None:
            return
        for i in range(2):
            rate = -st.soles[i] / sp.sole_leak
            if contact is None or contact[i]:
                sigma = small_tilt(_yaw_free(np.asarray(soles[i], dtype=float)), np.eye(3))
                if ground is not None:
                    sigma = sigma - np.asarray(ground[i], dtype=float)
                rate = rate - sp.sole_gain * sigma
            st.soles[i] = np.clip(st.soles[i] + self.Ts * rate, -sp.max_angle, sp.max_angle)

    @staticmethod
    def turn(target: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """The rotation target (3, 3) (or pose (4, 4)) turned by the world rotation vector
        ``(angles[0], angles[1], 0)`` [rad] (about its own origin)."""
        out = np.array(target, dtype=float)
        out[:3, :3] = tilt_rotation(angles) @ out[:3, :3]
        return out
