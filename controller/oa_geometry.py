"""OA's geometry: the sectors a beam stands for, the arc a turning body sweeps, a reversal's path.

Pure numpy, computed once per set of beam angles (:class:`BeamGeometry`) or per geometry and
turn (:class:`ArcTable`, shared through :func:`arc_table`): what ``controller/oa.py`` and the
parts built on it read a scan with. A beam stands for a *sector* half-way to its neighbours (at
most ``MAX_SECTOR_HALF`` either side); the arc test follows the body's centre along the circle
it turns on (:func:`arc_points`, :func:`arc_touches`); :func:`reversal_path` is where a robot
goes when asked to turn the other way.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels
from .base import Observation

#: The arc test's steps (rad) and how far it follows a turn (``controller/oa.py``, ARC_SHORT):
#: the arc is followed in steps of ARC_STEP up to ARC_LIMIT turned.
ARC_STEP = math.radians(10.0)
ARC_LIMIT = math.pi
#: Most a reversal path is followed (cycles): a robot that cannot turn half round in this many
#: is not turning.
REVERSAL_CYCLES = 400

#: Beams with |angle| up to this (rad) are "ahead": going forward can only hit what is in front.
FRONT_LIMIT = math.pi / 2 + 1e-6

#: A beam stands for the directions half-way to its neighbours, but at most this wide on each side
#: (rad): a Pioneer sonar's cone is 25-30 deg wide; wider gaps (the 60 deg between the front fan
#: and the side sonars) stay blind gaps, which the turning-disk test covers from the side sonars.
MAX_SECTOR_HALF = math.radians(15.0)


#: Stand-in distance (m) for "nothing seen": finite, unlike inf, so that ``far * 0`` is 0, not NaN.
FAR = 1e6


class BeamGeometry:
    """Per-geometry constants of OA, computed once per set of beam angles.

    Each beam stands for a *sector* reaching half-way to each neighbour, at most MAX_SECTOR_HALF
    either side: an obstacle a reading reports may be anywhere in it, so OA counts it at its most
    dangerous place. ``front``: indices (M,) of the beams ahead; ``lat``/``fwd``: (M,) the sine and
    cosine of the sector's direction nearest straight ahead (the smallest lateral and the largest
    forward factor); ``left``/``right``: (M,) which beams are on that side; ``w_sides``: (2, M)
    averaging weights over each side's beams (left first); ``sin_left``/``sin_right``: (M,) the
    largest sine over each sector and minus the smallest, which place the sector's point nearest
    to the left / right turning centre (see ``ObstacleAvoidance``).
    """

    def __init__(self, angles: np.ndarray) -> None:
        phi = np.asarray(angles, dtype=np.float64)
        front = np.flatnonzero(np.abs(phi) <= FRONT_LIMIT)
        self.all_front = front.size == phi.size
        self.front = front
        f = phi[front]
        #: the front beams' angles (rad) and their cosines and sines, for the scan memory
        self.phi, self.cos, self.sin = f, np.cos(f), np.sin(f)
        lo, hi = self._sectors(f)
        inner = np.where((lo <= 0.0) & (hi >= 0.0), 0.0, np.minimum(np.abs(lo), np.abs(hi)))
        self.lat = np.sin(inner)
        self.fwd = np.cos(inner)
        self.left, self.right = f > 0.0, f < 0.0
        sides = np.stack((self.left, self.right)).astype(np.float64)
        self.w_sides = sides / np.maximum(sides.sum(axis=1, keepdims=True), 1.0)
        self.sin_left = np.sin(np.clip(math.pi / 2, lo, hi))
        self.sin_right = -np.sin(np.clip(-math.pi / 2, lo, hi))
        #: each sector's bounds (rad), for the arc test
        self.lo, self.hi = lo, hi
        #: the widest angle (rad) between two neighbouring beams ahead: what a sparse ranger
        #: cannot see between its beams (pi with fewer than two beams)
        self.widest_gap = float(np.diff(np.sort(f)).max()) if f.size >= 2 else math.pi

    def readings(self, obs: Observation) -> np.ndarray:
        """The front beams' readings (m, float64), where nothing seen (>= max_range, NaN, inf)
        stands at FAR: finite, so that far * 0 stays 0."""
        r = obs.ranges
        # compared in float32 with float32 readings, as numpy compares them with a Python float
        top = np.float32(obs.max_range) if r.dtype == np.float32 else float(obs.max_range)
        return kernels.front_readings(r, self.front, self.all_front, top, FAR)

    @staticmethod
    def _sectors(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each beam's sector ``[lo, hi]`` (rad), both (M,): half-way to the neighbours, capped."""
        if f.size < 2:
            return f - MAX_SECTOR_HALF, f + MAX_SECTOR_HALF
        order = np.argsort(f)
        half_gaps = np.minimum(np.diff(f[order]) / 2.0, MAX_SECTOR_HALF)
        below = np.concatenate(([half_gaps[0]], half_gaps))  # the end beams mirror their one gap
        above = np.concatenate((half_gaps, [half_gaps[-1]]))
        lo, hi = np.empty_like(f), np.empty_like(f)
        lo[order] = f[order] - below
        hi[order] = f[order] + above
        return lo, hi


