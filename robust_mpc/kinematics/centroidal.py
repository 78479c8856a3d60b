"""The whole-body ZMP of a kinematic trajectory, from its centroidal momentum.

A gait generator on the cart-table plans the ZMP of a point mass at constant height; the
robot that executes the planned COM and feet with its whole body has a ZMP of its own,
which differs by what the point mass leaves out: the angular momentum of the swinging legs
and arms about the COM, and the COM's vertical motion. :func:`multibody_zmp` computes that
ZMP from a sampled configuration trajectory (Pinocchio's centroidal momentum and its rate,
with finite-difference velocities and accelerations):

with ``c`` the COM, ``m`` the mass, ``L`` the angular momentum about ``c`` and the floor at
height ``z0``, the contact wrench has no horizontal moment about the ZMP ``p``:

    p_x = c_x - (c_z - z0) cdd_x / (cdd_z + g) - Ld_y / (m (cdd_z + g))
    p_y = c_y - (c_z - z0) cdd_y / (cdd_z + g) + Ld_x / (m (cdd_z + g))

On a trajectory that only translates the whole robot this is the cart-table's
``p = c - (c_z - z0) cdd / g`` (tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..exceptions import ProblemDefinitionError

__all__ = ["CentroidalTrajectory", "multibody_zmp"]


@dataclass(frozen=True)
class CentroidalTrajectory:
    """Centroidal quantities of a sampled trajectory (all arrays read-only, K samples).

    Attributes
    ----------
    zmp : (K, 2) whole-body ZMP on the floor [m] (NaN where the vertical contact force
        would not be positive: the robot would be in flight)
    com, com_acceleration : (K, 3) [m], [m/s^2]
    angular_momentum, angular_momentum_rate : (K, 3) about the COM [kg m^2/s], [N m]
    mass : float [kg]
    """

    zmp: np.ndarray
    com: np.ndarray
    com_acceleration: np.ndarray
    angular_momentum: np.ndarray
    angular_momentum_rate: np.ndarray
    mass: float


def multibody_zmp(
    model, q, dt: float, *, floor_height: float = 0.0, gravity: float = 9.81
) -> CentroidalTrajectory:
    """Whole-body ZMP of the configurations ``q`` (K, nq) sampled every ``dt`` seconds.

    Velocities and accelerations are central differences on the configuration manifold
    (``pinocchio.difference``); the first and last samples repeat their neighbours'.
    """
    import pinocchio as pin

    Q = np.asarray(q, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != model.nq:
        raise ProblemDefinitionError(
            f"q must have shape (K, {model.nq}) for this model (got {np.shape(q)})"
        )
    if Q.shape[0] < 3:
        raise ProblemDefinitionError(
            f"q needs at least 3 samples for accelerations (got {Q.shape[0]})"
        )
    if not np.all(np.isfinite(Q)):
        raise ProblemDefinitionError("q must contain only finite numbers")
    if not (np.isfinite(dt) and dt > 0):
        raise ProblemDefinitionError(f"dt must be a positive time step in seconds (got {dt!r})")
    if not (np.isfinite(gravity) and gravity > 0):
        raise ProblemDefinitionError(f"gravity must be positive (got {gravity!r})")
    K = Q.shape[0]
    data = model.createData()
    # tangent increments between consecutive samples
    dq = np.array([pin.difference(model, Q[k], Q[k + 1]) for k in range(K - 1)])
    com = np.empty((K, 3))
    acc = np.empty((K, 3))
    L = np.empty((K, 3))
    Ld = np.empty((K, 3))
    for k in range(K):
        i = min(max(k, 1), K - 2)  # ends: the neighbouring central difference
        v = (dq[i - 1] + dq[i]) / (2.0 * dt)
        a = (dq[i] - dq[i - 1]) / dt**2
        if i != k:  # evaluate at the sample itself with the neighbour's rates
            v = v + (k - i) * dt * a
        dh = pin.computeCentroidalMomentumTimeVariation(model, data, Q[k], v, a)
        com[k] = data.com[0]
        L[k] = data.hg.angular
        Ld[k] = dh.angular
        acc[k] = dh.linear / data.mass[0]
    m = float(data.mass[0])
    fz = acc[:, 2] + gravity
    h = com[:, 2] - floor_height
    with np.errstate(divide="ignore", invalid="ignore"):
        px = com[:, 0] - h * acc[:, 0] / fz - Ld[:, 1] / (m * fz)
        py = com[:, 1] - h * acc[:, 1] / fz + Ld[:, 0] / (m * fz)
    zmp = np.column_stack([px, py])
    zmp[fz <= 0] = np.nan
    arrays = [zmp, com, acc, L, Ld]
    for arr in arrays:
        arr.flags.writeable = False
    return CentroidalTrajectory(
        zmp=zmp, com=com, com_acceleration=acc, angular_momentum=L, angular_momentum_rate=Ld, mass=m
    )
