"""Joint centres and segment end points from the markers: the ISB pelvis frame, Harrington's hip
centres, and the knees, ankles, elbows, wrists, neck and head from lateral/medial marker pairs,
with a neutral posture where arm or head markers are missing.

All positions in metres in the clip's world frame (Z up, X forward, Y left; floor at z=0).
"""
from __future__ import annotations

import numpy as np

from solvers.errors import InputError
from solvers.human.clip import Clip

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

SKELETON_EDGES: list[tuple[str, str]] = [
    ("head_top", "neck"), ("neck", "lumbar"), ("lumbar", "mid_hip"), ("hip_l", "hip_r"),
    *(e for s in "lr" for e in (
        ("neck", f"shoulder_{s}"), (f"shoulder_{s}", f"elbow_{s}"), (f"elbow_{s}", f"wrist_{s}"),
        (f"wrist_{s}", f"hand_{s}"), (f"hip_{s}", f"knee_{s}"), (f"knee_{s}", f"ankle_{s}"),
        (f"ankle_{s}", f"heel_{s}"), (f"heel_{s}", f"toe_{s}"), (f"ankle_{s}", f"toe_{s}"),
    )),
]


def unit(v: np.ndarray) -> np.ndarray:
    """``v`` (..., 3) over its norm along the last axis (NaN where the norm is 0)."""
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
    left = unit(asis_l - asis_r)
    fwd = origin - back
    fwd = unit(fwd - np.sum(fwd * left, axis=1, keepdims=True) * left)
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
    trunk_up = unit(jc["neck"] - jc["lumbar"])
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
                           else jc[f"wrist_{s}"] + unit(jc[f"wrist_{s}"] - jc[f"elbow_{s}"]) * 0.15 * trunk_len)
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

