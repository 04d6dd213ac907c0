"""Clip readers: C3D (markers, TYPE-2 plates), TRC + GRF .mot, marker sets, frames, gaps, events."""
from __future__ import annotations

import json
from pathlib import Path

import ezc3d
import numpy as np
import pytest

from solvers.human import markerset
from solvers.human.readers.c3d import read_c3d
from solvers.human.readers.c3d_plates import read_plates_file_frame
from solvers.human.readers.c3d_writer import PlateSpec, write_c3d
from solvers.human.clip import Clip, fill_marker_gaps
from solvers.human.events import select_rise
from solvers.human.loading import load_clip
from solvers.human.demonstrator import ELDERLY_CLIP, NATURAL_CLIP
from solvers.errors import InputError
from solvers.human.landmarks import LANDMARKS
from solvers.human.readers.trc import grf_columns, read_grf_mot, read_trc, write_mot, write_trc

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def natural() -> Clip:
    return load_clip(ROOT / NATURAL_CLIP)


def _one_plate_file(tmp_path: Path, origin=(0.0, 0.0, -0.04)) -> tuple[Path, np.ndarray, np.ndarray]:
    t = 20
    markers = np.random.default_rng(0).normal(0, 0.1, (t, 2, 3)) + [0, 0, 1.0]
    n = t * 10
    force = np.tile([5.0, -3.0, -600.0], (n, 1))  # action on a z-down plate... any values will do
    moment = np.tile([12.0, -30.0, 1.5], (n, 1))
    corners = np.array([[0.25, -0.25, 0], [-0.25, -0.25, 0], [-0.25, 0.25, 0], [0.25, 0.25, 0]])
    spec = PlateSpec(corners_m=corners, origin_m=np.array(origin), force_n=force, moment_nm=moment)
    path = write_c3d(tmp_path / "one.c3d", ["A", "B"], markers, 100.0, [spec], analog_rate_hz=1000.0)
    return path, markers, corners


def test_c3d_writer_round_trips_markers_in_metres(tmp_path):
    path, markers, _ = _one_plate_file(tmp_path)
    raw = read_c3d(path)
    assert raw.labels == ["A", "B"]
    assert raw.rate_hz == 100.0
    np.testing.assert_allclose(raw.markers_m, markers, atol=1e-6)


def test_plate_wrench_matches_ezc3d_force_platform_output(tmp_path):
    path, _, _ = _one_plate_file(tmp_path)
    c = ezc3d.c3d(str(path), extract_forceplat_data=True)
    ref = c["data"]["platform"][0]
    mine = read_plates_file_frame(ezc3d.c3d(str(path)))[0]
    np.testing.assert_allclose(mine.force, ref["force"].T, atol=1e-6)
    np.testing.assert_allclose(mine.cop, ref["center_of_pressure"].T, atol=1e-6)
    np.testing.assert_allclose(mine.moment, ref["moment"].T, atol=1e-6)


def test_a_kistler_type_3_plate_reads_as_the_same_plate_stored_as_type_2(tmp_path):
    """TYPE-3 (Kistler) plates: the eight sensor channels give the force and moment the same load
    gives as a TYPE-2 plate, and a load on sensor 1 alone puts the COP over sensor 1, at (+a, +b)
    from the plate's centre in its axes (the C3D specification's sensor layout)."""
    t, n = 20, 200
    markers = np.random.default_rng(0).normal(0, 0.1, (t, 2, 3)) + [0, 0, 1.0]
    corners = np.array([[0.3, -0.2, 0], [-0.3, -0.2, 0], [-0.3, 0.2, 0], [0.3, 0.2, 0]])
    force = np.tile([15.0, -8.0, -650.0], (n, 1)) * np.linspace(0.5, 1.0, n)[:, None]
    moment = np.tile([40.0, -25.0, 3.0], (n, 1))
    origin = np.array([0.0, 0.0, -0.045])
    as_2 = PlateSpec(corners, origin, force, moment)
    as_3 = PlateSpec(corners, origin, force, moment, kistler_ab_m=(0.12, 0.2))
    two = read_plates_file_frame(ezc3d.c3d(str(write_c3d(tmp_path / "t2.c3d", ["A", "B"], markers, 100.0, [as_2]))))
    three = read_plates_file_frame(ezc3d.c3d(str(write_c3d(tmp_path / "t3.c3d", ["A", "B"], markers, 100.0, [as_3]))))
    assert len(two) == len(three) == 1
    ref = ezc3d.c3d(str(tmp_path / "t3.c3d"), extract_forceplat_data=True)["data"]["platform"][0]
    for mine, theirs in (("force", "force"), ("moment", "moment"), ("cop", "center_of_pressure")):
        np.testing.assert_allclose(getattr(three[0], mine), ref[theirs].T, atol=1e-6)  # ezc3d's TYPE 3
    for field in ("force", "moment", "cop"):
        np.testing.assert_allclose(getattr(three[0], field), getattr(two[0], field), rtol=1e-5, atol=1e-4)  # float32 channels

    from solvers.human.readers.c3d_plates import kistler_wrench, plate_axes

    a, b = 120.0, 200.0  # mm, as a file stores them
    channels = np.zeros((8, 3))
    channels[4] = 700.0  # fz1 alone
    f, m = kistler_wrench(channels, a, b)
    cop_local = np.array([-m[0, 1] / f[0, 2], m[0, 0] / f[0, 2]])
    np.testing.assert_allclose(cop_local, [a, b])
    assert np.allclose(f[0], [0, 0, 700.0]) and plate_axes(corners * 1000).shape == (3, 3)


