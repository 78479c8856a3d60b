"""Build the COMAN URDF text from the parameter table, and load it in Pinocchio.

The URDF has no world link and no floating joint: the pelvis (``Waist``) is the root and the
loaders add the free flyer (``pin.JointModelFreeFlyer()``), so that there is exactly one.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from robust_mpc.exceptions import ProblemDefinitionError

from .params import COMAN, ComanParameters, Shape

__all__ = ["build_urdf", "write_urdf", "build_models"]

_COLLISION_MODES = ("all", "feet", "none")


def _fmt(values) -> str:
    return " ".join(f"{float(v):.10g}" for v in values)


def _origin(parent: ET.Element, xyz, rpy=(0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))


def _geometry(parent: ET.Element, shape: Shape) -> None:
    geom = ET.SubElement(parent, "geometry")
    if shape.kind == "box":
        ET.SubElement(geom, "box", size=_fmt(shape.size))
    elif shape.kind == "cylinder":
        ET.SubElement(
            geom, "cylinder", radius=f"{shape.size[0]:.10g}", length=f"{shape.size[1]:.10g}"
        )
    elif shape.kind == "sphere":
        ET.SubElement(geom, "sphere", radius=f"{shape.size[0]:.10g}")
    else:
        raise ProblemDefinitionError(
            f"shape kind must be 'box', 'cylinder' or 'sphere' (got {shape.kind!r})"
        )


def build_urdf(
    params: ComanParameters = COMAN, *, collision: str = "all", floating_base: bool = False
) -> str:
    """The URDF text of the description.

    Parameters
    ----------
    params : ComanParameters
        the table (:data:`COMAN` or a :func:`variant`).
    collision : {"all", "feet", "none"}
        which shapes are emitted as collision geometry: those flagged ``collision`` in the
        table, only the soles, or none.
    floating_base : bool
        add a ``world`` link and a floating joint ``reference`` to the pelvis (for MuJoCo,
        which otherwise welds the root link to the world). Pinocchio loaders keep the
        default ``False`` and add ``pin.JointModelFreeFlyer()`` themselves.

    Returns
    -------
    str
        URDF XML.
    """
    if collision not in _COLLISION_MODES:
        raise ProblemDefinitionError(
            f"collision must be one of {_COLLISION_MODES} (got {collision!r})"
        )
    robot = ET.Element("robot", name=params.name)
    for name, rgba in params.materials.items():
        mat = ET.SubElement(robot, "material", name=name)
        ET.SubElement(mat, "color", rgba=_fmt(rgba))
    for link in params.links:
        el = ET.SubElement(robot, "link", name=link.name)
        if link.inertial is not None:
            inertial = ET.SubElement(el, "inertial")
            _origin(inertial, link.inertial.com)
            ET.SubElement(inertial, "mass", value=f"{link.inertial.mass:.10g}")
            ixx, ixy, ixz, iyy, iyz, izz = link.inertial.inertia
            ET.SubElement(
                inertial,
                "inertia",
                ixx=f"{ixx:.10g}",
                ixy=f"{ixy:.10g}",
                ixz=f"{ixz:.10g}",
                iyy=f"{iyy:.10g}",
                iyz=f"{iyz:.10g}",
                izz=f"{izz:.10g}",
            )
        for k, shape in enumerate(link.shapes):
            visual = ET.SubElement(el, "visual", name=f"{link.name}_visual_{k}")
            _origin(visual, shape.xyz, shape.rpy)
            _geometry(visual, shape)
            ET.SubElement(visual, "material", name=shape.material)
            is_sole = link.name.endswith("Foot") and shape.material == "sole"
            if (collision == "all" and shape.collision) or (collision == "feet" and is_sole):
                coll = ET.SubElement(el, "collision", name=f"{link.name}_collision_{k}")
                _origin(coll, shape.xyz, shape.rpy)
                _geometry(coll, shape)
    for frame in params.frames:
        ET.SubElement(robot, "link", name=frame.name)
    for joint in params.joints:
        el = ET.SubElement(
            robot, "joint", name=joint.name, type="fixed" if joint.fixed else "revolute"
        )
        ET.SubElement(el, "parent", link=joint.parent)
        ET.SubElement(el, "child", link=joint.child)
        _origin(el, joint.xyz)
        if not joint.fixed:
            ET.SubElement(el, "axis", xyz=_fmt(joint.axis))
            ET.SubElement(
                el,
                "limit",
                lower=f"{joint.lower:.10g}",
                upper=f"{joint.upper:.10g}",
                velocity=f"{joint.velocity:.10g}",
                effort=f"{joint.effort:.10g}",
            )
            ET.SubElement(el, "dynamics", damping=f"{joint.damping:.10g}", friction="0")
    for frame in params.frames:
        el = ET.SubElement(robot, "joint", name=f"{frame.name}_joint", type="fixed")
        ET.SubElement(el, "parent", link=frame.parent)
        ET.SubElement(el, "child", link=frame.name)
        _origin(el, frame.xyz)
    if floating_base:
        ET.SubElement(robot, "link", name="world")
        el = ET.SubElement(robot, "joint", name="reference", type="floating")
        ET.SubElement(el, "parent", link="world")
        ET.SubElement(el, "child", link=params.base_link)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def write_urdf(path: str | Path, params: ComanParameters = COMAN, **kwargs) -> Path:
    """Write :func:`build_urdf` to ``path`` (e.g. for MuJoCo) and return the path."""
    path = Path(path)
    path.write_text(build_urdf(params, **kwargs))
    return path


def build_models(params: ComanParameters = COMAN, *, collision: str = "all"):
    """Pinocchio model (free-flyer base), visual and collision geometry models.

    Returns
    -------
    tuple
        ``(model, visual_model, collision_model)``.
    """
    import pinocchio as pin

    text = build_urdf(params, collision=collision)
    model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    model.name = params.name
    visual = pin.buildGeomFromUrdfString(model, text, pin.GeometryType.VISUAL)
    coll = pin.buildGeomFromUrdfString(model, text, pin.GeometryType.COLLISION)
    return model, visual, coll
