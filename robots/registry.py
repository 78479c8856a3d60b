"""Robot registry: ``load(name)`` gives a Pinocchio model and what walking needs of it.

Robots:

``coman``
    our own description (:mod:`robust_mpc.robots.coman`), built from its parameter table.
``talos``, ``talos_full``, ``icub``, ``g1``
    descriptions shipped by the ``example-robot-data`` package, found through its installed
    files (``importlib.metadata``), no network. ``talos_full`` is the full TALOS v2 model
    whose left-arm meshes are mirrored (scale ``1 -1 1``), the test case of the HTML
    replay.

Every robot comes with a free-flyer base, the names of its sole frames and torso frame, a
nominal standing posture with both soles on the ground (z = 0) and the size of its feet.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robust_mpc.exceptions import ProblemDefinitionError, RobotDescriptionError

__all__ = ["Robot", "load", "available", "example_robot_data_dir", "measure_footprint", "load_urdf"]


@dataclass(frozen=True, eq=False)
class Robot:
    """A loaded robot.

    Attributes
    ----------
    name : str
        registry name.
    model : pinocchio.Model
        kinematic/dynamic model; joint 1 is the free flyer (nq = nv + 1 for it).
    visual_model, collision_model : pinocchio.GeometryModel
        geometry for the viewer and for collisions.
    left_sole, right_sole : str
        sole frame names (frame origin on the sole surface, z up when standing).
    torso : str
        torso frame name (kept upright by the IK).
    q_nominal : numpy.ndarray
        standing posture (nq,), soles on z = 0, midpoint of the soles at x = y = 0
        (read-only).
    foot_length, foot_width : float
        sole rectangle [m].
    foot_center : tuple of 2 float
        centre of the sole rectangle in the sole frame (x, y) [m].
    source : str
        where the description comes from (a file path, or ``"robust_mpc.robots.coman"``).
    package_dirs : tuple of str
        folders the mesh ``package://`` URIs resolve against.
    info : dict
        extra facts (e.g. ``com_height`` and ``knee`` of the COMAN half sitting).
    """

    name: str
    model: Any
    visual_model: Any
    collision_model: Any
    left_sole: str
    right_sole: str
    torso: str
    q_nominal: np.ndarray
    foot_length: float
    foot_width: float
    foot_center: tuple[float, float] = (0.0, 0.0)
    source: str = ""
    package_dirs: tuple[str, ...] = ()
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def sole_frames(self) -> tuple[str, str]:
        """``(left_sole, right_sole)``."""
        return (self.left_sole, self.right_sole)

    @property
    def mass(self) -> float:
        """Total mass [kg]."""
        import pinocchio as pin

        return float(pin.computeTotalMass(self.model))

    def foot_corners(self) -> np.ndarray:
        """Corners (4, 2) of the sole rectangle in the sole frame [m], counter-clockwise."""
        cx, cy = self.foot_center
        a, b = 0.5 * self.foot_length, 0.5 * self.foot_width
        return np.array([[cx - a, cy - b], [cx + a, cy - b], [cx + a, cy + b], [cx - a, cy + b]])


@dataclass(frozen=True)
class _ErdEntry:
    """How to load one example-robot-data robot."""

    urdf: str  # path under share/example-robot-data/robots
    left_sole: str
    right_sole: str
    torso: str
    foot_length: float
    foot_width: float
    foot_center: tuple[float, float]
    srdf: str | None = None
    posture: str | None = None
    # (name, parent frame, xyz) frames to add when the URDF has no sole frame
    extra_frames: tuple[tuple[str, str, tuple[float, float, float]], ...] = ()
    # joint name -> value [rad] for robots without a reference posture
    joint_values: tuple[tuple[str, float], ...] = ()


# Foot rectangles measured from the collision geometry of each foot in its sole frame
# (see measure_footprint and tests/test_registry.py).
_ERD: dict[str, _ErdEntry] = {
    "talos": _ErdEntry(
        "talos_data/robots/talos_reduced.urdf",
        "left_sole_link",
        "right_sole_link",
        "torso_2_link",
        0.213,
        0.134,
        (-0.0065, 0.0),
        srdf="talos_data/srdf/talos.srdf",
        posture="half_sitting",
    ),
    "talos_full": _ErdEntry(
        "talos_data/robots/talos_full_v2.urdf",
        "left_sole_link",
        "right_sole_link",
        "torso_2_link",
        0.213,
        0.134,
        (-0.0065, 0.0),
        srdf="talos_data/srdf/talos.srdf",
        posture="half_sitting",
    ),
    # the iCub foot collision mesh is a Collada file declaring Y_UP: turned z up, it is
    # 0.157 m long along the sole frame's x axis and 0.061 m wide, 4.9 cm ahead of it
    "icub": _ErdEntry(
        "icub_description/robots/icub_reduced.urdf",
        "l_sole",
        "r_sole",
        "chest",
        0.157,
        0.061,
        (0.049, 0.0),
        srdf="icub_description/srdf/icub.srdf",
        posture="half_sitting",
    ),
    # G1 has no sole frame: its feet touch the ground through four spheres (radius 5 mm)
    # 35 mm below the ankle roll axis; the sole frames are added there
    "g1": _ErdEntry(
        "g1_description/urdf/g1_29dof_rev_1_0.urdf",
        "left_sole",
        "right_sole",
        "torso_link",
        0.18,
        0.07,
        (0.035, 0.0),
        extra_frames=(
            ("left_sole", "left_ankle_roll_link", (0.0, 0.0, -0.035)),
            ("right_sole", "right_ankle_roll_link", (0.0, 0.0, -0.035)),
        ),
        joint_values=tuple(
            (f"{s}_{j}_joint", v)
            for s in ("left", "right")
            for j, v in (("hip_pitch", -0.3), ("knee", 0.6), ("ankle_pitch", -0.3))
        ),
    ),
}

_NAMES = ("coman", *_ERD)


def available() -> tuple[str, ...]:
    """Names :func:`load` accepts."""
    return _NAMES


def example_robot_data_dir() -> Path:
    """The installed ``share`` folder of example-robot-data (holds ``example-robot-data/``).

    Raises
    ------
    RobotDescriptionError
        the package is not installed or its files are missing.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as err:
        raise RobotDescriptionError(
            "example-robot-data is not installed: pip install 'robust-mpc[walking]' "
            "(or pip install example-robot-data)"
        ) from err
    for f in dist.files or ():
        parts = Path(str(f)).parts
        if "example-robot-data" in parts and "robots" in parts:
            k = parts.index("example-robot-data")
            share = Path(str(dist.locate_file(Path(*parts[:k]))))
            if (share / "example-robot-data" / "robots").is_dir():
                return share
    raise RobotDescriptionError(
        "example-robot-data is installed but its robots folder was not found among its files"
    )


