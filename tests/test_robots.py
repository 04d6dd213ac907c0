"""Any robot is a URDF, an MJCF and one description: no robot's names outside its description, the
G1's two mass models agree between pinocchio and MuJoCo, and a third robot (a renamed, trimmed CB)
runs through the pipeline with no code outside its description."""
from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from solvers.robot.joint_map import JointMap
from solvers.robot.description import PROJECT_ROOT
from solvers.robot.registry import load_robot, robot_ids
from solvers.robot.spec import RobotSpec

# Words that are robot link names *and* the human side's anatomical vocabulary (marker groups,
# body segments): those are not robot knowledge.
HUMAN_VOCABULARY = {"pelvis", "head", "torso"}


def _robot_names(robot_id: str) -> set[str]:
    desc = load_robot(robot_id)
    spec = desc.spec()
    names = {l.name for l in spec.links} | set(spec.joint_names) | {s.name for s in spec.sites}
    names |= set(desc.sole_frames) | set(desc.sole_sites)
    return names - HUMAN_VOCABULARY


def _string_literals(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            out.add(node.value)
        elif isinstance(node, ast.JoinedStr):  # f"{s}_ankle_pitch": the literal parts
            out |= {v.value for v in node.values if isinstance(v, ast.Constant)}
    return out


@pytest.mark.parametrize("robot_id", robot_ids())
def test_no_robot_names_outside_its_description(robot_id):
    names = _robot_names(robot_id)
    fragments = {n.split("_", 1)[1] for n in names if n[:2] in ("l_", "r_")} | \
                {n.split("_", 1)[1] for n in names if n.startswith(("left_", "right_"))}
    descriptions = PROJECT_ROOT / "solvers" / "robot" / "robots"
    hits = []
    for folder in ("solvers", "studio"):
        for path in sorted((PROJECT_ROOT / folder).rglob("*.py")):
            if path.parent == descriptions:
                continue
            for lit in _string_literals(path):
                # "_ankle_pitch" is how f"{side}_ankle_pitch" spells a sided name.
                if lit in names or (lit.startswith("_") and lit[1:] in fragments):
                    hits.append(f"{path.relative_to(PROJECT_ROOT)}: {lit!r}")
    assert not hits, f"{robot_id} names outside its description: {hits}"


def test_the_name_check_sees_a_leak(tmp_path):
    leaky = tmp_path / "leak.py"
    leaky.write_text('JOINT = f"{side}_ankle_pitch"\nLINK = "l_sole"\n')
    lits = _string_literals(leaky)
    assert "_ankle_pitch" in lits and "l_sole" in lits


def test_each_robot_module_registers_itself_and_the_registry_names_none(monkeypatch):
    import pkgutil

    from solvers.robot import registry, robots

    assert robot_ids() == tuple(sorted(m.name for m in pkgutil.iter_modules(robots.__path__)))
    assert not set(robot_ids()) & (_string_literals(Path(registry.__file__)) - {registry.DEFAULT_ROBOT})
    monkeypatch.setitem(registry._FACTORIES, "third", third_robot)
    assert "third" in robot_ids()
    assert load_robot("third").directory == registry.ASSETS_DIR / "robots" / "third"


# ---------------------------------------------------------------- G1: pinocchio vs MuJoCo COM
def _pin_with_extras(desc) -> pin.Model:
    """The CAD URDF's pinocchio model with the true extras added where their links are."""
    model = desc.pin_model("cad")
    for link in desc.spec().links:
        for extra in link.extras:
            frame = model.frames[model.getFrameId(link.name)]
            inertia = pin.Inertia(extra.mass, np.asarray(extra.com), extra.inertia_matrix())
            model.inertias[frame.parentJoint] += frame.placement.act(inertia)
    return model


@pytest.mark.parametrize("mass_model", ["cad", "true"])
def test_g1_pinocchio_and_mujoco_com_agree(mass_model):
    desc = load_robot("g1")
    pin_model = desc.pin_model("cad") if mass_model == "cad" else _pin_with_extras(desc)
    mj_model = desc.mj_spec(mass_model).compile()
    data = mujoco.MjData(mj_model)
    jmap = JointMap.build(pin_model, mj_model)
    assert len(jmap.names) == 29
    pdata = pin_model.createData()
    rng = np.random.default_rng(3)
    root = mj_model.body(desc.root_link).id
    assert abs(mj_model.body_subtreemass[root] - pin.computeTotalMass(pin_model)) < 1e-9
    for _ in range(25):
        q = pin.randomConfiguration(pin_model, -np.ones(pin_model.nq), np.ones(pin_model.nq))
        q[3:7] /= np.linalg.norm(q[3:7])
        data.qpos[:] = jmap.pin_to_mj_qpos(q, nq_mj=mj_model.nq)
        mujoco.mj_forward(mj_model, data)
        assert np.linalg.norm(pin.centerOfMass(pin_model, pdata, q) - data.subtree_com[root]) < 1e-9


def test_g1_true_model_carries_what_its_urdf_lacks():
    desc = load_robot("g1")
    spec = desc.spec()
    assert abs(spec.total_mass("cad") - 33.34) < 0.01
    assert spec.total_mass("true") > spec.total_mass("cad") + 3.0
    assert desc.mj_spec("true").compile().nu == 29


def test_g1_sits_on_its_chair_with_feet_on_the_floor():
    from solvers.robot.build import feet_load_share, hold_sitting_scene

    desc = load_robot("g1")
    drift, model, data = hold_sitting_scene(desc, 2.0)
    assert drift.base_translation_m < 0.01 and drift.base_tilt_rad < 0.05
    assert drift.chair_force_n > 0.3 * 9.81 * 39.0
    assert 0.1 < feet_load_share(model, data, desc) < 0.6
    assert max(abs(data.site(s).xpos[2]) for s in desc.sole_sites) < 0.003


@pytest.mark.slow
def test_g1_identification_beats_cad():
    from solvers.robot.identification import run_identification

    result = run_identification(load_robot("g1"), seed=1)
    s = result.summary()
    assert s["rms_identified_m"] <= 0.005
    assert s["rms_cad_m"] >= 3.0 * s["rms_identified_m"]
    assert abs(s["total_mass_identified_kg"] / s["total_mass_true_kg"] - 1.0) < 0.02


@pytest.mark.slow
def test_g1_session_records_the_robot(tmp_path):
    from solvers.pipeline import retarget_clip
    from solvers.session.files import load_session, save_session
    from solvers.session.results import session_from_retarget
    from solvers.settings import IKSettings

    clip = PROJECT_ROOT / "assets" / "clips" / "sts_natural.c3d"
    out = retarget_clip(clip, robot_id="g1", ik_settings=IKSettings(mass_model="cad"))
    assert out.result.summary()["com_error_max_m"] < 1e-3
    session = session_from_retarget(out, clip, robot_id="g1")
    path = tmp_path / "g1.json"
    save_session(session, path)
    again = load_session(path)
    assert again.robot_id == "g1" and again.trajectory.joint_names == session.trajectory.joint_names


# ---------------------------------------------------------------- a third robot
def _renamed(spec: RobotSpec, rename, drop: set[str]) -> RobotSpec:
    links = []
    for link in spec.links:
        if link.name in drop or (link.parent in drop):
            drop.add(link.name)
            continue
        joint = None if link.joint is None else dataclasses.replace(
            link.joint, name=rename(link.joint.name), parent=rename(link.joint.parent))
        links.append(dataclasses.replace(link, name=rename(link.name), joint=joint,
                                         fixed_parent=None if link.fixed_parent is None else rename(link.fixed_parent)))
    sites = [dataclasses.replace(s, name=rename(s.name), link=rename(s.link)) for s in spec.sites]
    return RobotSpec("third", links, sites)


def third_robot(directory: Path):
    """The CB without neck and head, every name changed: a robot no code outside this knows."""
    cb = load_robot("cb")
    rename = lambda n: f"t3_{n}"  # noqa: E731
    gone = {"neck_yaw_link", "head"}
    factory = lambda: _renamed(cb.spec(), rename, set(gone))  # noqa: E731
    spec = factory()
    kept = {l.name for l in spec.links}
    landmarks = {lm: rename(l if l not in gone else "torso") for lm, l in cb.landmark_to_link.items()}
    return dataclasses.replace(
        cb, robot_id="third", directory=directory, urdf_file="third.urdf", mjcf_file="third.xml",
        root_link=rename(cb.root_link), sole_frames=tuple(map(rename, cb.sole_frames)),
        sole_sites=tuple(map(rename, cb.sole_sites)), landmark_to_link=landmarks,
        five_link_groups={k: tuple(rename(n) for n in v if rename(n) in kept)
                          for k, v in cb.five_link_groups.items()},
        five_link_joints={k: tuple(map(rename, v)) for k, v in cb.five_link_joints.items()},
        spec_factory=factory, payload_spec_factory=None,
        sitting_command_rad={rename(k): v for k, v in cb.sitting_command_rad.items()},
        joint_groups={k: tuple(rename(n) for n in v if rename(n) in spec.joint_names)
                      for k, v in cb.joint_groups.items()},
        distal_joints=tuple(rename(n) for n in cb.distal_joints if rename(n) in spec.joint_names))


@pytest.mark.slow
def test_a_third_robot_runs_the_pipeline_from_its_description_alone(tmp_path):
    from solvers.robot.build import build_robot, hold_sitting
    from solvers.human.loading import load_clip
    from solvers.pipeline import retarget_clip
    from solvers.settings import AlignmentSettings, IKSettings

    desc = third_robot(tmp_path / "third")
    built = build_robot(desc)
    assert built.urdf.exists() and built.mjcf.exists()
    assert "head" not in built.urdf.read_text().split('"') and "t3_torso" in built.urdf.read_text()
    assert hold_sitting(desc).base_translation_m < 0.01
    clip = load_clip(PROJECT_ROOT / "assets" / "clips" / "sts_natural.c3d")
    out = retarget_clip(clip, robot=desc, ik_settings=IKSettings(mass_model="cad"),
                        alignment_settings=AlignmentSettings(chair_height_m=None))
    s = out.result.summary()
    assert s["frames"] > 100 and s["com_error_max_m"] < 1e-3
    assert set(out.result.trajectory.joint_names) == set(desc.spec().joint_names)
