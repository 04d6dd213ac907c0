"""C3D force platforms (TYPE 2, 3 and 4), from the parameters and analog channels ezc3d reads.

Plates come out in the *file's* axes, first in its units (``PlateRaw``), then in SI units as the
ground reaction (``ForcePlate``). Force-plate maths follows the C3D specification the way ezc3d
implements it, so the two agree sample by sample:

- ``moment_about_centre = M_channels + F_channels x ORIGIN`` in the plate frame (ORIGIN is the vector
  from the plate's surface centre to the sensor origin, made to point down into the plate),
- plate axes from the corners: x = c1 - c2, y = c1 - c4, z = x cross y,
- COP on the surface: (-My/Fz, Mx/Fz) in the plate frame, plus the mean of the corners.

ezc3d already applies ANALOG:SCALE, GEN_SCALE and OFFSET to the analog samples it returns. TYPE-4
plates apply CAL_MATRIX; TYPE-2 plates store calibrated channels, so CAL_MATRIX is ignored for them
(as ezc3d does; Qualisys writes an all-zero one).

TYPE-3 plates (Kistler: eight channels fx12, fx34, fy14, fy23, fz1-fz4, the forces of four sensors
at (+a, +b), (-a, +b), (-a, -b), (+a, -b) in the plate axes) give the force as the sum of the
sensors' and the moment about the plate origin as the sum of each sensor's r x F, with ORIGIN =
(a, b, z0): z0 is the surface's offset from the sensors' plane, which the moment is carried to as
for the other types.
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solvers.errors import InputError
from solvers.human.clip import MAX_PLATE_FORCE_N, ForcePlate, check_rate
from solvers.human.readers.recording import length_scale

log = logging.getLogger(__name__)

# Plates whose largest vertical load stays below this (N) carry nobody and are dropped.
UNLOADED_PLATE_N = 30.0
# More plates than this in one file is a corrupt FORCE_PLATFORM:USED, not a lab.
MAX_FORCE_PLATES = 64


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


def ezc3d_param(c, group: str, name: str, default=None):
    """``GROUP:NAME``'s value in the file ezc3d read, or ``default``."""
    try:
        return c["parameters"][group][name]["value"]
    except KeyError:
        return default


def read_plates_file_frame(c, path: Path | None = None) -> list[PlateRaw]:
    """Every TYPE-2/3/4 plate in ezc3d's conventions (file axes, file units, action force)."""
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
    rate_param = np.asarray(ezc3d_param(c, "ANALOG", "RATE", [])).ravel()
    if rate_param.size == 0:
        raise InputError(f"{name}: ANALOG:RATE is missing but the file has force plates")
    rate = check_rate(rate_param[0], f"{name}: ANALOG:RATE")
    units = _labels_units(c)
    point_unit = str((ezc3d_param(c, "POINT", "UNITS", ["mm"]) or ["mm"])[0]).strip() or "mm"
    plates: list[PlateRaw] = []
    for i in range(n_used):
        kind = int(types[i]) if i < len(types) else 0
        if kind not in (2, 3, 4):
            log.warning("force plate %d is TYPE %d, which is not supported; skipped", i + 1, kind)
            continue
        n_channels = 8 if kind == 3 else 6
        if channels.shape[0] < n_channels:
            raise InputError(f"{name}: plate {i + 1} is TYPE {kind}, which has {n_channels} channels, but "
                             f"FORCE_PLATFORM:CHANNEL lists {channels.shape[0]} per plate")
        ch1 = channels[:n_channels, i]
        if ch1.min() < 1 or ch1.max() > analogs.shape[0]:
            raise InputError(f"{name}: plate {i + 1} has FORCE_PLATFORM:CHANNEL {ch1.tolist()}; channels "
                             f"are numbered 1 to {analogs.shape[0]} (the file's analog channels)")
        ch = ch1 - 1
        data = analogs[ch, :].astype(float)
        origin = origin_all[:, i].copy()
        if kind == 3:
            force, moment = kistler_wrench(data, float(origin[0]), float(origin[1]))
            origin = np.array([0.0, 0.0, origin[2]])
        else:
            if kind == 4 and cal is not None and np.asarray(cal).size >= 36 * (i + 1):
                data = np.asarray(cal, float)[:, :, i] @ data
            force = data[:3].T
            moment = data[3:6].T * _moment_to_force_position(units, ch[3:6], point_unit)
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


def kistler_wrench(channels: np.ndarray, a: float, b: float) -> tuple[np.ndarray, np.ndarray]:
    """Force (N,3) and moment about the plate origin (N,3) of a TYPE-3 plate from its eight channels
    (8,N) fx12, fx34, fy14, fy23, fz1, fz2, fz3, fz4, with the sensors at (+a, +b), (-a, +b),
    (-a, -b), (+a, -b) in the plate axes (``a``, ``b`` in the file's position unit)."""
    fx12, fx34, fy14, fy23, fz1, fz2, fz3, fz4 = channels
    force = np.stack([fx12 + fx34, fy14 + fy23, fz1 + fz2 + fz3 + fz4], axis=1)
    moment = np.stack([b * (fz1 + fz2 - fz3 - fz4), a * (-fz1 + fz2 + fz3 - fz4),
                       b * (fx34 - fx12) + a * (fy14 - fy23)], axis=1)
    return force, moment


def _labels_units(c) -> list[str]:
    return [str(u).strip() for u in (ezc3d_param(c, "ANALOG", "UNITS", []) or [])]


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


def to_si_plate(pr: PlateRaw, pos_scale: float, c) -> ForcePlate | None:
    """``pr`` in SI units (``pos_scale`` m per file unit) as the ground reaction (+up when loaded),
    its bad samples unloaded; None for a plate with no finite sample or no load."""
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
