"""The occupancy grid the robot builds from its own scans (controller.occupancy)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.bench.episode import run_episode
from hsoc.controller import Action, Observation
from hsoc.controller.cm import CoordinationModule
from hsoc.controller.occupancy import L_FREE, L_OCC, OccupancyGrid
from hsoc.server.sim import load_world
from hsoc.server.sim.grid import rasterize


class Recorder:
    """The cm, keeping every observation it decides on."""

    name = "recorder"

    def __init__(self) -> None:
        self.inner = CoordinationModule()
        self.seen: list[Observation] = []

    def reset(self) -> None:
        self.inner.reset()

    def step(self, obs: Observation) -> Action:
        self.seen.append(obs)
        return self.inner.step(obs)

    def learn(self, event: str, obs: Observation | None = None) -> None:
        self.inner.learn(event, obs)

    def introspect(self) -> dict[str, float]:
        return self.inner.introspect()


def truth_of(grid: OccupancyGrid, world_name: str) -> np.ndarray:
    """The world's geometry on ``grid``'s cells: its obstacles and everything outside its
    walls, (H, W) bool."""
    world = load_world(world_name)
    raw = rasterize(world, grid.cell)
    truth = np.zeros(grid.shape, dtype=bool)
    ii, jj = np.nonzero(raw.occupied)
    gi, gj = ii - grid.origin[1], jj - grid.origin[0]
    ok = (gi >= 0) & (gi < grid.shape[0]) & (gj >= 0) & (gj < grid.shape[1])
    truth[gi[ok], gj[ok]] = True
    w, h = raw.extent
    fi = np.arange(grid.shape[0])[:, None] + grid.origin[1]
    fj = np.arange(grid.shape[1])[None, :] + grid.origin[0]
    n_i, n_j = round(h / grid.cell), round(w / grid.cell)
    return truth | (fi < 0) | (fi >= n_i) | (fj < 0) | (fj >= n_j)


def dilate(a: np.ndarray) -> np.ndarray:
    out = a.copy()
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            out |= np.roll(np.roll(a, di, 0), dj, 1)
    return out


@pytest.mark.parametrize(
    ("model", "iou_min", "precision_min"), [("ideal", 0.8, 0.99), ("realistic", 0.75, 0.9)]
)
def test_a_grid_built_from_the_simulators_scans_matches_the_worlds_geometry(
    model: str, iou_min: float, precision_min: float
) -> None:
    """600 cycles of the cm in the cluttered room with the laser, each scan into the grid from
    the pose the robot reports: among the cells the scans reached, what the grid calls
    occupied is the world's geometry, within one cell (measured: IoU 0.85 ideal, 0.83
    realistic, whose odometry drifts; precision 1.0 and 0.96)."""
    rec = Recorder()
    run_episode("cluttered", "laser", model, rec, 0, steps_budget=600, start_jitter=None)
    grid = OccupancyGrid()
    for o in rec.seen:
        assert o.pose is not None
        grid.update(o.pose, o.ranges, o.angles, o.max_range)
    truth = truth_of(grid, "cluttered") & (grid.logodds != 0)  # what the scans reached
    pred = grid.occupied()
    hit = (pred & dilate(truth)).sum()
    precision = hit / pred.sum()
    recall = (truth & dilate(pred)).sum() / truth.sum()
    iou = hit / (pred | truth).sum()
    print(f"{model}: IoU {iou:.3f} precision {precision:.3f} recall {recall:.3f}")
    assert iou >= iou_min and precision >= precision_min and recall >= 0.85


def test_a_beam_clears_what_it_crosses_and_marks_where_it_ends() -> None:
    grid = OccupancyGrid(size=4.0)
    angles = np.array([0.0, math.pi / 2])
    grid.update((1.0, 1.0, 0.0), np.array([2.0, 30.0]), angles, max_range=30.0)
    end = grid.cell_of(3.0 + 1e-6, 1.0 + 1e-6)
    assert grid.logodds[end] == pytest.approx(L_OCC)
    assert grid.logodds[grid.cell_of(2.0, 1.01)] == pytest.approx(L_FREE)  # crossed once
    # a beam with no return clears out to clear_range and marks nothing
    assert grid.logodds[grid.cell_of(1.01, 4.0)] == pytest.approx(L_FREE)
    assert grid.occupied().sum() == 1
    for _ in range(50):  # bounded: a cell seen free often can still fill
        grid.update((1.0, 1.0, 0.0), np.array([2.0, 30.0]), angles, max_range=30.0)
    assert grid.logodds.max() == pytest.approx(grid.l_max)
    assert grid.logodds.min() == pytest.approx(grid.l_min)


def test_the_grid_grows_by_blocks_and_keeps_what_it_knew() -> None:
    grid = OccupancyGrid(size=4.0, grow=2.0)
    grid.update((0.0, 0.0, 0.0), np.array([1.0]), np.array([0.0]), max_range=30.0)
    first = grid.shape
    marked = grid.centre(*np.argwhere(grid.occupied())[0])
    grid.update((20.0, -10.0, 0.0), np.array([1.0]), np.array([0.0]), max_range=30.0)
    assert grid.shape[0] > first[0] and grid.shape[1] > first[1]
    assert grid.shape[1] * grid.cell < 20.0 + 2 * (grid.clear_range + 2.0) + 4.0  # blocks, not more
    assert grid.occupied()[grid.cell_of(*marked)]  # the old mark, where it was
    assert grid.occupied()[grid.cell_of(21.0 + 1e-6, -10.0 + 1e-6)]
    with pytest.raises(ValueError, match="cell"):
        OccupancyGrid(cell=0.0)
