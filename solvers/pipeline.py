"""The one place that chains the pipeline's steps for one recording on one robot.

    recording -> rise (the clip as planned, the human COM) -> placement (the robot on the plan's
    chair, the alignment) -> retarget (COM plan and IK) -> simulation

Each step is a function of what comes before it and of its own settings. ``Pipeline`` keeps each
step's result: the rise and the placement until a setting upstream of them changes (every ``set_*``
clears only what lies downstream, so a weight change never re-fits the human and a new scale never
reloads the clip), and the solve, the simulation and the compare arms under the key of the inputs
they were computed from (``solvers.kept_results``), valid while that key is the current one.
The free functions are the same steps without the cache, for one-shot callers (CLI, tests).

``run_arms`` runs the paper's ablation (identified COM, CAD COM, markers only) on one rise and
placement; the CLI's ``batch``, the studio's compare view and its batch tab all use it, so the
arms are planned on the same chair and the same alignment and differ only in what they say.

Heavy libraries (placo, pinocchio, MuJoCo) load inside the functions that use them: importing
this module costs nothing, so the studio and the CLI parser can name its types.
"""
from __future__ import annotations

import dataclasses
import logging
import threading
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from solvers.errors import InputError
from solvers.kept_results import (ArmResult, Kept, Simulation, SolvedClip, StepKey, current, placement_key,
                                  settings_json)
from solvers.robot.description import RobotDescription
from solvers.robot.registry import DEFAULT_ROBOT, load_robot
from solvers.settings import AlignmentSettings, IKSettings, SimSettings

if TYPE_CHECKING:
    from solvers.human.clip import Clip
    from solvers.human.segment_model import HumanEstimate
    from solvers.retarget.alignment import Alignment
    from solvers.retarget.retargeter import Retargeter, RetargetResult
    from solvers.sim.outcome import SimResult

Progress = Callable[[float, float], None]
log = logging.getLogger(__name__)

# A seat-off this early means the recording starts as the person leaves the seat.
EARLY_SEAT_OFF_S = 0.05
# Past this the robot sits on the human's chair, scaled, instead of its own. Closer than this the
# settle on a re-posed chair moves the seat about as much as it would gain.
CHAIR_MISMATCH_TOLERANCE_M = 0.01

# The paper's ablation: what each arm changes against the identified-COM plan.
ARMS: dict[str, dict[str, str]] = {
    "identified": {"mass_model": "identified", "com_mode": "3d"},
    "cad": {"mass_model": "cad", "com_mode": "3d"},
    "markers": {"mass_model": "identified", "com_mode": "off"},
}


# ----------------------------------------------------------------------------------------------
# The steps


@dataclass(frozen=True)
class Recording:
    """A recording as loaded, and how many rises it holds (counted when first asked)."""

    clip: Clip
    path: Path | None = None
    mot_path: Path | None = None

    @cached_property
    def n_rises(self) -> int:
        from solvers.human.events import split_rises

        try:
            return max(1, len(split_rises(self.clip)))
        except InputError:
            return 1

    def check_rise(self, rise_index: int | None) -> int | None:
        """The rise index a request means: None for a single-rise recording, 0 by default."""
        if self.n_rises <= 1:
            return None
        rise_index = 0 if rise_index is None else int(rise_index)
        if not 0 <= rise_index < self.n_rises:
            name = self.path.name if self.path is not None else "the recording"
            raise InputError(f"{name}: rise {rise_index} does not exist (rises 0-{self.n_rises - 1})")
        return rise_index


def load_recording(path: str | Path, mot_path: str | Path | None = None) -> Recording:
    from solvers.human.loading import load_clip

    mot = None if mot_path is None else Path(mot_path)
    return Recording(load_clip(path, mot_path=mot), Path(path), mot)


@dataclass(frozen=True)
class Rise:
    """One rise as the plan uses it (with a seated lead-in if it needed one) and its human COM."""

    clip: Clip
    human: HumanEstimate
    rise_index: int | None
    notes: tuple[str, ...] = ()  # what the user should know about the recording's timing


