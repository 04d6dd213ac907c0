"""Fuzz the clip readers and the session loader through the CLI.

    python benchmarks/fuzz.py [--n N] [--seed S] [--jobs J] [--family reader|session|all|websocket] [--json]

Generates mutated C3D, TRC, GRF .mot and session files from the built-in clips and from
``sessions/example_natural.json`` and its ``.npz`` sidecar: truncations, byte flips, NaN/inf and
absurd values, huge or negative header counts, zero rates, mismatched .mot files, non-regular files
(FIFO, folder), oversize sparse files and corrupt sidecars (NaN joints, zero quaternions, zip bombs).
Each case runs ``sts-studio human FILE --json`` (``retarget`` for every 8th reader case) or
``sts-studio simulate SESSION.json --json`` in a subprocess with a 30 s timeout and a 2 GB address
space cap. Outcomes:

- ``refused``: exit 2, no traceback, and the last stderr line is the CLI's one-line error;
- ``ok``: exit 0 with a JSON object on the last stdout line;
- ``crash``: a traceback, exit 1, an exit 2 without a clean error line, or exit 0 without JSON;
- ``signal``: killed by a signal (e.g. a segfault);
- ``hang``: still running at the timeout (then killed).

``--family websocket`` fuzzes a running studio through its websocket instead (forged origins and
tokens, hostile values for every GUI handle, concurrent Save/Load/Cancel): see ``fuzz_ws.py``.

With ``--json`` the last stdout line is one object: counts per family (reader, session), max RSS
and max time, and the failing cases with their stderr tails.
"""
from __future__ import annotations

import argparse
import io
import json
import os
import resource
import shutil
import struct
import subprocess
import sys
import tempfile
import threading
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TIMEOUT_S = 30.0
MEMORY_CAP_BYTES = 2 * 1024 ** 3
CLIPS = (ROOT / "assets/clips/sts_natural.c3d", ROOT / "assets/clips/sts_elderly.c3d")
SESSION = ROOT / "sessions/example_natural.json"
SPARSE_BYTES = 2 * 1024 ** 3
# World (Z up) to OpenSim file axes (Y up).
TO_YUP = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
STATUSES = ("refused", "ok", "crash", "signal", "hang")
FAILING = ("crash", "signal", "hang")
NASTY_FLOATS = (float("nan"), float("inf"), float("-inf"), 3e38, -3e38, 0.0, -1.0, 1e30, 1e-30)
NASTY_INTS = (0, 1, -1, 2, 255, 256, 32767, -32768, 65535, 40000, 12345)
NASTY_CELLS = ("nan", "NaN", "inf", "-inf", "1e308", "-1e308", "3e38", "-3e38", "", "abc", "1e999", "0x10")


@dataclass
class Case:
    name: str
    family: str  # "reader" or "session"
    kind: str  # c3d, trc, mot, session
    argv: list[str]
    cwd: str


@dataclass
class Outcome:
    name: str
    family: str
    kind: str
    command: str
    status: str
    rc: int | None
    seconds: float
    max_rss_mb: float
    stderr_tail: str = ""


# ---------------------------------------------------------------- base material


@dataclass
class Base:
    """Valid files every mutation starts from."""

    c3d: list[bytes]
    trc: bytes
    mot_columns: dict[str, np.ndarray]
    mot_time: np.ndarray
    labels: list[str]
    required_columns: list[int]
    session_json: dict
    sidecar: dict[str, np.ndarray]


def build_base(work: Path) -> Base:
    from solvers.human.loading import load_clip
    from solvers.human.markerset import known_marker_sets
    from solvers.human.readers.trc import grf_columns, write_trc

    clip = load_clip(CLIPS[0])
    trc = write_trc(work / "base.trc", clip.labels, clip.markers @ TO_YUP.T, clip.rate_hz).read_bytes()
    plates = [clip.plate("chair"), clip.plate("feet")]
    cols = grf_columns(plates, ["1_ground_", "ground_"], TO_YUP)
    required = known_marker_sets()[clip.marker_set].required
    with np.load(SESSION.with_suffix(".npz"), allow_pickle=False) as z:
        sidecar = {k: z[k] for k in z.files}
    return Base(c3d=[p.read_bytes() for p in CLIPS], trc=trc, mot_columns=cols, mot_time=plates[0].time_s,
                labels=list(clip.labels), required_columns=[clip.landmarks[r] for r in required],
                session_json=json.loads(SESSION.read_text()), sidecar=sidecar)


# ---------------------------------------------------------------- C3D layout helpers


