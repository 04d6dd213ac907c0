"""Human skeletal model: joint centres from markers, de Leva (1996) segment inertias, whole-body COM,
simulated COP (multibody ZMP) and automatic mass scaling against the measured COP.

All positions in metres in the clip's world frame (Z up, X forward, Y left; floor at z=0).

Segments (15): head, thorax (de Leva upper + middle trunk), pelvis (lower trunk), and per side upper
arm, forearm, hand, thigh, shank, foot. Each runs from a proximal to a distal point; its COM lies at
``com_fraction`` of the way, and its transverse inertia is ``m (r L)^2`` with ``r`` the mean of de
Leva's sagittal and transverse radii of gyration (spin about the long axis is ignored).

The simulated COP is where the ground reaction that the model's motion needs crosses the floor:
    F = sum m_i (a_i + g z),  M_O = sum [c_i x m_i (a_i + g z) + dH_i/dt],
    cop_x = -M_y / F_z,  cop_y = M_x / F_z,
with dH_i/dt = I_i (u_i x u_i'') for a segment of unit axis u_i. Derivatives use Savitzky-Golay
filters; the measured COP is smoothed by the same filter so both see the same bandwidth.

Newton check: wherever the whole body stands on measured plates, ``m (c'' + g) = sum F``. Its
residual (% of body weight) and the COM against the ground force integrated twice over a short
standing window test the COM without any truth; the residual also joins the COP in the mass fit.
Scaling whose factors sit at their bounds, or that does not improve the COP, is reported as not
trusted and not applied (the table's masses stay).

Segment lengths are measured, not fitted. The COP and the force residual see the segments only
through the whole-body COM and its acceleration, i.e. through sums of ``m_i c_i``. Along a segment,
a length change moves ``c_i`` exactly as a change of its COM fraction does, and across segments the
nine mass factors already leave directions the data cannot tell apart (they need the pull towards
1). Length factors would add as many unobservable directions, and would also move the joint centres
away from the markers that define them. Marker-placement bias, which is what wrong lengths mostly
stand for, is absorbed instead by one horizontal model shift in the fit.
"""
from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.human.clip import MAX_MARKER_COORD_M, Clip, cop_from_wrench
from solvers.errors import InputError
from solvers.filters import savgol_filter
from solvers.least_squares import bounded_least_squares

log = logging.getLogger(__name__)

GRAVITY = GRAVITY_M_S2
# Bounds of the automatic scaling, per segment mass fraction (symmetric segments share a factor).
MASS_SCALE_BOUNDS = (0.7, 1.3)
# The total mass from the plates (solvers.human.body_mass) may be refitted this much against the
# Newton residual.
TOTAL_MASS_SCALE_BOUNDS = (0.95, 1.05)
# A factor this close to a bound counts as clamped.
BOUND_TOLERANCE = 1e-3
# Scaling that lowers the COP RMS by less than this fraction did not earn its factors.
MIN_COP_IMPROVEMENT = 0.02
# Length that 100 % of body weight of force residual counts as in the fit (1 % BW ~ 2.5 mm of COP):
# marker noise alone leaves about 1 % BW, which must not outweigh the COP.
FORCE_RESIDUAL_WEIGHT_M = 0.25
# Length of the standing-phase window over which the GRF is integrated twice.
GRF_INTEGRAL_WINDOW_S = 0.75
# Largest horizontal shift of the model the COP fit may apply (m): markers misplaced by 1-2 cm move
# the model COM by about a centimetre; more says the marker set is wrong, not misplaced.
COM_OFFSET_BOUND_M = 0.03
FIT_COM_OFFSET = True
DEFAULT_MASS_KG = 70.0
SG_WINDOW_S = 0.21
SG_ORDER = 3

# Half widths from a lateral marker to the joint centre (m), used when no medial marker exists
# (Plug-in-Gait style: half the joint width plus a marker radius).
KNEE_HALF_WIDTH_M = 0.05
ANKLE_HALF_WIDTH_M = 0.035
ELBOW_HALF_WIDTH_M = 0.035
SHOULDER_OFFSET_M = 0.05
# de Leva lower-trunk length as a fraction of the neck-to-mid-hip distance (145.7 / 603.3 mm).
LUMBAR_FRACTION = 0.2415
# Head markers sit at this fraction of the neck-to-vertex length.
HEAD_MARKER_FRACTION = 0.625


@dataclass(frozen=True)
class Segment:
    name: str
    proximal: str
    distal: str
    mass_fraction: float
    com_fraction: float  # from proximal to distal
    gyration: float  # transverse radius of gyration / length
    group: str  # scaling group: symmetric segments share one factor


def _seg(name, prox, dist, mf, cf, r_sag, r_tr, group=None) -> Segment:
    return Segment(name, prox, dist, mf, cf, 0.5 * (r_sag + r_tr), group or name)


