"""The studio's own URDF drawer against yourdfpy (what viser's ViserUrdf drew with)."""
from __future__ import annotations

import json
import struct
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from solvers.errors import InputError
from solvers.robot.registry import load_robot
from studio.urdf_view import glb_bytes, link_poses, read_mesh, read_urdf


def _yourdfpy(path: Path):
    yourdfpy = pytest.importorskip("yourdfpy")
    return yourdfpy.URDF.load(path, build_scene_graph=True, load_meshes=True,
                              filename_handler=partial(yourdfpy.filename_handler_magic, dir=path.parent))


@pytest.mark.parametrize("robot_id", ["cb", "g1"])
def test_links_are_posed_and_shaped_as_yourdfpy_does(robot_id):
    path = load_robot(robot_id).urdf_path
    ref = _yourdfpy(path)
    model = read_urdf(path)
    assert model.actuated_joint_names == tuple(ref.actuated_joint_names)
    rng = np.random.default_rng(0)
    cfg = rng.uniform(-0.8, 0.8, len(ref.actuated_joint_names))
    ref.update_cfg(cfg)
    poses = link_poses(model, dict(zip(model.actuated_joint_names, cfg)))
    scene = ref.scene
    ref_points: dict[str, list[np.ndarray]] = {}
    for geom_name, mesh in scene.geometry.items():
        link = scene.graph.transforms.parents[geom_name]
        T = scene.graph.get(geom_name)[0]  # world <- geometry at this configuration
        ref_points.setdefault(link, []).append(mesh.vertices @ T[:3, :3].T + T[:3, 3])
    assert set(ref_points) == set(model.meshes)
    for link, mesh in model.meshes.items():
        T = poses[link]
        ours = mesh.vertices @ T[:3, :3].T + T[:3, 3]
        theirs = np.concatenate(ref_points[link])
        assert len(ours) == len(theirs), link
        np.testing.assert_allclose(np.sort(ours, axis=0), np.sort(theirs, axis=0), atol=1e-5, err_msg=link)
        assert len(mesh.faces) == sum(len(scene.geometry[g].faces) for g in scene.geometry
                                      if scene.graph.transforms.parents[g] == link)


def test_g1_colours_come_from_its_named_materials():
    model = read_urdf(load_robot("g1").urdf_path)
    colours = {tuple(np.unique(m.colors, axis=0)[0]) for m in model.meshes.values()}
    assert colours == {(51, 51, 51, 255), (178, 178, 178, 255)}
    assert read_urdf(load_robot("cb").urdf_path).meshes["torso"].colors is None


def test_glb_holds_the_mesh():
    mesh = read_urdf(load_robot("cb").urdf_path).meshes["torso"]
    data = glb_bytes(mesh)
    magic, version, total = struct.unpack_from("<4sII", data)
    assert (magic, version, total) == (b"glTF", 2, len(data))
    n_json = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + n_json])
    prim = doc["meshes"][0]["primitives"][0]
    assert doc["accessors"][prim["indices"]]["count"] == mesh.faces.size
    assert doc["accessors"][prim["attributes"]["POSITION"]]["count"] == len(mesh.vertices)
    assert "COLOR_0" not in prim["attributes"]
    # Not glTF's default material (a metal): with no environment map in the page a metal is black.
    assert doc["materials"][prim["material"]]["pbrMetallicRoughness"]["metallicFactor"] == 0.0
    trimesh = pytest.importorskip("trimesh")
    import io

    back = trimesh.load(io.BytesIO(data), file_type="glb", force="mesh", process=False)
    np.testing.assert_allclose(np.sort(back.vertices, axis=0), np.sort(mesh.vertices, axis=0), atol=1e-6)


