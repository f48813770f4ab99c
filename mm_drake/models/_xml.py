"""Small helpers that write URDF elements with Drake's extensions, shared by the model writers.

Numbers are written with 12 significant digits so the committed files read well and every
generated file is byte-for-byte reproducible from the parameters.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence

import numpy as np

DRAKE_NAMESPACE = "http://drake.mit.edu"


def num(value: float) -> str:
    """A float as URDF text with 12 significant digits (no "-0")."""
    text = f"{float(value):.12g}"
    return "0" if text == "-0" else text


def vec(values: Iterable[float]) -> str:
    return " ".join(num(v) for v in values)


def robot(name: str, comment: str) -> ET.Element:
    root = ET.Element("robot", {"name": name, "xmlns:drake": DRAKE_NAMESPACE})
    root.append(ET.Comment(f" {comment} "))
    return root


def origin(parent: ET.Element, xyz: Sequence[float], rpy: Sequence[float] = (0, 0, 0)) -> None:
    ET.SubElement(parent, "origin", {"xyz": vec(xyz), "rpy": vec(rpy)})


def inertial(link: ET.Element, mass: float, com: Sequence[float], inertia: Sequence[float]) -> None:
    """<inertial> with the rotational inertia (ixx, iyy, izz) about the CoM, principal axes
    along the link frame's."""
    element = ET.SubElement(link, "inertial")
    origin(element, com)
    ET.SubElement(element, "mass", {"value": num(mass)})
    ixx, iyy, izz = inertia
    ET.SubElement(
        element,
        "inertia",
        {"ixx": num(ixx), "ixy": "0", "ixz": "0", "iyy": num(iyy), "iyz": "0", "izz": num(izz)},
    )


def geometry(parent: ET.Element, shape: str, **size: float | Sequence[float]) -> None:
    element = ET.SubElement(ET.SubElement(parent, "geometry"), shape)
    for key, value in size.items():
        element.set(key, num(value) if np.ndim(value) == 0 else vec(value))


def visual(
    link: ET.Element,
    name: str,
    shape: str,
    xyz: Sequence[float],
    rgba: Sequence[float],
    rpy: Sequence[float] = (0, 0, 0),
    **size: float | Sequence[float],
) -> None:
    element = ET.SubElement(link, "visual", {"name": name})
    origin(element, xyz, rpy)
    geometry(element, shape, **size)
    material = ET.SubElement(element, "material", {"name": f"{name}_material"})
    ET.SubElement(material, "color", {"rgba": vec(rgba)})


def collision(
    link: ET.Element,
    name: str,
    shape: str,
    xyz: Sequence[float],
    *,
    stiffness: float,
    dissipation: float,
    friction: float,
    rpy: Sequence[float] = (0, 0, 0),
    **size: float | Sequence[float],
) -> None:
    """<collision> with Drake point-contact properties (stiffness N/m, Hunt-Crossley
    dissipation s/m, equal static and dynamic Coulomb friction)."""
    element = ET.SubElement(link, "collision", {"name": name})
    origin(element, xyz, rpy)
    geometry(element, shape, **size)
    properties = ET.SubElement(element, "drake:proximity_properties")
    ET.SubElement(properties, "drake:point_contact_stiffness", {"value": num(stiffness)})
    ET.SubElement(properties, "drake:hunt_crossley_dissipation", {"value": num(dissipation)})
    ET.SubElement(properties, "drake:mu_dynamic", {"value": num(friction)})
    ET.SubElement(properties, "drake:mu_static", {"value": num(friction)})


def joint(
    root: ET.Element,
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz: Sequence[float],
    rpy: Sequence[float] = (0, 0, 0),
    axis: Sequence[float] | None = None,
    limit: dict[str, float] | None = None,
    damping: float | None = None,
) -> None:
    element = ET.SubElement(root, "joint", {"name": name, "type": kind})
    ET.SubElement(element, "parent", {"link": parent})
    ET.SubElement(element, "child", {"link": child})
    origin(element, xyz, rpy)
    if axis is not None:
        ET.SubElement(element, "axis", {"xyz": vec(axis)})
    if limit is not None:
        ET.SubElement(element, "limit", {key: num(value) for key, value in limit.items()})
    if damping is not None:
        ET.SubElement(element, "dynamics", {"damping": num(damping), "friction": "0"})


def transmission(
    root: ET.Element,
    joint_name: str,
    gear_ratio: float | None = None,
    rotor_inertia: float | None = None,
) -> None:
    """A SimpleTransmission whose actuator carries Drake's gear ratio and rotor inertia, so Drake
    adds the reflected inertia N^2 I_rotor (no mechanicalReduction: Drake's strict parser rejects
    one other than 1)."""
    element = ET.SubElement(root, "transmission", {"name": f"{joint_name}_transmission"})
    ET.SubElement(element, "type").text = "transmission_interface/SimpleTransmission"
    joint_element = ET.SubElement(element, "joint", {"name": joint_name})
    ET.SubElement(
        joint_element, "hardwareInterface"
    ).text = "hardware_interface/EffortJointInterface"
    actuator = ET.SubElement(element, "actuator", {"name": f"{joint_name}_motor"})
    if gear_ratio is not None:
        ET.SubElement(actuator, "drake:gear_ratio", {"value": num(gear_ratio)})
    if rotor_inertia is not None:
        ET.SubElement(actuator, "drake:rotor_inertia", {"value": num(rotor_inertia)})


def solid_cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float]:
    """(about the axis, about a transverse axis through the CoM) of a solid cylinder, kg*m^2."""
    axial = mass * radius**2 / 2.0
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    return axial, transverse


def solid_box_inertia(mass: float, size: Sequence[float]) -> tuple[float, float, float]:
    """(ixx, iyy, izz) about the CoM of a solid box with edge lengths size, kg*m^2."""
    x, y, z = size
    return (mass * (y**2 + z**2) / 12.0, mass * (x**2 + z**2) / 12.0, mass * (x**2 + y**2) / 12.0)


def to_text(root: ET.Element) -> str:
    ET.indent(root, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
