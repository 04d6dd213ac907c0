"""TRC marker files and OpenSim ground-reaction ``.mot`` files.

TRC: tab-separated, header rows (file type; keys; values incl. ``DataRate``, ``NumFrames`` and
``Units``; labels with three columns per marker; X1 Y1 Z1 ...), then ``Frame# Time x y z ...`` rows.
Empty cells are gaps.

GRF .mot (OpenSim ``ExternalLoads`` style): a header ending in ``endheader``, then a ``time`` column
and per applied force the velocity-named force, point and torque columns. Both OpenSim spellings are
read: ``<prefix>force_vx`` / ``<prefix>force_px`` / ``<prefix>torque_x`` (prefixes such as
``ground_``, ``1_ground_``, ``R_ground_``, ``r_ground_``) and ``ground_force_r_vx`` /
``ground_force_r_px`` / ``ground_torque_r_x`` (the side after the quantity). Forces named for a
side (``r``/``l``) or a foot segment act on the feet and are summed into one feet plate; forces named
for another segment (e.g. ``pelvis_force_vx``, an assistive device) keep that segment as
``applied_to`` and are never the feet plate. Units: N, m, N m; the .mot may declare ``inDegrees``
but no length unit, so COP coordinates are taken in metres unless, read beside a TRC, they lie
farther from the origin than any marker and read as millimetres (see
:func:`solvers.human.plate_frames.cop_length_scale`).
"""
from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Iterator

import numpy as np

from solvers.human.readers.recording import RawRecording, length_scale
from solvers.human.clip import (COP_MIN_FORCE_N, MAX_MARKER_COORD_M, MAX_PLATE_FORCE_N, ForcePlate,
                          check_input_file, check_rate, merge_plates)
from solvers.errors import InputError
from solvers.human.plate_frames import cop_length_scale

log = logging.getLogger(__name__)

# Rows are parsed into blocks of this many, so memory stays near the size of the numbers.
_ROW_BLOCK = 4096
# A TRC header with more markers than this is corrupt.
MAX_TRC_MARKERS = 10_000
# .mot time steps may differ from their median by this fraction (float formatting), no more.
MOT_STEP_TOLERANCE = 0.05
# Plates whose largest force stays below this (N) carry nobody and are dropped, as in the C3D reader.
UNLOADED_MOT_PLATE_N = 30.0

_SIDES = {"r": "r", "l": "l", "right": "r", "left": "l"}
_FOOT_BODIES = {"calcn", "foot", "feet", "toes", "talus"}
_GROUND_WORDS = {"ground", "grf", "force", "forceplate", "plate", "platform"}
# A force the file names after the seat is the chair's plate (the seat reaction), not a segment's.
_CHAIR_WORDS = {"chair", "seat", "stool", "bench"}
_PLATE_ID = re.compile(r"^(fp|plate|forceplate|platform)?\d*$")
_FORCE_COLUMN = re.compile(
    r"^(?P<pre>.*?)(?P<kind>force|torque)_(?:(?P<infix>[A-Za-z0-9]+)_)?(?P<comp>v[xyz]|p[xyz]|[xyz])$")
# Column names of OpenSim coordinates (IK output), which are joint angles, not forces.
_COORDINATE_HINTS = re.compile(
    r"^(pelvis_(tilt|list|rotation|tx|ty|tz)|hip_(flexion|adduction|rotation)|knee_angle|ankle_angle|"
    r"subtalar_angle|mtp_angle|lumbar_(extension|bending|rotation)|arm_(flex|add|rot)|elbow_flex|"
    r"pro_sup|wrist_(flex|dev))", re.IGNORECASE)


class _Rows:
    """Numeric rows of a fixed width, stored in blocks (a list of floats per cell would cost 4x)."""

    def __init__(self, width: int) -> None:
        self.width = width
        self.blocks: list[np.ndarray] = []
        self.n_in_last = _ROW_BLOCK

    def append(self, values: list[float]) -> None:
        if self.n_in_last == _ROW_BLOCK:
            self.blocks.append(np.empty((_ROW_BLOCK, self.width)))
            self.n_in_last = 0
        self.blocks[-1][self.n_in_last] = values
        self.n_in_last += 1

    def __len__(self) -> int:
        return 0 if not self.blocks else (len(self.blocks) - 1) * _ROW_BLOCK + self.n_in_last

    def array(self) -> np.ndarray:
        if not self.blocks:
            return np.empty((0, self.width))
        self.blocks[-1] = self.blocks[-1][: self.n_in_last]
        out = np.concatenate(self.blocks) if len(self.blocks) > 1 else self.blocks[0]
        self.blocks = []
        return out


