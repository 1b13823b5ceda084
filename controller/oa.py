"""OA, the innate obstacle-avoidance module: turn away from what is in the path, to the freer side.

Calvo & Romero (section III.A): OA reads the obstacle sensors and alone "does not collide" but
"does not reach targets". It never learns. :class:`ObstacleAvoidance` reads the scan through its
beam geometry (``controller/oa_geometry.py``) and, with a sparse ranger, its scan memory
(``controller/scanmemory.py``); :func:`innate_oa` builds the OA a controller's ``oa_*``
parameters describe.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels
from .base import DEFAULT_ROBOT_RADIUS, DEFAULT_SPEED, MAX_TURN, Action, Observation, SameAngles
from .fields import DEFAULT_REACH
from .oa_geometry import (
    ARC_LIMIT,
    ARC_STEP,
    ArcTable,
    BeamGeometry,
    arc_table,
    arc_touches,
    reversal_path,
)
from .proposal import Proposal
from .scanmemory import MEMORY_CYCLES, MEMORY_JUMP, ScanMemory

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
        self._arc_table: tuple[BeamGeometry, ArcTable] | None = None
        self.memory = ScanMemory(memory_cycles, self._half_width)
        self._same_angles = SameAngles()
        self._geom: BeamGeometry | None = None
        self.reset()

    def reset(self) -> None:
        self.memory.reset()
        self._side = 0  # +1 turning left, -1 right, 0 not committed
        self.last_free = math.inf
        self.last_dhead = 0.0
        self.last_in_reach = False
        self._last: tuple[np.ndarray, BeamGeometry] | None = None  # last scan, if in reach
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

    def _arcs(self, d: np.ndarray, g: BeamGeometry) -> tuple[float, float]:
        """The arc test of :meth:`arc_clearance` on readings ``d`` (far ones stand at FAR)."""
        if self._arc_table is None or self._arc_table[0] is not g:
            self._arc_table = (g, arc_table(g, self.turn_radius, self._arc_touch))
        return self._arc_table[1].clearance(d)

    def _rooms(self, d: np.ndarray, g: BeamGeometry) -> tuple[float, float]:
        """The squared distance of the nearest reading's nearest sector point to the left and
        the right turning centre (0, +-turn_radius)."""
        return kernels.rooms(d, g.sin_left, g.sin_right, self.turn_radius)

    def _geometry(self, angles: np.ndarray) -> BeamGeometry:
        """The cached constants for ``angles``; recomputed only when the beam angles change."""
        if self._geom is None or not self._same_angles(angles):
            self._geom = BeamGeometry(angles)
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

    def _choose_side(self, d: np.ndarray, g: BeamGeometry, free: float) -> int:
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

    def _side_by_rules(self, d: np.ndarray, g: BeamGeometry, free: float) -> int:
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

    def _clears(self, d: np.ndarray, g: BeamGeometry) -> tuple[float, float]:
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
