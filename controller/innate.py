"""The innate modules OA and TS, the resolver that combines them, and the fixed-blend baseline.

Calvo & Romero (section III.A): OA and TS are fixed ("innate") networks that do not learn. OA reads
the obstacle sensors and alone "does not collide" but "does not reach targets"; TS reads the target
direction sensors and alone reaches targets, but collides when an obstacle is in the way. The
coordination module weighs them and the output neuron combines them (Fig. 2).

The code keeps ARIA's split between *proposing* and *resolving* (STYLE.md): a module's
``propose(obs)`` returns a :class:`Proposal` (a desired heading change and a strength, like an
``ArAction``'s desired value and strength) and never looks at the other module; :func:`resolve`
is the output neuron, combining proposals with weights. :class:`FixedBlend` is the untrained
baseline, fixed equal weights; the coordination module will supply learned weights to the same
:func:`resolve`.

Typical use::

    oa, ts = ObstacleAvoidance(), TargetSeeking()
    p_oa, p_ts = oa.propose(obs), ts.propose(obs)
    dhead = resolve((p_oa, p_ts), (w_oa, w_ts))
    # or, as a whole controller:
    act = FixedBlend().step(obs)       # Action(dhead=..., vel=0.3)
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from . import kernels
from .base import MAX_TURN, Action, Observation, SameAngles
from .fields import DEFAULT_REACH, N_SENSORS, decode_bearing, target_direction_field

#: The one constant speed every controller commands (m/s): the paper's robot "moves one constant
#: distance unit" per step. 0.3 m/s is 3 cm per 0.1 s cycle: half a Pioneer 1's top speed, and
#: slow enough that its tightest turn (radius 0.11 m at the ideal 15 deg a cycle, about 0.3 m
#: through a Pioneer's heading loop) fits in a room of rectangles a metre apart.
DEFAULT_SPEED = 0.3

#: Pioneer 1 body radius (m), as in protocol.RobotInfo.
DEFAULT_ROBOT_RADIUS = 0.25

#: Lateral margin (m) beyond the body inside which an obstacle blocks the path: about one sigma
#: of the PLS's error (0.044 m) and of a near sonar reading; a reading this close is not a miss.
BODY_MARGIN = 0.05

#: Width (m) of the band beyond the body (and its margin) in which an obstacle beside the path
#: only *pushes* OA gently away. Turning hard to a side for a near miss is what collides: the
#: turn swings the body toward the corner it was passing, so a near miss is steered clear of
#: and a real block is turned from.
DEFAULT_CLEARANCE = 0.2

#: Forward free distance (m) at or under which OA turns at the full 15 deg: turning away through a
#: Pioneer's heading loop (radius about 0.3 m, 0.3 s to spin up) takes about 0.65 m ahead.
DEFAULT_FULL_TURN_DISTANCE = 1.0

#: How much freer (in mean clearance, [0, 1]) the other side must look before OA abandons the side
#: it is turning to; without it, it dithers left-right in front of a symmetric wall or in a corner.
SIDE_SWITCH_MARGIN = 0.25

#: Rotation rate (rad/s) assumed for the turning disk, ``turn_radius = speed / TURN_RATE``. The
#: paper's ideal robot turns 15 deg per 0.1 s cycle (2.6 rad/s), but a Pioneer's heading loop asked
#: for 15 deg at a time settles near 1 rad/s (gain 4/s x 15 deg): plan for the slower robot.
TURN_RATE = 1.0

#: Room (m) a turning disk must have beyond the body: sonar noise and odometry of a real turn.
TURN_MARGIN = 0.05

#: The arc test (``arc_sides``, on by default): the turn is followed along the arc the body's
#: centre sweeps at TURN_RATE, in steps of ARC_STEP up to ARC_LIMIT (rad) turned. A side whose
#: arc touches a reading (within the body and TURN_MARGIN) after fewer than ARC_SHORT is
#: "short"; a committed OA leaves a short side for one whose arc clears ARC_SWITCH more, an
#: uncommitted one takes a side that clears ARC_SWITCH more than the other
#: (docs/notes/controller-history.md §6.14). ARC_SHORT is OA's ``arc_short`` (the controllers'
#: ``oa_arc_short``, in degrees):
#: 90 deg until 2026-12-22, 100 deg since (§6.18-6.19: arcs come in ARC_STEPs, and a side
#: whose arc is 90 deg is then short, where at 90 deg OA went the long way round; 120 deg lets
#: frozen modules circle in pockets). ARC_SWITCH is a first value, not tuned.
ARC_STEP = math.radians(10.0)
ARC_LIMIT = math.pi
ARC_SHORT_DEG = 100.0
ARC_SHORT = math.radians(ARC_SHORT_DEG)
ARC_SWITCH = math.radians(40.0)

#: The reversal test (``reversal``, on by default since 2026-12-22;
#: docs/notes/controller-history.md §6.20): a
#: robot that turns one way cannot turn the other way at once. A Pioneer's heading loop, asked for
#: 15 deg, turns about 6 deg a cycle and changes its rate by at most 2 deg a cycle per cycle
#: (200 deg/s^2), so a reversal first goes on turning and driving toward the side it leaves for
#: about six cycles. OA measures the last cycle's turn and step and the largest change of turn
#: it has seen from the SIP's poses, and a committed OA then leaves a short side (for the arc
#: test's reasons) only if the other side's arc, followed from the reversal the motion implies
#: (:func:`reversal_path`), clears at least as much as its own side's arc followed from the
#: turn it is making. Without a pose, before a robot has been seen to change its turn, or
#: after a pose jump (MEMORY_JUMP) it is the arc test alone, as before 2026-12-22; and for
#: rangers whose beams ahead are more than REVERSAL_GAP apart (the sonars): a reading of a
#: sparse ranger stands for its whole sector at its most dangerous, and a reversal's path,
#: which runs farther ahead than the arc, meets those sectors where nothing is -- measured,
#: the test took table III's realistic-sonar collisions from 1 to 14 (the CM) and from 0 to
#: 26 (priority) in 100 seeds, docs/notes/controller-history.md §6.20.
REVERSAL_GAP = math.radians(5.0)
#: Most a reversal path is followed (cycles): a robot that cannot turn half round in this many
#: is not turning.
REVERSAL_CYCLES = 400

#: The scan memory (``memory_cycles``, on by default; docs/notes/controller-history.md §6.15): a
#: sparse
#: ranger's thin rays can miss a post or a bar one cycle and see it the next, as the robot's
#: turn swings them across it. What blocked or nearly blocked the path (within OA's corridor
#: and push band, up to MEMORY_AHEAD ahead) is remembered for MEMORY_CYCLES cycles, in the
#: odometry frame of the SIP's pose, and folded back into the beam whose sector then holds it,
#: unless a beam looking at it (within MEMORY_SEEN) reads more than MEMORY_MARGIN beyond it.
#: Only for beams more than MEMORY_GAP apart: the laser sees what is there every cycle.
MEMORY_CYCLES = 5
MEMORY_AHEAD = 2.0
MEMORY_SEEN = math.radians(3.0)
MEMORY_MARGIN = 0.1
MEMORY_GAP = math.radians(5.0)
#: A pose that moves more than this from one cycle to the next (m, rad) is a new odometry frame
#: (a SETO, a reconnected robot), not motion: the memory starts again.
MEMORY_JUMP = (0.5, math.radians(45.0))

#: Beams with |angle| up to this (rad) are "ahead": going forward can only hit what is in front.
FRONT_LIMIT = math.pi / 2 + 1e-6

#: A beam stands for the directions half-way to its neighbours, but at most this wide on each side
#: (rad): a Pioneer sonar's cone is 25-30 deg wide; wider gaps (the 60 deg between the front fan
#: and the side sonars) stay blind gaps, which the turning-disk test covers from the side sonars.
MAX_SECTOR_HALF = math.radians(15.0)


#: Stand-in distance (m) for "nothing seen": finite, unlike inf, so that ``far * 0`` is 0, not NaN.
_FAR = 1e6


@dataclass(frozen=True, slots=True)
class Proposal:
    """What one behaviour wants: turn by ``dhead`` rad, with ``strength`` in [0, 1].

    Strength 0 means "no opinion" (OA with nothing within reach, TS with no target): the resolver
    then ignores the proposal, which is the output neuron's "w_OA = 0 when no obstacle is in range"
    (CONTROLLER.md).
    """

    dhead: float
    strength: float


def resolve(proposals: Sequence[Proposal], weights: Sequence[float]) -> float:
    """The output neuron: the strength-and-weight weighted mean of the proposals' dhead (rad).

    ``dhead = sum(w_i s_i dhead_i) / sum(w_i s_i)``, clipped to +-MAX_TURN; 0 (straight on) when
    no proposal has weight.
    """
    num = den = 0.0
    for p, w in zip(proposals, weights, strict=True):
        ws = w * p.strength
        num += ws * p.dhead
        den += ws
    if den <= 0.0:
        return 0.0
    return min(max(num / den, -MAX_TURN), MAX_TURN)


#: How an output neuron with equal weights settles OA and TS turning opposite ways
#: (:func:`oa_on_tie`): "mean" (straight on) or "oa" (OA's turn).
TIE_BREAKS = ("mean", "oa")


def oa_on_tie(p_oa: Proposal, p_ts: Proposal, w_oa: float, w_ts: float, dhead: float) -> float:
    """OA's turn where equal weights would average opposite turns to nothing; else ``dhead``.

    With ``w_oa == w_ts`` and OA and TS (both with an opinion) turning opposite ways, the
    weighted mean is near straight on: toward the obstacle OA turns from, and away from the
    target too. The tie goes to the innate reflex, as a priority resolver would give it; any
    difference in the weights, or turns the same way, leave ``dhead`` (the mean) as it is.
    """
    if (
        w_oa == w_ts
        and p_oa.strength > 0.0
        and p_ts.strength > 0.0
        and p_oa.dhead * p_ts.dhead < 0.0
    ):
        return min(max(p_oa.dhead, -MAX_TURN), MAX_TURN)
    return dhead


#: ``behind_yield`` off: no target is more than 180 degrees off the heading.
NO_BEHIND_YIELD = 180.0


def ts_yield_behind(
    p_oa: Proposal, p_ts: Proposal, bearing: float | None, limit_deg: float
) -> Proposal:
    """TS's proposal, turned OA's way when the target is behind and the two turn opposite ways.

    With the target more than ``limit_deg`` off the heading (``|bearing| > limit_deg``), a turn
    either way brings it ahead: the other way round costs at most ``2 (180 - limit_deg)`` degrees
    more turning (60 at 150). TS's side is then all but arbitrary, while OA's is not (it turns
    from what is ahead): averaged, the two opposite turns give "straight on", into the obstacle.
    So TS yields its side and keeps its magnitude; anything else leaves it as it is.
    ``limit_deg`` 180 (NO_BEHIND_YIELD) never yields.
    """
    if (
        bearing is not None
        and abs(bearing) > math.radians(limit_deg)
        and p_oa.strength > 0.0
        and p_ts.strength > 0.0
        and p_oa.dhead * p_ts.dhead < 0.0
    ):
        return Proposal(-p_ts.dhead, p_ts.strength)
    return p_ts


class _BeamGeometry:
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
        stands at _FAR: finite, so that far * 0 stays 0."""
        r = obs.ranges
        # compared in float32 with float32 readings, as numpy compares them with a Python float
        top = np.float32(obs.max_range) if r.dtype == np.float32 else float(obs.max_range)
        return kernels.front_readings(r, self.front, self.all_front, top, _FAR)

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


