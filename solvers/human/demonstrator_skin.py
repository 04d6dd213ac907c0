"""An independent demonstrator: a person whose body follows none of the estimator's rules.

The built-in demonstrator (:mod:`solvers.human.demonstrator`) places its markers by exactly the rules that
:mod:`solvers.human.segment_model` inverts, so the estimator's error on it is a best case. This variant
keeps only the motion (the same styles' joint-angle tracks) and the plate/C3D writing, and builds
a different body around them:

- **Mass table:** Dempster (1955) as tabulated by Winter (*Biomechanics and Motor Control of Human
  Movement*, table 4.1): mass fractions, COM positions along each segment and radii of gyration.
  The trunk has four pieces (head-and-neck, thorax, abdomen, pelvis) and bends at two spinal joints,
  where the estimator has three pieces and one rigid trunk line.
- **Joint centres:** hips by Bell et al. (1990) from the pelvis width alone (19 % PW posterior,
  30 % inferior, 36 % lateral), on a pelvis 0.24 m wide and 0.17 m deep; knee and ankle markers on
  the epicondyle and malleolus skin of a 0.105 m knee and a 0.075 m ankle (plus a 7 mm marker
  radius); the acromion marker 0.06 m above the shoulder centre; the foot runs from the ankle to
  the second metatarsal head.
- **Skin markers:** every marker is misplaced by 1-2 cm in a seeded random direction fixed in its
  segment, and slides on the skin (soft-tissue artefact) in proportion to the change of the joint
  angle under it, in a seeded direction per marker, up to about 2.5 cm on the thigh.

Truth (COM of the Dempster body) and plates follow from this body's own dynamics at 1 kHz, exactly
as for the clean variant. 1.78 m, 74 kg.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.human.readers.c3d_writer import write_c3d
from solvers.human.demonstrator import (
    segment_dynamics,
    CHAIR_PLATE, ELDERLY, FEET_PLATE, FILE_OFFSET_M, FILE_ROTATION, FORCE_NOISE_N, MARKER_NOISE_M,
    MARKER_RATE_HZ, MOMENT_NOISE_NM, NATURAL, PLATE_RATE_HZ, DemoClip, Style, angle_track, plate_spec,
    split_wrench,
)

NATURAL_SKIN_CLIP = "assets/clips/sts_natural_skin.c3d"
ELDERLY_SKIN_CLIP = "assets/clips/sts_elderly_skin.c3d"
SKIN_SEEDS = {"natural": 21, "elderly": 22}

GRAVITY = GRAVITY_M_S2
BODY_MASS_KG = 74.0

# Segment lengths (m) of this person.
SHANK_M, THIGH_M, ANKLE_Z_M = 0.43, 0.43, 0.08
PELVIS_M, ABDOMEN_M, THORAX_M, HEAD_NECK_M = 0.10, 0.16, 0.30, 0.16
UPPER_ARM_M, FOREARM_M, HAND_M = 0.30, 0.26, 0.09
# The L4/L5 joint sits behind the hip line.
LUMBAR_BEHIND_HIP_M = 0.02

PELVIS_WIDTH_M, PELVIS_DEPTH_M = 0.24, 0.17
# Bell et al. 1990, as fractions of the inter-ASIS width.
BELL_POSTERIOR, BELL_INFERIOR, BELL_LATERAL = 0.19, 0.30, 0.36
MARKER_RADIUS_M = 0.007
KNEE_WIDTH_M, ANKLE_WIDTH_M, ELBOW_WIDTH_M = 0.105, 0.075, 0.07
ACROMION_ABOVE_SHOULDER_M = 0.06
SHOULDER_SPAN_M, SHOULDER_BELOW_NECK_M = 0.18, 0.045

PLACEMENT_ERROR_M = (0.01, 0.02)

# Dempster via Winter: (proximal, distal, mass fraction, COM fraction from proximal, rg / length).
# Winter lists no radii for the trunk pieces; these give them 8-12 cm, like a trunk's depth.
DEMPSTER: dict[str, tuple[str, str, float, float, float]] = {
    "head_neck": ("neck", "ear", 0.081, 1.000, 0.495),
    "thorax": ("neck", "t12", 0.216, 0.820, 0.40),
    "abdomen": ("t12", "l5", 0.139, 0.440, 0.55),
    "pelvis": ("l5", "mid_hip", 0.142, 0.105, 0.85),
    **{k: v for s in "lr" for k, v in {
        f"upper_arm_{s}": (f"shoulder_{s}", f"elbow_{s}", 0.028, 0.436, 0.322),
        f"forearm_{s}": (f"elbow_{s}", f"wrist_{s}", 0.016, 0.430, 0.303),
        f"hand_{s}": (f"wrist_{s}", f"knuckle_{s}", 0.006, 0.506, 0.297),
        f"thigh_{s}": (f"hip_{s}", f"knee_{s}", 0.100, 0.433, 0.323),
        f"shank_{s}": (f"knee_{s}", f"ankle_{s}", 0.0465, 0.433, 0.302),
        f"foot_{s}": (f"ankle_{s}", f"mt2_{s}", 0.0145, 0.500, 0.475),
    }.items()},
}


@dataclass(frozen=True)
class SkinMarker:
    """A marker on a segment: nominal point in the segment frame (x fwd, y left, z along the segment),
    and the joint angle whose change drags the skin (soft-tissue artefact, m per rad)."""

    segment: str
    joint: str
    sta_m_per_rad: float


def _frame(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward and up axes (T,3) of a sagittal segment tilted forward by phi from vertical."""
    up = np.stack([np.sin(phi), np.zeros_like(phi), np.cos(phi)], axis=1)
    fwd = np.stack([np.cos(phi), np.zeros_like(phi), -np.sin(phi)], axis=1)
    return fwd, up


