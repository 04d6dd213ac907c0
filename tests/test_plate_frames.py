"""Force plates against the markers (issue 24, item 3): a .mot whose vertical or units differ from its
TRC's is turned or converted where the COP under the feet shows how, and refused naming the cause
otherwise; every recording that read before reads exactly as before."""
from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
import pytest

from solvers.errors import InputError
from solvers.human import frames, plate_frames
from solvers.human.clip import Clip, ForcePlate
from solvers.human.loading import load_clip
from solvers.human.readers import trc as trc_io
from solvers.human.readers.trc import grf_columns, read_grf_mot, read_trc, write_mot, write_trc
from studio.log_capture import captured_warnings

ROOT = Path(__file__).resolve().parents[1]
# OpenSim file axes (Y up) to a lab's Z-up axes: a quarter turn about X.
YUP_TO_ZUP = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])


@pytest.fixture(scope="module")
def s4_plates(real_data) -> list[ForcePlate]:
    """The two loaded plates of s4_STS1.mot in the file's axes (Y up, m)."""
    return read_grf_mot(real_data / "s4_STS1.mot")


@pytest.fixture(scope="module")
def s4(real_data) -> Clip:
    return load_clip(real_data / "s4_STS1.trc", mot_path=real_data / "s4_STS1.mot")


def _mot(path: Path, plates: list[ForcePlate], rotation: np.ndarray | None = None,
         shift_m=(0.0, 0.0, 0.0), cop_scale: float = 1.0) -> Path:
    """A GRF .mot of the plates: COP shifted (file axes, m) and scaled, then turned into new axes."""
    moved = [dataclasses.replace(p, cop_m=(p.cop_m + shift_m) * cop_scale) for p in plates]
    return write_mot(path, plates[0].time_s, grf_columns(moved, ["1", "2"], rotation, style="infix"))


def _same_plates(got: Clip, want: Clip, atol: float) -> None:
    assert [p.name for p in got.plates] == [p.name for p in want.plates]
    for g, w in zip(got.plates, want.plates):
        assert g.role == w.role
        np.testing.assert_allclose(g.force_n, w.force_n, atol=atol, rtol=0)
        np.testing.assert_allclose(g.cop_m, w.cop_m, atol=atol, rtol=0)


# ---------------------------------------------------------------- the vertical


def test_mot_with_z_up_is_turned_to_the_trc_and_the_user_is_told(tmp_path, real_data, s4_plates, s4):
    mot = _mot(tmp_path / "s4_zup.mot", s4_plates, YUP_TO_ZUP)
    with captured_warnings() as notes:
        clip = load_clip(real_data / "s4_STS1.trc", mot_path=mot)
    _same_plates(clip, s4, atol=1e-6)
    np.testing.assert_array_equal(clip.markers, s4.markers)
    assert clip.events == s4.events
    turned = [n for n in notes if "turned" in n]
    assert turned == [f"s4_zup.mot: the .mot's vertical is Z while the TRC's is Y; its forces were turned "
                      f"to match (stance COP 0.05 m from the feet)"]


def test_only_the_turn_that_puts_the_cop_under_the_feet_is_taken(s4_plates, s4, real_data):
    raw = read_trc(real_data / "s4_STS1.trc")
    markers_clip = dataclasses.replace(s4, markers=raw.markers_m, plates=[])
    up = np.array([0.0, 1.0, 0.0])
    track = frames._feet_track(markers_clip, up)
    zup = [p.transformed(YUP_TO_ZUP, np.zeros(3)) for p in s4_plates]
    turns = plate_frames.proper_turns_taking(np.array([0.0, 0.0, 1.0]), up)
    assert len(turns) == 4 and all(np.isclose(np.linalg.det(r), 1.0) for r in turns)
    d = sorted(plate_frames.cop_feet_distance_m(zup, track, r) for r in turns)
    assert d[0] < 0.1 < plate_frames.COP_FEET_BOUND_M < 0.8 < d[1]


def test_z_up_mot_whose_cop_no_turn_puts_under_the_feet_is_refused(tmp_path, real_data, s4_plates):
    mot = _mot(tmp_path / "s4_zup_off.mot", s4_plates, YUP_TO_ZUP, shift_m=(2.0, 0.0, 0.0))
    with pytest.raises(InputError) as err:
        load_clip(real_data / "s4_STS1.trc", mot_path=mot)
    msg = str(err.value)
    assert msg.startswith("s4_zup_off.mot: its forces point along Z but the TRC's markers stand along Y, "
                          "and no turn of the plates puts their COP under the feet (nearest ")
    assert "m away); the .mot does not belong to the TRC or its axes are not OpenSim's" in msg
    assert "sit-to-stand" not in msg