def c3d_parameters(data: bytes) -> dict[str, tuple[int, int, tuple[int, ...]]]:
    """'GROUP:NAME' -> (type, data offset, dims) of an Intel C3D's parameters."""
    pos = (data[0] - 1) * 512 + 4
    groups: dict[int, str] = {}
    found: list[tuple[int, str, int, int, tuple[int, ...]]] = []
    while pos + 2 <= len(data):
        nchars, gid = struct.unpack("bb", data[pos:pos + 2])
        if nchars == 0:
            break
        n = abs(nchars)
        label = data[pos + 2:pos + 2 + n].decode("latin-1")
        off = struct.unpack("<H", data[pos + 2 + n:pos + 4 + n])[0]
        if gid < 0:
            groups[-gid] = label
        else:
            body = pos + 4 + n
            ptype, ndims = struct.unpack("bB", data[body:body + 2])
            dims = tuple(data[body + 2:body + 2 + ndims])
            found.append((gid, label, ptype, body + 2 + ndims, dims))
        if off == 0:
            break
        pos = pos + 2 + n + off
    return {f"{groups.get(g, '?')}:{lab}": (t, o, d) for g, lab, t, o, d in found}


def _patch(data: bytes, offset: int, fmt: str, value) -> bytes:
    b = bytearray(data)
    b[offset:offset + struct.calcsize(fmt)] = struct.pack(fmt, value)
    return bytes(b)


def _pack_param(data: bytes, ptype: int, offset: int, value: float) -> bytes:
    if ptype == 4:
        return _patch(data, offset, "<f", float(value))
    if ptype == 2:
        v = int(value) if np.isfinite(value) else 32767
        return _patch(data, offset, "<h", max(-32768, min(32767, v)))
    if ptype == 1:
        v = int(value) if np.isfinite(value) else 255
        return _patch(data, offset, "<B", v % 256)
    return _patch(data, offset, "<B", 0)


def _data_layout(data: bytes) -> tuple[int, int, int, int]:
    """(data offset, frame bytes, points, analog per frame) of an Intel float C3D."""
    words = struct.unpack("<10H", data[2:22])
    n_points, analog, first, last, data_start = words[0], words[1], words[2], words[3], words[7]
    return (data_start - 1) * 512, 4 * (4 * n_points + analog), n_points, analog


# ---------------------------------------------------------------- generators

Gen = Callable[[np.random.Generator, Base, Path], tuple[str, str, list[str]]]
# A generator writes its files into the case folder and returns (kind, label, CLI args after the command).


def _write(folder: Path, name: str, blob: bytes) -> str:
    p = folder / name
    p.write_bytes(blob)
    return str(p)


def _pick(rng: np.random.Generator, seq):
    return seq[int(rng.integers(len(seq)))]


def gen_c3d_truncate(rng, base, folder):
    data = _pick(rng, base.c3d)
    cut = int(rng.integers(0, len(data))) if rng.random() < 0.7 else int(rng.integers(0, 4096))
    return "c3d", f"truncate at {cut}", [_write(folder, "cut.c3d", data[:cut])]


def gen_c3d_byteflip(rng, base, folder):
    data = bytearray(_pick(rng, base.c3d))
    region = _pick(rng, ("header", "parameters", "data", "anywhere"))
    start, _, _, _ = _data_layout(bytes(data))
    lo, hi = {"header": (0, 512), "parameters": (512, start), "data": (start, len(data)),
              "anywhere": (0, len(data))}[region]
    k = int(_pick(rng, (1, 4, 16, 64)))
    for i in rng.integers(lo, hi, k):
        data[int(i)] = int(rng.integers(0, 256))
    return "c3d", f"{k} random bytes in the {region}", [_write(folder, "flip.c3d", bytes(data))]


def gen_c3d_header(rng, base, folder):
    data = _pick(rng, base.c3d)
    word = int(_pick(rng, (0, 2, 3, 4, 5, 9, 10)))
    if word == 0:
        byte = int(_pick(rng, (0, 1)))
        value = int(_pick(rng, (0, 1, 2, 255, 0x51)))
        return "c3d", f"header byte {byte} = {value}", [_write(folder, "hdr.c3d", _patch(data, byte, "<B", value))]
    value = int(_pick(rng, NASTY_INTS)) % 65536
    return "c3d", f"header word {word} = {value}", [
        _write(folder, "hdr.c3d", _patch(data, 2 * (word - 1), "<H", value))]


def gen_c3d_param(rng, base, folder):
    data = _pick(rng, base.c3d)
    params = c3d_parameters(data)
    key = _pick(rng, ("POINT:USED", "POINT:FRAMES", "POINT:RATE", "POINT:SCALE", "POINT:DATA_START",
                      "ANALOG:USED", "ANALOG:RATE", "ANALOG:SCALE", "ANALOG:GEN_SCALE", "ANALOG:OFFSET",
                      "FORCE_PLATFORM:USED", "FORCE_PLATFORM:CHANNEL", "FORCE_PLATFORM:TYPE",
                      "FORCE_PLATFORM:CORNERS", "FORCE_PLATFORM:ORIGIN"))
    ptype, offset, dims = params[key]
    n_values = int(np.prod(dims)) if dims else 1
    k = int(rng.integers(0, max(1, n_values)))
    value = float(_pick(rng, NASTY_FLOATS if ptype == 4 else NASTY_INTS))
    patched = _pack_param(data, ptype, offset + k * abs(ptype), value)
    return "c3d", f"{key}[{k}] = {value:g}", [_write(folder, "param.c3d", patched)]