EY = np.array([0.0, 1.0, 0.0])


def segment_angles(t: np.ndarray, style: Style) -> dict[str, np.ndarray]:
    """Absolute sagittal angles (rad, forward from vertical; arms from hanging) of every segment."""
    ps, pt = angle_track(t, style.shank), angle_track(t, style.thigh)
    pp, pk = angle_track(t, style.pelvis), angle_track(t, style.thorax)
    arm = np.radians(12.0) + 0.55 * (pk - pk[0])
    return {"shank": ps, "thigh": pt, "pelvis": pp, "abdomen": 0.5 * (pp + pk), "thorax": pk,
            "head": 0.55 * pk, "upper_arm": np.pi - arm, "forearm": np.pi - (arm + np.radians(30.0)),
            "foot": np.zeros_like(t)}


def joint_angles(ang: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Relative joint angles (rad) that drive the soft-tissue artefact."""
    return {"knee": ang["shank"] - ang["thigh"], "hip": ang["pelvis"] - ang["thigh"],
            "lumbar": ang["thorax"] - ang["pelvis"], "neck": ang["head"] - ang["thorax"],
            "shoulder": ang["upper_arm"] - ang["thorax"], "elbow": ang["forearm"] - ang["upper_arm"],
            "ankle": ang["shank"]}


def skeleton(ang: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Joint centres and segment ends (T,3) m of the Dempster body."""
    n = len(ang["shank"])
    hip_half = BELL_LATERAL * PELVIS_WIDTH_M
    p: dict[str, np.ndarray] = {}
    ankle_c = np.tile([0.0, 0.0, ANKLE_Z_M], (n, 1))
    knee_c = ankle_c + SHANK_M * _frame(ang["shank"])[1]
    hip_c = knee_c + THIGH_M * _frame(ang["thigh"])[1]
    fwd_p, up_p = _frame(ang["pelvis"])
    p["mid_hip"] = hip_c
    p["l5"] = hip_c + PELVIS_M * up_p - LUMBAR_BEHIND_HIP_M * fwd_p
    p["t12"] = p["l5"] + ABDOMEN_M * _frame(ang["abdomen"])[1]
    fwd_k, up_k = _frame(ang["thorax"])
    p["neck"] = p["t12"] + THORAX_M * up_k
    p["ear"] = p["neck"] + HEAD_NECK_M * _frame(ang["head"])[1]
    for s, sign in (("l", 1.0), ("r", -1.0)):
        lat = sign * EY
        p[f"ankle_{s}"] = ankle_c + hip_half * lat
        p[f"knee_{s}"] = knee_c + hip_half * lat
        p[f"hip_{s}"] = hip_c + hip_half * lat
        p[f"mt2_{s}"] = np.tile([0.145, sign * (hip_half - 0.01), 0.02], (n, 1))
        p[f"shoulder_{s}"] = p["neck"] + SHOULDER_SPAN_M * lat - SHOULDER_BELOW_NECK_M * up_k
        p[f"elbow_{s}"] = p[f"shoulder_{s}"] + UPPER_ARM_M * _frame(ang["upper_arm"])[1]
        p[f"wrist_{s}"] = p[f"elbow_{s}"] + FOREARM_M * _frame(ang["forearm"])[1]
        p[f"knuckle_{s}"] = p[f"wrist_{s}"] + HAND_M * _frame(ang["forearm"])[1]
    return p


def nominal_markers() -> dict[str, tuple[SkinMarker, str, np.ndarray]]:
    """Marker label -> (segment and artefact joint, anchor point, offset in the segment frame)."""
    bell_up = BELL_INFERIOR * PELVIS_WIDTH_M
    bell_back = BELL_POSTERIOR * PELVIS_WIDTH_M
    out: dict[str, tuple[SkinMarker, str, np.ndarray]] = {
        "C7": (SkinMarker("thorax", "lumbar", 0.006), "neck", np.array([-0.065, 0.0, 0.0])),
        "CLAV": (SkinMarker("thorax", "lumbar", 0.006), "neck", np.array([0.065, 0.0, 0.01])),
        "STRN": (SkinMarker("thorax", "lumbar", 0.006), "neck", np.array([0.095, 0.0, -0.17])),
        "T10": (SkinMarker("thorax", "lumbar", 0.008), "neck", np.array([-0.09, 0.0, -0.24])),
        "RBAK": (SkinMarker("thorax", "lumbar", 0.006), "neck", np.array([-0.08, -0.08, -0.13])),
    }
    for s, sign in (("l", 1.0), ("r", -1.0)):
        S = "L" if s == "l" else "R"
        hip_half = BELL_LATERAL * PELVIS_WIDTH_M
        # The ASIS midpoint from the hip centre by Bell's regression, put back in the pelvis frame.
        asis = np.array([bell_back, -sign * hip_half, bell_up])
        out.update({
            f"{S}FHD": (SkinMarker("head", "neck", 0.002), "ear", np.array([0.10, sign * 0.055, 0.03])),
            f"{S}BHD": (SkinMarker("head", "neck", 0.002), "ear", np.array([-0.08, sign * 0.055, 0.03])),
            f"{S}SHO": (SkinMarker("thorax", "shoulder", 0.010), f"shoulder_{s}",
                        np.array([0.0, 0.0, ACROMION_ABOVE_SHOULDER_M])),
            f"{S}UPA": (SkinMarker("upper_arm", "shoulder", 0.006), f"shoulder_{s}",
                        np.array([0.0, sign * 0.05, 0.5 * UPPER_ARM_M])),
            f"{S}ELB": (SkinMarker("upper_arm", "elbow", 0.004), f"elbow_{s}",
                        np.array([0.0, sign * (0.5 * ELBOW_WIDTH_M + MARKER_RADIUS_M), 0.0])),
            f"{S}FRM": (SkinMarker("forearm", "elbow", 0.005), f"elbow_{s}",
                        np.array([0.0, sign * 0.045, 0.5 * FOREARM_M])),
            f"{S}WRA": (SkinMarker("forearm", "elbow", 0.002), f"wrist_{s}", np.array([0.03, 0.0, 0.0])),
            f"{S}WRB": (SkinMarker("forearm", "elbow", 0.002), f"wrist_{s}", np.array([-0.03, 0.0, 0.0])),
            f"{S}FIN": (SkinMarker("forearm", "elbow", 0.002), f"knuckle_{s}", np.array([0.0, 0.0, 0.0])),
            f"{S}ASI": (SkinMarker("pelvis", "hip", 0.010), f"hip_{s}",
                        asis + np.array([0.0, sign * 0.5 * PELVIS_WIDTH_M, 0.0])),
            f"{S}PSI": (SkinMarker("pelvis", "hip", 0.008), f"hip_{s}",
                        asis + np.array([-PELVIS_DEPTH_M, sign * 0.045, 0.0])),
            f"{S}THI": (SkinMarker("thigh", "knee", 0.015), f"knee_{s}",
                        np.array([0.0, sign * 0.075, 0.45 * THIGH_M])),
            f"{S}KNE": (SkinMarker("thigh", "knee", 0.010), f"knee_{s}",
                        np.array([0.0, sign * (0.5 * KNEE_WIDTH_M + MARKER_RADIUS_M), 0.0])),
            f"{S}TIB": (SkinMarker("shank", "knee", 0.008), f"ankle_{s}",
                        np.array([0.0, sign * 0.06, 0.4 * SHANK_M])),
            f"{S}ANK": (SkinMarker("shank", "ankle", 0.003), f"ankle_{s}",
                        np.array([0.0, sign * (0.5 * ANKLE_WIDTH_M + MARKER_RADIUS_M), 0.0])),
            f"{S}HEE": (SkinMarker("foot", "ankle", 0.0), f"ankle_{s}", np.array([-0.075, 0.0, -0.04])),
            f"{S}TOE": (SkinMarker("foot", "ankle", 0.0), f"mt2_{s}", np.array([0.0, 0.0, 0.015])),
        })
    return out


def _unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def skin_markers(t: np.ndarray, style: Style, seed: int) -> dict[str, np.ndarray]:
    """Marker trajectories (T,3) m in the world frame, with placement error and soft-tissue artefact
    (no measurement noise). The same seed gives the same misplacement for every style frame."""
    rng = np.random.default_rng(seed)
    ang = segment_angles(t, style)
    joints = joint_angles(ang)
    pts = skeleton(ang)
    spec = nominal_markers()
    labels = list(spec)
    directions = _unit_vectors(rng, len(labels))
    magnitudes = rng.uniform(*PLACEMENT_ERROR_M, size=len(labels))
    sta_dirs = _unit_vectors(rng, len(labels))
    out: dict[str, np.ndarray] = {}
    for k, label in enumerate(labels):
        m, anchor, offset = spec[label]
        fwd, up = _frame(ang[m.segment])
        if m.segment in ("upper_arm", "forearm"):
            # An arm's angle is measured from hanging, so its "up" runs down the arm (the offsets'
            # z) and the frame's x points back: turn it to point forward.
            fwd = -fwd
        dq = joints[m.joint] - joints[m.joint][0]
        local = offset + directions[k] * magnitudes[k] + np.outer(m.sta_m_per_rad * dq, sta_dirs[k])
        out[label] = pts[anchor] + local[..., 0:1] * fwd + local[..., 1:2] * EY + local[..., 2:3] * up
    return out


def true_masses() -> dict[str, float]:
    total = sum(v[2] for v in DEMPSTER.values())
    return {k: BODY_MASS_KG * v[2] / total for k, v in DEMPSTER.items()}


def dynamics(pts: dict[str, np.ndarray], rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """COM (T,3), ground force (T,3) N and ground moment about the origin (T,3) N m of the body."""
    return segment_dynamics(pts, rate_hz, DEMPSTER, true_masses(), BODY_MASS_KG)


def generate_skin(style: Style) -> DemoClip:
    """Simulate one skin-marker clip of a style (deterministic, seeded per style)."""
    seed = SKIN_SEEDS[style.name]
    n_frames = int(round(style.duration_s * MARKER_RATE_HZ))
    ratio = int(PLATE_RATE_HZ / MARKER_RATE_HZ)
    tp = np.arange(n_frames * ratio) / PLATE_RATE_HZ
    pts = skeleton(segment_angles(tp, style))
    com, force, moment = dynamics(pts, PLATE_RATE_HZ)
    f_feet, m_feet = split_wrench(tp, force, moment, style.seat_off_s)
    f_chair, m_chair = force - f_feet, moment - m_feet
    t = tp[::ratio]
    rng = np.random.default_rng(seed + 1000)
    noise = lambda shape, s: rng.normal(0.0, s, shape)  # noqa: E731
    markers = {k: v + noise(v.shape, MARKER_NOISE_M) for k, v in skin_markers(t, style, seed).items()}
    return DemoClip(
        style=style.name, time_s=t, markers=markers, com_m=com[::ratio], plate_time_s=tp,
        chair_force_n=f_chair + noise(f_chair.shape, FORCE_NOISE_N),
        chair_moment_nm=m_chair + noise(m_chair.shape, MOMENT_NOISE_NM),
        feet_force_n=f_feet + noise(f_feet.shape, FORCE_NOISE_N),
        feet_moment_nm=m_feet + noise(m_feet.shape, MOMENT_NOISE_NM),
        seat_off_s=style.seat_off_s, masses_kg=true_masses(),
    )


def write_skin_clip(style: Style, out_dir: str | Path) -> Path:
    """Write ``sts_<style>_skin.c3d`` and its ``_truth.npz`` into out_dir; returns the C3D path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    d = generate_skin(style)
    labels = list(d.markers)
    xyz_f = np.stack([d.markers[k] for k in labels], axis=1) @ FILE_ROTATION.T + FILE_OFFSET_M
    plates = [plate_spec(*CHAIR_PLATE, d.chair_force_n, d.chair_moment_nm),
              plate_spec(*FEET_PLATE, d.feet_force_n, d.feet_moment_nm)]
    stem = f"sts_{style.name}_skin"
    path = write_c3d(out / f"{stem}.c3d", labels, xyz_f, MARKER_RATE_HZ, plates,
                     analog_rate_hz=PLATE_RATE_HZ, events={"seat_off": d.seat_off_s})
    np.savez(out / f"{stem}_truth.npz", time_s=d.time_s, com_m=d.com_m, mass_kg=BODY_MASS_KG,
             seat_off_s=d.seat_off_s, segment_names=np.array(list(d.masses_kg)),
             segment_masses_kg=np.array(list(d.masses_kg.values())), style=style.name,
             mass_table="Dempster (Winter table 4.1)")
    return path


def write_skin_clips(out_dir: str | Path) -> list[Path]:
    """Write the skin variant of both styles (natural, elderly); returns the C3D paths."""
    return [write_skin_clip(s, out_dir) for s in (NATURAL, ELDERLY)]
