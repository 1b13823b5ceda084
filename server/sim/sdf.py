"""Gazebo SDF worlds (``.world``, ``.sdf``, plain or gzip) read as 2D obstacles: BARN as shipped.

Only what blocks a ground robot is read: the ``collision`` geometry (``box`` and ``cylinder``)
of static models, placed by the model's pose composed with its link's and its collision's (x, y
and yaw; a tilted roll or pitch is ignored with a warning). A ``<state>`` section, where the
file has one, overrides the model poses (and a link's, which it gives in the world frame), as
Gazebo does when it loads the world. Ground planes, lights, visuals, and ``<include>``s (a
model by URI, which cannot be resolved here) are skipped; non-static models and other geometry
(mesh, sphere, ...) are skipped with a counted warning::

    from hsoc.server.sim.sdf import load_sdf
    geom = load_sdf(Path("world_0.world.gz"), "world_0.world.gz")   # a MapGeometry, map frame

Shapes: a cylinder of radius <= SMALL_CYLINDER is its circumscribed square (side 2 r, turned by
its yaw), as the BARN measurement of issue 27 used; a larger one the circumscribed regular
CYLINDER_SIDES-gon; a box its rectangle. Equal axis-aligned squares on one lattice (BARN's 0.15 m
grid of 0.075 m cylinders) are merged into rectangles (:mod:`server.sim.cells`), the same area:
BARN world 0's 209 cylinders (836 segments as squares) become 40 rectangles (160 segments),
world 250's 365 (1460) become 110 (440).

The XML is read with :mod:`xml.etree` after refusing any DTD or entity declaration (no entity
expansion, no external resources) and anything over MAX_FILE_BYTES once decompressed.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .cells import cell_boxes, lattice_cells, merge_cells
from .geometry import Pose, compose, rectangle
from .mapworld import MapGeometry, read_capped
from .task import map_stem
from .world import Polygon, WorldError

#: Cylinders up to this radius (m) become squares: BARN's are 0.075 m. A square misstates a
#: circle's outline by at most (sqrt 2 - 1) r = 4 cm here, less than the 0.15 m grid step.
SMALL_CYLINDER = 0.1
#: Larger cylinders become this many-sided regular polygons, circumscribed: the outline is off
#: by under 2 % of the radius (1 / cos(pi / 16) - 1).
CYLINDER_SIDES = 16
#: Two squares are of one size when their sides differ by less than this (m).
SIDE_TOLERANCE = 1e-6
#: A yaw within this (rad) of a multiple of 90 degrees is axis-aligned for merging.
YAW_TOLERANCE = 1e-6
#: Roll or pitch above this (rad) tilts a shape out of the plane: warned about, then ignored.
TILT_TOLERANCE = 1e-3
#: A merged rectangle's label names this many of its models, then counts the rest.
_LABEL_NAMES = 2
#: Models nest (SDF >= 1.5) at most this deep here: real worlds nest two or three levels, and a
#: bound keeps a hostile file from exhausting the stack.
MAX_NESTING = 32

_DENIED = (b"<!DOCTYPE", b"<!ENTITY")
_SKIPPED_GEOMETRY = frozenset({"plane", "empty"})


@dataclass
class _Square:
    centre: tuple[float, float]
    side: float
    yaw: float
    label: str
    model: str


class _Reader:
    """One file's models, with the label for errors and the counts for warnings."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.polys: list[Polygon] = []
        self.labels: list[str] = []
        self.squares: list[_Square] = []
        self.nonstatic: list[str] = []
        self.other_geometry: dict[str, list[str]] = {}
        self.tilted: list[str] = []
        self.includes = 0
        self.state_models: dict[str, ET.Element] = {}
        self.parts: dict[int, tuple[tuple[float, float, str], ...]] = {}

    def fail(self, where: str, reason: str) -> WorldError:
        return WorldError(f"{self.label}: {where}: {reason}")

    # -- values

    def pose(self, el: ET.Element | None, where: str) -> tuple[Pose, bool]:
        """An element's ``<pose>`` as (x, y, yaw) and whether it tilts; identity when absent."""
        if el is None:
            return (0.0, 0.0, 0.0), False
        p = el.find("pose")
        if p is None:
            return (0.0, 0.0, 0.0), False
        for attr in ("frame", "relative_to"):
            if p.get(attr):
                raise self.fail(
                    f"{where}: pose",
                    f"{attr}='{p.get(attr)}' is not supported (only poses relative to the parent)",
                )
        if p.get("rotation_format", "euler_rpy") != "euler_rpy":
            raise self.fail(f"{where}: pose", "only rotation_format='euler_rpy' is supported")
        vals = self.floats(p.text, where + ": pose", 6)
        if p.get("degrees", "false").strip().lower() in ("1", "true"):
            vals = vals[:3] + [math.radians(v) for v in vals[3:]]
        x, y, _z, roll, pitch, yaw = vals
        tilt = (
            abs(math.remainder(roll, math.pi)) > TILT_TOLERANCE
            or abs(math.remainder(pitch, math.pi)) > TILT_TOLERANCE
        )
        return (x, y, yaw), tilt

    def floats(self, text: str | None, where: str, n: int) -> list[float]:
        parts = (text or "").split()
        try:
            vals = [float(v) for v in parts]
        except ValueError:
            vals = []
        if len(vals) != n or not all(math.isfinite(v) for v in vals):
            raise self.fail(where, f"must be {n} numbers, got {text!r}")
        return vals

    def positive(self, el: ET.Element, tag: str, where: str, n: int = 1) -> list[float]:
        child = el.find(tag)
        if child is None:
            raise self.fail(where, f"has no <{tag}>")
        vals = self.floats(child.text, f"{where} {tag}", n)
        if not all(v > 0 for v in vals):
            raise self.fail(f"{where} {tag}", f"must be positive, got {child.text!r}")
        return vals

    # -- structure

    def model(self, m: ET.Element, parent: Pose, prefix: str = "", depth: int = 0) -> None:
        name = prefix + (m.get("name") or "?")
        where = f"model '{name}'"
        if depth > MAX_NESTING:
            raise self.fail(where, f"models nest more than {MAX_NESTING} deep")
        static_el = m.find("static")
        static = static_el is not None and (static_el.text or "").strip().lower() in ("1", "true")
        if not static and not prefix:
            if any(m.iter("collision")):
                self.nonstatic.append(name)
            return
        own, tilt = self.pose(m, where)
        state = self.state_models.get(name) if not prefix else None
        state_links: dict[str, ET.Element] = {}
        if state is not None:
            own, tilt = self.pose(state, f"state of {where}")
            state_links = {ln.get("name") or "?": ln for ln in state.findall("link")}
            pose = own  # a state pose is in the world frame
        else:
            pose = compose(parent, own)
        if tilt:
            self.tilted.append(name)
        for link in m.findall("link"):
            lname = link.get("name") or "?"
            lwhere = f"{where}: link '{lname}'"
            if lname in state_links and state_links[lname].find("pose") is not None:
                lpose, ltilt = self.pose(state_links[lname], f"state of {lwhere}")
            else:
                rel, ltilt = self.pose(link, lwhere)
                lpose = compose(pose, rel)
            if ltilt:
                self.tilted.append(f"{name}::{lname}")
            for col in link.findall("collision"):
                self.collision(col, lpose, name, f"{lwhere}: collision '{col.get('name') or '?'}'")
        for sub in m.findall("model"):  # nested models (SDF >= 1.5): relative to this one
            self.model(sub, pose, prefix=name + "::", depth=depth + 1)
        self.includes += len(m.findall("include"))

    def collision(self, col: ET.Element, link_pose: Pose, model: str, where: str) -> None:
        rel, tilt = self.pose(col, where)
        if tilt:
            self.tilted.append(where)
        x, y, yaw = compose(link_pose, rel)
        geom = col.find("geometry")
        shapes = list(geom) if geom is not None else []
        if not shapes:
            raise self.fail(where, "has no <geometry>")
        shape = shapes[0]
        label = f"model '{model}'"
        if shape.tag == "box":
            sx, sy, _sz = self.positive(shape, "size", f"{where}: box", 3)
            if abs(sx - sy) < SIDE_TOLERANCE:
                self.squares.append(_Square((x, y), sx, yaw, label, model))
            else:
                self.add(rectangle((x, y), (sx, sy), yaw), label)
        elif shape.tag == "cylinder":
            (r,) = self.positive(shape, "radius", f"{where}: cylinder")
            if r <= SMALL_CYLINDER:
                self.squares.append(_Square((x, y), 2.0 * r, yaw, label, model))
            else:
                self.add(_ngon((x, y), r, yaw), label)
        elif shape.tag not in _SKIPPED_GEOMETRY:
            self.other_geometry.setdefault(shape.tag, []).append(model)

    def add(self, arr: np.ndarray, label: str) -> None:
        self.polys.append(tuple((float(px), float(py)) for px, py in arr))
        self.labels.append(label)

    # -- merging

    def merge_squares(self) -> None:
        """Equal axis-aligned squares on a common lattice become merged rectangles."""
        pending = [s for s in self.squares if _axis_aligned(s.yaw)]
        for s in self.squares:
            if not _axis_aligned(s.yaw):
                self.add(rectangle(s.centre, (s.side, s.side), s.yaw), s.label)
        while pending:
            side = pending[0].side
            same = [s for s in pending if abs(s.side - side) < SIDE_TOLERANCE]
            pending = [s for s in pending if abs(s.side - side) >= SIDE_TOLERANCE]
            while same:
                centres = np.array([s.centre for s in same])
                found = lattice_cells(centres, side)
                if found is None:
                    for s in same:
                        self.add(rectangle(s.centre, (side, side), 0.0), s.label)
                    break
                occ, origin, on = found
                members = [s for s, k in zip(same, on, strict=True) if k]
                self.add_merged(occ, origin, side, members)
                same = [s for s, k in zip(same, on, strict=True) if not k]

    def add_merged(
        self, occ: np.ndarray, origin: tuple[float, float], side: float, members: list[_Square]
    ) -> None:
        cells: dict[tuple[int, int], list[_Square]] = {}
        for s in members:
            ix = round((s.centre[0] - origin[0]) / side - 0.5)
            iy = round((s.centre[1] - origin[1]) / side - 0.5)
            cells.setdefault((iy, ix), []).append(s)
        rects = merge_cells(occ)
        for (iy, ix, rows, cols), (x0, y0, x1, y1) in zip(
            rects, cell_boxes(rects, side, origin), strict=True
        ):
            inside = [
                s
                for jy in range(iy, iy + rows)
                for jx in range(ix, ix + cols)
                for s in cells.get((jy, jx), [])
            ]
            if len(inside) > 1:
                self.parts[len(self.polys)] = tuple((*s.centre, s.label) for s in inside)
            label = _merged_label([s.model for s in inside])
            self.add(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), label)

    def warnings(self) -> list[str]:
        out = []
        if self.nonstatic:
            out.append(
                f"ignored {len(self.nonstatic)} non-static model(s) ({_names(self.nonstatic)}): "
                "only static models are obstacles"
            )
        for tag, models in sorted(self.other_geometry.items()):
            out.append(
                f"ignored {len(models)} <{tag}> collision(s) ({_names(models)}): only box and "
                "cylinder geometry is read"
            )
        if self.tilted:
            out.append(
                f"{len(self.tilted)} pose(s) with roll or pitch ({_names(self.tilted)}): only "
                "x, y and yaw are used"
            )
        if self.includes:
            out.append(f"ignored {self.includes} <include>(s): models by URI are not resolved")
        return out