def test_tilted_forces_give_no_vertical_to_turn_to(tmp_path, real_data, s4_plates):
    a = np.radians(50.0)  # more along Z than Y, but far from either
    tilt = np.array([[1.0, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    mot = _mot(tmp_path / "tilted.mot", s4_plates, tilt)
    with pytest.raises(InputError, match=r"tilted.mot: its forces point along Z but the TRC's markers stand "
                                         r"along Y, and only 7\d% of the force lies along Z"):
        load_clip(real_data / "s4_STS1.trc", mot_path=mot)


def test_turns_that_both_put_the_cop_under_the_feet_are_refused(tmp_path, real_data, s4_plates):
    # A lab whose origin is under the feet: every quarter turn keeps the COP near them.
    raw = read_trc(real_data / "s4_STS1.trc")
    cop = np.concatenate([p.cop_m for p in s4_plates])
    centre = np.nanmedian(cop, axis=0) * [1.0, 0.0, 1.0]
    trc = write_trc(tmp_path / "centred.trc", raw.labels, raw.markers_m - centre, raw.rate_hz)
    mot = _mot(tmp_path / "centred.mot", s4_plates, YUP_TO_ZUP, shift_m=-centre)
    with pytest.raises(InputError, match="two turns of the plates put their COP under the feet .* cannot "
                                         "be told apart"):
        load_clip(trc, mot_path=mot)


# ---------------------------------------------------------------- the COP under the feet


def test_mot_whose_cop_is_two_metres_from_the_feet_is_refused_naming_the_distance(tmp_path, real_data,
                                                                                   s4_plates):
    mot = _mot(tmp_path / "s4_off.mot", s4_plates, shift_m=(2.0, 0.0, 0.0))
    with pytest.raises(InputError) as err:
        load_clip(real_data / "s4_STS1.trc", mot_path=mot)
    msg = str(err.value)
    assert msg.startswith("s4_off.mot: in stance its COP lies 2.0")
    assert "m from the foot markers (a foot's COP stays within 0.3 m of them)" in msg
    assert "sit-to-stand" not in msg


@pytest.mark.parametrize("rotation", [None, YUP_TO_ZUP], ids=["y_up", "z_up"])
def test_mot_cop_in_millimetres_is_converted_and_the_user_is_told(tmp_path, real_data, s4_plates, s4,
                                                                  rotation):
    mot = _mot(tmp_path / "s4_mm.mot", s4_plates, rotation, cop_scale=1000.0)
    with captured_warnings() as notes:
        clip = load_clip(real_data / "s4_STS1.trc", mot_path=mot)
    _same_plates(clip, s4, atol=1e-6)
    assert any(n.startswith("s4_mm.mot: its COP columns are in millimetres") and "converted to metres" in n
               for n in notes)


def test_moments_in_the_cop_columns_are_refused_as_moments(tmp_path, real_data, s4_plates):
    lever = [dataclasses.replace(p, cop_m=np.cross(np.nan_to_num(p.cop_m), p.force_n)) for p in s4_plates]
    mot = write_mot(tmp_path / "moments.mot", s4_plates[0].time_s, grf_columns(lever, ["1", "2"], style="infix"))
    with pytest.raises(InputError, match=r"moments.mot: its COP columns lie a median \d+ units from the origin"
                                         r".* they scale with the force .* as moments do"):
        load_clip(real_data / "s4_STS1.trc", mot_path=mot)


def test_a_cop_looks_like_a_point_and_moments_like_moments(s4_plates):
    for p in s4_plates:
        assert not plate_frames.looks_like_moments(p.cop_m, p.force_n)
        moments = np.cross(np.nan_to_num(p.cop_m), p.force_n)
        assert plate_frames.looks_like_moments(moments, p.force_n)


# ---------------------------------------------------------------- what read before reads as before


def _recordings() -> list[tuple[str, str | None]]:
    real = ROOT.parent / "shared" / "data" / "real"
    out: list[tuple[str, str | None]] = []
    for f in sorted([*real.glob("*.trc"), *real.glob("*.c3d"), *(ROOT / "assets" / "clips").glob("*.c3d")]):
        mot = f.with_suffix(".mot")
        out.append((str(f), None))
        if mot.exists():
            out.append((str(f), str(mot)))
    return out


def _read(path: str, mot: str | None) -> Clip | str:
    try:
        return load_clip(path, mot_path=mot)
    except InputError as exc:
        return str(exc)


@pytest.mark.parametrize("path,mot", _recordings(),
                         ids=lambda v: Path(v).name if v else "-")
def test_every_shared_and_built_in_recording_reads_exactly_as_before(real_data, monkeypatch, caplog, path, mot):
    with caplog.at_level(logging.WARNING, logger="solvers.human.plate_frames"):
        now = _read(path, mot)
    assert not caplog.records, [r.getMessage() for r in caplog.records]
    # Before: up from the plates whenever they carry a load, no COP check, COP columns taken in metres.
    monkeypatch.setattr(frames, "_agreed_up", lambda clip, sources: frames.up_axis(clip))
    monkeypatch.setattr(frames, "_check_stance_cop", lambda clip, up, sources: None)
    monkeypatch.setattr(trc_io, "cop_length_scale", lambda *args: 1.0)
    before = _read(path, mot)
    if isinstance(before, str):
        assert now == before
        return
    assert isinstance(now, Clip)
    np.testing.assert_array_equal(now.markers, before.markers)
    assert now.events == before.events
    assert [(p.name, p.role) for p in now.plates] == [(p.name, p.role) for p in before.plates]
    for a, b in zip(now.plates, before.plates):
        for field in ("force_n", "moment_nm", "cop_m", "corners_m"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
