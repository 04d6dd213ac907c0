"""Body mass from the force data: ``F_z = m (g + a_z)`` wherever the seat carries nothing.

``F_z`` is the total vertical plate force (N) and ``a_z`` the vertical acceleration (m/s^2) of the
marker model's COM. Segment mass *fractions* do not depend on the body mass, so that COM, and its
acceleration, exist before the mass is known. Unlike the stillest window of the plate force, this
holds while the person moves: sit-stand-sit cycles are never quiet while standing.

Frames used ("seat-free"): with a chair plate, where the chair reads below :data:`CHAIR_FREE_N`
over the whole derivative window; with feet plates only, where the pelvis is above the midpoint of
its sitting and standing levels (it has left the seat), or, in a static trial whose pelvis never
moves between levels, where the posture is upright throughout. Either way the plates must carry load:
frames whose derivative window holds a sample at the exporter's zero floor are dropped (some
exporters write exactly 0 N below about 20 N, so a foot touching the plate lightly reads as none).

Over those frames a line ``F_z = A + B a_z`` is fitted with outlier rejection. ``A / g`` is the
static mass (the weight) and ``B`` the inertial mass seen through the markers' COM acceleration.
Both measure the same mass if the plates and the markers agree; where ``a_z`` varies enough for
``B`` to be known, a mismatch of more than :data:`MAX_INERTIAL_MISMATCH` refuses the value, as does
a mass outside :data:`PLAUSIBLE_MASS_KG`. Where it does not (a static trial, or too few frames),
``B`` is not checked and a note says so; the mass is then A/g, or, where a_z hardly varies and the
intercept is not conditioned, the one-parameter fit ``F_z = m (g + a_z)``.

Every threshold was chosen on ``s4_STS1`` (a real recording: feet plates only, five sit-stand-sit
cycles, an exporter that zeroes small forces) and the built-in clips (chair and feet plates,
known mass), then checked, unchanged, on ``s4_squats1`` (the same person squatting).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.errors import InputError
from solvers.filters import savgol_filter
from solvers.human.clip import Clip
from solvers.human.pelvis import MIN_RISE_M, pelvis_levels
from solvers.human.segment_dynamics import SG_ORDER, SG_WINDOW_S, plate_wrench_at_markers
from solvers.human.segments import DE_LEVA, Segment
from solvers.human.skeleton import joint_centres

SOURCES = ("argument", "force_dynamic", "force_static", "default")
# The chair carries nothing below this (N): the seat-off rule of events.py without a body weight,
# which the mass is needed for.
CHAIR_FREE_N = 5.0
# B is checked only where a_z varies by more than this (m/s^2, std over the frames used). The Savitzky-
# Golay second derivative (0.21 s, cubic, 100 Hz) multiplies COM noise by about 134 /s^2, so 0.5 mm of
# COM noise is 0.067 m/s^2 of a_z noise; at a 0.3 m/s^2 spread that noise biases B low by
# (0.067 / 0.3)^2 = 5 %, a third of the tolerance below. (Not read off a clip: the four built-in
# clips have 0.44-0.94 m/s^2, s4_STS1 2.0, s4_squats1 0.9.)
MIN_AZ_STD_M_S2 = 0.3
# ... and where B's standard error is below this fraction of the static mass, so that a mismatch at
# the tolerance is three standard errors. The error counts one independent sample per derivative
# window: the smoothing correlates the residual over that span.
MAX_INERTIAL_SE_FRACTION = 0.05
# A and B may disagree by this fraction of A/g. The marker model's COM is not the person's: the built-
# in clips (a non-de-Leva demonstrator) give B/(A/g) = 0.99-1.04, s4_STS1 1.10, s4_squats1 1.10.
MAX_INERTIAL_MISMATCH = 0.15
# A static trial without a chair plate counts as standing where the pelvis markers are above the
# knees by more than this multiple of the knee height over the ankles (the shank's vertical length):
# about 1.2 standing and 0.2-0.5 seated on s4_STS1 and the built-in clips, 0.8-0.9 where the pelvis
# crosses mid-way between its sitting and standing levels (the rule where it moves); s4_squats1,
# checked, gives 1.2 standing and 0.9 at mid-way.
UPRIGHT_PELVIS_OVER_SHANK = 0.8
# Masses outside this range (kg) are refused. The lower bound admits a small child (the shared vaila
# recording is a child of about 16 kg) and refuses a seated window read as standing (a few kg).
PLAUSIBLE_MASS_KG = (10.0, 200.0)
# A mass the user gives (kg) must lie in this range: wider than the measured one, since the user knows.
GIVEN_MASS_RANGE_KG = (5.0, 300.0)
# Residuals beyond this many robust standard deviations (1.4826 MAD) are outliers.
OUTLIER_SIGMAS = 3.0
# The seat-free frames must span at least two derivative windows (two independent samples).
MIN_SEAT_FREE_WINDOWS = 2.0
# A sample at or below this (N) counts as the exporter's zero floor when the plate has exact zeros:
# the exporter of s4_STS1 writes 0 N below about 20 N, so a reading this small may hide a light foot.
ZERO_FLOOR_N = 20.0


@dataclass(frozen=True)
class BodyMass:
    """A body mass (kg) and where it came from.

    ``source``: 'argument' (given by the user), 'force_dynamic' (plates, checked against the markers'
    COM acceleration), 'force_static' (plates; the COM did not accelerate enough to check), 'default'
    (nothing measurable; ``mass_kg`` None and the notes say why). ``static_mass_kg`` is A/g and
    ``inertial_mass_kg`` B of the fit ``F_z = A + B a_z`` over ``n_frames`` seat-free frames.
    """

    mass_kg: float | None
    source: str
    n_frames: int = 0
    static_mass_kg: float | None = None
    inertial_mass_kg: float | None = None
    notes: tuple[str, ...] = ()
    measured_on: str = "clip"  # 'clip', or 'recording': the whole recording a rise was cut from

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"body-mass source {self.source!r} is not one of {SOURCES}")

    def to_json(self) -> dict:
        return {"mass_kg": self.mass_kg, "source": self.source, "n_frames": self.n_frames,
                "static_mass_kg": self.static_mass_kg, "inertial_mass_kg": self.inertial_mass_kg,
                "notes": list(self.notes), "measured_on": self.measured_on}


@dataclass(frozen=True)
class ForceLineFit:
    """``F_z = A + B a_z`` over the kept frames: A (N), B (kg), B's standard error (kg), the spread
    of a_z (m/s^2) and the one-parameter mass (kg) of ``F_z = m (g + a_z)`` over its own kept frames."""

    a_n: float
    b_kg: float
    b_se_kg: float
    az_std_m_s2: float
    n_kept: int
    mass_one_parameter_kg: float
    samples_per_window: float


def given_mass(mass_kg: float) -> BodyMass:
    """The user's mass (kg) as a :class:`BodyMass`."""
    return BodyMass(float(mass_kg), "argument")