def prepare_rise(full: Clip, rise_index: int | None = None, lead_in: bool = True,
                 mass_kg: float | None = None) -> Rise:
    """Cut the rise, refuse a clip that holds none, add the lead-in and estimate the human.

    ``mass_kg`` is the person's body mass if the user gives it; None measures it from the force
    data, over the whole recording when the rise is cut from a longer one."""
    from solvers.human.events import only_rise, select_rise
    from solvers.human.segment_model import estimate_human
    from solvers.retarget.lead_in import prepared_rise

    notes = []
    if rise_index is None:
        cut = only_rise(full)
        if cut is not None:
            clip, note = cut
            notes.append(note)
        else:
            clip = full
    else:
        clip = select_rise(full, rise_index)
    seat_off = clip.events.get("seat_off")
    if seat_off is not None and float(seat_off) < EARLY_SEAT_OFF_S:
        notes.append(f"seat-off detected at {float(seat_off):.2f} s: the recording starts as the person "
                     "leaves the seat, so there is no measured seated phase")
    cut_from_full = clip is not full
    clip = prepared_rise(clip, lead_in)
    lead = float(clip.events.get("lead_in_s", 0.0))
    if lead > 0:
        notes.append(f"a seated lead-in of {lead:.2f} s was added in front of the recording "
                     "(too little seated time before seat-off to plan the rise)")
    human = estimate_human(clip, mass_kg=mass_kg, mass_recording=full if cut_from_full else None)
    return Rise(clip, human, rise_index, tuple(notes))


@dataclass(frozen=True)
class Placement:
    """The robot sitting on the chair the plan uses, and the human aligned onto it."""

    robot: RobotDescription
    alignment: Alignment


def place_robot(rise: Rise, desc: RobotDescription, settings: AlignmentSettings,
                alignment: Alignment | None = None) -> Placement:
    """Seat ``desc`` on the plan's chair and align the human to it.

    The chair is ``settings.chair_height_m`` if given, else the human's seat scaled to the robot
    (the scale comes from an alignment on the robot's own chair); where the robot's legs cannot
    reach that seat with the feet flat, the reachable seat nearest to it. ``alignment`` (e.g. a
    saved one) is used as it is; it was made on the chair these settings choose.
    """
    from solvers.retarget.alignment import align, chair_height_for_robot
    from solvers.robot.chair_fit import nearest_reachable_seat, seated_on

    height = settings.chair_height_m
    on_own_chair: Alignment | None = None
    if height is None:
        on_own_chair = align(rise.clip, rise.human, desc, settings)
        scaled = chair_height_for_robot(rise.clip, rise.human, desc, on_own_chair)
        own = desc.sitting_posture().seat_height_m
        height = nearest_reachable_seat(desc, scaled)
        if abs(height - scaled) > 1e-9:
            log.warning("the human's chair scaled to the robot is %.3f m, which the robot's legs "
                        "cannot reach with the feet flat; the robot sits on %.3f m (its own chair "
                        "is %.3f m)", scaled, height, own)
        extra = {**desc.extra, "human_chair_height_m": scaled}
        if abs(height - own) < CHAIR_MISMATCH_TOLERANCE_M:
            seated = dataclasses.replace(desc, extra=extra)
        else:
            on_own_chair = None  # the posture changes with the chair, and the alignment with it
            reposed = seated_on(desc, height)
            seated = dataclasses.replace(reposed, extra={**reposed.extra, **extra})
    else:
        seated = seated_on(desc, height)
    if alignment is None:
        alignment = on_own_chair if on_own_chair is not None else align(rise.clip, rise.human, seated,
                                                                           settings)
    return Placement(seated, alignment)


@dataclass
class RetargetOutput:
    clip: Clip
    human: HumanEstimate
    alignment: Alignment
    result: RetargetResult
    retargeter: Retargeter
    notes: tuple[str, ...] = ()  # the rise's notes: what was cut from the recording, a lead-in


def new_retargeter(rise: Rise, placement: Placement, ik_settings: IKSettings | None = None,
                   time_scale: float | None = None, sim_settings: SimSettings | None = None) -> Retargeter:
    from solvers.retarget.retargeter import Retargeter

    return Retargeter(rise.clip, rise.human, placement.robot, placement.alignment, ik_settings,
                      time_scale=time_scale, sim_settings=sim_settings)


