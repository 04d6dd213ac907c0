"""`sts-studio human CLIP`: human COM and simulated COP from a demonstration clip.

Prints frames, rates, body mass, events, the COP fit (simulated vs measured COP, before and after the
automatic mass scaling) and, when a ``<clip stem>_truth.npz`` lies beside the clip, the COM error
against that truth.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from studio.cli import add_json_flag


EPILOG = """\
Reads the clip (C3D, or TRC with an optional OpenSim GRF .mot), fits a 15-segment de Leva model to the
markers, computes the COM and the simulated COP (multibody ZMP), and scales segment masses (within
+-30 %) until the simulated COP matches the measured combined COP and Newton's m (c'' + g) = sum F
holds wherever the whole body stands on plates (the total mass from the plates may move +-5 %, and
the whole model may shift up to 3 cm horizontally, com_offset_m, to absorb marker-placement bias).
With a feet plate only, both use frames after seat-off. residual_force_rms_pct_bw is that Newton
residual in % of body weight; com_vs_grf_integral_rms_m compares the COM with the ground force
integrated twice over 0.75 s of standing. scaling_trusted is false (with scaling_untrusted_reason)
when a factor sits at its bound or the COP does not improve by 2 %: the model then keeps the de Leva
masses, mass_scale is null and the rejected factors appear as mass_scale_untrusted.
Without --mass-kg the body mass comes from the force data: F_z = m (g + a_z), with a_z the marker
model's COM acceleration, over the frames where the seat carries nothing (chair plate unloaded, or
the pelvis above mid-way between sitting and standing); mass_measurement holds the fit (static mass
A/g and inertial mass B of F_z = A + B a_z), and mass_notes why a value was refused or unchecked.
With --rise the whole recording measures it. A <clip stem>_truth.npz beside the clip adds the COM
error.

examples:
  sts-studio human assets/clips/sts_natural.c3d --json
  sts-studio human assets/clips/sts_elderly.c3d --plot /tmp/elderly_com.png
  sts-studio human ../shared/data/real/labval_sts_5cycles.trc --rise 2 --mass-kg 72 --json
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "human", help="estimate the human COM and simulated COP from a clip (C3D or TRC)",
        description="Human COM and simulated COP from a demonstration clip (paper III).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("clip", help="a .c3d file, or a .trc file (with --mot for force plates)")
    p.add_argument("--mot", help="OpenSim GRF .mot file to go with a .trc")
    p.add_argument("--mass-kg", type=float,
                   help="body mass (default: from the force plates, F_z = m (g + a_z) wherever the seat "
                        "carries nothing; 70 kg, with a warning saying why, where nothing is measurable)")
    p.add_argument("--marker-set", help="marker-set name (default: best match among assets/markersets)")
    p.add_argument("--rise", type=int, help="analyse only the i-th rise of a multi-cycle recording (0-based)")
    p.add_argument("--no-scale", action="store_true", help="keep de Leva masses (no COP fit)")
    p.add_argument("--plot", metavar="FILE.png",
                   help="write COM and COP plots here (.png, .pdf or .svg); an existing file is kept as "
                   "FILE.png.bak unless --force")
    p.add_argument("--force", action="store_true", help="replace an existing --plot without a .bak")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from solvers.human.body_mass import check_given_mass_kg
    from solvers.human.loading import load_clip
    from solvers.human.events import select_rise, split_rises
    from solvers.human.segment_model import com_error_rms, estimate_human

    from solvers.session.outputs import PLOT_SUFFIXES, check_output_path

    check_given_mass_kg(args.mass_kg)
    truth = Path(args.clip).with_name(Path(args.clip).stem + "_truth.npz")
    plot = None
    if args.plot:
        inputs = [Path(args.clip), truth] + ([Path(args.mot)] if args.mot else [])
        plot = check_output_path(args.plot, what="--plot", inputs=inputs, suffixes=PLOT_SUFFIXES)
    clip = load_clip(args.clip, mot_path=args.mot, marker_set=args.marker_set)
    rises = split_rises(clip)
    recording = None
    if args.rise is not None:
        # One rise keeps under a second of standing: the whole recording measures the mass.
        recording, clip = clip, select_rise(clip, args.rise)
    est = estimate_human(clip, mass_kg=args.mass_kg, scale=not args.no_scale, mass_recording=recording)
    out: dict[str, Any] = {
        "clip": str(args.clip),
        "marker_set": clip.marker_set,
        "frames": clip.n_frames,
        "rate_hz": clip.rate_hz,
        "duration_s": clip.duration_s,
        "plates": {p.name: p.role for p in clip.plates},
        "rises": len(rises),
        "mass_kg": est.mass_kg,
        "mass_source": est.mass_source,
        "mass_notes": list(est.mass_notes),
        "mass_measurement": est.mass_measurement,
        "onset_s": clip.events.get("onset"),
        "seat_off_s": clip.events.get("seat_off"),
        "end_of_rise_s": clip.events.get("end_of_rise"),
        "cop_fit_frames": est.cop_fit_frames,
        "cop_valid_frames": int(est.valid_cop_mask.sum()),
        "cop_rms_m": est.cop_rms_m,
        "cop_rms_before_scaling_m": est.cop_rms_before_scaling_m,
        "com_rise_m": float(np.nanmax(est.com_m[:, 2]) - np.nanmin(est.com_m[:, 2])),
        "residual_force_rms_pct_bw": _num(est.residual_force_rms_pct_bw),
        "residual_force_rms_before_scaling_pct_bw": _num(est.residual_force_rms_before_scaling_pct_bw),
        "newton_frames": int(est.newton_mask.sum()) if est.newton_mask is not None else 0,
        "com_vs_grf_integral_rms_m": _num(est.com_vs_grf_integral_rms_m),
        "grf_integral_window_s": est.grf_integral_window_s,
        "com_offset_m": [float(v) for v in est.com_offset_m],
        "scaling_trusted": est.scaling_trusted,
        "scaling_untrusted_reason": est.scaling_untrusted_reason,
        # Factors that were not applied are no result: they appear only under a name that says so.
        "mass_scale": est.mass_scale if est.scaling_trusted else None,
    }
    if est.scaling_trusted is False and est.mass_scale_fitted is not None:
        out["mass_scale_untrusted"] = est.mass_scale_fitted
        out["total_mass_factor_untrusted"] = est.total_mass_factor_fitted
    if truth.is_file() and args.rise is None:
        com_true, note = read_truth_com(truth, clip.n_frames)
        if com_true is not None:
            out["com_error_rms_m"] = com_error_rms(est.com_m, com_true)
            out["com_error_rms_before_scaling_m"] = com_error_rms(est.com_before_scaling_m, com_true)
        else:
            print(f"note: {note}", file=sys.stderr)
            out["truth_note"] = note
    if plot is not None:
        from solvers.session.outputs import keep_backup

        keep_backup(plot, force=args.force)
        out["plot"] = str(_plot(est, clip, plot))
    return out


