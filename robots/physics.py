"""MuJoCo models of the registry's robots: a URDF without meshes, collision boxes, servos.

:func:`physics_model` turns a loaded :class:`~.registry.Robot` into a
:class:`robust_mpc.physics.model.PhysicsModel` with the numbers of its
:class:`~.profiles.WalkProfile`:

* COMAN: our own URDF (primitive collision shapes, a floating joint).
* The example-robot-data robots (TALOS, G1): their URDF with the ``<visual>`` and
  ``<collision>`` elements removed (MuJoCo then loads no mesh file), a free joint on the
  base, and collision boxes: one sole box per foot (the sole rectangle measured by
  :func:`~.registry.measure_footprint`, ``sole_thickness`` high, its bottom face on the
  sole frame) and, on every other link with collision geometry, the bounding box of that
  geometry in the link frame (for the fall test: a box touching the floor is a fall). The
  foot links themselves keep only their sole box. A sole frame the URDF has as an
  operational frame only (G1) becomes a massless body fixed to its parent.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

import numpy as np

from robust_mpc.exceptions import RobotDescriptionError

from .profiles import WalkProfile, profile

__all__ = ["physics_model", "physics_urdf", "link_boxes", "sole_boxes"]


def physics_urdf(path: str) -> str:
    """The URDF text of ``path`` without ``<visual>`` and ``<collision>`` elements."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as err:
        raise RobotDescriptionError(f"URDF file {path!r} cannot be parsed: {err}") from err
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for tag in ("gazebo", "transmission"):
        for el in root.findall(tag):
            root.remove(el)
    return ET.tostring(root, encoding="unicode")


def _link_of(model, frame_id: int) -> str:
    """The name of the body frame (URDF link) a frame hangs from."""
    import pinocchio as pin

    f = model.frames[frame_id]
    while f.type not in (pin.FrameType.BODY,) and f.parentFrame != frame_id:
        frame_id = f.parentFrame
        f = model.frames[frame_id]
    return str(f.name)


def _vertices(obj) -> np.ndarray | None:
    g = obj.geometry
    corners = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
    if hasattr(g, "vertices"):
        return np.asarray(g.vertices()) * obj.meshScale
    if hasattr(g, "halfSide"):
        return corners * np.asarray(g.halfSide)
    if hasattr(g, "radius") and hasattr(g, "halfLength"):
        return corners * np.array([g.radius, g.radius, g.radius + g.halfLength])
    if hasattr(g, "radius"):
        return corners * g.radius
    return None


def link_boxes(robot, *, skip: tuple[str, ...] = (), clearance: float = 0.06) -> list[Any]:
    """A :class:`~robust_mpc.physics.model.BoxGeom` per link with collision geometry: the
    bounding box of its geometry in the link frame.

    Links in ``skip`` are left out, and so are the links whose box comes closer to the
    floor than ``clearance`` [m] in the nominal posture (the shins and ankles: a bounding
    box is larger than the link, and a sole tilted by a few degrees would put it on the
    floor, a false fall and a false contact; a fall on the knees is caught by the pelvis
    height and tilt).
    """
    import pinocchio as pin

    from robust_mpc.physics.model import BoxGeom

    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.q_nominal)
    points: dict[str, list[np.ndarray]] = {}
    for obj in robot.collision_model.geometryObjects:
        v = _vertices(obj)
        if v is None:
            continue
        link = str(model.frames[obj.parentFrame].name)
        if link in skip:
            continue
        # geometry placement is relative to the joint; the link frame too
        m = model.frames[obj.parentFrame].placement.inverse() * obj.placement
        points.setdefault(link, []).append(v @ m.rotation.T + m.translation)
    out = []
    for link, pts in points.items():
        p = np.vstack(pts)
        lo, hi = p.min(axis=0), p.max(axis=0)
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        world = data.oMf[model.getFrameId(link)]
        if float((corners @ world.rotation.T + world.translation)[:, 2].min()) < clearance:
            continue
        half = np.maximum(0.5 * (hi - lo), 0.005)
        out.append(BoxGeom(link, tuple(half), tuple(0.5 * (lo + hi)), name=f"{link}_box"))
    return out


def sole_boxes(robot, thickness: float) -> list[Any]:
    """The two sole boxes (bodies: the sole frames), bottom face on the sole plane."""
    from robust_mpc.physics.model import BoxGeom

    cx, cy = robot.foot_center
    half = (0.5 * robot.foot_length, 0.5 * robot.foot_width, 0.5 * thickness)
    return [
        BoxGeom(sole, half, (cx, cy, 0.5 * thickness), name=f"{sole}_box")
        for sole in robot.sole_frames
    ]


def _fixed_sole_bodies(robot) -> list[Any]:
    """Sole frames that are operational frames (not URDF links) as massless bodies."""
    import pinocchio as pin

    from robust_mpc.physics.model import FixedBody

    model = robot.model
    out = []
    for sole in robot.sole_frames:
        f = model.frames[model.getFrameId(sole)]
        if f.type == pin.FrameType.BODY:
            continue
        parent = model.frames[f.parentFrame]
        rel = parent.placement.inverse() * f.placement
        if not np.allclose(rel.rotation, np.eye(3)):
            raise RobotDescriptionError(f"{robot.name}: sole frame {sole!r} must not be rotated")
        out.append(FixedBody(sole, str(parent.name), tuple(rel.translation)))
    return out


