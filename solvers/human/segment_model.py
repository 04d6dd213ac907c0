"""Human skeletal model: joint centres from markers, de Leva (1996) segment inertias, whole-body COM,
simulated COP (multibody ZMP) and automatic mass scaling against the measured COP.

All positions in metres in the clip's world frame (Z up, X forward, Y left; floor at z=0).

:func:`estimate_human` ties the parts together: the segment table (:mod:`solvers.human.segments`),
the joint centres (:mod:`solvers.human.skeleton`), the segments' ground-wrench terms and the
simulated COP (:mod:`solvers.human.segment_dynamics`), the Newton check
(:mod:`solvers.human.newton_check`), the body mass (:mod:`solvers.human.body_mass`) and the mass
scaling (:mod:`solvers.human.mass_scaling`).
"""
from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.errors import InputError
from solvers.human.body_mass import given_mass, marker_com_m, measure_body_mass, recording_body_mass
from solvers.human.clip import MAX_MARKER_COORD_M, Clip, cop_from_wrench
from solvers.human.mass_scaling import ScaleFit, cop_rms, fit_mass_scale, scaling_verdict
from solvers.human.newton_check import (com_vs_grf_integral_rms_m, newton_residual_n, residual_force_rms_pct_bw,
                                        standing_window, whole_body_on_plates)
from solvers.human.segment_dynamics import com_and_cop, plate_wrench_at_markers, segment_terms
from solvers.human.segments import DE_LEVA, Segment, group_index, segment_masses
from solvers.human.skeleton import SKELETON_EDGES, joint_centres

log = logging.getLogger(__name__)

GRAVITY = GRAVITY_M_S2
FIT_COM_OFFSET = True
DEFAULT_MASS_KG = 70.0


@dataclass
class HumanEstimate:
    """Result of :func:`estimate_human`, at the clip's marker rate."""

    time_s: np.ndarray
    com_m: np.ndarray  # (T,3)
    cop_sim_m: np.ndarray  # (T,3), z = 0
    cop_measured_m: np.ndarray  # (T,3), NaN where no valid measurement
    valid_cop_mask: np.ndarray  # (T,) frames used for the COP fit and RMS
    joint_centres: dict[str, np.ndarray]
    skeleton_edges: list[tuple[str, str]]
    mass_kg: float
    mass_source: str  # 'argument' | 'plates' | 'default'
    segment_masses_kg: dict[str, float]
    mass_scale: dict[str, float]  # per scaling group
    cop_rms_m: float
    cop_rms_before_scaling_m: float
    com_before_scaling_m: np.ndarray
    cop_fit_frames: str  # 'all' (chair + feet plates) | 'after_seat_off' | 'none'
    segments: tuple[Segment, ...] = field(default=DE_LEVA)
    # Newton check: m (c'' + g) against the plates wherever the whole body stands on them.
    newton_mask: np.ndarray | None = None  # (T,) frames of the check
    residual_force_rms_pct_bw: float = float("nan")
    residual_force_rms_before_scaling_pct_bw: float = float("nan")
    com_vs_grf_integral_rms_m: float = float("nan")
    grf_integral_window_s: tuple[float, float] | None = None
    # None when scaling was off; False with a reason when the fitted factors were not applied.
    scaling_trusted: bool | None = None
    scaling_untrusted_reason: str | None = None
    mass_scale_fitted: dict[str, float] | None = None  # what the fit returned, applied only if trusted
    total_mass_factor_fitted: float | None = None
    com_offset_m: np.ndarray = field(default_factory=lambda: np.zeros(2))  # horizontal shift applied
    # What the user should know about the body mass (the warnings logged), and the force-data
    # measurement behind it (solvers.human.body_mass.BodyMass.to_json()).
    mass_notes: tuple[str, ...] = ()
    mass_measurement: dict | None = None