def retarget(rise: Rise, placement: Placement, ik_settings: IKSettings | None = None,
             time_scale: float | None = None, progress: Progress | None = None,
             cancel: threading.Event | None = None, sim_settings: SimSettings | None = None
             ) -> RetargetOutput:
    """Plan the COM and solve every frame. ``time_scale`` None lets the plan pick the smallest
    feasible slow-down; ``sim_settings`` is the simulation the verdict judges for (the
    defaults when None)."""
    from solvers.retarget.planner import solve_clip

    retargeter = new_retargeter(rise, placement, ik_settings, time_scale, sim_settings)
    result = solve_clip(retargeter, progress=progress, cancel=cancel)
    return RetargetOutput(rise.clip, rise.human, placement.alignment, result, retargeter, rise.notes)


def retarget_clip(clip_or_path: Clip | str | Path, robot_id: str = DEFAULT_ROBOT,
                  alignment_settings: AlignmentSettings | None = None,
                  ik_settings: IKSettings | None = None, rise_index: int | None = None,
                  progress: Progress | None = None, cancel: threading.Event | None = None,
                  alignment: Alignment | None = None, robot: RobotDescription | None = None,
                  time_scale: float | None = None, lead_in: bool = True,
                  sim_settings: SimSettings | None = None, mass_kg: float | None = None
                  ) -> RetargetOutput:
    """Every step up to the retarget, in one call.

    ``robot`` overrides ``robot_id`` with a description built elsewhere (e.g. a robot variant).
    ``lead_in`` adds a seated lead-in when the clip has too little seated time before seat-off.
    ``mass_kg`` is the human's body mass (None: from the force data)."""
    from solvers.human.loading import load_clip

    full = load_clip(clip_or_path) if isinstance(clip_or_path, (str, Path)) else clip_or_path
    rise = prepare_rise(full, rise_index, lead_in, mass_kg)
    desc = load_robot(robot_id) if robot is None else robot
    placement = place_robot(rise, desc, alignment_settings or AlignmentSettings(), alignment)
    return retarget(rise, placement, ik_settings, time_scale, progress, cancel, sim_settings)


def simulate(desc: RobotDescription, result: RetargetResult, settings: SimSettings,
             progress: Progress | None = None, cancel: threading.Event | None = None) -> SimResult:
    """Play a retarget's trajectory on the true robot (``desc`` as loaded, its own chair height
    is taken from the trajectory)."""
    from solvers.sim.playback import simulate as play

    return play(desc, result.trajectory, settings, progress=progress, cancel=cancel)


# ----------------------------------------------------------------------------------------------
# The ablation's arms


@dataclass
class ArmOutcome:
    """One arm: its retarget and what the simulation did (``error`` instead when it failed)."""

    name: str
    output: RetargetOutput | None = None
    sim: SimResult | None = None
    error: str | None = None


def run_arms(rise: Rise, placement: Placement, desc: RobotDescription, sim_settings: SimSettings,
             arms: tuple[str, ...] = tuple(ARMS), progress: Progress | None = None,
             cancel: threading.Event | None = None) -> dict[str, ArmOutcome]:
    """Plan and simulate each arm on one rise and placement.

    The identified arm goes first; its time scale is then used by the others, so the arms differ
    only in the mass model or the COM task. Each verdict is for ``sim_settings``, the simulation
    it is then played in. Bad input becomes the arm's ``error``; a cancel returns what finished.
    """
    order = sorted(arms, key=lambda a: a != "identified")
    out: dict[str, ArmOutcome] = {}
    time_scale: float | None = None
    for k, name in enumerate(order):
        if cancel is not None and cancel.is_set():
            break

        def part(share0: float, share: float, k: int = k) -> Progress:
            def report(done: float, total: float) -> None:
                if progress is not None:
                    progress(k + share0 + share * (done / total if total else 0.0), len(order))
            return report

        try:
            ik = IKSettings(**ARMS[name])
            output = retarget(rise, placement, ik, time_scale, progress=part(0.0, 0.4), cancel=cancel,
                              sim_settings=sim_settings)
            if name == "identified":
                time_scale = output.result.time_scale
            if cancel is not None and cancel.is_set():
                break
            sim = simulate(desc, output.result, sim_settings, progress=part(0.4, 0.6), cancel=cancel)
            out[name] = ArmOutcome(name, output, sim)
        except InputError as exc:
            out[name] = ArmOutcome(name, error=str(exc))
    return out


