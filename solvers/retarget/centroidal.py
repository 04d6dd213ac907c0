"""The centroidal quantities of a solved IK motion, computed once per result: the multibody ZMP
(``solvers.retarget.planner.zmp_preview``) and the pivot model (``solvers.retarget.tipping``)
both read them."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from solvers.constants import GRAVITY_M_S2
from solvers.filters import savgol_filter

DERIVATIVE_WINDOW_S = 0.10  # Savitzky-Golay window of the COM and momentum derivatives
DERIVATIVE_ORDER = 3  # the fitted polynomial's degree


@dataclass(frozen=True)
class CentroidalPath:
    """Per frame of a motion (T frames, world, SI)."""

    rate_hz: float
    mass_kg: float
    com_m: np.ndarray  # (T,3)
    com_acc_m_s2: np.ndarray  # (T,3)
    angular_momentum_rate: np.ndarray  # (T,3) dL/dt about the COM, N m
    inertia_kgm2: np.ndarray  # (T,3,3) composite rigid-body inertia about the COM

    @property
    def normal_force_n(self) -> np.ndarray:
        """(T,) floor force the COM motion needs along z."""
        return self.mass_kg * (self.com_acc_m_s2[:, 2] + GRAVITY_M_S2)

    def zmp_m(self) -> np.ndarray:
        """(T,3) multibody ZMP on the floor (z=0):

            p_x = c_x - (c_z m c''_x + L'_y) / (m (c''_z + g))
            p_y = c_y - (c_z m c''_y - L'_x) / (m (c''_z + g))
        """
        c, a, ld, m = self.com_m, self.com_acc_m_s2, self.angular_momentum_rate, self.mass_kg
        fz = self.normal_force_n
        px = c[:, 0] - (c[:, 2] * m * a[:, 0] + ld[:, 1]) / fz
        py = c[:, 1] - (c[:, 2] * m * a[:, 1] - ld[:, 0]) / fz
        return np.stack([px, py, np.zeros(len(c))], axis=1)


def centroidal_path(model: pin.Model, q: np.ndarray, rate_hz: float) -> CentroidalPath:
    """COM, its acceleration, the rate of angular momentum and the centroidal inertia of ``q``
    (T, nq), with velocities by central differences and derivatives by Savitzky-Golay.

    A motion shorter than the window (the first frames of a solve) is differentiated over all of
    its frames; under three frames no acceleration can be estimated and it is taken as zero."""
    data = model.createData()
    dt = 1.0 / rate_hz
    n = q.shape[0]
    com = np.zeros((n, 3))
    ang = np.zeros((n, 3))
    inertia = np.zeros((n, 3, 3))
    for f in range(n):
        a, b = max(f - 1, 0), min(f + 1, n - 1)
        v = pin.difference(model, q[a], q[b]) / (max(b - a, 1) * dt)  # one frame: at rest
        pin.ccrba(model, data, q[f], v)
        com[f] = data.com[0]
        ang[f] = data.hg.angular
        inertia[f] = data.Ig.inertia
    window = derivative_window(n, rate_hz)
    if window < 3:
        acc, ang_rate = np.zeros_like(com), np.zeros_like(ang)
    else:
        order = min(DERIVATIVE_ORDER, window - 1)
        acc = savgol_filter(com, window, order, deriv=2, delta=dt, axis=0, mode="interp")
        ang_rate = savgol_filter(ang, window, order, deriv=1, delta=dt, axis=0, mode="interp")
    return CentroidalPath(
        rate_hz=float(rate_hz), mass_kg=float(pin.computeTotalMass(model)), com_m=com,
        com_acc_m_s2=acc, angular_momentum_rate=ang_rate, inertia_kgm2=inertia)


def derivative_window(n_frames: int, rate_hz: float) -> int:
    """The odd Savitzky-Golay window (frames) for ``n_frames`` at ``rate_hz``: about
    ``DERIVATIVE_WINDOW_S`` and at least 5, but never longer than the motion."""
    window = max(5, int(round(DERIVATIVE_WINDOW_S * rate_hz)) | 1)
    if window > n_frames:
        window = n_frames if n_frames % 2 else n_frames - 1
    return max(window, 0)


__all__ = ["CentroidalPath", "centroidal_path", "derivative_window", "DERIVATIVE_WINDOW_S"]
