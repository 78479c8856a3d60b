"""What the walking controller uses of a physics simulator.

:class:`WalkingSimulator` lists the methods :class:`robust_mpc.locomotion.Walker` may
call; :class:`robust_mpc.physics.sim.Simulator` implements it with MuJoCo. The walker
knows no physics engine: a test or another engine provides the same methods.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .sim import Measurement

__all__ = ["WalkingSimulator"]


@runtime_checkable
class WalkingSimulator(Protocol):
    """The simulator interface of the walker (see :class:`~.sim.Simulator` for the
    meaning and units of each method)."""

    @property
    def t(self) -> float:
        """Simulation time [s]."""
        ...

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Actuated joints, the order of targets and measured joint angles."""
        ...

    @property
    def projectile_launched(self) -> bool:
        """The projectile is in flight (or has hit)."""
        ...

    @property
    def projectile_hit(self) -> Any:
        """The first contact of the projectile with the robot, or None."""
        ...

    def measure(self) -> Measurement:
        """COM state, centre of pressure, foot forces, base height and tilt, fall contacts."""
        ...

    def set_targets(self, q_target: Any, qd_target: Any = None, torque: Any = None) -> None:
        """Joint position [rad] and velocity [rad/s] targets and feed-forward torque [N m]."""
        ...

    def advance(self, duration: float) -> None:
        """Simulate ``duration`` [s]."""
        ...

    def body_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``(position (3,) [m], rotation (3, 3))`` of a body in the world."""
        ...

    def joint_positions(self) -> np.ndarray:
        """Measured joint angles [rad] in :attr:`joint_names` order."""
        ...

    def base_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(position (3,) [m], quaternion w x y z (4,))`` of the floating base."""
        ...

    def projectile_position(self) -> np.ndarray | None:
        """Centre of the projectile [m] (None without a projectile)."""
        ...

    def apply_impulse(self, body: str, impulse: Sequence[float], *, duration: float) -> None:
        """An impulse [N s] on a body, as a constant force over ``duration`` [s]."""
        ...

    def launch_projectile_at(
        self,
        body: str,
        *,
        height: float,
        speed: float,
        direction: Sequence[float],
        flight_time: float,
    ) -> dict:
        """Throw the projectile at ``body``; returns the launch record."""
        ...
