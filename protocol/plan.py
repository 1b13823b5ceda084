"""The planning layer's map and path, as a run publishes them (``hsoc/client/<name>/plan``).

A run whose controller plans (``--planner gradient``) publishes, about once a second, a
:class:`PlanMap`: the occupancy grid the client builds from the scans and the path it plans
over it, in the frame of the robot's reported poses (odometry). The dashboard draws both over
the world; the run record keeps snapshots for the MCAP (``client/mcap_export.py``). Cells are
row-major from the grid's bottom row (``y`` grows with the row, as ``nav_msgs/OccupancyGrid``
and ``foxglove.Grid`` have them), one byte each: the probability of an obstacle in percent
(0-100), or :data:`UNKNOWN`; zlib-compressed on the wire::

    data = encode_plan(PlanMap(run_id, robot, t, cell, origin, width, height, cells, path))
    plan = decode_plan(data)                 # ProtocolError naming the field
    grid = cells_array(plan)                 # (height, width) uint8

Decoding checks every field and the cells' size before inflating them: a hostile payload
cannot make the dashboard allocate more than :data:`MAX_CELLS` bytes.
"""

from __future__ import annotations

import base64
import math
import zlib
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np

from .codec import MAX_PAYLOAD, _Reader, _tname, unpack_map
from .errors import ProtocolError
from .keys import check_id
from .packets import PROTOCOL_VERSION

#: A cell never seen.
UNKNOWN = 255
#: The most cells a map may have (a 100 x 100 m map at 5 cm), and points a path.
MAX_CELLS = 2000 * 2000
MAX_PATH = 512
TYPE = "plan_map"


@dataclass(slots=True)
class PlanMap:
    """One snapshot of a run's planning layer (module docstring). ``origin``: the frame point
    (m) of cell (0, 0)'s corner; ``cells``: zlib of ``width * height`` bytes; ``path``: the
    planned path's points (m), robot first; ``waypoint``: the point the controller steers
    for; ``seq``: counts the snapshots of the run."""

    run_id: str
    robot: str
    t: float
    cell: float
    origin: tuple[float, float]
    width: int
    height: int
    cells: bytes
    path: list[tuple[float, float]] = field(default_factory=list)
    waypoint: tuple[float, float] | None = None
    seq: int = 0


def pack_cells(grid: np.ndarray) -> bytes:
    """``grid`` (H, W) uint8 (0-100, :data:`UNKNOWN`) as the cells' bytes (zlib)."""
    return zlib.compress(np.ascontiguousarray(grid, dtype=np.uint8).tobytes(), 6)


def cells_array(p: PlanMap) -> np.ndarray:
    """The map's cells (height, width) uint8; ProtocolError if they are not what they say."""
    n = p.width * p.height
    d = zlib.decompressobj()
    try:
        raw = d.decompress(p.cells, n + 1)
    except zlib.error as e:
        raise ProtocolError(f"{TYPE}: field 'cells' is not zlib data ({e})") from None
    if len(raw) != n or d.unconsumed_tail:
        raise ProtocolError(f"{TYPE}: field 'cells' does not hold {p.width} x {p.height} cells")
    return np.frombuffer(raw, dtype=np.uint8).reshape(p.height, p.width)


def _point(v: object, what: str, r: _Reader) -> tuple[float, float]:
    if not isinstance(v, list | tuple) or len(v) != 2:
        raise r.fail(what, f"must be an [x, y] pair, got {_tname(v)}")
    x, y = v
    if not all(isinstance(c, int | float) and not isinstance(c, bool) for c in (x, y)):
        raise r.fail(what, "must hold two numbers")
    if not (math.isfinite(x) and math.isfinite(y)):
        raise r.fail(what, "must be finite")
    return float(x), float(y)


