"""The G1's ankle drives damp the standing body that rocks on them; the other drives keep the MJCF's."""
from __future__ import annotations

import numpy as np

from solvers.robot.description import load_robot
from solvers.robot.robots import g1
from solvers.sim.playback import build_sim_scene
from solvers.sim.scene import Chair


def _gains(mass_model: str) -> dict[str, tuple[float, float]]:
    model = build_sim_scene(load_robot("g1"), Chair(seat_height_m=0.35, front_x_m=0.0), False, mass_model).model
    return {model.actuator(a).name: (-model.actuator_biasprm[a, 1], -model.actuator_biasprm[a, 2])
            for a in range(model.nu)}


def test_the_ankles_are_critically_damped_for_the_body_rocking_on_them() -> None:
    inertia, gravity, n = g1._stance_loads()["ankle_pitch_joint"]
    # Everything above the ankles, about their axis: most of the robot's 35 kg at 0.6-0.7 m.
    assert 10.0 < inertia < 25.0 and n == 2
    for name, (kp, kv) in _gains("true").items():
        if "ankle_pitch" in name:
            ratio = n * kv / (2.0 * np.sqrt((n * kp - gravity) * inertia))
            assert abs(ratio - g1.STANCE_DAMPING_RATIO) < 1e-6, name


def test_the_other_drives_keep_the_mjcfs_damping_and_all_models_share_the_gains() -> None:
    true, planner = _gains("true"), _gains("identified")
    # The gains are the hardware's: one set of numbers, which the planner knows.
    assert true == planner
    for name, (kp, kv) in true.items():
        if "ankle" not in name:
            # MuJoCo's damping ratio 1 at qpos0 with the base free: a few percent of kp, in s.
            assert kv / kp < 0.05, name
        else:
            assert kv / kp > 0.1, name