def test_ascii_stl_reads_like_binary(tmp_path):
    v, f = read_mesh(load_robot("cb").urdf_path.parent / "meshes" / "pelvis.stl")
    lines = ["solid s"]
    for tri in f:
        lines += ["facet normal 0 0 0", "outer loop", *[f"vertex {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v[tri]],
                  "endloop", "endfacet"]
    (tmp_path / "a.stl").write_text("\n".join(lines + ["endsolid s"]))
    v2, f2 = read_mesh(tmp_path / "a.stl")
    np.testing.assert_allclose(v2[f2], v[f], atol=1e-6)


def test_bad_urdf_names_the_file(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot><link name='a'/><link name='b'/></robot>")
    with pytest.raises(InputError, match="bad.urdf.*one root link"):
        read_urdf(bad)
    missing = tmp_path / "m.urdf"
    missing.write_text("<robot><link name='a'><visual><geometry><mesh filename='package://x/none.stl'/>"
                       "</geometry></visual></link></robot>")
    with pytest.raises(InputError, match="m.urdf.*none.stl.*not found"):
        read_urdf(missing)


def test_one_colour_links_are_plain_meshes_and_mixed_ones_glb():
    from studio.urdf_view import LinkMesh, UrdfView, uniform_rgba

    v = np.zeros((6, 3), np.float32)
    f = np.array([[0, 1, 2], [3, 4, 5]], np.uint32)
    grey = np.tile(np.array([178, 178, 178, 255], np.uint8), (6, 1))
    mixed = grey.copy()
    mixed[3:] = (51, 51, 51, 128)
    assert uniform_rgba(LinkMesh(v, f, None)).tolist() == [255, 255, 255, 255]
    assert uniform_rgba(LinkMesh(v, f, grey)).tolist() == [178, 178, 178, 255]
    assert uniform_rgba(LinkMesh(v, f, mixed)) is None

    calls: list[tuple[str, dict]] = []

    class Scene:
        def add_frame(self, name, **kw):
            return object()

        def add_glb(self, name, data, **kw):
            calls.append(("glb", {"name": name}))

        def add_mesh_simple(self, name, vertices, faces, **kw):
            calls.append(("simple", {"name": name, **kw}))

    class Server:
        scene = Scene()

    model = read_urdf(load_robot("g1").urdf_path)
    links = list(model.meshes)
    model.meshes[links[0]] = LinkMesh(v, f, mixed)
    UrdfView(Server(), model, root_node_name="/r")
    kinds = {c[1]["name"].rsplit("/", 1)[1]: c for c in calls}
    assert kinds[f"{links[0]}.visual"][0] == "glb"
    simple = [c for c in calls if c[0] == "simple"]
    assert len(simple) == len(links) - 1
    # G1's two named materials, as the URDF gives them, opaque, and flat-shaded like the glTF links.
    assert {c[1]["color"] for c in simple} == {(51, 51, 51), (178, 178, 178)}
    assert all(c[1]["opacity"] is None and c[1]["flat_shading"] for c in simple)


@pytest.mark.parametrize("robot_id", ["cb", "g1"])
def test_the_drawn_joint_frames_compose_to_the_link_poses(robot_id):
    """UrdfView poses every joint frame at once from the joint values (origin, then the joint's
    own turn or slide); chained down the tree, the frames it sent give ``link_poses``, for a first
    configuration and for a second one where only some joints moved (only those are re-sent)."""
    import viser
    from viser import transforms as tf

    from studio.urdf_view import UrdfView

    path = load_robot(robot_id).urdf_path
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        view = UrdfView(server, path, root_node_name="/robot")
        model = view.model
        rng = np.random.default_rng(1)
        cfg = rng.uniform(-0.8, 0.8, len(model.actuated_joint_names))
        for step in range(2):
            view.update_cfg(cfg)
            expected = link_poses(model, dict(zip(model.actuated_joint_names, cfg)))
            drawn = {model.root: np.eye(4)}
            for k, j in enumerate(model.joints):
                frame = view._frames[k]
                local = tf.SE3.from_rotation_and_translation(tf.SO3(np.asarray(frame.wxyz)),
                                                             np.asarray(frame.position)).as_matrix()
                drawn[j.child] = drawn[j.parent] @ local
            for link, T in expected.items():
                np.testing.assert_allclose(drawn[link], T, atol=1e-9, err_msg=f"{link} at step {step}")
            cfg = cfg.copy()
            cfg[::3] += 0.3
    finally:
        server.stop()
