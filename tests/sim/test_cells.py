"""Occupied cells merged into rectangles: exact (cover the cells, nothing else, no overlap) and
few (a wall is one rectangle); squares on a lattice found and gridded."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hsoc.server.sim.cells import cell_boxes, lattice_cells, merge_cells


def paint(rects: list[tuple[int, int, int, int]], shape: tuple[int, int]) -> np.ndarray:
    """How many rectangles cover each cell."""
    count = np.zeros(shape, dtype=np.int64)
    for iy, ix, rows, cols in rects:
        assert rows > 0 and cols > 0
        count[iy : iy + rows, ix : ix + cols] += 1
    return count


@settings(max_examples=200, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 12), st.integers(1, 12))))
def test_rectangles_cover_exactly_the_occupied_cells_once(occ: np.ndarray) -> None:
    rects = merge_cells(occ)
    count = paint(rects, occ.shape)
    assert np.array_equal(count, occ.astype(np.int64))


def test_a_wall_a_block_and_an_l_are_few_rectangles() -> None:
    occ = np.zeros((6, 8), dtype=bool)
    occ[0, :] = True  # a wall: one rectangle
    occ[2:5, 2:5] = True  # a block: one rectangle
    occ[2:5, 7] = True  # a column: one rectangle
    rects = merge_cells(occ)
    assert sorted(rects) == [(0, 0, 1, 8), (2, 2, 3, 3), (2, 7, 3, 1)]
    ell = np.zeros((3, 3), dtype=bool)
    ell[0, :] = True
    ell[:, 0] = True
    assert len(merge_cells(ell)) == 2


def test_empty_and_full_grids() -> None:
    assert merge_cells(np.zeros((3, 4), dtype=bool)) == []
    assert merge_cells(np.zeros((0, 0), dtype=bool)) == []
    assert merge_cells(np.ones((3, 4), dtype=bool)) == [(0, 0, 3, 4)]
    with pytest.raises(ValueError, match="2-D"):
        merge_cells(np.ones(4, dtype=bool))


def test_cell_boxes_are_in_metres_from_the_origin() -> None:
    boxes = cell_boxes([(1, 2, 3, 1)], 0.5, (-1.0, 10.0))
    assert boxes == [(0.0, 10.5, 0.5, 12.0)]


def test_squares_on_a_lattice_become_cells_and_strays_do_not() -> None:
    side = 0.15
    centres = np.array([[0.075, 0.075], [0.225, 0.075], [0.225, 0.375], [0.3, 0.3]])
    found = lattice_cells(centres, side)
    assert found is not None
    occ, origin, on = found
    assert on.tolist() == [True, True, True, False]  # the last is half a cell off the lattice
    assert origin == pytest.approx((0.0, 0.0))
    assert occ.shape == (3, 2)
    assert occ.tolist() == [[True, True], [False, False], [False, True]]
    # the cells' boxes are the squares
    boxes = cell_boxes(merge_cells(occ), side, origin)
    assert boxes[0] == pytest.approx((0.0, 0.0, 0.3, 0.15))


def test_no_lattice_for_fewer_than_two_squares_on_it() -> None:
    assert lattice_cells(np.array([[0.0, 0.0]]), 0.15) is None
    assert lattice_cells(np.array([[0.0, 0.0], [0.07, 0.0]]), 0.15) is None
    assert lattice_cells(np.array([[0.0, 0.0], [1e6, 0.0]]), 0.15) is None  # too large a grid
