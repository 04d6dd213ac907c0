"""The verdict's rehearsal: the plan played free on the planner's robot, under the simulation
settings it is meant for (solvers.retarget.rehearsal)."""
from __future__ import annotations

from pathlib import Path

import pytest

from solvers.pipeline import retarget_clip
from solvers.robot.registry import load_robot
from solvers.settings import SimSettings
from solvers.sim.playback import simulate

ROOT = Path(__file__).resolve().parents[1]
NATURAL = ROOT / "assets" / "clips" / "sts_natural.c3d"


def test_a_plan_that_stands_is_rehearsed_standing_on_the_planners_model():
    out = retarget_clip(NATURAL, robot=load_robot("cb"))
    r = out.result
    assert r.rehearsal is not None and r.rehearsal.stood_up and r.rehearsal.mass_model == "identified"
    assert r.feasible and r.verdict().startswith("feasible")
    assert r.summary()["rehearsal_stood_up"] is True


def test_a_delay_that_shakes_the_g1_off_its_feet_is_refused_before_the_run():
    """With a 5 ms actuation delay the G1's ankle loops shake a foot loose (the PD check could only
    warn). The rehearsal on the identified model falls, so the verdict says infeasible and names the
    fall; the simulated true robot then falls too. A slower plan is not tried: an unstable leg loop is
    the controller's at any pace."""
    desc = load_robot("g1")
    settings = SimSettings(delay_ms=5.0)
    r = retarget_clip(NATURAL, robot=desc, sim_settings=settings).result
    assert r.rehearsal is not None and not r.rehearsal.stood_up
    assert not r.feasible
    verdict = r.verdict()
    assert verdict.startswith("infeasible: rehearsed on the identified model") and "5 ms delay" in verdict
    assert r.time_scale == 1.0 and not r.rehearsed_at
    assert not simulate(desc, r.trajectory, settings).stood_up


@pytest.mark.parametrize("robot", ["cb", "g1"])
def test_the_rehearsal_is_the_simulation_on_the_planners_masses(robot):
    """Same trajectory, same settings: the rehearsal's outcome is simulate() with the plan's mass
    model, so a test of one is a test of the other."""
    from solvers.retarget.rehearsal import rehearse

    desc = load_robot(robot)
    r = retarget_clip(NATURAL, robot=desc).result
    again = rehearse(desc, r.trajectory, SimSettings(), "identified")
    played = simulate(desc, r.trajectory, SimSettings(), mass_model="identified")
    assert again.stood_up == played.stood_up == r.rehearsal.stood_up


class _FakeRehearsal:
    def __init__(self, share: float):
        self.cop_inside_fraction, self.stood_up = share, True

    def on_edge(self) -> bool:
        return self.cop_inside_fraction < 0.9

    def edge_warning(self) -> str:
        return f"on the edge ({self.cop_inside_fraction})" if self.on_edge() else ""


class _FakeResult:
    """What the slower-plan search reads of a solved pass: every check passed, and a rehearsal."""

    cancelled, rehearsal_fails = False, False

    def __init__(self, time_scale: float, share: float):
        self.time_scale, self.rehearsal = time_scale, _FakeRehearsal(share)

    def refusal(self):
        return None


def _searched(monkeypatch, shares: dict[float, float]) -> tuple[float, list[float]]:
    """solve_clip over passes whose rehearsal stands with the COP 1 cm inside on ``shares[scale]``
    of the stance; the kept time scale and the scales solved, in order."""
    import threading
    from types import SimpleNamespace

    from solvers.retarget import planner
    from solvers.retarget.com_plan import TIME_SCALES

    solved: list[float] = []
    rt = SimpleNamespace(_lock=threading.Lock(), refused=planner.RefusedPlans(), _plan_key=None,
                         fixed_time_scale=None, settings=SimpleNamespace(com_mode="hard"),
                         plan_settings=SimpleNamespace(time_scales=TIME_SCALES))

    def solve_pass(rt, progress, cancel):
        scale = rt.fixed_time_scale if rt.fixed_time_scale is not None else planner.time_scales(rt)[0]
        solved.append(scale)
        return _FakeResult(scale, shares[scale])

    monkeypatch.setattr(planner, "solve_pass", solve_pass)
    return planner.solve_clip(rt).time_scale, solved


def test_a_plan_whose_rehearsal_stands_on_the_edge_of_its_feet_is_tried_slower(monkeypatch):
    kept, solved = _searched(monkeypatch, {1.0: 0.86, 1.1: 0.89, 1.2: 0.95})
    assert kept == 1.2 and solved == [1.0, 1.1, 1.2]


def test_where_no_slower_plan_up_to_1_5x_stands_better_the_fastest_is_kept(monkeypatch):
    shares = {s: 0.8 for s in (1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.75, 2.0, 2.5, 3.0)}
    kept, solved = _searched(monkeypatch, shares)
    assert kept == 1.0 and solved == [1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.0]
