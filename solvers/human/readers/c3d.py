"""C3D reading (markers + TYPE-2/4 force platforms) and writing, on ezc3d.

The reader returns data in the *file's* axes but in SI units; :mod:`solvers.human.frames` then maps it to
the world frame. Force-plate maths follows the C3D specification the way ezc3d implements it, so the
two agree sample by sample:

- ``moment_about_centre = M_channels + F_channels x ORIGIN`` in the plate frame (ORIGIN is the vector
  from the plate's surface centre to the sensor origin, made to point down into the plate),
- plate axes from the corners: x = c1 - c2, y = c1 - c4, z = x cross y,
- COP on the surface: (-My/Fz, Mx/Fz) in the plate frame, plus the mean of the corners.

ezc3d already applies ANALOG:SCALE, GEN_SCALE and OFFSET to the analog samples it returns. TYPE-4
plates apply CAL_MATRIX; TYPE-2 plates store calibrated channels, so CAL_MATRIX is ignored for them
(as ezc3d does; Qualisys writes an all-zero one).
"""
from __future__ import annotations

import dataclasses
import logging
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solvers.human.clip import MAX_PLATE_FORCE_N, ForcePlate, check_input_file, check_rate, invalidate_absurd
from solvers.errors import InputError

log = logging.getLogger(__name__)

# POINT sub-groups where Vicon Nexus and others list computed (non-marker) points.
MODEL_OUTPUT_GROUPS: tuple[str, ...] = (
    "ANGLES", "FORCES", "MOMENTS", "POWERS", "MODELED_MARKERS", "SCALARS", "REACTIONS",
)
# Plates whose largest vertical load stays below this (N) carry nobody and are dropped.
UNLOADED_PLATE_N = 30.0
# More plates than this in one file is a corrupt FORCE_PLATFORM:USED, not a lab.
MAX_FORCE_PLATES = 64

# Plug-in-Gait writes its segment axes as POINTs named <segment><O|A|L|P> (e.g. PELO, LFEA).
PIG_BONE_SEGMENTS: frozenset[str] = frozenset({
    "PEL", "HED", "TRX", "LFE", "RFE", "LTI", "RTI", "LFO", "RFO", "LTO", "RTO", "LCL", "RCL",
    "LHU", "RHU", "LRA", "RRA", "LHN", "RHN",
})

_LENGTH_SCALE = {"mm": 1e-3, "cm": 1e-2, "dm": 1e-1, "m": 1.0, "in": 0.0254}


@dataclass
class RawRecording:
    """What a reader found, in the file's axes, SI units."""

    markers_m: np.ndarray  # (T,M,3)
    labels: list[str]
    valid: np.ndarray  # (T,M) bool
    rate_hz: float
    plates: list[ForcePlate] = field(default_factory=list)
    file_events: dict[str, float] = field(default_factory=dict)  # label -> s from the first frame
    dropped_labels: list[str] = field(default_factory=list)


@dataclass
class PlateRaw:
    """One plate as ezc3d reports it: file axes and file units, action force (on the plate)."""

    force: np.ndarray  # (N,3) force units
    moment: np.ndarray  # (N,3) about the surface centre, force x position units
    cop: np.ndarray  # (N,3) position units
    free_moment: np.ndarray  # (N,3) about the COP
    corners: np.ndarray  # (4,3) position units
    rate_hz: float
    name: str


def length_scale(unit: str) -> float:
    """Metres per file unit, e.g. 'mm' -> 0.001."""
    u = unit.strip().lower()
    if u not in _LENGTH_SCALE:
        raise InputError(f"unknown length unit {unit!r}: expected one of {sorted(_LENGTH_SCALE)}")
    return _LENGTH_SCALE[u]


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


# Processor byte of the parameter section: Intel and DEC store integers little-endian, MIPS big-endian.
_PROCESSOR_ENDIAN = {84: "<", 85: "<", 86: ">"}
_DEC_PROCESSOR = 85
_BLOCK = 512


