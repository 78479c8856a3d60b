"""Options of the walker: step adaptation, COM feedback, ankle compliance, pushes.

Frozen dataclasses, validated at construction (:class:`AdaptationOptions.reference` names
one of :data:`ADAPTATION_REFERENCES`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..exceptions import ProblemDefinitionError
from ..walking.step_adaptation import StepLimits

__all__ = [
    "ADAPTATION_REFERENCES",
    "AdaptationOptions",
    "FeedbackOptions",
    "AnkleCompliance",
    "ProjectilePush",
    "ImpulsePush",
]

#: the DCMs the measured DCM can be compared with (:class:`AdaptationOptions.reference`)
ADAPTATION_REFERENCES = ("relative", "model", "nominal")


@dataclass(frozen=True)
class AdaptationOptions:
    """Step adaptation (the DCM law of :func:`robust_mpc.locomotion.stages.adapt_step`).

    Parameters
    ----------
    enabled : bool
    lateral : bool, also adapt the step width (y)
    deadband : float, soft dead band on the footstep change per axis [m]
    freeze_time : float, no change in the last part of the swing [s]
    limits : StepLimits, in the stance frame
    max_rate : float, largest change of the target per tick [m] (keeps the swing smooth)
    reference : {"relative", "model", "nominal"}, the DCM the measured one is compared
        with: ``"relative"`` the generator's model DCM relative to the planned stance foot
        against the measured DCM relative to the measured stance sole (the default: only
        what the servos control enters); ``"model"`` the model DCM in the world; or the
        nominal gait's DCM relative to the measured stance foot
    shift_following : bool, translate the later footsteps with the adapted one
    baseline : bool, subtract the learned periodic DCM-error baseline
    baseline_rate : float, update rate per step of the learned periodic DCM-error
        baseline (the first swing of each foot only learns)
    error_deadband : float, soft dead band on the DCM error itself, per axis, before the
        ``exp(omega T)`` amplification [m] (keeps the residual of the undisturbed gait
        from moving the steps)
    """

    enabled: bool = True
    lateral: bool = True
    deadband: float = 0.01
    freeze_time: float = 0.12
    limits: StepLimits = field(
        default_factory=lambda: StepLimits(
            max_step_length=0.40, min_step_length=-0.15, min_step_width=0.12, max_step_width=0.30
        )
    )
    max_rate: float = 0.01
    baseline: bool = False
    baseline_rate: float = 0.3
    error_deadband: float = 0.01
    reference: str = "relative"
    shift_following: bool = True

    def __post_init__(self) -> None:
        if self.reference not in ADAPTATION_REFERENCES:
            raise ProblemDefinitionError(
                f"adaptation reference must be one of {ADAPTATION_REFERENCES} "
                f"(got {self.reference!r})"
            )


@dataclass(frozen=True)
class FeedbackOptions:
    """Measured-COM feedback into the cart-table state, per tick.

    ``X[0] += position_gain (x_measured - X[0])``, ``X[1] += velocity_gain (v_measured - X[1])``
    (x and y). 0 runs the generator open loop; 1 resets the state to the measurement
    (realigned model).
    """

    position_gain: float = 0.0
    velocity_gain: float = 0.0
    velocity_filter: float = 0.03  # time constant of the measured-velocity low-pass [s]


@dataclass(frozen=True)
class AnkleCompliance:
    """Foot damping control of the stance ankle (a CoP stabiliser for position servos).

    In single support the stance sole's target orientation is rotated by ``(roll, pitch)``
    with ``pitch_dot = -gain e_x - pitch / leak``, ``roll_dot = gain e_y - roll / leak``,
    ``e`` the measured CoP minus the model ZMP clipped to the sole (shrunk by ``margin``),
    in the foot frame: a CoP too far forward lifts the toe, too far out lifts the outer
    edge, which moves the CoP back (the servo's ankle torque changes by ``kp`` times the
    rotation). Otherwise (double support, swing) the rotations leak back to zero.

    Parameters
    ----------
    enabled : bool
    gain : [rad/s per m]
    leak : [s]
    max_angle : [rad]
    margin : [m]
    """

    enabled: bool = True
    gain: float = 5.0
    leak: float = 0.3
    max_angle: float = 0.1
    margin: float = 0.02


@dataclass(frozen=True)
class ProjectilePush:
    """A free body thrown at the robot.

    Parameters
    ----------
    t_hit : float, time of arrival at the target surface [s]
    height : float, height of its path [m]
    speed : float, horizontal speed [m/s] (paper: 11)
    direction : (2,) horizontal direction of flight (+x: from behind, pushing forward)
    body : str, body aimed at (its collision geoms' rear surface)
    flight_time : float, time between launch and arrival [s]
    """

    t_hit: float
    height: float
    speed: float = 11.0
    direction: tuple[float, float] = (1.0, 0.0)
    body: str = "DWYTorso"
    flight_time: float = 0.05


@dataclass(frozen=True)
class ImpulsePush:
    """An applied impulse on a body (constant force over ``duration``).

    ``impulse`` (3,) [N s], at ``t`` [s].
    """

    t: float
    impulse: tuple[float, float, float]
    body: str = "DWYTorso"
    duration: float = 0.01
