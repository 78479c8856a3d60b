"""COMAN parameter table: the numbers our description is built from.

The table holds the kinematic tree (joint origins, axes, limits), the inertial parameters of
every body (mass [kg], centre of mass [m] in the link frame, inertia [kg m^2] about the COM
in the link frame), the sole (0.20 x 0.10 m) and the visual primitives we draw the robot
with. Only the right leg and the right arm are written out: the left side is the mirror image
in the sagittal (x-z) plane, built by :func:`mirror_link` and :func:`mirror_joint`.

Source of the numbers: the upstream COMAN description (COMAN by IIT, URDF by E. Mingo
Hoffman, BSD 3-clause licence), read as facts. The visual geometry is ours (boxes,
cylinders and spheres sized to look like a humanoid); the upstream mesh fits are not used.

Frames (link frames of the URDF): ``Waist`` is the pelvis, the floating base. The hip pitch
axes pass through its origin; the hip joints sit at y = +/-0.0726 m (0.023 + 0.0496). The
ankle axes are 0.09 m above the sole; the sole is 0.20 m long and 0.10 m wide and spans
x in [-0.07, +0.13] m about the ankle projection.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field

from robust_mpc.exceptions import ProblemDefinitionError

__all__ = [
    "Inertial",
    "Shape",
    "LinkSpec",
    "JointSpec",
    "FrameSpec",
    "ComanParameters",
    "COMAN",
    "mirror_link",
    "mirror_joint",
    "variant",
]

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Inertial:
    """Inertial parameters of one body.

    Parameters
    ----------
    mass : float
        mass [kg].
    com : tuple of 3 float
        centre of mass in the link frame [m].
    inertia : tuple of 6 float
        ``(ixx, ixy, ixz, iyy, iyz, izz)`` about the COM, link axes [kg m^2].
    """

    mass: float
    com: Vec3
    inertia: tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class Shape:
    """A visual/collision primitive attached to a link.

    Parameters
    ----------
    kind : str
        ``"box"``, ``"cylinder"`` (axis along the shape's z) or ``"sphere"``.
    size : tuple of float
        box: ``(x, y, z)`` edge lengths [m]; cylinder: ``(radius, length)`` [m];
        sphere: ``(radius,)`` [m].
    xyz, rpy : tuple of 3 float
        placement in the link frame [m] and roll-pitch-yaw [rad].
    material : str
        name of a material of :data:`MATERIALS`.
    collision : bool
        also emit it as collision geometry.
    """

    kind: str
    size: tuple[float, ...]
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)
    material: str = "grey"
    collision: bool = True


@dataclass(frozen=True)
class LinkSpec:
    """A rigid body: name, inertial parameters (``None`` for massless frames), shapes."""

    name: str
    inertial: Inertial | None
    shapes: tuple[Shape, ...] = ()


@dataclass(frozen=True)
class JointSpec:
    """A joint of the tree.

    Parameters
    ----------
    name, parent, child : str
        joint name, parent and child link names.
    xyz : tuple of 3 float
        origin of the child frame in the parent frame [m] (no rotation in COMAN).
    axis : tuple of 3 float
        unit axis in the child frame; ``None`` for a fixed joint.
    lower, upper : float
        position limits [rad].
    velocity : float
        velocity limit [rad/s] (upstream placeholder, 4 rad/s everywhere).
    effort : float
        torque limit [N m] (upstream placeholder, 50 N m everywhere).
    damping : float
        viscous damping [N m s/rad].
    """

    name: str
    parent: str
    child: str
    xyz: Vec3
    axis: Vec3 | None = None
    lower: float = 0.0
    upper: float = 0.0
    velocity: float = 4.0
    effort: float = 50.0
    damping: float = 3.0

    @property
    def fixed(self) -> bool:
        return self.axis is None


@dataclass(frozen=True)
class FrameSpec:
    """A named operational frame: a massless link fixed to ``parent`` at ``xyz`` [m]."""

    name: str
    parent: str
    xyz: Vec3


#: RGBA colours of the materials used by the shapes
MATERIALS: dict[str, tuple[float, float, float, float]] = {
    "grey": (0.62, 0.64, 0.68, 1.0),
    "dark": (0.25, 0.27, 0.30, 1.0),
    "torso": (0.80, 0.18, 0.15, 1.0),
    "sole": (0.15, 0.15, 0.17, 1.0),
    "skin": (0.92, 0.88, 0.80, 1.0),
}


# --------------------------------------------------------------------------- right leg
# Leg joint order: HipSag (y), HipLat (x), HipYaw (z), KneeSag (y), AnkLat (x), AnkSag (y).
_R_LEG_LINKS = (
    LinkSpec(
        "RHipMot",
        Inertial(
            0.89258227,
            (-3.269678e-4, -0.023587321, -2.6496509e-4),
            (4.7672294e-4, -3.9936567e-6, -2.4802574e-6, 5.458038e-4, -3.3389575e-6, 5.126859e-4),
        ),
        (Shape("cylinder", (0.042, 0.06), (0.0, -0.035, 0.0), (1.5708, 0.0, 0.0), "dark"),),
    ),
    LinkSpec(
        "RThighUpLeg",
        Inertial(
            1.0246101,
            (0.0012591632, -0.016896372, -0.058903336),
            (9.165719e-4, -1.4449904e-6, -1.6685011e-5, 0.00104849584, 2.5492874e-5, 6.8637197e-4),
        ),
        (Shape("cylinder", (0.048, 0.1024), (0.0, 0.0, -0.0512), (0.0, 0.0, 0.0), "grey"),),
    ),
    LinkSpec(
        "RThighLowLeg",
        Inertial(
            1.7001134,
            (9.8720058e-4, 6.7037262e-4, -0.075716843),
            (0.0038979546, 1.7802399e-6, 2.6403262e-5, 0.0039360845, 4.522711e-5, 9.0218711e-4),
        ),
        (
            Shape("cylinder", (0.045, 0.1234), (0.0, 0.0, -0.0617), (0.0, 0.0, 0.0), "grey"),
            Shape("sphere", (0.047,), (0.0, 0.0, -0.1234), (0.0, 0.0, 0.0), "dark", False),
        ),
    ),
    LinkSpec(
        "RLowLeg",
        Inertial(
            1.4098179,
            (0.0024612666, -0.0053099614, -0.08598948),
            (0.0040604004, 1.1227206e-5, 1.2260973e-5, 0.004005652855, 5.1899176e-4, 0.0012414054),
        ),
        (Shape("cylinder", (0.040, 0.201), (0.0, 0.0, -0.1005), (0.0, 0.0, 0.0), "grey"),),
    ),
    LinkSpec(
        "RFootmot",
        Inertial(
            0.72992131,
            (8.8067281e-4, -9.2224881e-4, 2.3038476e-4),
            (3.2034425e-4, 7.6346303e-6, 2.5430158e-7, 3.6584358e-4, -3.6889276e-6, 3.6065156e-4),
        ),
        (Shape("box", (0.06, 0.06, 0.05), (0.0, 0.0, -0.01), (0.0, 0.0, 0.0), "dark", False),),
    ),
    LinkSpec(
        "RFoot",
        Inertial(
            0.66646684,
            (0.00969210464, -0.0090460227, -0.043062308),
            (0.0012944808, -9.2387693e-5, 2.0080105e-4, 0.0015851846, 2.7599327e-4, 0.0013326766),
        ),
        # the sole: 0.20 x 0.10 m, bottom face 0.09 m below the ankle axis,
        # spanning x in [-0.07, 0.13] about the ankle projection
        (Shape("box", (0.20, 0.10, 0.03), (0.03, 0.0, -0.075), (0.0, 0.0, 0.0), "sole"),),
    ),
)

_R_LEG_JOINTS = (
    JointSpec("RHipSag", "Waist", "RHipMot", (0.0, -0.023, 0.0), (0.0, 1.0, 0.0), -1.9199, 0.7854),
    JointSpec(
        "RHipLat", "RHipMot", "RThighUpLeg", (0.0, -0.0496, 0.0), (1.0, 0.0, 0.0), -1.0472, 0.4363
    ),
    JointSpec(
        "RHipYaw",
        "RThighUpLeg",
        "RThighLowLeg",
        (0.0, 0.0, -0.1024),
        (0.0, 0.0, 1.0),
        -0.8727,
        0.8727,
    ),
    JointSpec(
        "RKneeSag", "RThighLowLeg", "RLowLeg", (0.0, 0.0, -0.1234), (0.0, 1.0, 0.0), -0.1745, 1.9199
    ),
    JointSpec(
        "RAnkLat", "RLowLeg", "RFootmot", (0.0, 0.0, -0.201), (1.0, 0.0, 0.0), -0.6109, 0.6109
    ),
    JointSpec("RAnkSag", "RFootmot", "RFoot", (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), -1.2217, 1.2217),
)

# --------------------------------------------------------------------------- right arm
_R_ARM_LINKS = (
    LinkSpec(
        "RShp",
        Inertial(
            0.56782202,
            (0.0099500565, -0.038682024, 1.6446924e-4),
            (7.8337456e-4, 1.9035768e-4, -3.0037676e-6, 6.3399921e-4, 4.3840774e-6, 0.001008054),
        ),
        (Shape("sphere", (0.045,), (0.0, -0.045, 0.0), (0.0, 0.0, 0.0), "dark", False),),
    ),
    LinkSpec(
        "RShr",
        Inertial(
            0.77683752,
            (-0.0038936743, 2.2022151e-6, -0.0048616005),
            (4.5812904e-4, -2.4111086e-7, 9.2521185e-6, 4.3089204e-4, -4.721695e-7, 3.4174855e-4),
        ),
        (Shape("cylinder", (0.036, 0.045), (0.0, 0.0, -0.0224), (0.0, 0.0, 0.0), "grey", False),),
    ),
    LinkSpec(
        "RShy",
        Inertial(
            1.0462304,
            (0.0022714213, -0.0071091517, -0.057455221),
            (0.0030934574, 6.6702837e-5, 3.0222291e-4, 0.0029181573, -5.2663661e-4, 8.0830389e-4),
        ),
        (Shape("cylinder", (0.034, 0.135), (0.0, 0.0, -0.0676), (0.0, 0.0, 0.0), "grey", False),),
    ),
    LinkSpec(
        "RElb",
        Inertial(
            0.63306933,
            (-6.5553403e-4, -9.3464748e-4, -9.3101289e-4),
            (2.2599075e-4, -2.637647e-7, -9.8007285e-6, 2.7781302e-4, -2.0435288e-6, 2.1878992e-4),
        ),
        (Shape("sphere", (0.034,), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "dark", False),),
    ),
    # the forearm plate, fixed to the elbow body (the "no forearms" upstream variant still
    # carries its mass)
    LinkSpec(
        "RForearm",
        Inertial(0.263, (0.0, 0.0, -0.085), (6.913e-4, 0.0, 0.0, 6.913e-4, 0.0, 4.0425e-5)),
        (
            Shape("cylinder", (0.03, 0.15), (0.0, 0.0, -0.075), (0.0, 0.0, 0.0), "grey", False),
            Shape("sphere", (0.032,), (0.0, 0.0, -0.17), (0.0, 0.0, 0.0), "skin", False),
        ),
    ),
)

_R_ARM_JOINTS = (
    JointSpec(
        "RShSag",
        "DWYTorso",
        "RShp",
        (-0.014976504, -0.0825, 0.15770847),
        (0.0, 1.0, 0.0),
        -3.4034,
        1.6581,
    ),
    JointSpec("RShLat", "RShp", "RShr", (0.0, -0.0733, 0.0), (1.0, 0.0, 0.0), -2.094, 0.31415),
    JointSpec("RShYaw", "RShr", "RShy", (0.0, 0.0, -0.04480847), (0.0, 0.0, 1.0), -1.5708, 1.5708),
    JointSpec("RElbj", "RShy", "RElb", (0.015, 0.0, -0.13519153), (0.0, 1.0, 0.0), -2.3562, 0.0),
    JointSpec("RForearmPlate", "RElb", "RForearm", (-0.015, 0.0, -0.05)),
)

# --------------------------------------------------------------------------- trunk
_TRUNK_LINKS = (
    LinkSpec(
        "Waist",
        Inertial(
            1.8008695,
            (-0.026391145, -5.8216364e-4, 0.052632312),
            (0.0051032982, -5.7170981e-5, 0.0016920543, 0.006241636, 1.7225949e-5, 0.0024517762),
        ),
        (Shape("box", (0.12, 0.20, 0.09), (-0.02, 0.0, 0.035), (0.0, 0.0, 0.0), "dark"),),
    ),
    LinkSpec(
        "DWL",
        Inertial(
            0.54588774,
            (4.2999707e-4, -0.0097650317, 0.033011157),
            (9.7126578e-4, -7.2101244e-7, 1.1440119e-6, 7.4686706e-4, -1.7450917e-4, 6.2196235e-4),
        ),
        (Shape("cylinder", (0.05, 0.04), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "grey", False),),
    ),
    LinkSpec(
        "DWS",
        Inertial(
            0.75398402,
            (-0.0021273416, 0.0033575235, -0.0010076896),
            (3.4093348e-4, -6.2120042e-6, -1.3863473e-6, 3.9581916e-4, 1.443019e-6, 3.7449753e-4),
        ),
        (Shape("cylinder", (0.05, 0.05), (0.0, 0.0, 0.02), (1.5708, 0.0, 0.0), "dark", False),),
    ),
    LinkSpec(
        "DWYTorso",
        Inertial(
            6.3617175,
            (-0.0358501, 1.8286043e-5, 0.117557148),
            (0.034089342, -9.8308572e-6, -7.564929e-4, 0.030117357, 6.2443771e-6, 0.025296582),
        ),
        (
            Shape("box", (0.15, 0.21, 0.19), (-0.03, 0.0, 0.095), (0.0, 0.0, 0.0), "torso"),
            Shape("cylinder", (0.025, 0.05), (-0.015, 0.0, 0.19), (0.0, 0.0, 0.0), "dark", False),
            Shape("sphere", (0.075,), (-0.015, 0.0, 0.27), (0.0, 0.0, 0.0), "skin", False),
        ),
    ),
    # the inertial measurement unit, fixed to the pelvis
    LinkSpec("imu_link", Inertial(0.01, (0.0, 0.0, 0.0), (1e-6, 0.0, 0.0, 1e-6, 0.0, 1e-6))),
)

_TRUNK_JOINTS = (
    # the waist lateral axis is tilted by 20 degrees: (cos 20, 0, sin 20)
    JointSpec(
        "WaistLat",
        "Waist",
        "DWL",
        (0.020281504, 0.0, 0.11912053),
        (0.93969262078, 0.0, 0.34202014332),
        -0.5236,
        0.5235,
    ),
    JointSpec("WaistSag", "DWL", "DWS", (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), -0.3491, 0.8727),
    JointSpec(
        "WaistYaw", "DWS", "DWYTorso", (0.0, 0.0, 0.04749999), (0.0, 0.0, 1.0), -1.3963, 1.3962
    ),
    JointSpec("imu_joint", "Waist", "imu_link", (-0.072, -0.0068, 0.044)),
)

ANKLE_HEIGHT = 0.09
"""Height of the ankle axes above the sole [m]."""

_FRAMES_RIGHT = (
    FrameSpec("r_ankle", "RFoot", (0.0, 0.0, 0.0)),
    FrameSpec("r_sole", "RFoot", (0.0, 0.0, -ANKLE_HEIGHT)),
    FrameSpec("r_toe", "RFoot", (0.13, 0.0, -ANKLE_HEIGHT)),
    FrameSpec("r_wrist", "RElb", (-0.015, 0.0, -0.22)),
)
_FRAMES_TRUNK = (
    FrameSpec("torso", "DWYTorso", (-0.014976504, 0.0, 0.15770847)),
    FrameSpec("gaze", "DWYTorso", (-0.014976504, 0.0, 0.25770847)),
)


# --------------------------------------------------------------------------- mirroring
def _mirror_name(name: str) -> str:
    if name.startswith("R"):
        return "L" + name[1:]
    if name.startswith("r_"):
        return "l_" + name[2:]
    return name


def _mirror_vec(v: Vec3) -> Vec3:
    return (v[0], -v[1], v[2])


def mirror_link(link: LinkSpec) -> LinkSpec:
    """The left-side twin of a right-side link (reflection y -> -y).

    The COM's y changes sign, and so do the products of inertia ``ixy`` and ``iyz``; shapes
    are reflected too (their roll and yaw change sign).
    """
    inertial = None
    if link.inertial is not None:
        ixx, ixy, ixz, iyy, iyz, izz = link.inertial.inertia
        inertial = Inertial(
            link.inertial.mass, _mirror_vec(link.inertial.com), (ixx, -ixy, ixz, iyy, -iyz, izz)
        )
    shapes = tuple(
        dataclasses.replace(s, xyz=_mirror_vec(s.xyz), rpy=(-s.rpy[0], s.rpy[1], -s.rpy[2]))
        for s in link.shapes
    )
    return LinkSpec(_mirror_name(link.name), inertial, shapes)


def mirror_joint(joint: JointSpec) -> JointSpec:
    """The left-side twin of a right-side joint.

    Joints about x or z (roll, yaw) see their range reflected: ``[lo, hi] -> [-hi, -lo]``;
    joints about y (pitch) keep it.
    """
    lower, upper = joint.lower, joint.upper
    if joint.axis is not None and abs(joint.axis[1]) < 0.5:
        lower, upper = -upper, -lower
    return dataclasses.replace(
        joint,
        name=_mirror_name(joint.name),
        parent=_mirror_name(joint.parent),
        child=_mirror_name(joint.child),
        xyz=_mirror_vec(joint.xyz),
        lower=lower,
        upper=upper,
    )


def _mirror_frame(frame: FrameSpec) -> FrameSpec:
    return FrameSpec(_mirror_name(frame.name), _mirror_name(frame.parent), _mirror_vec(frame.xyz))


# --------------------------------------------------------------------------- the table
@dataclass(frozen=True)
class ComanParameters:
    """The whole parameter table of the COMAN description.

    Attributes
    ----------
    links, joints, frames : tuple
        every body, joint and operational frame; the tree is rooted at ``base_link``.
    base_link : str
        the floating-base body (the pelvis, ``Waist``).
    sole_length, sole_width : float
        sole size [m] (0.20 x 0.10).
    sole_x_min : float
        rear edge of the sole about the ankle projection [m] (-0.07; the toe is at +0.13).
    ankle_height : float
        ankle axis above the sole [m] (0.09).
    hip_offset_y : float
        lateral offset of each hip from the pelvis centre [m] (0.0726).
    name : str
        robot name written in the URDF.
    """

    links: tuple[LinkSpec, ...]
    joints: tuple[JointSpec, ...]
    frames: tuple[FrameSpec, ...]
    base_link: str = "Waist"
    sole_length: float = 0.20
    sole_width: float = 0.10
    sole_x_min: float = -0.07
    ankle_height: float = ANKLE_HEIGHT
    hip_offset_y: float = 0.023 + 0.0496
    name: str = "coman"
    left_sole: str = "l_sole"
    right_sole: str = "r_sole"
    torso_frame: str = "torso"
    materials: Mapping[str, tuple[float, float, float, float]] = field(
        default_factory=lambda: dict(MATERIALS)
    )

    @property
    def link_names(self) -> tuple[str, ...]:
        return tuple(link.name for link in self.links)

    @property
    def actuated_joints(self) -> tuple[JointSpec, ...]:
        return tuple(j for j in self.joints if not j.fixed)

    @property
    def total_mass(self) -> float:
        """Sum of the link masses [kg]."""
        return sum(link.inertial.mass for link in self.links if link.inertial is not None)

    def link(self, name: str) -> LinkSpec:
        """The link called ``name`` (raises :class:`ProblemDefinitionError` if unknown)."""
        for link in self.links:
            if link.name == name:
                return link
        raise ProblemDefinitionError(
            f"link must be one of {sorted(self.link_names)} (got {name!r})"
        )

    def joint(self, name: str) -> JointSpec:
        for joint in self.joints:
            if joint.name == name:
                return joint
        names = sorted(j.name for j in self.joints)
        raise ProblemDefinitionError(f"joint must be one of {names} (got {name!r})")


def _build_default() -> ComanParameters:
    links = (
        _TRUNK_LINKS
        + _R_LEG_LINKS
        + tuple(mirror_link(k) for k in _R_LEG_LINKS)
        + _R_ARM_LINKS
        + tuple(mirror_link(k) for k in _R_ARM_LINKS)
    )
    joints = (
        _TRUNK_JOINTS
        + _R_LEG_JOINTS
        + tuple(mirror_joint(j) for j in _R_LEG_JOINTS)
        + _R_ARM_JOINTS
        + tuple(mirror_joint(j) for j in _R_ARM_JOINTS)
    )
    frames = _FRAMES_TRUNK + _FRAMES_RIGHT + tuple(_mirror_frame(f) for f in _FRAMES_RIGHT)
    return ComanParameters(links=links, joints=joints, frames=frames)


COMAN: ComanParameters = _build_default()
"""The nominal COMAN table (23 actuated joints, 28.89 kg)."""


def variant(
    params: ComanParameters = COMAN,
    *,
    mass_scale: Mapping[str, float] | None = None,
    com_shift: Mapping[str, Vec3] | None = None,
) -> ComanParameters:
    """A modified table for robustness studies.

    Parameters
    ----------
    params : ComanParameters
        the table to start from.
    mass_scale : mapping link name -> float, optional
        multiply the link's mass and inertia by this factor (> 0; same shape, other density).
    com_shift : mapping link name -> (dx, dy, dz), optional
        move the link's COM by this offset [m], link axes (inertia kept about the new COM).

    Returns
    -------
    ComanParameters
        a new table; ``params`` is not changed.

    Raises
    ------
    ProblemDefinitionError
        unknown link name, non-positive or non-finite scale, a shift that is not 3 numbers.
    """
    mass_scale = dict(mass_scale or {})
    com_shift = dict(com_shift or {})
    for name in (*mass_scale, *com_shift):
        link = params.link(name)
        if link.inertial is None:
            raise ProblemDefinitionError(f"link {name!r} has no mass to change")
    for name, k in mass_scale.items():
        if not (isinstance(k, int | float) and k > 0 and k < float("inf")):
            raise ProblemDefinitionError(
                f"mass_scale[{name!r}] must be a finite number > 0 (got {k!r})"
            )
    for name, d in com_shift.items():
        if len(tuple(d)) != 3:
            raise ProblemDefinitionError(
                f"com_shift[{name!r}] must be 3 numbers (dx, dy, dz) [m] (got {d!r})"
            )
    links = []
    for link in params.links:
        inertial = link.inertial
        if inertial is not None and link.name in mass_scale:
            k = float(mass_scale[link.name])
            inertial = Inertial(
                inertial.mass * k, inertial.com, tuple(k * x for x in inertial.inertia)
            )  # type: ignore[arg-type]
        if inertial is not None and link.name in com_shift:
            d = tuple(float(x) for x in com_shift[link.name])
            inertial = Inertial(
                inertial.mass,
                tuple(
                    c + dc
                    for c, dc in zip(inertial.com, d, strict=True)  # type: ignore[arg-type]
                ),
                inertial.inertia,
            )
        links.append(dataclasses.replace(link, inertial=inertial))
    return dataclasses.replace(params, links=tuple(links))
