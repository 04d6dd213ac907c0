"""Write a ``RobotSpec`` as URDF, MJCF and trimesh visual meshes.

Both formats are written from the same tree so pinocchio and MuJoCo see identical kinematics and,
for the same mass model, identical inertials. MJCF conventions (DESIGN.md): radians, explicit inertia
on every body, robot self-collision off (``contype 0``), feet/seat/floor contacts on.
"""
from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from solvers.quat import xyzw_to_wxyz
from solvers.robot.spec import Geom, Inertial, LinkSpec, MassModel, RobotSpec

# Contact bits: the floor has contype 1, the chair contype 2. A robot geom's conaffinity says what
# it may touch; robot geoms have contype 0, so they never touch each other.
FLOOR_BIT = 1
CHAIR_BIT = 2
# The command may lead the joint range by the velocity feed-forward (kv/kp x joint speed).
CTRL_LEAD_MARGIN_RAD = 1.0
# Contact spring time constant, in simulation steps. MuJoCo resolves a contact only if its time
# constant is at least 2 steps; at exactly 2 the soles chattered at about 24 Hz against the ankle PD.
# Four steps (8 ms at 2 ms) leaves the spring several steps to act and removes that chatter; the
# softer spring sinks about 4x deeper, still a few hundredths of a millimetre seated.
CONTACT_TIME_CONSTANT_STEPS = 4.0
_CONAFFINITY = {"floor": FLOOR_BIT, "floor_chair": FLOOR_BIT | CHAIR_BIT}


def _f(x: float) -> str:
    # Fixed, repr-exact formatting so regeneration is byte-identical and parsers agree to 1e-16.
    return repr(float(x))


def _v(xs) -> str:
    return " ".join(_f(x) for x in xs)


def _rpy(rpy) -> str:
    # Generated robots have unrotated joints; their files keep the plain "0 0 0".
    return "0 0 0" if not any(rpy) else _v(rpy)


def _quat_attr(rpy) -> str:
    if not any(rpy):
        return ""
    from scipy.spatial.transform import Rotation

    return f' quat="{_v(xyzw_to_wxyz(Rotation.from_euler("xyz", rpy).as_quat()))}"'


# ---------------------------------------------------------------- meshes
def link_mesh(link: LinkSpec) -> trimesh.Trimesh | None:
    """One visual mesh per link: the union (concatenation) of its shapes."""
    import trimesh  # only the mesh writers need it; the simulation imports this module

    parts = [_geom_mesh(g) for g in link.geoms]
    parts = [p for p in parts if p is not None]
    if not parts:
        return None
    mesh = trimesh.util.concatenate(parts)
    color = np.asarray(link.geoms[0].rgba) * 255
    mesh.visual.face_colors = np.tile(color.astype(np.uint8), (len(mesh.faces), 1))
    return mesh


def _geom_mesh(g: Geom) -> trimesh.Trimesh | None:
    import trimesh  # only the mesh writers need it; the simulation imports this module

    if g.kind == "box":
        m = trimesh.creation.box(extents=g.size)
        m.apply_translation(g.pos)
        return m
    if g.kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=2, radius=g.size[0])
        m.apply_translation(g.pos)
        return m
    if g.kind == "capsule":
        start, end = np.asarray(g.pos, float), np.asarray(g.end, float)
        axis = end - start
        length = float(np.linalg.norm(axis))
        m = trimesh.creation.capsule(height=length, radius=g.size[0], count=[16, 8])
        # trimesh capsules run along +z from 0 to height; orient and move them.
        transform = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], axis / length)
        m.apply_transform(transform)
        m.apply_translation(start)
        return m
    return None


def write_meshes(spec: RobotSpec, mesh_dir: Path) -> dict[str, str]:
    """Write ``<link>.stl`` files; returns link name -> file name."""
    import trimesh  # only the mesh writers need it; the simulation imports this module

    mesh_dir.mkdir(parents=True, exist_ok=True)
    written: dict[str, str] = {}
    for link in spec.links:
        mesh = link_mesh(link)
        if mesh is None:
            continue
        name = f"{link.name}.stl"
        data = trimesh.exchange.stl.export_stl(mesh)
        (mesh_dir / name).write_bytes(data)
        written[link.name] = name
    return written