def read_truth_com(path: Path, n_frames: int) -> tuple[np.ndarray | None, str]:
    """The true COM (n_frames, 3) m of a ``<clip>_truth.npz``, or None and why it is not used.

    The file is optional and only adds a figure, so a bad one is a note, never a failure.
    """
    try:
        with np.load(path, allow_pickle=False) as t:
            com_true = np.asarray(t["com_m"], dtype=float)
    except KeyError:
        return None, f"{path.name} has no com_m array; no COM error against the truth"
    except Exception as exc:  # noqa: BLE001 - a truncated zip, a pickle, not an npz at all: all a note
        return None, f"{path.name} is not a readable truth file ({type(exc).__name__}); no COM error"
    if com_true.shape != (n_frames, 3) or not np.isfinite(com_true).all():
        return None, (f"{path.name}: com_m has shape {com_true.shape}, not ({n_frames}, 3) finite values; "
                      "no COM error against the truth")
    return com_true, ""


def _num(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _plot(est, clip, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = est.time_s
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    axes[0].plot(t, est.com_m[:, 0], label="COM x")
    axes[0].plot(t, est.cop_sim_m[:, 0], label="simulated COP x", alpha=0.8)
    axes[0].plot(t, est.cop_measured_m[:, 0], label="measured COP x", alpha=0.8)
    axes[0].set_ylabel("x (m)")
    axes[1].plot(t, est.com_m[:, 2], label="COM z")
    axes[1].set_ylabel("z (m)")
    err = np.linalg.norm(est.cop_sim_m[:, :2] - est.cop_measured_m[:, :2], axis=1)
    axes[2].plot(t, np.where(est.valid_cop_mask, err, np.nan), label="|COP sim - measured|")
    axes[2].set_ylabel("COP error (m)")
    axes[2].set_xlabel("time (s)")
    for name, ts in clip.events.items():
        for ax in axes:
            ax.axvline(ts, color="grey", lw=0.8, ls="--")
        axes[0].text(ts, axes[0].get_ylim()[1], name, fontsize=7, va="top")
    for ax in axes:
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{Path(clip.source).name}: COM and COP")
    fig.tight_layout()
    from solvers.session.outputs import save_figure

    try:
        return save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)
