"""COMAN postures: the straight stance and the half-sitting posture for a COM height.

Half sitting bends both knees by ``knee`` and pitches the hips and the ankles by
``-knee / 2`` each, so that the thighs and shins make the same angle with the vertical, the
hip stays above the ankle, the pelvis and torso stay upright and the soles stay flat. The
base is then placed so that both soles lie on the ground (z = 0) and their midpoint is at
x = y = 0. The COM height above the sole decreases monotonically with the knee bend; the
bend for a requested height is found by bracketing root search.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robust_mpc.exceptions import ProblemDefinitionError

from .params import COMAN, ComanParameters

__all__ = ["HalfSitting", "ARM_POSTURE", "stance", "com_height_for_knee", "half_sitting"]

#: joint angles of the arms in the standing postures [rad]: slightly away from the body,
#: elbows bent
ARM_POSTURE: dict[str, float] = {
    "RShSag": 0.1,
    "LShSag": 0.1,
    "RShLat": -0.15,
    "LShLat": 0.15,
    "RElbj": -0.5,
    "LElbj": -0.5,
}


@dataclass(frozen=True)
class HalfSitting:
    """A half-sitting posture.

    Attributes
    ----------
    q : numpy.ndarray
        configuration (nq,), free-flyer base first (read-only).
    knee : float
        knee bend [rad].
    com_height : float
        COM height above the sole [m].
    com : numpy.ndarray
        COM position in the world [m] (read-only).
    """

    q: np.ndarray
    knee: float
    com_height: float
    com: np.ndarray

    @property
    def knee_degrees(self) -> float:
        return float(np.degrees(self.knee))


def _set(model, q: np.ndarray, name: str, value: float) -> None:
    if not model.existJointName(name):
        raise ProblemDefinitionError(f"the model has no joint {name!r}: is it the COMAN model?")
    q[model.joints[model.getJointId(name)].idx_q] = value


def stance(
    model, *, knee: float = 0.0, arms: bool = True, params: ComanParameters = COMAN
) -> np.ndarray:
    """A symmetric standing configuration with both soles flat on the ground.

    Parameters
    ----------
    model : pinocchio.Model
        the COMAN model (free-flyer base), e.g. from :func:`~.urdf.build_models`.
    knee : float
        knee bend [rad]; hips and ankles pitch by ``-knee / 2``.
    arms : bool
        put the arms in :data:`ARM_POSTURE` (otherwise straight down).
    params : ComanParameters
        table giving the sole frame names.

    Returns
    -------
    numpy.ndarray
        configuration (nq,).
    """
    import pinocchio as pin

    q = pin.neutral(model)
    for side in "LR":
        _set(model, q, f"{side}HipSag", -0.5 * knee)
        _set(model, q, f"{side}KneeSag", knee)
        _set(model, q, f"{side}AnkSag", -0.5 * knee)
    if arms:
        for name, value in ARM_POSTURE.items():
            _set(model, q, name, value)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    soles = [
        data.oMf[model.getFrameId(n)].translation for n in (params.left_sole, params.right_sole)
    ]
    mid = 0.5 * (soles[0] + soles[1])
    q[0:3] -= mid
    return q


def com_height_for_knee(model, knee: float, *, params: ComanParameters = COMAN) -> float:
    """COM height above the sole [m] of :func:`stance` with the given knee bend [rad]."""
    import pinocchio as pin

    q = stance(model, knee=knee, params=params)
    data = model.createData()
    return float(pin.centerOfMass(model, data, q)[2])


def half_sitting(
    model, com_height: float, *, params: ComanParameters = COMAN, tol: float = 1e-7
) -> HalfSitting:
    """The half-sitting posture whose COM is ``com_height`` above the sole.

    Parameters
    ----------
    model : pinocchio.Model
        the COMAN model.
    com_height : float
        requested COM height above the sole [m]. Note that the cart-table height ``zc`` of
        the walking controller may be measured from the ankle axis instead (0.09 m higher
        than the sole): ``com_height = zc + 0.09`` in that convention.
    params : ComanParameters
        the table the model was built from (sole frames, knee limit).
    tol : float
        tolerance on the height [m].

    Raises
    ------
    ProblemDefinitionError
        the height is not reachable between straight legs and the knee limit.
    """
    from scipy.optimize import brentq

    com_height = float(com_height)
    knee_max = params.joint("RKneeSag").upper
    h_top = com_height_for_knee(model, 0.0, params=params)
    h_low = com_height_for_knee(model, knee_max, params=params)
    if not np.isfinite(com_height) or not (h_low <= com_height <= h_top):
        raise ProblemDefinitionError(
            f"com_height must be within [{h_low:.4f}, {h_top:.4f}] m above the sole, between "
            f"straight legs and the knee limit of {np.degrees(knee_max):.0f} degrees "
            f"(got {com_height!r})"
        )
    if com_height == h_top:
        knee = 0.0
    else:
        knee = brentq(
            lambda k: com_height_for_knee(model, k, params=params) - com_height,
            0.0,
            knee_max,
            xtol=tol * 1e-2,
        )
    q = stance(model, knee=knee, params=params)
    import pinocchio as pin

    com = pin.centerOfMass(model, model.createData(), q).copy()
    q.setflags(write=False)
    com.setflags(write=False)
    return HalfSitting(q=q, knee=float(knee), com_height=float(com[2]), com=com)
