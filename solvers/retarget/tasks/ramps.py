"""The smooth 0-to-1 blend the seat release and the pelvis target share."""
from __future__ import annotations


def quintic(u: float) -> float:
    """Quintic smoothstep on [0, 1] (clamped): zero first and second derivatives at both ends."""
    u = min(max(u, 0.0), 1.0)
    return u**3 * (10 - 15 * u + 6 * u * u)