@dataclass
class C3DLayout:
    """What a C3D file's header and parameter section announce, before ezc3d allocates anything."""

    n_points: int
    n_frames: int
    analog_per_frame: int
    data_start_block: int
    word_bytes: int
    point_rate_hz: float
    params: dict[str, float]  # "GROUP:NAME" -> first value, for the numeric parameters read here


def _c3d_float(raw: bytes, endian: str, dec: bool) -> float:
    if dec:
        # A DEC F-float is an IEEE single with its 16-bit halves swapped and the exponent 2 higher.
        return struct.unpack("<f", raw[2:4] + raw[0:2])[0] / 4.0
    return struct.unpack(endian + "f", raw)[0]


_WANTED = {"POINT:USED", "POINT:FRAMES", "POINT:DATA_START", "POINT:SCALE", "POINT:RATE",
           "ANALOG:USED", "ANALOG:RATE", "FORCE_PLATFORM:USED"}


def _read_parameter_records(data: bytes, start: int, endian: str, dec: bool, name: str) -> dict[str, float]:
    """First values of the parameters in :data:`_WANTED`; refuses records whose data overrun them."""
    size = len(data)
    groups: dict[int, str] = {}
    pending: list[tuple[int, str, float]] = []
    pos = start + 4
    for _ in range(100_000):
        if pos + 2 > size:
            raise InputError(f"{name}: the C3D parameter section runs past the end of the file")
        nchars, gid = struct.unpack("bb", data[pos:pos + 2])
        if nchars == 0:
            break
        n = abs(nchars)
        off_pos = pos + 2 + n
        if off_pos + 2 > size:
            raise InputError(f"{name}: the C3D parameter section runs past the end of the file")
        label = data[pos + 2:off_pos].decode("latin-1").strip().upper()
        offset = struct.unpack(endian + "H", data[off_pos:off_pos + 2])[0]
        nxt = off_pos + offset if offset else size
        if nxt > size:
            raise InputError(f"{name}: C3D parameter {label!r} points past the end of the file")
        body = data[off_pos + 2:nxt]
        if gid < 0:
            groups[-gid] = label
        elif gid > 0:
            if len(body) < 2:
                raise InputError(f"{name}: C3D parameter {label!r} is cut short")
            ptype = struct.unpack("b", body[0:1])[0]
            ndims = body[1]
            if ptype not in (-1, 1, 2, 4):
                raise InputError(f"{name}: C3D parameter {label!r} has an unknown data type {ptype}")
            if 2 + ndims > len(body):
                raise InputError(f"{name}: C3D parameter {label!r} is cut short")
            dims = list(body[2:2 + ndims])
            count = int(np.prod(dims)) if ndims else 1
            nbytes = abs(ptype) * count
            if 2 + ndims + nbytes > len(body):
                raise InputError(
                    f"{name}: C3D parameter {label!r} declares {'x'.join(map(str, dims)) or '1'} values "
                    f"({nbytes} bytes), more than its record holds ({len(body) - 2 - ndims} bytes)")
            raw = body[2 + ndims:2 + ndims + nbytes]
            if count > 0 and ptype in (2, 4):
                value = (float(struct.unpack(endian + "h", raw[:2])[0]) if ptype == 2
                         else _c3d_float(raw[:4], endian, dec))
                pending.append((gid, label, value))
            elif count > 0 and ptype == 1:
                pending.append((gid, label, float(raw[0])))
        if offset == 0:
            break
        pos = nxt
    out: dict[str, float] = {}
    for gid, label, value in pending:
        key = f"{groups.get(gid, '?')}:{label}"
        if key in _WANTED and key not in out:
            out[key] = value
    return out


