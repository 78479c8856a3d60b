"""Soles and support polygons.

The support polygon is the convex hull of the soles in contact with the ground. A sole is
a rectangle rigidly attached to the ankle; its *ankle projection* (the point of the ground
under the ankle axis) is the footstep position. For COMAN the sole is 0.20 m long and
0.10 m wide and spans x from -0.07 m (heel) to +0.13 m (toe) about the ankle projection,
symmetric in y.

Functions here are pure numpy and work on any convex polygon given by its vertices in
counter-clockwise order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..exceptions import ProblemDefinitionError
from . import _validate as _v

__all__ = [
    "SoleGeometry",
    "convex_hull",
    "edge_violation",
    "point_in_polygon",
    "polygon_edges",
    "polygon_violation",
    "sole_box",
    "sole_corners",
    "sole_gap",
    "sole_inner_box",
]


@dataclass(frozen=True)
class SoleGeometry:
    """Rectangular sole, in the foot frame (x forward, y left, origin at the ankle projection).

    Parameters
    ----------
    length : float, sole length along the foot's x axis [m] (COMAN: 0.20)
    width : float, sole width along the foot's y axis [m] (COMAN: 0.10)
    heel : float, distance from the ankle projection back to the heel [m] (COMAN: 0.07),
        so the sole spans x in [-heel, length - heel] and y in [-width/2, width/2].
    """

    length: float = 0.20
    width: float = 0.10
    heel: float = 0.07

    def __post_init__(self) -> None:
        length = _v.positive("sole length", self.length, " m")
        width = _v.positive("sole width", self.width, " m")
        heel = _v.finite("sole heel", self.heel)
        if not 0.0 <= heel <= length:
            raise ProblemDefinitionError(
                f"sole heel must satisfy 0 <= heel <= length (got heel={heel}, length={length})"
            )
        object.__setattr__(self, "length", length)
        object.__setattr__(self, "width", width)
        object.__setattr__(self, "heel", heel)

    @property
    def toe(self) -> float:
        """Distance from the ankle projection forward to the toe [m]."""
        return self.length - self.heel

    @property
    def local_box(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the sole in the foot frame [m]."""
        return (-self.heel, self.toe, -0.5 * self.width, 0.5 * self.width)


def sole_corners(x: float, y: float, yaw: float, sole: SoleGeometry) -> np.ndarray:
    """Corners of a sole placed at ``(x, y)`` with heading ``yaw``.

    Parameters
    ----------
    x, y : float, ankle projection in the world frame [m]
    yaw : float, heading of the foot [rad]
    sole : SoleGeometry

    Returns
    -------
    (4, 2) array, counter-clockwise, starting at the heel-right corner [m].
    """
    x0, x1, y0, y1 = sole.local_box
    local = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([x, y])


def sole_box(x: float, y: float, yaw: float, sole: SoleGeometry) -> np.ndarray:
    """Axis-aligned bounding box ``[x_min, x_max, y_min, y_max]`` of a placed sole [m].

    Exact for ``yaw = 0``; for a turned foot it is the bounding box of the rotated
    rectangle, hence slightly larger than the sole.
    """
    pts = sole_corners(x, y, yaw, sole)
    return np.array([pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max()])


