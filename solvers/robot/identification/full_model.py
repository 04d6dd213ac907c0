"""The full-model variant of eq. (8): every body's 10 inertial parameters, not just the 5 links.

It reuses the 5-link run's postures and split, all load cells and each sole's 6-axis wrench, and
checks each body for physical consistency.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from solvers.errors import InputError
from solvers.robot.description import RobotDescription
from solvers.robot.identification.recording import StaticRecording
from solvers.robot.identification.run import IdentificationResult


@dataclass
class FullModelResult:
    """The full-model variant: every body's 10 inertial parameters from pinocchio's joint-torque
    regressor, all load cells and each foot's 6-axis wrench (same postures and split).

    ``phi`` (10 per body, pinocchio order: m, m c, I about the joint frame) solved with the same
    ridge prior toward CAD; ``inconsistent_bodies`` lists bodies whose pseudo-inertia matrix is not
    positive semi-definite (not physically realisable). Static postures do not excite the rotational
    inertias at all, so they stay at CAD about the joint frame, which a moved COM can make
    inconsistent; ``inconsistent_after_repair`` re-derives them from the CAD inertia about the COM
    (scaled by the mass) and checks again: what is left there has a non-positive mass.
    """

    phi: np.ndarray
    body_names: tuple[str, ...]
    com_m: np.ndarray  # (N, 2) sole frame
    rms_m: float
    total_mass_kg: float
    inconsistent_bodies: tuple[str, ...]
    inconsistent_after_repair: tuple[str, ...]

    def summary(self) -> dict:
        return {"rms_full_model_m": self.rms_m, "total_mass_full_model_kg": self.total_mass_kg,
                "n_bodies": len(self.body_names),
                "n_physically_inconsistent": len(self.inconsistent_bodies),
                "n_physically_inconsistent_after_repair": len(self.inconsistent_after_repair),
                "physically_inconsistent_after_repair": list(self.inconsistent_after_repair)}


def _pin_configuration(model, desc: RobotDescription, rec: StaticRecording, i: int) -> np.ndarray:
    """Measured encoders with the base placed so the (flat) soles lie on the world axes at z = 0."""
    import pinocchio as pin

    q = pin.neutral(model)
    for name, value in zip(rec.joint_names, rec.all_angles_rad[i]):
        q[model.joints[model.getJointId(name)].idx_q] = value
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    soles = [data.oMf[model.getFrameId(f)] for f in desc.sole_frames]
    rot = soles[0].rotation  # feet flat: the sole frame is world-aligned
    mid = 0.5 * (soles[0].translation + soles[1].translation)
    base = pin.SE3(rot.T, -rot.T @ mid)  # world <- old world, so that the sole midpoint is at 0
    q[:7] = pin.SE3ToXYZQUAT(base * pin.XYZQUATToSE3(q[:7]))
    return q


def pseudo_inertia_is_psd(dyn: np.ndarray, tol: float = -1e-9) -> bool:
    """Physical consistency of one body's 10 parameters (Wensing et al. 2017): J = [[S, h], [h^T, m]]
    with S = tr(I)/2 * 1 - I must be positive semi-definite."""
    m, h = dyn[0], dyn[1:4]
    ixx, ixy, iyy, ixz, iyz, izz = dyn[4:10]
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    s = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    j = np.block([[s, h[:, None]], [h[None, :], np.array([[m]])]])
    return bool(np.linalg.eigvalsh(j).min() >= tol * max(1.0, m))


def identify_full_model(desc: RobotDescription, result: IdentificationResult,
                        prior_mass_kg: float = 5.0, prior_first_moment_kgm: float = 0.5,
                        prior_inertia_kgm2: float = 0.05) -> FullModelResult:
    """Full-model variant of eq. (8) on the CAD URDF's kinematics, same training postures.

    Static rows: K(q) phi = S^T tau + sum_feet J_sole(q)^T w_sole with the regressor from
    ``pinocchio.computeJointTorqueRegressor`` (v = a = 0) and each sole wrench in its sensor frame
    (LOCAL). The soles are fused into the feet by pinocchio, so their 0.02 kg are mis-attributed
    (0.04 % of the weight).
    """
    import pinocchio as pin

    rec = result.recording
    if not rec.joint_names:
        raise InputError("the recording lacks the all-joint data the full model needs")
    model = desc.pin_model("cad")
    data = model.createData()
    phi_cad = np.concatenate([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])
    zero = np.zeros(model.nv)
    v_idx = {n: model.joints[model.getJointId(n)].idx_v for n in rec.joint_names}
    sole_ids = [model.getFrameId(f) for f in desc.sole_frames]
    sig_v = np.full(model.nv, math.sqrt(2.0) * max(rec.noise.scale, 1e-3)
                    * max(rec.noise.foot_force_n, rec.noise.foot_torque_nm))
    for n, s in zip(rec.joint_names, rec.all_torque_sigma_nm if rec.noise.scale > 0 else
                    1e-3 * np.ones(len(rec.joint_names))):
        sig_v[v_idx[n]] = math.hypot(s, sig_v[v_idx[n]])

    def rows(i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q = _pin_configuration(model, desc, rec, i)
        k = pin.computeJointTorqueRegressor(model, data, q, zero, zero).copy()
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        f = np.zeros(model.nv)
        for n, tau in zip(rec.joint_names, rec.all_torque_nm[i]):
            f[v_idx[n]] += tau
        for fid, w in zip(sole_ids, rec.foot_wrench_sensor[i]):
            f += pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL).T @ w
        return k, f, q

    ks, fs = [], []
    for i in result.train_idx:
        k, f, _ = rows(int(i))
        ks.append(k / sig_v[:, None])
        fs.append(f / sig_v)
    prior_sigma = np.tile([prior_mass_kg, *[prior_first_moment_kgm] * 3, *[prior_inertia_kgm2] * 6],
                          model.njoints - 1)
    p = 1.0 / prior_sigma
    a = np.vstack([*ks, np.diag(p)])
    b = np.concatenate([*fs, p * phi_cad])
    phi, *_ = np.linalg.lstsq(a, b, rcond=None)

    com = np.zeros((len(rec), 2))
    masses = phi[0::10]
    for i in range(len(rec)):
        q = _pin_configuration(model, desc, rec, i)
        pin.forwardKinematics(model, data, q)
        first = np.zeros(3)
        for j in range(1, model.njoints):
            dyn = phi[10 * (j - 1):10 * j]
            first += dyn[0] * data.oMi[j].translation + data.oMi[j].rotation @ dyn[1:4]
        c = first / masses.sum()
        com[i] = c[[0, 2]]  # the base put the sole midpoint at the origin
    ev = result.eval_idx
    rms = float(np.sqrt(np.mean((com[ev, 0] - rec.cop_x_m[ev]) ** 2)))
    names = tuple(model.names[j] for j in range(1, model.njoints))
    bad = tuple(n for j, n in enumerate(names) if not pseudo_inertia_is_psd(phi[10 * j:10 * j + 10]))
    repaired = [_repair_rotational_inertia(phi[10 * j:10 * j + 10], model.inertias[j + 1])
                for j in range(len(names))]
    still_bad = tuple(n for n, dyn in zip(names, repaired) if not pseudo_inertia_is_psd(dyn))
    return FullModelResult(phi, names, com, rms, float(masses.sum()), bad, still_bad)


def _repair_rotational_inertia(dyn: np.ndarray, cad) -> np.ndarray:
    """Keep m and m c; rotational inertia = CAD's about the COM scaled by mass, moved to the frame."""
    m, h = float(dyn[0]), dyn[1:4]
    if m <= 0:
        return dyn
    c = h / m
    i_c = cad.inertia * (m / cad.mass) if cad.mass > 0 else np.zeros((3, 3))
    i_o = i_c + m * (float(c @ c) * np.eye(3) - np.outer(c, c))
    return np.array([m, *h, i_o[0, 0], i_o[0, 1], i_o[1, 1], i_o[0, 2], i_o[1, 2], i_o[2, 2]])