def test_plate_force_is_ground_reaction_pointing_up(tmp_path):
    path, _, _ = _one_plate_file(tmp_path)
    plate = read_c3d(path).plates[0]
    # Plate axes are z-down, the channel Fz=-600 N is the action: the reaction is +600 N up.
    assert np.allclose(plate.force_n[:, 2], 600.0)
    # COP = surface centre + (-My/Fz, Mx/Fz) in plate axes, with the ORIGIN moment transfer.
    assert np.all(np.abs(plate.cop_m[:, :2]) < 0.25)


def test_demo_clip_normalised_to_world_frame(natural):
    ankles = 0.5 * (natural.marker("ankle_lat_l") + natural.marker("ankle_lat_r"))
    np.testing.assert_allclose(ankles[0, :2], 0.0, atol=3e-3)
    # Floor at z=0: the plate surfaces.
    for p in natural.plates:
        np.testing.assert_allclose(p.corners_m[:, 2], 0.0, atol=1e-9)
    pelvis = natural.marker("asis_l")
    assert pelvis[-1, 0] - pelvis[0, 0] > 0.2  # rises toward +X
    assert pelvis[-1, 2] - pelvis[0, 2] > 0.3  # Z up
    assert natural.marker("asis_l")[0, 1] > natural.marker("asis_r")[0, 1]  # Y left


def test_demo_clip_plate_roles_and_combined_cop(natural):
    assert natural.plate("chair") is not None and natural.plate("feet") is not None
    cop, force = natural.combined_cop()
    assert cop.shape == force.shape == (natural.plate("feet").n_samples, 3)
    total_weight = np.mean(force[-200:, 2])
    assert 660 < total_weight < 675  # 68 kg
    assert np.all(np.isfinite(cop[:, :2]))


def test_events_on_demo_clip(natural):
    ev = natural.events
    assert set(ev) == {"onset", "seat_off", "end_of_rise"}
    assert ev["onset"] < ev["seat_off"] < ev["end_of_rise"]
    assert abs(ev["seat_off"] - 1.0) < 0.06


def test_y_up_metre_c3d_reads_like_z_up_mm(tmp_path, natural):
    raw = read_c3d(ROOT / NATURAL_CLIP)
    # Z-up file axes -> Y-up: (x, y, z) -> (x, z, -y)
    r = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    xyz = raw.markers_m @ r.T
    path = write_c3d(tmp_path / "yup.c3d", raw.labels, xyz, raw.rate_hz)
    clip = load_clip(path)
    lab = natural.landmarks
    for name in ("asis_l", "c7", "ankle_lat_r"):
        a = clip.marker(name)
        b = natural.markers[:, lab[name], :]
        np.testing.assert_allclose(a[:, 2] - a[0, 2], b[:, 2] - b[0, 2], atol=1e-3)
        np.testing.assert_allclose(a[:, 0], b[:, 0], atol=5e-3)