# ---------------------------------------------------------------- URDF
def urdf_string(spec: RobotSpec, mass_model: MassModel, mesh_files: dict[str, str] | None = None,
                mesh_prefix: str = "meshes/") -> str:
    """URDF of the tree with the chosen mass model. The root link is free (no world joint)."""
    lines = ['<?xml version="1.0"?>', f"<robot name={quoteattr(spec.name)}>"]
    for link in spec.links:
        lines.extend(_urdf_link(link, link.inertial(mass_model), mesh_files, mesh_prefix))
    for link in spec.links[1:]:
        lines.extend(_urdf_joint(link))
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def _urdf_link(link: LinkSpec, inertial: Inertial, mesh_files, mesh_prefix) -> list[str]:
    i = inertial.inertia_matrix()
    out = [
        f"  <link name={quoteattr(link.name)}>",
        "    <inertial>",
        f'      <origin xyz="{_v(inertial.com)}" rpy="0 0 0"/>',
        f'      <mass value="{_f(inertial.mass)}"/>',
        f'      <inertia ixx="{_f(i[0, 0])}" ixy="{_f(i[0, 1])}" ixz="{_f(i[0, 2])}" '
        f'iyy="{_f(i[1, 1])}" iyz="{_f(i[1, 2])}" izz="{_f(i[2, 2])}"/>',
        "    </inertial>",
    ]
    if mesh_files and link.name in mesh_files:
        out += [
            "    <visual>",
            '      <origin xyz="0 0 0" rpy="0 0 0"/>',
            f'      <geometry><mesh filename="{mesh_prefix}{mesh_files[link.name]}"/></geometry>',
            "    </visual>",
        ]
    out.append("  </link>")
    return out


def _urdf_joint(link: LinkSpec) -> list[str]:
    if link.joint is None:
        return [
            f'  <joint name={quoteattr(link.name + "_fixed")} type="fixed">',
            f"    <parent link={quoteattr(str(link.fixed_parent))}/>",
            f"    <child link={quoteattr(link.name)}/>",
            f'    <origin xyz="{_v(link.fixed_origin)}" rpy="{_rpy(link.fixed_rpy)}"/>',
            "  </joint>",
        ]
    j = link.joint
    return [
        f'  <joint name={quoteattr(j.name)} type="revolute">',
        f"    <parent link={quoteattr(j.parent)}/>",
        f"    <child link={quoteattr(link.name)}/>",
        f'    <origin xyz="{_v(j.origin)}" rpy="{_rpy(j.rpy)}"/>',
        f'    <axis xyz="{_v(j.axis)}"/>',
        f'    <limit lower="{_f(j.lower)}" upper="{_f(j.upper)}" effort="{_f(j.effort)}" '
        f'velocity="{_f(j.velocity)}"/>',
        "  </joint>",
    ]