def check_given_mass_kg(mass_kg: float | None, what: str = "--mass-kg") -> float | None:
    """``mass_kg`` (kg) if it lies in :data:`GIVEN_MASS_RANGE_KG` (None stays None: measure it);
    InputError naming ``what`` otherwise."""
    if mass_kg is None:
        return None
    lo, hi = GIVEN_MASS_RANGE_KG
    if not (np.isfinite(mass_kg) and lo <= mass_kg <= hi):
        raise InputError(f"{what} must be between {lo:.0f} and {hi:.0f} kg, got {mass_kg}")
    return float(mass_kg)


def vertical_acceleration(com_m: np.ndarray, rate_hz: float) -> np.ndarray:
    """(T,) vertical COM acceleration (m/s^2): the model's Savitzky-Golay second derivative, so that
    it sees the bandwidth the plate force is smoothed to."""
    w = int(round(SG_WINDOW_S * rate_hz)) | 1
    return savgol_filter(com_m[:, 2], w, SG_ORDER, deriv=2, delta=1.0 / rate_hz)


def _window_reach(t_samples: np.ndarray, t_frames: np.ndarray, half_s: float) -> tuple[np.ndarray, np.ndarray]:
    i0 = np.searchsorted(t_samples, t_frames - half_s)
    i1 = np.maximum(np.searchsorted(t_samples, t_frames + half_s, side="right"), i0 + 1)
    return np.clip(i0, 0, len(t_samples) - 1), np.clip(i1, 1, len(t_samples))