def _write_trc(path: Path, labels: list[str], xyz_mm: np.ndarray, rate: float = 100.0, drop_cell=False) -> None:
    t, m, _ = xyz_mm.shape
    lines = ["PathFileType\t4\t(X/Y/Z)\ttest.trc",
             "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
             f"{rate}\t{rate}\t{t}\t{m}\tmm\t{rate}\t1\t{t}",
             "Frame#\tTime\t" + "\t\t\t".join(labels) + "\t\t\t",
             "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(m)), ""]
    for k in range(t):
        cells = [str(k + 1), f"{k / rate:.5f}"] + [f"{v:.5f}" for v in xyz_mm[k].ravel()]
        if drop_cell and k == 3:
            cells = cells[:-1]
        lines.append("\t".join(cells))
    path.write_text("\n".join(lines) + "\n")


def _demo_as_trc(tmp_path: Path, natural: Clip, drop_cell=False) -> Path:
    # Y-up OpenSim axes: (x, y, z)_world -> (x, z, -y)
    xyz = natural.markers @ np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]).T * 1000.0
    path = tmp_path / "demo.trc"
    _write_trc(path, natural.labels, xyz, drop_cell=drop_cell)
    return path


def test_trc_y_up_becomes_z_up(tmp_path, natural):
    clip = load_clip(_demo_as_trc(tmp_path, natural))
    assert clip.marker_set == "plug_in_gait_full"
    z = clip.marker("c7")[:, 2]
    assert z[-1] > 1.3 and z[0] > 0.9
    np.testing.assert_allclose(clip.marker("c7")[:, 0], natural.marker("c7")[:, 0], atol=5e-3)


def test_trc_wrong_column_count_raises_input_error(tmp_path, natural):
    with pytest.raises(InputError, match="columns"):
        read_trc(_demo_as_trc(tmp_path, natural, drop_cell=True))


def test_trc_with_grf_mot_gives_plates(tmp_path, natural):
    trc = _demo_as_trc(tmp_path, natural)
    feet = natural.plate("feet")
    chair = natural.plate("chair")
    to_yup = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    cols, data = ["time"], [feet.time_s]
    for pre, p in (("1_ground_", chair), ("ground_", feet)):
        f = p.force_n @ to_yup.T
        c = np.nan_to_num(p.cop_m) @ to_yup.T
        m = p.moment_nm @ to_yup.T
        for name, arr in (("force_v", f), ("force_p", c)):
            for k, a in enumerate("xyz"):
                cols.append(f"{pre}{name}{a}")
                data.append(arr[:, k])
        for k, a in enumerate("xyz"):
            cols.append(f"{pre}torque_{a}")
            data.append(m[:, k])
    mot = tmp_path / "grf.mot"
    body = "\n".join("\t".join(f"{v:.6f}" for v in row) for row in np.stack(data, axis=1))
    mot.write_text(f"grf.mot\nversion=1\nnRows={len(data[0])}\nnColumns={len(cols)}\ninDegrees=yes\nendheader\n"
                   + "\t".join(cols) + "\n" + body + "\n")
    clip = load_clip(trc, mot_path=mot)
    assert {p.role for p in clip.plates} == {"chair", "feet"}
    cop, _ = clip.combined_cop()
    ref, _ = natural.combined_cop()
    ok = np.all(np.isfinite(ref[:, :2]), axis=1)
    assert np.nanmax(np.abs(cop[ok, :2] - ref[ok, :2])) < 0.01


def test_truncated_and_corrupt_c3d_raise_input_error(tmp_path):
    data = (ROOT / NATURAL_CLIP).read_bytes()
    cases = {"half.c3d": data[: len(data) // 2], "head.c3d": data[:700], "empty.c3d": b"",
             "noise.c3d": bytes(np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8))}
    for name, blob in cases.items():
        p = tmp_path / name
        p.write_bytes(blob)
        with pytest.raises(InputError) as err:
            load_clip(p)
        assert name in str(err.value)


def test_unknown_marker_set_names_missing_landmarks(tmp_path):
    markers = np.zeros((5, 3, 3)) + 1.0
    path = write_c3d(tmp_path / "odd.c3d", ["FOO", "BAR", "LASI"], markers, 100.0)
    with pytest.raises(InputError, match="missing landmarks: .*asis_r"):
        load_clip(path)