def gen_c3d_dims(rng, base, folder):
    data = _pick(rng, base.c3d)
    params = c3d_parameters(data)
    key = _pick(rng, sorted(params))
    _, offset, dims = params[key]
    if not dims:
        return "c3d", f"{key} is scalar (unchanged)", [_write(folder, "dims.c3d", data)]
    k = int(rng.integers(len(dims)))
    value = int(_pick(rng, (0, 255, 128)))
    return "c3d", f"{key} dim {k} = {value}", [
        _write(folder, "dims.c3d", _patch(data, offset - len(dims) + k, "<B", value))]


def gen_c3d_values(rng, base, folder):
    data = bytearray(_pick(rng, base.c3d))
    start, frame_bytes, n_points, analog = _data_layout(bytes(data))
    n_frames = (len(data) - start) // frame_bytes
    value = float(_pick(rng, (float("nan"), float("inf"), -float("inf"), 3e38, -3e38, 1e30)))
    pattern = _pick(rng, ("marker", "frames", "samples", "analog"))
    raw = struct.pack("<f", value)

    def put(frame: int, word: int) -> None:
        o = start + frame * frame_bytes + 4 * word
        data[o:o + 4] = raw

    if pattern == "marker":
        j = int(_pick(rng, base.required_columns)) if rng.random() < 0.5 else int(rng.integers(n_points))
        for f in range(n_frames):
            for c in range(3):
                put(f, 4 * j + c)
    elif pattern == "frames":
        f0 = int(rng.integers(n_frames))
        for f in range(f0, min(n_frames, f0 + int(rng.integers(1, 40)))):
            for w in range(4 * n_points):
                if w % 4 != 3:
                    put(f, w)
    elif pattern == "samples":
        for _ in range(int(rng.integers(1, 200))):
            put(int(rng.integers(n_frames)), int(rng.integers(4 * n_points)))
    else:
        for _ in range(int(rng.integers(1, 2000))):
            put(int(rng.integers(n_frames)), 4 * n_points + int(rng.integers(analog)))
    return "c3d", f"{pattern} = {value:g}", [_write(folder, "values.c3d", bytes(data))]


def gen_c3d_random(rng, base, folder):
    size = int(_pick(rng, (1, 100, 511, 512, 1024, 5000, 100_000)))
    blob = rng.integers(0, 256, size, dtype=np.uint8).tobytes()
    if rng.random() < 0.5 and size >= 2:
        blob = bytes([2, 0x50]) + blob[2:]
    return "c3d", f"{size} random bytes", [_write(folder, "random.c3d", blob)]


def gen_c3d_with_mot(rng, base, folder):
    from solvers.human.readers.trc import write_mot

    mot = write_mot(folder / "grf.mot", base.mot_time, base.mot_columns)
    return "c3d", "--mot with a C3D", [_write(folder, "clip.c3d", base.c3d[0]), "--mot", str(mot)]


def _trc_lines(base: Base) -> list[str]:
    return base.trc.decode().splitlines()


def _write_lines(folder: Path, name: str, lines: list[str]) -> str:
    return _write(folder, name, ("\n".join(lines) + "\n").encode())


def gen_trc_truncate(rng, base, folder):
    if rng.random() < 0.5:
        cut = int(rng.integers(0, len(base.trc)))
        return "trc", f"truncate at byte {cut}", [_write(folder, "cut.trc", base.trc[:cut])]
    lines = _trc_lines(base)
    keep = int(rng.integers(0, len(lines)))
    return "trc", f"truncate after line {keep}", [_write_lines(folder, "cut.trc", lines[:keep])]


def gen_trc_header(rng, base, folder):
    lines = _trc_lines(base)
    cells = lines[2].split("\t")
    field_name = _pick(rng, ("DataRate", "NumFrames", "NumMarkers", "Units"))
    k = {"DataRate": 0, "NumFrames": 2, "NumMarkers": 3, "Units": 4}[field_name]
    options = {
        "DataRate": ("0", "nan", "inf", "-100", "1e-300", "1e300", "abc", "", "0.0001"),
        "NumFrames": ("0", "1", "299", "301", "2000000000", "-5", "x", "1e400"),
        "NumMarkers": ("0", "-1", "38", "40", "1000000000", "x", "3.5"),
        "Units": ("", "furlong", "m", "MM", "cm"),
    }[field_name]
    value = _pick(rng, options)
    cells[k] = value
    if field_name == "DataRate":
        cells[1] = value
    lines[2] = "\t".join(cells)
    return "trc", f"{field_name} = {value!r}", [_write_lines(folder, "hdr.trc", lines)]