def _cell(text: str) -> float:
    s = text.strip()
    return float(s) if s else math.nan


def _lines(fh: IO[str]) -> Iterator[tuple[int, str]]:
    for k, line in enumerate(fh, start=1):
        yield k, line.rstrip("\r\n")


def _open_text(p: Path) -> IO[str]:
    try:
        return open(p, encoding="utf-8", errors="replace", newline="")
    except OSError as exc:
        raise InputError(f"cannot read {p.name}: {exc.strerror or exc}") from None


def _header_int(meta: dict[str, str], key: str, name: str) -> int | None:
    text = meta.get(key, "").strip()
    if not text:
        return None
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"{name}: TRC header {key} is {text!r}, not a number") from None
    if not math.isfinite(v) or v != int(v) or v < 0:
        raise InputError(f"{name}: TRC header {key} is {text!r}, not a count")
    return int(v)


def read_trc(path: str | Path, mot_path: str | Path | None = None) -> RawRecording:
    """Markers of a TRC file (SI units, the file's axes), plus plates from an optional GRF .mot.

    Cells that are empty, non-finite or farther than :data:`MAX_MARKER_COORD_M` are gaps. A file
    with fewer rows than its ``NumFrames`` is refused as truncated; more rows are read with a warning.
    """
    p = check_input_file(path, "TRC file")
    with _open_text(p) as fh:
        head = [fh.readline().rstrip("\r\n") for _ in range(5)]
        if not head[0].startswith("PathFileType"):
            raise InputError(f"{p.name} is not a TRC file (first line should start with 'PathFileType')")
        if not head[4] and not head[3]:
            raise InputError(f"{p.name}: the TRC header is cut short (no marker labels)")
        meta = {k.strip(): v.strip() for k, v in zip(head[1].split("\t"), head[2].split("\t"))}
        rate_text = meta.get("DataRate") or meta.get("CameraRate")
        if not rate_text:
            raise InputError(f"{p.name}: TRC header lacks DataRate")
        rate = check_rate(_float_or_refuse(rate_text, f"{p.name}: TRC DataRate"), f"{p.name}: TRC DataRate")
        n_markers = _header_int(meta, "NumMarkers", p.name)
        if n_markers is None:
            raise InputError(f"{p.name}: TRC header lacks NumMarkers")
        if not 1 <= n_markers <= MAX_TRC_MARKERS:
            raise InputError(f"{p.name}: TRC NumMarkers is {n_markers}; expected 1 to {MAX_TRC_MARKERS}")
        n_frames_header = _header_int(meta, "NumFrames", p.name)
        scale = length_scale(meta.get("Units", "mm") or "mm")
        labels = [s.strip() for s in head[3].split("\t")[2:] if s.strip()]
        if len(labels) != n_markers:
            raise InputError(f"{p.name}: header lists {len(labels)} marker labels but NumMarkers={n_markers}")
        expected = 2 + 3 * n_markers
        rows = _Rows(expected)
        for k, line in _lines(fh):
            if not line.strip():
                continue
            cells = line.split("\t")
            # Some writers drop trailing empty cells; a longer row or a short non-gap row is an error.
            while len(cells) > expected and cells[-1].strip() == "":
                cells.pop()
            if len(cells) != expected:
                raise InputError(
                    f"{p.name} line {k + 5}: {len(cells)} columns, expected {expected} "
                    f"(Frame#, Time and 3 x {n_markers} markers)")
            try:
                rows.append([_cell(c) for c in cells])
            except ValueError:
                raise InputError(f"{p.name} line {k + 5}: non-numeric value") from None
    if not len(rows):
        raise InputError(f"{p.name} holds no frames")
    if n_frames_header is not None and len(rows) != n_frames_header:
        if len(rows) < n_frames_header:
            raise InputError(f"{p.name} looks truncated: its header says NumFrames={n_frames_header}, "
                             f"the file holds {len(rows)} rows")
        log.warning("%s: header says NumFrames=%d but the file holds %d rows; reading all rows",
                    p.name, n_frames_header, len(rows))
    data = rows.array()
    xyz = data[:, 2:].reshape(len(data), n_markers, 3) * scale
    with np.errstate(invalid="ignore", over="ignore"):
        valid = np.all(np.isfinite(xyz) & (np.abs(xyz) <= MAX_MARKER_COORD_M), axis=2)
    xyz[~valid] = np.nan
    plates: list[ForcePlate] = []
    if mot_path is not None:
        t0 = float(data[0, 1]) if np.isfinite(data[0, 1]) else 0.0
        plates = read_grf_mot(mot_path, marker_start_s=t0, marker_duration_s=(len(data) - 1) / rate,
                              marker_file=p.name, marker_norms_m=np.linalg.norm(xyz[valid], axis=1))
    return RawRecording(markers_m=xyz, labels=labels, valid=valid, rate_hz=rate, plates=plates)


