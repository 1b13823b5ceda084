"""A range scan as obstacle points, and a short memory of them: what a velocity planner checks.

A reading stands for the directions half-way to its neighbours (at most a sonar cone's half
width, :data:`MAX_BEAM_HALF`): the nearest echo may be anywhere in there, so a reading is spread
over that arc as points at most :data:`POINT_SPACING` apart (one point per laser beam; up to a
few per sonar). :class:`PointMemory` keeps the points of the last cycles in the odometry frame,
so a ranger that looks forward (a 180 deg laser, 7 sonars) still knows what is beside and
behind the robot::

    pts = scan_points(obs.ranges, obs.angles, obs.max_range)   # (N, 2), robot frame, m
    mem = PointMemory(cycles=30)
    old = mem.update(obs.pose, obs.angles, pts)                # (M, 2): out of view now
"""

from __future__ import annotations

import math

import numpy as np

#: A reading covers at most this (rad) on each side of its beam: a Pioneer sonar's cone is about
#: 25 deg wide (as the VFH baseline's ``_MAX_BEAM_HALF``); wider gaps between beams stay unseen.
MAX_BEAM_HALF = math.radians(12.5)
#: A reading's arc is sampled this finely (m): well under a robot radius, and under the 0.15 m
#: posts of BARN's worlds, so no post-sized gap opens between the points of one reading.
POINT_SPACING = 0.05
#: A reading's arc gets at most this many points (a sonar cone at 5 m: 2.2 m of arc).
MAX_POINTS_PER_BEAM = 45
#: Beams at most this far apart (rad) make a dense scan (the laser's 0.5 deg), whose readings
#: :func:`median_ranges` may filter: neighbours then look at the same surface.
DENSE_GAP = math.radians(1.0)
#: A pose that moves more than this from one cycle to the next (m, rad) is a new odometry frame
#: (a SETO, a reconnected robot), not motion: the memory starts again (as
#: ``scanmemory.ScanMemory``).
MEMORY_JUMP = (0.5, math.radians(45.0))


