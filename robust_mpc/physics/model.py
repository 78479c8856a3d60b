"""A MuJoCo model from a URDF text: floor, contacts, joint servos and a push projectile.

The robot's numbers come from its URDF only (masses, inertias, joint axes and limits,
collision shapes). :func:`build_model` parses it with :class:`mujoco.MjSpec` (MuJoCo compiles
URDF) and adds, in code:

* a ground plane (``floor``) with the friction and contact softness of
  :class:`ContactParameters`;
* contact filtering: robot geoms collide with the floor and with the projectile, never with
  each other (``contype``/``conaffinity`` bits), so that "a geom other than a sole touches
  the floor" is a clean fall criterion;
* per actuated joint a position servo and a velocity servo (together the PD law
  ``tau = kp (q* - q) + kd (qd* - qd)``, evaluated at every physics step), torque-limited to
  the URDF effort limit, plus joint armature (reflected rotor inertia) and viscous damping
  from :class:`ServoGains`;
* optionally a free sphere (:class:`ProjectileSpec`), the push object, parked away from the
  robot until it is launched.

Nothing here knows a particular robot: the caller names the base body and the foot bodies.
The URDF must have a floating joint to a ``world`` link (otherwise MuJoCo welds its root to
the world).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError
from .terrain import Terrain

__all__ = [
    "BoxGeom",
    "ContactParameters",
    "FixedBody",
    "ServoGains",
    "ProjectileSpec",
    "PhysicsModel",
    "build_model",
    "PARK_POSITION",
]

#: where the projectile rests before it is launched (world frame) [m]
PARK_POSITION = (-3.0, 3.0)

_ROBOT_CONTYPE = 2
_ROBOT_CONAFFINITY = 1
_WORLD_CONTYPE = 1
_WORLD_CONAFFINITY = 3


@dataclass(frozen=True)
class ContactParameters:
    """Floor contact model (MuJoCo soft contacts).

    Parameters
    ----------
    friction : (sliding, torsional, rolling)
        friction coefficients of the floor and the soles (MuJoCo takes the maximum of the
        two geoms). Sliding 1.0: rubber soles on a dry floor.
    solref : (timeconst [s], damping ratio)
        contact spring-damper; ``timeconst`` >= 2 physics steps.
    solimp : (dmin, dmax, width [m], midpoint, power)
        impedance profile (MuJoCo's default).
    condim : int
        3 (sliding friction) or 4 (plus torsional friction about the normal).
    cone : {"pyramidal", "elliptic"}
    """

    friction: tuple[float, float, float] = (1.0, 0.02, 0.0001)
    solref: tuple[float, float] = (0.005, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    condim: int = 4
    cone: str = "elliptic"

    def __post_init__(self) -> None:
        if not self.friction[0] > 0:
            raise ProblemDefinitionError(f"friction[0] must be > 0 (got {self.friction[0]!r})")
        if self.condim not in (1, 3, 4, 6):
            raise ProblemDefinitionError(f"condim must be 1, 3, 4 or 6 (got {self.condim!r})")
        if self.cone not in ("pyramidal", "elliptic"):
            raise ProblemDefinitionError(
                f"cone must be 'pyramidal' or 'elliptic' (got {self.cone!r})"
            )


@dataclass(frozen=True)
class ServoGains:
    """Joint PD servos and joint dynamics.

    ``tau = kp (q* - q) + kd (qd* - qd)``, clipped to ``+/- effort`` (URDF effort limit
    unless ``effort`` is given).

    Parameters
    ----------
    kp : float, position gain [N m/rad] for joints not in ``overrides``
    kd : float, velocity gain [N m s/rad]
    armature : float, reflected rotor inertia added to every joint [kg m^2]
    damping : float or None, joint viscous damping [N m s/rad]; None keeps the URDF value
    effort : float or None, torque limit [N m]; None keeps the URDF effort limit
    overrides : mapping joint-name prefix -> (kp, kd)
        e.g. ``{"R": ...}``; the longest matching prefix wins.
    """

    kp: float = 600.0
    kd: float = 6.0
    armature: float = 0.05
    damping: float | None = 0.5
    effort: float | None = None
    overrides: Mapping[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "armature"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ProblemDefinitionError(f"ServoGains.{name} must be >= 0 (got {val!r})")

    def gains_for(self, joint: str) -> tuple[float, float]:
        """``(kp, kd)`` of one joint."""
        best, out = -1, (self.kp, self.kd)
        for prefix, pair in self.overrides.items():
            if joint.startswith(prefix) and len(prefix) > best:
                best, out = len(prefix), (float(pair[0]), float(pair[1]))
        return out


@dataclass(frozen=True)
class ProjectileSpec:
    """The push object: a free solid sphere.

    Parameters
    ----------
    mass : float [kg] (paper: 0.5)
    radius : float [m]
    friction : float, sliding friction against the robot
    solref : contact spring-damper of its contacts (a stiff, slightly bouncy ball)
    """

    mass: float = 0.5
    radius: float = 0.045
    friction: float = 0.5
    solref: tuple[float, float] = (0.004, 0.5)

    def __post_init__(self) -> None:
        if not self.mass > 0 or not self.radius > 0:
            raise ProblemDefinitionError(
                f"projectile mass and radius must be > 0 (got {self.mass!r}, {self.radius!r})"
            )


@dataclass(frozen=True)
class BoxGeom:
    """A collision box added to a body of the model (e.g. a sole).

    Parameters
    ----------
    body : str, the body it is fixed to
    half_size : (3,) half sides [m]
    pos : (3,) centre in the body frame [m]
    quat : (4,) orientation in the body frame (w, x, y, z)
    name : str, geom name ("" : unnamed)
    """

    body: str
    half_size: tuple[float, float, float]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    name: str = ""

    def __post_init__(self) -> None:
        if len(self.half_size) != 3 or not all(math.isfinite(h) and h > 0 for h in self.half_size):
            raise ProblemDefinitionError(
                f"BoxGeom.half_size must be 3 positive numbers [m] (got {self.half_size!r})"
            )


@dataclass(frozen=True)
class FixedBody:
    """A massless body rigidly fixed to ``parent`` at ``pos`` [m] (parent frame), e.g. a
    sole frame the description has as an operational frame only."""

    name: str
    parent: str
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True, eq=False)
class PhysicsModel:
    """A compiled MuJoCo model and the indices the simulator needs.

    Attributes
    ----------
    model : mujoco.MjModel
    joint_names : tuple of str, actuated joints in MuJoCo order
    qpos_adr, dof_adr : (n,) int arrays, their addresses in ``qpos`` and ``qvel``
    position_actuators, velocity_actuators : (n,) int arrays, actuator ids per joint
    kp, kd : (n,) arrays of the servo gains
    base_body : int, body id of the floating base
    base_qpos_adr : int, address of the base free joint in ``qpos`` (7: x y z qw qx qy qz)
    robot_bodies : (m,) int array, bodies of the robot (subtree of the base)
    foot_bodies : tuple of int
    foot_geoms : frozenset of int, collision geoms of the feet
    robot_geoms : frozenset of int, all collision geoms of the robot
    floor_geom : int
    ground_geoms : frozenset of int, the geoms of the ground (the floor and the terrain's)
    terrain : Terrain, the ground's shape; ``mass_scale`` the factor of the robot's masses
    projectile_body : int or None, its qpos / qvel addresses ``projectile_qpos_adr``,
        ``projectile_dof_adr``
    contact, servos, projectile : the specifications used
    xml : str, the compiled model as MJCF (for inspection)
    """

    model: Any
    joint_names: tuple[str, ...]
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    position_actuators: np.ndarray
    velocity_actuators: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    base_body: int
    base_qpos_adr: int
    base_dof_adr: int
    robot_bodies: np.ndarray
    foot_bodies: tuple[int, ...]
    foot_geoms: frozenset[int]
    robot_geoms: frozenset[int]
    floor_geom: int
    projectile_body: int | None
    projectile_qpos_adr: int | None
    projectile_dof_adr: int | None
    contact: ContactParameters
    servos: ServoGains
    projectile: ProjectileSpec | None
    xml: str = ""
    ground_geoms: frozenset[int] = frozenset()
    terrain: Terrain = field(default_factory=Terrain)
    mass_scale: float = 1.0

    @property
    def timestep(self) -> float:
        """Physics step [s]."""
        return float(self.model.opt.timestep)

    @property
    def robot_mass(self) -> float:
        """Mass of the robot (without the projectile) [kg]."""
        return float(np.sum(self.model.body_mass[self.robot_bodies]))

    def joint_index(self, names: Sequence[str]) -> np.ndarray:
        """Positions of ``names`` in :attr:`joint_names` (raises on an unknown name)."""
        lookup = {n: i for i, n in enumerate(self.joint_names)}
        try:
            return np.array([lookup[n] for n in names], dtype=int)
        except KeyError as err:
            raise ProblemDefinitionError(
                f"joint {err.args[0]!r} is not an actuated joint of the "
                f"physics model ({list(self.joint_names)})"
            ) from None


def _subtree(model, root: int) -> np.ndarray:
    out = [root]
    for b in range(root + 1, model.nbody):
        if int(model.body_parentid[b]) in out:
            out.append(b)
    return np.array(out, dtype=int)


def build_model(
    urdf: str,
    *,
    base_body: str,
    foot_bodies: Sequence[str],
    timestep: float = 0.001,
    contact: ContactParameters | None = None,
    servos: ServoGains | None = None,
    projectile: ProjectileSpec | None = None,
    integrator: str = "implicitfast",
    floor_size: float = 20.0,
    free_joint: bool = False,
    fixed_bodies: Sequence[FixedBody] = (),
    boxes: Sequence[BoxGeom] = (),
    terrain: Terrain | None = None,
    mass_scale: float = 1.0,
) -> PhysicsModel:
    """Compile a URDF (with a floating joint) into a MuJoCo model for walking.

    Parameters
    ----------
    urdf : str
        URDF text; visual elements are discarded, collision elements become geoms.
    base_body : str
        the floating base link (child of the floating joint).
    foot_bodies : sequence of str
        links whose collision geoms are the soles.
    timestep : float
        physics step [s], at most 1 ms for walking.
    contact, servos, projectile :
        see :class:`ContactParameters`, :class:`ServoGains`, :class:`ProjectileSpec`
        (``None`` projectile: no push object in the scene).
    integrator : {"implicitfast", "Euler", "RK4", "implicit"}
    floor_size : float
        half size of the floor plane [m].
    free_joint : bool
        give ``base_body`` a free joint (for a URDF without a floating joint).
    fixed_bodies : sequence of FixedBody
        massless bodies added first (e.g. sole frames), in order.
    boxes : sequence of BoxGeom
        collision boxes added to named bodies (e.g. the soles).
    terrain, mass_scale : the ground (:mod:`.terrain`; None: the floor ``z = 0``) and the
        factor of every link mass and inertia of the robot (the simulated robot only).

    Raises
    ------
    ProblemDefinitionError
        the URDF does not parse, has no floating base, or a named body is missing.
    """
    contact = contact or ContactParameters()
    servos = servos or ServoGains()
    terrain = terrain or Terrain()
    if not (0 < timestep <= 0.002):
        raise ProblemDefinitionError(f"timestep must be in (0, 0.002] s (got {timestep!r})")
    spec = _parse_urdf(urdf)
    _set_options(spec, timestep=timestep, integrator=integrator, contact=contact)
    _add_bodies(spec, base_body, free_joint, fixed_bodies, boxes)
    _check_bodies(spec, base_body, foot_bodies)
    _scale_masses(spec, mass_scale)
    _add_floor(spec, contact, floor_size, terrain)
    jnames = _add_servos(spec, servos)
    if projectile is not None:
        _add_projectile(spec, projectile)
    try:
        model = spec.compile()
    except ValueError as err:
        raise ProblemDefinitionError(f"MuJoCo cannot compile the model: {err}") from err
    return _physics_model(
        model,
        jnames,
        base_body=base_body,
        foot_bodies=foot_bodies,
        contact=contact,
        servos=servos,
        projectile=projectile,
        xml=spec.to_xml(),
        terrain=terrain,
        mass_scale=float(mass_scale),
    )


_INTEGRATORS = ("euler", "rk4", "implicit", "implicitfast")


def _parse_urdf(urdf: str) -> Any:
    """A ``mujoco.MjSpec`` of the URDF (visuals discarded, static bodies kept)."""
    import mujoco

    text = urdf
    marker = text.find(">", text.find("<robot"))
    if marker < 0:
        raise ProblemDefinitionError("urdf must contain a <robot> element")
    ext = (
        '<mujoco><compiler discardvisual="true" fusestatic="false" '
        'balanceinertia="true" strippath="false"/></mujoco>'
    )
    text = text[: marker + 1] + ext + text[marker + 1 :]
    try:
        return mujoco.MjSpec.from_string(text)
    except ValueError as err:
        raise ProblemDefinitionError(f"MuJoCo cannot parse the URDF: {err}") from err


def _set_options(spec: Any, *, timestep: float, integrator: str, contact: ContactParameters):
    """Time step, integrator and friction cone of the model."""
    import mujoco

    if integrator.lower() not in _INTEGRATORS:
        raise ProblemDefinitionError(
            f"integrator must be one of {_INTEGRATORS} (any case) (got {integrator!r})"
        )
    spec.option.timestep = float(timestep)
    spec.option.integrator = {
        "euler": mujoco.mjtIntegrator.mjINT_EULER,
        "rk4": mujoco.mjtIntegrator.mjINT_RK4,
        "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    }[integrator.lower()]
    spec.option.cone = (
        mujoco.mjtCone.mjCONE_ELLIPTIC
        if contact.cone == "elliptic"
        else mujoco.mjtCone.mjCONE_PYRAMIDAL
    )


def _body(spec: Any, name: str, what: str) -> Any:
    """The body ``name`` of the spec (a named error when it is missing)."""
    body = spec.body(name)
    if body is None:
        names = sorted(b.name for b in spec.bodies)
        raise ProblemDefinitionError(f"{what} {name!r} is not a body of the URDF (bodies: {names})")
    return body


def _add_bodies(
    spec: Any,
    base_body: str,
    free_joint: bool,
    fixed_bodies: Sequence[FixedBody],
    boxes: Sequence[BoxGeom],
) -> None:
    """The base's free joint, the fixed massless bodies and the boxes."""
    import mujoco

    if free_joint:
        base = _body(spec, base_body, "base_body")
        if not any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in base.joints):
            base.add_freejoint().name = f"{base_body}_free"
    for fb in fixed_bodies:
        child = _body(spec, fb.parent, "FixedBody.parent").add_body()
        child.name = fb.name
        child.pos = [float(v) for v in fb.pos]
    for box in boxes:
        g = _body(spec, box.body, "BoxGeom.body").add_geom()
        if box.name:
            g.name = box.name
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.size = [float(v) for v in box.half_size]
        g.pos = [float(v) for v in box.pos]
        g.quat = [float(v) for v in box.quat]
        g.mass = 0.0
        g.density = 0.0


def _check_bodies(spec: Any, base_body: str, foot_bodies: Sequence[str]) -> None:
    """The named bodies exist and the base has a floating joint."""
    import mujoco

    names = {b.name for b in spec.bodies}
    for nm in (base_body, *foot_bodies):
        if nm not in names:
            raise ProblemDefinitionError(
                f"body {nm!r} is not in the URDF (bodies: {sorted(names)})"
            )
    base = spec.body(base_body)
    if not any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in base.joints):
        raise ProblemDefinitionError(
            f"{base_body!r} has no floating joint: build the URDF with a floating base"
        )


