"""A URDF drawn in viser without trimesh or yourdfpy.

viser's ``ViserUrdf`` imports trimesh (about half a second, with scipy) and re-encodes every mesh
through trimesh's GLB exporter; on the studio's start path that was the largest single import.
This module reads the URDF's links, joints and visuals itself (binary or ASCII STL, box, cylinder,
sphere), merges each link's visuals into one mesh and poses the links by forward kinematics.

It draws exactly what ``ViserUrdf`` drew: without a colour override each link goes as a GLB
holding positions, triangles and (when the URDF gives colours) vertex colours, with no material
and no normals, so the page's glTF loader picks the same default, flat-shaded material; with an
override each link goes as a simple mesh of that colour.
"""
from __future__ import annotations

import json
import os
import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import viser
from viser import transforms as tf

from solvers.errors import InputError
from solvers.quat import matrix_to_quat_wxyz, quat_multiply_wxyz

CYLINDER_SECTIONS = 32  # trimesh's default, so primitives look as they did
SPHERE_SUBDIVISIONS = 3
_MOVING = ("revolute", "continuous", "prismatic")


@dataclass
class LinkMesh:
    """One link's visuals merged, in the link's frame."""

    vertices: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) uint32
    colors: np.ndarray | None  # (V, 4) uint8, or None when the URDF gives no colour


@dataclass
class Joint:
    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) parent link -> joint frame at q = 0
    axis: np.ndarray  # (3,) unit
    mimic: tuple[str, float, float] | None = None  # (joint, multiplier, offset)


@dataclass
class UrdfModel:
    path: Path
    root: str
    joints: list[Joint]  # parents before children
    actuated_joint_names: tuple[str, ...]  # in file order, as yourdfpy and ViserUrdf give them
    meshes: dict[str, LinkMesh] = field(default_factory=dict)


# ----------------------------------------------------------------------------------------------
# Reading


def read_urdf(path: Path) -> UrdfModel:
    """Links, joints and merged visual meshes of a URDF file."""
    path = Path(path)
    try:
        root_el = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise InputError(f"{path}: cannot read the URDF ({exc})") from None
    materials = {m.get("name"): _rgba(m) for m in root_el.findall("material")}
    links = [el.get("name") for el in root_el.findall("link")]
    joints = [_joint(el, path) for el in root_el.findall("joint")]
    children = {j.child for j in joints}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise InputError(f"{path}: expected one root link, found {len(roots)} ({', '.join(roots[:5])})")
    actuated = tuple(j.name for j in joints if j.kind in _MOVING and j.mimic is None)
    model = UrdfModel(path, roots[0], _ordered(joints, roots[0], path), actuated)
    for el in root_el.findall("link"):
        parts = [p for v in el.findall("visual") if (p := _visual(v, path, materials)) is not None]
        if parts:
            model.meshes[el.get("name")] = _merge(parts)
    return model


def _floats(text: str | None, n: int, default: float = 0.0) -> np.ndarray:
    if text is None:
        return np.full(n, default)
    values = np.array([float(x) for x in text.split()])
    if values.shape != (n,):
        raise ValueError(f"expected {n} numbers, got {text!r}")
    return values


