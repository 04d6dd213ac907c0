"""A CB-like humanoid: the project's stand-in for the Carnegie Mellon / Sarcos CB of the paper.

About 1.58 m tall, 31 actuated joints (legs 2x6, waist 3, arms 2x7, neck 2), a 6-axis force/torque
site at each sole. The CAD model weighs about 61 kg. The true robot adds about 33 kg (55 %) that CAD misses
(hydraulic hoses and valves on the legs, a pump/electronics box behind the pelvis, on-board computers
and a heavy backpack on the torso). Those extras sit low and behind, so the true COM is lower and
further back than the CAD COM: the paper's reason for identifying it.

Sign conventions at the zero posture (standing, arms down): pitch joints turn about +Y, so hip pitch
< 0 is flexion, knee > 0 is flexion, ankle pitch > 0 points the toes down, waist pitch > 0 leans
forward, elbow < 0 is flexion.
"""
from __future__ import annotations

from pathlib import Path

from solvers.robot.description import RobotDescription
from solvers.robot.registry import register_robot
from solvers.robot.spec import Actuator, Geom, Inertial, JointSpec, LinkSpec, RobotSpec, Site

# Segment lengths (m) for a 1.58 m body.
ANKLE_HEIGHT = 0.07
SHANK = 0.38
THIGH = 0.38
HIP_BELOW_PELVIS = 0.05
HIP_HALF_WIDTH = 0.09
WAIST_ABOVE_PELVIS = 0.06
SHOULDER_ABOVE_WAIST = 0.36
SHOULDER_HALF_WIDTH = 0.19
NECK_ABOVE_WAIST = 0.42
UPPER_ARM = 0.28
FOREARM = 0.25
PELVIS_HEIGHT = ANKLE_HEIGHT + SHANK + THIGH + HIP_BELOW_PELVIS  # 0.88 m at the zero posture

FOOT_LENGTH = 0.24
FOOT_WIDTH = 0.10
HEEL_BEHIND_ANKLE = 0.07

# Actuators: geared electric drives (a frameless torque motor behind a 100:1 harmonic drive), sized
# by each joint group's peak torque; the joint feels rotor inertia x ratio^2 as armature. (The CB of
# the paper is hydraulic; the stand-in uses electric drives, whose reflected inertia is well known.)
# Hip pitch/roll, knee, waist pitch/roll (180-250 N m, so 1.8-2.5 N m at the motor): an 85 mm
# frameless motor, 5e-5 kg m^2 rotor -> 0.50 kg m^2.
LARGE_DRIVE = Actuator("large", rotor_inertia_kgm2=5.0e-5, gear_ratio=100.0)
# Hip yaw, waist yaw (80-120 N m): a 70 mm motor, 2.5e-5 kg m^2 -> 0.25 kg m^2.
MEDIUM_DRIVE = Actuator("medium", rotor_inertia_kgm2=2.5e-5, gear_ratio=100.0)
# Ankle pitch/roll (160/120 N m): two medium drives on the shank push the foot through a parallel
# linkage (mass off the foot, as heavy humanoids do), and both turn for either joint -> 0.50 kg m^2.
ANKLE_LINKAGE = Actuator("ankle linkage", rotor_inertia_kgm2=2.5e-5, gear_ratio=100.0, drives=2)
# Shoulders and elbows (40-60 N m): a 0.6 N m motor, 6e-6 kg m^2 -> 0.06 kg m^2.
ARM_DRIVE = Actuator("arm", rotor_inertia_kgm2=6.0e-6, gear_ratio=100.0)
# Wrists and neck (15-20 N m): a 0.2 N m motor, 2e-6 kg m^2 -> 0.02 kg m^2.
SMALL_DRIVE = Actuator("small", rotor_inertia_kgm2=2.0e-6, gear_ratio=100.0)

_METAL = (0.62, 0.64, 0.68, 1.0)
_DARK = (0.25, 0.27, 0.30, 1.0)
_ACCENT = (0.93, 0.55, 0.14, 1.0)

_Y = (0.0, 1.0, 0.0)
_X = (1.0, 0.0, 0.0)
_Z = (0.0, 0.0, 1.0)


def _small(name: str, mass: float, joint: JointSpec, extras: tuple[Inertial, ...] = ()) -> LinkSpec:
    """A short actuator link between two orthogonal joints of one spherical group."""
    return LinkSpec(
        name=name,
        cad=Inertial.box(mass, (0.0, 0.0, 0.0), (0.07, 0.07, 0.07)),
        joint=joint,
        extras=extras,
        geoms=(Geom("sphere", (0.045,), rgba=_DARK),),
    )


