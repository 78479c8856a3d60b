"""The pushes a walk schedules: a projectile thrown at a body, or an applied impulse.

The walker's other options are sections of the walk spec
(:class:`~robust_mpc.walking.spec.AdaptationSpec`, :class:`~robust_mpc.walking.spec.FeedbackSpec`,
:class:`~robust_mpc.walking.spec.AnkleSpec`); :class:`~robust_mpc.walking.spec.PushSpec` is the
push as configured, the classes here are the events it becomes once the target height and
direction are resolved on the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..exceptions import ProblemDefinitionError

__all__ = ["ImpulsePush", "ProjectilePush"]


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
    phase : ``(footstep, "single" | "double", share)`` or None: the push follows the walk,
        arriving at ``share`` of the single support of the swing to ``footstep`` (or of the
        double support before it) in the plan as the walk has adapted it by the launch (a
        touch-down wait moves it); ``t_hit`` is then that instant in the initial plan
    """

    t_hit: float
    height: float
    speed: float = 11.0
    direction: tuple[float, float] = (1.0, 0.0)
    body: str = "DWYTorso"
    flight_time: float = 0.05
    phase: tuple[int, str, float] | None = None

    def __post_init__(self) -> None:
        _phase("ProjectilePush.phase", self.phase)
        _finite("ProjectilePush.t_hit", self.t_hit, low=0.0)
        _finite("ProjectilePush.height", self.height, low=0.0, strict=True)
        _finite("ProjectilePush.speed", self.speed, low=0.0, strict=True)
        _finite("ProjectilePush.flight_time", self.flight_time, low=0.0, strict=True)
        if self.t_hit < self.flight_time:
            raise ProblemDefinitionError(
                f"ProjectilePush.t_hit must be >= flight_time={self.flight_time} s: the ball "
                f"is launched flight_time before the hit (got t_hit={self.t_hit})"
            )
        _direction("ProjectilePush.direction", self.direction, 2)


@dataclass(frozen=True)
class ImpulsePush:
    """An applied impulse on a body (constant force over ``duration``).

    ``impulse`` (3,) [N s], at ``t`` [s]; ``phase`` as for :class:`ProjectilePush` (the
    impulse follows the walk's phase, ``t`` its instant in the initial plan).
    """

    t: float
    impulse: tuple[float, float, float]
    body: str = "DWYTorso"
    duration: float = 0.01
    phase: tuple[int, str, float] | None = None

    def __post_init__(self) -> None:
        _phase("ImpulsePush.phase", self.phase)
        _finite("ImpulsePush.t", self.t, low=0.0)
        _finite("ImpulsePush.duration", self.duration, low=0.0, strict=True)
        _direction("ImpulsePush.impulse", self.impulse, 3, nonzero=False)


def _phase(name: str, value: Any) -> None:
    if value is None:
        return
    ok = isinstance(value, tuple) and len(value) == 3
    if ok:
        j, which, share = value
        ok = (
            isinstance(j, int)
            and not isinstance(j, bool)
            and j >= 2
            and which in ("single", "double")
            and isinstance(share, (int, float))
            and 0.0 <= share <= 1.0
        )
    if not ok:
        raise ProblemDefinitionError(
            f"{name} must be None or (footstep >= 2, 'single' or 'double', share in [0, 1]) "
            f"(got {value!r})"
        )


def _finite(name: str, value: float, *, low: float, strict: bool = False) -> None:
    ok = isinstance(value, (int, float)) and math.isfinite(value)
    if not ok or value < low or (strict and value == low):
        rel = ">" if strict else ">="
        raise ProblemDefinitionError(
            f"{name} must be a finite number {rel} {low:g} (got {value!r})"
        )


def _direction(name: str, value: tuple[float, ...], n: int, *, nonzero: bool = True) -> None:
    try:
        vals = [float(v) for v in value]
    except (TypeError, ValueError):
        vals = []
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise ProblemDefinitionError(f"{name} must be {n} finite numbers (got {value!r})")
    if nonzero and math.hypot(*vals) == 0.0:
        raise ProblemDefinitionError(f"{name} must not be the zero vector (got {value!r})")
