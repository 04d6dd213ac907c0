"""The paper's figures 6 and 7 from a ``SimResult``, as PNG files (matplotlib, Agg backend).

Fig. 6: COM and COP x against time (human, planned, simulated COM and the simulated foot COP), with
seat-off marked. Fig. 7: the COM path in the sagittal x-z plane as the robot would estimate it with
the identified and with the CAD mass parameters (and the true COM), with a dot at seat-off.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: never open a window, never need a display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from solvers.sim.outcome import SimResult  # noqa: E402


def figure_paths(path: Path | str) -> tuple[Path, Path]:
    """``out.png`` -> (``out_fig6.png``, ``out_fig7.png``)."""
    p = Path(path)
    stem = p.with_suffix("") if p.suffix.lower() == ".png" else p
    return stem.with_name(stem.name + "_fig6.png"), stem.with_name(stem.name + "_fig7.png")


def plot_com_cop_x(result: SimResult, path: Path | str, title: str = "") -> Path:
    """Fig. 6: x (m) of COM and COP against time (s)."""
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
    t = result.time_s
    if result.com_human_m is not None:
        ax.plot(t, result.com_human_m[:, 0], color="0.5", lw=1.5, label="human COM")
    ax.plot(t, result.com_planned_m[:, 0], "--", color="tab:blue", lw=1.5, label="planned COM")
    ax.plot(t, result.com_true_m[:, 0], color="tab:blue", lw=2, label="simulated COM")
    inside = result.cop_inside_1cm_fraction
    cop_label = "simulated COP" if inside is None else f"simulated COP (>= 1 cm inside {inside:.0%} of the stance)"
    ax.plot(t, result.cop_m[:, 0], color="tab:red", lw=1, label=cop_label)
    if result.seat_off_s is not None:
        ax.axvline(result.seat_off_s, color="k", lw=1, label=f"seat-off {result.seat_off_s:.2f} s")
    ax.axvline(result.planned_seat_off_s, color="k", ls=":", lw=1, label="human seat-off")
    if result.fell and result.fall_s is not None:
        ax.axvline(result.fall_s, color="tab:red", ls="--", lw=1, label=f"fall ({result.fall_reason})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("x (m)")
    ax.set_title((title or "COM and COP, forward direction (paper fig. 6)") + _effects(result))
    return _finish(fig, ax, path)


def plot_sagittal_com(result: SimResult, path: Path | str, title: str = "") -> Path:
    """Fig. 7: COM path x-z (m), identified vs CAD estimate, with a dot at seat-off."""
    fig, ax = plt.subplots(figsize=(6, 5), dpi=110)
    series = (("identified-model COM", result.com_fk_identified_m, "tab:green", "-"),
              ("CAD-model COM", result.com_fk_cad_m, "tab:orange", "-"),
              ("true COM", result.com_true_m, "0.3", ":"))
    i_off = None
    if result.seat_off_s is not None and result.time_s.size:
        i_off = int(np.clip(np.searchsorted(result.time_s, result.seat_off_s), 0, result.time_s.size - 1))
    for label, com, color, ls in series:
        ax.plot(com[:, 0], com[:, 2], ls, color=color, lw=2 if ls == "-" else 1, label=label)
        if i_off is not None:
            ax.plot(com[i_off, 0], com[i_off, 2], "o", color=color, ms=7)
    ax.plot(result.com_planned_m[:, 0], result.com_planned_m[:, 2], "--", color="tab:blue", lw=1,
            label="planned COM")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title or "COM path in the sagittal plane (paper fig. 7); dot: seat-off")
    return _finish(fig, ax, path)


def _effects(result: SimResult) -> str:
    """The real-robot effects the run was played with, for the title ("" for the ideal PD)."""
    delay, noise = result.extra.get("delay_ms", 0.0), result.extra.get("noise", 0.0)
    parts = ([f"delay {delay:g} ms"] if delay else []) + (
        [f"noise {noise:g} (seed {result.extra.get('seed', 0)})"] if noise else [])
    return f" [{', '.join(parts)}]" if parts else ""


def _finish(fig, ax, path: Path | str) -> Path:
    """Grid, legend and layout shared by both figures; writes the PNG and closes the figure."""
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    from solvers.session.outputs import save_figure

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        return save_figure(fig, out)
    finally:
        plt.close(fig)


def save_figures(result: SimResult, path: Path | str, title: str = "") -> list[Path]:
    """Both figures next to ``path`` (see ``figure_paths``)."""
    f6, f7 = figure_paths(path)
    return [plot_com_cop_x(result, f6, title), plot_sagittal_com(result, f7, title)]