def check_c3d_layout(path: Path) -> C3DLayout:
    """Refuse a C3D whose header or parameter counts cannot fit in the file, before ezc3d reads it.

    ezc3d trusts the counts: a huge POINT:USED makes it allocate gigabytes or throw a bare C++ error.
    """
    name = path.name
    with open(path, "rb") as fh:
        data = fh.read()
    size = len(data)
    if size < 2 * _BLOCK:
        raise InputError(f"{name} is not a C3D file: {size} bytes, less than a header and a parameter block")
    if data[1] != 0x50:
        raise InputError(f"{name} is not a C3D file (its second byte is {data[1]:#04x}, expected 0x50)")
    param_block = data[0]
    param_start = (param_block - 1) * _BLOCK
    if param_block < 2 or param_start + 4 > size:
        raise InputError(f"{name}: the C3D header puts the parameter section at block {param_block}, "
                         f"outside the file ({size // _BLOCK} blocks)")
    processor = data[param_start + 3]
    if processor not in _PROCESSOR_ENDIAN:
        raise InputError(f"{name}: unknown C3D processor type {processor} (expected 84 Intel, 85 DEC, 86 MIPS)")
    endian = _PROCESSOR_ENDIAN[processor]
    dec = processor == _DEC_PROCESSOR
    words = struct.unpack(endian + "10H", data[2:22])
    n_points_h, analog_h, first, last = words[0], words[1], words[2], words[3]
    scale_h = _c3d_float(data[12:16], endian, dec)
    data_start_h = words[7]
    rate_h = _c3d_float(data[20:24], endian, dec)
    params = _read_parameter_records(data, param_start, endian, dec, name)

    n_points = n_points_h
    used = params.get("POINT:USED")
    if used is not None:
        if used < 0 or int(used) != n_points_h:
            raise InputError(f"{name}: POINT:USED is {int(used)} but the C3D header announces {n_points_h} points")
        n_points = int(used)
    if last < first:
        raise InputError(f"{name}: the C3D header's frame range {first}..{last} is backwards")
    n_frames = last - first + 1
    frames_param = params.get("POINT:FRAMES")
    if frames_param is not None:
        frames_param = int(frames_param) % 65536 if frames_param < 0 else int(frames_param)
    if last == 65535:
        # The C3D convention for "more than 65535 frames": POINT:FRAMES must then hold the real count.
        if frames_param is None or frames_param + first - 1 < 65535:
            raise InputError(f"{name}: the C3D header's last frame is 65535 (the 'too many frames' marker) "
                             f"but POINT:FRAMES is {frames_param}: the frame count is inconsistent")
        n_frames = frames_param
    rate = params.get("POINT:RATE", rate_h)
    check_rate(rate, f"{name}: POINT:RATE")
    scale = params.get("POINT:SCALE", scale_h)
    if not np.isfinite(scale):
        raise InputError(f"{name}: POINT:SCALE is {scale}, not a number")
    word = 4 if scale < 0 else 2
    analog = analog_h
    a_used = params.get("ANALOG:USED")
    a_rate = params.get("ANALOG:RATE")
    if a_used is not None and a_used < 0:
        raise InputError(f"{name}: ANALOG:USED is {int(a_used)}, a negative count")
    if a_used and a_rate is not None:
        check_rate(a_rate, f"{name}: ANALOG:RATE")
        analog = max(analog, int(a_used) * max(1, int(round(a_rate / rate))))
    data_start = int(params.get("POINT:DATA_START", data_start_h))
    if data_start <= param_block or (data_start - 1) * _BLOCK > size:
        raise InputError(f"{name}: the C3D data section starts at block {data_start}, which is "
                         f"{'inside the parameter section' if data_start <= param_block else 'past the end of the file'}")
    available = size - (data_start - 1) * _BLOCK
    if frames_param is not None and frames_param > n_frames:
        if frames_param * word * (4 * n_points + analog) > available:
            raise InputError(f"{name} is inconsistent: POINT:FRAMES is {frames_param} but the header "
                             f"announces {n_frames} frames and the data holds fewer than {frames_param}")
    needed = n_frames * word * (4 * n_points + analog)
    if needed > available:
        raise InputError(
            f"{name} is inconsistent or truncated: {n_frames} frames of {n_points} points and {analog} "
            f"analog samples need {needed} bytes of data, the file holds {available}")
    return C3DLayout(n_points=n_points, n_frames=n_frames, analog_per_frame=analog,
                     data_start_block=data_start, word_bytes=word, point_rate_hz=float(rate), params=params)


