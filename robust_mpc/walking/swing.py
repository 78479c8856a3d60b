"""Swing-foot trajectories.

During a single-support phase of duration ``T`` the swing foot goes from its lift-off
footstep ``p0`` to its touch-down footstep ``p1``. With the normalised time
``tau = (t - t_lift) / T`` in [0, 1]:

* horizontal position and yaw follow the quintic blend
  ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``: ``p_xy = p0 + s (p1 - p0)``,
  ``yaw = yaw0 + s * wrap(yaw1 - yaw0)``. ``s`` has zero velocity and zero acceleration at
  both ends;
* the height is the sextic bump ``z(tau) = 64 h tau^3 (1 - tau)^3``: zero, with zero
  velocity and zero acceleration, at lift-off and touch-down, and apex ``h`` (the swing
  height) at mid-swing, where the vertical velocity is zero.

Velocities and accelerations are analytic (``d/dt = (1/T) d/dtau``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate as _v

__all__ = ["SwingState", "quintic_blend", "swing_foot_trajectory", "swing_height_profile"]


def quintic_blend(tau: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The minimum-jerk blend ``s(tau)`` and its first two derivatives in ``tau``.

    Parameters
    ----------
    tau : float or array, normalised time, clipped to [0, 1]

    Returns
    -------
    s, ds/dtau, d2s/dtau2 : arrays of the shape of ``tau``
    """
    t = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    s = t**3 * (10.0 - 15.0 * t + 6.0 * t**2)
    ds = 30.0 * t**2 * (1.0 - t) ** 2
    dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    return s, ds, dds


def swing_height_profile(
    tau: np.ndarray | float, height: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Swing height ``z = 64 h tau^3 (1 - tau)^3`` and its derivatives in ``tau``.

    Parameters
    ----------
    tau : float or array, normalised time, clipped to [0, 1]
    height : float, apex height at ``tau = 0.5`` [m]

    Returns
    -------
    z [m], dz/dtau [m], d2z/dtau2 [m] : arrays of the shape of ``tau``
    """
    t = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    u = 1.0 - t
    z = 64.0 * height * t**3 * u**3
    dz = 192.0 * height * t**2 * u**2 * (1.0 - 2.0 * t)
    ddz = 384.0 * height * t * u * ((1.0 - 2.0 * t) ** 2 - t * u)
    return z, dz, ddz


@dataclass(frozen=True)
class SwingState:
    """Swing foot at some times (leading axes follow the time array).

    Attributes
    ----------
    position : (..., 3) array, ankle projection plus height [m]
    velocity : (..., 3) array [m/s]
    acceleration : (..., 3) array [m/s^2]
    yaw : (...) array [rad]
    yaw_rate : (...) array [rad/s]
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


def swing_foot_trajectory(
    t: np.ndarray | float,
    start: tuple[float, float, float],
    end: tuple[float, float, float],
    *,
    t_lift: float,
    duration: float,
    height: float,
) -> SwingState:
    """Swing-foot position, velocity and acceleration at times ``t``.

    Parameters
    ----------
    t : float or array, time [s]; clipped to the swing interval
    start : (x, y, yaw) of the lift-off footstep [m, m, rad]
    end : (x, y, yaw) of the touch-down footstep [m, m, rad]
    t_lift : float, lift-off time [s]
    duration : float, swing (single-support) duration T [s], > 0
    height : float, apex height at mid-swing [m], >= 0

    Returns
    -------
    SwingState
    """
    duration = _v.positive("duration", duration, " s")
    height = _v.non_negative("height", height, " m")
    tt = np.asarray(t, dtype=float)
    inside = (tt >= t_lift) & (tt <= t_lift + duration)
    tau = (tt - t_lift) / duration
    s, ds, dds = quintic_blend(tau)
    z, dz, ddz = swing_height_profile(tau, height)
    # outside the interval the foot rests: derivatives are zero (they already are at the
    # ends, the mask only guards against clipping artefacts)
    ds = np.where(inside, ds, 0.0)
    dds = np.where(inside, dds, 0.0)
    dz = np.where(inside, dz, 0.0)
    ddz = np.where(inside, ddz, 0.0)
    x0, y0, yaw0 = (float(v) for v in start)
    x1, y1, yaw1 = (float(v) for v in end)
    dx, dy, dyaw = x1 - x0, y1 - y0, _wrap(yaw1 - yaw0)
    T = duration
    pos = np.stack([x0 + s * dx, y0 + s * dy, z], axis=-1)
    vel = np.stack([ds * dx / T, ds * dy / T, dz / T], axis=-1)
    acc = np.stack([dds * dx / T**2, dds * dy / T**2, ddz / T**2], axis=-1)
    return SwingState(
        position=_v.read_only(pos),
        velocity=_v.read_only(vel),
        acceleration=_v.read_only(acc),
        yaw=_v.read_only(yaw0 + s * dyaw),
        yaw_rate=_v.read_only(ds * dyaw / T),
    )
