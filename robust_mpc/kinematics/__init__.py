"""Whole-body kinematics with Pinocchio: inverse kinematics tasks, COM and frames.

Generic: everything takes a Pinocchio model and frame names; nothing here knows a robot.

- :mod:`.tasks`: COM, frame pose, frame orientation and posture tasks (residual + Jacobian);
- :mod:`.ik`: :class:`WholeBodyIK` (one small CasADi QP per Gauss-Newton iteration, joint
  limits as bounds) and :class:`IKTrajectory` (per-tick errors, limit hits, timing);
- :mod:`.centroidal`: :func:`multibody_zmp`, the whole-body ZMP of a configuration trajectory;
- :mod:`.dynamics`: :func:`contact_inverse_dynamics` (joint torques and contact wrenches of a
  motion) and :class:`TorqueFeedForward` (its online form for servo feed-forward);
- :mod:`.motion`: :class:`Motion`, the recording format the replay reads (``.npz``);
- :mod:`.scripted`: a scripted walk (COM, feet, ZMP) to develop against.
"""

from .centroidal import CentroidalTrajectory, multibody_zmp
from .dynamics import ContactDynamics, TorqueFeedForward, contact_inverse_dynamics
from .ik import IKOptions, IKTick, IKTrajectory, IKWeights, WholeBodyIK
from .motion import ExtraBody, Motion, SupportPolygon
from .scripted import ScriptedWalk, scripted_walk

__all__ = [
    "CentroidalTrajectory",
    "ContactDynamics",
    "ExtraBody",
    "IKOptions",
    "IKTick",
    "IKTrajectory",
    "IKWeights",
    "Motion",
    "ScriptedWalk",
    "SupportPolygon",
    "TorqueFeedForward",
    "WholeBodyIK",
    "contact_inverse_dynamics",
    "multibody_zmp",
    "scripted_walk",
]