def test_named_marker_set_must_exist():
    with pytest.raises(InputError, match="unknown marker set"):
        markerset.resolve(["LASI"], "no_such_set")


def test_marker_set_files_use_shared_landmarks():
    for f in (ROOT / "assets" / "markersets").glob("*.json"):
        d = json.loads(f.read_text())
        assert set(d["markers"].values()) <= set(LANDMARKS), f.name
        assert set(d["required"]) <= set(d["markers"].values()), f.name


def test_lower_body_subset_is_chosen_without_arm_markers():
    full = markerset.known_marker_sets()["plug_in_gait_full"]
    labels = [lab for lab, lm in full.markers.items() if not lm.startswith(("upper_arm", "elbow", "forearm",
                                                                             "wrist", "finger"))]
    assert markerset.resolve(labels).name == "plug_in_gait_lower_trunk_head"
    assert markerset.resolve(list(full.markers)).name == "plug_in_gait_full"


def test_short_gaps_filled_long_gaps_flagged(natural):
    clip = load_clip(ROOT / NATURAL_CLIP, fill_gaps=False)
    j = clip.landmarks["c7"]
    truth = clip.markers[:, j].copy()
    clip.valid[100:110, j] = False
    clip.markers[100:110, j] = np.nan
    k = clip.landmarks["toe_l"]
    clip.valid[20:120, k] = False
    clip.markers[20:120, k] = np.nan
    fill_marker_gaps(clip)
    assert clip.valid[100:110, j].all()
    assert np.nanmax(np.abs(clip.markers[100:110, j] - truth[100:110])) < 0.005
    assert not clip.valid[20:120, k].any()
    assert clip.labels[k] in clip.long_gaps


def test_select_rise_restarts_time(natural):
    piece = select_rise(natural, 0)
    assert piece.n_frames <= natural.n_frames
    assert "seat_off" in piece.events
    assert abs(piece.events["seat_off"] + piece.time_offset_s - natural.events["seat_off"]) < 0.02
    with pytest.raises(InputError):
        select_rise(natural, 3)


def test_elderly_clip_reads_back():
    clip = load_clip(ROOT / ELDERLY_CLIP)
    assert clip.n_frames == 450 and clip.rate_hz == 100.0
    assert abs(clip.events["seat_off"] - 1.75) < 0.06


# ---------------------------------------------------------------- OpenCap / OpenSim conventions

TO_YUP = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])


def _split_feet(feet, dy: float = 0.1):
    """The feet plate as two feet side by side carrying half the load each (the same total wrench)."""
    import dataclasses

    out = []
    for sign in (-1.0, 1.0):
        out.append(dataclasses.replace(feet, force_n=0.5 * feet.force_n, moment_nm=0.5 * feet.moment_nm,
                                       cop_m=feet.cop_m + [0.0, sign * dy, 0.0]))
    return out


def test_study_suffixed_labval_labels_resolve_to_the_labval_set(tmp_path, real_data):
    raw = read_trc(real_data / "labval_sts_5cycles.trc")
    p = write_trc(tmp_path / "study.trc", [f"{s}_study" for s in raw.labels], raw.markers_m[:400], raw.rate_hz)
    clip = load_clip(p)
    assert clip.marker_set == "opencap_labval"
    assert clip.labels[clip.landmarks["knee_lat_r"]] == "r_knee_study"
    assert clip.labels[clip.landmarks["asis_l"]] == "L.ASIS_study"


def test_opencap_augmenter_markers_resolve(tmp_path, natural):
    study = markerset.known_marker_sets()["opencap_study"].markers
    by_landmark = {lm: label for label, lm in study.items()}
    cols = [(by_landmark[lm], j) for lm, j in natural.landmarks.items() if lm in by_landmark]
    labels = [c[0] for c in cols]
    xyz = natural.markers[:, [c[1] for c in cols]] @ TO_YUP.T
    clip = load_clip(write_trc(tmp_path / "opencap.trc", labels, xyz, natural.rate_hz))
    assert clip.marker_set == "opencap_study"
    # Without plates the floor comes from the foot markers, so heights agree up to one offset.
    dz = clip.marker("c7")[0, 2] - natural.marker("c7")[0, 2]
    for lm in ("asis_l", "knee_lat_r", "heel_l", "c7", "elbow_lat_r", "wrist_ulnar_l"):
        np.testing.assert_allclose(clip.marker(lm) - [0, 0, dz], natural.marker(lm), atol=5e-3)


