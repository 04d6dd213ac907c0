"""C3D writing, on ezc3d: markers in mm and TYPE-2 (or TYPE-3, Kistler) force plates as ANALOG
channels (the built-in demonstrators' clips and the tests' files)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solvers.errors import InputError

@dataclass
class PlateSpec:
    """A plate to write: surface corners (4,3) m in file axes (corner order sets the plate axes),
    ORIGIN (3,) m (surface centre to sensor origin, plate axes), channel samples in the plate axes:
    force (N,3) N and moment about the sensor origin (N,3) N m, both the action on the plate."""

    corners_m: np.ndarray
    origin_m: np.ndarray
    force_n: np.ndarray
    moment_nm: np.ndarray
    # TYPE-3: the sensors' half spacings (a, b) m; the channels are then the four sensors' forces
    # (fx12, fx34, fy14, fy23, fz1-fz4) and ORIGIN is (a, b, origin_m's z). None: a TYPE-2 plate.
    kistler_ab_m: tuple[float, float] | None = None

    def channels(self) -> tuple[np.ndarray, list[str], list[str]]:
        """(channels, N), their units and their label stems: force in N, moment in N mm (TYPE 2);
        the eight sensor forces in N (TYPE 3), one split of the wrench among the sensors."""
        if self.kistler_ab_m is None:
            return (np.concatenate([self.force_n.T, self.moment_nm.T * 1000.0]), ["N"] * 3 + ["Nmm"] * 3,
                    [f"Force.F{a}" for a in "xyz"] + [f"Moment.M{a}" for a in "xyz"])
        a, b = self.kistler_ab_m
        (fx, fy, fz), (mx, my, mz) = self.force_n.T, self.moment_nm.T
        # Each horizontal pair takes half its force, the y pairs carry the twist, and the four
        # vertical sensors carry Fz, Mx and My with no saddle mode (fz1 - fz2 + fz3 - fz4 = 0).
        x, y = mx / b, my / a
        sensors = [fx / 2, fx / 2, (fy + mz / a) / 2, (fy - mz / a) / 2,
                   (fz + x - y) / 4, (fz + x + y) / 4, (fz - x + y) / 4, (fz - x - y) / 4]
        return np.stack(sensors), ["N"] * 8, ["fx12", "fx34", "fy14", "fy23", "fz1", "fz2", "fz3", "fz4"]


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
        chans, units, names, columns = [], [], [], []
        for k, pl in enumerate(plates):
            if pl.force_n.shape[0] != n:
                raise InputError(f"plate {k + 1}: {pl.force_n.shape[0]} samples, expected {n}")
            data, unit, stems = pl.channels()
            first = sum(len(c) for c in chans) + 1
            columns.append(list(range(first, first + len(data))))
            chans.append(data)
            units += unit
            names += [f"{stem}{k + 1}" for stem in stems]
        c["parameters"]["ANALOG"]["RATE"]["value"] = [float(ratio * rate_hz)]
        c["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(names)
        c["parameters"]["ANALOG"]["UNITS"]["value"] = units
        c["data"]["analogs"] = np.concatenate(chans, axis=0)[None].astype(float)
        _set_param(c, "FORCE_PLATFORM", "USED", np.array([len(plates)]))
        _set_param(c, "FORCE_PLATFORM", "TYPE", np.array([2 if pl.kistler_ab_m is None else 3 for pl in plates]))
        _set_param(c, "FORCE_PLATFORM", "ZERO", np.array([1, 0]))
        corners = np.stack([pl.corners_m.T * 1000.0 for pl in plates], axis=2)  # (3,4,P)
        _set_param(c, "FORCE_PLATFORM", "CORNERS", corners)
        origins = [pl.origin_m if pl.kistler_ab_m is None else np.array([*pl.kistler_ab_m, pl.origin_m[2]])
                   for pl in plates]
        _set_param(c, "FORCE_PLATFORM", "ORIGIN", np.stack([o * 1000.0 for o in origins], axis=1))
        rows = max(len(cols) for cols in columns)
        _set_param(c, "FORCE_PLATFORM", "CHANNEL",
                   np.array([cols + [0] * (rows - len(cols)) for cols in columns]).T)
    if events:
        names = list(events)
        _set_param(c, "EVENT", "USED", np.array([len(names)]))
        _set_param(c, "EVENT", "TIMES", np.stack([np.zeros(len(names)), [events[k] for k in names]]))
        _set_param(c, "EVENT", "LABELS", np.array(names))
        _set_param(c, "EVENT", "CONTEXTS", np.array(["General"] * len(names)))
    c.write(str(p))
    return p
