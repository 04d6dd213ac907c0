"""Clip readers refuse bad input with one InputError line: file type and size, header counts, rates,
garbage samples, and .mot files that do not fit the TRC (issue 11, items 3-5, 7-9)."""
from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np
import pytest

from solvers.human.readers.c3d import read_c3d
from solvers.human.readers.c3d_writer import write_c3d
from solvers.human.clip import MAX_CLIP_FILE_BYTES, Clip
from solvers.human.loading import load_clip
from solvers.human.demonstrator import NATURAL_CLIP
from solvers.errors import InputError
from solvers.human.segment_model import estimate_human
from solvers.human.readers.trc import grf_columns, read_grf_mot, read_trc, write_mot, write_trc

ROOT = Path(__file__).resolve().parents[1]
# World (Z up) to OpenSim file axes (Y up).
TO_YUP = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])


@pytest.fixture(scope="module")
def natural() -> Clip:
    return load_clip(ROOT / NATURAL_CLIP)


@pytest.fixture(scope="module")
def c3d_bytes() -> bytes:
    return (ROOT / NATURAL_CLIP).read_bytes()


def _trc(tmp_path: Path, clip: Clip, name: str = "demo.trc", markers: np.ndarray | None = None) -> Path:
    with np.errstate(invalid="ignore"):
        xyz = (clip.markers if markers is None else markers) @ TO_YUP.T
    return write_trc(tmp_path / name, clip.labels, xyz, clip.rate_hz)


def _mot(tmp_path: Path, clip: Clip, name: str = "grf.mot", rows: slice = slice(None), time=None) -> Path:
    plates = [clip.plate("chair"), clip.plate("feet")]
    cols = {k: v[rows] for k, v in grf_columns(plates, ["1_ground_", "ground_"], TO_YUP).items()}
    t = plates[0].time_s[rows] if time is None else time
    return write_mot(tmp_path / name, t, cols)


def _refused(match: str, fn, *args, **kw) -> str:
    with pytest.raises(InputError, match=match) as err:
        fn(*args, **kw)
    msg = str(err.value)
    assert "\n" not in msg
    return msg


# ---------------------------------------------------------------- file type and size


def test_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.c3d"
    os.mkfifo(fifo)
    _refused("not a regular file", load_clip, fifo)
    trc_fifo = tmp_path / "pipe.trc"
    os.mkfifo(trc_fifo)
    _refused("not a regular file", load_clip, trc_fifo)


def test_directory_as_clip_or_mot_is_refused(tmp_path, natural):
    folder = tmp_path / "clip.c3d"
    folder.mkdir()
    _refused("is a folder", load_clip, folder)
    _refused("is a folder", load_clip, _trc(tmp_path, natural), mot_path=tmp_path)


def test_oversize_sparse_files_are_refused_by_size(tmp_path):
    for name in ("big.c3d", "big.trc"):
        p = tmp_path / name
        with open(p, "wb") as fh:
            fh.truncate(MAX_CLIP_FILE_BYTES + 1)
        msg = _refused("limit", load_clip, p)
        assert name in msg


def test_empty_file_is_refused(tmp_path):
    p = tmp_path / "empty.trc"
    p.write_bytes(b"")
    _refused("empty", load_clip, p)


def test_mot_with_a_c3d_is_refused(tmp_path, natural):
    _refused("--mot only applies to a TRC", load_clip, ROOT / NATURAL_CLIP, mot_path=_mot(tmp_path, natural))


# ---------------------------------------------------------------- C3D header and parameters


def _param_offset(data: bytes, group: str, name: str) -> int:
    """Byte offset of the first data value of a C3D parameter (Intel files)."""
    start = (data[0] - 1) * 512 + 4
    groups: dict[int, str] = {}
    pos = start
    while True:
        nchars, gid = struct.unpack("bb", data[pos:pos + 2])
        n = abs(nchars)
        label = data[pos + 2:pos + 2 + n].decode()
        off = struct.unpack("<H", data[pos + 2 + n:pos + 4 + n])[0]
        if gid < 0:
            groups[-gid] = label
        elif groups.get(gid) == group and label == name:
            ndims = data[pos + 5 + n]
            return pos + 6 + n + ndims
        pos = pos + 2 + n + off