def physics_model(
    robot,
    *,
    timestep: float = 0.001,
    projectile: Any = None,
    walk_profile: WalkProfile | None = None,
    terrain: Any = None,
    friction: float | None = None,
    mass_scale: float = 1.0,
):
    """The MuJoCo :class:`~robust_mpc.physics.model.PhysicsModel` of a registry robot.

    Parameters
    ----------
    robot : Robot
        from :func:`~.registry.load`.
    timestep : float
        physics step [s].
    projectile : ProjectileSpec or None
        the push object.
    walk_profile : WalkProfile or None
        servo gains and bodies (default: :func:`~.profiles.profile` of the robot).
    terrain : :class:`~robust_mpc.physics.terrain.Terrain` or None
        the ground (None: the flat floor).
    friction : float or None
        sliding friction coefficient of the floor and the soles (None: the profile's).
    mass_scale : float
        factor of every link mass and inertia of the simulated robot.

    Raises
    ------
    RobotDescriptionError
        the robot has no physics profile (see :func:`~.profiles.profile`).
    """
    import dataclasses

    from robust_mpc.physics.model import build_model

    prof = walk_profile or profile(robot.name)
    contact = prof.contact
    if friction is not None:
        contact = dataclasses.replace(contact, friction=(float(friction), *contact.friction[1:]))
    extra = {"terrain": terrain, "mass_scale": mass_scale}
    if robot.name == "coman":
        from .coman import build_urdf

        params = robot.info["params"]
        return build_model(
            build_urdf(params, collision="all", floating_base=True),
            base_body=prof.base_body,
            foot_bodies=prof.foot_bodies,
            timestep=timestep,
            servos=prof.servos,
            contact=contact,
            projectile=projectile,
            **extra,
        )
    model = robot.model
    foot_links = tuple(
        _link_of(model, model.frames[model.getFrameId(s)].parentFrame) for s in robot.sole_frames
    )
    return build_model(
        physics_urdf(robot.source),
        base_body=prof.base_body,
        foot_bodies=robot.sole_frames,
        timestep=timestep,
        servos=prof.servos,
        contact=contact,
        projectile=projectile,
        free_joint=True,
        **extra,
        fixed_bodies=_fixed_sole_bodies(robot),
        boxes=[*sole_boxes(robot, prof.sole_thickness), *link_boxes(robot, skip=foot_links)],
    )


def _bent(robot, prof: WalkProfile, knee: float) -> np.ndarray:
    """The nominal posture with the knees at ``knee`` [rad]; hips and ankles pitch by half
    the change each (thighs and shins keep their angles with the vertical equal), soles on
    the ground."""
    from .registry import _place_on_ground

    model = robot.model
    q = np.array(robot.q_nominal)
    for hip, kn, ank in prof.leg_joints:
        iq = [model.joints[model.getJointId(n)].idx_q for n in (hip, kn, ank)]
        delta = knee - q[iq[1]]
        q[iq[0]] -= 0.5 * delta
        q[iq[1]] = knee
        q[iq[2]] -= 0.5 * delta
    return _place_on_ground(model, q, robot.left_sole, robot.right_sole)


def walking_robot(name: str, *, com_height: float):
    """The registry robot standing with its COM ``com_height`` [m] above the soles.

    COMAN is loaded at that height (:func:`~.coman.half_sitting`); another robot's knees
    (its profile's ``leg_joints``) are bent from its nominal posture until the COM is at
    that height. The knee bend is in ``robot.info["knee"]`` [rad].

    Raises
    ------
    RobotDescriptionError
        the robot has no physics profile.
    ProblemDefinitionError
        the height is not reachable between the straightest and the most bent knees.
    """
    import dataclasses

    import pinocchio as pin
    from scipy.optimize import brentq

    from robust_mpc.exceptions import ProblemDefinitionError

    from .registry import load

    prof = profile(name)
    if prof.name == "coman":
        return load("coman", com_height=com_height)
    robot = load(prof.name)
    model, data = robot.model, robot.model.createData()
    knee_id = model.getJointId(prof.leg_joints[0][1])
    iq = model.joints[knee_id].idx_q
    lo, hi = (
        max(0.05, float(model.lowerPositionLimit[iq])),
        0.8 * float(model.upperPositionLimit[iq]),
    )

    def height(knee: float) -> float:
        return float(pin.centerOfMass(model, data, _bent(robot, prof, knee))[2]) - com_height

    if not (height(hi) <= 0.0 <= height(lo)):
        raise ProblemDefinitionError(
            f"plant.com_height must be within [{height(hi) + com_height:.3f}, "
            f"{height(lo) + com_height:.3f}] m for {prof.name} (knee bend {lo:.2f} to "
            f"{hi:.2f} rad) (got {com_height!r})"
        )
    knee = float(brentq(height, lo, hi, xtol=1e-9))
    q = _bent(robot, prof, knee)
    q.setflags(write=False)
    info = {**robot.info, "knee": knee, "com_height": height(knee) + com_height}
    return dataclasses.replace(robot, q_nominal=q, info=info)
