"""ARIA / MobileSim ``.map`` files (ArMap's text format) read as 2D obstacles, start and goals.

The format (AriaCoda ``src/ArMap.cpp``, "Map File Format"): a ``2D-Map`` line (or
``2D-Map-Ex``, ``-Ex2`` .. ``-Ex4``), ``Key: values`` metadata lines, then a ``LINES`` section of
``x1 y1 x2 y2`` lines and a ``DATA`` section of ``x y`` points, all in millimetres::

    2D-Map
    MinPos: 0 0
    MaxPos: 10000 8000
    Cairn: RobotHome 1000 1000 90.0 "" ICON "home"
    Cairn: Goal 9000 7000 0.0 "" ICON "far corner"
    LINES
    0 0 10000 0
    DATA
    5000 4000

    from hsoc.server.sim.ariamap import load_ariamap
    geom = load_ariamap(Path("lab.map"), "lab.map")      # a MapGeometry, map frame (metres)

A LINE becomes a rectangle LINE_THICKNESS thick along it (half a thickness longer at each end,
so lines that meet at a corner close it); DATA points mark cells of DATA_RESOLUTION, merged into
rectangles (:mod:`server.sim.cells`). The first ``Cairn: RobotHome`` is the start (its theta in
degrees the heading), every ``Cairn: Goal`` / ``GoalWithHeading`` (and goal types a ``MapInfo:
GoalType Name=...`` line defines) a target, in file order. The bounds are the box of MinPos /
MaxPos, LineMinPos / LineMaxPos, the obstacles, start and goals, plus a margin
(:data:`server.sim.mapworld.BOUNDS_MARGIN`). Sections of other sensors (``Name_DATA``,
``Name_LINES``) are skipped with a warning; forbidden lines and areas are not obstacles.
"""

from __future__ import annotations

import math
import shlex
from pathlib import Path

import numpy as np

from .cells import MAX_LATTICE_CELLS, cell_boxes, merge_cells
from .geometry import rectangle
from .mapworld import MapGeometry, read_capped
from .task import Task, map_stem
from .world import Polygon, WorldError

#: A LINE is a wall this thick (m): thin against a robot (0.5 m) and a 0.1 m cell, thick enough
#: that a disc sliding along it meets its face rather than its end.
LINE_THICKNESS = 0.02
#: DATA points mark cells of this side (m): ARIA's laser maps store points at about 0.1 m
#: (Mapper3's default grid), so neighbouring points fill neighbouring cells.
DATA_RESOLUTION = 0.1
#: The map's units: millimetres.
MM = 1e-3
INTROS = ("2D-Map", "2D-Map-Ex", "2D-Map-Ex2", "2D-Map-Ex3", "2D-Map-Ex4")
GOAL_CAIRNS = frozenset({"Goal", "GoalWithHeading"})
_BOX_KEYS = ("MinPos", "MaxPos", "LineMinPos", "LineMaxPos")


class _Reader:
    def __init__(self, label: str) -> None:
        self.label = label
        self.lines: list[tuple[int, float, float, float, float]] = []
        self.points: list[tuple[float, float]] = []  # mm
        self.header: dict[str, tuple[float, float]] = {}
        self.counts: dict[str, tuple[int, int]] = {}  # NumPoints/NumLines: (value, line)
        self.homes: list[tuple[float, float, float]] = []
        self.goals: list[tuple[float, float]] = []
        self.goal_types = set(GOAL_CAIRNS)
        self.skipped: dict[str, int] = {}

    def fail(self, n: int, reason: str) -> WorldError:
        return WorldError(f"{self.label}: line {n}: {reason}")

    def numbers(self, parts: list[str], k: int, n: int, what: str) -> list[float]:
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            vals = []
        if len(vals) != k or not all(math.isfinite(v) for v in vals):
            raise self.fail(n, f"{what}: expected {k} numbers, got {' '.join(parts)!r}")
        return vals

    def read(self, text: str) -> None:
        lines = text.splitlines()
        first = next((i for i, ln in enumerate(lines) if ln.strip()), None)
        if first is None or lines[first].strip().lstrip("\ufeff") not in INTROS:
            got = lines[first].strip()[:40] if first is not None else ""
            raise WorldError(
                f"{self.label}: line {(first or 0) + 1}: not an ARIA map (expected "
                f"{' / '.join(INTROS[:2])}, got {got!r})"
            )
        section = ""  # "" header, "LINES", "DATA", or "skip:<name>"
        for i in range(first + 1, len(lines)):
            n = i + 1
            line = lines[i].strip()
            if not line:
                continue
            if line in ("LINES", "DATA"):
                section = line
                continue
            if line.endswith(("_LINES", "_DATA")) and " " not in line:
                section = "skip:" + line
                self.skipped.setdefault(line, 0)
                continue
            if section == "LINES":
                x1, y1, x2, y2 = self.numbers(line.split(), 4, n, "LINES")
                self.lines.append((n, x1 * MM, y1 * MM, x2 * MM, y2 * MM))
            elif section == "DATA":
                x, y = self.numbers(line.split(), 2, n, "DATA")
                self.points.append((x, y))  # mm: gridded in mm, so a cell edge is exact
            elif section:
                self.skipped[section[5:]] += 1
            else:
                self.metadata(line, n)

    def metadata(self, line: str, n: int) -> None:
        key, sep, rest = line.partition(":")
        if not sep or not key or " " in key:
            raise self.fail(n, f"expected 'Key: values', LINES or DATA, got {line[:60]!r}")
        parts = rest.split()
        if key in _BOX_KEYS:
            x, y = self.numbers(parts, 2, n, key)
            self.header[key] = (x * MM, y * MM)
        elif key in ("NumPoints", "NumLines"):
            (v,) = self.numbers(parts, 1, n, key)
            self.counts[key] = (int(v), n)
        elif key == "RobotHome":  # an old header form: RobotHome: x y [theta]
            vals = [*self.numbers(parts, 2 if len(parts) == 2 else 3, n, key), 0.0]
            self.homes.append((vals[0] * MM, vals[1] * MM, vals[2]))
        elif key == "MapInfo":
            self.map_info(rest, n)
        elif key == "Cairn":
            self.cairn(rest, n)

    def map_info(self, rest: str, n: int) -> None:
        try:
            tokens = shlex.split(rest)
        except ValueError as e:
            raise self.fail(n, f"MapInfo: {e}") from None
        if tokens and tokens[0] == "GoalType":
            for t in tokens[1:]:
                if t.startswith("Name="):
                    self.goal_types.add(t[len("Name=") :])

    def cairn(self, rest: str, n: int) -> None:
        try:
            tokens = shlex.split(rest)
        except ValueError as e:
            raise self.fail(n, f"Cairn: {e}") from None
        if len(tokens) < 4:
            raise self.fail(n, f"Cairn: expected Type X Y Theta ..., got {rest.strip()!r}")
        kind = tokens[0]
        if kind != "RobotHome" and kind not in self.goal_types:
            return
        x, y, th = self.numbers(tokens[1:4], 3, n, f"Cairn: {kind}")
        if kind == "RobotHome":
            self.homes.append((x * MM, y * MM, th))
        else:
            self.goals.append((x * MM, y * MM))

    def warnings(self) -> list[str]:
        out = [
            f"skipped {k} ({v} entries): only the default sensor's LINES and DATA are read"
            for k, v in self.skipped.items()
        ]
        for key, have in (("NumPoints", len(self.points)), ("NumLines", len(self.lines))):
            if key in self.counts and self.counts[key][0] != have:
                v, n = self.counts[key]
                out.append(
                    f"{key} (line {n}) says {v}, the file has {have}: the file's count is used"
                )
        if len(self.homes) > 1:
            out.append(f"{len(self.homes)} RobotHome cairns: the first is the start")
        return out


