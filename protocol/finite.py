"""JSON has no NaN or infinity: :func:`finite` gives a value with each one replaced by None (a
record's metrics may hold one, e.g. a controller's distance to nothing)."""

from __future__ import annotations

import math
from typing import Any


def finite(obj: Any, where: str = "", bad: list[str] | None = None) -> Any:
    """``obj`` with every NaN/infinity replaced by None (JSON has neither); ``bad`` collects where
    they were."""
    if isinstance(obj, float):
        if math.isfinite(obj):
            return obj
        if bad is not None:
            bad.append(f"{where}={obj}")
        return None
    if isinstance(obj, dict):
        return {k: finite(v, f"{where}.{k}", bad) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v, f"{where}[{i}]", bad) for i, v in enumerate(obj)]
    return obj