def _any_in_window(flags: np.ndarray, rate_hz: float, t_frames: np.ndarray, half_s: float) -> np.ndarray:
    """(T,) whether any flagged plate sample lies within ``half_s`` of each marker frame."""
    cs = np.concatenate([[0], np.cumsum(flags.astype(int))])
    i0, i1 = _window_reach(np.arange(len(flags)) / rate_hz, t_frames, half_s)
    return cs[i1] - cs[i0] > 0


def _zero_floor_n(fz_n: np.ndarray) -> float:
    """The plate's zero floor (N): :data:`ZERO_FLOOR_N` if it writes exact zeros, else 0."""
    return ZERO_FLOOR_N if np.any(fz_n == 0.0) else 0.0


def _pelvis_off_seat(clip: Clip) -> tuple[np.ndarray, str | None]:
    """(T,) frames where the pelvis has clearly left the seat (no chair plate), and why there are
    none: above mid-way between its sitting and standing levels where it moves between them, else
    (a static trial) where the posture is upright throughout."""
    lv = pelvis_levels(clip)
    if lv.high - lv.low >= MIN_RISE_M:
        return lv.height > lv.mid, None
    sides = ("knee_lat_l", "knee_lat_r", "ankle_lat_l", "ankle_lat_r")
    if not all(clip.has(n) for n in sides):
        return np.zeros(clip.n_frames, bool), (
            f"the pelvis stays within {lv.high - lv.low:.2f} m of one height and the markers lack the "
            "knees or ankles, so nothing tells whether a seat carries part of the weight (no chair plate)")
    knee = 0.5 * (clip.marker("knee_lat_l")[:, 2] + clip.marker("knee_lat_r")[:, 2])
    ankle = 0.5 * (clip.marker("ankle_lat_l")[:, 2] + clip.marker("ankle_lat_r")[:, 2])
    with np.errstate(invalid="ignore", divide="ignore"):
        upright = (lv.height - knee) > UPRIGHT_PELVIS_OVER_SHANK * (knee - ankle)
    if not upright.all():
        return np.zeros(clip.n_frames, bool), (
            f"the pelvis stays within {lv.high - lv.low:.2f} m of one height without standing upright "
            "throughout, so nothing tells whether a seat carries part of the weight (no chair plate)")
    return upright, None


def seat_free_frames(clip: Clip) -> tuple[np.ndarray, str | None]:
    """(T,) marker frames where the seat carries nothing and the plates carry the body, and why there
    are none (None when there are some)."""
    half = 0.5 * SG_WINDOW_S
    t = clip.time_s
    chair = clip.plate("chair")
    if chair is not None:
        free = ~_any_in_window(chair.force_n[:, 2] >= CHAIR_FREE_N, chair.rate_hz, t, half)
        if not free.any():
            return free, "the chair plate is loaded throughout (the seat is never off)"
    else:
        free, why = _pelvis_off_seat(clip)
        if why is not None:
            return free, why
    loaded = np.ones(clip.n_frames, bool)
    for p in clip.plates:
        if p is chair:
            continue
        fz = p.force_n[:, 2]
        loaded &= ~_any_in_window(fz <= _zero_floor_n(fz), p.rate_hz, t, half)
    edge = int(round(half * clip.rate_hz))
    ends = np.zeros(clip.n_frames, bool)
    ends[edge:clip.n_frames - edge] = True
    mask = free & loaded & ends
    if not mask.any():
        what = "the chair plate is off" if chair is not None else "the pelvis is off the seat"
        return mask, f"the feet plates read nothing (at their zero floor) wherever {what}"
    return mask, None


