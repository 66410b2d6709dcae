"""Plain-JSON conversion shared by every job that writes results."""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np


def json_safe(obj: Any) -> Any:
    """Plain JSON types: NumPy scalars and arrays unwrapped, NaN and inf as None,
    complex numbers as {"re", "im", "abs"}."""
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (complex, np.complexfloating)):
        return {"re": float(obj.real), "im": float(obj.imag), "abs": float(abs(obj))}
    return obj
