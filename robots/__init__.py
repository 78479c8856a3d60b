"""Robot descriptions and loaders (installed as ``robust_mpc.robots``).

``load(name)`` (:mod:`.registry`) gives a :class:`Robot`: Pinocchio model with a free-flyer
base, geometry, sole and torso frames, nominal posture and foot size.
"""

from .registry import Robot, available, load

__all__ = ["Robot", "available", "load"]
