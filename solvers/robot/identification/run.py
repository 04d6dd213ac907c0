"""One identification run: plan postures, record them, fit eq. (8) on 90 %, validate on 10 %.

Validation compares the predicted COM x with the measured COP x of the held-out postures. The true
5-link parameters, built from the robot spec, appear in the result for the report and the tests;
the estimate never sees them.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from solvers.errors import InputError
from solvers.robot.description import RobotDescription
from solvers.robot.identification.collection import ProgressFn, SettleConfig, collect_static_data
from solvers.robot.identification.estimation import estimate_phi, identifiability
from solvers.robot.identification.five_link import (
    JOINTS,
    FiveLinkParams,
    cad_params,
    five_link_com,
    five_link_geometry,
    true_params_for_report,
)
from solvers.robot.identification.postures import DEFAULT_N_POSTURES, plan_postures
from solvers.robot.identification.recording import SensorNoise, StaticRecording

EVAL_FRACTION = 0.1  # the paper held out 9 of its 88 postures


@dataclass
class IdentificationResult:
    """Everything one identification produced. Parameters are full-robot 5-link ``phi_g`` (the
    links below the sole sensors enter at CAD, since no sensor sees them)."""

    phi_identified: FiveLinkParams
    phi_cad: FiveLinkParams
    phi_true_for_report: FiveLinkParams
    recording: StaticRecording
    train_idx: np.ndarray
    eval_idx: np.ndarray
    com_identified_m: np.ndarray  # (N, 2) sole frame, all recorded postures
    com_cad_m: np.ndarray
    seed: int
    rank: int
    discarded: int

    def rms_x(self, com: np.ndarray, idx: np.ndarray | None = None) -> float:
        idx = self.eval_idx if idx is None else idx
        return float(np.sqrt(np.mean((com[idx, 0] - self.recording.cop_x_m[idx]) ** 2)))

    def summary(self) -> dict:
        ev = self.eval_idx
        truth = self.recording.true_com_for_report_m
        err = np.linalg.norm(self.com_identified_m[ev] - truth[ev], axis=1)
        a = self.recording.angles_rad
        return {
            "n_postures": int(len(self.recording)),
            "n_eval": int(len(ev)),
            "rms_identified_m": self.rms_x(self.com_identified_m),
            "rms_cad_m": self.rms_x(self.com_cad_m),
            "total_mass_identified_kg": self.phi_identified.total_mass_kg,
            "total_mass_cad_kg": self.phi_cad.total_mass_kg,
            "com_error_vs_truth_m": float(np.sqrt(np.mean(err**2))),
            "com_x_error_vs_truth_m": float(np.sqrt(np.mean((self.com_identified_m[ev, 0]
                                                             - truth[ev, 0]) ** 2))),
            "rms_identified_train_m": self.rms_x(self.com_identified_m, self.train_idx),
            "total_mass_true_kg": self.phi_true_for_report.total_mass_kg,
            "n_discarded": int(self.discarded),
            "regressor_rank": int(self.rank),
            "joint_range_rad": {k: float(np.ptp(a[:, i])) for i, k in enumerate(JOINTS)},
            "seed": int(self.seed),
            "noise_scale": float(self.recording.noise.scale),
        }


def split_eval(n: int, seed: int, fraction: float = EVAL_FRACTION) -> tuple[np.ndarray, np.ndarray]:
    """Seeded 90/10 split (9 of 88): (train, eval) index arrays, each sorted."""
    n_eval = max(1, int(round(fraction * n)))
    perm = np.random.default_rng(seed + 104729).permutation(n)
    return np.sort(perm[n_eval:]), np.sort(perm[:n_eval])


def run_identification(desc: RobotDescription, n_postures: int = DEFAULT_N_POSTURES, seed: int = 0,
                       noise: SensorNoise = SensorNoise(), progress: ProgressFn | None = None,
                       cancel: threading.Event | None = None,
                       settle: SettleConfig = SettleConfig()) -> IdentificationResult:
    """Collect static postures in simulation, identify phi_g, validate on a held-out 10 %."""
    if n_postures < 10:
        raise InputError(f"need at least 10 postures, got {n_postures}")
    geometry = five_link_geometry(desc)
    commands = plan_postures(desc, n_postures, seed)
    rec = collect_static_data(desc, commands, noise, seed, settle, progress, cancel)
    train, ev = split_eval(len(rec), seed)
    below = cad_params(desc, geometry)
    sensed_prior = cad_params(desc, geometry, exclude=geometry.sensor_links)
    below_phi = below.phi - sensed_prior.phi  # the soles: under the sensors, CAD is all we know
    phi = estimate_phi(rec.subset(train), geometry, sensed_prior.phi)
    identified = FiveLinkParams(phi + below_phi, geometry)
    cad = FiveLinkParams(below.phi, geometry)
    return IdentificationResult(
        phi_identified=identified, phi_cad=cad,
        phi_true_for_report=true_params_for_report(desc, geometry),
        recording=rec, train_idx=train, eval_idx=ev,
        com_identified_m=five_link_com(identified, rec.angles_rad),
        com_cad_m=five_link_com(cad, rec.angles_rad),
        seed=seed, rank=identifiability(geometry, rec.angles_rad[train])["rank"],
        discarded=len(commands) - len(rec),
    )
