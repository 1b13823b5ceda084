"""World analysis on an occupancy grid: rasterisation, the robot's configuration space, clearance,
shortest paths for the robot's disc, passability and difficulty measures.

A :class:`World` is rasterised once per resolution into a :class:`Grid` (cell ``(i, j)`` is row
``i`` (y), column ``j`` (x), its centre at ``((j + 0.5) res, (i + 0.5) res)``); inflating it by
the robot's radius gives the cells where the robot's centre may be, on which paths are planned::

    from hsoc.server.sim import load_world
    from hsoc.server.sim.grid import difficulty, passable, shortest_path
    world = load_world("table1")
    path = shortest_path(world, (1.0, 1.0), (9.0, 9.0), goal_tolerance=0.3)
    path.length, path.points            # m, (K, 2) from the start to within 0.3 m of the goal
    check = passable(world)             # start free and every target reachable in sequence?
    check.passable, check.reason
    difficulty(world)                   # {"path_length": ..., "tortuosity": ..., ...}

Everything is accurate to about a cell (``DEFAULT_RESOLUTION`` = 5 cm): obstacle edges are
thickened to the cells within half a cell of them, and distances are measured between cell
centres. The compiled loops (A*, the distance transform) live in :mod:`server.sim._gridkernels`
and are imported on first use, so importing this module does not load numba. Rasterised and
inflated grids are cached per world object (weakly), so the legs of a target sequence, a
passability check and the difficulty measures rasterise once.
"""

from __future__ import annotations

import itertools
import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .geometry import disc_clearance2, points_in_polygons, segments_of
from .raycast import cast, prepare_beams, prepare_segments
from .world import World

#: Cell size (m): a BARN cell (0.15 m) is three cells and the 0.25 m robot disc five, so a gap
#: is judged to within a fifth of the robot's radius; a BARN world (4.5 x 15 m) is ~30k cells.
DEFAULT_RESOLUTION = 0.05
#: An edge marks the cells whose centre is within this many cells of it, so that an obstacle
#: thinner than a cell is never lost between centres; half a cell makes every edge a chain of
#: cells touching at least at corners, which 8-connected moves without corner cutting respect.
EDGE_MARGIN_CELLS = 0.5
#: Relative slack on the edge margin: a centre exactly half a cell from an edge (an edge on a
#: cell boundary) counts as near it despite rounding, on both sides alike.
_EDGE_SLACK = 1e-6
#: A start or goal that exact geometry says is free for the disc but whose cell the grid calls
#: blocked (the grid is accurate to about a cell) is moved to the nearest free cell within this
#: many cells.
SNAP_CELLS = 2.0
#: String pulling repeats, over the pulled path resampled per cell, at most this many times
#: and while a pass shortens the path by more than PULL_GAIN cells (a pass takes ~0.1 ms).
PULL_PASSES = 6
PULL_GAIN = 1e-3
#: Difficulty: points along the path where rays are cast (m apart), and the rays around each.
VIEW_SPACING = 0.25
VIEW_RAYS = 72  # 5 degrees apart
#: Rays are clipped at this range (m): the sonar's and the ideal ranger's reach
#: (server.sim.rangers), what a reactive controller acts on; worlds of any size compare.
VIEW_RANGE = 5.0
#: Clearance along the path is sampled this many times per cell of its length.
_CLEARANCE_SAMPLES_PER_CELL = 1.0
#: A rasterisation's points are tested against one polygon's edges in chunks of this many.
_CHUNK = 65_536

Point = tuple[float, float]


# ---------------------------------------------------------------- the grid