def _origin(el: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    if el is None:
        return T
    x, y, z = _floats(el.get("xyz"), 3)
    roll, pitch, yaw = _floats(el.get("rpy"), 3)
    T[:3, :3] = tf.SO3.from_rpy_radians(roll, pitch, yaw).as_matrix()
    T[:3, 3] = (x, y, z)
    return T


def _rgba(material: ET.Element | None) -> np.ndarray | None:
    color = material.find("color") if material is not None else None
    if color is None or color.get("rgba") is None:
        return None
    # As trimesh converts: scale to 0-255 and truncate.
    return (np.clip(_floats(color.get("rgba"), 4), 0.0, 1.0) * 255).astype(np.uint8)


def _joint(el: ET.Element, path: Path) -> Joint:
    name = el.get("name", "?")
    try:
        axis = _floats(el.find("axis").get("xyz") if el.find("axis") is not None else "1 0 0", 3)
        norm = float(np.linalg.norm(axis))
        mimic_el = el.find("mimic")
        mimic = None if mimic_el is None else (mimic_el.get("joint"), float(mimic_el.get("multiplier", 1.0)),
                                              float(mimic_el.get("offset", 0.0)))
        return Joint(name, el.get("type", "fixed"), el.find("parent").get("link"), el.find("child").get("link"),
                     _origin(el.find("origin")), axis / norm if norm > 0 else np.array([1.0, 0.0, 0.0]), mimic)
    except (AttributeError, ValueError) as exc:
        raise InputError(f"{path}: joint {name!r} is malformed ({exc})") from None


def _ordered(joints: list[Joint], root: str, path: Path) -> list[Joint]:
    by_parent: dict[str, list[Joint]] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    out, todo = [], [root]
    while todo:
        for j in by_parent.get(todo.pop(), []):
            out.append(j)
            todo.append(j.child)
    if len(out) != len(joints):
        raise InputError(f"{path}: {len(joints) - len(out)} joints are not connected to the root link {root!r}")
    return out


def _visual(el: ET.Element, path: Path, materials: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | None:
    geom = el.find("geometry")
    if geom is None or len(geom) == 0:
        return None
    shape = geom[0]
    if shape.tag == "mesh":
        vertices, faces = read_mesh(resolve_mesh(shape.get("filename", ""), path))
        vertices = vertices * _floats(shape.get("scale"), 3, 1.0)
    elif shape.tag == "box":
        vertices, faces = box(_floats(shape.get("size"), 3))
    elif shape.tag == "cylinder":
        vertices, faces = cylinder(float(shape.get("radius")), float(shape.get("length")))
    elif shape.tag == "sphere":
        vertices, faces = icosphere(SPHERE_SUBDIVISIONS, float(shape.get("radius")))
    else:
        return None
    T = _origin(el.find("origin"))
    vertices = vertices @ T[:3, :3].T + T[:3, 3]
    mat = el.find("material")
    rgba = _rgba(mat)
    if rgba is None and mat is not None:
        rgba = materials.get(mat.get("name"))
    return vertices, faces, rgba


def _merge(parts: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]]) -> LinkMesh:
    verts, faces, colors, offset = [], [], [], 0
    coloured = any(c is not None for _, _, c in parts)
    for v, f, c in parts:
        verts.append(v)
        faces.append(f + offset)
        if coloured:
            # The glTF default material is white: an uncoloured part keeps its look.
            colors.append(np.tile(c if c is not None else np.full(4, 255, np.uint8), (len(v), 1)))
        offset += len(v)
    return LinkMesh(np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.uint32),
                    np.concatenate(colors).astype(np.uint8) if coloured else None)