def _patched(tmp_path: Path, data: bytes, offset: int, fmt: str, value, name: str) -> Path:
    b = bytearray(data)
    b[offset:offset + struct.calcsize(fmt)] = struct.pack(fmt, value)
    p = tmp_path / name
    p.write_bytes(bytes(b))
    return p


def test_point_used_65535_is_refused_before_ezc3d(tmp_path, c3d_bytes):
    p = _patched(tmp_path, c3d_bytes, _param_offset(c3d_bytes, "POINT", "USED"), "<H", 65535, "used.c3d")
    msg = _refused("POINT:USED", load_clip, p)
    assert "used.c3d" in msg


def test_huge_header_point_count_is_refused(tmp_path, c3d_bytes):
    p = _patched(tmp_path, c3d_bytes, 2, "<H", 40000, "points.c3d")
    _refused("points", read_c3d, p)


def test_header_last_frame_65535_is_refused(tmp_path, c3d_bytes):
    p = _patched(tmp_path, c3d_bytes, 8, "<H", 65535, "frames.c3d")
    _refused("65535", read_c3d, p)


@pytest.mark.parametrize("rate", [float("inf"), float("nan"), 0.0, -100.0])
def test_bad_point_rate_is_refused(tmp_path, c3d_bytes, rate):
    p = _patched(tmp_path, c3d_bytes, _param_offset(c3d_bytes, "POINT", "RATE"), "<f", rate, "rate.c3d")
    _refused("POINT:RATE", read_c3d, p)


@pytest.mark.parametrize("channel", [0, -3])
def test_force_platform_channel_out_of_range_is_refused(tmp_path, c3d_bytes, channel):
    p = _patched(tmp_path, c3d_bytes, _param_offset(c3d_bytes, "FORCE_PLATFORM", "CHANNEL"), "<h", channel,
                 "channel.c3d")
    _refused("CHANNEL", read_c3d, p)


def test_parameter_dims_past_its_record_are_refused(tmp_path, c3d_bytes):
    off = _param_offset(c3d_bytes, "POINT", "LABELS")
    # The byte before the data is the last dimension: claim 255 labels where there are 39.
    p = _patched(tmp_path, c3d_bytes, off - 1, "<B", 255, "dims.c3d")
    _refused("more than its record holds", read_c3d, p)


# ---------------------------------------------------------------- markers: garbage and empty


def test_garbage_frames_become_gaps_and_spikes_stay(tmp_path, natural):
    raw = read_c3d(ROOT / NATURAL_CLIP)
    xyz = raw.markers_m.copy()
    xyz[50:53] = 3e38
    xyz[60, :, 0] = -3e38
    xyz[70, 0] += 0.3  # a realistic 30 cm spike stays a sample
    p = write_c3d(tmp_path / "garbage.c3d", raw.labels, xyz, raw.rate_hz)
    got = read_c3d(p)
    assert not got.valid[50:53].any() and not got.valid[60].any()
    assert got.valid[70, 0]
    np.testing.assert_allclose(got.markers_m[70, 0], xyz[70, 0], atol=1e-6)
    clip = load_clip(p)
    assert np.all(np.isfinite(clip.markers[50:61]))  # short gaps filled
    est = estimate_human(clip, mass_kg=68.0, scale=False)
    assert np.all(np.isfinite(est.com_m))


@pytest.mark.parametrize("value_mm", [np.nan, np.inf, -np.inf, 1e308])
def test_required_marker_empty_in_every_frame_names_the_marker(tmp_path, natural, value_mm):
    j = natural.landmarks["asis_l"]
    xyz = natural.markers @ TO_YUP.T
    xyz[:, j] = value_mm / 1000.0
    p = write_trc(tmp_path / "bad.trc", natural.labels, xyz, natural.rate_hz)
    msg = _refused("LASI", load_clip, p)
    assert "asis_l" in msg


def test_empty_trc_column_names_the_marker(tmp_path, natural):
    j = natural.landmarks["knee_lat_r"]
    xyz = natural.markers.copy()
    xyz[:, j] = np.nan  # written as empty cells
    _refused(natural.labels[j], load_clip, _trc(tmp_path, natural, markers=xyz))