@dataclass(frozen=True, eq=False)
class Grid:
    """An occupancy grid ``occupied`` ``(H, W)`` bool of ``resolution`` m cells, its origin at the
    world's lower-left corner. ``size`` (m) is the world's ``(w, h)``, whose bounds are walls
    (default: the grid's own extent ``(W res, H res)``); cells whose centre lies outside it are
    occupied by :func:`rasterize`.
    """

    occupied: np.ndarray
    resolution: float
    size: tuple[float, float] | None = None
    _extent: tuple[float, float] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied, dtype=bool)
        if occ.ndim != 2 or occ.size == 0:
            raise ValueError(f"occupied must be a non-empty (H, W) array, got shape {occ.shape}")
        if not (self.resolution > 0 and math.isfinite(self.resolution)):
            raise ValueError(f"resolution must be a positive number, got {self.resolution!r}")
        occ = occ.copy()
        occ.setflags(write=False)
        object.__setattr__(self, "occupied", occ)
        h, w = occ.shape
        ext = self.size if self.size is not None else (w * self.resolution, h * self.resolution)
        object.__setattr__(self, "_extent", (float(ext[0]), float(ext[1])))

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)``."""
        h, w = self.occupied.shape
        return int(h), int(w)

    @property
    def extent(self) -> tuple[float, float]:
        """The walls' ``(w, h)`` (m): ``size``, or the grid's own extent when none was given."""
        return self._extent

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell centre coordinates: ``xs`` ``(W,)`` and ``ys`` ``(H,)`` (m)."""
        h, w = self.shape
        res = self.resolution
        return (np.arange(w) + 0.5) * res, (np.arange(h) + 0.5) * res

    def cell(self, point: Sequence[float]) -> tuple[int, int]:
        """The ``(i, j)`` of the cell containing ``point`` (x, y) m; may lie outside the grid."""
        return math.floor(point[1] / self.resolution), math.floor(point[0] / self.resolution)

    def wall_distance(self) -> np.ndarray:
        """Distance ``(H, W)`` (m) from each centre to the nearest wall (0 outside the walls)."""
        xs, ys = self.centres()
        w, h = self.extent
        dx = np.minimum(xs, w - xs)
        dy = np.minimum(ys, h - ys)
        return np.maximum(np.minimum(dy[:, None], dx[None, :]), 0.0)

    @cached_property
    def _clearance(self) -> np.ndarray:
        from . import _gridkernels as k

        d2 = k.edt_sq(np.ascontiguousarray(self.occupied, dtype=np.uint8))
        out = np.minimum(np.sqrt(d2) * self.resolution, self.wall_distance())
        out[self.occupied] = 0.0
        out.setflags(write=False)
        return out

    def clearance_map(self) -> np.ndarray:
        """Distance ``(H, W)`` (m) from each centre to the nearest occupied cell's centre or the
        nearest wall, whichever is nearer; 0 on occupied cells. Exact Euclidean between centres
        (Felzenszwalb & Huttenlocher's transform), so within half a cell of the distance to the
        obstacles themselves. Computed once per grid; read-only."""
        return self._clearance

    def inflate(self, radius: float) -> Grid:
        """The configuration space of a disc of ``radius`` m: occupied cells and every cell whose
        centre is nearer than ``radius`` to an occupied cell's centre or to a wall."""
        if not (radius >= 0 and math.isfinite(radius)):
            raise ValueError(f"radius must be a non-negative number, got {radius!r}")
        if radius == 0:
            return self
        return Grid(self.occupied | (self.clearance_map() < radius), self.resolution, self.size)


def rasterize(world: World, resolution: float = DEFAULT_RESOLUTION) -> Grid:
    """The occupancy grid of ``world``: cells whose centre is inside an obstacle polygon or within
    half a cell of one of its edges, and cells whose centre lies outside the world's bounds
    (the walls themselves are in :meth:`Grid.wall_distance`, not in the cells)."""
    if not (resolution > 0 and math.isfinite(resolution)):
        raise ValueError(f"resolution must be a positive number, got {resolution!r}")
    w, h = world.size
    nw = max(1, math.ceil(w / resolution - 1e-9))
    nh = max(1, math.ceil(h / resolution - 1e-9))
    xs = (np.arange(nw) + 0.5) * resolution
    ys = (np.arange(nh) + 0.5) * resolution
    occ = np.zeros((nh, nw), dtype=bool)
    occ[ys > h, :] = True
    occ[:, xs > w] = True
    margin = EDGE_MARGIN_CELLS * resolution
    margin2 = (margin * (1.0 + _EDGE_SLACK)) ** 2
    for poly in world.obstacles:
        arr = np.asarray(poly, dtype=float)
        lo = arr.min(axis=0) - margin
        hi = arr.max(axis=0) + margin
        j0 = max(0, math.floor(lo[0] / resolution - 0.5))
        j1 = min(nw, math.ceil(hi[0] / resolution + 0.5))
        i0 = max(0, math.floor(lo[1] / resolution - 0.5))
        i1 = min(nh, math.ceil(hi[1] / resolution + 0.5))
        if j0 >= j1 or i0 >= i1:
            continue
        gx, gy = np.meshgrid(xs[j0:j1], ys[i0:i1])
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        seg = segments_of(arr)
        own = np.zeros(len(seg), dtype=np.int64)
        hit = np.empty(len(pts), dtype=bool)
        for s in range(0, len(pts), _CHUNK):
            chunk = pts[s : s + _CHUNK]
            near = np.min(disc_clearance2(chunk, seg), axis=1) <= margin2
            hit[s : s + _CHUNK] = near | points_in_polygons(chunk, seg, own)
        occ[i0:i1, j0:j1] |= hit.reshape(i1 - i0, j1 - j0)
    return Grid(occ, float(resolution), (float(w), float(h)))