def _place_on_ground(model, q: np.ndarray, left: str, right: str) -> np.ndarray:
    """Translate the base so that the soles' mean height is 0 and their midpoint at x=y=0."""
    import pinocchio as pin

    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    mid = 0.5 * (
        data.oMf[model.getFrameId(left)].translation + data.oMf[model.getFrameId(right)].translation
    )
    q = q.copy()
    q[0:3] -= mid
    return q


def load_urdf(path: str | Path, *, package_dirs: tuple[str, ...] = ()):
    """Pinocchio models (free flyer) from a URDF file, with clear errors.

    Returns
    -------
    tuple
        ``(model, visual_model, collision_model)``.

    Raises
    ------
    RobotDescriptionError
        the file does not exist, cannot be read, or is not a valid URDF.
    """
    import pinocchio as pin

    path = Path(path)
    if not path.is_file():
        raise RobotDescriptionError(f"URDF file must exist and be readable (got {str(path)!r})")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise RobotDescriptionError(f"URDF file {str(path)!r} cannot be read: {err}") from err
    if "<robot" not in text:
        raise RobotDescriptionError(
            f"URDF file {str(path)!r} must contain a <robot> element (it does not)"
        )
    try:
        model, collision, visual = pin.buildModelsFromUrdf(
            str(path), list(package_dirs), pin.JointModelFreeFlyer()
        )
    except (RuntimeError, ValueError) as err:
        raise RobotDescriptionError(f"URDF file {str(path)!r} is not valid: {err}") from err
    return model, visual, collision


def _load_erd(name: str) -> Robot:
    import pinocchio as pin

    entry = _ERD[name]
    share = example_robot_data_dir()
    root = share / "example-robot-data" / "robots"
    model, visual, collision = load_urdf(root / entry.urdf, package_dirs=(str(share),))
    for frame_name, parent, xyz in entry.extra_frames:
        pid = model.getFrameId(parent)
        pf = model.frames[pid]
        placement = pf.placement * pin.SE3(np.eye(3), np.asarray(xyz, dtype=float))
        model.addFrame(
            pin.Frame(frame_name, pf.parentJoint, pid, placement, pin.FrameType.OP_FRAME)
        )
    for frame_name in (entry.left_sole, entry.right_sole, entry.torso):
        if not model.existFrame(frame_name):
            raise RobotDescriptionError(
                f"{name}: frame {frame_name!r} is missing from {entry.urdf}"
            )
    q = pin.neutral(model)
    if entry.srdf is not None:
        pin.loadReferenceConfigurations(model, str(root / entry.srdf), False)
        q = np.array(model.referenceConfigurations[entry.posture])
    for joint, value in entry.joint_values:
        q[model.joints[model.getJointId(joint)].idx_q] = value
    q = _place_on_ground(model, q, entry.left_sole, entry.right_sole)
    q.setflags(write=False)
    model.name = name
    return Robot(
        name=name,
        model=model,
        visual_model=visual,
        collision_model=collision,
        left_sole=entry.left_sole,
        right_sole=entry.right_sole,
        torso=entry.torso,
        q_nominal=q,
        foot_length=entry.foot_length,
        foot_width=entry.foot_width,
        foot_center=entry.foot_center,
        source=str(root / entry.urdf),
        package_dirs=(str(share),),
    )


