"""What the page tells the user about the session: the clip's notes, the last solve's notes, the
warnings and errors waiting to be shown, why the IK or a session's saved results could not be used;
and the studio's own words for the human model, the body mass and the alignment.

The words come from fields (``HumanEstimate.mass_source``, ``Alignment.scale``), never from parsing
what a solver wrote.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from solvers.human.segment_model import HumanEstimate

# Robot-to-human leg-length ratios outside this band mean a marker or model problem more often
# than a person that size (the CB robot is about an adult's size).
PLAUSIBLE_SCALE = (0.7, 1.45)


@dataclass
class Messages:
    """The session's messages; the app drains ``warnings`` and ``errors`` into notifications."""

    clip_notes: list[str] = field(default_factory=list)  # what loading and aligning this clip said
    recording_notes: list[str] = field(default_factory=list)  # the clip's own, without the alignment's
    solve_notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  # things the user should know
    errors: list[str] = field(default_factory=list)  # failures the user must see
    ik_error: str | None = None  # why the IK could not be built on this alignment
    # Why a loaded session's saved results were not used (a refused or stale sidecar), if so.
    results_refused: str | None = None

    def new_recording(self, notes: list[str]) -> None:
        """A new rise is on screen, with what reading and preparing it said."""
        self.clip_notes = notes
        self.recording_notes = list(notes)

    def back_to_recording(self) -> None:
        """The alignment's notes go (the robot changed): the recording's own stay."""
        self.clip_notes = list(self.recording_notes)

    def with_alignment(self, notes: list[str]) -> None:
        """The recording's own notes, then what this alignment says now (not what an earlier
        alignment of the same clip said)."""
        fresh = list(self.recording_notes)
        for n in notes:
            if n not in fresh:
                fresh.append(n)
        self.clip_notes = fresh


def alignment_notes(scale: object, seat_m: float, own_seat_m: float, placed: bool,
                    chair_given: bool, chair_tolerance_m: float) -> list[str]:
    """What the page says about an alignment: an implausible robot-to-human ``scale``, and a seat
    (``seat_m``) other than the robot's own chair (``own_seat_m``), both in m."""
    notes = []
    if isinstance(scale, (int, float)) and not PLAUSIBLE_SCALE[0] <= scale <= PLAUSIBLE_SCALE[1]:
        notes.append(f"the robot-to-human scale is {scale:.2f}, outside the usual "
                     f"{PLAUSIBLE_SCALE[0]:.2f}-{PLAUSIBLE_SCALE[1]:.2f}: check the leg markers, or set "
                     "the scale by hand in the Align tab")
    if placed and abs(seat_m - own_seat_m) >= chair_tolerance_m:
        whose = "as set in the Align tab" if chair_given else "the human's chair scaled to it"
        notes.append(f"the robot sits on a {seat_m:.3f} m seat, {whose} (its own chair is {own_seat_m:.3f} m)")
    return notes


def body_mass_note(human: HumanEstimate | None) -> str:
    """The human's body mass and where it came from, in words."""
    if human is None:
        return ""
    mass, source = float(human.mass_kg), getattr(human, "mass_source", "")
    if source == "argument":
        return f"body mass {mass:.1f} kg, as given"
    if source == "plates":
        how = (getattr(human, "mass_measurement", None) or {}).get("source")
        checked = "checked" if how == "force_dynamic" else "not checked"
        return f"body mass {mass:.1f} kg from the force plates ({checked} against the markers)"
    return f"body mass {mass:.0f} kg by default: the force data measure none (see the notes)"


def human_note(human: HumanEstimate | None) -> str:
    """Whether the human model's segment scaling can be trusted, in words."""
    if human is None:
        return ""
    trusted = getattr(human, "scaling_trusted", None)
    if trusted is None:
        return "human COM from average segment masses (de Leva); scaling not checked"
    if trusted:
        return "human COM from de Leva segments, scaled to match the measured COP (scaling trusted)"
    why = getattr(human, "scaling_untrusted_reason", None) or "no reason given"
    return f"human COM from unscaled de Leva segments: the scaling was not trusted ({why})"