# ---------------------------------------------------------------- MJCF
def mjcf_string(spec: RobotSpec, mass_model: MassModel, timestep: float = 0.002,
                damping_ratio_time: float = 0.08) -> str:
    """MJCF of the robot on a floor, with a free base, position actuators and sole F/T sensors.

    Actuator ``kv`` = ``damping_ratio_time * kp`` (N m s/rad): an explicit damping, because MuJoCo's
    ``dampratio`` is computed from the inertia at qpos0 and under-damps the robot in stance. Each
    joint's armature is its actuator's reflected inertia. Damping set instead from that inertia
    alone (2 zeta sqrt(kp armature), zeta 1-3) left the whole-body sway after standing
    under-damped, and the COP spent far less of the stance inside the feet; with the large drives'
    armature the velocity loop's own time constant, armature / kv, stays above one 2 ms step.
    Contacts use ``solref`` = CONTACT_TIME_CONSTANT_STEPS x ``timestep``, critically damped.
    """
    lines = [
        f"<mujoco model={quoteattr(spec.name)}>",
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'  <option timestep="{_f(timestep)}" integrator="implicitfast" cone="elliptic"/>',
        '  <size memory="20M"/>',
        "  <visual><global offwidth=\"1280\" offheight=\"720\"/></visual>",
        "  <default>",
        '    <geom contype="0" conaffinity="0" condim="3" friction="1.0 0.02 0.001" '
        f'solref="{_f(CONTACT_TIME_CONSTANT_STEPS * timestep)} 1" solimp="0.95 0.99 0.001"/>',
        "  </default>",
        "  <worldbody>",
        f'    <geom name="floor" type="plane" size="5 5 0.1" contype="{FLOOR_BIT}" conaffinity="0" '
        'rgba="0.85 0.86 0.88 1"/>',
        '    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>',
    ]
    lines.extend(_mjcf_body(spec, spec.root, mass_model, indent=4, is_root=True))
    lines.append("  </worldbody>")
    lines.append("  <actuator>")
    for j in spec.joints:
        kv = damping_ratio_time * j.kp
        lines.append(
            f'    <position name={quoteattr(j.name)} joint={quoteattr(j.name)} kp="{_f(j.kp)}" '
            f'kv="{_f(kv)}" forcerange="{_f(-j.effort)} {_f(j.effort)}" '
            f'ctrlrange="{_f(j.lower - CTRL_LEAD_MARGIN_RAD)} {_f(j.upper + CTRL_LEAD_MARGIN_RAD)}"/>'
        )
    lines.append("  </actuator>")
    lines.append("  <sensor>")
    for site in spec.sites:
        lines.append(f'    <force name={quoteattr(site.name + "_force")} site={quoteattr(site.name)}/>')
        lines.append(f'    <torque name={quoteattr(site.name + "_torque")} site={quoteattr(site.name)}/>')
    lines.append(f'    <subtreecom name="com" body={quoteattr(spec.root.name)}/>')
    lines.append("  </sensor>")
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


def _mjcf_body(spec: RobotSpec, link: LinkSpec, mass_model: MassModel, indent: int,
               is_root: bool = False) -> list[str]:
    pad = " " * indent
    inertial = link.inertial(mass_model)
    i = inertial.inertia_matrix()
    out = [f"{pad}<body name={quoteattr(link.name)} pos=\"{_v(link.origin)}\"{_quat_attr(link.rpy)}>"]
    if is_root:
        out.append(f'{pad}  <freejoint name="root"/>')
    elif link.joint is not None:
        j = link.joint
        out.append(
            f"{pad}  <joint name={quoteattr(j.name)} axis=\"{_v(j.axis)}\" "
            f'range="{_f(j.lower)} {_f(j.upper)}" armature="{_f(j.armature)}" damping="0.5"/>'
        )
    out.append(
        f'{pad}  <inertial pos="{_v(inertial.com)}" mass="{_f(inertial.mass)}" '
        f'fullinertia="{_f(i[0, 0])} {_f(i[1, 1])} {_f(i[2, 2])} {_f(i[0, 1])} {_f(i[0, 2])} {_f(i[1, 2])}"/>'
    )
    for k, g in enumerate(link.geoms):
        out.append(pad + "  " + _mjcf_geom(f"{link.name}_g{k}", g))
    for site in spec.sites:
        if site.link == link.name:
            out.append(f'{pad}  <site name={quoteattr(site.name)} pos="{_v(site.pos)}" size="0.01"/>')
    for child in spec.children(link.name):
        out.extend(_mjcf_body(spec, child, mass_model, indent + 2))
    out.append(f"{pad}</body>")
    return out


def _mjcf_geom(name: str, g: Geom) -> str:
    conaff = _CONAFFINITY.get(g.contact, 0)
    # Visual-only shapes go to group 1 so viewers can hide them; contact shapes stay in group 0.
    group = 0 if conaff else 1
    common = (f'name={quoteattr(name)} contype="0" conaffinity="{conaff}" group="{group}" '
              f'rgba="{_v(g.rgba)}"')
    if g.kind == "box":
        half = [s / 2 for s in g.size]
        return f'<geom type="box" size="{_v(half)}" pos="{_v(g.pos)}" {common}/>'
    if g.kind == "sphere":
        return f'<geom type="sphere" size="{_f(g.size[0])}" pos="{_v(g.pos)}" {common}/>'
    return (f'<geom type="capsule" size="{_f(g.size[0])}" fromto="{_v(g.pos)} {_v(g.end)}" '
            f"{common}/>")