@pytest.mark.parametrize("style", ["prefix", "infix"])
def test_opensim_grf_both_feet_are_read_and_summed(tmp_path, natural, style):
    trc = _demo_as_trc(tmp_path, natural)
    chair, feet = natural.plate("chair"), natural.plate("feet")
    right, left = _split_feet(feet)
    if style == "prefix":
        cols = grf_columns([chair], ["1_ground_"], TO_YUP) | grf_columns([right, left], ["R_ground_", "L_ground_"], TO_YUP)
    else:
        cols = grf_columns([chair], ["1_ground_"], TO_YUP) | grf_columns([right, left], ["r", "l"], TO_YUP, style="infix")
    clip = load_clip(trc, mot_path=write_mot(tmp_path / "grf.mot", feet.time_s, cols))
    got = clip.plate("feet")
    assert got.applied_to == "feet" and clip.plate("chair") is not None
    assert len(clip.plates) == 2
    np.testing.assert_allclose(got.force_n, feet.force_n, atol=1e-3)
    ok = np.all(np.isfinite(feet.cop_m[:, :2]), axis=1)
    np.testing.assert_allclose(got.cop_m[ok, :2], feet.cop_m[ok, :2], atol=1e-3)
    np.testing.assert_allclose(got.moment_about_origin_nm(), feet.moment_about_origin_nm(), atol=0.05)


@pytest.mark.parametrize("prefix", ["chair_", "seat_"])
def test_a_force_named_after_the_seat_is_the_chair_plate(tmp_path, natural, prefix):
    """A .mot whose seat reaction is named after the seat (``chair_force_*``, ``seat_force_*``)
    gives the chair plate, as a plate under the chair does, so the seat-off and the body mass read
    it; before, the name made it an 'external' force on a segment, never the chair."""
    trc = _demo_as_trc(tmp_path, natural)
    chair, feet = natural.plate("chair"), natural.plate("feet")
    cols = grf_columns([chair], [prefix], TO_YUP) | grf_columns([feet], ["ground_"], TO_YUP)
    clip = load_clip(trc, mot_path=write_mot(tmp_path / "seat.mot", feet.time_s, cols))
    got = clip.plate("chair")
    assert got is not None and got.applied_to == "chair" and got.name == prefix.strip("_")
    np.testing.assert_allclose(got.force_n, chair.force_n, atol=1e-3)
    assert clip.events["seat_off"] == pytest.approx(natural.events["seat_off"], abs=0.02)


def test_pelvis_force_is_external_and_never_the_feet_plate(tmp_path, natural):
    import dataclasses

    trc = _demo_as_trc(tmp_path, natural)
    feet = natural.plate("feet")
    # An assistive push applied above the ankles: by its COP alone it would pass for the feet.
    assist = dataclasses.replace(feet, force_n=feet.force_n * 0.2, moment_nm=np.zeros_like(feet.moment_nm),
                                 cop_m=feet.cop_m + [0.0, 0.0, 0.9])
    cols = grf_columns([feet, assist], ["ground_", "pelvis_"], TO_YUP)
    clip = load_clip(trc, mot_path=write_mot(tmp_path / "assist.mot", feet.time_s, cols))
    roles = {p.name: (p.role, p.applied_to) for p in clip.plates}
    assert roles["pelvis"] == ("external", "pelvis")
    assert clip.plate("feet").name == "ground"
    # The floor comes from the feet plate, not from the push's point of application.
    assert abs(np.nanmedian(clip.plate("feet").cop_m[:, 2])) < 1e-3


def test_mot_holding_ik_coordinates_is_refused(tmp_path):
    t = np.arange(100) / 100.0
    cols = {n: np.zeros(100) for n in ("pelvis_tilt", "pelvis_tx", "hip_flexion_r", "knee_angle_r", "ankle_angle_r")}
    for title in ("Coordinates", "ik.mot"):
        p = write_mot(tmp_path / "ik.mot", t, cols, in_degrees=True, title=title)
        with pytest.raises(InputError, match="this .mot holds joint coordinates, not ground reaction forces"):
            read_grf_mot(p)
