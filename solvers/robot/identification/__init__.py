"""Robot COM identification from static postures (paper section II).

The MuJoCo simulation of the *true* robot stands in for the hardware. The identification reads only
what the robot's sensors would give (joint encoders, joint load cells = actuator torques, the 6-axis
force/torque sensor of each sole). It never reads the true masses: the true centre of mass is read
from MuJoCo (``subtree_com`` of the root) only to *report* ``com_error_vs_truth_m``, and the true
5-link parameters are built from the robot spec only for the report and the tests.

One concept per module, in the order a run uses them:

- ``five_link``: the reduced model (geometry, ``phi_g``, chain pose, COM, gravity regressor,
  generalised force) and its CAD and true parameters lumped from a robot spec;
- ``postures``: which static postures to command;
- ``recording``: what the sensors give, and their noise;
- ``collection``: settling the simulated robot in each posture and reading it;
- ``estimation``: eq. (8) by weighted least squares with a ridge prior toward CAD;
- ``run``: one whole run with its held-out validation (``run_identification``);
- ``outputs``: the identified inertials, URDF and ``identification.json``;
- ``plots``, ``placo_check``: figures and the check of a written URDF;
- ``full_model``: the 10-parameters-per-body variant.
"""
from __future__ import annotations

from solvers.robot.identification.collection import (
    COP_MARGIN_M,
    MIN_FOOT_LOAD_N,
    IdentificationCancelled,
    ProgressFn,
    SettleConfig,
    collect_static_data,
)
from solvers.robot.identification.estimation import RidgePrior, estimate_phi, identifiability, row_sigma
from solvers.robot.identification.five_link import (
    GRAVITY,
    JOINTS,
    LINKS,
    N_PARAMS,
    ROWS,
    ChainPose,
    FiveLinkGeometry,
    FiveLinkParams,
    cad_params,
    chain_pose,
    feet_flat_base_pitch,
    five_link_com,
    five_link_geometry,
    generalized_force,
    gravity_regressor,
    group_params,
    true_params_for_report,
)
from solvers.robot.identification.full_model import FullModelResult, identify_full_model, pseudo_inertia_is_psd
from solvers.robot.identification.outputs import (
    identified_inertials,
    load_identified_params,
    write_identification_json,
    write_identified_urdf,
)
from solvers.robot.identification.placo_check import placo_com_check
from solvers.robot.identification.plots import plot_com_over_postures, plot_com_over_trajectory
from solvers.robot.identification.postures import (
    ANKLE_WINDOW,
    COM_AHEAD_OF_MID_FOOT_M,
    REFERENCE_FOOT_LENGTH_M,
    DEFAULT_N_POSTURES,
    KNEE_RANGE,
    TORSO_RANGE,
    PostureCommand,
    plan_postures,
)
from solvers.robot.identification.recording import SensorNoise, StaticRecording
from solvers.robot.identification.run import EVAL_FRACTION, IdentificationResult, run_identification, split_eval

__all__ = [
    "ANKLE_WINDOW", "COM_AHEAD_OF_MID_FOOT_M", "COP_MARGIN_M", "DEFAULT_N_POSTURES",
    "EVAL_FRACTION", "GRAVITY", "JOINTS", "KNEE_RANGE", "LINKS", "MIN_FOOT_LOAD_N", "N_PARAMS",
    "REFERENCE_FOOT_LENGTH_M", "ROWS", "TORSO_RANGE",
    "ChainPose", "FiveLinkGeometry", "FiveLinkParams", "FullModelResult", "IdentificationCancelled",
    "IdentificationResult", "PostureCommand", "ProgressFn", "RidgePrior", "SensorNoise",
    "SettleConfig", "StaticRecording",
    "cad_params", "chain_pose", "collect_static_data", "estimate_phi", "feet_flat_base_pitch",
    "five_link_com", "five_link_geometry", "generalized_force", "gravity_regressor", "group_params",
    "identifiability", "identified_inertials", "identify_full_model", "load_identified_params",
    "placo_com_check", "plot_com_over_postures", "plot_com_over_trajectory", "plan_postures",
    "pseudo_inertia_is_psd", "row_sigma", "run_identification", "split_eval",
    "true_params_for_report", "write_identification_json", "write_identified_urdf",
]