def _leg(side: str) -> list[LinkSpec]:
    s = 1.0 if side == "l" else -1.0
    p = f"{side}_"
    roll_lo, roll_hi = (-0.4, 0.6) if side == "l" else (-0.6, 0.4)
    yaw_lo, yaw_hi = (-0.6, 0.8) if side == "l" else (-0.8, 0.6)
    links = [
        _small(f"{p}hip_yaw_link", 0.8,
               JointSpec(f"{p}hip_yaw", "pelvis", (0.0, s * HIP_HALF_WIDTH, -HIP_BELOW_PELVIS), _Z,
                         yaw_lo, yaw_hi, 80.0, 6.0, 1500.0, MEDIUM_DRIVE)),
        _small(f"{p}hip_roll_link", 1.2,
               JointSpec(f"{p}hip_roll", f"{p}hip_yaw_link", (0.0, 0.0, 0.0), _X, roll_lo, roll_hi,
                         180.0, 6.0, 3000.0, LARGE_DRIVE),
               extras=(Inertial.box(0.6, (-0.06, 0.0, 0.0), (0.06, 0.06, 0.06)),)),  # valve manifold
        LinkSpec(
            name=f"{p}thigh",
            cad=Inertial.cylinder(5.0, (0.0, 0.0, -0.16), 0.06, THIGH),
            joint=JointSpec(f"{p}hip_pitch", f"{p}hip_roll_link", (0.0, 0.0, 0.0), _Y, -2.6, 0.5,
                            250.0, 7.0, 3000.0, LARGE_DRIVE),
            extras=(Inertial.cylinder(3.0, (-0.05, 0.0, -0.17), 0.03, 0.3),),  # hoses, actuators
            # The thighs touch only the floor: the robot sits on its seat pad, and thighs that
            # slope down to the seat's front edge would make it perch on that edge instead.
            geoms=(Geom("capsule", (0.062,), (0.0, 0.0, -0.02), (0.0, 0.0, -THIGH + 0.03),
                        contact="floor", rgba=_METAL),),
        ),
        LinkSpec(
            name=f"{p}shank",
            cad=Inertial.cylinder(3.0, (0.0, 0.0, -0.15), 0.045, SHANK),
            joint=JointSpec(f"{p}knee", f"{p}thigh", (0.0, 0.0, -THIGH), _Y, 0.0, 2.4, 250.0, 8.0,
                            3000.0, LARGE_DRIVE),
            extras=(Inertial.cylinder(2.5, (-0.04, 0.0, -0.20), 0.03, 0.25),),  # valves, hoses
            geoms=(Geom("capsule", (0.05,), (0.0, 0.0, -0.02), (0.0, 0.0, -SHANK + 0.04),
                        contact="floor_chair", rgba=_METAL),),
        ),
        _small(f"{p}ankle_pitch_link", 0.4,
               JointSpec(f"{p}ankle_pitch", f"{p}shank", (0.0, 0.0, -SHANK), _Y, -0.95, 0.75, 160.0,
                         8.0, 3000.0, ANKLE_LINKAGE)),
        LinkSpec(
            name=f"{p}foot",
            cad=Inertial.box(1.2, (0.04, 0.0, -0.045), (FOOT_LENGTH, FOOT_WIDTH, 0.04)),
            joint=JointSpec(f"{p}ankle_roll", f"{p}ankle_pitch_link", (0.0, 0.0, 0.0), _X, -0.4, 0.4,
                            120.0, 8.0, 3000.0, ANKLE_LINKAGE),
            geoms=(Geom("box", (FOOT_LENGTH - 0.02, FOOT_WIDTH - 0.01, 0.03),
                        (FOOT_LENGTH / 2 - HEEL_BEHIND_ANKLE, 0.0, -0.045), rgba=_DARK),),
        ),
        # The sole is its own (tiny) body so a MuJoCo force/torque site measures the ground reaction.
        LinkSpec(
            name=f"{p}sole",
            cad=Inertial.box(0.02, (0.0, 0.0, 0.005), (FOOT_LENGTH, FOOT_WIDTH, 0.01)),
            fixed_parent=f"{p}foot",
            fixed_origin=(FOOT_LENGTH / 2 - HEEL_BEHIND_ANKLE, 0.0, -ANKLE_HEIGHT),
            geoms=(Geom("box", (FOOT_LENGTH, FOOT_WIDTH, 0.01), (0.0, 0.0, 0.005),
                        contact="floor", rgba=_ACCENT),),
        ),
    ]
    return links