# de Leva (1996), male table. Thorax = upper + middle trunk combined (CERV -> OMPH).
DE_LEVA: tuple[Segment, ...] = (
    _seg("head", "head_top", "neck", 0.0694, 0.5976, 0.362, 0.376),
    _seg("thorax", "neck", "lumbar", 0.3229, 0.507, 0.391, 0.33),
    _seg("pelvis", "lumbar", "mid_hip", 0.1117, 0.6115, 0.615, 0.551),
    *(s for side in "lr" for s in (
        _seg(f"upper_arm_{side}", f"shoulder_{side}", f"elbow_{side}", 0.0271, 0.5772, 0.285, 0.269, "upper_arm"),
        _seg(f"forearm_{side}", f"elbow_{side}", f"wrist_{side}", 0.0162, 0.4574, 0.276, 0.265, "forearm"),
        _seg(f"hand_{side}", f"wrist_{side}", f"hand_{side}", 0.0061, 0.7900, 0.628, 0.513, "hand"),
        _seg(f"thigh_{side}", f"hip_{side}", f"knee_{side}", 0.1416, 0.4095, 0.329, 0.329, "thigh"),
        _seg(f"shank_{side}", f"knee_{side}", f"ankle_{side}", 0.0433, 0.4459, 0.255, 0.249, "shank"),
        _seg(f"foot_{side}", f"heel_{side}", f"toe_{side}", 0.0137, 0.4415, 0.257, 0.245, "foot"),
    )),
)

SKELETON_EDGES: list[tuple[str, str]] = [
    ("head_top", "neck"), ("neck", "lumbar"), ("lumbar", "mid_hip"), ("hip_l", "hip_r"),
    *(e for s in "lr" for e in (
        ("neck", f"shoulder_{s}"), (f"shoulder_{s}", f"elbow_{s}"), (f"elbow_{s}", f"wrist_{s}"),
        (f"wrist_{s}", f"hand_{s}"), (f"hip_{s}", f"knee_{s}"), (f"knee_{s}", f"ankle_{s}"),
        (f"ankle_{s}", f"heel_{s}"), (f"heel_{s}", f"toe_{s}"), (f"ankle_{s}", f"toe_{s}"),
    )),
]


@dataclass
class HumanEstimate:
    """Result of :func:`estimate_human`, at the clip's marker rate."""

    time_s: np.ndarray
    com_m: np.ndarray  # (T,3)
    cop_sim_m: np.ndarray  # (T,3), z = 0
    cop_measured_m: np.ndarray  # (T,3), NaN where no valid measurement
    valid_cop_mask: np.ndarray  # (T,) frames used for the COP fit and RMS
    joint_centres: dict[str, np.ndarray]
    skeleton_edges: list[tuple[str, str]]
    mass_kg: float
    mass_source: str  # 'argument' | 'plates' | 'default'
    segment_masses_kg: dict[str, float]
    mass_scale: dict[str, float]  # per scaling group
    cop_rms_m: float
    cop_rms_before_scaling_m: float
    com_before_scaling_m: np.ndarray
    cop_fit_frames: str  # 'all' (chair + feet plates) | 'after_seat_off' | 'none'
    segments: tuple[Segment, ...] = field(default=DE_LEVA)
    # Newton check: m (c'' + g) against the plates wherever the whole body stands on them.
    newton_mask: np.ndarray | None = None  # (T,) frames of the check
    residual_force_rms_pct_bw: float = float("nan")
    residual_force_rms_before_scaling_pct_bw: float = float("nan")
    com_vs_grf_integral_rms_m: float = float("nan")
    grf_integral_window_s: tuple[float, float] | None = None
    # None when scaling was off; False with a reason when the fitted factors were not applied.
    scaling_trusted: bool | None = None
    scaling_untrusted_reason: str | None = None
    mass_scale_fitted: dict[str, float] | None = None  # what the fit returned, applied only if trusted
    total_mass_factor_fitted: float | None = None
    com_offset_m: np.ndarray = field(default_factory=lambda: np.zeros(2))  # horizontal shift applied
    # What the user should know about the body mass (the warnings logged), and the force-data
    # measurement behind it (solvers.human.body_mass.BodyMass.to_json()).
    mass_notes: tuple[str, ...] = ()
    mass_measurement: dict | None = None


# ---------------------------------------------------------------- joint centres


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n


def _fill(x: np.ndarray) -> np.ndarray:
    """Interpolate NaN rows of a (T,3) track over time (joint centres must be continuous)."""
    ok = np.all(np.isfinite(x), axis=1)
    if ok.all() or ok.sum() < 2:
        return x
    t = np.arange(len(x))
    return np.stack([np.interp(t, t[ok], x[ok, k]) for k in range(3)], axis=1)


def _m(clip: Clip, name: str) -> np.ndarray | None:
    return _fill(clip.marker(name)) if clip.has(name) else None


def _mean(*xs: np.ndarray | None) -> np.ndarray | None:
    xs = [x for x in xs if x is not None]
    return None if not xs else sum(xs) / len(xs)


def pelvis_frame(clip: Clip) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float]:
    """ISB pelvis frame per frame: origin (mid-ASIS), anterior, up, left axes (T,3), width, depth (m)."""
    asis_l, asis_r = _m(clip, "asis_l"), _m(clip, "asis_r")
    back = _mean(_m(clip, "psis_l"), _m(clip, "psis_r"))
    if back is None:
        back = _m(clip, "sacrum")
    if asis_l is None or asis_r is None or back is None:
        raise InputError("the pelvis needs both ASIS markers and PSIS (or SACR) markers")
    origin = 0.5 * (asis_l + asis_r)
    left = _unit(asis_l - asis_r)
    fwd = origin - back
    fwd = _unit(fwd - np.sum(fwd * left, axis=1, keepdims=True) * left)
    up = np.cross(fwd, left)
    width = float(np.nanmedian(np.linalg.norm(asis_l - asis_r, axis=1)))
    depth = float(np.nanmedian(np.linalg.norm(origin - back, axis=1)))
    return origin, fwd, up, left, width, depth