def _scale_masses(spec: Any, scale: float) -> None:
    """Every body mass and inertia of the robot (all bodies so far) times ``scale``."""
    if not (math.isfinite(scale) and 0.0 < scale <= 10.0):
        raise ProblemDefinitionError(f"mass_scale must be in (0, 10] (got {scale!r})")
    if scale == 1.0:
        return
    for b in spec.bodies:
        if b.name == "world":
            continue
        b.mass = float(b.mass) * scale
        b.inertia = [float(v) * scale for v in b.inertia]
        b.fullinertia = [float(v) * scale for v in b.fullinertia]


def _add_floor(spec: Any, contact: ContactParameters, floor_size: float, terrain: Terrain) -> None:
    """Robot geoms colliding with the floor and the projectile only; the floor shaped by
    the terrain; a light."""
    import mujoco

    for g in spec.geoms:
        g.contype = _ROBOT_CONTYPE
        g.conaffinity = _ROBOT_CONAFFINITY
        g.friction = list(contact.friction)
        g.solref = list(contact.solref)
        g.solimp = list(contact.solimp)
        g.condim = contact.condim
    world = spec.worldbody
    floor = world.add_geom()
    floor.name = "floor"
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [floor_size, floor_size, 0.1]
    floor.contype = _WORLD_CONTYPE
    floor.conaffinity = _WORLD_CONAFFINITY
    floor.friction = list(contact.friction)
    floor.solref = list(contact.solref)
    floor.solimp = list(contact.solimp)
    floor.condim = contact.condim
    for g in terrain.add_to(floor, world, size=floor_size):
        g.contype = _WORLD_CONTYPE
        g.conaffinity = _WORLD_CONAFFINITY
        g.friction = list(contact.friction)
        g.solref = list(contact.solref)
        g.solimp = list(contact.solimp)
        g.condim = contact.condim
    light = world.add_light()
    light.pos = [0, 0, 3]
    light.dir = [0, 0, -1]


