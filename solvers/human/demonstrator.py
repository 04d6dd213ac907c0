"""The built-in demonstrator: a synthetic 1.70 m, 68 kg person standing up from a 0.45 m chair.

Its mass distribution is deliberately *not* de Leva's (heavier head, trunk and pelvis, lighter
thighs and arms, COM positions a little off), so that the human model has something to find. Its
motion is sagittal, built from quintic blends of absolute segment angles (smooth to the second
derivative), in two styles:

- ``natural``: seat-off near 1.0 s, 3.0 s clip;
- ``elderly``: slower, deeper trunk flexion, the COM first moving down before it rises
  (Papa & Cappozzo 2000), 4.5 s clip.

Both plates follow from the demonstrator's whole-body dynamics at 1 kHz, so the combined COP is its
ZMP: the chair carries what keeps the feet COP mid-foot while seated, tapered smoothly to zero at
seat-off; the feet plate carries the rest. Markers are Plug-in-Gait full body at 100 Hz with 1 mm
noise. The C3D is written in mm with the person rising along the file's +Y, so reading it back
exercises the world-frame normalisation; the truth (COM in the world frame of the reader) is saved
beside it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.human.readers.c3d_writer import PlateSpec, write_c3d

NATURAL_CLIP = "assets/clips/sts_natural.c3d"
ELDERLY_CLIP = "assets/clips/sts_elderly.c3d"

GRAVITY = GRAVITY_M_S2
BODY_MASS_KG = 68.0
SEAT_HEIGHT_M = 0.45
PLATE_RATE_HZ = 1000.0
MARKER_RATE_HZ = 100.0
MARKER_NOISE_M = 0.001
FORCE_NOISE_N = 1.0
MOMENT_NOISE_NM = 0.3
FEET_COP_TARGET_X_M = 0.05

# Segment lengths (m).
L_SHANK, L_THIGH, L_LUMBAR, L_THORAX, L_HEAD = 0.42, 0.41, 0.128, 0.402, 0.24
L_UPPER_ARM, L_FOREARM, L_HAND = 0.29, 0.25, 0.08
ANKLE_HEIGHT_M = 0.075
HIP_HALF_WIDTH_M = 0.0898  # Harrington prediction for a 0.25 m wide pelvis
PELVIS_WIDTH_M, PELVIS_DEPTH_M = 0.25, 0.16
SHOULDER_HALF_WIDTH_M, SHOULDER_DROP_M = 0.17, 0.04

# name: (mass fraction before normalising, COM fraction proximal->distal, radius of gyration / length)
TRUE_SEGMENTS: dict[str, tuple[str, str, float, float, float]] = {
    "head": ("head_top", "neck", 0.078, 0.585, 0.41),
    "thorax": ("neck", "lumbar", 0.340, 0.500, 0.40),
    "pelvis": ("lumbar", "mid_hip", 0.125, 0.600, 0.64),
    **{k: v for s in "lr" for k, v in {
        f"upper_arm_{s}": (f"shoulder_{s}", f"elbow_{s}", 0.0240, 0.570, 0.30),
        f"forearm_{s}": (f"elbow_{s}", f"wrist_{s}", 0.0145, 0.450, 0.29),
        f"hand_{s}": (f"wrist_{s}", f"hand_{s}", 0.0055, 0.780, 0.62),
        f"thigh_{s}": (f"hip_{s}", f"knee_{s}", 0.1250, 0.415, 0.35),
        f"shank_{s}": (f"knee_{s}", f"ankle_{s}", 0.0460, 0.440, 0.27),
        f"foot_{s}": (f"heel_{s}", f"toe_{s}", 0.0140, 0.450, 0.27),
    }.items()},
}


@dataclass(frozen=True)
class Blend:
    """A quintic transition of an angle by ``delta_deg`` between t0 and t1 (s)."""

    t0: float
    t1: float
    delta_deg: float


@dataclass(frozen=True)
class Style:
    name: str
    duration_s: float
    seat_off_s: float
    shank: tuple[float, tuple[Blend, ...]]  # start angle (deg), blends
    thigh: tuple[float, tuple[Blend, ...]]
    pelvis: tuple[float, tuple[Blend, ...]]
    thorax: tuple[float, tuple[Blend, ...]]
    seed: int


SEATED_SHANK_DEG = 22.0  # knees ahead of the ankles, feet drawn in under the chair


def make_style(name: str, duration_s: float, seat_off_s: float, knee_forward_deg: float,
               legs_end_s: float, knee_peak_s: float, trunk_peak_s: float, trunk_flexion_deg: float,
               pelvis_tilt_deg: float, seed: int) -> Style:
    """A rise: the trunk (and pelvis) flex forward from 0.5 s to ``trunk_peak_s`` and extend back by
    ``legs_end_s``; from seat-off the knees first move forward, then thigh and shank extend."""
    thigh0 = seated_thigh_deg(SEATED_SHANK_DEG)
    return Style(
        name=name, duration_s=duration_s, seat_off_s=seat_off_s,
        shank=(SEATED_SHANK_DEG, (Blend(seat_off_s, knee_peak_s, knee_forward_deg),
                                  Blend(knee_peak_s, legs_end_s, -(SEATED_SHANK_DEG + knee_forward_deg)))),
        thigh=(thigh0, (Blend(seat_off_s, legs_end_s, -thigh0),)),
        pelvis=(-10.0, (Blend(0.5, trunk_peak_s, pelvis_tilt_deg),
                        Blend(trunk_peak_s, legs_end_s - 0.05, 10.0 - pelvis_tilt_deg))),
        thorax=(-5.0, (Blend(0.45, trunk_peak_s, trunk_flexion_deg),
                       Blend(trunk_peak_s, legs_end_s, 5.0 - trunk_flexion_deg))),
        seed=seed,
    )


STYLES: dict[str, Style] = {}


def smoothstep5(x: np.ndarray) -> np.ndarray:
    """Quintic 0->1 with zero first and second derivatives at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x ** 3 * (10 - 15 * x + 6 * x ** 2)


