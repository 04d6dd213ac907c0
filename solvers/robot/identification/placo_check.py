"""Check that a written URDF carries the 5-link model: placo's COM of it against ``five_link_com``."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from solvers.robot.description import RobotDescription
from solvers.robot.identification.five_link import (
    JOINTS,
    FiveLinkParams,
    feet_flat_base_pitch,
    five_link_com,
)


def placo_com_check(desc: RobotDescription, params: FiveLinkParams, urdf_path: Path, n: int = 20,
                    seed: int = 0) -> np.ndarray:
    """|placo COM - 5-link COM| (n, 2) in m (x, z) over random feet-flat postures."""
    import placo

    from solvers.robot.urdf_spec import kinematic_urdf, urdf_with_extra_frames

    text = urdf_with_extra_frames(kinematic_urdf(Path(urdf_path).read_text()), desc.extra_frames)
    robot = placo.RobotWrapper(str(Path(urdf_path).parent), placo.Flags.ignore_collisions, text)
    rng = np.random.default_rng(seed)
    spec = desc.spec()
    limits = {j.name: (j.lower, j.upper) for j in spec.joints}
    errs = []
    for _ in range(n):
        a = np.array([rng.uniform(*limits[desc.five_link_joints[k][0]]) for k in JOINTS])
        theta = float(feet_flat_base_pitch(a[None])[0])
        for value, k in zip(a, JOINTS):
            for name in desc.five_link_joints[k]:
                robot.set_joint(name, float(value))
        t = np.eye(4)
        c, s = math.cos(theta), math.sin(theta)
        t[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
        robot.set_T_world_fbase(t)
        robot.update_kinematics()
        soles = np.array([robot.get_T_world_frame(f)[:3, 3] for f in desc.sole_frames]).mean(axis=0)
        com = robot.com_world() - soles
        errs.append(np.abs(np.array([com[0], com[2]]) - five_link_com(params, a[None])[0]))
    return np.asarray(errs)
