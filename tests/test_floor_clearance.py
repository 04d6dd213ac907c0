"""The floor check (solvers.retarget.floor_clearance) on solved trajectories of both robots."""
from __future__ import annotations

import copy
from pathlib import Path

import pytest

from solvers.retarget.floor_clearance import SEARCH_DISTANCE_M, floor_clearance
from solvers.robot.registry import load_robot

ROOT = Path(__file__).resolve().parents[1]



def test_the_shipped_rise_stays_clear_of_the_floor(natural_session_plan) -> None:
    traj, desc = natural_session_plan
    clear = floor_clearance(desc, traj)
    assert not clear.into_floor and clear.reason() == ""
    assert 0.0 < clear.min_m <= SEARCH_DISTANCE_M and clear.body


def test_a_robot_lowered_into_the_floor_is_caught_with_the_body_and_time(natural_session_plan) -> None:
    traj, desc = natural_session_plan
    sunk = copy.deepcopy(traj)
    last = sunk.n_frames - 1
    sunk.base_pos_m[last:, 2] -= 0.3  # the soles do not count, everything else does
    clear = floor_clearance(desc, sunk)
    assert clear.into_floor and clear.min_m < -0.05
    assert clear.time_s == pytest.approx(float(traj.time_s[last]))
    assert clear.body not in desc.sole_frames
    assert clear.body in clear.reason() and "into the floor" in clear.reason()


def test_a_hand_planned_through_the_floor_makes_the_plan_infeasible() -> None:
    """The G1 on a 0.20 m chair (its own is 0.279 m) with the elderly clip: the IK tracks the low
    human hand through the floor, which MuJoCo scores as a fall. The verdict says so first."""
    from solvers.pipeline import retarget_clip
    from solvers.settings import AlignmentSettings

    result = retarget_clip(ROOT / "assets" / "clips" / "sts_elderly.c3d", "g1",
                           AlignmentSettings(chair_height_m=0.20)).result
    assert result.into_floor and not result.feasible
    assert "wrist" in result.floor.body
    assert result.verdict().startswith("infeasible: the planned motion puts the")
    summary = result.summary()
    assert summary["floor_clearance_min_m"] < 0 and "wrist" in summary["floor_clearance_body"]


def test_the_pd_sag_under_gravity_is_tau_over_kp_of_the_free_limbs_only(natural_session_plan) -> None:
    """The held pose is the planned one minus gravity torque / kp, on joints whose subtree carries
    no sole: the arms and the waist come down, the legs (loaded through the floor) do not."""
    import mujoco
    import numpy as np

    from solvers.retarget.floor_clearance import _FloorScene

    traj, desc = natural_session_plan
    scene = _FloorScene(desc)
    qidx, dof, inv_kp = scene._sag_tables(traj.joint_names)
    names = list(traj.joint_names)
    sags = {n: inv_kp[k] > 0 for k, n in enumerate(names)}
    assert sags["r_shoulder_pitch"] and sags["waist_pitch"] and sags["l_elbow"]
    assert not any(sags[n] for n in names if "knee" in n or "hip" in n or "ankle" in n)
    m = scene.model
    a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "r_shoulder_pitch")
    assert inv_kp[names.index("r_shoulder_pitch")] == pytest.approx(-1.0 / m.actuator_biasprm[a, 1])

    clear = floor_clearance(desc, traj)
    # Sagging only lowers what hangs from the free joints; the body named is one of theirs or a leg.
    assert clear.min_m <= clear.planned_min_m + 1e-9