def _check_consistent(c, path: Path) -> None:
    """Reject files whose data block is shorter than the header says (ezc3d pads truncated files)."""
    hdr = c["header"]["points"]
    n_frames = int(hdr["last_frame"]) - int(hdr["first_frame"]) + 1
    pts = c["data"]["points"]
    got = pts.shape[2] if pts.ndim == 3 else 0
    if n_frames > 0 and got != n_frames:
        raise InputError(f"{path.name} looks truncated: header says {n_frames} frames, data has {got}")
    # ezc3d shrinks its frame count to what the file holds; the raw header keeps the written count.
    raw_frames = _raw_header_frames(path)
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


def _raw_header_frames(path: Path) -> int | None:
    """Frame count written in the C3D header block (words 4-5), or None if it cannot be trusted."""
    import struct

    with open(path, "rb") as fh:
        head = fh.read(10)
    if len(head) < 10:
        return None
    for endian in "<>":
        first, last = struct.unpack(endian + "HH", head[6:10])
        if 1 <= first <= last < 65535:
            return last - first + 1
    return None


def _param(c, group: str, name: str, default=None):
    try:
        return c["parameters"][group][name]["value"]
    except KeyError:
        return default


def _labels(c, group: str) -> list[str]:
    labels = list(_param(c, group, "LABELS", []) or [])
    i = 2
    while _param(c, group, f"LABELS{i}") is not None:
        labels += list(_param(c, group, f"LABELS{i}"))
        i += 1
    return [str(s).strip() for s in labels]


def model_output_labels(c) -> set[str]:
    """Labels the file itself lists as computed outputs (angles, forces, powers, modelled markers...)."""
    groups = set(MODEL_OUTPUT_GROUPS)
    for g in _param(c, "POINT", "TYPE_GROUPS", []) or []:
        groups.add(str(g).strip().upper())
    out: set[str] = set()
    for g in groups:
        vals = _param(c, "POINT", g)
        if vals is None or isinstance(vals, np.ndarray) and vals.dtype.kind != "U" and vals.dtype != object:
            continue
        out.update(str(v).strip() for v in vals)
    for lab in _labels(c, "POINT"):
        if len(lab) == 4 and lab[:3] in PIG_BONE_SEGMENTS and lab[3] in "OALP":
            out.add(lab)
    return out