def load_sdf(path: Path, label: str) -> MapGeometry:
    """Read a Gazebo SDF world (plain or gzip) into obstacles in its own frame."""
    data = read_capped(path, label)
    if b"\x00" in data:
        raise WorldError(f"{label}: has NUL bytes: not an SDF file (UTF-8 text, maybe gzipped)")
    for bad in _DENIED:
        if bad in data:
            raise WorldError(
                f"{label}: contains {bad.decode()}: DTDs and entities are refused (SDF has none)"
            )
    try:
        root = ET.fromstring(data)
    except ET.ParseError as e:
        raise WorldError(f"{label}: XML syntax error: {e}") from None
    if root.tag != "sdf":
        raise WorldError(f"{label}: not an SDF file (the root element is <{root.tag}>, not <sdf>)")
    world = root.find("world")
    scope = world if world is not None else root
    r = _Reader(label)
    state = scope.find("state")
    if state is not None:
        r.state_models = {m.get("name") or "?": m for m in state.findall("model")}
    r.includes = len(scope.findall("include"))
    for m in scope.findall("model"):
        r.model(m, (0.0, 0.0, 0.0))
    r.merge_squares()
    if not r.polys:
        raise WorldError(
            f"{label}: no obstacles (no static model with box or cylinder collision geometry)"
            + "".join(f"; {w}" for w in r.warnings())
        )
    name = (world.get("name") if world is not None else None) or ""
    stem = map_stem(path.name)
    return MapGeometry(
        name=stem,
        obstacles=tuple(r.polys),
        labels=tuple(r.labels),
        description=f"Gazebo world '{name}' from {path.name}" if name else f"from {path.name}",
        warnings=tuple(r.warnings()),
        parts=r.parts,
    )