# ----------------------------------------------------------------------------------------------
# The cached chain


@dataclass
class Pipeline:
    """One recording on one robot, each step computed on demand and kept until its inputs change.

    Settings go in through the ``set_*`` methods (the IK's and the simulation's settings are
    plain fields), each clearing only what lies downstream of it; ``rise()`` and ``placement()``
    compute what is missing, ``cached_rise`` and ``cached_placement`` only look.

    The solve, the simulation and the compare arms are kept under the key of their inputs
    (``solve_key``, ``simulation_key``, ``compare_key``), the last one of each: ``retarget()`` and
    ``simulate()`` compute only when the kept result is not the current one. A caller that
    computes elsewhere (the studio's jobs, off its lock) reads the key when it starts and hands
    the result back with ``keep_*`` under that key.
    """

    robot: RobotDescription
    recording: Recording | None = None
    rise_index: int | None = None
    alignment_settings: AlignmentSettings = field(default_factory=AlignmentSettings)
    ik_settings: IKSettings = field(default_factory=IKSettings)
    sim_settings: SimSettings = field(default_factory=SimSettings)
    body_mass_kg: float | None = None  # the human's, if the user gave it; None: from the force data
    _rise: Rise | None = None
    _placement: Placement | None = None
    _saved_alignment: Alignment | None = None
    # The last result of each, whatever inputs it was made from; ``keep_*`` replaces it.
    kept_solve: Kept[SolvedClip] | None = None
    kept_simulation: Kept[Simulation] | None = None
    kept_compare: Kept[dict[str, ArmResult]] | None = None

    # Settings ------------------------------------------------------------------------------
    def open(self, recording: Recording, rise_index: int | None = None,
             rise: Rise | None = None) -> None:
        """A new recording: everything downstream goes. ``rise`` is the prepared rise if the caller
        already made it (so a bad file fails before anything here changes). The body mass goes
        back to the force data's: another recording may be another person."""
        self.rise_index = recording.check_rise(rise_index)
        self.recording = recording
        self.body_mass_kg = None
        self._rise = rise
        self._clear_placement()

    def set_rise(self, rise_index: int, rise: Rise | None = None) -> None:
        if self.recording is None:
            raise InputError("open a recording first")
        if self.recording.n_rises <= 1:
            raise InputError("this recording holds a single rise")
        self.rise_index = self.recording.check_rise(rise_index)
        self._rise = rise
        self._clear_placement()

    def set_body_mass(self, mass_kg: float | None, rise: Rise | None = None) -> None:
        """The human's body mass (kg; None: from the force data): the human is estimated again.
        ``rise`` is the rise prepared with it if the caller already made it."""
        if self.recording is None:
            raise InputError("open a recording first")
        self.body_mass_kg = mass_kg
        self._rise = rise
        self._clear_placement()

    def set_robot(self, desc: RobotDescription) -> None:
        self.robot = desc
        self._clear_placement()

    def set_alignment_settings(self, settings: AlignmentSettings,
                               saved: Alignment | None = None) -> None:
        """New alignment settings; ``saved`` is an alignment made with them (a session's)."""
        self.alignment_settings = settings
        self._clear_placement()
        self._saved_alignment = saved

    def set_identified_model(self, urdf: Path) -> None:
        """Plan with a newly identified mass model: the chair and the alignment do not change."""
        # An absolute file name replaces the directory in RobotDescription's path join.
        name = str(Path(urdf).resolve())
        self.robot = dataclasses.replace(self.robot, identified_urdf_file=name)
        if self._placement is not None:
            seated = dataclasses.replace(self._placement.robot, identified_urdf_file=name)
            self._placement = Placement(seated, self._placement.alignment)

    def _clear_placement(self) -> None:
        self._placement = None
        self._saved_alignment = None

    # Results -------------------------------------------------------------------------------
    @property
    def cached_rise(self) -> Rise | None:
        return self._rise

    @property
    def cached_placement(self) -> Placement | None:
        return self._placement

    def rise(self) -> Rise:
        if self.recording is None:
            raise InputError("open a recording first")
        if self._rise is None:
            self._rise = prepare_rise(self.recording.clip, self.rise_index, mass_kg=self.body_mass_kg)
        return self._rise

    def placement(self) -> Placement:
        if self._placement is None:
            self._placement = place_robot(self.rise(), self.robot, self.alignment_settings,
                                          self._saved_alignment)
        return self._placement

    def new_retargeter(self, time_scale: float | None = None) -> Retargeter:
        return new_retargeter(self.rise(), self.placement(), self.ik_settings, time_scale, self.sim_settings)

    # Keys ----------------------------------------------------------------------------------
    def placement_key(self) -> tuple:
        return placement_key(self._rise, self._placement, self.ik_settings.mass_model)

    def solve_key(self, time_scale: float | None = None) -> StepKey:
        """The inputs of the solve: the placement, the IK's settings and the simulation the verdict
        judges the plan for (its rehearsal and held-feet replay play them)."""
        return StepKey(self.placement_key(), (settings_json(self.ik_settings),
                                              settings_json(self.sim_settings), time_scale))

    def simulation_key(self, played: StepKey) -> StepKey:
        """The inputs of playing the solve kept under ``played``: its trajectory, the simulation's
        settings and the true robot."""
        return StepKey(played.placement, (settings_json(self.sim_settings), self.robot.robot_id,
                                          self.robot.identified_urdf_file), played)

    def compare_key(self) -> StepKey:
        """The inputs of the compare arms: the placement and the simulation they play (each arm
        plans with its own IK settings)."""
        return StepKey(self.placement_key(), (settings_json(self.sim_settings), self.robot.robot_id,
                                              self.robot.identified_urdf_file))

    # Kept results --------------------------------------------------------------------------
    def keep_solve(self, key: StepKey, solved: SolvedClip) -> Kept[SolvedClip]:
        self.kept_solve = Kept(key, solved)
        return self.kept_solve

    def keep_simulation(self, key: StepKey, simulation: Simulation) -> Kept[Simulation]:
        self.kept_simulation = Kept(key, simulation)
        return self.kept_simulation

    def keep_compare(self, key: StepKey, arms: dict[str, ArmResult]) -> Kept[dict[str, ArmResult]]:
        self.kept_compare = Kept(key, dict(arms))
        return self.kept_compare

    def cached_solve(self) -> SolvedClip | None:
        """The solve for the current inputs, if one is kept (nothing is computed)."""
        return current(self.kept_solve, self.solve_key())

    def cached_simulation(self) -> Simulation | None:
        """The simulation of the current solve under the current settings, if one is kept."""
        return current(self.kept_simulation, self.simulation_key(self.solve_key()))

    # Cached steps --------------------------------------------------------------------------
    def retarget(self, progress: Progress | None = None, cancel: threading.Event | None = None,
                 time_scale: float | None = None) -> RetargetOutput:
        """The solve for the current inputs: the kept one if its key is current (and it was solved
        here, not read from a session), else solved now and kept unless cancelled."""
        rise, placement = self.rise(), self.placement()
        key = self.solve_key(time_scale)
        kept = current(self.kept_solve, key)
        if kept is not None and kept.output is not None:
            return kept.output
        output = retarget(rise, placement, self.ik_settings, time_scale, progress, cancel, self.sim_settings)
        if not output.result.cancelled:
            self.keep_solve(key, SolvedClip.of(output))
        return output

    def simulate(self, progress: Progress | None = None,
                 cancel: threading.Event | None = None) -> Simulation:
        """The current solve played on the true robot: the kept run if its key is current, else
        played now (the solve made first if it is not kept) and kept unless cancelled."""
        output = self.retarget(cancel=cancel)
        key = self.simulation_key(self.solve_key())
        kept = current(self.kept_simulation, key)
        if kept is not None:
            return kept
        result = simulate(self.robot, output.result, self.sim_settings, progress, cancel)
        simulation = Simulation.of(result, self.sim_settings)
        if not result.cancelled:
            self.keep_simulation(key, simulation)
        return simulation


__all__ = ["ARMS", "ArmOutcome", "Pipeline", "Placement", "Recording", "RetargetOutput", "Rise",
           "load_recording", "new_retargeter", "place_robot", "prepare_rise", "retarget",
           "retarget_clip", "run_arms", "simulate"]
