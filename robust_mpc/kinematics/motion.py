"""A recorded whole-body motion: what the replay shows, saved as ``.npz``.

A :class:`Motion` holds the robot name, sample times, the configuration trajectory and,
optionally, COM and ZMP traces, footsteps, support polygons (each with the time interval it
applies to) and free-flying extra bodies (e.g. the projectile of a push). It knows nothing
of the robot beyond its name and ``nq``; the replay pairs it with a Pinocchio model.

File format (``numpy.savez_compressed``): ``version``, ``robot``, ``times`` (T,), ``q``
(T, nq), optional ``com`` (T, 3), ``zmp`` (T, 2), ``footsteps`` (F, 3: x, y, yaw),
``footstep_sides`` (F,: +1 left, -1 right), ``polygon_times`` (P, 2: start, end),
``polygon_vertices`` (P, K, 2, NaN-padded), ``foot_size`` (2,), and per body
``body<i>_name``, ``body<i>_positions`` (T, 3), ``body<i>_radius``, ``body<i>_color``.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError

__all__ = ["Motion", "SupportPolygon", "ExtraBody", "FORMAT_VERSION"]

FORMAT_VERSION = 1


def _ro(a, shape_name: str, shape: tuple, dtype=float) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    if arr.ndim != len(shape) or any(
        s is not None and s != d for s, d in zip(shape, arr.shape, strict=False)
    ):
        expect = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise ProblemDefinitionError(f"{shape_name} must have shape {expect} (got {arr.shape})")
    arr.setflags(write=False)
    return arr


def _rgb(color, name: str) -> tuple[float, float, float]:
    c = np.asarray(color, dtype=float).ravel()
    if c.shape != (3,):
        raise ProblemDefinitionError(
            f"{name} color must be RGB (3 numbers) (got {np.shape(color)})"
        )
    return float(c[0]), float(c[1]), float(c[2])


@dataclass(frozen=True)
class SupportPolygon:
    """A support polygon on the ground, valid for ``t_start <= t < t_end`` [s].

    ``vertices`` (K, 2) [m], counter-clockwise.
    """

    t_start: float
    t_end: float
    vertices: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "vertices", _ro(self.vertices, "polygon vertices", (None, 2)))
        if not self.t_end >= self.t_start:
            raise ProblemDefinitionError(
                f"polygon t_end must be >= t_start (got {self.t_start}, {self.t_end})"
            )


@dataclass(frozen=True)
class ExtraBody:
    """A free-flying sphere (a push projectile, a target...) with its trajectory.

    ``positions`` (T, 3) [m] at the motion's times (NaN where the body is not there),
    ``radius`` [m], ``color`` RGB in [0, 1].
    """

    name: str
    positions: np.ndarray
    radius: float = 0.04
    color: tuple[float, float, float] = (0.95, 0.6, 0.1)


@dataclass(frozen=True)
class Motion:
    """A recorded motion (see the module docstring for the file format).

    Parameters
    ----------
    robot : str
        registry name of the robot (``"coman"``, ``"talos"``...).
    times : array (T,)
        strictly increasing sample times [s].
    q : array (T, nq)
        configurations, free-flyer base first.
    com : array (T, 3), optional
        COM trace [m].
    zmp : array (T, 2), optional
        ZMP trace on the ground [m].
    footsteps : array (F, 3), optional
        footholds ``(x, y, yaw)`` [m, m, rad].
    footstep_sides : array (F,), optional
        +1 for left, -1 for right.
    support_polygons : tuple of SupportPolygon
    bodies : tuple of ExtraBody
    foot_size : (length, width) [m], optional
        footprint drawn at each footstep.
    foot_center : (x, y) [m]
        centre of the footprint in the footstep frame.
    """

    robot: str
    times: np.ndarray
    q: np.ndarray
    com: np.ndarray | None = None
    zmp: np.ndarray | None = None
    footsteps: np.ndarray | None = None
    footstep_sides: np.ndarray | None = None
    support_polygons: tuple[SupportPolygon, ...] = ()
    bodies: tuple[ExtraBody, ...] = ()
    foot_size: tuple[float, float] | None = None
    foot_center: tuple[float, float] = (0.0, 0.0)
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        times = _ro(self.times, "times", (None,))
        n = len(times)
        if n < 1:
            raise ProblemDefinitionError("times must hold at least one sample")
        if n > 1 and not np.all(np.diff(times) > 0):
            raise ProblemDefinitionError("times must be strictly increasing")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "q", _ro(self.q, "q", (n, None)))
        if not np.all(np.isfinite(self.q)):
            raise ProblemDefinitionError("q must be finite")
        if self.com is not None:
            object.__setattr__(self, "com", _ro(self.com, "com", (n, 3)))
        if self.zmp is not None:
            object.__setattr__(self, "zmp", _ro(self.zmp, "zmp", (n, 2)))
        if self.footsteps is not None:
            steps = _ro(self.footsteps, "footsteps", (None, 3))
            object.__setattr__(self, "footsteps", steps)
            sides = np.ones(len(steps)) if self.footstep_sides is None else self.footstep_sides
            object.__setattr__(self, "footstep_sides", _ro(sides, "footstep_sides", (len(steps),)))
        object.__setattr__(self, "support_polygons", tuple(self.support_polygons))
        bodies = []
        for b in self.bodies:
            pos = _ro(b.positions, f"body {b.name!r} positions", (n, 3))
            bodies.append(
                ExtraBody(b.name, pos, float(b.radius), _rgb(b.color, f"body {b.name!r}"))
            )
        object.__setattr__(self, "bodies", tuple(bodies))
        if self.foot_size is not None:
            object.__setattr__(self, "foot_size", tuple(float(x) for x in self.foot_size))

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    @property
    def nq(self) -> int:
        return int(self.q.shape[1])

    def support_polygon_at(self, t: float) -> SupportPolygon | None:
        for p in self.support_polygons:
            if p.t_start <= t < p.t_end:
                return p
        return None

    # ---------------------------------------------------------------- files
    def save(self, path: str | Path) -> Path:
        """Write the motion to ``path`` (``.npz``); returns the path."""
        path = Path(path)
        # Any, not ndarray: numpy's stub would match the arrays against savez's allow_pickle
        arrays: dict[str, Any] = {
            "version": np.array(FORMAT_VERSION),
            "robot": np.array(self.robot),
            "times": np.asarray(self.times),
            "q": np.asarray(self.q),
            "foot_center": np.asarray(self.foot_center, dtype=float),
        }
        if self.com is not None:
            arrays["com"] = self.com
        if self.zmp is not None:
            arrays["zmp"] = self.zmp
        if self.footsteps is not None:
            arrays["footsteps"] = self.footsteps
            arrays["footstep_sides"] = np.asarray(self.footstep_sides)
        if self.foot_size is not None:
            arrays["foot_size"] = np.asarray(self.foot_size, dtype=float)
        if self.support_polygons:
            k = max(len(p.vertices) for p in self.support_polygons)
            verts = np.full((len(self.support_polygons), k, 2), np.nan)
            for i, p in enumerate(self.support_polygons):
                verts[i, : len(p.vertices)] = p.vertices
            arrays["polygon_times"] = np.array(
                [[p.t_start, p.t_end] for p in self.support_polygons]
            )
            arrays["polygon_vertices"] = verts
        for i, b in enumerate(self.bodies):
            arrays[f"body{i}_name"] = np.array(b.name)
            arrays[f"body{i}_positions"] = b.positions
            arrays[f"body{i}_radius"] = np.array(b.radius)
            arrays[f"body{i}_color"] = np.asarray(b.color, dtype=float)
        with path.open("wb") as fh:
            np.savez_compressed(fh, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Motion:
        """Read a motion written by :meth:`save`.

        Raises
        ------
        ProblemDefinitionError
            the file is missing, not an ``.npz`` archive, or lacks ``robot``/``times``/``q``.
        """
        path = Path(path)
        if path.is_dir():
            raise ProblemDefinitionError(f"motion file must be a file (got folder {str(path)!r})")
        if not path.is_file():
            raise ProblemDefinitionError(f"motion file must exist (got {str(path)!r})")
        if not zipfile.is_zipfile(path):
            raise ProblemDefinitionError(
                f"motion file {str(path)!r} must be a .npz archive written by Motion.save "
                "(it is not a zip archive)"
            )
        try:
            with np.load(path, allow_pickle=False) as z:
                f = {k: z[k] for k in z.files}
        except (OSError, ValueError, zipfile.BadZipFile) as err:
            raise ProblemDefinitionError(
                f"motion file {str(path)!r} must be a .npz archive written by Motion.save ({err})"
            ) from err
        missing = [k for k in ("robot", "times", "q") if k not in f]
        if missing:
            raise ProblemDefinitionError(
                f"motion file {str(path)!r} must contain robot, times and q (missing {missing})"
            )
        polygons: tuple[SupportPolygon, ...] = ()
        if "polygon_times" in f:
            polygons = tuple(
                SupportPolygon(float(t[0]), float(t[1]), v[~np.isnan(v).any(axis=1)])
                for t, v in zip(f["polygon_times"], f["polygon_vertices"], strict=False)
            )
        bodies = []
        i = 0
        while f"body{i}_name" in f:
            bodies.append(
                ExtraBody(
                    str(f[f"body{i}_name"]),
                    f[f"body{i}_positions"],
                    float(f[f"body{i}_radius"]),
                    _rgb(f[f"body{i}_color"], f"body{i}"),
                )
            )
            i += 1
        return cls(
            robot=str(f["robot"]),
            times=f["times"],
            q=f["q"],
            com=f.get("com"),
            zmp=f.get("zmp"),
            footsteps=f.get("footsteps"),
            footstep_sides=f.get("footstep_sides"),
            support_polygons=polygons,
            bodies=tuple(bodies),
            foot_size=tuple(f["foot_size"]) if "foot_size" in f else None,
            foot_center=tuple(f["foot_center"]) if "foot_center" in f else (0.0, 0.0),
        )
