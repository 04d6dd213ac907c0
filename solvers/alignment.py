"""Sitting alignment (paper section III, step 3).

At the chosen sitting frame the human's markers are placed rigidly over the robot sitting on its
chair: feet midpoint on feet midpoint, heading aligned, and a uniform scale (by default the ratio of
robot to human leg length). Each marker's position is then stored in the frame of the robot link its
landmark belongs to: "the relative position between each marker and the corresponding link is the
robot's marker set".
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from solvers.errors import InputError
from solvers.quat import wxyz_to_xyzw
from solvers.robot import RobotDescription, SittingPosture
from solvers.settings import AlignmentSettings

# A seated frame is "quiet" when the pelvis moves slower than this (m/s).
QUIET_SPEED_M_S = 0.03


@dataclass
class Alignment:
    """The rigid map from the human's world frame to the robot's, plus the robot's marker set.

    ``p_robot = scale * Rz(heading) (p_human - human_origin) + robot_origin``, with both origins on
    the floor between the ankles. ``marker_offsets`` (m) are in each ``marker_links`` link's frame.
    """

    sitting_frame: int
    scale: float
    heading_rad: float
    human_origin_m: np.ndarray
    robot_origin_m: np.ndarray
    marker_links: dict[str, str]
    marker_offsets: dict[str, np.ndarray]
    skipped_markers: dict[str, str] = field(default_factory=dict)  # label -> why it has no task

    @property
    def rotation(self) -> np.ndarray:
        c, s = np.cos(self.heading_rad), np.sin(self.heading_rad)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def human_to_robot(self, points: np.ndarray) -> np.ndarray:
        """Map (...,3) points from the human world frame into the robot world frame."""
        p = np.asarray(points, float) - self.human_origin_m
        return self.scale * p @ self.rotation.T + self.robot_origin_m

    def to_json(self) -> dict:
        return {
            "sitting_frame": int(self.sitting_frame),
            "scale": float(self.scale),
            "heading_rad": float(self.heading_rad),
            "human_origin_m": [float(x) for x in self.human_origin_m],
            "robot_origin_m": [float(x) for x in self.robot_origin_m],
            "marker_links": dict(self.marker_links),
            "marker_offsets": {k: [float(x) for x in v] for k, v in self.marker_offsets.items()},
            "skipped_markers": dict(self.skipped_markers),
        }

    @staticmethod
    def from_json(d: dict) -> Alignment:
        return Alignment(
            sitting_frame=int(d["sitting_frame"]),
            scale=float(d["scale"]),
            heading_rad=float(d["heading_rad"]),
            human_origin_m=np.asarray(d["human_origin_m"], float),
            robot_origin_m=np.asarray(d["robot_origin_m"], float),
            marker_links={str(k): str(v) for k, v in d["marker_links"].items()},
            marker_offsets={str(k): np.asarray(v, float) for k, v in d["marker_offsets"].items()},
            skipped_markers={str(k): str(v) for k, v in d.get("skipped_markers", {}).items()},
        )


def default_sitting_frame(clip, human) -> int:
    """The last quiet seated frame before movement onset (frame 0 if the clip starts moving)."""
    rate = clip.rate_hz
    onset_s = clip.events.get("onset")
    if onset_s is None:
        onset_s = clip.events.get("seat_off", 0.0) * 0.5
    onset = int(np.clip(round(onset_s * rate), 0, clip.n_frames - 1))
    pelvis = _pelvis_track(human)
    speed = np.linalg.norm(np.gradient(pelvis, 1.0 / rate, axis=0), axis=1)
    for f in range(onset, -1, -1):
        if speed[f] < QUIET_SPEED_M_S:
            return int(f)
    return 0


def _pelvis_track(human) -> np.ndarray:
    jc = human.joint_centres
    if "hip_l" in jc and "hip_r" in jc:
        return 0.5 * (jc["hip_l"] + jc["hip_r"])
    return human.com_m


def human_leg_length_m(human, frame: int) -> float:
    """Mean over sides of thigh + shank length from joint centres (m)."""
    jc = human.joint_centres
    lengths = []
    for s in "lr":
        if all(f"{j}_{s}" in jc for j in ("hip", "knee", "ankle")):
            h, k, a = (jc[f"{j}_{s}"][frame] for j in ("hip", "knee", "ankle"))
            lengths.append(np.linalg.norm(h - k) + np.linalg.norm(k - a))
    if not lengths:
        raise InputError("cannot find the human leg length: hip, knee or ankle centres are missing")
    return float(np.mean(lengths))


def human_feet_midpoint(human, frame: int) -> np.ndarray:
    jc = human.joint_centres
    ankles = [jc[f"ankle_{s}"][frame] for s in "lr" if f"ankle_{s}" in jc]
    if not ankles:
        raise InputError("cannot place the feet: ankle centres are missing")
    mid = np.mean(ankles, axis=0)
    return np.array([mid[0], mid[1], 0.0])


def sitting_q(model: pin.Model, posture: SittingPosture) -> np.ndarray:
    """pinocchio configuration (xyzw base) of the stored sitting posture."""
    q = pin.neutral(model)
    q[:3] = posture.base_pos_m
    q[3:7] = wxyz_to_xyzw(np.asarray(posture.base_quat_wxyz))
    for name, value in posture.joints_rad.items():
        if model.existJointName(name):
            q[model.joints[model.getJointId(name)].idx_q] = value
    return q


def robot_leg_length_m(model: pin.Model, data: pin.Data, q: np.ndarray) -> float:
    pin.forwardKinematics(model, data, q)
    lengths = []
    for s in "lr":
        h, k, a = (data.oMi[model.getJointId(f"{s}_{j}")].translation
                   for j in ("hip_pitch", "knee", "ankle_pitch"))
        lengths.append(np.linalg.norm(h - k) + np.linalg.norm(k - a))
    return float(np.mean(lengths))


def robot_feet_midpoint(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    pin.forwardKinematics(model, data, q)
    mid = np.mean([data.oMi[model.getJointId(f"{s}_ankle_pitch")].translation for s in "lr"], axis=0)
    return np.array([mid[0], mid[1], 0.0])


def align(clip, human, desc: RobotDescription, settings: AlignmentSettings | None = None,
          model: pin.Model | None = None) -> Alignment:
    """Align the human at the sitting frame onto the robot's sitting posture."""
    settings = AlignmentSettings() if settings is None else settings
    if model is None:
        model = pin.buildModelFromUrdf(str(desc.urdf_path), pin.JointModelFreeFlyer())
    data = model.createData()
    frame = default_sitting_frame(clip, human) if settings.sitting_frame is None else settings.sitting_frame
    if not 0 <= frame < clip.n_frames:
        raise InputError(f"sitting frame {frame} is outside the clip (0..{clip.n_frames - 1})")
    q = sitting_q(model, desc.sitting_posture())
    scale = settings.scale
    if scale is None:
        scale = robot_leg_length_m(model, data, q) / human_leg_length_m(human, frame)
    if not (0.2 <= scale <= 5.0):
        raise InputError(f"alignment scale {scale:.3f} is implausible (expected 0.2..5)")
    alignment = Alignment(
        sitting_frame=int(frame), scale=float(scale), heading_rad=float(settings.heading_rad),
        human_origin_m=human_feet_midpoint(human, frame),
        robot_origin_m=robot_feet_midpoint(model, data, q),
        marker_links={}, marker_offsets={},
    )
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    for label, column in _marker_columns(clip).items():
        landmark = _landmark_of(clip, column)
        link = settings.marker_links.get(label) or desc.landmark_to_link.get(landmark or "")
        if not link:
            alignment.skipped_markers[label] = f"no robot link for landmark {landmark!r}"
            continue
        if not model.existFrame(link):
            raise InputError(f"marker {label!r}: the robot has no link named {link!r}")
        if not clip.valid[frame, column]:
            alignment.skipped_markers[label] = f"not visible at the sitting frame {frame}"
            continue
        p_robot = alignment.human_to_robot(clip.markers[frame, column])
        placement = data.oMf[model.getFrameId(link)]
        alignment.marker_links[label] = link
        alignment.marker_offsets[label] = placement.actInv(p_robot)
    if not alignment.marker_offsets:
        raise InputError("no marker of this clip maps onto a robot link; check the marker set")
    return alignment


def _marker_columns(clip) -> dict[str, int]:
    """Labels of the markers that carry an anatomical landmark, with their column."""
    columns = sorted(set(clip.landmarks.values()))
    return {clip.labels[c]: c for c in columns}


def _landmark_of(clip, column: int) -> str | None:
    for landmark, c in clip.landmarks.items():
        if c == column:
            return landmark
    return None