class _ArcTable:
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


_ARC_TABLES: dict[tuple[bytes, bytes, float, float], _ArcTable] = {}


def _arc_table(g: _BeamGeometry, turn_radius: float, touch: float) -> _ArcTable:
    """The arc table of ``g``'s sectors, shared by every OA with the same geometry."""
    key = (g.lo.tobytes(), g.hi.tobytes(), float(turn_radius), float(touch))
    table = _ARC_TABLES.get(key)
    if table is None:
        if len(_ARC_TABLES) >= 16:
            _ARC_TABLES.clear()
        table = _ARC_TABLES[key] = _ArcTable(g.lo, g.hi, turn_radius, touch)
    return table


class ScanMemory:
    """What a sparse ranger saw in the robot's path over the last cycles, folded into the scan.

    Each cycle the readings ahead inside the band ``|lateral| < half_width`` and ``0 < forward
    < MEMORY_AHEAD`` are remembered as points in the odometry frame of the SIP's pose. Then the
    points of the last ``cycles`` cycles, seen from the pose now, shorten the reading of the
    beam whose sector holds them (to their distance), unless a beam looking at a point (within
    MEMORY_SEEN of it) reads more than MEMORY_MARGIN beyond it: the point is not there. Only
    this cycle's own readings are remembered, never the folded ones, so a point is forgotten
    ``cycles`` cycles after it was last seen, and all are when the pose jumps (MEMORY_JUMP: a
    new odometry frame). A scan with no pose, or with beams no more than MEMORY_GAP apart (the
    laser), is returned as it is.
    """

    def __init__(self, cycles: int, half_width: float) -> None:
        if cycles < 0:
            raise ValueError(f"memory cycles must be >= 0, got {cycles!r}")
        self.cycles = int(cycles)
        self.half_width = float(half_width)
        self._points: deque[np.ndarray] = deque(maxlen=max(self.cycles, 1))
        self._pose: tuple[float, float, float] | None = None  # the last cycle's
        self.folded = 0  # cycles in which a remembered point shortened a reading

    def reset(self) -> None:
        self._points.clear()
        self._pose = None
        self.folded = 0

    def __call__(self, obs: Observation, g: _BeamGeometry) -> Observation:
        """``obs``, or a copy whose front readings hold the remembered points too."""
        if not self.cycles or obs.pose is None or g.widest_gap <= MEMORY_GAP:
            return obs
        x0, y0, th = obs.pose
        last, self._pose = self._pose, (x0, y0, th)
        if last is not None and (
            math.hypot(x0 - last[0], y0 - last[1]) > MEMORY_JUMP[0]
            or abs(math.remainder(th - last[2], 2.0 * math.pi)) > MEMORY_JUMP[1]
        ):
            self._points.clear()
        c, s = math.cos(th), math.sin(th)
        ranges = np.asarray(obs.ranges)
        d = g.readings(obs)
        old = [p for p in self._points if p.shape[1]]
        # this cycle's readings in the band, remembered in the odometry frame
        lx, ly = d * g.cos, d * g.sin
        band = (np.abs(ly) < self.half_width) & (lx > 0.0) & (lx < MEMORY_AHEAD)
        lx, ly = lx[band], ly[band]
        self._points.append(np.stack((x0 + c * lx - s * ly, y0 + s * lx + c * ly)))
        if not old:
            return obs
        pts = np.concatenate(old, axis=1)
        dx, dy = pts[0] - x0, pts[1] - y0
        px, py = c * dx + s * dy, s * -dx + c * dy
        dist, bearing = np.hypot(px, py), np.arctan2(py, px)
        looked_at = np.abs(bearing[:, None] - g.phi) < MEMORY_SEEN
        seen_through = (looked_at & (d > dist[:, None] + MEMORY_MARGIN)).any(axis=1)
        holds = (bearing[:, None] >= g.lo) & (bearing[:, None] <= g.hi)
        holds &= ~seen_through[:, None]
        if not holds.any():
            return obs
        folded = np.minimum(d, np.where(holds, dist[:, None], np.inf).min(axis=0))
        shorter = folded < d
        if not shorter.any():
            return obs
        self.folded += 1
        out = ranges.copy()
        out[g.front[shorter]] = folded[shorter]
        return replace(obs, ranges=out)


