"""What the robot's sensors give in static postures, and the noise they carry.

Only sensors a real robot has are recorded: joint encoders, joint load cells (actuator torques) and
the 6-axis force/torque sensor of each sole. The simulator's COM rides along for the report only.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class SensorNoise:
    """Gaussian sensor noise (1 sigma). ``scale`` multiplies all of it (0 = noise-free).

    Load cells: ``torque_fraction_of_range`` of each joint's full range (2 x effort limit) plus
    ``torque_floor_nm``. Foot sensors: per axis. Encoders: per joint.
    """

    torque_fraction_of_range: float = 0.005
    torque_floor_nm: float = 1.0
    foot_force_n: float = 2.0
    foot_torque_nm: float = 0.5
    encoder_rad: float = 1e-3
    scale: float = 1.0

    def torque_sigma_nm(self, effort_nm: np.ndarray) -> np.ndarray:
        return self.scale * (self.torque_fraction_of_range * 2.0 * np.asarray(effort_nm)
                             + self.torque_floor_nm)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class StaticRecording:
    """What the sensors gave in N settled postures (SI units, world-aligned sole frame).

    ``angles_rad`` (N, 4) (ankle, knee, hip, torso) encoder angles, mean of each left/right pair;
    ``joint_torque_nm`` (N, 4) load-cell torques summed over each pair; ``foot_force_n`` /
    ``foot_torque_nm`` (N, 3) the ground wrench on the robot summed over both feet, about the sole
    centre; ``cop_x_m`` (N,) the measured COP x in the sole frame; ``torque_sigma_nm`` (4,) the
    load-cell noise of the summed pairs (weights of eq. 8).
    ``true_com_for_report_m`` (N, 2): the simulator's COM in the sole frame. Report only.
    """

    angles_rad: np.ndarray
    joint_torque_nm: np.ndarray
    foot_force_n: np.ndarray
    foot_torque_nm: np.ndarray
    cop_x_m: np.ndarray
    torque_sigma_nm: np.ndarray
    noise: SensorNoise
    gravity: float
    n_commanded: int
    torque_sigma_unit_nm: np.ndarray  # the same at noise scale 1 (relative weights if noise-free)
    true_com_for_report_m: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2)))
    # Every joint (``joint_names`` order) and each foot's wrench on the robot in its sensor frame
    # [F, M] (N, 2, 6), for the full-model variant.
    joint_names: tuple[str, ...] = ()
    all_angles_rad: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    all_torque_nm: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    foot_wrench_sensor: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2, 6)))
    all_torque_sigma_nm: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return len(self.angles_rad)

    def subset(self, idx: np.ndarray) -> StaticRecording:
        return dataclasses.replace(
            self, angles_rad=self.angles_rad[idx], joint_torque_nm=self.joint_torque_nm[idx],
            foot_force_n=self.foot_force_n[idx], foot_torque_nm=self.foot_torque_nm[idx],
            cop_x_m=self.cop_x_m[idx], true_com_for_report_m=self.true_com_for_report_m[idx],
            all_angles_rad=self.all_angles_rad[idx], all_torque_nm=self.all_torque_nm[idx],
            foot_wrench_sensor=self.foot_wrench_sensor[idx])