def _add_servos(spec: Any, servos: ServoGains) -> list[str]:
    """Armature, damping, a position and a velocity servo per hinge joint, and the effort
    limits; returns the hinge joint names."""
    import mujoco

    joints = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE]
    jnames = []
    for j in joints:
        j.armature = servos.armature
        if servos.damping is not None:
            j.damping = [float(servos.damping), 0.0, 0.0]
        jnames.append(j.name)
    for j in joints:
        kp, kd = servos.gains_for(j.name)
        lim = servos.effort
        if lim is None:
            lim = (
                float(j.actfrcrange[1])
                if j.actfrclimited == mujoco.mjtLimited.mjLIMITED_TRUE
                else None
            )
        for kind, gain in (("pos", kp), ("vel", kd)):
            a = spec.add_actuator()
            a.name = f"{j.name}_{kind}"
            a.target = j.name
            a.trntype = mujoco.mjtTrn.mjTRN_JOINT
            a.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            a.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            a.gainprm[0] = gain
            if kind == "pos":
                a.biasprm[1] = -gain
            else:
                a.biasprm[2] = -gain
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        if lim is not None and lim > 0:
            j.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
            j.actfrcrange = [-lim, lim]
    return jnames


def _add_projectile(spec: Any, projectile: ProjectileSpec) -> None:
    """The free sphere, parked at :data:`PARK_POSITION`."""
    import mujoco

    pb = spec.worldbody.add_body()
    pb.name = "projectile"
    pb.pos = [PARK_POSITION[0], PARK_POSITION[1], projectile.radius]
    pb.add_freejoint().name = "projectile_free"
    pg = pb.add_geom()
    pg.name = "projectile"
    pg.type = mujoco.mjtGeom.mjGEOM_SPHERE
    pg.size = [projectile.radius, 0, 0]
    pg.mass = projectile.mass
    pg.contype = _WORLD_CONTYPE
    pg.conaffinity = _WORLD_CONAFFINITY
    pg.friction = [projectile.friction, 0.005, 0.0001]
    pg.solref = list(projectile.solref)
    pg.condim = 3
    pg.rgba = [0.95, 0.6, 0.1, 1]