def beam_extents(angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each beam's half-extent below and above its angle (rad), both shape (N,).

    Half-way to the neighbouring beam, at most :data:`MAX_BEAM_HALF`; the outermost beams reach
    as far out as in. ``angles`` need not be sorted.
    """
    phi = np.asarray(angles, dtype=np.float64)
    if phi.size <= 1:
        full = np.full(phi.size, MAX_BEAM_HALF)
        return full, full.copy()
    order = np.argsort(phi)
    half = np.minimum(np.diff(phi[order]) / 2.0, MAX_BEAM_HALF)
    below, above = np.empty_like(phi), np.empty_like(phi)
    below[order] = np.concatenate(([half[0]], half))
    above[order] = np.concatenate((half, [half[-1]]))
    return below, above


def median_ranges(ranges: np.ndarray, angles: np.ndarray, width: int) -> np.ndarray:
    """A dense scan's readings, each the median of the ``width`` beams around it (in angle
    order; the edges repeat the outermost reading): shape (N,), float64.

    A laser's per-beam noise (the realistic PLS: sigma 4.4 cm, up to 13 cm) shrinks to about
    0.56 sigma with 5 beams, and a lone outlier vanishes, while an obstacle wider than half the
    window (a 0.15 m post spans 5 beams of 0.5 deg out to 3.4 m) stays. A sparse scan (beams
    more than :data:`DENSE_GAP` apart: sonar, the ideal sensors) or ``width < 2`` is returned
    as it is: its neighbours look elsewhere.
    """
    d = np.asarray(ranges, dtype=np.float64)
    phi = np.asarray(angles, dtype=np.float64)
    if width < 2 or d.size < width:
        return d
    order = np.argsort(phi)
    if float(np.max(np.diff(phi[order]))) > DENSE_GAP:
        return d
    half = width // 2
    padded = np.pad(d[order], (half, width - 1 - half), mode="edge")
    med = np.median(np.lib.stride_tricks.sliding_window_view(padded, width), axis=1)
    out = np.empty_like(d)
    out[order] = med
    return out


def scan_points(
    ranges: np.ndarray,
    angles: np.ndarray,
    max_range: float,
    spacing: float = POINT_SPACING,
) -> np.ndarray:
    """The obstacle points of a scan in the robot frame, shape (P, 2) (x ahead, y left, m).

    A reading ``d < max_range`` becomes points at distance ``d`` across its beam's extent
    (:func:`beam_extents`): the middles of as few equal parts of that arc as keep them at most
    ``spacing`` apart (one, on the beam, for a laser's); a miss gives none.
    """
    d = np.asarray(ranges, dtype=np.float64)
    phi = np.asarray(angles, dtype=np.float64)
    below, above = beam_extents(phi)
    seen = np.isfinite(d) & (d < max_range) & (d > 0.0)
    d, phi, below, above = d[seen], phi[seen], below[seen], above[seen]
    if d.size == 0:
        return np.zeros((0, 2))
    arc = (below + above) * d
    n = np.clip(np.ceil(arc / spacing).astype(np.int64), 1, MAX_POINTS_PER_BEAM)
    centre = phi + (above - below) / 2.0  # the middle of the beam's extent
    single = n == 1
    parts = [np.stack((d[single] * np.cos(centre[single]), d[single] * np.sin(centre[single])), 1)]
    for k in np.unique(n[~single]):
        sel = n == k
        frac = (np.arange(int(k)) + 0.5) / int(k)  # the middles of k equal parts of the arc
        a = (phi[sel] - below[sel])[:, None] + (below[sel] + above[sel])[:, None] * frac
        r = d[sel][:, None]
        parts.append(np.stack(((r * np.cos(a)).ravel(), (r * np.sin(a)).ravel()), 1))
    return np.concatenate(parts)


def to_robot(points: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """Odometry-frame points (P, 2) seen from ``pose`` (x, y, th): robot-frame points (P, 2)."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    dx, dy = points[:, 0] - x, points[:, 1] - y
    return np.stack((c * dx + s * dy, -s * dx + c * dy), 1)


def to_odometry(points: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """Robot-frame points (P, 2) at ``pose``: odometry-frame points (P, 2)."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    px, py = points[:, 0], points[:, 1]
    return np.stack((x + c * px - s * py, y + s * px + c * py), 1)


def in_view(points: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Which robot-frame points (P, 2) lie inside some beam's extent of ``angles``: (P,) bool.

    There the current scan says what is there (a reading, or a miss), so a remembered point in
    view is superseded by it.
    """
    phi = np.asarray(angles, dtype=np.float64)
    if points.shape[0] == 0 or phi.size == 0:
        return np.zeros(points.shape[0], dtype=bool)
    below, above = beam_extents(phi)
    order = np.argsort(phi)
    phi, below, above = phi[order], below[order], above[order]
    bearing = np.arctan2(points[:, 1], points[:, 0])
    i = np.clip(np.searchsorted(phi, bearing), 1, phi.size - 1) if phi.size > 1 else None
    if i is None:
        return (bearing >= phi[0] - below[0]) & (bearing <= phi[0] + above[0])
    lo, hi = i - 1, i  # the beams either side of each bearing
    return ((bearing >= phi[lo] - below[lo]) & (bearing <= phi[lo] + above[lo])) | (
        (bearing >= phi[hi] - below[hi]) & (bearing <= phi[hi] + above[hi])
    )


class PointMemory:
    """The obstacle points of the last ``cycles`` cycles that the scan no longer looks at.

    Each cycle (:meth:`update`) the remembered points the current scan looks at are dropped
    (:func:`in_view`: the scan says what is there now, a reading or a miss), the others are
    returned as seen from the pose now, and this cycle's points within ``reach`` (m) are added,
    in the odometry frame. So a point leaves the memory when the scan looks at it again or
    ``cycles`` cycles after it was last seen; a pose jump (:data:`MEMORY_JUMP`: a new odometry
    frame) or a missing pose forgets everything.
    """

    def __init__(self, cycles: int, reach: float = 3.0) -> None:
        if cycles < 0:
            raise ValueError(f"memory cycles must be >= 0, got {cycles!r}")
        if reach <= 0.0:
            raise ValueError(f"memory reach must be > 0 m, got {reach!r}")
        self.cycles = int(cycles)
        self.reach = float(reach)
        self.reset()

    def reset(self) -> None:
        self._points = np.zeros((0, 2))  # (M, 2), odometry frame
        self._born = np.zeros(0, dtype=np.int64)  # (M,), the cycle each was seen
        self._cycle = 0
        self._pose: tuple[float, float, float] | None = None

    def __len__(self) -> int:
        return int(self._points.shape[0])

    def _jumped(self, pose: tuple[float, float, float]) -> bool:
        last = self._pose
        if last is None:
            return False
        return (
            math.hypot(pose[0] - last[0], pose[1] - last[1]) > MEMORY_JUMP[0]
            or abs(math.remainder(pose[2] - last[2], 2.0 * math.pi)) > MEMORY_JUMP[1]
        )

    def update(
        self, pose: tuple[float, float, float] | None, angles: np.ndarray, points: np.ndarray
    ) -> np.ndarray:
        """Remembered points out of view, robot frame at ``pose``, shape (M, 2); then remember
        this cycle's robot-frame ``points`` (P, 2)."""
        if not self.cycles or pose is None or self._jumped(pose):
            self.reset()
        if not self.cycles or pose is None:
            return np.zeros((0, 2))
        self._cycle += 1
        pts = to_robot(self._points, pose)
        keep = (self._born > self._cycle - self.cycles) & ~in_view(pts, angles)
        pts, old, born = pts[keep], self._points[keep], self._born[keep]
        near = points[np.einsum("ij,ij->i", points, points) <= self.reach**2]
        self._points = np.concatenate((old, to_odometry(near, pose)))
        self._born = np.concatenate((born, np.full(near.shape[0], self._cycle, dtype=np.int64)))
        self._pose = pose
        return pts[np.einsum("ij,ij->i", pts, pts) <= self.reach**2]