def angle_track(t: np.ndarray, spec: tuple[float, tuple[Blend, ...]]) -> np.ndarray:
    """Angle (rad) over time from a start angle and quintic blends."""
    a = np.full_like(t, spec[0])
    for b in spec[1]:
        a = a + b.delta_deg * smoothstep5((t - b.t0) / (b.t1 - b.t0))
    return np.radians(a)


def _dir(phi: np.ndarray) -> np.ndarray:
    """(T,3) unit vector tilted forward by phi from vertical, in the sagittal plane."""
    return np.stack([np.sin(phi), np.zeros_like(phi), np.cos(phi)], axis=1)


def _fwd(phi: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(phi), np.zeros_like(phi), -np.sin(phi)], axis=1)


def body_points(t: np.ndarray, style: Style) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """True joint centres / segment ends (T,3) and Plug-in-Gait markers (T,3), world frame, m."""
    n = len(t)
    ones = np.ones((n, 1))
    ey = np.array([0.0, 1.0, 0.0])
    ps, pt = angle_track(t, style.shank), angle_track(t, style.thigh)
    pp, pk = angle_track(t, style.pelvis), angle_track(t, style.thorax)
    ph = 0.6 * pk  # the head follows the trunk part way
    arm = np.radians(15.0) + 0.5 * (pk - pk[0])
    fore = arm + np.radians(25.0)
    jc: dict[str, np.ndarray] = {}
    mk: dict[str, np.ndarray] = {}
    knee_c = np.array([0.0, 0.0, ANKLE_HEIGHT_M]) + L_SHANK * _dir(ps)
    hip_c = knee_c + L_THIGH * _dir(pt)
    jc["mid_hip"] = hip_c
    up_p, fwd_p = _dir(pp), _fwd(pp)
    jc["lumbar"] = hip_c + L_LUMBAR * up_p
    up_k, fwd_k = _dir(pk), _fwd(pk)
    jc["neck"] = jc["lumbar"] + L_THORAX * up_k
    up_h, fwd_h = _dir(ph), _fwd(ph)
    jc["head_top"] = jc["neck"] + L_HEAD * up_h
    head_c = jc["neck"] + 0.625 * L_HEAD * up_h
    asis_mid = hip_c + 0.0483 * fwd_p + 0.0859 * up_p  # inverse Harrington for PW 0.25, PD 0.16
    for s, sign in (("l", 1.0), ("r", -1.0)):
        lat = sign * ey
        jc[f"ankle_{s}"] = np.array([0.0, sign * HIP_HALF_WIDTH_M, ANKLE_HEIGHT_M]) * ones
        jc[f"knee_{s}"] = knee_c + sign * HIP_HALF_WIDTH_M * ey
        jc[f"hip_{s}"] = hip_c + sign * HIP_HALF_WIDTH_M * ey
        jc[f"heel_{s}"] = np.array([-0.075, sign * HIP_HALF_WIDTH_M, 0.04]) * ones
        jc[f"toe_{s}"] = np.array([0.14, sign * (HIP_HALF_WIDTH_M - 0.01), 0.035]) * ones
        jc[f"shoulder_{s}"] = jc["neck"] + sign * SHOULDER_HALF_WIDTH_M * ey - SHOULDER_DROP_M * up_k
        d_ua = np.stack([np.sin(arm), 0 * arm, -np.cos(arm)], axis=1)
        d_fa = np.stack([np.sin(fore), 0 * fore, -np.cos(fore)], axis=1)
        n_fa = np.stack([np.cos(fore), 0 * fore, np.sin(fore)], axis=1)
        jc[f"elbow_{s}"] = jc[f"shoulder_{s}"] + L_UPPER_ARM * d_ua
        jc[f"wrist_{s}"] = jc[f"elbow_{s}"] + L_FOREARM * d_fa
        jc[f"hand_{s}"] = jc[f"wrist_{s}"] + L_HAND * d_fa
        S = "L" if s == "l" else "R"
        mk[f"{S}FHD"] = head_c + 0.09 * fwd_h + 0.06 * lat
        mk[f"{S}BHD"] = head_c - 0.09 * fwd_h + 0.06 * lat
        mk[f"{S}SHO"] = jc[f"shoulder_{s}"] + 0.05 * up_k
        mk[f"{S}UPA"] = jc[f"shoulder_{s}"] + 0.5 * L_UPPER_ARM * d_ua + 0.045 * lat
        mk[f"{S}ELB"] = jc[f"elbow_{s}"] + 0.035 * lat
        mk[f"{S}FRM"] = jc[f"elbow_{s}"] + 0.5 * L_FOREARM * d_fa + 0.04 * lat
        mk[f"{S}WRA"] = jc[f"wrist_{s}"] + 0.03 * n_fa
        mk[f"{S}WRB"] = jc[f"wrist_{s}"] - 0.03 * n_fa
        mk[f"{S}FIN"] = jc[f"hand_{s}"]
        mk[f"{S}ASI"] = asis_mid + 0.5 * PELVIS_WIDTH_M * lat
        mk[f"{S}PSI"] = asis_mid - PELVIS_DEPTH_M * fwd_p + 0.045 * lat
        mk[f"{S}THI"] = jc[f"hip_{s}"] - 0.6 * L_THIGH * _dir(pt) + 0.07 * lat
        mk[f"{S}KNE"] = jc[f"knee_{s}"] + 0.05 * lat
        mk[f"{S}TIB"] = jc[f"knee_{s}"] - 0.6 * L_SHANK * _dir(ps) + 0.055 * lat
        mk[f"{S}ANK"] = jc[f"ankle_{s}"] + 0.035 * lat
        mk[f"{S}HEE"] = jc[f"heel_{s}"]
        mk[f"{S}TOE"] = jc[f"toe_{s}"]
    mk["C7"] = jc["neck"] - 0.06 * fwd_k
    mk["CLAV"] = jc["neck"] + 0.06 * fwd_k
    mk["STRN"] = jc["neck"] + 0.09 * fwd_k - 0.15 * up_k
    mk["T10"] = jc["neck"] - 0.08 * fwd_k - 0.25 * up_k
    mk["RBAK"] = jc["neck"] - 0.07 * fwd_k - 0.12 * up_k - 0.08 * ey
    return jc, mk