def arc_points(turn_radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The arc test's points: the angles turned (K,), ARC_STEP to ARC_LIMIT, and where the
    body's centre is then, ``x`` and ``y`` (2, K), turning left (row 0) and right (row 1) on a
    circle of ``turn_radius`` from the robot's pose (x ahead, y to the left)."""
    turned = np.arange(1, round(ARC_LIMIT / ARC_STEP) + 1) * ARC_STEP
    ax = turn_radius * np.sin(turned)
    ay = turn_radius * (1.0 - np.cos(turned))
    return turned, np.stack((ax, ax)), np.stack((ay, -ay))


def arc_touches(
    x: np.ndarray, y: np.ndarray, lo: np.ndarray, hi: np.ndarray, d: np.ndarray, touch: float
) -> np.ndarray:
    """Whether each arc point comes within ``touch`` of each reading's sector, by broadcasting:
    the points ``x``, ``y`` and the sectors ``lo``, ``hi`` (rad), ``d`` (m) of any shapes that
    broadcast together. A sector is an arc of radius ``d`` from ``lo`` to ``hi``: a point whose
    direction lies inside it is ``|rho - d|`` away, any other is as far as the nearer end."""
    rho, phi = np.hypot(x, y), np.arctan2(y, x)
    inside = (phi >= lo) & (phi <= hi)
    end2 = np.minimum(
        (x - d * np.cos(lo)) ** 2 + (y - d * np.sin(lo)) ** 2,
        (x - d * np.cos(hi)) ** 2 + (y - d * np.sin(hi)) ** 2,
    )
    return np.where(inside, np.abs(rho - d) < touch, end2 < touch * touch)


def reversal_path(
    rate: float, step: float, accel: float, side: int, turn_rate: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the body's centre goes (``x``, ``y``, (K,), in the robot's frame: x ahead, y left)
    and how far it has turned toward ``side`` (+1 left, -1 right) by then (``turned``, (K,),
    negative while it still turns the other way), cycle by cycle, when a robot turning ``rate``
    (rad/cycle, + left) and moving ``step`` (m/cycle) is asked to turn toward ``side`` at
    ``turn_rate`` (rad/cycle) and its rate changes by at most ``accel`` (rad/cycle^2) a cycle,
    until it has turned ARC_LIMIT that way. Each cycle's motion is the PioneerDrive's: the rate
    ramps first, then the robot turns and moves along the mean heading of the cycle."""
    goal = side * turn_rate
    w, th, x, y = rate, 0.0, 0.0, 0.0
    xs, ys, turned = [], [], []
    for _ in range(REVERSAL_CYCLES):
        w += min(accel, max(-accel, goal - w))
        x += step * math.cos(th + 0.5 * w)
        y += step * math.sin(th + 0.5 * w)
        th += w
        xs.append(x)
        ys.append(y)
        turned.append(side * th)
        if side * th >= ARC_LIMIT:
            break
    return np.array(xs), np.array(ys), np.array(turned)


class ArcTable:
    """The arc test of one beam geometry, tabulated once so that a scan costs a lookup.

    For one side and one beam, the angle the body turns before it touches the beam's reading is a
    step function of the reading's distance ``d``: each arc point touches the sector for ``d`` in
    one radial interval or in the intervals about the sector's two ends, whose ends are the
    function's only breakpoints, and nothing farther than ``cap = 2 turn_radius + touch``
    touches at all. The table holds the breakpoints where the value changes, each with the
    value just after it, offset per side and beam into one sorted array, so :meth:`clearance`
    is a binary search per near reading (``kernels.arc_clearance``): the stepped test of
    :func:`arc_touches`, exactly, up to rounding at a breakpoint. Built once per geometry and
    shared (about 0.1 s for the 361-beam laser).
    """

    def __init__(self, lo: np.ndarray, hi: np.ndarray, turn_radius: float, touch: float) -> None:
        turned, x, y = arc_points(turn_radius)
        cap = 2.0 * turn_radius + touch
        n, k = lo.size, turned.size
        xs, ys = x[:, :, None], y[:, :, None]  # (2, K, 1) against beams (N,)
        rho = np.hypot(xs, ys)
        with np.errstate(invalid="ignore"):
            cands = [
                np.broadcast_to(rho - touch, (2, k, n)),
                np.broadcast_to(rho + touch, (2, k, n)),
            ]
            for end in (lo, hi):
                c = xs * np.cos(end) + ys * np.sin(end)
                root = np.sqrt(c * c - rho * rho + touch * touch)  # NaN: the end never touches
                cands += [c - root, c + root]
        bps = np.concatenate(cands, axis=1).transpose(0, 2, 1)  # (2, N, 6K)
        bps = np.clip(np.nan_to_num(bps, nan=cap), 0.0, cap)
        zeros = np.zeros((2, n, 1))
        bps = np.sort(np.concatenate((zeros, bps, zeros + cap), axis=2), axis=2)
        # each segment's value, read at its middle; from cap on nothing touches
        mid = (bps[:, :, :-1] + bps[:, :, 1:]) / 2.0  # (2, N, M)
        hit = arc_touches(
            x[:, :, None, None], y[:, :, None, None], lo[:, None], hi[:, None], mid[:, None], touch
        )  # (2, K, N, M)
        first = np.where(hit.any(axis=1), turned[hit.argmax(axis=1)], ARC_LIMIT)
        values = np.concatenate((first, np.full((2, n, 1), ARC_LIMIT)), axis=2)
        self.cap = cap
        offsets = np.arange(2 * n, dtype=np.float64).reshape(2, n, 1) * (cap + 1.0)
        keys, values = (bps + offsets).ravel(), values.ravel()
        # only the breakpoints where the value changes, and each beam's first: a short table
        starts = np.zeros(bps.shape, dtype=bool)
        starts[:, :, 0] = True
        keep = starts.ravel() | np.concatenate(([True], values[1:] != values[:-1]))
        # _values[i] is the value from key i - 1 on: searchsorted's index reads it directly
        self._keys, self._values = keys[keep], np.concatenate(([ARC_LIMIT], values[keep]))
        # (N, 2): where each beam's left and right tables start in the keys, a row per beam
        self._query = np.ascontiguousarray(offsets[:, :, 0].T)

    def clearance(self, d: np.ndarray) -> tuple[float, float]:
        """How far (rad) the body turns left and right before touching one of readings ``d``."""
        return kernels.arc_clearance(d, self.cap, self._query, self._keys, self._values, ARC_LIMIT)


_ARC_TABLES: dict[tuple[bytes, bytes, float, float], ArcTable] = {}


def arc_table(g: BeamGeometry, turn_radius: float, touch: float) -> ArcTable:
    """The arc table of ``g``'s sectors, shared by every OA with the same geometry."""
    key = (g.lo.tobytes(), g.hi.tobytes(), float(turn_radius), float(touch))
    table = _ARC_TABLES.get(key)
    if table is None:
        if len(_ARC_TABLES) >= 16:
            _ARC_TABLES.clear()
        table = _ARC_TABLES[key] = ArcTable(g.lo, g.hi, turn_radius, touch)
    return table