class ObstacleAvoidance:
    """OA: turn away from what is in the robot's path, harder when closer, to the freer side.

    CONTROLLER.md allows "a smooth weighted variant" of ``-sign(phi_k*) 15 deg o_k*``; ours looks
    at the *corridor* the robot is about to sweep going straight on:

    0. with a sparse ranger (beams more than MEMORY_GAP apart) it reads the scan through its
       :class:`ScanMemory` (``memory_cycles``; :meth:`perceive`): what the rays saw in the path
       over the last cycles stays there after they swing off it; ``memory_cycles=0``: each
       scan alone, as before 2026-12-18;
    1. the free distance ``f`` is the nearest forward distance of an obstacle inside the body's
       corridor (half-width ``robot_radius + BODY_MARGIN``); obstacles in the ``clearance`` band
       beyond it only *push* the heading away from their side, more when nearer (laterally and
       ahead), so OA passes a corner or runs along a wall without turning into either;
    2. with a blocked corridor the turn magnitude ramps from 0 at ``f = reach`` to 15 deg at
       ``f = full_turn_distance`` ("harder when closer");
    3. the turn goes to the freer side. A side is *turnable* when the disk the robot sweeps turning
       on the spot that way (centre ``turn_radius`` to that side, radius ``turn_radius +
       robot_radius + TURN_MARGIN``) holds no reading; between two turnable (or two unturnable)
       sides the larger mean clearance ``min(d, R)`` over that side's beams wins, a tie goes left;
    4. the side is kept while the path stays blocked: it changes only if its turn disk (without
       the margin) fills while the other's is empty, or, while the turn is still gentle
       (``f > full_turn_distance``), if the other side is clearly freer (``SIDE_SWITCH_MARGIN``).
       So a tie in front of a wall or in a corner is broken once, and the robot turns until it
       faces free space instead of dithering;
    5. the turn is also followed along the arc the body really sweeps (:meth:`arc_clearance`,
       ARC_STEP to ARC_LIMIT): before 3-4, an uncommitted OA takes a side whose arc clears
       ARC_SWITCH more than the other's, and a committed one leaves a side whose arc touches a
       reading before ARC_SHORT for one that clears ARC_SWITCH more -- where both disks hold a
       reading, step 4 alone keeps a turn that goes the long way round into a wall
       (docs/notes/controller-history.md §6.14). Only where it can change the side: a side whose
       disk (with
       the margin) is empty clears its whole arc. ``arc_sides=False``: steps 3-4 alone, as
       before 2026-12-18. ``arc_short`` (rad, 0 to ARC_LIMIT) is ARC_SHORT: 0, a committed side
       is never left for its arc.
    6. a committed OA whose side's arc is short (under ``arc_short``) does not leave it when,
       followed from the robot's measured motion (:meth:`reversal_arc`: a reversal first goes
       on turning and driving toward the side it leaves while the rate of turn changes), the
       other side's arc clears less than its own (``reversal``): the late reversals that swung
       the body into the corner it was leaving; only for rangers whose beams are at most
       REVERSAL_GAP apart (the laser). ``reversal=False``: steps 3-5 alone, as before
       2026-12-22.

    With nothing within reach it goes straight (strength 0: no opinion), so alone it explores and
    never seeks targets. In contact (``obs.stall``) the path counts as blocked at distance 0,
    whatever the ranger sees: sparse sonars can miss the corner the robot is pressed against
    (``contact_turn``, docs/notes/controller-history.md §8; ``contact_turn=False``: OA reads its
    ranger alone,
    as the innate module did before the CM was built and as the paper's OA does, ``cm-paper``).
    Its only state is the committed side and the motion measured from the SIP's poses (the
    last pose, turn and step, the largest change of turn seen), which ``reset`` forgets.
    Sparse rangers (7 sonars) are handled by letting each beam stand for its sector
    (``MAX_SECTOR_HALF``) at its most dangerous; beams behind the robot are ignored.
    """

    name = "OA"

    def __init__(
        self,
        speed: float = DEFAULT_SPEED,
        reach: float = DEFAULT_REACH,
        robot_radius: float = DEFAULT_ROBOT_RADIUS,
        clearance: float = DEFAULT_CLEARANCE,
        full_turn_distance: float = DEFAULT_FULL_TURN_DISTANCE,
        turn_radius: float | None = None,
        arc_sides: bool = True,
        memory_cycles: int = MEMORY_CYCLES,
        arc_short: float = ARC_SHORT,
        reversal: bool = True,
        contact_turn: bool = True,
    ) -> None:
        if not 0.0 <= full_turn_distance < reach:
            raise ValueError("need 0 <= full_turn_distance < reach")
        if speed <= 0.0 or robot_radius <= 0.0 or clearance < 0.0:
            raise ValueError("need speed > 0, robot_radius > 0 and clearance >= 0")
        self.speed = speed
        self.reach = reach
        self.robot_radius = robot_radius
        self.clearance = clearance
        self.full_turn_distance = full_turn_distance
        self.turn_radius = speed / TURN_RATE if turn_radius is None else turn_radius
        self._body_width = robot_radius + BODY_MARGIN
        self._half_width = self._body_width + clearance
        self._band = max(clearance, 1e-9)
        self._disk2 = (self.turn_radius + robot_radius + TURN_MARGIN) ** 2
        self._body_disk2 = (self.turn_radius + robot_radius) ** 2
        self.arc_sides = bool(arc_sides)
        if not 0.0 <= arc_short <= ARC_LIMIT:
            raise ValueError(f"need 0 <= arc_short <= pi rad, got {arc_short!r}")
        self.arc_short = float(arc_short)
        self.reversal = bool(reversal)
        self.contact_turn = bool(contact_turn)
        #: committed sides kept because the reversal test found the other side's arc shorter
        #: (since construction; ``reset`` keeps the count)
        self.reversals_kept = 0
        self._arc_touch = robot_radius + TURN_MARGIN
        self._arc_table: tuple[_BeamGeometry, _ArcTable] | None = None
        self.memory = ScanMemory(memory_cycles, self._half_width)
        self._same_angles = SameAngles()
        self._geom: _BeamGeometry | None = None
        self.reset()

    def reset(self) -> None:
        self.memory.reset()
        self._side = 0  # +1 turning left, -1 right, 0 not committed
        self.last_free = math.inf
        self.last_dhead = 0.0
        self.last_in_reach = False
        self._last: tuple[np.ndarray, _BeamGeometry] | None = None  # last scan, if in reach
        # the reversal test's view of the robot's motion, from the SIP's poses: the last pose,
        # the last cycle's turn (rad, + left) and step (m), the largest change of turn seen
        self._pose: tuple[float, float, float] | None = None
        self._rate = self._step = self._accel = 0.0

    @property
    def beam_gap(self) -> float:
        """The widest angle (rad) between neighbouring beams ahead of the last scan (0 before
        any): 0.5 deg for the PLS laser, 60 deg between a Pioneer 1's side and front sonars."""
        return self._geom.widest_gap if self._geom is not None else 0.0

    def turnable(self) -> tuple[bool, bool]:
        """Whether the body could turn on the spot (left, right) without touching a reading of
        the last scan: the turning disk of step 3 without its margin. Both True when nothing
        was within reach."""
        if self._last is None:
            return True, True
        room_left, room_right = self._rooms(*self._last)
        return room_left > self._body_disk2, room_right > self._body_disk2

    def arc_clearance(self) -> tuple[float, float]:
        """How far (rad) the body could turn (left, right) along its arc at TURN_RATE before it
        touched a reading of the last scan (within TURN_MARGIN), in ARC_STEP steps; ARC_LIMIT
        when the whole half turn is clear or nothing was within reach."""
        if self._last is None:
            return ARC_LIMIT, ARC_LIMIT
        return self._arcs(*self._last)

    def _arcs(self, d: np.ndarray, g: _BeamGeometry) -> tuple[float, float]:
        """The arc test of :meth:`arc_clearance` on readings ``d`` (far ones stand at _FAR)."""
        if self._arc_table is None or self._arc_table[0] is not g:
            self._arc_table = (g, _arc_table(g, self.turn_radius, self._arc_touch))
        return self._arc_table[1].clearance(d)

    def _rooms(self, d: np.ndarray, g: _BeamGeometry) -> tuple[float, float]:
        """The squared distance of the nearest reading's nearest sector point to the left and
        the right turning centre (0, +-turn_radius)."""
        return kernels.rooms(d, g.sin_left, g.sin_right, self.turn_radius)

    def _geometry(self, angles: np.ndarray) -> _BeamGeometry:
        """The cached constants for ``angles``; recomputed only when the beam angles change."""
        if self._geom is None or not self._same_angles(angles):
            self._geom = _BeamGeometry(angles)
            self._same_angles.remember(angles)
        return self._geom

    def propose(self, obs: Observation) -> Proposal:
        """OA's heading change (rad, in +-MAX_TURN); strength 1 iff an obstacle is within reach."""
        if self.reversal:
            self._observe(obs.pose)
        g = self._geometry(obs.angles)
        d = g.readings(obs)
        # 1. the free distance along the body's corridor; what is only beside it pushes (each
        # side's nearest, laterally and ahead)
        nearest, free, near_left, near_right = kernels.corridor(
            d,
            g.lat,
            g.fwd,
            g.left,
            g.right,
            self._body_width,
            self._half_width,
            self._band,
            self.reach,
        )
        # in contact (the SIP's stall flag) something blocks the path even where a sparse
        # ranger sees nothing (a corner between two sonars): free distance 0, turn away fully
        stall = obs.stall and self.contact_turn
        in_reach = stall or nearest < self.reach
        self.last_in_reach = in_reach
        if not in_reach:
            self._side = 0
            self.last_free, self.last_dhead = math.inf, 0.0
            self._last = None
            return Proposal(0.0, 0.0)
        self._last = (d, g)
        if stall:
            free = 0.0
        self.last_free = free
        push = MAX_TURN * (near_right - near_left)
        if free >= self.reach:
            self._side = 0
            self.last_dhead = push
            return Proposal(push, 1.0)
        # 2. how hard to turn
        magnitude = MAX_TURN * min(
            1.0, (self.reach - free) / (self.reach - self.full_turn_distance)
        )
        # 3.-4. which way
        self._side = self._choose_side(d, g, free)
        dhead = self._side * magnitude
        if push * dhead > 0.0 and abs(push) > abs(dhead):
            dhead = push
        self.last_dhead = dhead
        return Proposal(dhead, 1.0)

    def _observe(self, pose: tuple[float, float, float] | None) -> None:
        """Take the last cycle's turn and step from the SIP's pose (the reversal test)."""
        last, self._pose = self._pose, pose
        if pose is None or last is None:
            self._rate = self._step = 0.0
            return
        rate = math.remainder(pose[2] - last[2], 2.0 * math.pi)
        step = math.hypot(pose[0] - last[0], pose[1] - last[1])
        if step > MEMORY_JUMP[0] or abs(rate) > MEMORY_JUMP[1]:  # a new odometry frame
            self._rate = self._step = 0.0
            return
        self._accel = max(self._accel, abs(rate - self._rate))
        self._rate, self._step = rate, step

    def reversal_arc(self, side: int) -> float | None:
        """How far (rad, in ARC_STEPs) the body could turn toward ``side`` (+1 left, -1 right)
        before it touched a reading of the last scan (within TURN_MARGIN), followed from the
        reversal the measured motion implies (:func:`reversal_path`; the turn it asks for is
        the measured rate or ``speed / turn_radius``, whichever is faster); None when the
        motion is not known (no pose, no step, no change of turn seen yet) or nothing was in
        reach."""
        if self._last is None or self._step <= 0.0 or self._accel <= 0.0:
            return None
        d, g = self._last
        turn_rate = max(self._step / self.turn_radius, abs(self._rate))
        x, y, turned = reversal_path(self._rate, self._step, self._accel, side, turn_rate)
        near = d < float(np.hypot(x, y).max()) + self._arc_touch
        if not near.any():
            return ARC_LIMIT
        hit = arc_touches(
            x[:, None], y[:, None], g.lo[near], g.hi[near], d[near], self._arc_touch
        ).any(axis=1)
        if not hit.any():
            return ARC_LIMIT
        k = int(hit.argmax())
        best = max(0.0, float(turned[:k].max())) if k else 0.0
        return math.floor(best / ARC_STEP + 1e-9) * ARC_STEP

    def _choose_side(self, d: np.ndarray, g: _BeamGeometry, free: float) -> int:
        """+1 (left) or -1 (right): steps 3-6 of the class docstring."""
        side = self._side
        new = self._side_by_rules(d, g, free)
        if (
            side != 0
            and new == -side
            and self.reversal
            and self.arc_sides
            and g.widest_gap <= REVERSAL_GAP
        ):
            arc_left, arc_right = self._arcs(d, g)
            here = arc_left if side > 0 else arc_right
            if here < self.arc_short:
                there, kept = self.reversal_arc(-side), self.reversal_arc(side)
                if there is not None and kept is not None and there < kept:
                    self.reversals_kept += 1
                    return side
        return new

    def _side_by_rules(self, d: np.ndarray, g: _BeamGeometry, free: float) -> int:
        """+1 (left) or -1 (right): steps 3-5 of the class docstring."""
        room_left, room_right = self._rooms(d, g)
        ok_left, ok_right = room_left > self._disk2, room_right > self._disk2
        side = self._side
        # the arc test, only where it can change the side: an arc point lies turn_radius from
        # its turning centre, so a side whose disk (with the margin) is empty clears its whole
        # arc, and the disk rule below already takes an empty side over an occupied one
        clear = (ok_left or ok_right) if side == 0 else (ok_left if side > 0 else ok_right)
        if self.arc_sides and not clear:
            arc_left, arc_right = self._arcs(d, g)
            if side == 0:
                if abs(arc_left - arc_right) >= ARC_SWITCH:
                    return 1 if arc_left > arc_right else -1
            else:
                here, there = (arc_left, arc_right) if side > 0 else (arc_right, arc_left)
                if here < self.arc_short and there >= here + ARC_SWITCH:
                    return -side
        if side == 0:
            if ok_left != ok_right:
                return 1 if ok_left else -1
            left, right = self._clears(d, g)
            return 1 if left >= right else -1
        room_here, ok_there = (room_left, ok_right) if side > 0 else (room_right, ok_left)
        if room_here < self._body_disk2 and ok_there:  # hysteresis: TURN_MARGIN against noise
            return -side
        if free > self.full_turn_distance and ok_there:
            left, right = self._clears(d, g)
            gain = (right - left) if side > 0 else (left - right)
            if gain > SIDE_SWITCH_MARGIN * self.reach:
                return -side
        return side

    def _clears(self, d: np.ndarray, g: _BeamGeometry) -> tuple[float, float]:
        """The mean clearance ``min(d, reach)`` over the left and the right beams."""
        clears = g.w_sides @ np.minimum(d, self.reach)
        return float(clears[0]), float(clears[1])

    def perceive(self, obs: Observation) -> Observation:
        """The scan as OA reads it: ``obs`` with the scan memory folded in (step 0 of the class
        docstring). Once per cycle, before :meth:`propose`; a controller built on OA passes
        what this returns to every part that reads the scan."""
        if not self.memory.cycles:
            return obs
        return self.memory(obs, self._geometry(obs.angles))

    def step(self, obs: Observation) -> Action:
        p = self.propose(self.perceive(obs))
        return Action(dhead=p.dhead, vel=self.speed, info={"dhead_oa": p.dhead})

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """Innate: OA never learns."""

    def introspect(self) -> dict[str, float]:
        return {
            "dhead_oa": self.last_dhead,
            "oa_free": self.last_free,
            "oa_side": float(self._side),
            "oa_in_reach": float(self.last_in_reach),
        }


