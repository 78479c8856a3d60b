"""Terrain of a walk: a floor tilted about a lateral axis, or an edge in the floor.

:class:`Terrain` is the ground under the robot as a height function and as the MuJoCo
geometry that realises it (:meth:`Terrain.add_to`, called by
:func:`~robust_mpc.physics.model.build_model`):

* a **slope** of ``slope_deg`` about the horizontal axis through ``origin`` perpendicular
  to ``direction`` (the walking direction at the start): the floor plane is tilted, so
  that ``height_at(p) = tan(slope) (p - origin) . direction`` (uphill along ``direction``
  for a positive angle);
* a **floor step**: an edge through ``edge_point`` perpendicular to ``edge_normal``; the
  ground is ``step_height`` higher (lower for a negative height) on the side the normal
  points to. The floor plane is the lower level and a box the higher one.

The controller does not see this object: it finds the ground by touch-down. The fall check
and the metrics use :meth:`Terrain.height_at` (the pelvis height above the ground under
it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError

__all__ = ["Terrain", "FLAT"]

#: half thickness of the box of the higher level of a floor step [m]
_BOX_HALF_THICKNESS = 0.25


def _unit(name: str, v: Any) -> tuple[float, float]:
    a = np.asarray(v, dtype=float).reshape(-1)
    n = float(np.linalg.norm(a)) if a.size == 2 and np.all(np.isfinite(a)) else 0.0
    if n == 0.0:
        raise ProblemDefinitionError(f"{name} must be a non-zero horizontal vector (got {v!r})")
    return float(a[0] / n), float(a[1] / n)


def _point(name: str, v: Any) -> tuple[float, float]:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.size != 2 or not np.all(np.isfinite(a)):
        raise ProblemDefinitionError(f"{name} must be 2 finite numbers [m] (got {v!r})")
    return float(a[0]), float(a[1])


@dataclass(frozen=True)
class Terrain:
    """The ground: flat, a slope or a floor step (not both).

    Parameters
    ----------
    slope_deg : float, tilt of the floor [deg] in (-20, 20); positive: uphill along
        ``direction``
    origin : (2,) a point of the axis of the tilt [m] (the start)
    direction : (2,) horizontal direction of the fall line (normalised)
    step_height : float, height of the higher level minus the floor's [m] in (-0.2, 0.2);
        positive: the side of ``edge_normal`` is higher
    edge_point : (2,) a point of the edge [m]
    edge_normal : (2,) horizontal normal of the edge, towards the new level (normalised)
    """

    slope_deg: float = 0.0
    origin: tuple[float, float] = (0.0, 0.0)
    direction: tuple[float, float] = (1.0, 0.0)
    step_height: float = 0.0
    edge_point: tuple[float, float] = (0.0, 0.0)
    edge_normal: tuple[float, float] = (1.0, 0.0)

    def __post_init__(self) -> None:
        s = float(self.slope_deg)
        if not (math.isfinite(s) and -20.0 < s < 20.0):
            raise ProblemDefinitionError(
                "Terrain.slope_deg must satisfy -20 < slope_deg < 20 [deg] "
                f"(got {self.slope_deg!r})"
            )
        h = float(self.step_height)
        if not (math.isfinite(h) and -0.2 < h < 0.2):
            raise ProblemDefinitionError(
                f"Terrain.step_height must satisfy -0.2 < step_height < 0.2 [m] "
                f"(got {self.step_height!r})"
            )
        if s != 0.0 and h != 0.0:
            raise ProblemDefinitionError(
                f"a terrain is a slope or a floor step, not both (got slope_deg={s}, "
                f"step_height={h})"
            )
        object.__setattr__(self, "slope_deg", s)
        object.__setattr__(self, "step_height", h)
        object.__setattr__(self, "origin", _point("Terrain.origin", self.origin))
        object.__setattr__(self, "edge_point", _point("Terrain.edge_point", self.edge_point))
        object.__setattr__(self, "direction", _unit("Terrain.direction", self.direction))
        object.__setattr__(self, "edge_normal", _unit("Terrain.edge_normal", self.edge_normal))

    @property
    def flat(self) -> bool:
        """The plain floor ``z = 0``."""
        return self.slope_deg == 0.0 and self.step_height == 0.0

    def height_at(self, x: Any, y: Any) -> Any:
        """Height of the ground at ``(x, y)`` [m] (floats or arrays of one shape)."""
        xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        z = np.zeros(np.broadcast(xa, ya).shape)
        if self.slope_deg != 0.0:
            (ox, oy), (dx, dy) = self.origin, self.direction
            z = z + math.tan(math.radians(self.slope_deg)) * ((xa - ox) * dx + (ya - oy) * dy)
        if self.step_height != 0.0:
            (ex, ey), (nx, ny) = self.edge_point, self.edge_normal
            z = z + np.where((xa - ex) * nx + (ya - ey) * ny >= 0.0, self.step_height, 0.0)
        return float(z) if z.ndim == 0 else z

    @property
    def floor_level(self) -> float:
        """Height of the floor plane at its origin [m] (the lower level of a step)."""
        return min(0.0, self.step_height)

    def add_to(self, floor: Any, world: Any, *, size: float) -> list[Any]:
        """Shape the floor plane geom ``floor`` of a ``mujoco.MjSpec`` (tilt it, or lower
        it to the lower level) and add the box of a higher level to the ``world`` body;
        returns the new geoms (the caller sets their contact parameters)."""
        import mujoco

        if self.slope_deg != 0.0:
            a = math.radians(self.slope_deg)
            dx, dy = self.direction
            # rotation by -a about the horizontal axis left of the fall line
            c, s = math.cos(-0.5 * a), math.sin(-0.5 * a)
            floor.pos = [self.origin[0], self.origin[1], 0.0]
            floor.quat = [c, -dy * s, dx * s, 0.0]
            return []
        if self.step_height == 0.0:
            return []
        h = self.step_height
        floor.pos = [0.0, 0.0, self.floor_level]
        nx, ny = self.edge_normal
        side = 1.0 if h > 0 else -1.0  # the higher level is on the side of side * normal
        ex, ey = self.edge_point
        half = 0.5 * size
        box = world.add_geom()
        box.name = "terrain_step"
        box.type = mujoco.mjtGeom.mjGEOM_BOX
        box.size = [half, size, _BOX_HALF_THICKNESS]
        top = max(0.0, h)
        box.pos = [ex + side * nx * half, ey + side * ny * half, top - _BOX_HALF_THICKNESS]
        yaw = math.atan2(ny, nx)
        box.quat = [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]
        box.rgba = [0.55, 0.55, 0.6, 1.0]
        return [box]

    def describe(self) -> dict[str, Any]:
        """The terrain as a JSON-ready dict (SI units, the unit in the names)."""
        return {
            "slope_deg": self.slope_deg,
            "floor_step_m": self.step_height,
            "floor_step_edge_point_m": list(self.edge_point) if self.step_height else None,
            "floor_step_edge_normal": list(self.edge_normal) if self.step_height else None,
        }


#: the plain floor
FLAT = Terrain()