def _arm(side: str) -> list[LinkSpec]:
    s = 1.0 if side == "l" else -1.0
    p = f"{side}_"
    roll_lo, roll_hi = (-0.2, 2.6) if side == "l" else (-2.6, 0.2)
    yaw_lo, yaw_hi = (-1.5, 1.5)
    return [
        _small(f"{p}shoulder_pitch_link", 0.5,
               JointSpec(f"{p}shoulder_pitch", "torso", (0.0, s * SHOULDER_HALF_WIDTH, SHOULDER_ABOVE_WAIST),
                         _Y, -3.0, 1.0, 60.0, 8.0, 300.0, ARM_DRIVE)),
        _small(f"{p}shoulder_roll_link", 0.5,
               JointSpec(f"{p}shoulder_roll", f"{p}shoulder_pitch_link", (0.0, 0.0, 0.0), _X,
                         roll_lo, roll_hi, 60.0, 8.0, 300.0, ARM_DRIVE)),
        LinkSpec(
            name=f"{p}upper_arm",
            cad=Inertial.cylinder(1.8, (0.0, 0.0, -0.12), 0.04, UPPER_ARM),
            joint=JointSpec(f"{p}shoulder_yaw", f"{p}shoulder_roll_link", (0.0, 0.0, 0.0), _Z, yaw_lo,
                            yaw_hi, 40.0, 8.0, 300.0, ARM_DRIVE),
            extras=(Inertial.cylinder(0.4, (-0.02, 0.0, -0.12), 0.02, 0.2),),
            geoms=(Geom("capsule", (0.042,), (0.0, 0.0, -0.03), (0.0, 0.0, -UPPER_ARM + 0.02),
                        contact="floor", rgba=_METAL),),
        ),
        LinkSpec(
            name=f"{p}forearm",
            cad=Inertial.cylinder(1.1, (0.0, 0.0, -0.11), 0.035, FOREARM),
            joint=JointSpec(f"{p}elbow", f"{p}upper_arm", (0.0, 0.0, -UPPER_ARM), _Y, -2.4, 0.0, 40.0,
                            8.0, 300.0, ARM_DRIVE),
            extras=(Inertial.cylinder(0.3, (-0.015, 0.0, -0.1), 0.02, 0.18),),
            geoms=(Geom("capsule", (0.036,), (0.0, 0.0, -0.02), (0.0, 0.0, -FOREARM + 0.02),
                        contact="floor", rgba=_METAL),),
        ),
        _small(f"{p}wrist_yaw_link", 0.2,
               JointSpec(f"{p}wrist_yaw", f"{p}forearm", (0.0, 0.0, -FOREARM), _Z, -1.6, 1.6, 15.0,
                         10.0, 150.0, SMALL_DRIVE)),
        _small(f"{p}wrist_pitch_link", 0.2,
               JointSpec(f"{p}wrist_pitch", f"{p}wrist_yaw_link", (0.0, 0.0, 0.0), _Y, -1.0, 1.0, 15.0,
                         10.0, 150.0, SMALL_DRIVE)),
        LinkSpec(
            name=f"{p}hand",
            cad=Inertial.box(0.4, (0.0, 0.0, -0.06), (0.03, 0.08, 0.12)),
            joint=JointSpec(f"{p}wrist_roll", f"{p}wrist_pitch_link", (0.0, 0.0, 0.0), _X, -0.8, 0.8,
                            15.0, 10.0, 150.0, SMALL_DRIVE),
            geoms=(Geom("box", (0.03, 0.08, 0.12), (0.0, 0.0, -0.07), contact="floor", rgba=_DARK),),
        ),
    ]