class TargetSeeking:
    """TS: ``dhead = clip(beta, +-15 deg)``, beta decoded from the target direction field.

    It reads the field, not the raw bearing, as the paper's TS reads its direction sensors
    (section III.A); the field decodes exactly, so this is the bearing itself. With no target it
    has no opinion (strength 0) and, alone, goes straight. It never looks at obstacles.
    """

    name = "TS"

    def __init__(self, speed: float = DEFAULT_SPEED, n_direction: int = N_SENSORS) -> None:
        self.speed = speed
        self.n_direction = n_direction
        self.reset()

    def reset(self) -> None:
        self.last_dhead = 0.0

    def propose(self, obs: Observation) -> Proposal:
        """TS's heading change (rad, in +-MAX_TURN); strength 1 iff there is a target."""
        return self.propose_field(target_direction_field(obs.target_bearing, self.n_direction))

    def propose_field(self, field: np.ndarray) -> Proposal:
        """:meth:`propose` from the target direction field (``n_direction`` sensors) itself, for
        a caller that has computed it already (the coordination module's TA reads it too)."""
        beta = decode_bearing(field)
        if beta is None:
            self.last_dhead = 0.0
            return Proposal(0.0, 0.0)
        self.last_dhead = min(max(beta, -MAX_TURN), MAX_TURN)
        return Proposal(self.last_dhead, 1.0)

    def step(self, obs: Observation) -> Action:
        p = self.propose(obs)
        return Action(dhead=p.dhead, vel=self.speed, info={"dhead_ts": p.dhead})

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """Innate: TS never learns."""

    def introspect(self) -> dict[str, float]:
        return {"dhead_ts": self.last_dhead}