# ---------------------------------------------------------------- per-world cache

_RASTERS: weakref.WeakKeyDictionary[World, dict[tuple[float, float], Grid]] = (
    weakref.WeakKeyDictionary()
)


def cspace(
    world: World, radius: float | None = None, resolution: float = DEFAULT_RESOLUTION
) -> Grid:
    """The rasterised world inflated by ``radius`` (default the world's robot radius), cached per
    world object; ``cspace(world, 0.0)`` is the raw rasterisation."""
    r = world.robot_radius if radius is None else float(radius)
    cache = _RASTERS.setdefault(world, {})
    key = (float(resolution), r)
    if key not in cache:
        raw_key = (float(resolution), 0.0)
        if raw_key not in cache:
            cache[raw_key] = rasterize(world, resolution)
        cache[key] = cache[raw_key].inflate(r)
    return cache[key]


# ---------------------------------------------------------------- shortest paths


@dataclass(frozen=True, eq=False)
class PathResult:
    """A collision-free path of the robot's centre: ``points`` ``(K, 2)`` (m) from the start to
    the point where it first comes within the goal tolerance, and its ``length`` (m)."""

    length: float
    points: np.ndarray

    @property
    def end(self) -> Point:
        """Where the path ends (m)."""
        return float(self.points[-1, 0]), float(self.points[-1, 1])


def _polyline_length(points: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(points, axis=0).T))) if len(points) > 1 else 0.0


def _goal_cells(grid: Grid, goal: Point, radius: float) -> np.ndarray:
    """``(H, W)`` uint8: the free cells whose centre is within ``radius`` (m) of ``goal``, and the
    goal's own cell when it is free."""
    xs, ys = grid.centres()
    near = (xs[None, :] - goal[0]) ** 2 + (ys[:, None] - goal[1]) ** 2 <= radius * radius
    i, j = grid.cell(goal)
    h, w = grid.shape
    if 0 <= i < h and 0 <= j < w:
        near[i, j] = True
    return (near & ~grid.occupied).astype(np.uint8)


def _nearest_free(grid: Grid, point: Point, within: float) -> tuple[int, int] | None:
    xs, ys = grid.centres()
    d2 = (xs[None, :] - point[0]) ** 2 + (ys[:, None] - point[1]) ** 2
    d2 = np.where(grid.occupied, np.inf, d2)
    flat = int(np.argmin(d2))
    if d2.flat[flat] > within * within:
        return None
    i, j = divmod(flat, grid.shape[1])
    return i, j


