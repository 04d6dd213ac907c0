"""The feet task holds level soles, whatever tilt the stored sitting posture settled with."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from solvers.retarget.alignment import levelled_soles, sitting_q
from solvers.robot.registry import load_robot

ROOT = Path(__file__).resolve().parents[1]


def _sole_tilts_rad(model: pin.Model, q: np.ndarray, frames) -> np.ndarray:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return np.array([np.arccos(np.clip(data.oMf[model.getFrameId(f)].rotation[2, 2], -1, 1)) for f in frames])


def _sole_heights_m(model: pin.Model, q: np.ndarray, frames) -> np.ndarray:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return np.array([data.oMf[model.getFrameId(f)].translation[2] for f in frames])


@pytest.mark.parametrize("robot", ["cb", "g1"])
def test_levelled_soles_are_level_on_the_floor_and_only_the_ankles_moved(robot: str) -> None:
    desc = load_robot(robot)
    model = desc.pin_model("identified")
    q0 = sitting_q(model, desc.sitting_posture())
    q = levelled_soles(model, q0, desc.sole_frames)
    assert np.all(_sole_tilts_rad(model, q, desc.sole_frames) < 1e-6)
    # The robot went down by what turning the soles about the ankles lifted them.
    assert abs(_sole_heights_m(model, q, desc.sole_frames).mean()
               - _sole_heights_m(model, q0, desc.sole_frames).mean()) < 1e-9
    moved = {model.names[j] for j in range(2, model.njoints)
             if abs(q[model.joints[j].idx_q] - q0[model.joints[j].idx_q]) > 1e-12}
    assert moved <= {n for n in (model.names[j] for j in range(2, model.njoints)) if "ankle" in n}
    assert np.allclose(np.delete(q, [2] + [model.joints[model.getJointId(n)].idx_q for n in moved]),
                       np.delete(q0, [2] + [model.joints[model.getJointId(n)].idx_q for n in moved]))


def test_the_g1s_stored_posture_is_tilted_so_the_plan_must_level_it() -> None:
    """The G1 settled onto its chair with its ankles bent by the load: 0.45 deg toe-down, heels
    1.3 mm up. Held so through the rise, the PD robot stood on its toe spheres."""
    desc = load_robot("g1")
    model = desc.pin_model("identified")
    tilt = _sole_tilts_rad(model, sitting_q(model, desc.sitting_posture()), desc.sole_frames)
    assert np.all(tilt > np.radians(0.2))


@pytest.mark.slow
def test_a_g1_plan_holds_level_soles_on_every_frame() -> None:
    from solvers.pipeline import retarget_clip

    out = retarget_clip(ROOT / "assets" / "clips" / "sts_natural.c3d", robot_id="g1", time_scale=1.0)
    traj = out.result.trajectory
    desc = load_robot("g1")
    model = desc.pin_model("identified")
    q = pin.neutral(model)
    for k in range(0, traj.n_frames, 10):
        q[:3] = traj.base_pos_m[k]
        w, x, y, z = traj.base_quat_wxyz[k]
        q[3:7] = [x, y, z, w]
        for name, angle in zip(traj.joint_names, traj.joints_rad[k]):
            q[model.joints[model.getJointId(name)].idx_q] = angle
        assert np.all(_sole_tilts_rad(model, q, desc.sole_frames) < np.radians(0.05)), k