def read_plates_file_frame(c, path: Path | None = None) -> list[PlateRaw]:
    """Every TYPE-2/4 plate in ezc3d's conventions (file axes, file units, action force)."""
    fp = c["parameters"].get("FORCE_PLATFORM")
    if not fp or "USED" not in fp:
        return []
    name = getattr(path, "name", "C3D")
    used = np.asarray(fp["USED"]["value"]).ravel()
    n_used = int(used[0]) if used.size else 0
    if n_used == 0:
        return []
    if n_used < 0 or n_used > MAX_FORCE_PLATES:
        raise InputError(f"{name}: FORCE_PLATFORM:USED is {n_used}; expected 0 to {MAX_FORCE_PLATES}")
    try:
        types = np.asarray(fp["TYPE"]["value"]).ravel().astype(int)
        corners_all = np.asarray(fp["CORNERS"]["value"], float).reshape(3, 4, -1)
        origin_all = np.asarray(fp["ORIGIN"]["value"], float).reshape(3, -1)
        channels = np.asarray(fp["CHANNEL"]["value"]).astype(int)
        channels = channels.reshape(channels.shape[0], -1)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise InputError(f"{name}: FORCE_PLATFORM parameters are missing or malformed ({exc})") from None
    if corners_all.shape[2] < n_used or origin_all.shape[1] < n_used:
        raise InputError(f"{name}: FORCE_PLATFORM:USED is {n_used} but CORNERS or ORIGIN describe "
                         f"{min(corners_all.shape[2], origin_all.shape[1])} plates")
    if not (np.all(np.isfinite(corners_all[:, :, :n_used])) and np.all(np.isfinite(origin_all[:, :n_used]))):
        raise InputError(f"{name}: FORCE_PLATFORM:CORNERS or ORIGIN hold NaN or infinite values")
    if channels.shape[0] < 6 or channels.shape[1] < n_used:
        raise InputError(f"{name}: FORCE_PLATFORM:CHANNEL has shape {channels.shape}, expected at least "
                         f"(6, {n_used})")
    cal = fp.get("CAL_MATRIX", {}).get("value")
    analogs = c["data"]["analogs"][0] if c["data"]["analogs"].ndim == 3 else np.zeros((0, 0))
    rate_param = np.asarray(_param(c, "ANALOG", "RATE", [])).ravel()
    if rate_param.size == 0:
        raise InputError(f"{name}: ANALOG:RATE is missing but the file has force plates")
    rate = check_rate(rate_param[0], f"{name}: ANALOG:RATE")
    units = _labels_units(c)
    point_unit = str((_param(c, "POINT", "UNITS", ["mm"]) or ["mm"])[0]).strip() or "mm"
    plates: list[PlateRaw] = []
    for i in range(n_used):
        kind = int(types[i]) if i < len(types) else 0
        if kind not in (2, 4):
            log.warning("force plate %d is TYPE %d, which is not supported; skipped", i + 1, kind)
            continue
        ch1 = channels[:6, i]
        if ch1.min() < 1 or ch1.max() > analogs.shape[0]:
            raise InputError(f"{name}: plate {i + 1} has FORCE_PLATFORM:CHANNEL {ch1.tolist()}; channels "
                             f"are numbered 1 to {analogs.shape[0]} (the file's analog channels)")
        ch = ch1 - 1
        data = analogs[ch, :].astype(float)
        if kind == 4 and cal is not None and np.asarray(cal).size >= 36 * (i + 1):
            data = np.asarray(cal, float)[:, :, i] @ data
        force = data[:3].T
        moment = data[3:6].T * _moment_to_force_position(units, ch[3:6], point_unit)
        origin = origin_all[:, i].copy()
        if origin[2] > 0:
            origin = -origin
        with np.errstate(invalid="ignore"):
            moment = moment + np.cross(force, origin)
        corners = corners_all[:, :, i].T
        rot = plate_axes(corners)
        centre = corners.mean(axis=0)
        # Unloaded samples give 0/0 COPs (NaN), as in ezc3d.
        with np.errstate(divide="ignore", invalid="ignore"):
            cop_local = np.stack([-moment[:, 1] / force[:, 2], moment[:, 0] / force[:, 2],
                                  np.zeros(len(force))], axis=1)
            free = moment + np.cross(force, cop_local)
            plates.append(PlateRaw(
                force=force @ rot.T, moment=moment @ rot.T, cop=cop_local @ rot.T + centre,
                free_moment=free @ rot.T, corners=corners, rate_hz=rate, name=f"FP{i + 1}",
            ))
    return plates


def _labels_units(c) -> list[str]:
    return [str(u).strip() for u in (_param(c, "ANALOG", "UNITS", []) or [])]


def _moment_to_force_position(units: list[str], chans: np.ndarray, point_unit: str) -> float:
    """Factor turning moment channels into (force unit) x (POINT unit), the unit ezc3d assumes."""
    u = units[int(chans[0])].lower() if len(units) > int(chans[0]) else ""
    pscale = length_scale(point_unit)
    if u.endswith("mm"):
        return 1e-3 / pscale
    if u.endswith("m") and not u.endswith("mm"):
        return 1.0 / pscale
    return 1.0