def innate_oa(
    speed: float,
    arc_sides: bool,
    memory: int,
    arc_short_deg: float,
    reach: float = DEFAULT_REACH,
    reversal: bool = True,
) -> ObstacleAvoidance:
    """The OA a controller built on it makes from its ``oa_*`` parameters (``arc_short`` in
    degrees there, as every angle a controller's parameters hold)."""
    return ObstacleAvoidance(
        speed=speed,
        reach=reach,
        arc_sides=arc_sides,
        memory_cycles=memory,
        arc_short=math.radians(arc_short_deg),
        reversal=reversal,
    )


class FixedBlend:
    """The untrained baseline: the output neuron with fixed weights ``w_OA``, ``w_TS = 1 - w_OA``.

    ``w_OA`` counts only when an obstacle is within reach (OA's strength), as in CONTROLLER.md's
    output neuron; with equal weights this is the robot that "cannot balance" the two behaviours.
    ``tie_break="oa"`` gives it the CM's tie-break (:func:`oa_on_tie`; measured in
    docs/notes/controller-history.md §6.7, not the baseline's default).
    """

    name = "blend"

    def __init__(
        self,
        w_oa: float = 0.5,
        speed: float = DEFAULT_SPEED,
        oa: ObstacleAvoidance | None = None,
        ts: TargetSeeking | None = None,
        tie_break: str = "mean",
        oa_arc_sides: bool = True,
        oa_memory: int = MEMORY_CYCLES,
        oa_arc_short: float = ARC_SHORT_DEG,
        oa_reversal: bool = True,
    ) -> None:
        if not 0.0 <= w_oa <= 1.0:
            raise ValueError(f"w_oa must be in [0, 1], got {w_oa!r}")
        if tie_break not in TIE_BREAKS:
            raise ValueError(f"tie_break must be one of {TIE_BREAKS}, got {tie_break!r}")
        self.w_oa = w_oa
        self.tie_break = tie_break
        self.speed = speed
        self.oa = (
            oa
            if oa is not None
            else innate_oa(speed, oa_arc_sides, oa_memory, oa_arc_short, reversal=oa_reversal)
        )
        self.ts = ts if ts is not None else TargetSeeking(speed=speed)
        self._last: dict[str, float] = {}
        self.reset()

    def reset(self) -> None:
        self.oa.reset()
        self.ts.reset()
        self._last = {"dhead": 0.0, "dhead_oa": 0.0, "dhead_ts": 0.0, "w_OA": 0.0, "w_TS": 0.0}

    def step(self, obs: Observation) -> Action:
        obs = self.oa.perceive(obs)
        p_oa, p_ts = self.oa.propose(obs), self.ts.propose(obs)
        w_oa, w_ts = self.w_oa, 1.0 - self.w_oa
        dhead = resolve((p_oa, p_ts), (w_oa, w_ts))
        if self.tie_break == "oa":
            dhead = oa_on_tie(p_oa, p_ts, w_oa, w_ts, dhead)
        info = {
            "dhead": dhead,
            "dhead_oa": p_oa.dhead,
            "dhead_ts": p_ts.dhead,
            "w_OA": w_oa * p_oa.strength,
            "w_TS": w_ts * p_ts.strength,
        }
        self._last = info
        return Action(dhead=dhead, vel=self.speed, info=info)

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """Fixed weights: the baseline never learns."""

    def introspect(self) -> dict[str, float]:
        return dict(self._last)
