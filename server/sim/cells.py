"""Occupied-cell grids merged into few rectangles, so a map of many cells costs few segments.

A grid is a boolean array ``occ`` ``(H, W)`` indexed ``occ[iy, ix]``, row ``iy`` increasing with
y (an image must be flipped first: its row 0 is the top). Each row's runs of occupied cells are
found, and a run repeated with the same columns in consecutive rows grows one rectangle, so a
wall of N cells is one rectangle (4 segments) instead of N squares (4 N)::

    from hsoc.server.sim.cells import merge_cells, cell_boxes
    rects = merge_cells(occ)                       # [(iy, ix, rows, cols), ...]: disjoint, exact
    boxes = cell_boxes(rects, 0.05, (-10.0, -10.0))  # [(x0, y0, x1, y1), ...] in metres

:func:`lattice_cells` puts equal, axis-aligned squares that lie on one lattice (BARN's cylinders)
onto such a grid. The merge is the simple two-pass one (rows, then identical runs of the next
row), not a minimum rectangle cover; it is exact: the rectangles cover the occupied cells and
nothing else, and no two overlap.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: A rectangle of cells: first row, first column, number of rows, number of columns.
CellRect = tuple[int, int, int, int]
#: An axis-aligned box in metres: x0, y0, x1, y1 (x0 < x1, y0 < y1).
Box = tuple[float, float, float, float]

#: Squares whose centres lie within this fraction of a cell of a lattice point are on it: BARN's
#: centres are printed with 6 decimals (1e-6 m against a 0.15 m pitch), so 1e-3 is far above
#: rounding and far below a misplacement anyone would call "on the grid".
LATTICE_TOLERANCE = 1e-3
#: A lattice grid larger than this many cells is not built (the squares stay squares): 4 M cells
#: is a 300 m square at BARN's 0.15 m, 4 MB of booleans.
MAX_LATTICE_CELLS = 4_000_000


def merge_cells(occ: np.ndarray) -> list[CellRect]:
    """Rectangles ``(iy, ix, rows, cols)`` covering exactly the True cells of ``occ`` ``(H, W)``.

    Row by row, each run of occupied cells either continues the open rectangle with the same
    columns in the row below or starts a new one; an open rectangle whose run is missing from a
    row is closed. Ordered by first row, then first column.
    """
    grid = np.asarray(occ, dtype=bool)
    if grid.ndim != 2:
        raise ValueError(f"an occupancy grid is 2-D (H, W), got shape {grid.shape}")
    h, w = grid.shape
    if h == 0 or w == 0 or not grid.any():
        return []
    padded = np.zeros((h, w + 2), dtype=np.int8)
    padded[:, 1:-1] = grid
    d = np.diff(padded, axis=1)  # +1 where a run starts, -1 just past its end
    srow, scol = np.nonzero(d == 1)
    _, ecol = np.nonzero(d == -1)  # row-major like the starts, so they pair up run by run
    out: list[CellRect] = []
    open_: dict[tuple[int, int], int] = {}  # (first col, end col) -> first row
    bounds = np.searchsorted(srow, np.arange(h + 1))
    for iy in range(h):
        lo, hi = int(bounds[iy]), int(bounds[iy + 1])
        runs = {(int(scol[k]), int(ecol[k])) for k in range(lo, hi)}
        for run in [r for r in open_ if r not in runs]:
            y0 = open_.pop(run)
            out.append((y0, run[0], iy - y0, run[1] - run[0]))
        for run in runs:
            open_.setdefault(run, iy)
    for run, y0 in open_.items():
        out.append((y0, run[0], h - y0, run[1] - run[0]))
    out.sort()
    return out


def cell_boxes(
    rects: Sequence[CellRect], resolution: float, origin: tuple[float, float]
) -> list[Box]:
    """The boxes in metres of cell rectangles on a grid of ``resolution`` (m per cell) whose cell
    (0, 0) has its lower-left corner at ``origin``."""
    ox, oy = origin
    return [
        (
            ox + ix * resolution,
            oy + iy * resolution,
            ox + (ix + cols) * resolution,
            oy + (iy + rows) * resolution,
        )
        for iy, ix, rows, cols in rects
    ]


def lattice_cells(
    centres: np.ndarray, side: float
) -> tuple[np.ndarray, tuple[float, float], np.ndarray] | None:
    """Squares of one ``side`` (axis-aligned) centred on ``centres`` ``(N, 2)``, as grid cells.

    The lattice is the one of pitch ``side`` through the first centre. Returns ``(occ, origin,
    on)``: the grid ``(H, W)`` of the squares that lie on it, the lower-left corner of its cell
    (0, 0), and the mask ``(N,)`` of those squares (the others stay squares of their own); or
    None when fewer than two lie on it (nothing to merge) or its grid would exceed
    MAX_LATTICE_CELLS.
    """
    pts = np.asarray(centres, dtype=float).reshape(-1, 2)
    if len(pts) < 2 or not side > 0:
        return None
    rel = (pts - pts[0]) / side
    idx = np.rint(rel)
    on = np.all(np.abs(rel - idx) <= LATTICE_TOLERANCE, axis=1)
    if int(on.sum()) < 2:
        return None
    cells = idx[on].astype(np.int64)
    lo = cells.min(axis=0)
    cells -= lo
    w, h = (cells.max(axis=0) + 1).tolist()
    if w * h > MAX_LATTICE_CELLS:
        return None
    occ = np.zeros((h, w), dtype=bool)
    occ[cells[:, 1], cells[:, 0]] = True
    half = 0.5 * side
    origin = (
        float(pts[0, 0] + lo[0] * side - half),
        float(pts[0, 1] + lo[1] * side - half),
    )
    return occ, origin, on
