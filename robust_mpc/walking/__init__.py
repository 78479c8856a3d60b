"""Walking: gait planning (footsteps, phases, ZMP reference, support polygons, swing feet),
cart-table dynamics, Kajita preview control, the cart-table gait generator and its closed
loop, DCM step adaptation.

The sub-modules are the owners; the most used names are re-exported here.
"""

from .cart_table import CartTable, acceleration_bounds, jerk_bounds
from .gait import (
    Footstep,
    GaitPlan,
    GaitTiming,
    GaitTrajectory,
    ZmpReference,
    footstep_sequence,
    walking_plan,
)
from .generator import CartTableGenerator
from .loop import WalkingResult, simulate, walking_metrics
from .preview import PreviewController, design_preview_controller, preview_jerk_sequence
from .step_adaptation import StepLimits, adapt_next_footstep, divergent_component
from .support import SoleGeometry

__all__ = [
    "CartTable",
    "CartTableGenerator",
    "Footstep",
    "GaitPlan",
    "GaitTiming",
    "GaitTrajectory",
    "PreviewController",
    "SoleGeometry",
    "StepLimits",
    "WalkingResult",
    "ZmpReference",
    "acceleration_bounds",
    "adapt_next_footstep",
    "design_preview_controller",
    "divergent_component",
    "footstep_sequence",
    "jerk_bounds",
    "preview_jerk_sequence",
    "simulate",
    "walking_metrics",
    "walking_plan",
]