def harrington_hip_centres(origin, fwd, up, left, width_m: float, depth_m: float):
    """Hip joint centres (Harrington et al. 2007, J Biomech 40:595), left and right (T,3) m.

    In mm, in the ISB pelvis frame: x = -0.24 PD - 9.9, y = -0.30 PW - 10.9, z = +-(0.33 PW + 7.3).
    """
    pw, pd = width_m * 1000.0, depth_m * 1000.0
    x = (-0.24 * pd - 9.9) / 1000.0
    y = (-0.30 * pw - 10.9) / 1000.0
    z = (0.33 * pw + 7.3) / 1000.0
    base = origin + x * fwd + y * up
    return base + z * left, base - z * left


def joint_centres(clip: Clip) -> dict[str, np.ndarray]:
    """Joint centres and segment end points (T,3) m from the clip's landmarks.

    Missing arm or head markers are replaced by a neutral posture (arms hanging along the trunk),
    so every segment of :data:`DE_LEVA` gets end points.
    """
    origin, fwd, up, left, width, depth = pelvis_frame(clip)
    jc: dict[str, np.ndarray] = {}
    hip_l, hip_r = harrington_hip_centres(origin, fwd, up, left, width, depth)
    jc["hip_l"] = _m(clip, "hip_center_l") if clip.has("hip_center_l") else hip_l
    jc["hip_r"] = _m(clip, "hip_center_r") if clip.has("hip_center_r") else hip_r
    jc["mid_hip"] = 0.5 * (jc["hip_l"] + jc["hip_r"])
    jc["neck"] = _neck(clip)
    trunk_len = float(np.nanmedian(np.linalg.norm(jc["neck"] - jc["mid_hip"], axis=1)))
    jc["lumbar"] = jc["mid_hip"] + up * (LUMBAR_FRACTION * trunk_len)
    trunk_up = _unit(jc["neck"] - jc["lumbar"])
    heads = [m for m in (_m(clip, n) for n in ("head_front_l", "head_front_r", "head_back_l", "head_back_r"))
             if m is not None]
    if heads:
        centre = sum(heads) / len(heads)
        jc["head_top"] = jc["neck"] + (centre - jc["neck"]) / HEAD_MARKER_FRACTION
    else:
        jc["head_top"] = jc["neck"] + trunk_up * (0.45 * trunk_len)
    for s, sign in (("l", 1.0), ("r", -1.0)):
        lateral = sign * left
        sho = _m(clip, f"shoulder_{s}")
        jc[f"shoulder_{s}"] = (sho - SHOULDER_OFFSET_M * trunk_up if sho is not None
                               else jc["neck"] + lateral * 0.33 * trunk_len - trunk_up * 0.08 * trunk_len)
        elb = _pair(clip, f"elbow_lat_{s}", f"elbow_med_{s}", lateral, ELBOW_HALF_WIDTH_M)
        jc[f"elbow_{s}"] = elb if elb is not None else jc[f"shoulder_{s}"] - trunk_up * 0.55 * trunk_len
        wr = _mean(_m(clip, f"wrist_radial_{s}"), _m(clip, f"wrist_ulnar_{s}"))
        jc[f"wrist_{s}"] = wr if wr is not None else jc[f"elbow_{s}"] - trunk_up * 0.48 * trunk_len
        fin = _m(clip, f"finger_{s}")
        jc[f"hand_{s}"] = (fin if fin is not None
                           else jc[f"wrist_{s}"] + _unit(jc[f"wrist_{s}"] - jc[f"elbow_{s}"]) * 0.15 * trunk_len)
        knee = _pair(clip, f"knee_lat_{s}", f"knee_med_{s}", lateral, KNEE_HALF_WIDTH_M)
        ankle = _pair(clip, f"ankle_lat_{s}", f"ankle_med_{s}", lateral, ANKLE_HALF_WIDTH_M)
        if knee is None or ankle is None:
            raise InputError(f"the {'left' if s == 'l' else 'right'} leg needs knee and ankle markers")
        jc[f"knee_{s}"], jc[f"ankle_{s}"] = knee, ankle
        heel = _m(clip, f"heel_{s}")
        toe = _m(clip, f"toe_{s}")
        if toe is None:
            toe = _m(clip, f"metatarsal_5_{s}")
            if toe is not None:
                toe = toe - lateral * 0.03
        if heel is None:
            heel = ankle - fwd * 0.06 - np.array([0.0, 0.0, 0.04])
        if toe is None:
            toe = ankle + fwd * 0.15 - np.array([0.0, 0.0, 0.04])
        jc[f"heel_{s}"], jc[f"toe_{s}"] = heel, toe
    return jc


def _pair(clip: Clip, lat: str, med: str, lateral: np.ndarray, half_width: float) -> np.ndarray | None:
    a, b = _m(clip, lat), _m(clip, med)
    if a is not None and b is not None:
        return 0.5 * (a + b)
    if a is not None:
        return a - lateral * half_width
    if b is not None:
        return b + lateral * half_width
    return None