def cb_spec(extra_backpack_kg: float = 0.0) -> RobotSpec:
    """The CB-like humanoid's full description (kinematics, CAD inertials, true extras, shapes).

    ``extra_backpack_kg`` loads the backpack further (a harder robot for the ablation): it changes
    only the true model, never the CAD one.
    """
    pelvis = LinkSpec(
        name="pelvis",
        cad=Inertial.box(7.0, (0.0, 0.0, 0.0), (0.18, 0.28, 0.14)),
        extras=(Inertial.box(7.0, (-0.11, 0.0, -0.05), (0.12, 0.24, 0.14)),),  # pump + electronics
        geoms=(
            Geom("box", (0.18, 0.28, 0.12), (0.0, 0.0, 0.0), rgba=_METAL),
            # Buttocks: a flat seat pad, the contact of the seated phase. Flat, not round: a round
            # buttock rolls back freely under the reaction of the trunk flexing forward and lifts
            # the feet off the floor.
            Geom("box", (0.16, 0.22, 0.05), (-0.06, 0.0, -0.095), contact="floor_chair", rgba=_DARK),
        ),
    )
    waist = [
        _small("waist_yaw_link", 0.8,
               JointSpec("waist_yaw", "pelvis", (0.0, 0.0, WAIST_ABOVE_PELVIS), _Z, -0.8, 0.8, 120.0,
                         5.0, 3000.0, MEDIUM_DRIVE)),
        _small("waist_roll_link", 0.8,
               JointSpec("waist_roll", "waist_yaw_link", (0.0, 0.0, 0.0), _X, -0.5, 0.5, 200.0, 5.0,
                         3000.0, LARGE_DRIVE)),
        LinkSpec(
            name="torso",
            cad=Inertial.box(16.0, (0.01, 0.0, 0.20), (0.20, 0.30, 0.38)),
            joint=JointSpec("waist_pitch", "waist_roll_link", (0.0, 0.0, 0.0), _Y, -0.5, 1.3, 250.0,
                            5.0, 3000.0, LARGE_DRIVE),
            extras=(
                Inertial.box(10.0, (-0.17, 0.0, 0.07), (0.12, 0.30, 0.30)),  # backpack, low on the back
                Inertial.box(2.5, (-0.06, 0.0, 0.06), (0.10, 0.20, 0.10)),  # computers
                *((Inertial.box(extra_backpack_kg, (-0.19, 0.0, 0.10), (0.10, 0.30, 0.30)),)
                  if extra_backpack_kg > 0.0 else ()),
            ),
            geoms=(
                Geom("box", (0.20, 0.30, 0.36), (0.01, 0.0, 0.20), contact="floor", rgba=_METAL),
                Geom("box", (0.12, 0.28, 0.28), (-0.16, 0.0, 0.08), contact="floor", rgba=_ACCENT),
            ),
        ),
    ]
    neck = [
        _small("neck_yaw_link", 0.3,
               JointSpec("neck_yaw", "torso", (0.0, 0.0, NECK_ABOVE_WAIST), _Z, -1.2, 1.2, 20.0, 6.0,
                         150.0, SMALL_DRIVE)),
        LinkSpec(
            name="head",
            cad=Inertial.box(3.0, (0.01, 0.0, 0.10), (0.18, 0.16, 0.20)),
            joint=JointSpec("neck_pitch", "neck_yaw_link", (0.0, 0.0, 0.04), _Y, -0.6, 0.8, 20.0, 6.0,
                            150.0, SMALL_DRIVE),
            geoms=(Geom("sphere", (0.10,), (0.01, 0.0, 0.10), contact="floor", rgba=_METAL),
                   Geom("box", (0.04, 0.14, 0.05), (0.10, 0.0, 0.11), rgba=_DARK)),
        ),
    ]
    links = [pelvis, *waist, *neck, *_arm("l"), *_arm("r"), *_leg("l"), *_leg("r")]
    sites = [Site("l_sole_ft", "l_sole", (0.0, 0.0, 0.0)), Site("r_sole_ft", "r_sole", (0.0, 0.0, 0.0))]
    spec = RobotSpec(name="cb", links=links, sites=sites)
    spec.validate()
    return spec


# Which robot link carries each anatomical landmark (solvers/human/landmarks.py), for marker offsets.
LANDMARK_TO_LINK: dict[str, str] = {
    "head_front_l": "head", "head_front_r": "head", "head_back_l": "head", "head_back_r": "head",
    "c7": "torso", "t10": "torso", "clavicle": "torso", "sternum": "torso", "back_offset": "torso",
    "shoulder_l": "torso", "shoulder_r": "torso",
    "asis_l": "pelvis", "asis_r": "pelvis", "psis_l": "pelvis", "psis_r": "pelvis",
    "sacrum": "pelvis", "hip_center_l": "pelvis", "hip_center_r": "pelvis",
    **{f"{lm}_{s}": f"{s}_upper_arm" for lm in ("upper_arm", "elbow_lat", "elbow_med") for s in "lr"},
    **{f"{lm}_{s}": f"{s}_forearm" for lm in ("forearm", "wrist_radial", "wrist_ulnar") for s in "lr"},
    **{f"finger_{s}": f"{s}_hand" for s in "lr"},
    **{f"{lm}_{s}": f"{s}_thigh" for lm in ("thigh", "knee_lat", "knee_med") for s in "lr"},
    **{f"{lm}_{s}": f"{s}_shank" for lm in ("tibia", "ankle_lat", "ankle_med") for s in "lr"},
    **{f"{lm}_{s}": f"{s}_foot" for lm in ("heel", "toe", "metatarsal_1", "metatarsal_5") for s in "lr"},
}