def _check_model_inputs(clip: Clip) -> None:
    """Refuse, naming the marker, a clip whose landmark markers hold no usable sample.

    Non-finite or absurd samples of the other markers become gaps (NaN, invalid), as the readers do.
    """
    name = Path(clip.source).name or "clip"
    if not (np.isfinite(clip.rate_hz) and clip.rate_hz > 0):
        raise InputError(f"{name}: marker rate {clip.rate_hz} is not a positive number")
    for landmark, j in clip.landmarks.items():
        xyz = clip.markers[:, j, :]
        with np.errstate(invalid="ignore"):
            ok = np.all(np.isfinite(xyz) & (np.abs(xyz) <= MAX_MARKER_COORD_M), axis=1)
        if ok.sum() < 2:
            label = clip.labels[j] if j < len(clip.labels) else landmark
            raise InputError(f"{name}: marker {label!r} ({landmark}) has {int(ok.sum())} usable samples "
                             f"in {clip.n_frames} frames (empty, NaN, infinite or absurd); the human model "
                             f"needs it")
        if not ok.all():
            clip.markers[~ok, j, :] = np.nan
            if clip.valid.shape == clip.markers.shape[:2]:
                clip.valid[~ok, j] = False


def _check_joint_centres(clip: Clip, jc: dict[str, np.ndarray]) -> None:
    bad = [k for k, v in jc.items() if not np.all(np.isfinite(v))]
    if bad:
        raise InputError(f"{Path(clip.source).name or 'clip'}: the markers give no joint centre for "
                         f"{', '.join(bad)} (coincident or degenerate markers)")


def _body_mass(clip: Clip, jc: dict[str, np.ndarray], segments: tuple[Segment, ...],
               recording: Clip | None) -> tuple[float, str, tuple[str, ...], dict]:
    """Body mass (kg) from the force data (see :mod:`solvers.human.body_mass`), its source
    ('plates' or 'default'), the warnings logged about it and the measurement's record.

    ``recording`` is the whole recording ``clip`` was cut from: its rises' standing together measure
    the mass better than one rise's second of it.
    """
    measured = recording_body_mass(recording, segments) if recording is not None else None
    if measured is None:
        measured = measure_body_mass(clip, marker_com_m(jc, segments))
    notes = list(measured.notes)
    if measured.mass_kg is None:
        why = "; ".join(notes) or "nothing measurable"
        notes = [f"no body mass given and none measurable from the force data ({why}); "
                 f"using {DEFAULT_MASS_KG:.0f} kg"]
    for note in notes:
        log.warning("%s", note)
    if measured.mass_kg is None:
        return DEFAULT_MASS_KG, "default", tuple(notes), measured.to_json()
    return measured.mass_kg, "plates", tuple(notes), measured.to_json()


