"""The retargeted robot motion, as the IK produces it and the simulation and exports consume it."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class RobotTrajectory:
    """Joint trajectory at the clip rate, by joint name, with the floating base.

    Frames: world (Z up, X forward, origin on the floor between the ankles). ``base_quat_wxyz`` is
    the root link orientation in MuJoCo/viser order. ``com_planned_m`` is the COM target the IK
    tracked (scaled human COM mapped to the robot); ``com_ik_m`` is the COM the IK achieved on its
    mass model. ``seat_off_s`` is the human's seat-off time, mapped to the trajectory's clock.
    """

    time_s: np.ndarray  # (T,)
    joint_names: list[str]
    joints_rad: np.ndarray  # (T, J)
    base_pos_m: np.ndarray  # (T, 3)
    base_quat_wxyz: np.ndarray  # (T, 4)
    com_planned_m: np.ndarray  # (T, 3)
    com_ik_m: np.ndarray  # (T, 3)
    seat_off_s: float
    flagged: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (T,)
    zmp_m: np.ndarray | None = None  # (T, 3) planned multibody ZMP on the floor
    com_human_m: np.ndarray | None = None  # (T, 3) the human COM, in the human's world frame

    @property
    def n_frames(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.time_s))) if self.n_frames > 1 else 0.0

    def joint(self, name: str) -> np.ndarray:
        return self.joints_rad[:, self.joint_names.index(name)]

    def arrays(self, prefix: str = "traj_") -> dict[str, np.ndarray]:
        """Flat arrays for an .npz sidecar."""
        out = {
            "time_s": self.time_s, "joints_rad": self.joints_rad, "base_pos_m": self.base_pos_m,
            "base_quat_wxyz": self.base_quat_wxyz, "com_planned_m": self.com_planned_m,
            "com_ik_m": self.com_ik_m, "seat_off_s": np.asarray(self.seat_off_s),
            "flagged": self.flagged, "joint_names": np.asarray(self.joint_names),
        }
        if self.zmp_m is not None:
            out["zmp_m"] = self.zmp_m
        if self.com_human_m is not None:
            out["com_human_m"] = self.com_human_m
        return {prefix + k: v for k, v in out.items()}

    @staticmethod
    def from_arrays(d: dict[str, np.ndarray], prefix: str = "traj_") -> RobotTrajectory:
        g = lambda k: d[prefix + k]  # noqa: E731
        return RobotTrajectory(
            time_s=np.asarray(g("time_s"), float), joint_names=[str(n) for n in g("joint_names")],
            joints_rad=np.asarray(g("joints_rad"), float), base_pos_m=np.asarray(g("base_pos_m"), float),
            base_quat_wxyz=np.asarray(g("base_quat_wxyz"), float),
            com_planned_m=np.asarray(g("com_planned_m"), float), com_ik_m=np.asarray(g("com_ik_m"), float),
            seat_off_s=float(g("seat_off_s")), flagged=np.asarray(g("flagged"), bool),
            zmp_m=np.asarray(d[prefix + "zmp_m"], float) if prefix + "zmp_m" in d else None,
            com_human_m=np.asarray(d[prefix + "com_human_m"], float) if prefix + "com_human_m" in d else None,
        )