def true_masses() -> dict[str, float]:
    total = sum(v[2] for v in TRUE_SEGMENTS.values())
    return {k: BODY_MASS_KG * v[2] / total for k, v in TRUE_SEGMENTS.items()}


def whole_body_dynamics(jc: dict[str, np.ndarray], rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """COM (T,3), ground force (T,3) N and ground moment about the origin (T,3) N m."""
    return segment_dynamics(jc, rate_hz, TRUE_SEGMENTS, true_masses(), BODY_MASS_KG)


def segment_dynamics(points: dict[str, np.ndarray], rate_hz: float,
                     segments: dict[str, tuple], masses: dict[str, float], body_mass_kg: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newton-Euler of a chain of slender segments: COM (T,3), ground force (T,3) N and ground
    moment about the origin (T,3) N m. ``segments[name] = (proximal, distal, _, COM fraction,
    radius of gyration fraction)`` over the named points (T,3); ``masses`` sum to ``body_mass_kg``."""
    dt = 1.0 / rate_hz
    g = np.array([0.0, 0.0, GRAVITY])
    com = np.zeros_like(next(iter(points.values())))
    force = np.zeros_like(com)
    moment = np.zeros_like(com)
    for name, (prox, dist, _, cf, rg) in segments.items():
        m = masses[name]
        p, d = points[prox], points[dist]
        c = p + cf * (d - p)
        a = np.gradient(np.gradient(c, dt, axis=0), dt, axis=0)
        axis = d - p
        length = float(np.linalg.norm(axis[0]))
        u = axis / np.linalg.norm(axis, axis=1, keepdims=True)
        u_dd = np.gradient(np.gradient(u, dt, axis=0), dt, axis=0)
        f = m * (a + g)
        com += m * c
        force += f
        moment += np.cross(c, f) + m * (rg * length) ** 2 * np.cross(u, u_dd)
    return com / body_mass_kg, force, moment


def split_wrench(t: np.ndarray, force: np.ndarray, moment: np.ndarray, seat_off_s: float,
                 chair_share: float = 0.8, taper_s: float = 0.35) -> tuple[np.ndarray, np.ndarray]:
    """Feet part (force, moment about the origin) of the total ground wrench; the chair gets the rest.

    Seated, the feet carry ``1 - chair_share`` of the load with their COP mid-foot
    (:data:`FEET_COP_TARGET_X_M`). Over ``taper_s`` before seat-off the chair share falls to zero
    (quintic) while the feet COP moves onto the whole-body ZMP, so the chair's force, moment and
    COP all stay bounded and continuous as it unloads.
    """
    cop = np.stack([-moment[:, 1] / force[:, 2], moment[:, 0] / force[:, 2]], axis=1)
    taper = 1.0 - smoothstep5((t - (seat_off_s - taper_s)) / taper_s)
    share = chair_share * taper
    f_feet = (1.0 - share)[:, None] * force
    feet_x = cop[:, 0] + taper * (FEET_COP_TARGET_X_M - cop[:, 0])
    r = np.stack([feet_x, cop[:, 1], np.zeros_like(feet_x)], axis=1)
    return f_feet, np.cross(r, f_feet)


def seated_thigh_deg(shank_deg: float, hip_height_m: float = 0.54) -> float:
    """Thigh angle (deg from vertical) that puts the hip joint centre at hip_height_m when seated."""
    knee_z = ANKLE_HEIGHT_M + L_SHANK * np.cos(np.radians(shank_deg))
    return -float(np.degrees(np.arccos((hip_height_m - knee_z) / L_THIGH)))


NATURAL = make_style("natural", duration_s=3.0, seat_off_s=1.0, knee_forward_deg=4.0, legs_end_s=2.3,
                     knee_peak_s=1.45, trunk_peak_s=1.2, trunk_flexion_deg=50.0, pelvis_tilt_deg=35.0, seed=11)
ELDERLY = make_style("elderly", duration_s=4.5, seat_off_s=1.75, knee_forward_deg=4.0, legs_end_s=3.8,
                     knee_peak_s=2.35, trunk_peak_s=1.85, trunk_flexion_deg=67.0, pelvis_tilt_deg=40.0, seed=12)
STYLES.update(natural=NATURAL, elderly=ELDERLY)


@dataclass
class DemoClip:
    style: str
    time_s: np.ndarray  # marker frames
    markers: dict[str, np.ndarray]  # label -> (T,3) world m, noisy
    com_m: np.ndarray  # (T,3) true COM at marker frames
    plate_time_s: np.ndarray
    chair_force_n: np.ndarray
    chair_moment_nm: np.ndarray  # about the world origin
    feet_force_n: np.ndarray
    feet_moment_nm: np.ndarray
    seat_off_s: float
    masses_kg: dict[str, float]


def generate(style: Style) -> DemoClip:
    """Simulate one clip (deterministic: the noise is seeded by the style)."""
    rng = np.random.default_rng(style.seed)
    n_frames = int(round(style.duration_s * MARKER_RATE_HZ))
    ratio = int(PLATE_RATE_HZ / MARKER_RATE_HZ)
    tp = np.arange(n_frames * ratio) / PLATE_RATE_HZ
    jc, mk = body_points(tp, style)
    com, force, moment = whole_body_dynamics(jc, PLATE_RATE_HZ)
    f_feet, m_feet = split_wrench(tp, force, moment, style.seat_off_s)
    f_chair, m_chair = force - f_feet, moment - m_feet
    noise = lambda shape, s: rng.normal(0.0, s, shape)  # noqa: E731
    markers = {k: v[::ratio] + noise((n_frames, 3), MARKER_NOISE_M) for k, v in mk.items()}
    return DemoClip(
        style=style.name, time_s=tp[::ratio], markers=markers, com_m=com[::ratio], plate_time_s=tp,
        chair_force_n=f_chair + noise(f_chair.shape, FORCE_NOISE_N),
        chair_moment_nm=m_chair + noise(m_chair.shape, MOMENT_NOISE_NM),
        feet_force_n=f_feet + noise(f_feet.shape, FORCE_NOISE_N),
        feet_moment_nm=m_feet + noise(m_feet.shape, MOMENT_NOISE_NM),
        seat_off_s=style.seat_off_s, masses_kg=true_masses(),
    )


# The file's axes: the person rises along file +Y; world origin at FILE_OFFSET_M in the file.
FILE_ROTATION = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
FILE_OFFSET_M = np.array([0.4, 1.1, 0.0])
# Plate axes in file coordinates, AMTI style (z down): x = file x, y = -file y, z = -file z.
PLATE_AXES = np.diag([1.0, -1.0, -1.0])
SENSOR_DEPTH_M = 0.04
CHAIR_PLATE = (np.array([-0.38, 0.0]), np.array([0.25, 0.25]))  # world centre xy, half sizes xy
FEET_PLATE = (np.array([0.08, 0.0]), np.array([0.20, 0.30]))


def plate_spec(centre_xy, half_xy, force_w, moment_w) -> PlateSpec:
    """A TYPE-2 plate in file axes carrying a world-frame wrench (moment about the world origin)."""
    centre_f = FILE_ROTATION @ np.array([centre_xy[0], centre_xy[1], 0.0]) + FILE_OFFSET_M
    # World x (half_xy[0]) runs along file y.
    a, b = half_xy[1], half_xy[0]
    cx, cy = centre_f[0], centre_f[1]
    corners = np.array([[cx + a, cy - b, 0.0], [cx - a, cy - b, 0.0], [cx - a, cy + b, 0.0], [cx + a, cy + b, 0.0]])
    sensor = centre_f - np.array([0.0, 0.0, SENSOR_DEPTH_M])
    f_action = -force_w @ FILE_ROTATION.T
    m_action_o = -moment_w @ FILE_ROTATION.T
    m_sensor = m_action_o + np.cross(FILE_OFFSET_M - sensor, f_action)
    return PlateSpec(
        corners_m=corners,
        origin_m=PLATE_AXES.T @ (centre_f - sensor),
        force_n=f_action @ PLATE_AXES,  # row-vector form of R^T f
        moment_nm=m_sensor @ PLATE_AXES,
    )


def write_demo_clip(style: Style, out_dir: str | Path) -> Path:
    """Write ``sts_<style>.c3d`` and ``sts_<style>_truth.npz`` into out_dir; returns the C3D path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    d = generate(style)
    labels = list(d.markers)
    xyz_w = np.stack([d.markers[k] for k in labels], axis=1)
    xyz_f = xyz_w @ FILE_ROTATION.T + FILE_OFFSET_M
    plates = [
        plate_spec(*CHAIR_PLATE, d.chair_force_n, d.chair_moment_nm),
        plate_spec(*FEET_PLATE, d.feet_force_n, d.feet_moment_nm),
    ]
    path = write_c3d(out / f"sts_{style.name}.c3d", labels, xyz_f, MARKER_RATE_HZ, plates,
                     analog_rate_hz=PLATE_RATE_HZ, events={"seat_off": d.seat_off_s})
    np.savez(
        out / f"sts_{style.name}_truth.npz",
        time_s=d.time_s, com_m=d.com_m, mass_kg=BODY_MASS_KG, seat_off_s=d.seat_off_s,
        segment_names=np.array(list(d.masses_kg)), segment_masses_kg=np.array(list(d.masses_kg.values())),
        style=style.name,
    )
    return path


def write_demo_clips(out_dir: str | Path) -> list[Path]:
    """Write both built-in clips (natural, elderly) with their truth files; returns the C3D paths."""
    return [write_demo_clip(s, out_dir) for s in (NATURAL, ELDERLY)]
