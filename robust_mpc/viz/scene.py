"""Meshcat scene of a recorded motion, as a list of lowered Meshcat commands.

The same commands feed the live viewer (:class:`~.replay.LiveReplay`) and the standalone
HTML export (:func:`~.replay.export_html`).

How the robot is animated. Every moving joint of the Pinocchio model gets a node
``robot/<joint>`` whose transform is animated with the joint placement ``oMi(t)`` (a rigid
transform: position + quaternion, exactly what a Meshcat animation track can hold). Each
geometry object hangs below its joint as ``robot/<joint>/<geometry>`` with a **static**
transform: its placement in the joint frame times its intrinsic transform (the mesh scale,
which may be a mirror such as TALOS' ``scale="1 -1 1"``, or the turn from the z axis of a
Pinocchio cylinder to the y axis of a Three.js cylinder). Recording pinocchio's
``display()`` inside an animation frame instead stores ``oMg @ diag(scale)`` as position +
quaternion, which cannot represent a reflection: mirrored meshes come out misplaced. That
naive recording is available (``naive=True``) only to test against.

The scene also holds the footsteps (flat footprints), the support polygons (each visible
during its time interval), the COM and ZMP traces (full paths plus markers moving with
time) and any extra body of the motion (e.g. a push projectile) with its trace.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError
from ..kinematics.motion import Motion

__all__ = [
    "SceneOptions",
    "FOLLOW_ROOTS",
    "camera_offset",
    "camera_target",
    "collada_up_rotation",
    "follow_shifts",
    "scene_commands",
    "robot_node_transforms",
    "static_robot_commands",
    "sample_indices",
]

Command = dict[str, Any]

_CYLINDER_TO_THREE = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


@dataclass(frozen=True)
class SceneOptions:
    """What the scene shows and how it is animated.

    Parameters
    ----------
    fps : float
        animation key frames per second (the motion is sampled at this rate).
    footsteps, support_polygons, com, zmp, bodies : bool
        draw these elements (when the motion has them).
    camera_offset : tuple of 3 float or None
        camera position relative to its target [m], world axes; default
        ``(0.7, -1.2, 0.25)`` scaled by the robot's size (mean COM height / 0.5 m, the
        COMAN view for COMAN; :func:`camera_offset`).
    camera_target : tuple of 3 float or None
        point the camera orbits [m]; default: the middle of the COM path (or the base)
        with a fixed camera, the first COM (or base) position with a following one.
    camera_follow : bool
        the camera follows the robot: the scene (robot, floor grid, footsteps, traces,
        bodies) is shifted in the horizontal plane by the start position minus the
        robot's smoothed path (:func:`follow_shifts`), so the robot stays in the middle of
        the view while the camera keeps its place; False: a fixed camera.
    follow_smoothing : float
        time constant of the smoothing of the followed path [s] (hides the lateral sway).
    loop : bool
        repeat the animation (HTML) instead of playing once.
    autoplay : bool
        start playing when the page opens.
    """

    fps: float = 50.0
    footsteps: bool = True
    support_polygons: bool = True
    com: bool = True
    zmp: bool = True
    bodies: bool = True
    camera_offset: tuple[float, float, float] | None = None
    camera_target: tuple[float, float, float] | None = None
    camera_follow: bool = True
    follow_smoothing: float = 0.5
    loop: bool = True
    autoplay: bool = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ProblemDefinitionError(f"fps must be > 0 (got {self.fps!r})")
        if not (np.isfinite(self.follow_smoothing) and self.follow_smoothing >= 0):
            raise ProblemDefinitionError(
                f"follow_smoothing must be >= 0 s (got {self.follow_smoothing!r})"
            )


def _path(*parts: str) -> str:
    return "/" + "/".join(p.replace("/", "_") for p in parts)


def _color(rgba) -> int:
    r, g, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgba[:3])
    return (r << 16) + (g << 8) + b


def _material(rgba, *, kind: str = "phong", **extra):
    import meshcat.geometry as mg

    cls = {
        "phong": mg.MeshPhongMaterial,
        "basic": mg.MeshBasicMaterial,
        "line": mg.LineBasicMaterial,
    }[kind]
    opacity = float(rgba[3]) if len(rgba) > 3 else 1.0
    kw: dict[str, Any] = {"color": _color(rgba)}
    if opacity < 1.0:
        kw.update(transparent=True, opacity=opacity)
    kw.update(extra)
    return cls(**kw)


def _set_object(path: str, obj) -> Command:
    return {"type": "set_object", "path": path, "object": obj.lower()}


def _set_transform(path: str, matrix: np.ndarray) -> Command:
    return {
        "type": "set_transform",
        "path": path,
        "matrix": [float(x) for x in np.asarray(matrix, dtype=float).T.flatten()],
    }


def _set_property(path: str, key: str, value) -> Command:
    return {"type": "set_property", "path": path, "property": key, "value": value}


def _geometry(obj) -> tuple[Any, np.ndarray] | None:
    """Meshcat geometry of a pinocchio GeometryObject and its intrinsic transform."""
    import coal
    import meshcat.geometry as mg

    g = obj.geometry
    scale = np.diag([*np.asarray(obj.meshScale, dtype=float), 1.0])
    path = getattr(obj, "meshPath", "") or ""
    suffix = Path(path).suffix.lower()
    if isinstance(g, coal.Box):
        return mg.Box(list(2.0 * np.asarray(g.halfSide))), np.eye(4)
    if isinstance(g, coal.Sphere):
        return mg.Sphere(float(g.radius)), np.eye(4)
    if isinstance(g, coal.Cylinder):
        return mg.Cylinder(2.0 * float(g.halfLength), float(g.radius)), _CYLINDER_TO_THREE
    if isinstance(g, coal.Capsule):  # drawn as its cylinder part plus two spheres? keep simple
        return mg.Cylinder(
            2.0 * float(g.halfLength) + 2.0 * float(g.radius), float(g.radius)
        ), _CYLINDER_TO_THREE
    if isinstance(g, coal.Ellipsoid):
        return mg.Ellipsoid(list(np.asarray(g.radii))), np.eye(4)
    if suffix == ".stl":
        return mg.StlMeshGeometry.from_file(path), scale
    if suffix == ".obj":
        return mg.ObjMeshGeometry.from_file(path), scale
    if suffix == ".dae" and hasattr(g, "vertices"):
        # the triangles as loaded (Three.js' Collada loader fails on some files, e.g.
        # iCub's, and stops the page), turned to z up like the description expects
        v = np.asarray(g.vertices(), dtype=float) @ collada_up_rotation(path).T
        tris = np.array(
            [[int(g.tri_indices(i)[k]) for k in range(3)] for i in range(g.num_tris)],
            dtype=np.int64,
        )
        return mg.TriangularMeshGeometry(v, tris), scale
    if suffix == ".dae":
        return mg.DaeMeshGeometry.from_file(path), scale
    return None


def collada_up_rotation(path: str) -> np.ndarray:
    """(3, 3) rotation taking a Collada file's vertices, as the mesh loader of Pinocchio
    returns them (its own axes), to z up: the ``Y_UP`` turn for a file declaring
    ``<up_axis>Y_UP</up_axis>``, the identity otherwise."""
    try:
        head = Path(path).read_text(encoding="utf-8", errors="replace")[:4000]
    except OSError:
        return np.eye(3)
    if "<up_axis>Y_UP</up_axis>" in head:
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    return np.eye(3)


def sample_indices(times: np.ndarray, fps: float) -> np.ndarray:
    """Indices of ``times`` nearest to a ``1/fps`` grid (first and last included)."""
    t = np.asarray(times, dtype=float)
    grid = np.arange(t[0], t[-1] + 0.5 / fps, 1.0 / fps)
    idx = np.unique(np.clip(np.searchsorted(t, grid), 0, len(t) - 1))
    if idx[-1] != len(t) - 1:
        idx = np.append(idx, len(t) - 1)
    return idx


def _moving_joints(model, visual_model) -> list[int]:
    return sorted({int(o.parentJoint) for o in visual_model.geometryObjects})


def robot_node_transforms(
    model, visual_model, q: np.ndarray, *, naive: bool = False
) -> dict[str, np.ndarray]:
    """World transform (4x4) of every robot node of the scene at configuration ``q``.

    With ``naive=False`` the keys are ``robot/<joint>`` (rigid joint placements); with
    ``naive=True`` they are ``robot/<geometry>`` holding ``oMg @ diag(scale)`` (the
    pinocchio ``display`` matrices).
    """
    import pinocchio as pin

    data = model.createData()
    pin.forwardKinematics(model, data, q)
    out: dict[str, np.ndarray] = {}
    if naive:
        gdata = pin.GeometryData(visual_model)
        pin.updateGeometryPlacements(model, data, visual_model, gdata)
        for i, obj in enumerate(visual_model.geometryObjects):
            s = np.diag([*np.asarray(obj.meshScale, dtype=float), 1.0])
            out[_path("robot", obj.name)] = gdata.oMg[i].homogeneous @ s
        return out
    for j in _moving_joints(model, visual_model):
        out[_path("robot", model.names[j])] = data.oMi[j].homogeneous
    return out


def _robot_objects(model, visual_model, *, naive: bool) -> tuple[list[Command], dict[str, str]]:
    """set_object/set_transform commands of the robot geometry; geometry -> node path."""
    cmds: list[Command] = []
    where: dict[str, str] = {}
    for obj in visual_model.geometryObjects:
        res = _geometry(obj)
        if res is None:
            continue
        geom, intrinsic = res
        import meshcat.geometry as mg

        color = np.asarray(obj.meshColor, dtype=float).copy()
        if color[:3].max() < 0.2:  # black parts (iCub) would show as a silhouette
            color[:3] = 0.3 + color[:3]
        mesh = mg.Mesh(geom, _material(color))
        if naive:
            path = _path("robot", obj.name)
            cmds.append(_set_object(path, mesh))
            # the cylinder turn goes into the object's own matrix in this mode
            if intrinsic is _CYLINDER_TO_THREE:
                cmds.append(_set_transform(path + "/<object>", intrinsic))
        else:
            path = _path("robot", model.names[int(obj.parentJoint)], obj.name)
            cmds.append(_set_object(path, mesh))
            cmds.append(_set_transform(path, obj.placement.homogeneous @ intrinsic))
        where[obj.name] = path
    return cmds, where


def static_robot_commands(model, visual_model, q: np.ndarray) -> list[Command]:
    """The robot drawn at ``q`` with static transforms, one node per geometry.

    Independent of the animated hierarchy: each geometry node gets
    ``oMg @ intrinsic`` directly (as pinocchio's ``display`` does). Used as the reference
    picture in tests.
    """
    import meshcat.geometry as mg
    import pinocchio as pin

    data = model.createData()
    pin.forwardKinematics(model, data, q)
    gdata = pin.GeometryData(visual_model)
    pin.updateGeometryPlacements(model, data, visual_model, gdata)
    cmds: list[Command] = []
    for i, obj in enumerate(visual_model.geometryObjects):
        res = _geometry(obj)
        if res is None:
            continue
        geom, intrinsic = res
        path = _path("robot", obj.name)
        cmds.append(_set_object(path, mg.Mesh(geom, _material(obj.meshColor))))
        cmds.append(_set_transform(path, gdata.oMg[i].homogeneous @ intrinsic))
    return cmds


def _quat_xyzw(m: np.ndarray) -> list[float]:
    import pinocchio as pin

    q = pin.Quaternion(m[:3, :3])
    q.normalize()
    return [float(q.x), float(q.y), float(q.z), float(q.w)]


def _matrix_quat_xyzw(m: np.ndarray) -> list[float]:
    """Quaternion Meshcat's Python animation stores for a (possibly scaled) matrix."""
    import meshcat.transformations as tf

    w, x, y, z = tf.quaternion_from_matrix(m)
    return [float(x), float(y), float(z), float(w)]


def _line(points: np.ndarray, rgba, linewidth: float = 2.0):
    import meshcat.geometry as mg

    pts = np.asarray(points, dtype=np.float32).T.copy()
    return mg.Line(mg.PointsGeometry(pts), _material(rgba, kind="line", linewidth=linewidth))


def _track(name: str, jstype: str, times: list[float], values: list) -> dict:
    return {
        "name": "." + name,
        "type": jstype,
        "keys": [{"time": t, "value": v} for t, v in zip(times, values, strict=False)],
    }


def _clip(path: str, tracks: list[dict], fps: float) -> dict:
    return {"path": path, "clip": {"fps": fps, "name": "default", "tracks": tracks}}


#: the top-level scene nodes a following camera shifts (the whole scene but the camera)
FOLLOW_ROOTS = ("robot", "footsteps", "support_polygon", "traces", "bodies", "Grid", "Axes")


def _followed_path(motion: Motion) -> np.ndarray:
    """(T, 2) horizontal path the camera follows: the COM, or the base."""
    if motion.com is not None:
        return np.asarray(motion.com, dtype=float)[:, :2]
    return np.asarray(motion.q, dtype=float)[:, :2]


def follow_shifts(motion: Motion, smoothing: float = 0.5) -> np.ndarray:
    """(T, 3) horizontal shifts of the scene that keep the robot in view [m].

    The followed path (COM, else base) is low-passed forwards and backwards with the time
    constant ``smoothing`` [s] (no lag, no sway); the shift is its start minus it, zero at
    the first sample.
    """
    p = _followed_path(motion)
    t = np.asarray(motion.times, dtype=float)
    sm = p.copy()
    if smoothing > 0 and len(t) > 1:
        for order in (range(1, len(t)), range(len(t) - 2, -1, -1)):
            for i in order:
                j = i - 1 if order.step == 1 else i + 1
                a = min(1.0, abs(t[i] - t[j]) / smoothing)
                sm[i] = sm[j] + a * (sm[i] - sm[j])
    out = np.zeros((len(t), 3))
    out[:, :2] = sm[0] - sm
    return out


def camera_offset(motion: Motion, options: SceneOptions | None = None) -> np.ndarray:
    """Camera position relative to its target [m]: ``options.camera_offset``, or
    ``(0.7, -1.2, 0.25)`` times the mean COM height (else base height) over 0.5 m."""
    opts = options or SceneOptions()
    if opts.camera_offset is not None:
        return np.asarray(opts.camera_offset, dtype=float)
    h = float(np.mean(motion.com[:, 2])) if motion.com is not None else float(motion.q[0, 2])
    return np.array([0.7, -1.2, 0.25]) * max(h, 0.1) / 0.5


def camera_target(motion: Motion, options: SceneOptions | None = None) -> np.ndarray:
    """The point the camera looks at [m]: ``options.camera_target``; else, with a fixed
    camera, the middle of the COM path (lowered by 20 %) or the base position half-way
    through; with a following camera the same at the first sample."""
    opts = options or SceneOptions()
    if opts.camera_target is not None:
        return np.asarray(opts.camera_target, dtype=float)
    if opts.camera_follow:
        h = motion.com[:, 2].mean() if motion.com is not None else motion.q[0, 2]
        start = _followed_path(motion)[0]
        return np.array([start[0], start[1], 0.8 * float(h)])
    if motion.com is not None:
        target = 0.5 * (motion.com.min(axis=0) + motion.com.max(axis=0))
        target[2] *= 0.8
        return target
    return np.asarray(motion.q[len(motion.q) // 2, :3], dtype=float)


def scene_commands(
    motion: Motion,
    model,
    visual_model,
    *,
    options: SceneOptions | None = None,
    naive: bool = False,
    animate: bool = True,
) -> list[Command]:
    """All commands drawing ``motion``: robot, footsteps, polygons, traces, animation.

    Parameters
    ----------
    motion : Motion
        the recording; ``motion.nq`` must equal ``model.nq``.
    model, visual_model : pinocchio.Model, pinocchio.GeometryModel
    options : SceneOptions
    naive : bool
        record the robot like ``display()`` inside animation frames (for tests only).
    animate : bool
        append the ``set_animation`` command (else the robot is posed at the first sample).

    Raises
    ------
    ProblemDefinitionError
        the motion does not match the model.
    """
    opts = options or SceneOptions()
    if motion.nq != model.nq:
        raise ProblemDefinitionError(
            f"motion q must have {model.nq} columns for model {model.name!r} "
            f"(got {motion.nq}; recorded for robot {motion.robot!r})"
        )
    import meshcat.geometry as mg

    cmds, _ = _robot_objects(model, visual_model, naive=naive)
    idx = sample_indices(motion.times, opts.fps)
    t0 = float(motion.times[0])
    key_times = [float((motion.times[i] - t0) * opts.fps) for i in idx]  # in frames
    clips: list[dict] = []
    # ----- robot
    per_node: dict[str, list[np.ndarray]] = {}
    for i in idx:
        for path, m in robot_node_transforms(model, visual_model, motion.q[i], naive=naive).items():
            per_node.setdefault(path, []).append(m)
    for path, mats in per_node.items():
        cmds.append(_set_transform(path, mats[0]))
        quat = _matrix_quat_xyzw if naive else _quat_xyzw
        clips.append(
            _clip(
                path,
                [
                    _track(
                        "position",
                        "vector3",
                        key_times,
                        [[float(x) for x in m[:3, 3]] for m in mats],
                    ),
                    _track("quaternion", "quaternion", key_times, [quat(m) for m in mats]),
                ],
                opts.fps,
            )
        )
    # ----- footsteps
    if opts.footsteps and motion.footsteps is not None:
        length, width = motion.foot_size or (0.2, 0.1)
        cx, cy = motion.foot_center
        sides = motion.footstep_sides
        for k, (x, y, yaw) in enumerate(motion.footsteps):
            left = sides is None or sides[k] > 0
            rgba = (0.2, 0.45, 0.95, 0.55) if left else (0.95, 0.35, 0.25, 0.55)
            path = _path("footsteps", f"step_{k:03d}")
            cmds.append(_set_object(path, mg.Mesh(mg.Box([length, width, 0.004]), _material(rgba))))
            c, s = np.cos(yaw), np.sin(yaw)
            m = np.eye(4)
            m[:2, :2] = [[c, -s], [s, c]]
            m[:3, 3] = [x + c * cx - s * cy, y + s * cx + c * cy, 0.002]
            cmds.append(_set_transform(path, m))
    # ----- support polygons: each one visible during its interval
    if opts.support_polygons and motion.support_polygons:
        for k, poly in enumerate(motion.support_polygons):
            v = np.asarray(poly.vertices, dtype=float)
            pts = np.column_stack([np.vstack([v, v[:1]]), np.full(len(v) + 1, 0.006)])
            path = _path("support_polygon", f"poly_{k:03d}")
            cmds.append(_set_object(path, _line(pts, (0.1, 0.75, 0.3, 1.0), 3.0)))
            first = poly.t_start <= t0 < poly.t_end
            cmds.append(_set_property(path, "visible", bool(first)))
            ts = sorted(
                {
                    0.0,
                    max(0.0, (poly.t_start - t0) * opts.fps),
                    max(0.0, (poly.t_end - t0) * opts.fps),
                }
            )
            vals = [bool(poly.t_start <= t0 + t / opts.fps < poly.t_end) for t in ts]
            clips.append(_clip(path, [_track("visible", "boolean", ts, vals)], opts.fps))
    # ----- COM and ZMP traces with moving markers
    traces = []
    if opts.com and motion.com is not None:
        traces.append(("com", motion.com, (0.85, 0.1, 0.6, 1.0), 0.018))
        ground = np.column_stack([motion.com[:, :2], np.full(len(motion.com), 0.004)])
        traces.append(("com_ground", ground, (0.85, 0.1, 0.6, 0.6), 0.0))
    if opts.zmp and motion.zmp is not None:
        zmp3 = np.column_stack([motion.zmp, np.full(len(motion.zmp), 0.008)])
        traces.append(("zmp", zmp3, (0.95, 0.8, 0.05, 1.0), 0.014))
    for name, pts, rgba, radius in traces:
        cmds.append(_set_object(_path("traces", name, "path"), _line(pts, rgba)))
        if radius > 0:
            mpath = _path("traces", name, "marker")
            cmds.append(_set_object(mpath, mg.Mesh(mg.Sphere(radius), _material(rgba))))
            m = np.eye(4)
            m[:3, 3] = pts[idx[0]]
            cmds.append(_set_transform(mpath, m))
            clips.append(
                _clip(
                    mpath,
                    [
                        _track(
                            "position",
                            "vector3",
                            key_times,
                            [[float(x) for x in pts[i]] for i in idx],
                        )
                    ],
                    opts.fps,
                )
            )
    # ----- extra bodies (NaN = not there)
    if opts.bodies:
        for b in motion.bodies:
            path = _path("bodies", b.name)
            rgba = (*b.color, 1.0)
            cmds.append(_set_object(path, mg.Mesh(mg.Sphere(b.radius), _material(rgba))))
            pos = np.asarray(b.positions, dtype=float)
            ok = np.all(np.isfinite(pos), axis=1)
            if ok.any():
                filled = pos.copy()
                last = pos[np.argmax(ok)]
                for i in range(len(filled)):
                    if ok[i]:
                        last = pos[i]
                    filled[i] = last
                good = filled[ok]
                cmds.append(_set_object(path + "_trace", _line(good, rgba, 1.5)))
                m = np.eye(4)
                m[:3, 3] = filled[idx[0]]
                cmds.append(_set_transform(path, m))
                cmds.append(_set_property(path, "visible", bool(ok[idx[0]])))
                clips.append(
                    _clip(
                        path,
                        [
                            _track(
                                "position",
                                "vector3",
                                key_times,
                                [[float(x) for x in filled[i]] for i in idx],
                            ),
                            _track("visible", "boolean", key_times, [bool(ok[i]) for i in idx]),
                        ],
                        opts.fps,
                    )
                )
    # ----- following camera: the scene shifts by the smoothed path
    if opts.camera_follow:
        shifts = follow_shifts(motion, opts.follow_smoothing)
        for root in FOLLOW_ROOTS:
            values = [[float(x) for x in shifts[i]] for i in idx]
            clips.append(
                _clip(_path(root), [_track("position", "vector3", key_times, values)], opts.fps)
            )
    # ----- camera
    target = camera_target(motion, opts)
    m = np.eye(4)
    m[:3, 3] = target
    cmds.append(_set_transform("/Cameras/default", m))
    ox, oy, oz = camera_offset(motion, opts)
    # the camera node is rotated (y up): world offset (x, y, z) is (x, z, -y) there
    cmds.append(
        _set_property(
            "/Cameras/default/rotated/<object>", "position", [float(ox), float(oz), float(-oy)]
        )
    )
    if animate:
        cmds.append(
            {
                "type": "set_animation",
                "path": "",
                "animations": clips,
                "options": {
                    "play": bool(opts.autoplay),
                    "repetitions": 1_000_000 if opts.loop else 1,
                },
            }
        )
    return cmds
