"""Field readers of the run interface's decoders (``protocol.runs``): each takes a
:class:`~protocol.codec._Reader` and a key and returns the field checked, or raises the
:class:`ProtocolError` that names it."""

from __future__ import annotations

import math
from typing import Any

import msgpack

from .codec import _Reader, _tname
from .errors import ProtocolError
from .keys import check_id
from .run_packets import (
    MAX_NAME,
    MAX_OPTION_BYTES,
    MAX_OPTIONS,
    MAX_PLOT_NAMES,
    MAX_PLOTS,
    MAX_TEXT,
    MAX_VALUES,
    OPTION_DEPTH,
)


def fail(r: _Reader, key: str, why: str) -> ProtocolError:
    return r.fail(key, why)


def opt_int(r: _Reader, key: str, lo: int | None = None) -> int | None:
    if r.raw(key, optional=True) is None:
        return None
    return r.integer(key, lo=lo)


def opt_num(r: _Reader, key: str) -> float | None:
    if r.raw(key, optional=True) is None:
        return None
    return r.number(key)


def choice(r: _Reader, key: str, allowed: tuple[str, ...], default: Any = ...) -> Any:
    v = r.raw(key, default)
    if v is None and default is None:
        return None
    if not isinstance(v, str) or v not in allowed:
        shown = repr(v) if isinstance(v, str) else _tname(v)
        raise fail(r, key, f"is {shown}, not one of: {', '.join(allowed)}")
    return v


def ident(r: _Reader, key: str, what: str, default: Any = ...) -> Any:
    v = r.raw(key, default)
    if v is None and default is None:
        return None
    if not isinstance(v, str):
        raise fail(r, key, f"must be a string, got {_tname(v)}")
    try:
        return check_id(v, what)
    except ValueError as e:
        raise fail(r, key, f"is invalid: {e}") from None


def short_text(r: _Reader, key: str, default: Any = ...) -> str:
    v = r.text(key, default, nonempty=False)
    if len(v) > MAX_TEXT:
        raise fail(r, key, f"is longer than {MAX_TEXT} characters")
    return v


def pose_of(r: _Reader, key: str) -> tuple[float, float, float] | None:
    v = r.vec(key, 3, optional=True)
    return None if v is None else (v[0], v[1], v[2])


def map_of(r: _Reader, key: str) -> dict[str, Any]:
    v = r.raw(key, {})
    if not isinstance(v, dict):
        raise fail(r, key, f"must be a map, got {_tname(v)}")
    return v


def rows_of(r: _Reader, key: str, width: int, kinds: str) -> list[tuple[Any, ...]]:
    """A list of fixed-width numeric rows; ``kinds`` per column: i (int), f (float), o (float
    or nil)."""
    out: list[tuple[Any, ...]] = []
    for i, row in enumerate(r.items(key, [])):
        if not isinstance(row, list | tuple) or len(row) != width:
            raise fail(r, f"{key}[{i}]", f"must be a list of {width} numbers")
        vals: list[Any] = []
        for k, v in zip(kinds, row, strict=True):
            if k == "o" and v is None:
                vals.append(None)
            elif k == "i":
                if isinstance(v, bool) or not isinstance(v, int):
                    raise fail(r, f"{key}[{i}]", f"must hold integers, got {_tname(v)}")
                vals.append(v)
            else:
                if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                    raise fail(r, f"{key}[{i}]", f"must hold finite numbers, got {v!r}")
                vals.append(float(v))
        out.append(tuple(vals))
    return out


def options_of(r: _Reader, key: str) -> dict[str, Any]:
    m = map_of(r, key)
    why = options_problem(m)
    if why is not None:
        where, _, what = why.partition(": ")
        raise fail(r, f"{key}{where}", what)
    return m


def options_problem(m: dict[Any, Any]) -> str | None:
    """What is wrong with a run request's options, as ``".name: why"`` (``": why"`` for the
    whole map), or None: at most MAX_OPTIONS, names of 1 to MAX_NAME printable characters,
    values JSON OPTION_DEPTH deep with 64-bit integers, MAX_OPTION_BYTES encoded in all."""
    if len(m) > MAX_OPTIONS:
        return f": must hold at most {MAX_OPTIONS} options, got {len(m)}"
    for k, v in m.items():
        if not isinstance(k, str) or not 0 < len(k) <= MAX_NAME or not k.isprintable():
            return f": must hold printable names of 1 to {MAX_NAME} characters"
        if not json_value(v, OPTION_DEPTH):
            return (
                f".{k}: must be JSON (finite numbers, integers within 64 bits, text, "
                f"true/false, null, lists, maps) {OPTION_DEPTH} deep"
            )
    if len(msgpack.packb(m, use_bin_type=True)) > MAX_OPTION_BYTES:
        return f": must take at most {MAX_OPTION_BYTES} bytes in all"
    return None


def json_value(v: Any, depth: int) -> bool:
    if isinstance(v, int) and not isinstance(v, bool):
        return -(2**63) <= v < 2**64
    if v is None or isinstance(v, bool | str):
        return True
    if isinstance(v, float):
        return math.isfinite(v)
    if depth <= 0:
        return False
    if isinstance(v, list):
        return all(json_value(x, depth - 1) for x in v)
    if isinstance(v, dict):
        return all(isinstance(k, str) and json_value(x, depth - 1) for k, x in v.items())
    return False


def short_name(r: _Reader, key: str, v: Any) -> str:
    if not isinstance(v, str) or not 0 < len(v) <= MAX_NAME or not v.isprintable():
        raise fail(r, key, f"must hold printable names of 1 to {MAX_NAME} characters")
    return v


def values_of(r: _Reader, key: str) -> dict[str, float]:
    m = map_of(r, key)
    if len(m) > MAX_VALUES:
        raise fail(r, key, f"must hold at most {MAX_VALUES} values, got {len(m)}")
    out: dict[str, float] = {}
    for k, v in m.items():
        name = short_name(r, key, k)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise fail(r, f"{key}.{name}", f"must be a finite number, got {_tname(v)}")
        out[name] = float(v)
    return out


def names_of(r: _Reader, key: str, most: int) -> list[str]:
    v = r.raw(key, [])
    if not isinstance(v, list | tuple) or len(v) > most:
        raise fail(r, key, f"must be a list of at most {most} names")
    return [short_name(r, key, x) for x in v]


def plots_of(r: _Reader, key: str) -> dict[str, list[str]]:
    m = map_of(r, key)
    if len(m) > MAX_PLOTS:
        raise fail(r, key, f"must hold at most {MAX_PLOTS} plots, got {len(m)}")
    out: dict[str, list[str]] = {}
    for title, names in m.items():
        t = short_name(r, key, title)
        if not isinstance(names, list | tuple) or len(names) > MAX_PLOT_NAMES:
            raise fail(r, f"{key}.{t}", f"must be a list of at most {MAX_PLOT_NAMES} names")
        out[t] = [short_name(r, f"{key}.{t}", x) for x in names]
    return out


def reader_of(r: _Reader, key: str, i: int, m: object) -> _Reader:
    if not isinstance(m, dict):
        raise fail(r, f"{key}[{i}]", f"must be a map, got {_tname(m)}")
    return _Reader(m, f"{r.what}: {key}[{i}]")