def gen_trc_cells(rng, base, folder):
    lines = _trc_lines(base)
    rows = list(range(6, len(lines)))
    value = _pick(rng, NASTY_CELLS)
    pattern = _pick(rng, ("cells", "rows", "required marker", "any marker", "time"))
    grid = [lines[r].split("\t") for r in rows]
    if pattern == "cells":
        for _ in range(int(rng.integers(1, 300))):
            g = grid[int(rng.integers(len(grid)))]
            g[int(rng.integers(2, len(g)))] = value
    elif pattern == "rows":
        r0 = int(rng.integers(len(grid)))
        for g in grid[r0:r0 + int(rng.integers(1, 60))]:
            g[2:] = [value] * (len(g) - 2)
    elif pattern in ("required marker", "any marker"):
        j = (int(_pick(rng, base.required_columns)) if pattern == "required marker"
             else int(rng.integers(len(base.labels))))
        for g in grid:
            g[2 + 3 * j:5 + 3 * j] = [value] * 3
    else:
        for g in grid:
            g[1] = value
    for r, g in zip(rows, grid):
        lines[r] = "\t".join(g)
    return "trc", f"{pattern} = {value!r}", [_write_lines(folder, "cells.trc", lines)]


def gen_trc_rows(rng, base, folder):
    lines = _trc_lines(base)
    op = _pick(rng, ("delete", "duplicate", "drop cell", "extra cells", "shuffle", "blank lines", "labels"))
    r = int(rng.integers(6, len(lines)))
    if op == "delete":
        del lines[r:r + int(rng.integers(1, 50))]
    elif op == "duplicate":
        lines[r:r] = [lines[r]] * int(rng.integers(1, 50))
    elif op == "drop cell":
        lines[r] = "\t".join(lines[r].split("\t")[:-int(rng.integers(1, 4))])
    elif op == "extra cells":
        lines[r] = lines[r] + "\t1.0" * int(rng.integers(1, 4))
    elif op == "shuffle":
        body = lines[6:]
        rng.shuffle(body)
        lines[6:] = body
    elif op == "blank lines":
        for _ in range(20):
            lines.insert(int(rng.integers(5, len(lines))), "")
    else:
        labels = lines[3].split("\t")
        k = int(rng.integers(2, len(labels)))
        labels[k] = _pick(rng, ("", "LASI", "???", "X" * 10_000))
        lines[3] = "\t".join(labels)
    return "trc", op, [_write_lines(folder, "rows.trc", lines)]


def gen_trc_byteflip(rng, base, folder):
    data = bytearray(base.trc)
    k = int(_pick(rng, (1, 8, 64, 512)))
    hi = len(data) if rng.random() < 0.7 else min(len(data), 600)
    for i in rng.integers(0, hi, k):
        data[int(i)] = int(rng.integers(0, 256))
    return "trc", f"{k} random bytes", [_write(folder, "flip.trc", bytes(data))]


def _mot_case(folder: Path, base: Base, time_s: np.ndarray, cols: dict[str, np.ndarray], label: str,
              **kw) -> tuple[str, str, list[str]]:
    from solvers.human.readers.trc import write_mot

    trc = _write(folder, "clip.trc", base.trc)
    mot = write_mot(folder / "grf.mot", time_s, cols, **kw)
    return "mot", label, [trc, "--mot", str(mot)]


def gen_mot(rng, base, folder):
    t = base.mot_time.copy()
    cols = {k: v.copy() for k, v in base.mot_columns.items()}
    n = len(t)
    op = _pick(rng, ("short", "single row", "constant time", "reversed time", "uneven time", "late start",
                     "nan forces", "inf forces", "huge forces", "nan cop", "no time", "ik coordinates",
                     "pelvis force", "opensim sides", "missing cop", "no forces"))
    if op == "short":
        k = int(rng.integers(2, n))
        return _mot_case(folder, base, t[:k], {c: v[:k] for c, v in cols.items()}, f"short ({k} rows)")
    if op == "single row":
        return _mot_case(folder, base, t[:1], {c: v[:1] for c, v in cols.items()}, op)
    if op == "constant time":
        return _mot_case(folder, base, np.full(n, float(rng.random())), cols, op)
    if op == "reversed time":
        return _mot_case(folder, base, t[::-1].copy(), cols, op)
    if op == "uneven time":
        return _mot_case(folder, base, np.sort(rng.uniform(0, t[-1], n)), cols, op)
    if op == "late start":
        return _mot_case(folder, base, t + float(_pick(rng, (0.5, 5.0, -5.0, 1e9))), cols, op)
    if op in ("nan forces", "inf forces", "huge forces", "nan cop"):
        value = {"nan forces": np.nan, "inf forces": np.inf, "huge forces": 1e300, "nan cop": np.nan}[op]
        keys = [c for c in cols if ("_p" in c) == (op == "nan cop") and "force" in c]
        c = _pick(rng, keys)
        i0 = int(rng.integers(n))
        cols[c][i0:i0 + int(rng.integers(1, n))] = value
        return _mot_case(folder, base, t, cols, f"{op} in {c}")
    if op == "no time":
        from solvers.human.readers.trc import write_mot

        trc = _write(folder, "clip.trc", base.trc)
        first = next(iter(cols))
        rest = {c: v for c, v in cols.items() if c != first}
        mot = write_mot(folder / "grf.mot", cols[first], rest)
        text = mot.read_text().replace("time\t", "tiem\t", 1)
        mot.write_text(text)
        return "mot", op, [trc, "--mot", str(mot)]
    if op == "ik coordinates":
        ik = {c: rng.normal(0, 10, n) for c in ("pelvis_tilt", "pelvis_tx", "hip_flexion_r", "knee_angle_r")}
        return _mot_case(folder, base, t, ik, op, in_degrees=True, title="Coordinates")
    if op == "pelvis force":
        extra = {c.replace("1_ground_", "pelvis_"): v for c, v in cols.items() if c.startswith("1_ground_")}
        return _mot_case(folder, base, t, cols | extra, op)
    if op == "opensim sides":
        renamed = {c.replace("1_ground_", "L_ground_").replace("ground_force", "ground_force")
                   if c.startswith("1_") else "R_" + c: v for c, v in cols.items()}
        return _mot_case(folder, base, t, renamed, op)
    if op == "missing cop":
        return _mot_case(folder, base, t, {c: v for c, v in cols.items() if "_p" not in c}, op)
    return _mot_case(folder, base, t, {f"col{i}": v for i, v in enumerate(cols.values())}, op)


