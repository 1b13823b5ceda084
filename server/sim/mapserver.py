"""ROS map_server / Nav2 maps (a YAML file naming a PGM or PNG image) read as 2D obstacles.

The YAML is Nav2's (``map_io.cpp``): ``image`` (relative to the YAML's folder), ``resolution``
(m per pixel), ``origin`` ``[x, y, yaw]`` (the map-frame pose of the lower-left pixel's corner),
``negate``, ``occupied_thresh``, ``free_thresh`` (all required, as Nav2 requires them) and
``mode`` (optional: ``trinary``, the default, ``scale`` or ``raw``)::

    image: lab.pgm
    resolution: 0.05
    origin: [-10.0, -10.0, 0.0]
    negate: 0
    occupied_thresh: 0.65
    free_thresh: 0.196

    from hsoc.server.sim.mapserver import load_mapserver
    geom = load_mapserver(Path("lab.yaml"), "lab.yaml")     # a MapGeometry, map frame

Each pixel is classified as Nav2 classifies it (``occ`` = 1 - brightness, or the brightness with
``negate``): trinary -- occupied above ``occupied_thresh``, free below ``free_thresh``, unknown
between (an alpha channel is averaged in, as Nav2 does); scale -- the same, except that values
between are costs, an obstacle only at 100 as Nav2's costmap's lethal threshold says, and a
transparent pixel is unknown; raw -- the pixel value itself, 100 occupied, above 100 unknown.
UNKNOWN CELLS ARE OBSTACLES here (nobody knows the robot may go there). Occupied and unknown
cells are merged into rectangles (:mod:`server.sim.cells`); the World's bounds are the image's
extent. A rotated map (origin yaw != 0) is refused: Nav2's own costmaps ignore that yaw.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .cells import cell_boxes, merge_cells
from .flatyaml import Entry, parse_flat_yaml
from .mapimage import read_image
from .mapworld import MapGeometry, read_capped
from .task import map_stem
from .world import WorldError

#: Nav2's occupancy values: a cell at or above this is lethal to its costmap (lethal_threshold).
OCC_LETHAL = 100
#: Nav2's raw mode: pixel values above this are unknown (-1).
RAW_MAX_KNOWN = 100
#: Yaw (rad) below this is zero: printed yaws like 0.000000 are not a rotation.
YAW_TOLERANCE = 1e-9
MODES = ("trinary", "scale", "raw")

_REQUIRED = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
_KNOWN = frozenset((*_REQUIRED, "mode"))


def load_mapserver(path: Path, label: str) -> MapGeometry:
    """Read a map_server YAML and its image into merged-rectangle obstacles in the map's frame."""
    raw = read_capped(path, label, gz=False)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise WorldError(f"{label}: not UTF-8 text (a map YAML is): {e}") from None
    entries = parse_flat_yaml(text, label)
    p = _Params(label, entries)
    image_path = Path(p.string("image"))
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    if not image_path.is_file():
        raise WorldError(
            f"{label}: image (line {entries['image'].line}): {image_path}: no such image file"
        )
    res = p.number("resolution", positive=True)
    ox, oy, yaw = p.numbers("origin", 3)
    if abs(yaw) > YAW_TOLERANCE:
        raise WorldError(
            f"{label}: origin (line {entries['origin'].line}): yaw {yaw:g} rad: rotated maps are "
            "not supported (Nav2's costmaps ignore it too): rotate the image and give yaw 0"
        )
    negate = p.flag("negate")
    occ_th = p.fraction("occupied_thresh")
    free_th = p.fraction("free_thresh")
    if free_th > occ_th:
        raise WorldError(
            f"{label}: free_thresh (line {entries['free_thresh'].line}): {free_th:g} is above "
            f"occupied_thresh {occ_th:g}"
        )
    mode = p.string("mode") if "mode" in entries else "trinary"
    if mode not in MODES:
        raise WorldError(
            f"{label}: mode (line {entries['mode'].line}): must be one of {', '.join(MODES)}, "
            f"got {mode!r}"
        )
    img = read_image(image_path, image_path.name)
    blocked = obstacle_cells(img.shade, img.alpha, mode, negate, occ_th, free_th)
    h, w = blocked.shape
    grid = np.flipud(blocked)  # image row 0 is the top; grid row 0 is the bottom (lowest y)
    rects = merge_cells(grid)
    polys = []
    labels = []
    for (iy, ix, rows, cols), (x0, y0, x1, y1) in zip(
        rects, cell_boxes(rects, res, (ox, oy)), strict=True
    ):
        polys.append(((x0, y0), (x1, y0), (x1, y1), (x0, y1)))
        top = h - (iy + rows)  # back to image rows, for the label
        labels.append(
            f"occupied/unknown pixels rows {top}-{top + rows - 1}, columns {ix}-{ix + cols - 1} "
            f"of {image_path.name}"
        )
    warnings = [
        f"ignored key {k!r} (line {e.line}): not a map_server key"
        for k, e in entries.items()
        if k not in _KNOWN
    ]
    return MapGeometry(
        name=map_stem(path.name),
        obstacles=tuple(polys),
        labels=tuple(labels),
        bounds=(ox, oy, ox + w * res, oy + h * res),
        description=f"map_server map {path.name} ({image_path.name}, {w} x {h} at {res:g} m)",
        warnings=tuple(warnings),
    )


