"""Many simulated robots in one process: one zenoh session, one clock, one stepping loop.

Each robot keeps everything a robot has -- its own :class:`server.core.RobotServer` (keys,
control, watchdog, stats queryable) and its own :class:`server.sim.Simulator` -- but one loop
steps them all, and their rangers are cast in one batch (``server/sim/batch.py``)::

    sims = make_sims(load_world("clutter30"), n=100, shared=False, ranger="laser")
    server = MultiSimServer(session, sims, clock="realtime")
    server.run(stop)                 # robots r1..r100 on zenoh until stop is set

Separate worlds (the default): every robot has its own simulator of the same (immutable) world
and never meets the others. A shared world: the robots start spread over the free space and each
is a disc obstacle for the others' motion and rangers (a laser sees another robot at the exact
range of its disc).

Realtime: every cycle, each robot's queued commands are handled, then all robots step together.
Lockstep: a robot steps when its client asks (SIM_STEP); the robots asking in the same round step
together, one cycle a round. ``cycle_stats()`` gives the realtime loop's work per cycle
(p50/p99/max), what says how many robots one process steps in real time (``hsoc bench scale``).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence

import numpy as np
import zenoh

from hsoc.protocol import Cmd, Command, keys
from hsoc.server.core import IDLE_POLL_S, MAX_LAG_CYCLES, RobotServer
from hsoc.server.sim import Simulator, World, WorldError
from hsoc.server.sim.batch import cast_discs_many, cast_many
from hsoc.server.sim.geometry import Pose
from hsoc.server.sim.worlds_dir import WorldsDir
from hsoc.server.simbackend import SimBackend

log = logging.getLogger(__name__)

#: Cycle work times kept for ``cycle_stats`` (10 minutes at 10 Hz).
CYCLE_SAMPLES = 6000
#: Free space kept between neighbouring robots' discs at the start of a shared world (m).
START_GAP = 0.3


class SharedWorldBackend(SimBackend):
    """A robot of a shared world: it may not leave it for a world of its own."""

    def apply(self, cmd: Command) -> None:
        if cmd.cmd == Cmd.SIM_LOAD_WORLD:
            raise ValueError(
                "SIM_LOAD_WORLD: this robot is in a world shared with other robots; loading "
                "another world would take it out of theirs (run the simulator without "
                "--shared-world to give each robot its own)"
            )
        super().apply(cmd)

    def prepare(self, cmd: Command) -> Callable[[], Callable[[], None]] | None:
        if cmd.cmd == Cmd.SIM_LOAD_WORLD:
            self.apply(cmd)  # refused, as above
        return super().prepare(cmd)


def robot_ids(n: int, prefix: str = "r") -> list[str]:
    """``prefix1`` .. ``prefixN``, each checked as a key chunk."""
    if n < 1:
        raise ValueError(f"the number of robots must be >= 1, got {n}")
    return [keys.check_id(f"{prefix}{i}") for i in range(1, n + 1)]


def spread_starts(world: World, n: int, gap: float = START_GAP) -> list[Pose]:
    """``n`` start poses in ``world``'s free space, nearest to its own start first, their discs
    at least ``gap`` apart. WorldError if the world has no room for ``n`` robots."""
    r = world.robot_radius
    pitch = 2 * r + gap
    sx, sy, sth = world.robot_start
    w, h = world.size
    xs = np.arange(r + gap / 2, w - r, pitch)
    ys = np.arange(r + gap / 2, h - r, pitch)
    grid = np.array([(x, y) for x in xs for y in ys] or [(sx, sy)])
    grid = grid[np.argsort(np.hypot(grid[:, 0] - sx, grid[:, 1] - sy), kind="stable")]
    cand = np.vstack([[sx, sy], grid])
    free = world.free(cand, r + gap / 2)
    chosen: list[tuple[float, float]] = []
    for (x, y), ok in zip(cand, free, strict=True):
        if not ok:
            continue
        if all(math.hypot(x - a, y - b) >= pitch - 1e-9 for a, b in chosen):
            chosen.append((float(x), float(y)))
            if len(chosen) == n:
                return [(x, y, sth) for x, y in chosen]
    raise WorldError(
        f"{world.name}: room for only {len(chosen)} robots of radius {r:g} at {gap:g} m apart, "
        f"not {n}"
    )


def make_sims(
    world: World,
    n: int,
    shared: bool = False,
    prefix: str = "r",
    seed: int = 0,
    **sim_kwargs: object,
) -> dict[str, Simulator]:
    """``n`` simulators ``{id: Simulator}``; robot ``k`` (from 0) gets seed ``seed + k``.

    Separate worlds share the immutable ``world`` object (one cast layout for all); in a shared
    world each robot gets a copy starting at its own free spot (:func:`spread_starts`).
    """
    ids = robot_ids(n, prefix)
    starts = spread_starts(world, n) if shared else [world.robot_start] * n
    sims: dict[str, Simulator] = {}
    for k, (rid, start) in enumerate(zip(ids, starts, strict=True)):
        w = dataclasses.replace(world, robot_start=start) if shared and k else world
        sims[rid] = Simulator(w, seed=seed + k, **sim_kwargs)  # type: ignore[arg-type]
    return sims


class MultiSimServer:
    """Serve many simulators from one session and one loop. Call :meth:`run` from one thread."""

    def __init__(
        self,
        session: zenoh.Session,
        sims: dict[str, Simulator],
        clock: str = "realtime",
        speedup: float = 1.0,
        watchdog: float = 2.0,
        shared: bool = False,
        batch: bool = True,
        worlds_dir: WorldsDir | None = None,
        lease: float = 120.0,
    ) -> None:
        if not sims:
            raise ValueError("a multi-robot server needs at least one robot")
        self.session = session
        self.ids = list(sims)
        self.sims = [sims[i] for i in self.ids]
        self.clock = clock
        self.shared = shared
        self.batch = batch
        self.wake = threading.Event()
        backend: Callable[[Simulator, WorldsDir | None], SimBackend] = (
            SharedWorldBackend if shared else SimBackend
        )
        self.servers = [
            RobotServer(
                session,
                rid,
                backend(sim, worlds_dir),
                clock=clock,
                speedup=speedup,
                watchdog=watchdog,
                wake=self.wake,
                lease=lease,
            )
            for rid, sim in zip(self.ids, self.sims, strict=True)
        ]
        self.cycle = self.servers[0].cycle
        self.speedup = speedup
        self._cycle_work: deque[float] = deque(maxlen=CYCLE_SAMPLES)
        self.cycles = 0
        self.overruns = 0  # realtime cycles whose work took longer than the period
        self._world_keys: dict[int, tuple[World, bytes]] = {}
        #: True centres ``(N, 2)``, kept current while a cycle moves the robots one by one.
        self._pos = self._centres()
        if shared:
            for k, sim in enumerate(self.sims):
                sim.others = self._others_of(k)

    # ------------------------------------------------------------ the shared world

    def _centres(self) -> np.ndarray:
        """True centres ``(N, 2)`` of all robots now."""
        return np.array([s.pose[:2] for s in self.sims], dtype=np.float64)

    def _others_of(self, k: int) -> Callable[[], np.ndarray]:
        def others() -> np.ndarray:
            return np.delete(self._pos, k, axis=0)

        return others

    # ------------------------------------------------------------ stepping

    def _world_key(self, world: World) -> bytes:
        """Robots whose worlds have the same segments are cast together."""
        got = self._world_keys.get(id(world))
        if got is None or got[0] is not world:
            got = (world, world.segments.tobytes())
            self._world_keys[id(world)] = got
        return got[1]

    def step_robots(self, idx: Sequence[int]) -> None:
        """Advance the robots ``idx`` one cycle together, cast their rangers in batches, publish.

        1. move every robot (commands were applied as they arrived), in index order;
        2. group the batchable rangers by world and beam fan; one batched cast per group (plus,
           in a shared world, one cast against the other robots' discs);
        3. complete each robot's cycle with its ranges and publish it through its server.
        """
        moved: list[int] = []
        if self.shared:
            self._pos = self._centres()  # commands may have moved robots (SIM_SET_POSE, reset)
        for i in idx:
            try:
                self.sims[i].advance()
                moved.append(i)
            except Exception as e:
                self.servers[i].fault(e)
            if self.shared:
                self._pos[i] = self.sims[i].pose[:2]
        raw: dict[int, np.ndarray] = {}
        if self.batch:
            groups: dict[tuple[object, ...], list[int]] = {}
            for i in moved:
                sim = self.sims[i]
                rg = sim.ranger
                if rg.batchable:
                    key = (rg.device, rg.beams.count, rg.max_range, self._world_key(sim.world))
                    groups.setdefault(key, []).append(i)
            centres = self._pos if self.shared else None
            for members in groups.values():
                first = self.sims[members[0]]
                beams, rng_max = first.ranger.beams, first.ranger.max_range
                poses = np.array([self.sims[i].pose for i in members])
                ranges = cast_many(poses, beams, first.segments, rng_max)
                if centres is not None:
                    near = cast_discs_many(
                        poses,
                        beams,
                        centres,
                        first.world.robot_radius,
                        rng_max,
                        own=np.array(members),
                    )
                    np.minimum(ranges, near, out=ranges)
                for row, i in enumerate(members):
                    raw[i] = ranges[row]
        for i in moved:
            try:
                out = self.sims[i].complete(raw.get(i))
            except Exception as e:
                self.servers[i].fault(e)
                continue
            self.servers[i].publish_step(out)

    # ------------------------------------------------------------ the loop

    def run(self, stop: threading.Event) -> None:
        """Serve every robot until ``stop`` is set."""
        opened: list[RobotServer] = []
        try:
            for rs in self.servers:
                rs.open()
                opened.append(rs)
            log.info(
                "%d robots (%s..%s) serving, clock %s, %s world(s)",
                len(self.servers),
                self.ids[0],
                self.ids[-1],
                self.clock,
                "one shared" if self.shared else "separate",
            )
            if self.clock == "lockstep":
                self._run_lockstep(stop)
            else:
                self._run_realtime(stop)
        finally:
            for rs in opened:
                rs.close()

    def _run_realtime(self, stop: threading.Event) -> None:
        period = self.cycle / self.speedup
        everyone = range(len(self.servers))
        next_t = time.monotonic()
        while not stop.is_set():
            t0 = time.perf_counter()
            for rs in self.servers:
                rs.poll()
                rs.check_watchdog()
            self.step_robots(everyone)
            work = time.perf_counter() - t0
            self._cycle_work.append(work)
            self.cycles += 1
            if work > period:
                self.overruns += 1
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                stop.wait(delay)
            elif delay < -MAX_LAG_CYCLES * period:
                next_t = time.monotonic()

    def _run_lockstep(self, stop: threading.Event) -> None:
        for rs in self.servers:
            rs.publish_state()  # each robot's initial state, for its client to decide on
        stepped = False
        while not stop.is_set():
            if not stepped:
                self.wake.wait(IDLE_POLL_S)
            self.wake.clear()  # before polling: a command queued after this sets it again
            # one step a turn for each robot with steps pending, every robot polled between:
            # one robot's SIM_STEP 10000 neither deafens it nor holds up the others
            due = [i for i, rs in enumerate(self.servers) if rs.poll() and rs.take_step()]
            stepped = bool(due)
            if due:
                self.step_robots(due)
            for rs in self.servers:
                rs.check_watchdog()

    # ------------------------------------------------------------ figures

    def cycle_stats(self) -> dict[str, float]:
        """Realtime loop work per cycle (ms): p50, p99, max over the last cycles; overruns."""
        work = sorted(self._cycle_work)
        if not work:
            return {"cycles": 0}

        def pct(p: float) -> float:
            return round(work[min(len(work) - 1, int(len(work) * p / 100))] * 1e3, 3)

        return {
            "cycles": self.cycles,
            "work_p50_ms": pct(50),
            "work_p99_ms": pct(99),
            "work_max_ms": round(work[-1] * 1e3, 3),
            "overruns": self.overruns,
            "period_ms": round(self.cycle / self.speedup * 1e3, 3),
        }

    def reset_cycle_stats(self) -> None:
        self._cycle_work.clear()
        self.overruns = 0