def gen_mot_text(rng, base, folder):
    from solvers.human.readers.trc import write_mot

    trc = _write(folder, "clip.trc", base.trc)
    mot = write_mot(folder / "grf.mot", base.mot_time, base.mot_columns)
    text = mot.read_bytes()
    op = _pick(rng, ("endheader last", "truncate", "byte flips", "ragged row", "header only"))
    if op == "endheader last":
        text = text[: text.index(b"endheader") + len(b"endheader")] + b"\n"
    elif op == "header only":
        text = text[: text.index(b"endheader") + len(b"endheader\n")] + text.splitlines(True)[6]
    elif op == "truncate":
        text = text[: int(rng.integers(0, len(text)))]
    elif op == "byte flips":
        b = bytearray(text)
        for i in rng.integers(0, len(b), int(_pick(rng, (1, 16, 256)))):
            b[int(i)] = int(rng.integers(0, 256))
        text = bytes(b)
    else:
        lines = text.splitlines(True)
        k = int(rng.integers(7, len(lines)))
        lines[k] = b"\t".join(lines[k].split(b"\t")[:-2]) + b"\n"
        text = b"".join(lines)
    mot.write_bytes(text)
    return "mot", op, [trc, "--mot", str(mot)]


# ---------------------------------------------------------------- special files (always run once)


def _special_cases(base: Base, work: Path) -> list[tuple[str, str, str, list[str]]]:
    """(name, kind, label, args) of the non-regular and oversize inputs."""
    from solvers.human.readers.trc import write_mot

    out = []
    d = work / "special"
    d.mkdir()
    for ext in ("c3d", "trc"):
        fifo = d / f"pipe.{ext}"
        os.mkfifo(fifo)
        out.append((f"fifo_{ext}", ext, "FIFO", [str(fifo)]))
        folder = d / f"folder.{ext}"
        folder.mkdir()
        out.append((f"folder_{ext}", ext, "directory", [str(folder)]))
        sparse = d / f"sparse.{ext}"
        with open(sparse, "wb") as fh:
            if ext == "c3d":
                fh.write(base.c3d[0][:2048])
            else:
                fh.write(base.trc[:4096])
            fh.truncate(SPARSE_BYTES)
        out.append((f"sparse_{ext}", ext, "2 GB sparse file", [str(sparse)]))
        empty = d / f"empty.{ext}"
        empty.write_bytes(b"")
        out.append((f"empty_{ext}", ext, "empty file", [str(empty)]))
    trc = d / "clip.trc"
    trc.write_bytes(base.trc)
    mot_fifo = d / "pipe.mot"
    os.mkfifo(mot_fifo)
    out.append(("mot_fifo", "mot", "--mot FIFO", [str(trc), "--mot", str(mot_fifo)]))
    out.append(("mot_folder", "mot", "--mot folder", [str(trc), "--mot", str(d)]))
    sparse_mot = d / "sparse.mot"
    sparse_mot.write_bytes(write_mot(d / "tmp.mot", base.mot_time, base.mot_columns).read_bytes()[:4096])
    with open(sparse_mot, "ab") as fh:
        fh.truncate(SPARSE_BYTES)
    out.append(("mot_sparse", "mot", "--mot 2 GB sparse", [str(trc), "--mot", str(sparse_mot)]))
    out.append(("mot_missing", "mot", "--mot missing", [str(trc), "--mot", str(d / "nope.mot")]))
    return out


# ---------------------------------------------------------------- sessions


def _zip_bomb_entry(zf: zipfile.ZipFile, name: str, shape: tuple[int, ...]) -> None:
    """A float64 .npy of zeros written in chunks (the fuzzer never holds it in memory)."""
    from numpy.lib import format as npy_format

    header = io.BytesIO()
    npy_format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": shape})
    total = int(np.prod(shape)) * 8
    chunk = bytes(1 << 20)
    with zf.open(name, "w", force_zip64=True) as fh:
        fh.write(header.getvalue())
        left = total
        while left > 0:
            fh.write(chunk[: min(left, len(chunk))])
            left -= len(chunk)


