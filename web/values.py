"""Values a zenoh peer sent, made safe to serve as JSON.

A peer's msgpack can hold what JSON cannot (NaN, infinities, bytes) and more than a page needs
(deep nesting, long strings, huge lists); each of these once made an endpoint answer 500.
:func:`json_safe` keeps what JSON can say and bounds the rest.
"""

from __future__ import annotations

import math
from typing import Any

#: Nesting kept; deeper values become null.
MAX_DEPTH = 8
#: Items kept of a list or map, characters of a string or key.
MAX_ITEMS = 1000
MAX_TEXT = 1000


def json_safe(v: Any, depth: int = 0) -> Any:
    """``v`` with non-finite numbers, bytes and what nests past :data:`MAX_DEPTH` as None,
    strings clipped to :data:`MAX_TEXT` characters and lists and maps to :data:`MAX_ITEMS`."""
    if v is None or isinstance(v, bool | int):
        return v
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, str):
        return v[:MAX_TEXT]
    if depth >= MAX_DEPTH:
        return None
    if isinstance(v, dict):
        items = list(v.items())[:MAX_ITEMS]
        return {str(k)[:MAX_TEXT]: json_safe(x, depth + 1) for k, x in items}
    if isinstance(v, list | tuple):
        return [json_safe(x, depth + 1) for x in v[:MAX_ITEMS]]
    return None