def _robust_sigma(r: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def _reject_and_fit(design: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least squares of ``y ~ design @ x``, dropping residuals beyond :data:`OUTLIER_SIGMAS` and
    refitting until the kept set stops changing; the solution and the kept mask."""
    keep = np.ones(len(y), bool)
    x = np.zeros(design.shape[1])
    for _ in range(20):
        x = np.linalg.lstsq(design[keep], y[keep], rcond=None)[0]
        r = y - design @ x
        sigma = max(_robust_sigma(r[keep]), 1e-9)
        new = np.abs(r) <= OUTLIER_SIGMAS * sigma
        if new.sum() < design.shape[1] + 1 or np.array_equal(new, keep):
            break
        keep = new
    return x, keep


def fit_force_line(fz_n: np.ndarray, az_m_s2: np.ndarray, samples_per_window: float) -> ForceLineFit:
    """Robust fits of ``F_z = A + B a_z`` and ``F_z = m (g + a_z)`` over the given frames.

    ``samples_per_window`` is how many frames the smoothing correlates (one independent sample each).
    """
    (a, b), keep = _reject_and_fit(np.column_stack([np.ones_like(az_m_s2), az_m_s2]), fz_n)
    az = az_m_s2[keep]
    r = fz_n[keep] - a - b * az
    n_eff = max(1.0, keep.sum() / samples_per_window)
    spread = float(np.std(az))
    se = float(np.sqrt(np.mean(r ** 2)) / (spread * np.sqrt(n_eff))) if spread > 0 else float("inf")
    (m1,), _ = _reject_and_fit((GRAVITY_M_S2 + az_m_s2)[:, None], fz_n)
    return ForceLineFit(float(a), float(b), se, spread, int(keep.sum()), float(m1), samples_per_window)


def measure_body_mass(clip: Clip, com_m: np.ndarray, measured_on: str = "clip") -> BodyMass:
    """Body mass (kg) from the plates over the seat-free frames, checked against the markers.

    ``com_m`` (T,3) is the marker model's COM (m) at any total mass, not yet smoothed (see
    :func:`marker_com_m`): it is differentiated with the same filter that smooths the plate force.
    ``measured_on`` says what ``clip`` is ('clip', or 'recording' when rises are cut from it).
    """
    if not clip.plates:
        return BodyMass(None, "default", notes=("the clip has no force plates",), measured_on=measured_on)
    window = int(round(SG_WINDOW_S * clip.rate_hz)) | 1
    if clip.n_frames <= window:
        return BodyMass(None, "default", notes=(f"the clip is too short ({clip.n_frames} frames) to "
                                                "differentiate the COM",), measured_on=measured_on)
    mask, why_none = seat_free_frames(clip)
    force_n, _, beyond = plate_wrench_at_markers(clip)
    az = vertical_acceleration(com_m, clip.rate_hz)
    mask &= ~beyond & np.isfinite(az) & np.isfinite(force_n[:, 2])
    need = int(np.ceil(MIN_SEAT_FREE_WINDOWS * SG_WINDOW_S * clip.rate_hz))
    if why_none is not None or mask.sum() < need:
        why = why_none or (f"only {int(mask.sum())} frames have the seat free and the plates loaded "
                           f"({need} needed)")
        return BodyMass(None, "default", int(mask.sum()), notes=(why,), measured_on=measured_on)
    fit = fit_force_line(force_n[mask, 2], az[mask], SG_WINDOW_S * clip.rate_hz)
    where = "with the chair plate unloaded" if clip.plate("chair") is not None else "standing"
    return _judged(fit, where, measured_on)


def _inertial_mass_known(fit: ForceLineFit) -> bool:
    """Whether a_z spreads enough, for long enough, that B is measured (see the thresholds)."""
    static = fit.a_n / GRAVITY_M_S2
    return fit.az_std_m_s2 >= MIN_AZ_STD_M_S2 and fit.b_se_kg <= MAX_INERTIAL_SE_FRACTION * abs(static)


def _why_unchecked(fit: ForceLineFit) -> str:
    if fit.az_std_m_s2 < MIN_AZ_STD_M_S2:
        return (f"the COM's vertical acceleration over the {fit.n_kept} frames spreads only "
                f"{fit.az_std_m_s2:.2f} m/s² (a static trial; {MIN_AZ_STD_M_S2} m/s² needed)")
    return (f"{fit.n_kept} frames ({fit.n_kept / fit.samples_per_window:.1f} derivative windows) measure "
            f"the inertial mass only to {fit.b_kg:.0f} ± {fit.b_se_kg:.0f} kg")


def _judged(fit: ForceLineFit, where: str, measured_on: str) -> BodyMass:
    """The fit as a :class:`BodyMass`: accepted, accepted unchecked, or refused with both numbers."""
    static = fit.a_n / GRAVITY_M_S2
    known = _inertial_mass_known(fit)
    common = dict(n_frames=fit.n_kept, static_mass_kg=static, inertial_mass_kg=fit.b_kg if known else None,
                  measured_on=measured_on)
    if known:
        if abs(fit.b_kg - static) > MAX_INERTIAL_MISMATCH * abs(static):
            return BodyMass(None, "default", **common, notes=(
                f"the plates give {static:.1f} kg {where} but the markers' COM acceleration implies "
                f"{fit.b_kg:.0f} kg (more than {MAX_INERTIAL_MISMATCH:.0%} apart); give the body mass "
                "(--mass-kg)",))
        mass, source, notes = static, "force_dynamic", ()
    else:
        # Without a spread of a_z the line's intercept is not conditioned: take F_z = m (g + a_z).
        mass = static if fit.az_std_m_s2 >= MIN_AZ_STD_M_S2 else fit.mass_one_parameter_kg
        source = "force_static"
        notes = (f"body mass {mass:.1f} kg from the plates alone, not checked against the markers: "
                 f"{_why_unchecked(fit)}",)
    lo, hi = PLAUSIBLE_MASS_KG
    if not lo <= mass <= hi:
        return BodyMass(None, "default", **common, notes=notes + (
            f"the plates give {mass:.1f} kg {where}, outside {lo:.0f}-{hi:.0f} kg; give the body mass "
            "(--mass-kg)",))
    return BodyMass(float(mass), source, **common, notes=notes)


def marker_com_m(joint_centres_m: dict[str, np.ndarray], segments: tuple[Segment, ...] = DE_LEVA) -> np.ndarray:
    """(T,3) whole-body COM (m) of the segment table from the joint centres, unsmoothed.

    Only the mass fractions weigh the segments, so no body mass is needed.
    """
    fractions = np.array([s.mass_fraction for s in segments])
    com = np.zeros_like(joint_centres_m[segments[0].proximal])
    for f, s in zip(fractions / fractions.sum(), segments):
        prox, dist = joint_centres_m[s.proximal], joint_centres_m[s.distal]
        com += f * (prox + s.com_fraction * (dist - prox))
    return com


def recording_body_mass(recording: Clip, segments: tuple[Segment, ...] = DE_LEVA) -> BodyMass | None:
    """The body mass measured over a whole recording (every rise's standing), for the rises cut
    from it: one rise of a sit-stand-sit recording keeps well under a second of standing. None
    where the markers give no COM over the recording."""
    try:
        jc = joint_centres(recording)
    except InputError:
        return None
    com = marker_com_m(jc, segments)
    if not np.any(np.all(np.isfinite(com), axis=1)):
        return None
    return measure_body_mass(recording, com, measured_on="recording")