def resolve_mesh(filename: str, urdf_path: Path) -> Path:
    """A mesh reference (``package://``, ``file://``, relative or absolute) as a file."""
    rel = filename
    for scheme in ("package://", "file://"):
        if rel.startswith(scheme):
            rel = rel[len(scheme):]
    candidates = [Path(rel)] if Path(rel).is_absolute() else []
    bases = [urdf_path.parent, *urdf_path.parent.parents]
    bases += [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    tail = Path(*Path(rel).parts[1:]) if len(Path(rel).parts) > 1 else None
    for base in bases:
        candidates.append(base / rel)
        if tail is not None:
            candidates.append(base / tail)  # package name dropped: the package's own folder
    for c in candidates:
        if c.is_file():
            return c
    raise InputError(f"{urdf_path}: mesh {filename!r} not found")


def read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (merged where identical) and triangles of an STL file."""
    if path.suffix.lower() != ".stl":
        raise InputError(f"{path}: only STL meshes are supported for drawing")
    data = path.read_bytes()
    tris = _stl_binary(data)
    if tris is None:
        tris = _stl_ascii(data, path)
    flat = tris.reshape(-1, 3).astype(np.float64)
    # Vertices within 1e-8 m are one, as trimesh merges them.
    _, first, inverse = np.unique(np.round(flat, 8), axis=0, return_index=True, return_inverse=True)
    return flat[first], inverse.reshape(-1, 3).astype(np.uint32)


def _stl_binary(data: bytes) -> np.ndarray | None:
    if len(data) < 84:
        return None
    n = struct.unpack_from("<I", data, 80)[0]
    if len(data) != 84 + 50 * n:
        return None  # an ASCII file, or a truncated binary one
    rec = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                        count=n, offset=84)
    return rec["v"].copy()


def _stl_ascii(data: bytes, path: Path) -> np.ndarray:
    words = data.decode("ascii", errors="replace").split()
    try:
        coords = [[float(words[i + k]) for k in (1, 2, 3)] for i, w in enumerate(words) if w == "vertex"]
    except (ValueError, IndexError):
        raise InputError(f"{path}: not a readable STL file") from None
    if not coords or len(coords) % 3:
        raise InputError(f"{path}: not a readable STL file")
    return np.array(coords, dtype=np.float32).reshape(-1, 3, 3)


# ----------------------------------------------------------------------------------------------
# Primitives, built as trimesh builds them


def box(size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]) * size
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], np.uint32)
    return v, faces


def cylinder(radius: float, length: float, sections: int = CYLINDER_SECTIONS) -> tuple[np.ndarray, np.ndarray]:
    a = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    ring = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    v = np.vstack([np.column_stack([ring, np.full(sections, -length / 2)]),
                   np.column_stack([ring, np.full(sections, length / 2)]),
                   [[0.0, 0.0, -length / 2], [0.0, 0.0, length / 2]]])
    i = np.arange(sections)
    j = (i + 1) % sections
    bottom, top = 2 * sections, 2 * sections + 1
    faces = np.vstack([np.column_stack([i, j, j + sections]), np.column_stack([i, j + sections, i + sections]),
                       np.column_stack([np.full(sections, bottom), j, i]),
                       np.column_stack([np.full(sections, top), i + sections, j + sections])])
    return v, faces.astype(np.uint32)


def icosphere(subdivisions: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """An icosahedron subdivided ``subdivisions`` times and projected onto the sphere."""
    t = (1.0 + 5 ** 0.5) / 2.0
    v = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
         [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
         [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
         [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    verts = [np.array(p, float) for p in v]
    faces = f
    for _ in range(subdivisions):
        mid: dict[tuple[int, int], int] = {}

        def middle(a: int, b: int) -> int:
            key = (min(a, b), max(a, b))
            if key not in mid:
                mid[key] = len(verts)
                verts.append((verts[a] + verts[b]) / 2.0)
            return mid[key]

        nxt = []
        for a, b, c in faces:
            ab, bc, ca = middle(a, b), middle(b, c), middle(c, a)
            nxt += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        faces = nxt
    out = np.array(verts)
    out *= radius / np.linalg.norm(out, axis=1, keepdims=True)
    return out, np.array(faces, np.uint32)


# ----------------------------------------------------------------------------------------------
# GLB, as trimesh exported these meshes


def uniform_rgba(mesh: LinkMesh) -> np.ndarray | None:
    """The link's one colour (RGBA, uint8; white when the URDF gives none), or None if its parts
    have different colours."""
    if mesh.colors is None or len(mesh.colors) == 0:
        return np.full(4, 255, np.uint8)
    first = mesh.colors[0]
    return np.asarray(first, np.uint8) if bool(np.all(mesh.colors == first)) else None


def glb_bytes(mesh: LinkMesh) -> bytes:
    """A one-mesh glTF binary: indices, positions and optional normalised RGBA vertex colours."""
    views, accessors, chunks, offset = [], [], [], 0

    def add(data: bytes, accessor: dict) -> int:
        nonlocal offset
        pad = (-len(data)) % 4
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(data)})
        accessors.append({**accessor, "bufferView": len(views) - 1})
        chunks.append(data + b"\0" * pad)
        offset += len(data) + pad
        return len(accessors) - 1

    faces = np.ascontiguousarray(mesh.faces, dtype="<u4")
    verts = np.ascontiguousarray(mesh.vertices, dtype="<f4")
    indices = add(faces.tobytes(), {"componentType": 5125, "type": "SCALAR", "count": int(faces.size),
                                    "max": [int(faces.max())], "min": [int(faces.min())]})
    attributes = {"POSITION": add(verts.tobytes(), {"componentType": 5126, "type": "VEC3",
                                                    "count": len(verts), "max": verts.max(0).tolist(),
                                                    "min": verts.min(0).tolist()})}
    if mesh.colors is not None:
        cols = np.ascontiguousarray(mesh.colors, dtype=np.uint8)
        attributes["COLOR_0"] = add(cols.tobytes(), {"componentType": 5121, "normalized": True,
                                                     "type": "VEC4", "count": len(cols)})
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": attributes, "indices": indices, "mode": 4,
                                       "material": 0}]}],
           # glTF's default material is a rough metal, which is black without an environment map
           # (the studio has none: it costs seconds of shader work on a software renderer).
           "materials": [{"pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 0.8}}],
           "accessors": accessors, "bufferViews": views, "buffers": [{"byteLength": offset}]}
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * ((-len(js)) % 4)
    binary = b"".join(chunks)
    total = 12 + 8 + len(js) + 8 + len(binary)
    return (struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(js), b"JSON") + js
            + struct.pack("<I4s", len(binary), b"BIN\0") + binary)


# ----------------------------------------------------------------------------------------------
# Drawing


def joint_values(model: UrdfModel, q: dict[str, float]) -> dict[str, float]:
    """Every moving joint's value from the actuated ones (mimic joints follow theirs; rad, m)."""
    out = {}
    for j in model.joints:
        if j.kind not in _MOVING:
            continue
        if j.mimic is not None:
            src, mult, off = j.mimic
            out[j.name] = mult * float(q.get(src, 0.0)) + off
        else:
            out[j.name] = float(q.get(j.name, 0.0))
    return out


def joint_transform(j: Joint, value: float) -> np.ndarray:
    """Parent link -> child link at joint value ``value``."""
    T = np.eye(4)
    if j.kind in ("revolute", "continuous"):
        T[:3, :3] = tf.SO3.exp(j.axis * value).as_matrix()
    elif j.kind == "prismatic":
        T[:3, 3] = j.axis * value
    return j.origin @ T


def link_poses(model: UrdfModel, q: dict[str, float]) -> dict[str, np.ndarray]:
    """Each link's pose in the root link's frame."""
    values = joint_values(model, q)
    poses = {model.root: np.eye(4)}
    for j in model.joints:
        poses[j.child] = poses[j.parent] @ joint_transform(j, values.get(j.name, 0.0))
    return poses


@dataclass
class _JointFrames:
    """The scene frames of one kind of moving joint, with what posing them needs."""

    frames: list[int]  # index into UrdfView._frames
    names: list[str]
    axes: np.ndarray  # (n, 3): the joint axis, in the joint frame for turning joints and in the
    # parent link's frame (the origin's rotation applied) for sliding ones
    origin_wxyz: np.ndarray  # (n, 4)
    origin_xyz: np.ndarray  # (n, 3)
    sent: np.ndarray | None = None  # what the frames were last given (wxyz or position rows)

    @staticmethod
    def of(model: UrdfModel, kinds: tuple[str, ...]) -> _JointFrames:
        picked = [(k, j) for k, j in enumerate(model.joints) if j.kind in kinds]
        origins = [j.origin for _, j in picked]
        slide = kinds == ("prismatic",)
        axes = [(T[:3, :3] @ j.axis) if slide else j.axis for T, (_, j) in zip(origins, picked)]
        return _JointFrames([k for k, _ in picked], [j.name for _, j in picked],
                            np.array(axes, float).reshape(-1, 3),
                            matrix_to_quat_wxyz(np.array([T[:3, :3] for T in origins]).reshape(-1, 3, 3)),
                            np.array([T[:3, 3] for T in origins], float).reshape(-1, 3))

    def changed(self, rows: np.ndarray) -> np.ndarray:
        """Indices of the rows that differ from what was last sent; remembers ``rows``."""
        idx = np.arange(len(rows)) if self.sent is None else \
            np.flatnonzero(np.any(np.abs(rows - self.sent) > 1e-12, axis=1))
        self.sent = rows
        return idx


class UrdfView:
    """The robot's links under ``root_node_name``: one frame per joint, one mesh per link."""

    def __init__(self, server: viser.ViserServer, urdf: UrdfModel | Path, root_node_name: str = "/",
                 mesh_color_override: tuple[float, float, float] | None = None) -> None:
        self.model = urdf if isinstance(urdf, UrdfModel) else read_urdf(urdf)
        scene = server.scene
        root = (root_node_name.rstrip("/") + "/visual").replace("//", "/")
        self._root = scene.add_frame(root, show_axes=False)
        node = {self.model.root: root}
        self._frames: list[viser.FrameHandle] = []
        for j in self.model.joints:
            node[j.child] = f"{node[j.parent]}/{j.child}"
            T = j.origin
            self._frames.append(scene.add_frame(node[j.child], show_axes=False, position=T[:3, 3],
                                                wxyz=tf.SO3.from_matrix(T[:3, :3]).wxyz))
        self._meshes: list[viser.SceneNodeHandle] = []
        for link, mesh in self.model.meshes.items():
            name = f"{node[link]}/{link}.visual"
            rgba = uniform_rgba(mesh) if mesh_color_override is None else None
            if mesh_color_override is None and rgba is None:
                # Parts of different colours: per-vertex colours, which only the glTF path carries.
                self._meshes.append(scene.add_glb(name, glb_bytes(mesh)))
                continue
            # One colour: a plain mesh. The page builds it directly, where each glTF is a parse
            # of its own (0.2-0.3 s of the first robot frame for 34 links on a software
            # renderer). Flat-shaded, as the glTF links are drawn: the same shader program.
            color = mesh_color_override if mesh_color_override is not None else tuple(int(c) for c in rgba[:3])
            opacity = None if rgba is None or rgba[3] == 255 else float(rgba[3]) / 255.0
            self._meshes.append(scene.add_mesh_simple(name, mesh.vertices, mesh.faces, color=color,
                                                      opacity=opacity, flat_shading=True))
        self._actuated = self.model.actuated_joint_names
        self._turning = _JointFrames.of(self.model, ("revolute", "continuous"))
        self._sliding = _JointFrames.of(self.model, ("prismatic",))

    def get_actuated_joint_names(self) -> tuple[str, ...]:
        return self._actuated

    def update_cfg(self, cfg: np.ndarray) -> None:
        """Joint values in ``get_actuated_joint_names()`` order (rad, m).

        A joint's frame is its origin, then the joint's own motion: a revolute joint only turns it
        (``origin_wxyz * exp(axis * q)``), a prismatic one only moves it along the axis. All frames
        are posed at once, and only what changed is sent (on a weight change a redraw is this).
        """
        values = joint_values(self.model, dict(zip(self._actuated, np.asarray(cfg, float))))
        t = self._turning
        if t.frames:
            half = 0.5 * np.array([values[n] for n in t.names])
            turn = np.column_stack([np.cos(half), np.sin(half)[:, None] * t.axes])
            wxyz = quat_multiply_wxyz(t.origin_wxyz, turn)
            for i in t.changed(wxyz):
                self._frames[t.frames[i]].wxyz = wxyz[i]
        m = self._sliding
        if m.frames:
            position = m.origin_xyz + np.array([values[n] for n in m.names])[:, None] * m.axes
            for i in m.changed(position):
                self._frames[m.frames[i]].position = position[i]

    def remove(self) -> None:
        # Children go with their frame.
        self._root.remove()