def estimate_human(clip: Clip, mass_kg: float | None = None, scale: bool = True,
                   segments: tuple[Segment, ...] = DE_LEVA, mass_recording: Clip | None = None
                   ) -> HumanEstimate:
    """COM, simulated COP and (optionally) COP-fitted segment masses for a clip.

    ``mass_kg`` None measures the body mass from the force data (``F_z = m (g + a_z)`` wherever the
    seat carries nothing), over ``mass_recording`` if given (the recording ``clip`` was cut from),
    else over ``clip``; 70 kg where nothing is measurable, with a warning that says why.

    COP frames: with a chair plate and a feet plate, the combined COP of both on every loaded frame;
    with feet plates only, frames from seat-off + 0.05 s on (before that the chair carries load
    nobody measures).
    """
    _check_model_inputs(clip)
    jc = joint_centres(clip)
    _check_joint_centres(clip, jc)
    terms = segment_terms(jc, clip.rate_hz, segments)
    if mass_kg is None:
        mass_kg, source, mass_notes, measurement = _body_mass(clip, jc, segments, mass_recording)
    else:
        source, mass_notes, measurement = "argument", (), given_mass(mass_kg).to_json()
    if mass_kg <= 0:
        raise InputError(f"body mass must be positive, got {mass_kg}")
    t = clip.time_s
    cop_meas = np.full((clip.n_frames, 3), np.nan)
    force_meas = np.full((clip.n_frames, 3), np.nan)
    mask = np.zeros(clip.n_frames, dtype=bool)
    newton_mask = np.zeros(clip.n_frames, dtype=bool)
    fit_frames = "none"
    if clip.plates:
        force_meas, moment_meas, beyond = plate_wrench_at_markers(clip)
        cop_meas = cop_from_wrench(force_meas, moment_meas, min_force_n=50.0)
        cop_meas[beyond] = np.nan
        newton_mask, fit_frames = whole_body_on_plates(clip, beyond)
        mask = newton_mask & np.all(np.isfinite(cop_meas[:, :2]), axis=1) & (
            force_meas[:, 2] > 0.2 * mass_kg * GRAVITY)
    groups, _ = group_index(segments)
    masses0 = segment_masses(mass_kg, np.ones(len(groups)), segments)
    com0, cop0 = com_and_cop(terms, masses0)
    rms0 = cop_rms(cop0, cop_meas, mask)
    res0 = residual_force_rms_pct_bw(newton_residual_n(terms, masses0, force_meas), newton_mask, mass_kg)
    fit: ScaleFit | None = None
    trusted: bool | None = None
    reason: str | None = "scaling off"
    if scale:
        if mask.sum() > 10:
            fit = fit_mass_scale(terms, mass_kg, cop_meas, mask, segments, force_meas_n=force_meas,
                                 newton_mask=newton_mask, fit_total_mass=source == "plates",
                                 fit_offset=FIT_COM_OFFSET)
            fitted = segment_masses(mass_kg * fit.total_mass_factor, fit.factors, segments)
            cop_fitted = com_and_cop(terms, fitted)[1] + np.append(fit.com_offset_m, 0.0)
            reason = scaling_verdict(fit, groups, rms0, cop_rms(cop_fitted, cop_meas, mask))
        else:
            reason = f"too few frames with a measured COP to fit ({int(mask.sum())})"
        trusted = reason is None
    # Untrusted factors stand in for something the model lacks: keep the table's masses instead.
    x = fit.factors if trusted else np.ones(len(groups))
    body_mass = mass_kg * fit.total_mass_factor if trusted else mass_kg
    masses = segment_masses(body_mass, x, segments)
    offset = np.append(fit.com_offset_m, 0.0) if trusted else np.zeros(3)
    com, cop = com_and_cop(terms, masses)
    com, cop = com + offset, cop + offset
    rms = cop_rms(cop, cop_meas, mask)
    res = residual_force_rms_pct_bw(newton_residual_n(terms, masses, force_meas), newton_mask, body_mass)
    window = standing_window(clip, newton_mask)
    return HumanEstimate(
        time_s=t, com_m=com, cop_sim_m=cop, cop_measured_m=cop_meas, valid_cop_mask=mask,
        joint_centres=jc, skeleton_edges=list(SKELETON_EDGES), mass_kg=float(body_mass), mass_source=source,
        segment_masses_kg={s.name: float(m) for s, m in zip(segments, masses)},
        mass_scale={g: float(v) for g, v in zip(groups, x)},
        cop_rms_m=rms, cop_rms_before_scaling_m=rms0, com_before_scaling_m=com0,
        cop_fit_frames=fit_frames, segments=segments,
        newton_mask=newton_mask,
        residual_force_rms_pct_bw=res,
        residual_force_rms_before_scaling_pct_bw=res0,
        com_vs_grf_integral_rms_m=com_vs_grf_integral_rms_m(com, force_meas, body_mass, clip.rate_hz, window),
        grf_integral_window_s=(float(t[window][0]), float(t[window][-1])) if window.any() else None,
        scaling_trusted=trusted,
        scaling_untrusted_reason=None if trusted else reason,
        mass_scale_fitted=None if fit is None else {g: float(v) for g, v in zip(groups, fit.factors)},
        total_mass_factor_fitted=None if fit is None else fit.total_mass_factor,
        com_offset_m=offset[:2].copy(),
        mass_notes=mass_notes, mass_measurement=measurement,
    )

def com_error_rms(com_m: np.ndarray, truth_m: np.ndarray) -> float:
    """RMS of the 3-D distance between two COM tracks (m), over frames where both are finite."""
    n = min(len(com_m), len(truth_m))
    d = com_m[:n] - truth_m[:n]
    ok = np.all(np.isfinite(d), axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(np.sqrt(np.mean(np.sum(d[ok] ** 2, axis=1))))