# The 5-link sagittal model of the paper's identification: links lumped from both sides.
FIVE_LINK_GROUPS: dict[str, tuple[str, ...]] = {
    "foot": ("l_ankle_pitch_link", "r_ankle_pitch_link", "l_foot", "r_foot", "l_sole", "r_sole"),
    "shank": ("l_shank", "r_shank"),
    "thigh": ("l_thigh", "r_thigh"),
    "pelvis": ("pelvis", "l_hip_yaw_link", "r_hip_yaw_link", "l_hip_roll_link", "r_hip_roll_link"),
    "torso": ("waist_yaw_link", "waist_roll_link", "torso", "neck_yaw_link", "head",
              *(f"{s}_{n}" for s in "lr" for n in ("shoulder_pitch_link", "shoulder_roll_link",
                                                    "upper_arm", "forearm", "wrist_yaw_link",
                                                    "wrist_pitch_link", "hand"))),
}
# The sagittal joints between those links (each a left/right pair moving together).
FIVE_LINK_JOINTS: dict[str, tuple[str, ...]] = {
    "ankle": ("l_ankle_pitch", "r_ankle_pitch"),
    "knee": ("l_knee", "r_knee"),
    "hip": ("l_hip_pitch", "r_hip_pitch"),
    "torso": ("waist_pitch",),
}

# The seat contact, in the pelvis frame: the front bottom edge of the seat pad. As the pelvis tilts
# forward on a flat seat it pivots about this edge, which stays put (radius 0: no rolling).
SEAT_CONTACT_CENTRE: tuple[float, float, float] = (0.02, 0.0, -0.12)
SEAT_CONTACT_RADIUS = 0.0

# The commanded sitting posture before settling: thighs about 10 deg below horizontal, shanks
# slightly behind vertical (feet a little behind the knees, as people sit before rising), trunk
# leaning forward enough that the heavy backpack keeps the seated COM over the seat.
SITTING_COMMAND_RAD: dict[str, float] = {
    "l_hip_pitch": -1.48, "r_hip_pitch": -1.48,
    "l_knee": 1.88, "r_knee": 1.88,
    "l_ankle_pitch": -0.40, "r_ankle_pitch": -0.40,
    "waist_pitch": 0.30,
    "l_shoulder_pitch": -0.35, "r_shoulder_pitch": -0.35,
    "l_shoulder_roll": 0.12, "r_shoulder_roll": -0.12,
    "l_elbow": -0.9, "r_elbow": -0.9,
}


def _joints_of(spec: RobotSpec, *fragments: str) -> tuple[str, ...]:
    return tuple(n for n in spec.joint_names if any(f in n for f in fragments))


def description(directory: Path) -> RobotDescription:
    """The CB's ``RobotDescription`` (files generated into ``directory`` by build-robot)."""
    spec = cb_spec()
    return RobotDescription(
        robot_id="cb",
        directory=directory,
        urdf_file="cb.urdf",
        mjcf_file="cb.xml",
        root_link="pelvis",
        sole_frames=("l_sole", "r_sole"),
        sole_sites=("l_sole_ft", "r_sole_ft"),
        foot_length_m=FOOT_LENGTH,
        foot_width_m=FOOT_WIDTH,
        landmark_to_link=dict(LANDMARK_TO_LINK),
        five_link_groups=dict(FIVE_LINK_GROUPS),
        five_link_joints=dict(FIVE_LINK_JOINTS),
        seat_contact_centre=SEAT_CONTACT_CENTRE,
        seat_contact_radius_m=SEAT_CONTACT_RADIUS,
        spec_factory=cb_spec,
        sitting_command_rad=dict(SITTING_COMMAND_RAD),
        seat_front_ahead_m=0.06,
        joint_groups={"legs": _joints_of(spec, "hip", "knee", "ankle"), "waist": _joints_of(spec, "waist"),
                      "arms": _joints_of(spec, "shoulder", "elbow", "wrist"), "neck": _joints_of(spec, "neck")},
        distal_joints=_joints_of(spec, "shoulder", "elbow", "wrist", "neck"),
        payload_spec_factory=lambda kg: cb_spec(extra_backpack_kg=kg),
        pd_gains_note="generated MJCF: kp per joint from JointSpec.kp, kv = 0.08 kp",
    )


register_robot("cb", description)
