"""A heavier-backpack robot is rebuilt and re-identified like the default one."""
from __future__ import annotations

import mujoco
import pinocchio as pin
import pytest

from solvers.robot.variants import with_heavier_backpack


@pytest.mark.slow
def test_heavier_backpack_changes_only_the_true_model_and_is_identified(cb, tmp_path):
    heavy = with_heavier_backpack(cb, 10.0, tmp_path)
    base_true = mujoco.MjModel.from_xml_path(str(cb.mjcf_path)).body_subtreemass[1]
    heavy_true = mujoco.MjModel.from_xml_path(str(heavy.mjcf_path)).body_subtreemass[1]
    assert heavy_true == pytest.approx(base_true + 10.0, abs=1e-9)
    assert heavy.urdf_path.read_text() == cb.urdf_path.read_text()  # the CAD model does not know
    identified = pin.buildModelFromUrdf(str(heavy.identified_urdf_path), pin.JointModelFreeFlyer())
    assert pin.computeTotalMass(identified) == pytest.approx(heavy_true, rel=0.02)
    assert heavy.sitting_posture().seat_height_m > 0.3