def _axis_aligned(yaw: float) -> bool:
    return abs(math.remainder(yaw, math.pi / 2)) < YAW_TOLERANCE


def _ngon(centre: tuple[float, float], r: float, yaw: float) -> np.ndarray:
    """A regular CYLINDER_SIDES-gon circumscribing the circle of radius r (counter-clockwise)."""
    k = np.arange(CYLINDER_SIDES)
    a = yaw + (k + 0.5) * (2 * math.pi / CYLINDER_SIDES)
    rv = r / math.cos(math.pi / CYLINDER_SIDES)
    return np.column_stack([centre[0] + rv * np.cos(a), centre[1] + rv * np.sin(a)])


def _names(names: list[str]) -> str:
    shown = ", ".join(f"'{n}'" for n in names[:3])
    return shown + (f" and {len(names) - 3} more" if len(names) > 3 else "")


def _merged_label(models: list[str]) -> str:
    uniq = list(dict.fromkeys(models))
    if len(uniq) == 1:
        return f"model '{uniq[0]}'"
    shown = ", ".join(f"'{n}'" for n in uniq[:_LABEL_NAMES])
    rest = len(uniq) - _LABEL_NAMES
    return f"models {shown}" + (f" and {rest} more" if rest > 0 else "") + " (merged)"