def sole_inner_box(x: float, y: float, yaw: float, sole: SoleGeometry) -> np.ndarray:
    """The largest axis-aligned box ``[x_min, x_max, y_min, y_max]`` inside a placed sole,
    centred on the sole's centre [m].

    Equal to :func:`sole_box` for a foot along an axis (yaw a multiple of 90 deg); for a
    turned foot it lies inside the sole, so per-axis ZMP bounds on it are sufficient for
    balance (the bounding box of :func:`sole_box` is only necessary). With the sole's
    half-sizes ``a`` (along the foot) and ``b`` and ``c = |cos yaw|``, ``s = |sin yaw|``, the
    half-sizes ``(u, v)`` maximise ``u v`` under ``u c + v s <= a`` and ``u s + v c <= b``
    (the box's corners inside the rotated rectangle).
    """
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    if s < 1e-12 or c < 1e-12:
        return sole_box(x, y, yaw, sole)
    a, b = 0.5 * sole.length, 0.5 * sole.width
    candidates = [(a / (2 * c), a / (2 * s)), (b / (2 * s), b / (2 * c))]
    det = c * c - s * s
    if abs(det) > 1e-12:
        candidates.append(((a * c - b * s) / det, (b * c - a * s) / det))
    best, area = (0.0, 0.0), -1.0
    for u, v in candidates:
        ok = u >= 0 and v >= 0 and u * c + v * s <= a + 1e-12 and u * s + v * c <= b + 1e-12
        if ok and u * v > area:
            best, area = (u, v), u * v
    if area < 0.0:  # cannot happen for a rectangle; the inscribed square as a fallback
        r = min(a, b) / (c + s)
        best = (r, r)
    mid = 0.5 * (sole.toe - sole.heel)
    cx = x + math.cos(yaw) * mid
    cy = y + math.sin(yaw) * mid
    u, v = best
    return np.array([cx - u, cx + u, cy - v, cy + v])


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-300), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def sole_gap(first: np.ndarray, second: np.ndarray) -> float:
    """Gap between two convex polygons (e.g. :func:`sole_corners`) [m].

    Positive: their Euclidean distance; zero or negative: they touch or overlap (minus the
    smallest penetration along the edge normals, the separating-axis test).

    Parameters
    ----------
    first, second : (m, 2) arrays, convex, counter-clockwise [m]
    """
    P = np.asarray(first, dtype=float)
    Q = np.asarray(second, dtype=float)
    sep = -np.inf
    for A, B in ((P, Q), (Q, P)):
        edge = np.roll(A, -1, axis=0) - A
        normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        for n, a in zip(normal, A, strict=True):
            sep = max(sep, float(np.min((B - a) @ n)))
    if sep <= 0.0:
        return sep
    d = np.inf
    for A, B in ((P, Q), (Q, P)):
        for p in A:
            for i in range(len(B)):
                d = min(d, _segment_distance(p, B[i], B[(i + 1) % len(B)]))
    return float(d)


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points (Andrew's monotone chain).

    Parameters
    ----------
    points : (n, 2) array [m]

    Returns
    -------
    (m, 2) array of hull vertices in counter-clockwise order, collinear points removed.
    """
    arr = np.asarray(points, dtype=float).reshape(-1, 2)
    if not np.isfinite(arr).all():
        return _convex_hull_of_rows(np.unique(arr, axis=0))
    # the sorted distinct points (np.unique's rows) as tuples: scalar arithmetic below
    rows = sorted(set(map(tuple, arr.tolist())))
    if len(rows) <= 2:
        return np.array(rows, dtype=float).reshape(-1, 2)

    def cross(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple] = []
    for p in rows:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-15:
            lower.pop()
        lower.append(p)
    upper: list[tuple] = []
    for p in reversed(rows):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-15:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def _convex_hull_of_rows(pts: np.ndarray) -> np.ndarray:
    """:func:`convex_hull` of sorted distinct rows with non-finite entries (numpy's
    comparisons of NaN)."""
    if len(pts) <= 2:
        return pts

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    lower: list[np.ndarray] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-15:
            lower.pop()
        lower.append(p)
    upper: list[np.ndarray] = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-15:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def polygon_violation(polygon: np.ndarray, points: np.ndarray) -> np.ndarray:
    """How far points lie outside a convex polygon, per point [m].

    The value is the largest signed distance of the point to the polygon's edge lines,
    positive outside. Inside the polygon it is minus the distance to the nearest edge (the
    stability margin); outside it is a lower bound of the Euclidean distance (equal to it
    unless the nearest feature is a vertex).

    Parameters
    ----------
    polygon : (m, 2) array, convex, counter-clockwise [m]
    points : (2,) or (n, 2) array [m]

    Returns
    -------
    float array of shape ``points.shape[:-1]``.
    """
    a, normal = polygon_edges(polygon)
    return edge_violation(a, normal, np.asarray(points, dtype=float))


def polygon_edges(polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The edges of a convex counter-clockwise polygon (m, 2) [m] as :func:`edge_violation`
    takes them: their start points (m, 2) [m] and outward unit normals (m, 2)."""
    a = np.asarray(polygon, dtype=float)
    b = np.concatenate([a[1:], a[:1]])  # the next vertex
    edge = b - a
    normal = np.empty_like(edge)  # outward for a CCW polygon
    normal[:, 0], normal[:, 1] = edge[:, 1], -edge[:, 0]
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return a, normal


def edge_violation(start: np.ndarray, normal: np.ndarray, points: np.ndarray) -> np.ndarray:
    """:func:`polygon_violation` of ``points`` (2,) or (n, 2) [m] from the polygon's
    :func:`polygon_edges` (computed once for a polygon that many points are checked
    against)."""
    d = np.einsum("...ej,ej->...e", points[..., None, :] - start, normal)
    return d.max(axis=-1)


def point_in_polygon(polygon: np.ndarray, points: np.ndarray, *, tol: float = 1e-12) -> np.ndarray:
    """Whether points lie inside (or on the boundary of) a convex CCW polygon.

    Parameters
    ----------
    polygon : (m, 2) array [m]
    points : (2,) or (n, 2) array [m]
    tol : float, accepted distance outside the boundary [m]
    """
    return polygon_violation(polygon, points) <= tol
