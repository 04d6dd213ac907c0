"""The C3D file's own layout, read byte by byte before ezc3d allocates anything: the header, the
parameter section's records and the counts they announce, checked against the file's size.

ezc3d trusts the counts: a huge POINT:USED makes it allocate gigabytes or throw a bare C++ error.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solvers.errors import InputError
from solvers.human.clip import check_rate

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


def raw_header_frames(path: Path) -> int | None:
    """Frame count written in the C3D header block (words 4-5), or None if it cannot be trusted."""
    with open(path, "rb") as fh:
        head = fh.read(10)
    if len(head) < 10:
        return None
    for endian in "<>":
        first, last = struct.unpack(endian + "HH", head[6:10])
        if 1 <= first <= last < 65535:
            return last - first + 1
    return None
