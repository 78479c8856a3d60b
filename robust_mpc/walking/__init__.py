"""Walking: gait planning (footsteps, phases, ZMP reference, support polygons, swing feet),
cart-table dynamics, Kajita preview control, DCM step adaptation.

The sub-modules are the owners; the most used names are re-exported here.
"""

from .cart_table import CartTable, acceleration_bounds, jerk_bounds
from .gait import Footstep, GaitPlan, GaitTiming, GaitTrajectory, footstep_sequence, walking_plan
from .preview import (
    PreviewController,
    design_preview_controller,
    preview_jerk_sequence,
    simulate_preview,
)
from .step_adaptation import StepLimits, adapt_next_footstep, divergent_component
from .support import SoleGeometry

__all__ = [
    "CartTable",
    "Footstep",
    "GaitPlan",
    "GaitTiming",
    "GaitTrajectory",
    "PreviewController",
    "SoleGeometry",
    "StepLimits",
    "acceleration_bounds",
    "adapt_next_footstep",
    "design_preview_controller",
    "divergent_component",
    "footstep_sequence",
    "jerk_bounds",
    "preview_jerk_sequence",
    "simulate_preview",
    "walking_plan",
]