def _neck(clip: Clip) -> np.ndarray:
    c7 = _m(clip, "c7")
    front = _m(clip, "clavicle")
    if front is None:
        front = _m(clip, "sternum")
    if c7 is not None and front is not None:
        return 0.5 * (c7 + front)
    sho = _mean(_m(clip, "shoulder_l"), _m(clip, "shoulder_r"))
    if c7 is not None and sho is not None:
        return 0.5 * (c7 + sho)
    if c7 is not None:
        return c7
    raise InputError("the trunk needs a C7 marker")


# ---------------------------------------------------------------- dynamics


def _sg(x: np.ndarray, rate_hz: float, deriv: int = 0, window_s: float = SG_WINDOW_S) -> np.ndarray:
    w = int(round(window_s * rate_hz)) | 1
    w = min(w, (len(x) - 1) | 1 if len(x) % 2 == 0 else len(x))
    if w <= SG_ORDER + 1:
        raise InputError(f"clip too short ({len(x)} frames) for the derivative filter")
    return savgol_filter(x, w, SG_ORDER, deriv=deriv, delta=1.0 / rate_hz, axis=0)


@dataclass
class SegmentTerms:
    """Per-segment trajectories and the mass-linear terms of the ground wrench."""

    com: np.ndarray  # (S,T,3) segment COMs
    force: np.ndarray  # (S,T,3) ground force per unit mass: a + g z
    moment: np.ndarray  # (S,T,3) moment about the origin per unit mass
    names: list[str]


def segment_terms(jc: dict[str, np.ndarray], rate_hz: float,
                  segments: tuple[Segment, ...] = DE_LEVA) -> SegmentTerms:
    """COM, acceleration and angular-momentum-rate terms of each segment (per kg of segment)."""
    g = np.array([0.0, 0.0, GRAVITY])
    # All segments go through each filter at once, as (T,S,3): the filter treats every column
    # alike, and one call instead of one per segment saves most of the estimate's time.
    prox = np.stack([jc[s.proximal] for s in segments], axis=1)
    dist = np.stack([jc[s.distal] for s in segments], axis=1)
    frac = np.array([s.com_fraction for s in segments])[None, :, None]
    c = prox + frac * (dist - prox)
    c_s = _sg(c, rate_hz)
    a = _sg(c, rate_hz, deriv=2)
    axis = dist - prox
    length = np.nanmedian(np.linalg.norm(axis, axis=2), axis=0)  # (S,)
    u = _unit(_sg(axis, rate_hz))
    u_dd = _sg(_unit(axis), rate_hz, deriv=2)
    inertia = (np.array([s.gyration for s in segments]) * length) ** 2
    hdot = inertia[None, :, None] * np.cross(u, u_dd)
    f = a + g
    moments = np.cross(c_s, f) + hdot
    return SegmentTerms(np.moveaxis(c_s, 1, 0).copy(), np.moveaxis(f, 1, 0).copy(),
                        np.moveaxis(moments, 1, 0).copy(), [s.name for s in segments])


