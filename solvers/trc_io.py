"""TRC marker files and OpenSim ground-reaction ``.mot`` files.

TRC: tab-separated, header rows (file type; keys; values incl. ``DataRate`` and ``Units``; labels with
three columns per marker; X1 Y1 Z1 ...), then ``Frame# Time x y z ...`` rows. Empty cells are gaps.

GRF .mot (OpenSim ``ExternalLoads`` style): a header ending in ``endheader``, then a ``time`` column
and per plate ``<prefix>_force_vx/vy/vz``, ``<prefix>_force_px/py/pz`` (COP) and
``<prefix>_torque_x/y/z`` (free moment about the COP). Units: N, m, N m; the .mot may declare
``inDegrees`` but no length unit, so COP coordinates are taken in metres.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from solvers.c3d_io import RawRecording, length_scale
from solvers.clip import ForcePlate
from solvers.errors import InputError


def read_trc(path: str | Path, mot_path: str | Path | None = None) -> RawRecording:
    """Markers of a TRC file (SI units, the file's axes), plus plates from an optional GRF .mot."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"file not found: {p}")
    try:
        lines = p.read_text(errors="replace").splitlines()
    except OSError as exc:
        raise InputError(f"cannot read {p.name}: {exc}") from None
    if len(lines) < 6 or not lines[0].startswith("PathFileType"):
        raise InputError(f"{p.name} is not a TRC file (first line should start with 'PathFileType')")
    keys = lines[1].split("\t")
    vals = lines[2].split("\t")
    meta = {k.strip(): v.strip() for k, v in zip(keys, vals)}
    try:
        rate = float(meta.get("DataRate") or meta["CameraRate"])
        n_markers = int(meta["NumMarkers"])
    except (KeyError, ValueError):
        raise InputError(f"{p.name}: TRC header lacks DataRate/NumMarkers") from None
    scale = length_scale(meta.get("Units", "mm") or "mm")
    names = [s.strip() for s in lines[3].split("\t")[2:]]
    labels = [s for s in names if s]
    if len(labels) != n_markers:
        raise InputError(f"{p.name}: header lists {len(labels)} marker labels but NumMarkers={n_markers}")
    expected = 2 + 3 * n_markers
    rows: list[list[float]] = []
    for k, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        cells = line.rstrip("\r\n").split("\t")
        # Some writers drop trailing empty cells; a longer row or a short non-gap row is an error.
        while len(cells) > expected and cells[-1].strip() == "":
            cells.pop()
        if len(cells) != expected:
            raise InputError(
                f"{p.name} line {k}: {len(cells)} columns, expected {expected} "
                f"(Frame#, Time and 3 x {n_markers} markers)")
        try:
            rows.append([float(c) if c.strip() else np.nan for c in cells])
        except ValueError:
            raise InputError(f"{p.name} line {k}: non-numeric value") from None
    if not rows:
        raise InputError(f"{p.name} holds no frames")
    data = np.asarray(rows)
    xyz = data[:, 2:].reshape(len(rows), n_markers, 3) * scale
    valid = np.all(np.isfinite(xyz), axis=2)
    plates = read_grf_mot(mot_path) if mot_path is not None else []
    return RawRecording(markers_m=xyz, labels=labels, valid=valid, rate_hz=rate, plates=plates)


def read_grf_mot(path: str | Path) -> list[ForcePlate]:
    """Force plates from an OpenSim GRF .mot file (file axes, SI units, ground reaction on the body)."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"file not found: {p}")
    lines = p.read_text(errors="replace").splitlines()
    try:
        end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    except StopIteration:
        raise InputError(f"{p.name} is not an OpenSim .mot file (no 'endheader' line)") from None
    cols = lines[end + 1].split()
    try:
        data = np.loadtxt(lines[end + 2:], ndmin=2)
    except ValueError as exc:
        raise InputError(f"{p.name}: bad numeric data ({exc})") from None
    if data.shape[1] != len(cols):
        raise InputError(f"{p.name}: {data.shape[1]} columns of data but {len(cols)} column names")
    index = {c: i for i, c in enumerate(cols)}
    if "time" not in index:
        raise InputError(f"{p.name}: no 'time' column")
    t = data[:, index["time"]]
    rate = 1.0 / float(np.median(np.diff(t))) if len(t) > 1 else 1000.0
    prefixes = sorted({m.group(1) for c in cols if (m := re.match(r"(.*)force_vx$", c))})
    if not prefixes:
        raise InputError(f"{p.name}: no '<plate>_force_vx' columns")
    plates = []
    for k, pre in enumerate(prefixes):
        def col(name: str) -> np.ndarray:
            key = pre + name
            if key not in index:
                raise InputError(f"{p.name}: missing column {key!r}")
            return data[:, index[key]]

        force = np.stack([col("force_vx"), col("force_vy"), col("force_vz")], axis=1)
        cop = np.stack([col("force_px"), col("force_py"), col("force_pz")], axis=1)
        tq_names = [f"torque_{a}" for a in "xyz"]
        torque = (np.stack([col(n) for n in tq_names], axis=1)
                  if all(pre + n in index for n in tq_names) else np.zeros_like(force))
        loaded = np.linalg.norm(force, axis=1) > 20.0
        cop = np.where(loaded[:, None], cop, np.nan)
        corners = _corners_around(cop)
        plates.append(ForcePlate(name=pre.rstrip("_") or f"FP{k + 1}", rate_hz=rate, force_n=force,
                                 moment_nm=torque, cop_m=cop, corners_m=corners))
    return plates


def _corners_around(cop: np.ndarray, half_size_m: float = 0.25) -> np.ndarray:
    """A .mot stores no plate outline; use a square around the mean COP (file axes)."""
    c = np.nanmean(cop, axis=0) if np.isfinite(cop).any() else np.zeros(3)
    c = np.nan_to_num(c)
    # Which axis is vertical is unknown here; frames.normalise keeps corners only for display.
    d = half_size_m
    return np.array([c + [d, 0, d], c + [-d, 0, d], c + [-d, 0, -d], c + [d, 0, -d]])
