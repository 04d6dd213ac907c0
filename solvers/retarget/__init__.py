"""Steps 4-5: alignment, the feasible COM plan and the IK that tracks it."""