def load_ariamap(path: Path, label: str) -> MapGeometry:
    """Read an ARIA ``.map`` into obstacles, a start and goals in its own frame (metres)."""
    raw = read_capped(path, label, gz=False)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")  # Mapper3 wrote the system's 8-bit code page
    r = _Reader(label)
    r.read(text)
    polys: list[Polygon] = []
    labels: list[str] = []
    for n, x1, y1, x2, y2 in r.lines:
        length = math.hypot(x2 - x1, y2 - y1)
        angle = math.atan2(y2 - y1, x2 - x1) if length > 0 else 0.0
        arr = rectangle(
            (0.5 * (x1 + x2), 0.5 * (y1 + y2)), (length + LINE_THICKNESS, LINE_THICKNESS), angle
        )
        polys.append(tuple((float(px), float(py)) for px, py in arr))
        labels.append(f"LINES line {n}")
    if r.points:
        cell_mm = round(DATA_RESOLUTION / MM)
        idx = np.floor_divide(np.asarray(r.points), cell_mm).astype(np.int64)
        lo = idx.min(axis=0)
        idx -= lo
        w, h = (idx.max(axis=0) + 1).tolist()
        if w * h > MAX_LATTICE_CELLS:
            raise WorldError(
                f"{label}: DATA points span {w * DATA_RESOLUTION:g} x {h * DATA_RESOLUTION:g} m, "
                f"more than {MAX_LATTICE_CELLS} cells of {DATA_RESOLUTION:g} m"
            )
        occ = np.zeros((h, w), dtype=bool)
        occ[idx[:, 1], idx[:, 0]] = True
        origin = (float(lo[0] * DATA_RESOLUTION), float(lo[1] * DATA_RESOLUTION))
        rects = merge_cells(occ)
        for x0, y0, x1, y1 in cell_boxes(rects, DATA_RESOLUTION, origin):
            polys.append(((x0, y0), (x1, y0), (x1, y1), (x0, y1)))
            labels.append("DATA points")
    if not polys:
        raise WorldError(f"{label}: no obstacles (no LINES or DATA entries)")
    task = Task()
    if r.homes or r.goals:
        sources = {}
        if r.homes:
            sources["start"] = label
        if r.goals:
            sources["targets"] = label
        task = Task(
            start=r.homes[0] if r.homes else None,
            targets=tuple(r.goals) if r.goals else None,
            sources=sources,
        )
    extent = None
    corners = [r.header[k] for k in _BOX_KEYS if k in r.header]
    if corners:
        c = np.asarray(corners)
        extent = (
            float(c[:, 0].min()),
            float(c[:, 1].min()),
            float(c[:, 0].max()),
            float(c[:, 1].max()),
        )
    return MapGeometry(
        name=map_stem(path.name),
        obstacles=tuple(polys),
        labels=tuple(labels),
        extent=extent,
        task=task,
        description=f"ARIA map {path.name} ({len(r.lines)} lines, {len(r.points)} points)",
        warnings=tuple(r.warnings()),
    )
