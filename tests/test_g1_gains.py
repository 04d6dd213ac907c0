"""The G1's drives: one set of gains, the hardware's, in the true robot and in the planner's model."""
from __future__ import annotations

from solvers.robot.registry import load_robot
from solvers.robot.robots import g1
from solvers.sim.scene import Chair, build_sim_scene


def _gains(mass_model: str) -> dict[str, tuple[float, float]]:
    model = build_sim_scene(load_robot("g1"), Chair(seat_height_m=0.35, front_x_m=0.0), False, mass_model).model
    return {model.actuator(a).name: (-model.actuator_biasprm[a, 1], -model.actuator_biasprm[a, 2])
            for a in range(model.nu)}


def test_the_true_robot_and_the_planners_model_share_one_set_of_gains() -> None:
    """MuJoCo resolves the MJCF's damping ratio against each model's own masses: per model, the
    true robot's and the planner's drives differed by up to 10 % (the waist)."""
    true, identified, cad = _gains("true"), _gains("identified"), _gains("cad")
    assert true == identified == cad
    resolved = g1._cad_resolved_kv()
    for name, (kp, kv) in true.items():
        assert kp == g1.joint_kp(name) and kv == resolved[name] > 0.0


def test_left_to_mujoco_the_damping_ratio_would_differ_per_model() -> None:
    """What the shared table replaces (a check that the test above could fail)."""
    import numpy as np

    def resolved(mass_model: str) -> np.ndarray:
        model = g1.mj_spec(mass_model, resolve_damping=False).compile()
        return -model.actuator_biasprm[:, 2]

    true, cad = resolved("true"), resolved("cad")
    assert np.max(np.abs(true - cad) / cad) > 0.02