def _save_sidecar(path: Path, arrays: dict[str, np.ndarray]) -> None:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for k, v in arrays.items():
            buf = io.BytesIO()
            np.save(buf, v, allow_pickle=False)
            zf.writestr(k + ".npy", buf.getvalue())


def gen_session(rng, base, folder):
    doc = json.loads(json.dumps(base.session_json))
    arrays = {k: v.copy() for k, v in base.sidecar.items()}
    js = folder / "session.json"
    npz = folder / "session.npz"
    doc["name"] = "session"
    op = _pick(rng, ("nan joints", "inf joints", "huge joints", "zero quaternion", "nan quaternion",
                     "nan base", "drop array", "wrong shape", "string array", "truncate sidecar",
                     "random sidecar", "missing sidecar", "zip bomb", "sitting frame", "unknown link",
                     "other clip", "missing clip", "bad json", "truncate json", "json types", "nan in json"))
    label = op
    keys_q = [k for k in arrays if k.endswith("quat_wxyz")]
    keys_j = [k for k in arrays if k.endswith("joints_rad")]
    if op in ("nan joints", "inf joints", "huge joints"):
        k = _pick(rng, keys_j)
        a = arrays[k]
        value = {"nan joints": np.nan, "inf joints": np.inf, "huge joints": 1e300}[op]
        r0 = int(rng.integers(len(a)))
        a[r0:r0 + int(rng.integers(1, len(a) + 1)), int(rng.integers(a.shape[1]))] = value
        label = f"{op} in {k}"
    elif op in ("zero quaternion", "nan quaternion"):
        k = _pick(rng, keys_q)
        r0 = int(rng.integers(len(arrays[k])))
        arrays[k][r0:r0 + int(rng.integers(1, 50))] = 0.0 if op == "zero quaternion" else np.nan
        label = f"{op} in {k}"
    elif op == "nan base":
        k = _pick(rng, [k for k in arrays if k.endswith("base_pos_m")])
        arrays[k][int(rng.integers(len(arrays[k])))] = np.nan
        label = f"{op} in {k}"
    elif op == "drop array":
        k = _pick(rng, sorted(arrays))
        del arrays[k]
        label = f"drop {k}"
    elif op == "wrong shape":
        k = _pick(rng, sorted(arrays))
        arrays[k] = np.zeros((3, 7))
        label = f"{k} shape (3, 7)"
    elif op == "string array":
        k = _pick(rng, sorted(arrays))
        arrays[k] = np.array(["x"] * 5)
        label = f"{k} as strings"
    js.write_text(json.dumps(doc, indent=1))
    _save_sidecar(npz, arrays)
    if op == "truncate sidecar":
        blob = npz.read_bytes()
        npz.write_bytes(blob[: int(rng.integers(0, len(blob)))])
    elif op == "random sidecar":
        npz.write_bytes(rng.integers(0, 256, int(rng.integers(1, 100_000)), dtype=np.uint8).tobytes())
    elif op == "missing sidecar":
        npz.unlink()
    elif op == "zip bomb":
        k = _pick(rng, keys_j)
        rest = {n: v for n, v in arrays.items() if n != k}
        with zipfile.ZipFile(npz, "w", zipfile.ZIP_DEFLATED) as zf:
            for n, v in rest.items():
                buf = io.BytesIO()
                np.save(buf, v, allow_pickle=False)
                zf.writestr(n + ".npy", buf.getvalue())
            _zip_bomb_entry(zf, k + ".npy", (int(_pick(rng, (2_000_000, 20_000_000))), 31))
        label = f"zip bomb in {k}"
    elif op in ("sitting frame", "unknown link", "other clip", "missing clip", "json types", "nan in json"):
        if op == "sitting frame":
            doc["alignment"]["sitting_frame"] = int(_pick(rng, (-1, 300, 10**9)))
            doc["alignment_settings"]["sitting_frame"] = doc["alignment"]["sitting_frame"]
        elif op == "unknown link":
            marker = _pick(rng, sorted(doc["alignment"]["marker_links"]))
            doc["alignment"]["marker_links"][marker] = "no_such_link"
        elif op == "other clip":
            doc["clip"]["path"] = "assets/clips/sts_elderly.c3d"
        elif op == "missing clip":
            doc["clip"]["path"] = str(folder / "gone.c3d")
        elif op == "json types":
            section = _pick(rng, sorted(k for k, v in doc.items() if isinstance(v, dict)))
            key = _pick(rng, sorted(doc[section]))
            doc[section][key] = _pick(rng, ([1, 2], "x", None, -1e308, {"a": 1}))
            label = f"{section}.{key} = {doc[section][key]!r}"
        else:
            doc["alignment"]["scale"] = float("nan")
        js.write_text(json.dumps(doc, indent=1))
    elif op == "bad json":
        b = bytearray(js.read_bytes())
        for i in rng.integers(0, len(b), int(_pick(rng, (1, 8, 64)))):
            b[int(i)] = int(rng.integers(32, 127))
        js.write_bytes(bytes(b))
    elif op == "truncate json":
        blob = js.read_bytes()
        js.write_bytes(blob[: int(rng.integers(0, len(blob)))])
    return "session", label, [str(js)]


