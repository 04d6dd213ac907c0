"""Sitting alignment (paper section III, step 3).

At the chosen sitting frame the human's markers are placed rigidly over the robot sitting on its
chair: feet midpoint on feet midpoint, heading aligned, and a uniform scale (by default the ratio of
robot to human leg length). Each marker's position is then stored in the frame of the robot link its
landmark belongs to: "the relative position between each marker and the corresponding link is the
robot's marker set".
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from solvers.errors import InputError
from solvers.quat import wxyz_to_xyzw
from solvers.retarget.tasks.seat import SEAT_FRAME
from solvers.robot.description import RobotDescription, SittingPosture
from solvers.robot.urdf_spec import urdf_with_extra_frames
from solvers.settings import AlignmentSettings

# A seated frame is "quiet" when the pelvis moves slower than this (m/s).
QUIET_SPEED_M_S = 0.03
# Seated on a firm seat, the hip joint centres sit about this far above the seat surface for an
# adult with the reference leg length (ischial tuberosities below the acetabulum plus compressed
# soft tissue, roughly 8 + 1-2 cm); it scales with body size through the leg length.
HIP_ABOVE_SEAT_M = 0.09
REFERENCE_LEG_LENGTH_M = 0.84  # thigh + shank, 0.49 x 1.70 m stature (Winter's proportions)
# A chair plate whose surface is higher than this is the seat itself, not a plate under the chair (m).
SEAT_PLATE_MIN_HEIGHT_M = 0.2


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


def levelled_soles(model: pin.Model, q: np.ndarray, sole_frames: Sequence[str],
                   iterations: int = 6) -> np.ndarray:
    """``q`` with each sole turned level by the two joints that carry it (ankle pitch and roll).

    A stored sitting posture is what the robot settled to under PD hold, with its ankles bent
    a little by the load on the feet: on the G1 the soles pitch 0.45 deg toe-down, so heels 1.3 mm
    up. The feet task holds the soles where the posture has them, so a plan made from it stands
    on its toe edges, and the joint-PD robot rocks from toes to heels after seat-off. Level
    soles are what the feet task must hold.
    """
    q = np.asarray(q, float).copy()
    data = model.createData()
    height_before = _mean_sole_height_m(model, data, q, sole_frames)
    for frame in sole_frames:
        fid = model.getFrameId(frame)
        j_roll = int(model.frames[fid].parentJoint)
        j_pitch = int(model.parents[j_roll])
        if j_pitch <= 1:  # no two actuated joints under the sole (the free flyer is joint 1)
            continue
        cols = [model.joints[j].idx_v for j in (j_pitch, j_roll)]
        rows = [model.joints[j].idx_q for j in (j_pitch, j_roll)]
        for _ in range(iterations):
            pin.computeJointJacobians(model, data, q)
            pin.framesForwardKinematics(model, data, q)
            z_axis = data.oMf[fid].rotation[:, 2]
            error = np.array([z_axis[0], z_axis[1]])
            if np.max(np.abs(error)) < 1e-9:
                break
            jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[3:6][:, cols]
            # The z axis turns as w x z; with z near vertical its tilt changes by (w_y, -w_x).
            tilt_rate = np.array([jac[1], -jac[0]])
            step = np.linalg.lstsq(tilt_rate, -error, rcond=None)[0]
            for r, d in zip(rows, step):
                q[r] = float(np.clip(q[r] + d, model.lowerPositionLimit[r], model.upperPositionLimit[r]))
    # Turning about the ankle lifts the sole a little: the whole robot goes down by as much, so
    # the soles rest on the floor the posture settled on.
    q[2] -= _mean_sole_height_m(model, data, q, sole_frames) - height_before
    return q


def _mean_sole_height_m(model: pin.Model, data: pin.Data, q: np.ndarray, sole_frames: Sequence[str]
                        ) -> float:
    pin.framesForwardKinematics(model, data, q)
    return float(np.mean([data.oMf[model.getFrameId(f)].translation[2] for f in sole_frames]))


def robot_leg_length_m(model: pin.Model, data: pin.Data, q: np.ndarray, desc: RobotDescription) -> float:
    pin.forwardKinematics(model, data, q)
    lengths = []
    legs = zip(*(desc.five_link_joints[k] for k in ("hip", "knee", "ankle")))
    for chain in legs:
        h, k, a = (data.oMi[model.getJointId(j)].translation for j in chain)
        lengths.append(np.linalg.norm(h - k) + np.linalg.norm(k - a))
    return float(np.mean(lengths))


def robot_feet_midpoint(model: pin.Model, data: pin.Data, q: np.ndarray, desc: RobotDescription
                        ) -> np.ndarray:
    pin.forwardKinematics(model, data, q)
    mid = np.mean([data.oMi[model.getJointId(j)].translation for j in desc.ankle_joints], axis=0)
    return np.array([mid[0], mid[1], 0.0])


def align(clip, human, desc: RobotDescription, settings: AlignmentSettings | None = None,
          model: pin.Model | None = None) -> Alignment:
    """Align the human at the sitting frame onto the robot's sitting posture."""
    settings = AlignmentSettings() if settings is None else settings
    if model is None:
        model = desc.pin_model("cad")
    data = model.createData()
    frame = default_sitting_frame(clip, human) if settings.sitting_frame is None else settings.sitting_frame
    if not 0 <= frame < clip.n_frames:
        raise InputError(f"sitting frame {frame} is outside the clip (0..{clip.n_frames - 1})")
    q = levelled_soles(model, sitting_q(model, desc.sitting_posture()), desc.sole_frames)
    scale = settings.scale
    if scale is None:
        scale = robot_leg_length_m(model, data, q, desc) / human_leg_length_m(human, frame)
    if not (0.2 <= scale <= 5.0):
        raise InputError(f"alignment scale {scale:.3f} is implausible (expected 0.2..5)")
    alignment = Alignment(
        sitting_frame=int(frame), scale=float(scale), heading_rad=float(settings.heading_rad),
        human_origin_m=human_feet_midpoint(human, frame),
        robot_origin_m=robot_feet_midpoint(model, data, q, desc),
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


@dataclass(frozen=True)
class SeatEstimate:
    """The human's seat height (m, floor to the seat surface) and how it was found."""

    height_m: float
    source: str  # 'seat_plate' | 'seated_hips' | 'hips_at_seat_off'
    hip_height_m: float  # seated hip joint centre height used (NaN for a seat plate)
    hip_above_seat_m: float  # offset subtracted from it (0 for a seat plate)
    frames: int  # seated frames the median is over

    def to_json(self) -> dict:
        return {"height_m": self.height_m, "source": self.source, "hip_height_m": self.hip_height_m,
                "hip_above_seat_m": self.hip_above_seat_m, "frames": self.frames}


def human_seat_estimate(clip, human) -> SeatEstimate:
    """Estimate the human's seat height.

    A chair plate raised above the floor is the seat surface. Otherwise: the median height of the
    hip joint centres over the seated frames before seat-off, minus :data:`HIP_ABOVE_SEAT_M` scaled by
    the person's leg length. A clip that starts at seat-off has no seated frame; its seat-off frame,
    where the buttocks just leave the seat, stands in.
    """
    from solvers.human.events import seated_phase

    chair = clip.plate("chair")
    if chair is not None:
        top = float(np.mean(chair.corners_m[:, 2]))
        if top > SEAT_PLATE_MIN_HEIGHT_M:
            return SeatEstimate(top, "seat_plate", float("nan"), 0.0, 0)
    jc = human.joint_centres
    if "hip_l" not in jc or "hip_r" not in jc:
        raise InputError(f"{Path(clip.source).name}: cannot estimate the seat height: no hip joint centres")
    hips_z = 0.5 * (jc["hip_l"][:, 2] + jc["hip_r"][:, 2])
    t_so = clip.events.get("seat_off")
    if t_so is None:
        raise InputError(f"{Path(clip.source).name}: cannot estimate the seat height: no seat-off found")
    k_so = int(np.clip(round(t_so * clip.rate_hz), 0, clip.n_frames - 1))
    k0 = int(round(seated_phase(clip).seated_from_s * clip.rate_hz))
    if k_so > k0:
        frames = np.arange(k0, k_so)
        source = "seated_hips"
    else:
        frames = np.array([k_so])
        source = "hips_at_seat_off"
    hip = float(np.nanmedian(hips_z[frames]))
    leg = human_leg_length_m(human, int(frames[len(frames) // 2]))
    offset = HIP_ABOVE_SEAT_M * leg / REFERENCE_LEG_LENGTH_M
    return SeatEstimate(hip - offset, source, hip, offset, int(len(frames)))


def human_seat_height_m(clip, human) -> float:
    """The human's seat height (m, floor to seat surface); see :func:`human_seat_estimate`."""
    return human_seat_estimate(clip, human).height_m


def chair_height_for_robot(clip, human, desc: RobotDescription, alignment: Alignment) -> float:
    """The human's seat height mapped onto the robot by the alignment's uniform scale (m).

    ``desc`` is the robot the alignment was made for (the map already carries its floor and feet
    placement); :func:`chair_mismatch_m` compares the result with the robot's own chair.
    """
    seat = human_seat_height_m(clip, human)
    point = alignment.human_origin_m + np.array([0.0, 0.0, seat])
    return float(alignment.human_to_robot(point)[2])


def chair_mismatch_m(clip, human, desc: RobotDescription, alignment: Alignment) -> float:
    """Scaled human seat height minus the robot's seated chair height (m); positive: the person's
    chair, scaled, is higher than the robot's."""
    return chair_height_for_robot(clip, human, desc, alignment) - desc.sitting_posture().seat_height_m


def _marker_columns(clip) -> dict[str, int]:
    """Labels of the markers that carry an anatomical landmark, with their column."""
    columns = sorted(set(clip.landmarks.values()))
    return {clip.labels[c]: c for c in columns}


def _landmark_of(clip, column: int) -> str | None:
    for landmark, c in clip.landmarks.items():
        if c == column:
            return landmark
    return None


def augmented_urdf(urdf: str, alignment: Alignment, desc: RobotDescription) -> tuple[str, dict[str, str]]:
    """The IK model's URDF plus one massless frame per marker and one at the seat contact.

    Returns the URDF text and the frame name of each marker label.
    """
    frames: dict[str, str] = {}
    extra: dict[str, tuple[str, tuple[float, float, float]]] = {}
    for k, (label, offset) in enumerate(sorted(alignment.marker_offsets.items())):
        name = f"marker_{k:03d}"
        frames[label] = name
        extra[name] = (alignment.marker_links[label], tuple(np.asarray(offset, float)))
    extra[SEAT_FRAME] = (desc.root_link, tuple(np.asarray(desc.seat_contact_centre, float)))
    extra.update(desc.extra_frames)
    return urdf_with_extra_frames(urdf, extra), frames