def obstacle_cells(
    shade: np.ndarray,
    alpha: np.ndarray | None,
    mode: str,
    negate: bool,
    occupied_thresh: float,
    free_thresh: float,
) -> np.ndarray:
    """Which pixels ``(H, W)`` are obstacles (occupied or unknown), classified as Nav2 does.

    ``shade`` ``(H, W)`` is the brightness in [0, 1] (colour already averaged), ``alpha`` the
    opacity or None.
    """
    if mode == "raw":
        value = np.rint(shade * 255.0)
        return (value >= OCC_LETHAL) | (value > RAW_MAX_KNOWN)  # occupied, or unknown
    if mode == "trinary" and alpha is not None:
        shade = (3.0 * shade + alpha) / 4.0  # Nav2 averages the opacity in with R, G and B
    occ = shade if negate else 1.0 - shade
    occupied = occ > occupied_thresh
    free = occ < free_thresh
    if mode == "trinary":
        return ~free  # occupied, or unknown between the thresholds
    # scale: between the thresholds a cost 0..100, lethal only at 100; transparent is unknown
    span = occupied_thresh - free_thresh
    with np.errstate(divide="ignore", invalid="ignore"):
        cost = np.rint((occ - free_thresh) / span * 100.0) if span > 0 else np.zeros_like(occ)
    between = ~occupied & ~free
    out = occupied | (between & (cost >= OCC_LETHAL))
    if alpha is not None:
        out |= alpha < 1.0
    return out


class _Params:
    """Typed access to the YAML's entries, naming the key and its line in every error."""

    def __init__(self, label: str, entries: dict[str, Entry]) -> None:
        self.label = label
        self.entries = entries
        for key in _REQUIRED:
            if key not in entries:
                raise WorldError(f"{label}: {key}: is missing (a map_server map needs {key})")

    def fail(self, key: str, reason: str) -> WorldError:
        return WorldError(f"{self.label}: {key} (line {self.entries[key].line}): {reason}")

    def string(self, key: str) -> str:
        v = self.entries[key].value
        if not isinstance(v, str) or not v:
            raise self.fail(key, f"must be a string, got {v!r}")
        return v

    def number(self, key: str, positive: bool = False) -> float:
        v = self.entries[key].value
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(key, f"must be a number, got {v!r}")
        if positive and not v > 0:
            raise self.fail(key, f"must be positive, got {v!r}")
        return float(v)

    def numbers(self, key: str, n: int) -> tuple[float, ...]:
        v = self.entries[key].value
        if (
            not isinstance(v, list)
            or len(v) != n
            or not all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                for x in v
            )
        ):
            raise self.fail(key, f"must be a list of {n} numbers, got {v!r}")
        return tuple(float(x) for x in v)

    def fraction(self, key: str) -> float:
        v = self.number(key)
        if not 0.0 <= v <= 1.0:
            raise self.fail(key, f"must be in [0, 1], got {v:g}")
        return v

    def flag(self, key: str) -> bool:
        v = self.entries[key].value
        if isinstance(v, bool):
            return v
        if isinstance(v, int) and v in (0, 1):
            return bool(v)
        raise self.fail(key, f"must be 0 or 1 (or true/false), got {v!r}")