READER_GENERATORS: dict[str, Gen] = {
    "c3d_truncate": gen_c3d_truncate, "c3d_byteflip": gen_c3d_byteflip, "c3d_header": gen_c3d_header,
    "c3d_param": gen_c3d_param, "c3d_dims": gen_c3d_dims, "c3d_values": gen_c3d_values,
    "c3d_random": gen_c3d_random, "c3d_with_mot": gen_c3d_with_mot,
    "trc_truncate": gen_trc_truncate, "trc_header": gen_trc_header, "trc_cells": gen_trc_cells,
    "trc_rows": gen_trc_rows, "trc_byteflip": gen_trc_byteflip,
    "mot": gen_mot, "mot_text": gen_mot_text,
}
SESSION_GENERATORS: dict[str, Gen] = {"session": gen_session}
# Share of the cases given to sessions when both families run.
SESSION_SHARE = 0.2
RETARGET_EVERY = 8


def generate_cases(n: int, seed: int, work: Path, families: tuple[str, ...] = ("reader", "session"),
                   specials: bool = True) -> list[Case]:
    """The special inputs (once each, reader family) plus n random mutations, reproducible from seed."""
    rng = np.random.default_rng(seed)
    base = build_base(work)
    cases: list[Case] = []
    if specials and "reader" in families:
        for name, kind, label, args in _special_cases(base, work):
            folder = work / f"x_{name}"
            folder.mkdir()
            cases.append(Case(f"special/{name}: {label}", "reader", kind, ["human", *args, "--json"], str(folder)))
    n_session = 0 if "session" not in families else n if "reader" not in families else int(round(SESSION_SHARE * n))
    n_reader = n - n_session
    reader_names = sorted(READER_GENERATORS)
    for i in range(n_reader):
        gname = reader_names[i % len(reader_names)]
        folder = work / f"r{i:04d}"
        folder.mkdir()
        kind, label, args = READER_GENERATORS[gname](rng, base, folder)
        command = "retarget" if i % RETARGET_EVERY == RETARGET_EVERY - 1 else "human"
        cases.append(Case(f"{gname}#{i}: {label}", "reader", kind, [command, *args, "--json"], str(folder)))
    for i in range(n_session):
        folder = work / f"s{i:04d}"
        folder.mkdir()
        kind, label, args = gen_session(rng, base, folder)
        cases.append(Case(f"session#{i}: {label}", "session", kind, ["simulate", *args, "--json"], str(folder)))
    return cases


# ---------------------------------------------------------------- running


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP_BYTES, MEMORY_CAP_BYTES))


# The CLI, run so that it reports its own peak memory. wait4's ru_maxrss would not do: with a
# preexec_fn the case is forked from this process, and Linux keeps the fork's resident size (the
# harness's, over 1 GB inside a long pytest run) as the child's maximum even after exec. VmHWM
# belongs to the address space, which exec replaces.
_CLI_WITH_PEAK = """
import atexit, os, sys
def _peak():
    try:
        with open('/proc/self/status') as f:
            kb = next(line.split()[1] for line in f if line.startswith('VmHWM:'))
        with open(os.environ['STS_FUZZ_PEAK_FILE'], 'w') as out:
            out.write(kb)
    except (OSError, StopIteration, KeyError):
        pass
atexit.register(_peak)
from studio.cli import main
sys.argv[0] = 'sts-studio'
sys.exit(main())
"""


def _cli() -> list[str]:
    return [sys.executable, "-c", _CLI_WITH_PEAK]


def _peak_rss_mb(peak_file: Path, usage_kb: int) -> float:
    """The case's own peak (VmHWM, written at exit), or wait4's figure if it died before."""
    try:
        return int(peak_file.read_text().strip()) / 1024.0
    except (OSError, ValueError):
        return usage_kb / 1024.0


def classify(command: str, rc: int | None, stdout: str, stderr: str, timed_out: bool) -> str:
    if timed_out:
        return "hang"
    if rc is None or rc < 0:
        return "signal"
    if "Traceback (most recent call last)" in stderr:
        return "crash"
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    if rc == 2:
        return "refused" if lines and lines[-1].startswith(f"sts-studio {command}: error: ") else "crash"
    if rc == 0:
        out = [ln for ln in stdout.splitlines() if ln.strip()]
        try:
            return "ok" if out and isinstance(json.loads(out[-1]), dict) else "crash"
        except ValueError:
            return "crash"
    return "crash"


