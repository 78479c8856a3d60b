"""Our own COMAN description: parameter table, URDF builder, postures and variants.

COMAN (COmpliant huMANoid) is by IIT; the numbers of :mod:`.params` come from its upstream
URDF by E. Mingo Hoffman (BSD 3-clause licence).
"""

from .params import COMAN, ComanParameters, FrameSpec, Inertial, JointSpec, LinkSpec, Shape, variant
from .postures import ARM_POSTURE, HalfSitting, com_height_for_knee, half_sitting, stance
from .urdf import build_models, build_urdf, write_urdf

__all__ = [
    "ARM_POSTURE",
    "COMAN",
    "ComanParameters",
    "FrameSpec",
    "HalfSitting",
    "Inertial",
    "JointSpec",
    "LinkSpec",
    "Shape",
    "build_models",
    "build_urdf",
    "com_height_for_knee",
    "half_sitting",
    "stance",
    "variant",
    "write_urdf",
]