def test_a_hand_held_just_above_the_floor_sags_onto_it() -> None:
    """CB on a 0.16 m chair with the elderly clip, the plan lifted so that its lowest body is
    planned 1.5 cm above the floor: the arm PD, sagging under gravity, lets that hand down onto
    the floor (as MuJoCo did, "r_hand touched the floor", with a hand planned 1.7 cm above it).
    The sag does not depend on where the plan sits: lifting it lifts every body alike. The
    unlifted plan is refused either way (how far into the floor its hand is planned differs
    between CPUs: the IK's last digits steer which hand comes lowest)."""
    from solvers.pipeline import retarget_clip
    from solvers.settings import AlignmentSettings

    desc = load_robot("cb")
    result = retarget_clip(ROOT / "assets" / "clips" / "sts_elderly.c3d", robot=desc,
                           alignment_settings=AlignmentSettings(chair_height_m=0.16)).result
    floor = result.floor
    assert floor is not None and floor.into_floor and not result.feasible
    assert floor.body in ("r_hand", "l_hand")

    lifted = copy.deepcopy(result.trajectory)
    lifted.base_pos_m[:, 2] += 0.015 - floor.planned_min_m
    held = floor_clearance(desc, lifted)
    assert 0.0 < held.planned_min_m <= 0.015 + 1e-6 and held.body in ("r_hand", "l_hand")
    assert held.into_floor and held.min_m < held.planned_min_m - 0.02
    assert "joint PD, sagging under gravity, lowers it to" in held.reason()


def test_the_predicted_pd_sag_matches_the_simulated_joint_errors(natural_session_plan) -> None:
    """On the CB's natural rise the gravity sag the check predicts for the waist, neck and arm
    joints is MuJoCo's own tracking error: to a tenth averaged over the rise, and it accounts for
    over half of the error frame by frame. A sign or gain mistake would fail both."""
    import numpy as np

    from solvers.retarget.floor_clearance import _FloorScene
    from solvers.settings import SimSettings
    from solvers.sim.playback import simulate

    traj, desc = natural_session_plan
    scene = _FloorScene(desc)
    _, _, inv_kp = scene._sag_tables(traj.joint_names)
    free = inv_kp > 0
    sim = simulate(desc, traj, SimSettings())
    assert sim.stood_up and sim.joint_names == traj.joint_names
    t = traj.time_s - traj.time_s[0]
    k = np.clip(np.searchsorted(sim.time_s, t), 0, len(sim.time_s) - 1)
    simulated = -sim.joint_error_rad[k][:, free]  # q_ref - q
    predicted = scene.tracking_error(traj)[:, free]

    def rms(x):
        return float(np.sqrt(np.mean(np.square(x))))

    assert rms(predicted.mean(0) - simulated.mean(0)) < 0.2 * rms(simulated.mean(0))
    assert rms(predicted - simulated) < 0.6 * rms(simulated)


def test_only_geoms_that_collide_with_the_floor_are_measured() -> None:
    """The G1's visual meshes (contype and conaffinity 0) pass through the floor without a contact,
    so the check must not count them; every geom it measures is one MuJoCo's contact filter pairs
    with the floor (either direction of contype & conaffinity)."""
    from solvers.retarget.floor_clearance import _FloorScene

    for robot in ("cb", "g1"):
        scene = _FloorScene(load_robot(robot))
        m, floor = scene.model, scene.floor
        assert scene.geoms
        for g in scene.geoms:
            assert (m.geom_contype[floor] & m.geom_conaffinity[g]) or (m.geom_contype[g] & m.geom_conaffinity[floor])
    g1 = _FloorScene(load_robot("g1")).model
    visual = [g for g in range(g1.ngeom) if g1.geom_contype[g] == 0 and g1.geom_conaffinity[g] == 0]
    assert visual and not set(visual) & set(_FloorScene(load_robot("g1")).geoms)


@pytest.mark.slow
def test_a_visual_mesh_through_the_floor_does_not_refuse_a_plan_that_stands() -> None:
    """G1 on a 0.20 m chair with the elderly skin-marker clip: the wrist's visual mesh went 5.6 cm
    into the floor and the plan was refused, yet MuJoCo (which collides only the collision
    geoms) stood it up. Measured on the collision geoms, the plan is feasible and it stands."""
    from solvers.pipeline import retarget_clip
    from solvers.settings import AlignmentSettings, SimSettings
    from solvers.sim.playback import simulate

    desc = load_robot("g1")
    result = retarget_clip(ROOT / "assets" / "clips" / "sts_elderly_skin.c3d", robot=desc,
                           alignment_settings=AlignmentSettings(chair_height_m=0.20)).result
    assert not result.into_floor and result.feasible, result.verdict()
    assert simulate(desc, result.trajectory, SimSettings()).stood_up