def _load_coman(*, params=None, com_height: float = 0.50, collision: str = "all") -> Robot:
    from .coman import COMAN, build_models, half_sitting

    params = COMAN if params is None else params
    model, visual, coll = build_models(params, collision=collision)
    hs = half_sitting(model, com_height, params=params)
    length, x_min = params.sole_length, params.sole_x_min
    return Robot(
        name="coman",
        model=model,
        visual_model=visual,
        collision_model=coll,
        left_sole=params.left_sole,
        right_sole=params.right_sole,
        torso=params.torso_frame,
        q_nominal=hs.q,
        foot_length=length,
        foot_width=params.sole_width,
        foot_center=(x_min + 0.5 * length, 0.0),
        source="robust_mpc.robots.coman",
        info={"com_height": hs.com_height, "knee": hs.knee, "params": params},
    )


def load(name: str, **options: Any) -> Robot:
    """Load a robot of the registry.

    Parameters
    ----------
    name : str
        one of :func:`available` (case-insensitive).
    **options
        for ``coman`` only: ``params`` (a :class:`~robust_mpc.robots.coman.ComanParameters`,
        e.g. a mass variant), ``com_height`` of the nominal half sitting above the sole [m]
        (default 0.50, i.e. 0.41 m above the ankle axes: the paper's zc), ``collision``
        (``"all"``, ``"feet"``, ``"none"``).

    Raises
    ------
    RobotDescriptionError
        unknown name, or the description files cannot be found or read.
    ProblemDefinitionError
        bad options (unknown option, unreachable ``com_height``).
    """
    key = str(name).strip().lower()
    if key not in _NAMES:
        raise RobotDescriptionError(f"robot name must be one of {list(_NAMES)} (got {name!r})")
    if key == "coman":
        unknown = set(options) - {"params", "com_height", "collision"}
        if unknown:
            raise ProblemDefinitionError(
                f"options of 'coman' are params, com_height, collision (got {sorted(unknown)})"
            )
        return _load_coman(**options)
    if options:
        raise ProblemDefinitionError(f"robot {key!r} takes no options (got {sorted(options)})")
    return _load_erd(key)


def measure_footprint(robot: Robot, side: str = "left") -> tuple[np.ndarray, np.ndarray]:
    """Extent of the foot's collision geometry near the ground, in the sole frame.

    Takes the collision geometry attached to the same joint as the sole frame, at the
    nominal posture, keeps the points less than 1 cm above the lowest one and returns their
    bounding box ``(xy_min, xy_max)`` [m]. Mesh vertices are used as loaded, turned z up for
    a Collada file that declares ``Y_UP`` (:func:`robust_mpc.viz.scene.collada_up_rotation`:
    the mesh loader keeps the file's axes, the description expects z up; iCub's feet);
    spheres and boxes by their bounding corners.
    """
    import pinocchio as pin

    from robust_mpc.viz.scene import collada_up_rotation

    model, geom = robot.model, robot.collision_model
    sole = robot.left_sole if side == "left" else robot.right_sole
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.q_nominal)
    gdata = pin.GeometryData(geom)
    pin.updateGeometryPlacements(model, data, geom, gdata)
    fid = model.getFrameId(sole)
    joint = model.frames[fid].parentJoint
    s_inv = data.oMf[fid].inverse()
    points = []
    for i, obj in enumerate(geom.geometryObjects):
        if obj.parentJoint != joint:
            continue
        g = obj.geometry
        if hasattr(g, "vertices"):
            turn = collada_up_rotation(str(getattr(obj, "meshPath", "") or ""))
            v = (np.asarray(g.vertices()) @ turn.T) * obj.meshScale
        elif hasattr(g, "radius"):
            r = g.radius
            v = r * np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
        elif hasattr(g, "halfSide"):
            h = np.asarray(g.halfSide)
            v = h * np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
        else:
            continue
        m = s_inv * gdata.oMg[i]
        points.append(v @ m.rotation.T + m.translation)
    if not points:
        raise RobotDescriptionError(f"{robot.name}: no collision geometry on the {side} foot")
    p = np.vstack(points)
    low = p[p[:, 2] < p[:, 2].min() + 0.01]
    return low[:, :2].min(axis=0), low[:, :2].max(axis=0)