def plate_axes(corners: np.ndarray) -> np.ndarray:
    """(3,3) rotation whose columns are the plate's x, y, z axes in file coordinates."""
    ax = corners[0] - corners[1]
    ay = corners[0] - corners[3]
    az = np.cross(ax, ay)
    ay = np.cross(az, ax)
    return np.stack([ax / np.linalg.norm(ax), ay / np.linalg.norm(ay), az / np.linalg.norm(az)], axis=1)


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
    scale = length_scale(str((_param(c, "POINT", "UNITS", ["mm"]) or ["mm"])[0]) or "mm")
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
    rate_param = np.asarray(_param(c, "POINT", "RATE", [])).ravel()
    if rate_param.size == 0:
        raise InputError(f"{p.name}: POINT:RATE is missing")
    rate = check_rate(rate_param[0], f"{p.name}: POINT:RATE")
    if not keep:
        raise InputError(f"{p.name} holds no marker trajectories")
    plates = []
    for i, pr in enumerate(read_plates_file_frame(c, p)):
        plate = _to_si_plate(pr, scale, c)
        if plate is not None:
            plates.append(plate)
    return RawRecording(
        markers_m=xyz, labels=[labels[i] for i in keep], valid=valid, rate_hz=rate, plates=plates,
        file_events=_events(c), dropped_labels=dropped,
    )


def _to_si_plate(pr: PlateRaw, pos_scale: float, c) -> ForcePlate | None:
    with np.errstate(invalid="ignore"):
        bad = ~(np.all(np.isfinite(pr.force), axis=1) & np.all(np.abs(pr.force) <= MAX_PLATE_FORCE_N, axis=1)
                & np.all(np.isfinite(pr.moment), axis=1))
    if bad.all():
        log.warning("plate %s holds no finite samples; dropped", pr.name)
        return None
    if bad.any():
        log.warning("plate %s: %d of %d samples are NaN, infinite or beyond %.0f N; they count as unloaded",
                    pr.name, int(bad.sum()), len(bad), MAX_PLATE_FORCE_N)
        pr = dataclasses.replace(pr, force=np.where(bad[:, None], 0.0, pr.force),
                                 free_moment=np.where(bad[:, None], 0.0, pr.free_moment),
                                 cop=np.where(bad[:, None], np.nan, pr.cop))
    force = np.nan_to_num(pr.force)
    vertical = _vertical_axis(pr.corners)
    fz = force @ vertical
    if np.nanmax(np.abs(fz)) < UNLOADED_PLATE_N:
        log.info("plate %s carries no load; dropped", pr.name)
        return None
    # Files disagree on the sign (action or reaction); the ground reaction on a person points up.
    sign = 1.0 if np.nanmedian(fz[np.abs(fz) > 0.5 * np.nanmax(np.abs(fz))]) > 0 else -1.0
    return ForcePlate(
        name=pr.name, rate_hz=pr.rate_hz,
        force_n=sign * force,
        moment_nm=sign * np.nan_to_num(pr.free_moment) * pos_scale,
        cop_m=np.where(np.abs(fz)[:, None] > 20.0, pr.cop * pos_scale, np.nan),
        corners_m=pr.corners * pos_scale,
    )


def _vertical_axis(corners: np.ndarray) -> np.ndarray:
    """The file axis normal to the plate surface, pointing to positive coordinates."""
    n = np.abs(plate_axes(corners)[:, 2])
    e = np.zeros(3)
    e[int(np.argmax(n))] = 1.0
    return e


def _events(c) -> dict[str, float]:
    ev = c["parameters"].get("EVENT")
    if not ev or "TIMES" not in ev or "LABELS" not in ev:
        return {}
    times = np.asarray(ev["TIMES"]["value"], float).reshape(2, -1)
    labels = [str(s).strip() for s in ev["LABELS"]["value"]]
    contexts = [str(s).strip() for s in ev.get("CONTEXTS", {}).get("value", [""] * len(labels))]
    rate = float(np.asarray(_param(c, "POINT", "RATE", [1])).ravel()[0])
    start = (int(c["header"]["points"]["first_frame"])) / rate
    out: dict[str, float] = {}
    for k, lab in enumerate(labels[: times.shape[1]]):
        key = f"{contexts[k]}:{lab}" if k < len(contexts) and contexts[k] else lab
        out[key] = float(times[0, k] * 60.0 + times[1, k] - start)
    return out


# ---------------------------------------------------------------- writer