def com_and_cop(terms: SegmentTerms, masses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whole-body COM (T,3) and simulated COP on the floor (T,3) for segment masses (S,) kg."""
    m = masses[:, None, None]
    com = (m * terms.com).sum(0) / masses.sum()
    f = (m * terms.force).sum(0)
    mo = (m * terms.moment).sum(0)
    return com, cop_from_wrench(f, mo, min_force_n=-np.inf)


def plate_wrench_at_markers(clip: Clip) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Total plate force (T,3) N and moment about the origin (T,3) N m at the marker frames.

    Plates run at their own rate: each marker frame gets the box average of the plate samples inside
    its frame period, then the same Savitzky-Golay smoothing as the model terms, so that both see the
    same bandwidth. The third array (T,) flags marker frames past the plates' last sample.
    """
    force, moment, rate = clip.combined_wrench()
    t_plate = np.arange(len(force)) / rate
    t = clip.time_s
    half = 0.5 / clip.rate_hz
    cs_f = np.vstack([np.zeros((1, 3)), np.cumsum(force, axis=0)])
    cs_m = np.vstack([np.zeros((1, 3)), np.cumsum(moment, axis=0)])
    i0 = np.clip(np.searchsorted(t_plate, t - half), 0, len(force) - 1)
    i1 = np.clip(np.searchsorted(t_plate, t + half), 1, len(force))
    i1 = np.maximum(i1, i0 + 1)
    n = (i1 - i0)[:, None]
    f = _sg((cs_f[i1] - cs_f[i0]) / n, clip.rate_hz)
    mo = _sg((cs_m[i1] - cs_m[i0]) / n, clip.rate_hz)
    beyond = t > t_plate[-1] + 1e-9
    return f, mo, beyond


def measured_cop(clip: Clip) -> tuple[np.ndarray, np.ndarray]:
    """Combined plate COP (T,3) and vertical force (T,) at the marker frames, smoothed like the model."""
    f, mo, beyond = plate_wrench_at_markers(clip)
    cop = cop_from_wrench(f, mo, min_force_n=50.0)
    cop[beyond] = np.nan
    return cop, f[:, 2]


# ---------------------------------------------------------------- Newton check (kinetic vs kinematic COM)


def whole_body_on_plates(clip: Clip, beyond: np.ndarray) -> tuple[np.ndarray, str]:
    """Frames (T,) where every external force on the body is measured, and which ones those are.

    With a chair plate and a feet plate that is every frame; with feet plates only, the frames from
    seat-off + 0.05 s on (before that the chair carries load nobody measures). Frames within half a
    derivative window of either end, or past the plates, never count.
    """
    t = clip.time_s
    mask = ~beyond
    if clip.plate("chair") is not None:
        label = "all"
    else:
        label = "after_seat_off"
        so = clip.events.get("seat_off")
        if so is None:
            # Without a seat-off time the feet plate alone is trusted only if the person never sat.
            so = 0.0 if not clip.events else clip.duration_s
        mask &= t >= so + 0.05
    edge = int(round(0.5 * SG_WINDOW_S * clip.rate_hz))
    mask[:edge] = False
    if edge:
        mask[-edge:] = False
    return mask, label


def newton_residual_n(terms: SegmentTerms, masses: np.ndarray, force_meas_n: np.ndarray) -> np.ndarray:
    """(T,3) N: ``m (c'' + g) - sum F``, the force the plates did not explain."""
    return (masses[:, None, None] * terms.force).sum(0) - force_meas_n


def residual_force_rms_pct_bw(residual_n: np.ndarray, mask: np.ndarray, mass_kg: float) -> float:
    """RMS of the 3-D force residual over the masked frames, in % of body weight (NaN if none)."""
    if not mask.any():
        return float("nan")
    rms = np.sqrt(np.mean(np.sum(residual_n[mask] ** 2, axis=1)))
    return float(100.0 * rms / (mass_kg * GRAVITY))


def standing_window(clip: Clip, mask: np.ndarray, window_s: float = GRF_INTEGRAL_WINDOW_S) -> np.ndarray:
    """(T,) the first ``window_s`` of contiguous whole-body-on-plates frames after seat-off."""
    t = clip.time_s
    so = clip.events.get("seat_off", 0.0 if clip.plate("chair") is None else None)
    out = np.zeros_like(mask)
    if so is None:
        return out
    idx = np.flatnonzero(mask & (t >= so + 0.05))
    if len(idx) < 3:
        return out
    k0 = idx[0]
    k1 = k0
    while k1 + 1 < len(mask) and mask[k1 + 1] and t[k1 + 1] - t[k0] <= window_s + 1e-9:
        k1 += 1
    out[k0:k1 + 1] = True
    return out


def com_vs_grf_integral_rms_m(com_m: np.ndarray, force_meas_n: np.ndarray, mass_kg: float, rate_hz: float,
                              window: np.ndarray) -> float:
    """Horizontal RMS (m) between the kinematic COM and the double-integrated ground force.

    ``F_xy / m`` is integrated twice (trapezoid) from the kinematic COM's position and velocity at
    the window's first frame; a short window keeps the drift of double integration small.
    """
    idx = np.flatnonzero(window)
    if len(idx) < 3:
        return float("nan")
    sl = slice(idx[0], idx[-1] + 1)
    dt = 1.0 / rate_hz
    v0 = _sg(com_m, rate_hz, deriv=1)[idx[0], :2]
    a = force_meas_n[sl, :2] / mass_kg
    v = v0 + np.vstack([np.zeros((1, 2)), np.cumsum(0.5 * (a[1:] + a[:-1]) * dt, axis=0)])
    p = com_m[idx[0], :2] + np.vstack([np.zeros((1, 2)), np.cumsum(0.5 * (v[1:] + v[:-1]) * dt, axis=0)])
    d = p - com_m[sl, :2]
    return float(np.sqrt(np.mean(np.sum(d ** 2, axis=1))))


# ---------------------------------------------------------------- scaling


def _group_index(segments: tuple[Segment, ...]) -> tuple[list[str], np.ndarray]:
    groups: list[str] = []
    for s in segments:
        if s.group not in groups:
            groups.append(s.group)
    return groups, np.array([groups.index(s.group) for s in segments])


def segment_masses(mass_kg: float, scale: np.ndarray, segments: tuple[Segment, ...] = DE_LEVA) -> np.ndarray:
    """Segment masses (S,) kg: fractions times per-group scale, renormalised to the body mass."""
    _, gi = _group_index(segments)
    f = np.array([s.mass_fraction for s in segments]) * scale[gi]
    return mass_kg * f / f.sum()


def _cop_rms(cop_sim: np.ndarray, cop_meas: np.ndarray, mask: np.ndarray) -> float:
    if not mask.any():
        return float("nan")
    d = cop_sim[mask, :2] - cop_meas[mask, :2]
    return float(np.sqrt(np.mean(np.sum(d ** 2, axis=1))))


@dataclass(frozen=True)
class ScaleFit:
    """Result of :func:`fit_mass_scale`: per-group factors and the factor on the total mass."""

    factors: np.ndarray  # (G,) in group order
    total_mass_factor: float  # 1.0 unless the total mass was fitted
    com_offset_m: np.ndarray = field(default_factory=lambda: np.zeros(2))  # (2,) horizontal shift


def _group_sums(values: np.ndarray, weights: np.ndarray, gi: np.ndarray, n_groups: int) -> np.ndarray:
    """(G, ...) per group: the sum over its segments of ``weights`` (S,) times ``values`` (S, ...)."""
    out = np.zeros((n_groups,) + values.shape[1:])
    np.add.at(out, gi, weights.reshape((-1,) + (1,) * (values.ndim - 1)) * values)
    return out


def fit_mass_scale(terms: SegmentTerms, mass_kg: float, cop_meas: np.ndarray, mask: np.ndarray,
                   segments: tuple[Segment, ...] = DE_LEVA, regularisation: float = 0.01,
                   force_meas_n: np.ndarray | None = None, newton_mask: np.ndarray | None = None,
                   fit_total_mass: bool = False, fit_offset: bool = False) -> ScaleFit:
    """Per-group mass scale factors minimising the simulated-vs-measured COP error and, where the
    whole body stands on plates, the Newton force residual ``m (c'' + g) - sum F`` (least squares).

    The force residual enters in units of body weight times :data:`FORCE_RESIDUAL_WEIGHT_M`, so 1 %
    of body weight weighs as much as 1 cm of COP error. The segment factors move the COM acceleration
    (and so both terms); the total-mass factor (only with ``fit_total_mass``, within
    :data:`TOTAL_MASS_SCALE_BOUNDS`) moves only the residual. Segment factors stay within
    :data:`MASS_SCALE_BOUNDS`. A small pull towards 1 keeps groups neither term can see at their
    table values.

    With ``fit_offset`` a constant horizontal shift of the whole model (within
    :data:`COM_OFFSET_BOUND_M`) joins the fit. Markers misplaced on the skin shift the joint centres
    and so the model COM by a near-constant amount that no mass factor can represent (symmetric
    groups cannot move it sideways at all); without the shift the factors bend to absorb it. A
    shift moves the simulated COP by the same amount and leaves the Newton residual unchanged.

    The ground wrench is linear in the segment masses, so per-group sums of the segment terms give
    the residual and its exact Jacobian in closed form, and the dozen-variable problem is solved by
    :func:`solvers.least_squares.bounded_least_squares` (scipy.optimize costs more to import
    than the whole fit).
    """
    groups, gi = _group_index(segments)
    n_groups = len(groups)
    n = int(mask.sum())
    fractions = np.array([s.mass_fraction for s in segments])
    fraction_sums = _group_sums(fractions, np.ones(len(segments)), gi, n_groups)  # (G,)
    # Ground force and moment per unit of each group's factor on the COP frames (G,n,3).
    force_g = _group_sums(terms.force[:, mask], fractions, gi, n_groups)
    moment_g = _group_sums(terms.moment[:, mask], fractions, gi, n_groups)
    target = cop_meas[mask, :2]
    lam = regularisation * np.sqrt(n)
    use_newton = force_meas_n is not None and newton_mask is not None and newton_mask.any()
    if use_newton:
        newton_g = _group_sums(terms.force[:, newton_mask], fractions, gi, n_groups).reshape(n_groups, -1)
        f_meas = force_meas_n[newton_mask].ravel()
        f_weight = FORCE_RESIDUAL_WEIGHT_M / (mass_kg * GRAVITY)
    i_total = n_groups if fit_total_mass else None
    n_x = n_groups + int(fit_total_mass) + (2 if fit_offset else 0)

    def residual_and_jacobian(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = x[:n_groups]
        # The COP is a ratio of two mass-linear sums: the mass normalisation cancels.
        f_z = np.einsum("g,gt->t", s, force_g[:, :, 2])
        m_x = np.einsum("g,gt->t", s, moment_g[:, :, 0])
        m_y = np.einsum("g,gt->t", s, moment_g[:, :, 1])
        cop = np.stack([-m_y / f_z, m_x / f_z], axis=1)
        d_cop = np.stack([-moment_g[:, :, 1] - cop[:, 0] * force_g[:, :, 2],
                          moment_g[:, :, 0] - cop[:, 1] * force_g[:, :, 2]], axis=2) / f_z[:, None]
        shift = x[-2:] if fit_offset else np.zeros(2)
        parts = [(cop + shift - target).ravel()]
        jac_cop = np.zeros((2 * n, n_x))
        jac_cop[:, :n_groups] = d_cop.reshape(n_groups, -1).T
        if fit_offset:
            jac_cop[0::2, -2] = 1.0
            jac_cop[1::2, -1] = 1.0
        jacs = [jac_cop]
        if use_newton:
            total = x[i_total] if i_total is not None else 1.0
            norm = float(s @ fraction_sums)
            summed = np.einsum("g,gk->k", s, newton_g)
            per_kg = mass_kg / norm
            parts.append(f_weight * (per_kg * total * summed - f_meas))
            jac_newton = np.zeros((summed.size, n_x))
            jac_newton[:, :n_groups] = (f_weight * per_kg * total) * (
                newton_g - np.outer(fraction_sums, summed) / norm).T
            if i_total is not None:
                jac_newton[:, i_total] = f_weight * per_kg * summed
            jacs.append(jac_newton)
        parts.append(lam * (s - 1.0))
        jac_reg = np.zeros((n_groups, n_x))
        jac_reg[:, :n_groups] = lam * np.eye(n_groups)
        jacs.append(jac_reg)
        return np.concatenate(parts), np.vstack(jacs)

    lo = [MASS_SCALE_BOUNDS[0]] * n_groups + ([TOTAL_MASS_SCALE_BOUNDS[0]] if fit_total_mass else [])
    hi = [MASS_SCALE_BOUNDS[1]] * n_groups + ([TOTAL_MASS_SCALE_BOUNDS[1]] if fit_total_mass else [])
    if fit_offset:
        lo += [-COM_OFFSET_BOUND_M] * 2
        hi += [COM_OFFSET_BOUND_M] * 2
    x0 = np.ones(n_x)
    if fit_offset:
        x0[-2:] = 0.0
    x = bounded_least_squares(residual_and_jacobian, x0, np.array(lo), np.array(hi))
    return ScaleFit(factors=x[:n_groups], total_mass_factor=float(x[i_total]) if i_total is not None else 1.0,
                    com_offset_m=x[-2:].copy() if fit_offset else np.zeros(2))


def factors_at_bounds(fit: ScaleFit, groups: list[str]) -> list[str]:
    """Names of the factors within :data:`BOUND_TOLERANCE` of a bound ('total_mass' for the total)."""
    lo, hi = MASS_SCALE_BOUNDS
    tol = BOUND_TOLERANCE
    out = [g for g, v in zip(groups, fit.factors) if v <= lo + tol or v >= hi - tol]
    tlo, thi = TOTAL_MASS_SCALE_BOUNDS
    if fit.total_mass_factor != 1.0 and (fit.total_mass_factor <= tlo + tol or fit.total_mass_factor >= thi - tol):
        out.append("total_mass")
    if np.any(np.abs(fit.com_offset_m) >= COM_OFFSET_BOUND_M - 1e-4):
        out.append("com_offset")
    return out


def scaling_verdict(fit: ScaleFit, groups: list[str], cop_rms_before_m: float,
                    cop_rms_after_m: float) -> str | None:
    """Why the fitted scaling cannot be trusted, or None when it can.

    A factor at its bound says the fit wanted more than the bounds allow, so the model is missing
    something the factor only stands in for; a COP that does not improve by
    :data:`MIN_COP_IMPROVEMENT` says the factors were not needed for what they claim to explain.
    """
    reasons = []
    at = factors_at_bounds(fit, groups)
    if at:
        reasons.append(f"scale factors at their bounds: {', '.join(at)}")
    if not (cop_rms_after_m <= (1.0 - MIN_COP_IMPROVEMENT) * cop_rms_before_m):
        reasons.append(f"the COP fit did not improve by {MIN_COP_IMPROVEMENT:.0%} "
                       f"({1000 * cop_rms_before_m:.1f} -> {1000 * cop_rms_after_m:.1f} mm)")
    return "; ".join(reasons) or None


# ---------------------------------------------------------------- entry point


def _check_model_inputs(clip: Clip) -> None:
    """Refuse, naming the marker, a clip whose landmark markers hold no usable sample.

    Non-finite or absurd samples of the other markers become gaps (NaN, invalid), as the readers do.
    """
    name = Path(clip.source).name or "clip"
    if not (np.isfinite(clip.rate_hz) and clip.rate_hz > 0):
        raise InputError(f"{name}: marker rate {clip.rate_hz} is not a positive number")
    for landmark, j in clip.landmarks.items():
        xyz = clip.markers[:, j, :]
        with np.errstate(invalid="ignore"):
            ok = np.all(np.isfinite(xyz) & (np.abs(xyz) <= MAX_MARKER_COORD_M), axis=1)
        if ok.sum() < 2:
            label = clip.labels[j] if j < len(clip.labels) else landmark
            raise InputError(f"{name}: marker {label!r} ({landmark}) has {int(ok.sum())} usable samples "
                             f"in {clip.n_frames} frames (empty, NaN, infinite or absurd); the human model "
                             f"needs it")
        if not ok.all():
            clip.markers[~ok, j, :] = np.nan
            if clip.valid.shape == clip.markers.shape[:2]:
                clip.valid[~ok, j] = False


def _check_joint_centres(clip: Clip, jc: dict[str, np.ndarray]) -> None:
    bad = [k for k, v in jc.items() if not np.all(np.isfinite(v))]
    if bad:
        raise InputError(f"{Path(clip.source).name or 'clip'}: the markers give no joint centre for "
                         f"{', '.join(bad)} (coincident or degenerate markers)")


def _body_mass(clip: Clip, jc: dict[str, np.ndarray], segments: tuple[Segment, ...],
               recording: Clip | None) -> tuple[float, str, tuple[str, ...], dict]:
    """Body mass (kg) from the force data (see :mod:`solvers.human.body_mass`), its source
    ('plates' or 'default'), the warnings logged about it and the measurement's record.

    ``recording`` is the whole recording ``clip`` was cut from: its rises' standing together measure
    the mass better than one rise's second of it.
    """
    from solvers.human.body_mass import marker_com_m, measure_body_mass, recording_body_mass

    measured = recording_body_mass(recording, segments) if recording is not None else None
    if measured is None:
        measured = measure_body_mass(clip, marker_com_m(jc, segments))
    notes = list(measured.notes)
    if measured.mass_kg is None:
        why = "; ".join(notes) or "nothing measurable"
        notes = [f"no body mass given and none measurable from the force data ({why}); "
                 f"using {DEFAULT_MASS_KG:.0f} kg"]
    for note in notes:
        log.warning("%s", note)
    if measured.mass_kg is None:
        return DEFAULT_MASS_KG, "default", tuple(notes), measured.to_json()
    return measured.mass_kg, "plates", tuple(notes), measured.to_json()


def estimate_human(clip: Clip, mass_kg: float | None = None, scale: bool = True,
                   segments: tuple[Segment, ...] = DE_LEVA, mass_recording: Clip | None = None
                   ) -> HumanEstimate:
    """COM, simulated COP and (optionally) COP-fitted segment masses for a clip.

    ``mass_kg`` None measures the body mass from the force data (``F_z = m (g + a_z)`` wherever the
    seat carries nothing), over ``mass_recording`` if given (the recording ``clip`` was cut from),
    else over ``clip``; 70 kg where nothing is measurable, with a warning that says why.

    COP frames: with a chair plate and a feet plate, the combined COP of both on every loaded frame;
    with feet plates only, frames from seat-off + 0.05 s on (before that the chair carries load
    nobody measures).
    """
    _check_model_inputs(clip)
    jc = joint_centres(clip)
    _check_joint_centres(clip, jc)
    terms = segment_terms(jc, clip.rate_hz, segments)
    if mass_kg is None:
        mass_kg, source, mass_notes, measurement = _body_mass(clip, jc, segments, mass_recording)
    else:
        from solvers.human.body_mass import given_mass

        source, mass_notes, measurement = "argument", (), given_mass(mass_kg).to_json()
    if mass_kg <= 0:
        raise InputError(f"body mass must be positive, got {mass_kg}")
    t = clip.time_s
    cop_meas = np.full((clip.n_frames, 3), np.nan)
    force_meas = np.full((clip.n_frames, 3), np.nan)
    mask = np.zeros(clip.n_frames, dtype=bool)
    newton_mask = np.zeros(clip.n_frames, dtype=bool)
    fit_frames = "none"
    if clip.plates:
        force_meas, moment_meas, beyond = plate_wrench_at_markers(clip)
        cop_meas = cop_from_wrench(force_meas, moment_meas, min_force_n=50.0)
        cop_meas[beyond] = np.nan
        newton_mask, fit_frames = whole_body_on_plates(clip, beyond)
        mask = newton_mask & np.all(np.isfinite(cop_meas[:, :2]), axis=1) & (
            force_meas[:, 2] > 0.2 * mass_kg * GRAVITY)
    groups, _ = _group_index(segments)
    masses0 = segment_masses(mass_kg, np.ones(len(groups)), segments)
    com0, cop0 = com_and_cop(terms, masses0)
    rms0 = _cop_rms(cop0, cop_meas, mask)
    res0 = residual_force_rms_pct_bw(newton_residual_n(terms, masses0, force_meas), newton_mask, mass_kg)
    fit: ScaleFit | None = None
    trusted: bool | None = None
    reason: str | None = "scaling off"
    if scale:
        if mask.sum() > 10:
            fit = fit_mass_scale(terms, mass_kg, cop_meas, mask, segments, force_meas_n=force_meas,
                                 newton_mask=newton_mask, fit_total_mass=source == "plates",
                                 fit_offset=FIT_COM_OFFSET)
            fitted = segment_masses(mass_kg * fit.total_mass_factor, fit.factors, segments)
            cop_fitted = com_and_cop(terms, fitted)[1] + np.append(fit.com_offset_m, 0.0)
            reason = scaling_verdict(fit, groups, rms0, _cop_rms(cop_fitted, cop_meas, mask))
        else:
            reason = f"too few frames with a measured COP to fit ({int(mask.sum())})"
        trusted = reason is None
    # Untrusted factors stand in for something the model lacks: keep the table's masses instead.
    x = fit.factors if trusted else np.ones(len(groups))
    body_mass = mass_kg * fit.total_mass_factor if trusted else mass_kg
    masses = segment_masses(body_mass, x, segments)
    offset = np.append(fit.com_offset_m, 0.0) if trusted else np.zeros(3)
    com, cop = com_and_cop(terms, masses)
    com, cop = com + offset, cop + offset
    rms = _cop_rms(cop, cop_meas, mask)
    res = residual_force_rms_pct_bw(newton_residual_n(terms, masses, force_meas), newton_mask, body_mass)
    window = standing_window(clip, newton_mask)
    return HumanEstimate(
        time_s=t, com_m=com, cop_sim_m=cop, cop_measured_m=cop_meas, valid_cop_mask=mask,
        joint_centres=jc, skeleton_edges=list(SKELETON_EDGES), mass_kg=float(body_mass), mass_source=source,
        segment_masses_kg={s.name: float(m) for s, m in zip(segments, masses)},
        mass_scale={g: float(v) for g, v in zip(groups, x)},
        cop_rms_m=rms, cop_rms_before_scaling_m=rms0, com_before_scaling_m=com0,
        cop_fit_frames=fit_frames, segments=segments,
        newton_mask=newton_mask,
        residual_force_rms_pct_bw=res,
        residual_force_rms_before_scaling_pct_bw=res0,
        com_vs_grf_integral_rms_m=com_vs_grf_integral_rms_m(com, force_meas, body_mass, clip.rate_hz, window),
        grf_integral_window_s=(float(t[window][0]), float(t[window][-1])) if window.any() else None,
        scaling_trusted=trusted,
        scaling_untrusted_reason=None if trusted else reason,
        mass_scale_fitted=None if fit is None else {g: float(v) for g, v in zip(groups, fit.factors)},
        total_mass_factor_fitted=None if fit is None else fit.total_mass_factor,
        com_offset_m=offset[:2].copy(),
        mass_notes=mass_notes, mass_measurement=measurement,
    )

def com_error_rms(com_m: np.ndarray, truth_m: np.ndarray) -> float:
    """RMS of the 3-D distance between two COM tracks (m), over frames where both are finite."""
    n = min(len(com_m), len(truth_m))
    d = com_m[:n] - truth_m[:n]
    ok = np.all(np.isfinite(d), axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(np.sqrt(np.mean(np.sum(d[ok] ** 2, axis=1))))
