"""Does the planned motion tip the robot over the edge of its feet? A check on the solved IK, before
any simulation.

The COM plan keeps the cart-table ZMP inside the soles, but the IK realises the COM with whole-body
rotation whose angular momentum moves the multibody ZMP (``CentroidalPath.zmp_m``) elsewhere. Where that ZMP
leaves the soles the floor cannot supply the moment the motion needs: the feet roll onto their edge
and the whole robot pivots about it while the joint PD keeps tracking the posture (nothing in a
joint-PD playback pushes the base back). A short excursion only lifts the heels a little and the
feet land flat again; a long one carries the COM over the edge.

The model, per horizontal axis: the robot is one rigid body that pivots by ``theta`` about the
sole edge (the support polygon's extreme along that axis). With the floor's normal force
``F = m (z'' + g)`` at the edge instead of at the ZMP ``p`` the motion needs, and gravity's lever
shrinking by ``z theta`` as it tips,

    I_edge theta'' = F (edge - p) + F z theta,   I_edge = I_G + m ((c - edge)^2 + z^2),

with ``I_G`` the centroidal inertia about the pivot's axis. ``theta`` starts when the ZMP needs to be
outside (the feet stay flat while it is inside) and ends, with an inelastic landing, when it comes
back to zero. Pivoting, the robot is an inverted pendulum about the edge, ``lam = sqrt(F z / I_edge)``:
it tips over once the divergent component ``theta + theta' / lam`` passes the angle that puts the
COM above the edge, ``(c - edge) / z``. From there the floor, pushing at the edge, cannot stop it,
and a joint PD tracking the plan does not pull the ZMP back inside; waiting for the COM itself to
pass the edge called MuJoCo falls (pivots of 0.12-0.13 rad on a 0.16 m chair) safe. Every quantity
is the plan's own or the robot's (mass, inertia, soles): nothing is fitted to a clip.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solvers.retarget.centroidal import CentroidalPath

# Integration steps per plan frame: the pivot's time constant sqrt(I / (m g z)) is ~0.3 s on a
# standing humanoid, so ten steps per 10 ms frame resolve it with room to spare.
SUBSTEPS_PER_FRAME = 10

# (axis of the ZMP/COM coordinate, index of the centroidal inertia's pivot axis, edge names)
_AXES = ((0, 1, ("heels", "toes")), (1, 0, ("right edges", "left edges")))


@dataclass(frozen=True)
class TipCheck:
    """What the pivot model says about one plan. Times on the trajectory's clock (s)."""

    tips_over: bool
    edge: str = ""  # which sole edges the robot pivots on the most ("heels", "toes", ...)
    tip_over_s: float | None = None  # from when nothing stops the pivot (None: it does not tip)
    angle_max_rad: float = 0.0  # largest pivot angle reached while the plan runs
    outside_max_m: float = 0.0  # furthest the multibody ZMP needs to be outside the soles
    outside_s: float | None = None  # when it is that far outside

    def reason(self) -> str:
        """Why the robot falls, in words ("" when it does not tip over)."""
        if not self.tips_over:
            return ""
        return (f"likely to fall: the planned whole-body motion needs the floor to push "
                f"{self.outside_max_m * 100:.1f} cm beyond the {self.edge} at {self.outside_s:.2f} s, "
                f"so the robot pivots on its {self.edge} and cannot stop from {self.tip_over_s:.2f} s")


def tipping_check(path: CentroidalPath, zmp: np.ndarray, polygon: np.ndarray, start: int,
                  toes_from: int = 0) -> TipCheck:
    """Run the pivot model over frames ``start``.. of a solved IK motion's centroidal ``path``,
    and over the toe edge from frame ``toes_from`` on.

    ``zmp`` (T,3) is the multibody ZMP on the floor (z = 0, world m) of the same frames and
    ``polygon`` (K,2) the support polygon of the feet. Before ``start`` (on the seat, or in its
    release) the seat carries part of the weight, and a ZMP behind the heels or beside the feet is
    the seat's to carry. A ZMP beyond the toes is not: the seat lies behind the feet and only
    pushes up, so no support the robot has can give that moment, seated or not. The G1 tipped
    forward off the seat before its planned seat-off where that ZMP was 2-8 cm beyond the toes
    (DESIGN.md, the torque-control trial), a window no check looked at.
    """
    n = path.com_m.shape[0]
    if n < 7 or start >= n:
        return TipCheck(tips_over=False)
    com, normal = path.com_m, path.normal_force_n
    worst: TipCheck | None = None
    for axis, pivot_axis, names in _AXES:
        check = _pivot_axis(zmp[:, axis], com[:, axis], com[:, 2], normal,
                            path.inertia_kgm2[:, pivot_axis, pivot_axis], path.mass_kg,
                            float(polygon[:, axis].min()), float(polygon[:, axis].max()), start,
                            1.0 / path.rate_hz, names, toes_from if axis == 0 else start)
        if worst is None or _rank(check) > _rank(worst):
            worst = check
    assert worst is not None
    return worst