@dataclass
class PlateSpec:
    """A plate to write: surface corners (4,3) m in file axes (corner order sets the plate axes),
    ORIGIN (3,) m (surface centre to sensor origin, plate axes), channel samples in the plate axes:
    force (N,3) N and moment about the sensor origin (N,3) N m, both the action on the plate."""

    corners_m: np.ndarray
    origin_m: np.ndarray
    force_n: np.ndarray
    moment_nm: np.ndarray


def _set_param(c, group: str, name: str, value) -> None:
    """Add a parameter with the right C3D type (ezc3d's helper turns ints into floats)."""
    from ezc3d import ezc3d as swig

    v = np.asarray(value)
    if v.dtype.kind in "iu":
        c.add_parameter(group, name, np.ascontiguousarray(v, dtype=float))
        c["parameters"][group][name]["type"] = swig.INT
        c["parameters"][group][name]["value"] = np.ascontiguousarray(v, dtype=int)
    elif v.dtype.kind == "f":
        c.add_parameter(group, name, np.ascontiguousarray(v, dtype=float))
    else:
        c.add_parameter(group, name, [str(s) for s in v.ravel()])


def write_c3d(path: str | Path, labels: list[str], markers_m: np.ndarray, rate_hz: float,
              plates: list[PlateSpec] = (), analog_rate_hz: float = 1000.0,
              events: dict[str, float] | None = None) -> Path:
    """Write markers (T,M,3, m, file axes; NaN = gap) in mm, and TYPE-2 plates as ANALOG channels.

    Moments are stored in N mm. Analog samples must number T * analog_rate_hz / rate_hz.
    """
    import ezc3d

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    t, m, _ = markers_m.shape
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(rate_hz)]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, m, t))
    pts[:3] = np.transpose(markers_m * 1000.0, (2, 1, 0))
    c["data"]["points"] = pts
    c["data"]["meta_points"] = {
        "residuals": np.where(np.isnan(pts[0]), -1.0, 0.0)[None],
        "camera_masks": np.zeros((7, m, t), dtype=bool),
    }
    if plates:
        ratio = int(round(analog_rate_hz / rate_hz))
        n = t * ratio
        chans, units, names = [], [], []
        for k, pl in enumerate(plates):
            if pl.force_n.shape[0] != n:
                raise InputError(f"plate {k + 1}: {pl.force_n.shape[0]} samples, expected {n}")
            chans += [pl.force_n.T, pl.moment_nm.T * 1000.0]
            units += ["N"] * 3 + ["Nmm"] * 3
            names += [f"Force.F{a}{k + 1}" for a in "xyz"] + [f"Moment.M{a}{k + 1}" for a in "xyz"]
        c["parameters"]["ANALOG"]["RATE"]["value"] = [float(ratio * rate_hz)]
        c["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(names)
        c["parameters"]["ANALOG"]["UNITS"]["value"] = units
        c["data"]["analogs"] = np.concatenate(chans, axis=0)[None].astype(float)
        _set_param(c, "FORCE_PLATFORM", "USED", np.array([len(plates)]))
        _set_param(c, "FORCE_PLATFORM", "TYPE", np.full(len(plates), 2))
        _set_param(c, "FORCE_PLATFORM", "ZERO", np.array([1, 0]))
        corners = np.stack([pl.corners_m.T * 1000.0 for pl in plates], axis=2)  # (3,4,P)
        _set_param(c, "FORCE_PLATFORM", "CORNERS", corners)
        _set_param(c, "FORCE_PLATFORM", "ORIGIN", np.stack([pl.origin_m * 1000.0 for pl in plates], axis=1))
        _set_param(c, "FORCE_PLATFORM", "CHANNEL",
                   np.arange(1, 6 * len(plates) + 1).reshape(len(plates), 6).T)
    if events:
        names = list(events)
        _set_param(c, "EVENT", "USED", np.array([len(names)]))
        _set_param(c, "EVENT", "TIMES", np.stack([np.zeros(len(names)), [events[k] for k in names]]))
        _set_param(c, "EVENT", "LABELS", np.array(names))
        _set_param(c, "EVENT", "CONTEXTS", np.array(["General"] * len(names)))
    c.write(str(p))
    return p