def _float_or_refuse(text: str, what: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise InputError(f"{what} is {text!r}, not a number") from None


# ---------------------------------------------------------------- OpenSim .mot


@dataclass
class _MotTable:
    header: list[str]
    columns: list[str]
    data: np.ndarray  # (N, C)


def _read_mot_table(p: Path) -> _MotTable:
    with _open_text(p) as fh:
        header: list[str] = []
        for k, line in _lines(fh):
            if line.strip().lower() == "endheader":
                break
            header.append(line)
            if k > 1000:
                raise InputError(f"{p.name} is not an OpenSim .mot file (no 'endheader' line)")
        else:
            raise InputError(f"{p.name} is not an OpenSim .mot file (no 'endheader' line)")
        names_line = ""
        for _, line in _lines(fh):
            if line.strip():
                names_line = line
                break
        columns = names_line.split()
        if not columns:
            raise InputError(f"{p.name} ends after 'endheader': no column names and no data")
        rows = _Rows(len(columns))
        for k, line in _lines(fh):
            if not line.strip():
                continue
            cells = line.split()
            if len(cells) != len(columns):
                raise InputError(f"{p.name}: a data row has {len(cells)} values but there are "
                                 f"{len(columns)} column names")
            try:
                rows.append([float(c) for c in cells])
            except ValueError:
                raise InputError(f"{p.name}: non-numeric value in the data") from None
    return _MotTable(header=header, columns=columns, data=rows.array())


def _is_coordinates(table: _MotTable) -> bool:
    if any(line.strip().lower() == "coordinates" for line in table.header[:1]):
        return True
    in_degrees = any(line.replace(" ", "").lower().startswith("indegrees=") for line in table.header)
    return in_degrees and any(_COORDINATE_HINTS.match(c) for c in table.columns)


def _applied_to(body: str) -> tuple[str, str | None]:
    """('feet' | 'chair' | 'ground' | segment name, side or None) for the body part of a force
    column name."""
    words = [w for w in re.split(r"[_\W]+", body.lower()) if w]
    side = next((_SIDES[w] for w in words if w in _SIDES), None)
    rest = [w for w in words if w not in _SIDES and w not in _GROUND_WORDS and not _PLATE_ID.match(w)]
    if any(w in _CHAIR_WORDS for w in rest):
        return "chair", side
    if any(w in _FOOT_BODIES for w in rest):
        return "feet", side
    if rest:
        return "_".join(rest), side
    return ("feet" if side is not None else "ground"), side


def read_grf_mot(path: str | Path, marker_start_s: float | None = None,
                 marker_duration_s: float | None = None, marker_file: str = "the marker file",
                 marker_norms_m: np.ndarray | None = None) -> list[ForcePlate]:
    """Force plates from an OpenSim GRF .mot file (file axes, SI units, ground reaction on the body).

    With ``marker_start_s`` and ``marker_duration_s`` (the TRC's first time and length) the .mot
    must cover the markers; rows before the markers start are cut so both start together. NaN,
    infinite or absurd force samples count as unloaded, with a warning. With ``marker_norms_m``
    (the valid markers' distances from the TRC's origin, m) COP columns in millimetres are
    converted and moments in the COP columns are refused.
    """
    p = check_input_file(path, "force file")
    table = _read_mot_table(p)
    index = {c: i for i, c in enumerate(table.columns)}
    groups: dict[tuple[str, str], dict[str, int]] = {}
    for c, i in index.items():
        m = _FORCE_COLUMN.match(c)
        if m:
            key = (m.group("pre"), m.group("infix") or "")
            groups.setdefault(key, {})[f"{m.group('kind')}_{m.group('comp')}"] = i
    has_force = any("force_vx" in g for g in groups.values())
    if not has_force:
        if _is_coordinates(table):
            raise InputError(f"{p.name}: this .mot holds joint coordinates, not ground reaction forces "
                             f"(give the GRF .mot, e.g. with ground_force_vx columns)")
        raise InputError(f"{p.name}: no '<body>_force_vx' columns; not a ground-reaction .mot")
    if "time" not in index:
        raise InputError(f"{p.name}: no 'time' column")
    data = table.data
    if len(data) < 2:
        raise InputError(f"{p.name} holds {len(data)} data row(s); a force recording needs at least 2")
    t = data[:, index["time"]]
    dt = np.diff(t)
    if not np.all(np.isfinite(t)) or not np.all(dt > 0):
        raise InputError(f"{p.name}: the time column is not strictly increasing (constant, repeated, "
                         f"decreasing or NaN times)")
    step = float(np.median(dt))
    if np.max(np.abs(dt - step)) > MOT_STEP_TOLERANCE * step:
        raise InputError(f"{p.name}: the time column is not evenly sampled (steps from {dt.min():g} to "
                         f"{dt.max():g} s); resample it to a fixed rate")
    rate = check_rate(1.0 / step, f"{p.name}: sampling rate from the time column")
    if marker_start_s is not None and marker_duration_s is not None:
        tol = max(2.0 * step, 0.02)
        t_end = marker_start_s + marker_duration_s
        if t[0] > marker_start_s + tol or t[-1] < t_end - tol:
            raise InputError(f"{p.name} covers {t[0]:.3f}-{t[-1]:.3f} s but {marker_file} runs "
                             f"{marker_start_s:.3f}-{t_end:.3f} s; the force file must cover the markers")
        keep = t >= marker_start_s - 0.5 * step
        data = data[keep]
    raw = _force_columns(p.name, data, groups)
    scale = cop_length_scale(np.concatenate([cop for _, _, cop, _ in raw]),
                             np.concatenate([force for _, force, _, _ in raw]), marker_norms_m, p.name)
    parts: list[tuple[str, str, str | None, np.ndarray, np.ndarray, np.ndarray]] = []
    for body, force, cop, torque in raw:
        force, cop, torque = _sanitise(p.name, body, force, scale * cop, torque)
        if np.max(np.linalg.norm(force, axis=1)) < UNLOADED_MOT_PLATE_N:
            log.info("%s: force %s carries no load; dropped", p.name, body)
            continue
        applied_to, side = _applied_to(body)
        parts.append((body, applied_to, side, force, cop, torque))
    plates = _merge_feet(parts, rate)
    if not plates:
        log.warning("%s: no force carries a load; the clip is read as markers only", p.name)
    return plates


def _force_columns(name: str, data: np.ndarray, groups: dict[tuple[str, str], dict[str, int]]
                   ) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """(body, force N, COP in the file's length unit, torque N m) per force, columns as the file has them."""
    out = []
    for (pre, infix), cols in sorted(groups.items()):
        body = f"{pre}{infix}".strip("_") or "ground"
        label = f"{pre}{'force'}{'_' + infix if infix else ''}"
        if "force_vx" not in cols:
            continue
        missing = [k for k in ("force_vy", "force_vz", "force_px", "force_py", "force_pz") if k not in cols]
        if missing:
            raise InputError(f"{name}: force {label!r} lacks columns {', '.join(missing)}")
        force = data[:, [cols["force_vx"], cols["force_vy"], cols["force_vz"]]]
        cop = data[:, [cols["force_px"], cols["force_py"], cols["force_pz"]]]
        tq = ["torque_x", "torque_y", "torque_z"]
        torque = data[:, [cols[k] for k in tq]] if all(k in cols for k in tq) else np.zeros_like(force)
        out.append((body, force, cop, torque))
    return out


def _sanitise(name: str, body: str, force: np.ndarray, cop: np.ndarray,
              torque: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Force, COP and torque with corrupt samples set to unloaded (zero force, NaN COP)."""
    with np.errstate(invalid="ignore"):
        bad = ~(np.all(np.isfinite(force) & (np.abs(force) <= MAX_PLATE_FORCE_N), axis=1)
                & np.all(np.isfinite(torque) & (np.abs(torque) <= MAX_PLATE_FORCE_N), axis=1))
        cop_ok = np.all(np.isfinite(cop) & (np.abs(cop) <= MAX_MARKER_COORD_M), axis=1)
    if bad.any():
        log.warning("%s: %d of %d samples of force %s are NaN, infinite or beyond %.0f N; they count "
                    "as unloaded", name, int(bad.sum()), len(bad), body, MAX_PLATE_FORCE_N)
    force = np.where(bad[:, None], 0.0, force)
    torque = np.where(bad[:, None], 0.0, torque)
    loaded = np.linalg.norm(force, axis=1) > COP_MIN_FORCE_N
    if (loaded & ~cop_ok).any():
        log.warning("%s: %d loaded samples of force %s have no valid point of application; they count "
                    "as unloaded", name, int((loaded & ~cop_ok).sum()), body)
        force = np.where((loaded & ~cop_ok)[:, None], 0.0, force)
        torque = np.where((loaded & ~cop_ok)[:, None], 0.0, torque)
        loaded &= cop_ok
    cop = np.where(loaded[:, None], cop, np.nan)
    return force, cop, torque


def _merge_feet(parts: list[tuple[str, str, str | None, np.ndarray, np.ndarray, np.ndarray]],
                rate: float) -> list[ForcePlate]:
    """One plate per force, except forces on the feet, which add up to one feet plate."""
    plates = [ForcePlate(name=body, rate_hz=rate, force_n=force, moment_nm=torque, cop_m=cop,
                         corners_m=_corners_around(cop), applied_to=applied_to)
              for body, applied_to, _, force, cop, torque in parts]
    feet = [pl for pl in plates if pl.applied_to == "feet"]
    if len(feet) < 2:
        return plates
    merged = merge_plates(feet, name="+".join(pl.name for pl in feet))
    merged.corners_m = _corners_around(merged.cop_m)
    return [merged] + [pl for pl in plates if pl.applied_to != "feet"]


def _corners_around(cop: np.ndarray, half_size_m: float = 0.25) -> np.ndarray:
    """A .mot stores no plate outline; use a square around the mean COP (file axes)."""
    with np.errstate(invalid="ignore"):
        c = np.nanmean(cop, axis=0) if np.isfinite(cop).any() else np.zeros(3)
    c = np.nan_to_num(c)
    # Which axis is vertical is unknown here; frames.normalise keeps corners only for display.
    d = half_size_m
    return np.array([c + [d, 0, d], c + [-d, 0, d], c + [-d, 0, -d], c + [d, 0, -d]])


# ---------------------------------------------------------------- writers


def write_trc(path: str | Path, labels: list[str], markers_m: np.ndarray, rate_hz: float,
              start_s: float = 0.0) -> Path:
    """Write markers (T,M,3, m, file axes; NaN = gap, an empty cell) as a TRC in mm."""
    p = Path(path)
    t, m, _ = markers_m.shape
    lines = [f"PathFileType\t4\t(X/Y/Z)\t{p.name}",
             "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
             f"{rate_hz:g}\t{rate_hz:g}\t{t}\t{m}\tmm\t{rate_hz:g}\t1\t{t}",
             "Frame#\tTime\t" + "\t\t\t".join(labels) + "\t\t",
             "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(m)), ""]
    with np.errstate(over="ignore"):
        mm = markers_m * 1000.0
    for k in range(t):
        cells = [str(k + 1), f"{start_s + k / rate_hz:.6f}"]
        cells += ["" if np.isnan(v) else f"{v:.5f}" for v in mm[k].ravel()]
        lines.append("\t".join(cells))
    p.write_text("\n".join(lines) + "\n")
    return p


def write_mot(path: str | Path, time_s: np.ndarray, columns: dict[str, np.ndarray],
              in_degrees: bool = False, title: str | None = None) -> Path:
    """Write an OpenSim .mot (``time`` then the given columns)."""
    p = Path(path)
    names = ["time", *columns]
    data = np.column_stack([time_s, *columns.values()])
    head = [title or p.name, "version=1", f"nRows={len(data)}", f"nColumns={len(names)}",
            f"inDegrees={'yes' if in_degrees else 'no'}", "endheader", "\t".join(names)]
    body = ["\t".join(f"{v:.6f}" for v in row) for row in data]
    p.write_text("\n".join(head + body) + "\n")
    return p


def grf_columns(plates: list[ForcePlate], prefixes: list[str], rotation: np.ndarray | None = None,
                style: str = "prefix") -> dict[str, np.ndarray]:
    """OpenSim GRF columns of plates (rotated by ``rotation`` into the file's axes).

    ``style='prefix'`` names them ``<prefix>force_vx``; ``style='infix'`` names them
    ``ground_force_<prefix>_vx`` / ``ground_torque_<prefix>_x`` (prefix then is a side, e.g. 'r').
    """
    r = np.eye(3) if rotation is None else np.asarray(rotation)
    cols: dict[str, np.ndarray] = {}
    for pre, pl in zip(prefixes, plates):
        f, c, m = pl.force_n @ r.T, np.nan_to_num(pl.cop_m) @ r.T, pl.moment_nm @ r.T
        force = f"{pre}force_{{}}" if style == "prefix" else f"ground_force_{pre}_{{}}"
        torque = f"{pre}torque_{{}}" if style == "prefix" else f"ground_torque_{pre}_{{}}"
        for quantity, arr, name in (("v", f, force), ("p", c, force), ("", m, torque)):
            for k, a in enumerate("xyz"):
                cols[name.format(quantity + a)] = arr[:, k]
    return cols
