"""Physical constants shared across the pipeline (SI)."""
from __future__ import annotations

# |g| (m/s^2), the value MuJoCo's default gravity uses, so that plans, human dynamics and the
# simulation agree.
GRAVITY_M_S2 = 9.81