def run_case(case: Case, timeout_s: float = TIMEOUT_S) -> Outcome:
    folder = Path(case.cwd)
    out_path, err_path = folder / "_stdout.txt", folder / "_stderr.txt"
    peak_file = folder / "_peak_kb.txt"
    peak_file.unlink(missing_ok=True)
    env = dict(os.environ, PYTHONUNBUFFERED="1", MPLBACKEND="Agg", STS_FUZZ_PEAK_FILE=str(peak_file))
    t0 = time.monotonic()
    with open(out_path, "wb") as out, open(err_path, "wb") as err:
        proc = subprocess.Popen(_cli() + case.argv, cwd=folder, stdin=subprocess.DEVNULL, stdout=out,
                                stderr=err, env=env, preexec_fn=_limit_memory, start_new_session=True)
        fired = threading.Event()

        def kill() -> None:
            fired.set()
            try:
                os.killpg(proc.pid, 9)  # the case's own process group (start_new_session)
            except ProcessLookupError:
                pass

        timer = threading.Timer(timeout_s, kill)
        timer.start()
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        finally:
            timer.cancel()
        timed_out = fired.is_set()
    seconds = time.monotonic() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    rc = proc.returncode
    stdout = out_path.read_text(errors="replace")
    stderr = err_path.read_text(errors="replace")
    status_name = classify(case.argv[0], rc, stdout, stderr, timed_out)
    tail = "" if status_name in ("ok", "refused") else "\n".join(stderr.splitlines()[-12:])
    if status_name == "refused":
        tail = stderr.splitlines()[-1]
    return Outcome(name=case.name, family=case.family, kind=case.kind, command=" ".join(case.argv),
                   status=status_name, rc=rc, seconds=round(seconds, 3),
                   max_rss_mb=round(_peak_rss_mb(peak_file, usage.ru_maxrss), 1), stderr_tail=tail[-2000:])


def run_cases(cases: list[Case], jobs: int = 2, timeout_s: float = TIMEOUT_S,
              progress: bool = False) -> list[Outcome]:
    outcomes: list[Outcome] = []
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        for k, o in enumerate(pool.map(lambda c: run_case(c, timeout_s), cases), start=1):
            outcomes.append(o)
            if progress:
                print(f"[{k}/{len(cases)}] {o.status:8s} {o.seconds:6.2f}s {o.max_rss_mb:7.1f}MB  {o.name}",
                      file=sys.stderr, flush=True)
    return outcomes


def summarise(outcomes: list[Outcome]) -> dict:
    def family(items: list[Outcome]) -> dict:
        counts = {s: sum(o.status == s for o in items) for s in STATUSES}
        return {"tried": len(items), **counts,
                "by_kind": {k: sum(o.kind == k for o in items) for k in sorted({o.kind for o in items})},
                "max_rss_mb": max((o.max_rss_mb for o in items), default=0.0),
                "max_time_s": max((o.seconds for o in items), default=0.0)}

    return {
        "reader": family([o for o in outcomes if o.family == "reader"]),
        "session": family([o for o in outcomes if o.family == "session"]),
        "failures": [asdict(o) for o in outcomes if o.status in FAILING],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=100, help="random cases (default: %(default)s), plus the special files")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2, help="cases run in parallel (default: %(default)s)")
    ap.add_argument("--family", choices=("reader", "session", "all", "websocket"), default="all")
    ap.add_argument("--clients", type=int, default=3, help="websocket clients at once (default: %(default)s)")
    ap.add_argument("--timeout", type=float, default=TIMEOUT_S, help="seconds per case (default: %(default)s)")
    ap.add_argument("--keep", action="store_true", help="keep the generated files (their folder is printed)")
    ap.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")
    args = ap.parse_args(argv)
    if args.family == "websocket":
        return websocket_main(args)
    families = ("reader", "session") if args.family == "all" else (args.family,)
    work = Path(tempfile.mkdtemp(prefix="sts_fuzz_"))
    t0 = time.monotonic()
    try:
        cases = generate_cases(args.n, args.seed, work, families)
        outcomes = run_cases(cases, jobs=args.jobs, timeout_s=args.timeout, progress=True)
    finally:
        if args.keep:
            print(f"cases kept in {work}", file=sys.stderr)
        else:
            shutil.rmtree(work, ignore_errors=True)
    summary = {"n": args.n, "seed": args.seed, "timeout_s": args.timeout,
               "memory_cap_gb": MEMORY_CAP_BYTES / 1024 ** 3, "wall_s": round(time.monotonic() - t0, 1),
               **summarise(outcomes)}
    if args.json:
        print(json.dumps(summary))
    else:
        for fam in ("reader", "session"):
            print(f"{fam}: {json.dumps(summary[fam])}")
        for f in summary["failures"]:
            print(f"FAIL {f['status']} {f['name']}\n  {f['command']}\n  " + f["stderr_tail"].replace("\n", "\n  "))
    return 0


def websocket_main(args: argparse.Namespace) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from fuzz_ws import report_dict, run_ws_fuzz

    report = report_dict(run_ws_fuzz(n=args.n, seed=args.seed, clients=args.clients, keep=args.keep))
    if args.json:
        print(json.dumps(report))
    else:
        for key, value in report.items():
            print(f"{key}: {value}")
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
