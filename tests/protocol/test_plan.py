"""The planning layer's map packet: round trips, and hostile payloads refused within bounds."""

from __future__ import annotations

import zlib

import msgpack
import numpy as np
import pytest

from hsoc.protocol import ProtocolError
from hsoc.protocol.packets import PROTOCOL_VERSION
from hsoc.protocol.plan import (
    MAX_CELLS,
    MAX_PATH,
    UNKNOWN,
    PlanMap,
    cells_array,
    decode_plan,
    encode_plan,
    map_from_dict,
    pack_cells,
    plan_map_dict,
)


def _grid() -> np.ndarray:
    g = np.full((30, 40), UNKNOWN, dtype=np.uint8)
    g[5:10, 3:30] = 0
    g[12, :] = 97
    return g


def _plan(**over: object) -> PlanMap:
    fields: dict[str, object] = {
        "run_id": "20261224T070000-0a1b2c3d",
        "robot": "r1",
        "t": 1.5,
        "cell": 0.05,
        "origin": (-1.0, 2.5),
        "width": 40,
        "height": 30,
        "cells": pack_cells(_grid()),
        "path": [(0.0, 0.0), (1.0, 0.5)],
        "waypoint": (1.0, 0.5),
        "seq": 3,
    }
    fields.update(over)
    return PlanMap(**fields)  # type: ignore[arg-type]


def _raw(**over: object) -> bytes:
    body = {
        "v": PROTOCOL_VERSION,
        "type": "plan_map",
        "run_id": "x-1",
        "robot": "r1",
        "t": 0.0,
        "cell": 0.05,
        "origin": [0.0, 0.0],
        "width": 40,
        "height": 30,
        "cells": pack_cells(_grid()),
        "path": [],
    }
    body.update(over)
    return bytes(msgpack.packb(body, use_bin_type=True))


def test_round_trip_and_the_cells_come_back() -> None:
    p = _plan()
    q = decode_plan(encode_plan(p))
    assert q == p
    assert np.array_equal(cells_array(q), _grid())
    cell, origin, cells = map_from_dict(plan_map_dict(p))
    assert (cell, origin) == (0.05, (-1.0, 2.5)) and np.array_equal(cells, _grid())


@pytest.mark.parametrize(
    ("over", "words"),
    [
        ({"width": 3000, "height": 3000}, "over"),
        ({"width": 0}, "must be >= 1"),
        ({"cell": 0.0}, "must be > 0"),
        ({"cell": float("nan")}, "finite"),
        ({"cells": "text"}, "must be bytes"),
        ({"path": [[0.0, 0.0]] * (MAX_PATH + 1)}, "over"),
        ({"path": [[0.0, float("inf")]]}, "finite"),
        ({"path": [[0.0]]}, "pair"),
        ({"waypoint": ["a", 1.0]}, "two numbers"),
        ({"robot": "r/1" * 30}, "not 1-64"),
        ({"origin": None}, "pair"),
    ],
)
def test_a_bad_field_is_named(over: dict[str, object], words: str) -> None:
    with pytest.raises(ProtocolError, match=words):
        decode_plan(_raw(**over))


def test_cells_that_are_not_what_they_say_are_refused_without_inflating_a_bomb() -> None:
    bomb = zlib.compress(bytes(200_000_000))  # 200 MB of zeros in ~200 kB
    p = decode_plan(_raw(cells=bomb, width=2000, height=2000))  # 4 M cells: within MAX_CELLS
    assert p.width * p.height <= MAX_CELLS
    with pytest.raises(ProtocolError, match="does not hold"):
        cells_array(p)  # inflates at most width * height + 1 bytes
    with pytest.raises(ProtocolError, match="does not hold"):
        cells_array(decode_plan(_raw(cells=pack_cells(np.zeros((2, 2), np.uint8)))))
    with pytest.raises(ProtocolError, match="not zlib"):
        cells_array(decode_plan(_raw(cells=b"garbage")))
    with pytest.raises(ProtocolError, match="not base64"):
        map_from_dict({**plan_map_dict(_plan()), "cells": "!!"})
