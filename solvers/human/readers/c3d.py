"""C3D reading (markers + TYPE-2/3/4 force platforms), on ezc3d.

The reader returns data in the *file's* axes but in SI units; :mod:`solvers.human.frames` then maps it to
the world frame. The file's layout is checked before ezc3d reads it (:mod:`.c3d_layout`), the
plates are read by :mod:`.c3d_plates`, and files are written by :mod:`.c3d_writer`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from solvers.errors import InputError
from solvers.human.clip import check_input_file, check_rate, invalidate_absurd
from solvers.human.readers.c3d_layout import check_c3d_layout, raw_header_frames
from solvers.human.readers.c3d_plates import ezc3d_param, read_plates_file_frame, to_si_plate
from solvers.human.readers.recording import RawRecording, length_scale

# POINT sub-groups where Vicon Nexus and others list computed (non-marker) points.
MODEL_OUTPUT_GROUPS: tuple[str, ...] = (
    "ANGLES", "FORCES", "MOMENTS", "POWERS", "MODELED_MARKERS", "SCALARS", "REACTIONS",
)

# Plug-in-Gait writes its segment axes as POINTs named <segment><O|A|L|P> (e.g. PELO, LFEA).
PIG_BONE_SEGMENTS: frozenset[str] = frozenset({
    "PEL", "HED", "TRX", "LFE", "RFE", "LTI", "RTI", "LFO", "RFO", "LTO", "RTO", "LCL", "RCL",
    "LHU", "RHU", "LRA", "RRA", "LHN", "RHN",
})


def _open(path: Path, forceplat: bool = False):
    import ezc3d

    check_input_file(path, "C3D file")
    check_c3d_layout(path)
    try:
        c = ezc3d.c3d(str(path), extract_forceplat_data=forceplat)
    except Exception as exc:  # noqa: BLE001 - ezc3d raises many kinds for bad files
        raise InputError(f"{path.name} is not a readable C3D file ({type(exc).__name__}: {exc})") from None
    _check_consistent(c, path)
    return c


def _check_consistent(c, path: Path) -> None:
    """Reject files whose data block is shorter than the header says (ezc3d pads truncated files)."""
    hdr = c["header"]["points"]
    n_frames = int(hdr["last_frame"]) - int(hdr["first_frame"]) + 1
    pts = c["data"]["points"]
    got = pts.shape[2] if pts.ndim == 3 else 0
    if n_frames > 0 and got != n_frames:
        raise InputError(f"{path.name} looks truncated: header says {n_frames} frames, data has {got}")
    # ezc3d shrinks its frame count to what the file holds; the raw header keeps the written count.
    raw_frames = raw_header_frames(path)
    if raw_frames is not None and raw_frames > got:
        raise InputError(f"{path.name} looks truncated: its header announces {raw_frames} frames, "
                         f"the file holds {got}")
    try:
        data_start = int(np.asarray(c["parameters"]["POINT"]["DATA_START"]["value"]).ravel()[0])
        scale = float(np.asarray(c["parameters"]["POINT"]["SCALE"]["value"]).ravel()[0])
    except (KeyError, IndexError, TypeError, ValueError):
        return
    word = 4 if scale < 0 else 2
    n_points = pts.shape[1] if pts.ndim == 3 else 0
    analogs = c["data"]["analogs"]
    n_analog = analogs.shape[1] * analogs.shape[2] if analogs.ndim == 3 else 0
    expected = (data_start - 1) * 512 + word * (4 * n_points * n_frames + n_analog)
    size = path.stat().st_size
    if size < expected:
        raise InputError(
            f"{path.name} looks truncated: {size} bytes, but its header needs {expected} bytes of data")


def _labels(c, group: str) -> list[str]:
    labels = list(ezc3d_param(c, group, "LABELS", []) or [])
    i = 2
    while ezc3d_param(c, group, f"LABELS{i}") is not None:
        labels += list(ezc3d_param(c, group, f"LABELS{i}"))
        i += 1
    return [str(s).strip() for s in labels]


def model_output_labels(c) -> set[str]:
    """Labels the file itself lists as computed outputs (angles, forces, powers, modelled markers...)."""
    groups = set(MODEL_OUTPUT_GROUPS)
    for g in ezc3d_param(c, "POINT", "TYPE_GROUPS", []) or []:
        groups.add(str(g).strip().upper())
    out: set[str] = set()
    for g in groups:
        vals = ezc3d_param(c, "POINT", g)
        if vals is None or isinstance(vals, np.ndarray) and vals.dtype.kind != "U" and vals.dtype != object:
            continue
        out.update(str(v).strip() for v in vals)
    for lab in _labels(c, "POINT"):
        if len(lab) == 4 and lab[:3] in PIG_BONE_SEGMENTS and lab[3] in "OALP":
            out.add(lab)
    return out


def read_c3d(path: str | Path) -> RawRecording:
    """Markers and plates of a C3D file, in SI units and the file's axes.

    Computed POINTs (model outputs) are dropped. ``valid`` is False where the residual is negative or
    the sample is NaN/all-zero. Plate forces are flipped, if needed, to the ground reaction (+up when
    loaded), and unloaded plates are dropped.
    """
    p = Path(path)
    c = _open(p)
    labels = _labels(c, "POINT")
    pts = c["data"]["points"]
    n_pts = pts.shape[1]
    labels = (labels + [f"_unnamed{i}" for i in range(len(labels), n_pts)])[:n_pts]
    scale = length_scale(str((ezc3d_param(c, "POINT", "UNITS", ["mm"]) or ["mm"])[0]) or "mm")
    drop = model_output_labels(c)
    keep = [i for i, lab in enumerate(labels) if lab and lab not in drop and not lab.startswith("_unnamed")]
    dropped = [labels[i] for i in range(n_pts) if i not in set(keep)]
    xyz = np.transpose(pts[:3, keep, :], (2, 1, 0)).astype(float) * scale
    resid = c["data"]["meta_points"]["residuals"][0][keep, :].T if "meta_points" in c["data"] else None
    with np.errstate(invalid="ignore", over="ignore"):
        valid = np.all(np.isfinite(xyz), axis=2) & (np.abs(xyz).sum(axis=2) > 0)
    if resid is not None and resid.shape == valid.shape:
        valid &= resid >= 0
    xyz[~valid] = np.nan
    invalidate_absurd(xyz, valid)
    rate_param = np.asarray(ezc3d_param(c, "POINT", "RATE", [])).ravel()
    if rate_param.size == 0:
        raise InputError(f"{p.name}: POINT:RATE is missing")
    rate = check_rate(rate_param[0], f"{p.name}: POINT:RATE")
    if not keep:
        raise InputError(f"{p.name} holds no marker trajectories")
    plates = []
    for i, pr in enumerate(read_plates_file_frame(c, p)):
        plate = to_si_plate(pr, scale, c)
        if plate is not None:
            plates.append(plate)
    return RawRecording(
        markers_m=xyz, labels=[labels[i] for i in keep], valid=valid, rate_hz=rate, plates=plates,
        file_events=_events(c), dropped_labels=dropped,
    )


def _events(c) -> dict[str, float]:
    ev = c["parameters"].get("EVENT")
    if not ev or "TIMES" not in ev or "LABELS" not in ev:
        return {}
    times = np.asarray(ev["TIMES"]["value"], float).reshape(2, -1)
    labels = [str(s).strip() for s in ev["LABELS"]["value"]]
    contexts = [str(s).strip() for s in ev.get("CONTEXTS", {}).get("value", [""] * len(labels))]
    rate = float(np.asarray(ezc3d_param(c, "POINT", "RATE", [1])).ravel()[0])
    start = (int(c["header"]["points"]["first_frame"])) / rate
    out: dict[str, float] = {}
    for k, lab in enumerate(labels[: times.shape[1]]):
        key = f"{contexts[k]}:{lab}" if k < len(contexts) and contexts[k] else lab
        out[key] = float(times[0, k] * 60.0 + times[1, k] - start)
    return out
