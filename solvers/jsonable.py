"""Turn numpy-laden results into plain JSON values (one helper for the CLI and session files)."""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any


def to_jsonable(value: Any) -> Any:
    """numpy scalars/arrays, tuples and paths to JSON types; NaN and inf to None (JSON has neither)."""
    # numpy is only looked at when something has loaded it: `--help` need not pay for its import.
    np = sys.modules.get("numpy")
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if np is not None and isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if np is not None and isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value
