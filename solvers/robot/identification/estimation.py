"""Eq. (8): the weighted least squares of the 5-link ``phi_g``, with a ridge prior toward CAD.

Non-identifiable combinations (e.g. how the mass splits between the shank and the first moment of
the thigh along its axis, or the foot's first moment along z, which never rotates while the feet
are flat) are handled by a **ridge prior toward CAD**: eq. (8) is solved as a weighted least
squares with a weak Gaussian prior ``phi_g ~ N(phi_cad, sigma_prior^2)``. Well-excited directions
are set by the data (the prior weighs < 1e-3 of the data there); directions the data cannot see
stay at CAD. Those directions do not move the whole-body COM x (the quantity the paper validates),
which is why the split between links can be "wrong" while the aggregate is right (paper II-A).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from solvers.robot.identification.five_link import (
    JOINTS,
    LINKS,
    N_PARAMS,
    ROWS,
    FiveLinkGeometry,
    chain_pose,
    feet_flat_base_pitch,
    generalized_force,
    gravity_regressor,
    sole_lever_arm,
)
from solvers.robot.identification.recording import StaticRecording


@dataclass(frozen=True)
class RidgePrior:
    """Weak Gaussian prior toward CAD for directions the data cannot see (1 sigma)."""

    mass_kg: float = 20.0
    first_moment_kgm: float = 2.0

    def sigma(self) -> np.ndarray:
        return np.tile([self.mass_kg, self.first_moment_kgm, self.first_moment_kgm], len(LINKS))


def row_sigma(rec: StaticRecording, geometry: FiveLinkGeometry) -> np.ndarray:
    """1-sigma noise of each row of f (N, 6): load cells plus the foot wrench's share."""
    n = len(rec)
    sig = np.zeros((n, len(ROWS)))
    # Noise-free runs keep the default noise's relative weights, 1000x sharper than the prior.
    scale = rec.noise.scale if rec.noise.scale > 0 else 1e-3
    nf = math.sqrt(2.0) * scale  # two feet summed
    sf, sm = nf * rec.noise.foot_force_n, nf * rec.noise.foot_torque_nm
    torque_sigma = rec.torque_sigma_nm if rec.noise.scale > 0 else scale * rec.torque_sigma_unit_nm
    pose = chain_pose(geometry, feet_flat_base_pitch(rec.angles_rad), rec.angles_rad)
    sig[:, 0] = sf
    for r, row in enumerate(ROWS[1:], start=1):
        d = sole_lever_arm(pose, row)
        contact2 = 0.0 if d is None else sm**2 + (d[:, 1] ** 2 + d[:, 0] ** 2) * sf**2
        tau2 = torque_sigma[JOINTS.index(row)] ** 2 if row in JOINTS else 0.0
        sig[:, r] = np.sqrt(tau2 + contact2)
    return sig


def estimate_phi(rec: StaticRecording, geometry: FiveLinkGeometry, prior_mean: np.ndarray,
                 prior: RidgePrior = RidgePrior()) -> np.ndarray:
    """Weighted least squares of eq. (8) with the ridge prior toward CAD; phi_g (15,)."""
    k = gravity_regressor(geometry, rec.angles_rad, rec.gravity).reshape(-1, N_PARAMS)
    f = generalized_force(geometry, rec.angles_rad, rec.joint_torque_nm, rec.foot_force_n,
                          rec.foot_torque_nm).reshape(-1)
    w = 1.0 / row_sigma(rec, geometry).reshape(-1)
    p = 1.0 / prior.sigma()
    a = np.vstack([k * w[:, None], np.diag(p)])
    b = np.concatenate([f * w, p * prior_mean])
    phi, *_ = np.linalg.lstsq(a, b, rcond=None)
    return phi


def identifiability(geometry: FiveLinkGeometry, angles: np.ndarray, tol: float = 1e-8) -> dict:
    """Rank and condition of the stacked K_g: how many of the 15 parameter combinations the
    postures excite (the rest are fixed by the prior)."""
    k = gravity_regressor(geometry, angles).reshape(-1, N_PARAMS)
    s = np.linalg.svd(k, compute_uv=False)
    rank = int((s > tol * s[0]).sum())
    return {"rank": rank, "n_params": N_PARAMS, "condition": float(s[0] / s[rank - 1])}