def encode_plan(p: PlanMap) -> bytes:
    body: dict[str, Any] = {
        "v": PROTOCOL_VERSION,
        "type": TYPE,
        "run_id": p.run_id,
        "robot": p.robot,
        "t": p.t,
        "cell": p.cell,
        "origin": list(p.origin),
        "width": p.width,
        "height": p.height,
        "cells": p.cells,
        "path": [list(q) for q in p.path],
        "waypoint": None if p.waypoint is None else list(p.waypoint),
        "seq": p.seq,
    }
    return bytes(msgpack.packb(body, use_bin_type=True))


def decode_plan(data: bytes | bytearray | memoryview) -> PlanMap:
    """One :class:`PlanMap`, every field checked (the cells' size too, before they are
    inflated: :func:`cells_array`); ProtocolError naming the field."""
    if len(data) > MAX_PAYLOAD:
        raise ProtocolError(f"{TYPE}: payload of {len(data)} bytes is over {MAX_PAYLOAD}")
    obj = unpack_map(data)
    if obj.get("type") != TYPE:
        raise ProtocolError(f"expected a {TYPE} packet, got {obj.get('type')!r}")
    r = _Reader(obj, TYPE)
    run_id, robot = r.text("run_id"), r.text("robot")
    for key, v in (("run_id", run_id), ("robot", robot)):
        try:
            check_id(v)
        except ValueError:
            raise r.fail(key, "is not 1-64 letters, digits, '_', '-' or '.'") from None
    cell = r.number("cell")
    if not cell > 0.0:
        raise r.fail("cell", f"must be > 0, got {cell}")
    width, height = r.integer("width", lo=1), r.integer("height", lo=1)
    if width * height > MAX_CELLS:
        raise r.fail("width", f"{width} x {height} cells is over {MAX_CELLS}")
    cells = r.raw("cells")
    if not isinstance(cells, bytes):
        raise r.fail("cells", f"must be bytes, got {_tname(cells)}")
    path_raw = r.items("path", [])
    if len(path_raw) > MAX_PATH:
        raise r.fail("path", f"has {len(path_raw)} points, over {MAX_PATH}")
    wp = r.raw("waypoint", None)
    return PlanMap(
        run_id=run_id,
        robot=robot,
        t=r.number("t"),
        cell=cell,
        origin=_point(r.raw("origin"), "origin", r),
        width=width,
        height=height,
        cells=cells,
        path=[_point(q, "path", r) for q in path_raw],
        waypoint=None if wp is None else _point(wp, "waypoint", r),
        seq=r.integer("seq", 0, lo=0),
    )


def plan_map_dict(p: PlanMap) -> dict[str, Any]:
    """The map of ``p`` as JSON-ready values (a run record's ``plan`` event keeps it):
    ``cell``, ``origin``, ``width``, ``height`` and ``cells`` (base64 of the zlib bytes)."""
    return {
        "cell": p.cell,
        "origin": list(p.origin),
        "width": p.width,
        "height": p.height,
        "cells": base64.b64encode(p.cells).decode("ascii"),
    }


def map_from_dict(d: Any) -> tuple[float, tuple[float, float], np.ndarray]:
    """``(cell, origin, cells (H, W) uint8)`` of a :func:`plan_map_dict`; ProtocolError if it
    is not one (sizes checked before inflating)."""
    if not isinstance(d, dict):
        raise ProtocolError(f"{TYPE}: a map must be a map, got {_tname(d)}")
    try:
        cells = base64.b64decode(str(d.get("cells", "")), validate=True)
    except ValueError:
        raise ProtocolError(f"{TYPE}: field 'cells' is not base64") from None
    body = {k: d.get(k) for k in ("cell", "origin", "width", "height")}
    p = decode_plan(
        msgpack.packb(
            {
                "v": PROTOCOL_VERSION,
                "type": TYPE,
                "run_id": "x",
                "robot": "x",
                "t": 0.0,
                "cells": cells,
                **body,
            },
            use_bin_type=True,
        )
    )
    return p.cell, p.origin, cells_array(p)
