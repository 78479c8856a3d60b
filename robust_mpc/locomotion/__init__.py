"""Locomotion: the physics walker as stages (:class:`~.walker.Walker`).

:mod:`.walker` runs the loop, :mod:`.stages` holds one small function per stage of a tick
(pushes, measurement, feedback, step adaptation, generator, swing, ankle, actuation),
:mod:`.ik` the IK of a tick, :mod:`.swing` and :mod:`.windows` the swing re-planning and the
plan's windows, :mod:`.recorder` the :class:`~.recorder.WalkLog` and the walk metrics,
:mod:`.options` the push events (the other options are sections of
:mod:`robust_mpc.walking.spec`). Planning (:mod:`robust_mpc.walking`) knows no physics; the
walker reaches the simulator only through
:class:`~robust_mpc.physics.interface.WalkingSimulator`.
"""

from .ik import fast_ik_solve
from .options import ImpulsePush, ProjectilePush
from .recorder import WalkLog, contact_polygon_margins, walk_metrics
from .swing import SwingReplanner, quintic_to_target
from .walker import Walker
from .windows import PlanWindows

__all__ = [
    "ImpulsePush",
    "PlanWindows",
    "ProjectilePush",
    "SwingReplanner",
    "WalkLog",
    "Walker",
    "contact_polygon_margins",
    "fast_ik_solve",
    "quintic_to_target",
    "walk_metrics",
]