def _rank(check: TipCheck) -> tuple[bool, float, float]:
    return (check.tips_over, check.angle_max_rad, check.outside_max_m)


def _pivot_axis(p: np.ndarray, c: np.ndarray, z: np.ndarray, normal: np.ndarray, inertia_g: np.ndarray,
                mass: float, low: float, high: float, start: int, dt: float,
                names: tuple[str, str], high_from: int | None = None) -> TipCheck:
    """The pivot model along one horizontal axis. ``theta`` > 0 pivots on the ``low`` edge (heels,
    right edges), < 0 on the ``high`` one; the feet are flat at 0. The ``high`` edge counts from
    frame ``high_from`` (default ``start``), the ``low`` one from ``start``."""
    n = p.shape[0]
    high_from = start if high_from is None else min(int(high_from), start)
    low = np.where(np.arange(n) >= start, low, -np.inf)
    h = dt / SUBSTEPS_PER_FRAME
    theta = omega = 0.0
    angle_max = 0.0
    tip_over_s: float | None = None
    outside = np.maximum(low[high_from:] - p[high_from:], p[high_from:] - high)
    outside = np.where(np.isfinite(outside), outside, -np.inf)
    k_out = int(np.argmax(outside))
    outside_max = float(max(outside[k_out], 0.0))
    side_of_max = 0 if p[high_from + k_out] < low[high_from + k_out] else 1
    sides_used = [0.0, 0.0]
    lows = low
    for f in range(high_from, n):
        low = float(lows[f])
        force, pf, height = float(normal[f]), float(p[f]), float(z[f])
        if not (np.isfinite(pf) and force > 0 and height > 0):
            continue  # no floor force to pivot on: the body's own momentum carries it
        for _ in range(SUBSTEPS_PER_FRAME):
            if theta == 0.0:
                if pf < low:
                    sign, edge = 1.0, low
                elif pf > high:
                    sign, edge = -1.0, high
                else:
                    continue
            else:
                sign, edge = (1.0, low) if theta > 0 else (-1.0, high)
            lever = sign * (c[f] - edge)
            i_edge = inertia_g[f] + mass * ((c[f] - edge) ** 2 + height ** 2)
            # Positive: pivoting further out, in the pivot's own sense.
            moment = sign * force * (edge - pf) + force * height * abs(theta)
            omega += sign * moment / i_edge * h
            new_theta = theta + omega * h
            if new_theta * sign <= 0.0 and theta != 0.0:
                theta = omega = 0.0  # the sole lands flat; the floor stops it
                continue
            theta = new_theta
            # Over once the pivot's divergent component passes the angle that puts the COM above
            # the edge: from there, with the floor pushing at the edge, nothing brings it back
            # unless the motion itself pulls the ZMP inside again, which a joint PD busy tracking
            # the plan does not do (MuJoCo falls started at pivots below the COM-over-edge angle).
            lam = np.sqrt(force * height / i_edge)
            if tip_over_s is None and abs(theta) + sign * omega / lam > max(lever, 0.0) / height:
                tip_over_s = f * dt
        if theta != 0.0:
            sides_used[0 if theta > 0 else 1] += dt
        angle_max = max(angle_max, abs(theta))
    tips = tip_over_s is not None
    side = int(np.argmax(sides_used)) if max(sides_used) > 0 else side_of_max
    return TipCheck(tips_over=bool(tips), edge=names[side], tip_over_s=tip_over_s,
                    angle_max_rad=float(angle_max), outside_max_m=outside_max,
                    outside_s=float((high_from + k_out) * dt))


__all__ = ["TipCheck", "tipping_check"]