def path_on_grid(
    grid: Grid,
    start: Sequence[float],
    goal: Sequence[float],
    *,
    goal_tolerance: float = 0.0,
    snap_start: float = 0.0,
    snap_goal: float = 0.0,
) -> PathResult | None:
    """The shortest path of a point through the free cells of ``grid`` (a configuration space:
    see :func:`cspace`) from ``start`` to within ``goal_tolerance`` (m) of ``goal``; None when
    none exists.

    8-connected A* from the start's cell, then string pulling over the chain ``start, cell
    centres, goal`` so the length is close to the any-angle length; the last chord is cut where
    it enters the goal tolerance. ``snap_start`` (m): a start in a blocked cell starts at the
    nearest free cell within that distance instead of failing; ``snap_goal`` (m): free cells
    within that distance of the goal end the search too, and the path then ends on the goal.
    """
    from . import _gridkernels as k

    sx, sy = float(start[0]), float(start[1])
    gx, gy = float(goal[0]), float(goal[1])
    tol = max(0.0, float(goal_tolerance))
    if math.hypot(gx - sx, gy - sy) <= tol:
        return PathResult(0.0, np.array([[sx, sy]]))
    h, w = grid.shape
    res = grid.resolution
    si, sj = grid.cell((sx, sy))
    if not (0 <= si < h and 0 <= sj < w) or grid.occupied[si, sj]:
        found = _nearest_free(grid, (sx, sy), snap_start) if snap_start > 0 else None
        if found is None:
            return None
        si, sj = found
    goal_radius = max(tol, snap_goal)
    goal_mask = _goal_cells(grid, (gx, gy), goal_radius)
    if not goal_mask.any():
        return None
    free = np.ascontiguousarray(~grid.occupied, dtype=np.uint8)
    # the goal's own cell counts too: its centre is up to half a diagonal from the goal
    h_radius = max(goal_radius / res, math.sqrt(0.5))
    reached, parent = k.astar(free, si * w + sj, goal_mask, gy / res, gx / res, h_radius)
    if reached < 0:
        return None
    chain = []
    c = int(reached)
    while c >= 0:
        chain.append(c)
        c = int(parent[c])
    cells = np.array(chain[::-1], dtype=np.int64)
    centres = np.column_stack([cells % w + 0.5, cells // w + 0.5])  # (x, y) cell units
    pts = [np.array([[sx / res, sy / res]]), centres]
    last = centres[-1] * res
    if math.hypot(last[0] - gx, last[1] - gy) > tol:
        pts.append(np.array([[gx / res, gy / res]]))  # a snapped goal, or tolerance 0
    chain_pts = np.ascontiguousarray(np.vstack(pts))
    points = _taut(free, chain_pts) * res
    if tol > 0:
        points = _cut_at_disc(points, (gx, gy), tol)
    return PathResult(_polyline_length(points), points)


def _cut_at_disc(points: np.ndarray, centre: Point, radius: float) -> np.ndarray:
    """The polyline ``points`` ``(K, 2)`` up to where it first comes within ``radius`` of
    ``centre`` (unchanged when it never does)."""
    c = np.asarray(centre)
    for n in range(1, len(points)):
        a, b = points[n - 1], points[n]
        d = b - a
        f = a - c
        qa = float(d @ d)
        qb = 2.0 * float(f @ d)
        qc = float(f @ f) - radius * radius
        disc = qb * qb - 4.0 * qa * qc
        if qa == 0.0 or disc < 0.0:
            continue
        t = (-qb - math.sqrt(disc)) / (2.0 * qa)  # the chord's first crossing of the circle
        if 0.0 <= t <= 1.0:
            return np.vstack([points[:n], a + t * d])
    return points


def _taut(free: np.ndarray, chain: np.ndarray) -> np.ndarray:
    """String-pull ``chain`` ``(K, 2)`` (cell units) on ``free``, then again, alternately
    backwards and forwards, over the pulled path resampled once per cell, while it shortens.

    One greedy pass keeps points of the grid chain only; the taut path bends at tangent points
    between them. Each pass over the resampled path can move a bend anywhere along the last one.
    """
    from . import _gridkernels as k

    pts = chain[k.pull(free, chain)]
    length = _polyline_length(pts)
    for n in range(PULL_PASSES):
        dense = _resample_keep(pts, 1.0)
        if n % 2 == 0:
            cand = dense[::-1][k.pull(free, np.ascontiguousarray(dense[::-1]))][::-1]
        else:
            cand = dense[k.pull(free, dense)]
        cand_length = _polyline_length(cand)
        if cand_length >= length - PULL_GAIN:
            break
        pts, length = cand, cand_length
    return np.ascontiguousarray(pts)


def _resample_keep(points: np.ndarray, spacing: float) -> np.ndarray:
    """The polyline ``points`` with points added so no two are more than ``spacing`` apart."""
    out = [points[:1]]
    for a, b in itertools.pairwise(points):
        n = max(1, math.ceil(math.dist(a, b) / spacing))
        t = np.arange(1, n + 1)[:, None] / n
        out.append(a + t * (b - a))
    return np.ascontiguousarray(np.vstack(out))


def shortest_path(
    world: World,
    start: Sequence[float],
    goal: Sequence[float],
    *,
    radius: float | None = None,
    goal_tolerance: float = 0.0,
    resolution: float = DEFAULT_RESOLUTION,
) -> PathResult | None:
    """The shortest path of the robot's disc (``radius``, default ``world.robot_radius``) from
    ``start`` (x, y) to within ``goal_tolerance`` of ``goal``, planned on the world's
    configuration space at ``resolution`` (see :func:`path_on_grid`); None when there is none.

    A start or goal that the world's exact geometry finds free for the disc is never refused for
    the grid's sake: it snaps to a free cell up to ``SNAP_CELLS`` away.
    """
    r = world.robot_radius if radius is None else float(radius)
    grid = cspace(world, r, resolution)
    s = (float(start[0]), float(start[1]))
    g = (float(goal[0]), float(goal[1]))
    if not world.free(np.array([s]), r)[0]:
        return None
    snap = SNAP_CELLS * resolution
    goal_snap = snap if world.free(np.array([g]), r)[0] else 0.0
    return path_on_grid(
        grid, s, g, goal_tolerance=goal_tolerance, snap_start=snap, snap_goal=goal_snap
    )


# ---------------------------------------------------------------- passability


@dataclass(frozen=True, eq=False)
class Passability:
    """Whether the robot's disc fits at the start and reaches every target in sequence.

    ``legs`` holds the shortest path of every leg found (all of them when ``passable``): leg ``k``
    runs from where leg ``k - 1`` entered target ``k - 1``'s radius (the start for ``k = 0``) to
    within the target radius of target ``k``. ``reason`` names the first failure ("" when passable).
    """

    passable: bool
    reason: str
    legs: tuple[PathResult, ...]

    def __bool__(self) -> bool:
        return self.passable

    @property
    def length(self) -> float:
        """Total length (m) of the legs found."""
        return float(sum(leg.length for leg in self.legs))


def _fmt(p: Sequence[float]) -> str:
    return f"({p[0]:.2f}, {p[1]:.2f})"


def passable(
    world: World, *, radius: float | None = None, resolution: float = DEFAULT_RESOLUTION
) -> Passability:
    """Check that the start is free for the disc (``radius``, default the world's robot radius)
    and that every target is reachable, within the world's target radius, from where the robot
    reached the previous one."""
    r = world.robot_radius if radius is None else float(radius)
    start = (world.robot_start[0], world.robot_start[1])
    if not world.free(np.array([start]), r)[0]:
        return Passability(
            False, f"the start {_fmt(start)} is not free for a disc of radius {r:g} m", ()
        )
    legs: list[PathResult] = []
    here: Point = start
    for n, target in enumerate(world.targets):
        path = shortest_path(
            world,
            here,
            target,
            radius=r,
            goal_tolerance=world.target_radius,
            resolution=resolution,
        )
        if path is None:
            src = "the start" if n == 0 else f"target {n - 1}"
            return Passability(
                False,
                f"target {n} {_fmt(target)} is unreachable from {src} {_fmt(here)} "
                f"for a disc of radius {r:g} m (within {world.target_radius:g} m)",
                tuple(legs),
            )
        legs.append(path)
        here = path.end
    return Passability(True, "", tuple(legs))


# ---------------------------------------------------------------- difficulty


def _resample(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points ``(N, 2)`` every ``spacing`` m along the polyline ``points`` (both ends kept)."""
    if len(points) < 2:
        return points.copy()
    seg = np.diff(points, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    total = cum[-1]
    if total == 0.0:
        return points[:1].copy()
    n = max(2, math.ceil(total / spacing) + 1)
    s = np.linspace(0.0, total, n)
    x = np.interp(s, cum, points[:, 0])
    y = np.interp(s, cum, points[:, 1])
    return np.column_stack([x, y])


def _view(world: World, samples: np.ndarray) -> tuple[float, float, float]:
    """Mean visibility, dispersion and characteristic dimension over the sample points."""
    angles = -math.pi + (2.0 * math.pi / VIEW_RAYS) * np.arange(VIEW_RAYS)
    beams = prepare_beams(angles)
    segs = prepare_segments(world.segments)
    vis, disp, dim = [], [], []
    half = VIEW_RAYS // 2
    for x, y in samples:
        ranges, _ = cast((float(x), float(y), 0.0), beams, segs, VIEW_RANGE, False)
        ranges = np.minimum(ranges, VIEW_RANGE)
        vis.append(float(ranges.mean()))
        blocked = ranges < VIEW_RANGE
        disp.append(float(np.count_nonzero(blocked != np.roll(blocked, 1))))
        dim.append(float(np.min(ranges[:half] + ranges[half:])))
    return float(np.mean(vis)), float(np.mean(disp)), float(np.mean(dim))


def difficulty(
    world: World,
    path: PathResult | Passability | None = None,
    *,
    radius: float | None = None,
    resolution: float = DEFAULT_RESOLUTION,
) -> dict[str, float]:
    """Difficulty measures of ``world`` along ``path`` (default: the legs of :func:`passable`
    for a disc of ``radius``, default the world's robot radius), in the spirit of BARN's
    (Perille et al. 2020). Raises ValueError when the world is impassable. Keys (floats):

    - ``path_length`` (m): the path's length (all legs);
    - ``tortuosity``: path length over the straight-line distance between each leg's ends
      (1 in an empty room; BARN's arc-chord ratio);
    - ``clearance_mean`` / ``clearance_min`` (m): exact distance from the robot's centre to the
      nearest obstacle edge or wall, sampled once per cell along the path (BARN's "distance to
      closest obstacle"). The shortest path grazes what it turns around, so the minimum is about
      the robot's radius whenever the path bends;
    - ``bottleneck`` (m): the largest clearance that some path from each leg's start to its goal
      keeps everywhere (a widest-path search on the clearance map, within half a cell): half the
      narrowest passage the robot must pass; the smallest over legs. Impassable below the
      robot's radius;
    - ``visibility`` (m): the mean length of ``VIEW_RAYS`` rays cast all around points every
      ``VIEW_SPACING`` m along the path, each clipped at ``VIEW_RANGE`` (BARN's "average
      visibility");
    - ``dispersion``: the mean number of changes between a ray that hits within ``VIEW_RANGE``
      and one that does not, going around the same rays (BARN's dispersion: how many openings);
    - ``characteristic_dimension`` (m): the mean, over the same points, of the narrowest
      width through the point (the smallest sum of two opposite rays) (BARN's);
    - ``free_fraction``: the fraction of the world's cells where the centre of the disc of
      ``radius`` may be.
    """
    if path is None:
        path = passable(world, radius=radius, resolution=resolution)
    if isinstance(path, Passability):
        if not path.passable:
            raise ValueError(f"{world.name}: impassable: {path.reason}")
        legs = list(path.legs)
    else:
        legs = [path]
    if not legs:
        raise ValueError(f"{world.name}: no path to measure (the world has no targets)")
    length = float(sum(leg.length for leg in legs))
    chord = float(sum(math.dist(leg.points[0], leg.points[-1]) for leg in legs))
    spacing = resolution / _CLEARANCE_SAMPLES_PER_CELL
    dense = np.vstack([_resample(leg.points, spacing) for leg in legs])
    d2 = np.min(disc_clearance2(dense, world.segments), axis=1)
    clearance = np.sqrt(d2)
    views = np.vstack([_resample(leg.points, VIEW_SPACING) for leg in legs])
    visibility, dispersion, dimension = _view(world, views)
    raw = cspace(world, 0.0, resolution)
    config = cspace(world, radius, resolution)
    return {
        "path_length": length,
        "tortuosity": length / chord if chord > 0 else 1.0,
        "clearance_mean": float(clearance.mean()),
        "clearance_min": float(clearance.min()),
        "bottleneck": min(_bottleneck(world, raw, leg, resolution) for leg in legs),
        "visibility": visibility,
        "dispersion": dispersion,
        "characteristic_dimension": dimension,
        "free_fraction": float(np.count_nonzero(~config.occupied) / config.occupied.size),
    }


def _bottleneck(world: World, raw: Grid, leg: PathResult, resolution: float) -> float:
    """The widest-path clearance (m) from the leg's start cell to the cells where it ends."""
    from . import _gridkernels as k

    clear = raw.clearance_map()
    h, w = raw.shape
    si, sj = raw.cell(leg.points[0])
    ei, ej = raw.cell(leg.points[-1])
    if not (0 <= si < h and 0 <= sj < w and 0 <= ei < h and 0 <= ej < w):
        return 0.0
    goal = np.zeros((h, w), dtype=np.uint8)
    goal[ei, ej] = 1
    free = np.ascontiguousarray(~raw.occupied, dtype=np.uint8)
    b = k.widest(np.ascontiguousarray(clear), free, si * w + sj, goal)
    return float(max(b, 0.0))