def test_human_model_names_a_marker_left_without_samples(natural):
    clip = Clip(markers=natural.markers.copy(), labels=list(natural.labels), valid=natural.valid.copy(),
                rate_hz=natural.rate_hz, plates=natural.plates, events=dict(natural.events),
                source="synthetic.c3d", landmarks=dict(natural.landmarks), marker_set=natural.marker_set)
    clip.markers[:, clip.landmarks["c7"]] = np.inf
    _refused("C7", estimate_human, clip)


def test_optional_marker_without_samples_is_ignored(tmp_path, natural):
    j = natural.landmarks["finger_l"]
    xyz = natural.markers.copy()
    xyz[:, j] = np.nan
    clip = load_clip(_trc(tmp_path, natural, markers=xyz))
    assert "finger_l" not in clip.landmarks
    assert np.all(np.isfinite(estimate_human(clip, mass_kg=68.0, scale=False).com_m))


# ---------------------------------------------------------------- TRC header


def _edit_line(p: Path, k: int, text: str) -> Path:
    lines = p.read_text().splitlines()
    lines[k] = text
    p.write_text("\n".join(lines) + "\n")
    return p


@pytest.mark.parametrize("rate", ["0", "nan", "inf", "-100", "fast"])
def test_bad_trc_data_rate_is_refused(tmp_path, natural, rate):
    p = _trc(tmp_path, natural)
    cells = p.read_text().splitlines()[2].split("\t")
    cells[0] = cells[1] = rate
    _edit_line(p, 2, "\t".join(cells))
    _refused("DataRate", read_trc, p)


def test_trc_cut_on_a_row_boundary_is_refused(tmp_path, natural):
    p = _trc(tmp_path, natural)
    lines = p.read_text().splitlines()
    p.write_text("\n".join(lines[:-40]) + "\n")
    _refused("NumFrames=300", read_trc, p)


def test_trc_with_more_rows_than_numframes_warns(tmp_path, natural, caplog):
    p = _trc(tmp_path, natural)
    cells = p.read_text().splitlines()[2].split("\t")
    cells[2] = "250"
    _edit_line(p, 2, "\t".join(cells))
    assert read_trc(p).markers_m.shape[0] == 300
    assert "NumFrames=250" in caplog.text


def test_trc_huge_numframes_is_refused_quickly(tmp_path, natural):
    p = _trc(tmp_path, natural)
    cells = p.read_text().splitlines()[2].split("\t")
    cells[2] = "2000000000"
    cells[3] = "-5"
    _edit_line(p, 2, "\t".join(cells))
    _refused("NumMarkers", read_trc, p)


# ---------------------------------------------------------------- .mot that does not fit


def test_mot_shorter_than_the_trc_is_refused(tmp_path, natural):
    msg = _refused("must cover the markers", load_clip, _trc(tmp_path, natural),
                   mot_path=_mot(tmp_path, natural, rows=slice(0, 1500)))
    assert "grf.mot" in msg


def test_mot_with_one_row_is_refused(tmp_path, natural):
    _refused("at least 2", read_grf_mot, _mot(tmp_path, natural, rows=slice(0, 1)))


def test_mot_with_constant_time_is_refused(tmp_path, natural):
    n = natural.plate("feet").n_samples
    _refused("strictly increasing", read_grf_mot, _mot(tmp_path, natural, time=np.zeros(n)))


def test_mot_ending_at_endheader_is_refused(tmp_path):
    p = tmp_path / "cut.mot"
    p.write_text("cut.mot\nversion=1\nnRows=0\nnColumns=0\nendheader\n")
    _refused("ends after 'endheader'", read_grf_mot, p)


def test_mot_nan_forces_count_as_unloaded_with_a_warning(tmp_path, natural, caplog):
    plates = [natural.plate("chair"), natural.plate("feet")]
    cols = grf_columns(plates, ["1_ground_", "ground_"], TO_YUP)
    for key in ("ground_force_vy", "ground_force_vx"):
        cols[key] = cols[key].copy()
        cols[key][1000:1100] = np.nan
    mot = write_mot(tmp_path / "nan.mot", plates[0].time_s, cols)
    clip = load_clip(_trc(tmp_path, natural), mot_path=mot)
    feet = clip.plate("feet")
    assert np.all(np.isfinite(feet.force_n))
    assert np.all(feet.force_n[1000:1100] == 0.0)
    assert "count as unloaded" in caplog.text