def _physics_model(
    model: Any,
    jnames: list[str],
    *,
    base_body: str,
    foot_bodies: Sequence[str],
    contact: ContactParameters,
    servos: ServoGains,
    projectile: ProjectileSpec | None,
    xml: str,
    terrain: Terrain,
    mass_scale: float,
) -> PhysicsModel:
    """The compiled model with the indices the simulator needs."""
    import mujoco

    def oid(kind: Any, name: str) -> int:
        return int(mujoco.mj_name2id(model, kind, name))

    obj = mujoco.mjtObj
    jid = [oid(obj.mjOBJ_JOINT, n) for n in jnames]
    pos_act = [oid(obj.mjOBJ_ACTUATOR, f"{n}_pos") for n in jnames]
    vel_act = [oid(obj.mjOBJ_ACTUATOR, f"{n}_vel") for n in jnames]
    base_id = oid(obj.mjOBJ_BODY, base_body)
    base_j = int(model.body_jntadr[base_id])
    bodies = _subtree(model, base_id)
    feet = tuple(oid(obj.mjOBJ_BODY, n) for n in foot_bodies)
    foot_set = set(feet)
    robot_set = set(bodies.tolist())
    foot_geoms = frozenset(g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in foot_set)
    robot_geoms = frozenset(g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in robot_set)
    if not foot_geoms:
        raise ProblemDefinitionError(
            f"the foot bodies {list(foot_bodies)} have no collision geometry"
        )
    pbody = pq = pd = None
    if projectile is not None:
        pbody = oid(obj.mjOBJ_BODY, "projectile")
        pj = int(model.body_jntadr[pbody])
        pq, pd = int(model.jnt_qposadr[pj]), int(model.jnt_dofadr[pj])
    gains = np.array([servos.gains_for(n) for n in jnames], dtype=float).reshape(-1, 2)
    return PhysicsModel(
        model=model,
        joint_names=tuple(jnames),
        qpos_adr=np.array([model.jnt_qposadr[j] for j in jid], dtype=int),
        dof_adr=np.array([model.jnt_dofadr[j] for j in jid], dtype=int),
        position_actuators=np.array(pos_act, dtype=int),
        velocity_actuators=np.array(vel_act, dtype=int),
        kp=gains[:, 0].copy(),
        kd=gains[:, 1].copy(),
        base_body=base_id,
        base_qpos_adr=int(model.jnt_qposadr[base_j]),
        base_dof_adr=int(model.jnt_dofadr[base_j]),
        robot_bodies=bodies,
        foot_bodies=feet,
        foot_geoms=foot_geoms,
        robot_geoms=robot_geoms,
        floor_geom=oid(obj.mjOBJ_GEOM, "floor"),
        projectile_body=pbody,
        projectile_qpos_adr=pq,
        projectile_dof_adr=pd,
        contact=contact,
        servos=servos,
        projectile=projectile,
        xml=xml,
        ground_geoms=frozenset(g for g in range(model.ngeom) if int(model.geom_bodyid[g]) == 0),
        terrain=terrain,
        mass_scale=mass_scale,
    )
