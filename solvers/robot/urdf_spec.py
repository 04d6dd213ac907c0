"""Read a real robot's URDF into a ``RobotSpec`` (kinematic tree and CAD inertials), as it is.

Real URDFs rotate joint frames (``rpy``) and their inertials; both are kept, so identification and
the MJCF adapter see the manufacturer's tree exactly. Visual and collision shapes are not read:
such a robot ships its own meshes and MJCF.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from solvers.errors import InputError
from solvers.robot.spec import Actuator, Inertial, JointSpec, LinkSpec, RobotSpec, Site, rpy_matrix

_MOVING = ("revolute", "continuous")


def _floats(text: str | None, n: int, default: float = 0.0) -> tuple[float, ...]:
    if text is None:
        return (default,) * n
    values = tuple(float(v) for v in text.split())
    if len(values) != n:
        raise InputError(f"URDF: expected {n} numbers, got {text!r}")
    return values


def _inertial(link: ET.Element) -> Inertial:
    el = link.find("inertial")
    if el is None:
        return Inertial(0.0, (0.0, 0.0, 0.0), ((0.0, 0.0, 0.0),) * 3)
    origin = el.find("origin")
    xyz = _floats(origin.get("xyz") if origin is not None else None, 3)
    rot = rpy_matrix(_floats(origin.get("rpy") if origin is not None else None, 3))
    mass = float(el.find("mass").get("value"))  # type: ignore[union-attr]
    i = el.find("inertia")
    g = {k: float(i.get(k, 0.0)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}  # type: ignore[union-attr]
    local = np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]],
                      [g["ixz"], g["iyz"], g["izz"]]])
    inertia = rot @ local @ rot.T  # about the COM, in the link's axes
    return Inertial(mass, xyz, tuple(tuple(float(v) for v in row) for row in inertia))  # type: ignore[arg-type]


def spec_from_urdf(path: Path | str, name: str, kp_of: dict[str, float] | None = None,
                   armature_of: dict[str, float] | None = None,
                   extra_frames: dict[str, tuple[str, tuple[float, float, float]]] | None = None,
                   sites: dict[str, str] | None = None) -> RobotSpec:
    """The URDF's tree as a ``RobotSpec``; ``extra_frames`` adds massless frames (name -> parent
    link, xyz), ``sites`` names a sensor site at some of them (site -> frame)."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise InputError(f"{path}: cannot read the URDF ({exc})") from exc
    links = {el.get("name"): el for el in root.findall("link")}
    joints = root.findall("joint")
    parent_of: dict[str, ET.Element] = {}
    for j in joints:
        parent_of[j.find("child").get("link")] = j  # type: ignore[union-attr]
    roots = [n for n in links if n not in parent_of]
    if len(roots) != 1:
        raise InputError(f"{path}: expected one root link, found {roots}")
    children: dict[str, list[str]] = {}
    for child, j in parent_of.items():
        children.setdefault(j.find("parent").get("link"), []).append(child)  # type: ignore[union-attr]
    order: list[str] = []
    stack = [roots[0]]
    while stack:
        n = stack.pop(0)
        order.append(n)
        stack = children.get(n, []) + stack  # depth first, in file order
    specs: list[LinkSpec] = []
    for n in order:
        cad = _inertial(links[n])
        j = parent_of.get(n)
        if j is None:
            specs.append(LinkSpec(name=n, cad=cad))
            continue
        origin = j.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, 3)
        rpy = _floats(origin.get("rpy") if origin is not None else None, 3)
        parent = j.find("parent").get("link")  # type: ignore[union-attr]
        kind = j.get("type")
        if kind in _MOVING:
            jname = str(j.get("name"))
            lim = j.find("limit")
            get = (lambda k, d: float(lim.get(k, d))) if lim is not None else (lambda k, d: d)  # noqa: E731
            axis = _floats(j.find("axis").get("xyz") if j.find("axis") is not None else None, 3, 0.0)
            arm = (armature_of or {}).get(jname, 0.0)
            specs.append(LinkSpec(name=n, cad=cad, joint=JointSpec(
                jname, str(parent), xyz, axis, get("lower", -np.pi), get("upper", np.pi),  # type: ignore[arg-type]
                get("effort", 0.0), get("velocity", 0.0), (kp_of or {}).get(jname, 0.0),
                Actuator("urdf", rotor_inertia_kgm2=arm, gear_ratio=1.0), rpy)))  # type: ignore[arg-type]
        elif kind == "fixed":
            specs.append(LinkSpec(name=n, cad=cad, fixed_parent=str(parent), fixed_origin=xyz,  # type: ignore[arg-type]
                                  fixed_rpy=rpy))  # type: ignore[arg-type]
        else:
            raise InputError(f"{path}: joint {j.get('name')!r} of type {kind!r} is not supported")
    zero = Inertial(0.0, (0.0, 0.0, 0.0), ((0.0, 0.0, 0.0),) * 3)
    for frame, (parent, xyz) in (extra_frames or {}).items():
        specs.append(LinkSpec(name=frame, cad=zero, fixed_parent=parent, fixed_origin=xyz))
    spec = RobotSpec(name=name, links=specs,
                     sites=[Site(s, f, (0.0, 0.0, 0.0)) for s, f in (sites or {}).items()])
    spec.validate()
    return spec


def urdf_with_extra_frames(urdf: str, extra_frames: dict[str, tuple[str, tuple[float, float, float]]]
                           ) -> str:
    """The URDF text with massless fixed frames appended (sole centres the URDF does not have)."""
    if not extra_frames:
        return urdf
    parts = []
    for name, (parent, xyz) in extra_frames.items():
        x, y, z = (repr(float(v)) for v in xyz)
        parts.append(f'  <link name="{name}"/>\n  <joint name="{name}_fixed" type="fixed">'
                     f'<parent link="{parent}"/><child link="{name}"/>'
                     f'<origin xyz="{x} {y} {z}" rpy="0 0 0"/></joint>\n')
    head, tail = urdf.rsplit("</robot>", 1)
    return head + "".join(parts) + "</robot>" + tail


def kinematic_urdf(urdf: str) -> str:
    """The URDF text without its links' visual and collision shapes: the tree, the joints and the
    inertials. placo loads every mesh a URDF names (the G1's: 2.1 s against 5 ms without them),
    and neither the IK nor the COM checks read a shape."""
    root = ET.fromstring(urdf)
    for link in root.findall("link"):
        for shape in link.findall("visual") + link.findall("collision"):
            link.remove(shape)
    return ET.tostring(root, encoding="unicode")


def urdf_with_inertials(urdf: str, inertials: dict[str, Inertial]) -> str:
    """The URDF text with the given links' inertials replaced (COM and inertia in link axes)."""
    root = ET.fromstring(urdf)
    for link in root.findall("link"):
        name = link.get("name")
        if name not in inertials:
            continue
        new = inertials[name]
        old = link.find("inertial")
        if old is not None:
            link.remove(old)
        el = ET.Element("inertial")
        i = new.inertia_matrix()
        ET.SubElement(el, "origin", xyz=" ".join(repr(float(c)) for c in new.com), rpy="0 0 0")
        ET.SubElement(el, "mass", value=repr(float(new.mass)))
        ET.SubElement(el, "inertia", ixx=repr(float(i[0, 0])), ixy=repr(float(i[0, 1])),
                      ixz=repr(float(i[0, 2])), iyy=repr(float(i[1, 1])), iyz=repr(float(i[1, 2])),
                      izz=repr(float(i[2, 2])))
        link.insert(0, el)
    ET.indent(root, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
