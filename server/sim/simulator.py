"""The simulator core: a Gymnasium-style ``reset``/``step`` over a world, no network.

The zenoh server (``server/core.py``) is a thin shell around this class: it feeds it the
commands that arrived, steps it once per cycle and publishes what comes out::

    sim = Simulator(load_world("table2"), ranger="laser", model="ideal", seed=0)
    out = sim.reset()                                  # RESET + TARGET events, seq 0
    out = sim.step([Command(Cmd.VEL, 0.4), Command(Cmd.DHEAD, 0.1)])
    out.sip, out.scans[0], out.events, out.done        # protocol packets of this cycle

One step, in order:
1. apply the commands (each exactly as :meth:`Simulator.apply` would);
2. the drive turns the setpoints into one cycle's motion (ideal or realistic kinematics);
3. a translation that would bring the robot's disc into an obstacle or wall stops at the
   contact (the robot moves as far as it safely can, found by bisection; its rotation still
   happens): SIP ``stall`` is set, and the first blocked cycle of a contact episode emits one
   COLLISION. The episode ends at the first cycle that translates and leaves the robot more
   than ``CONTACT_GAP`` from everything, so pushing into a wall, sliding along it or turning
   away from it is one collision, not one per cycle. Long moves are checked in sub-steps no
   longer than the robot radius, so nothing tunnels through a thin wall;
4. odometry integrates what the encoders measure (exact in the ideal model);
5. a capture (robot centre within the target radius) emits CAPTURE then TARGET for the next one;
   the end of the sequence, or of ``step_budget`` steps, emits DONE once;
6. the ranger reads the world from the true pose; the SIP reports the odometric pose, with the
   target in the odometry frame (so bearing and distance to it are exact despite drift).

Frames: the odometry frame starts equal to the world frame at each reset; SETO moves it to the
robot. Headings (HEAD, the SIP ``th``) are odometric; SIM_SET_POSE and event poses are true world
poses; GOAL is in the odometry frame, like the SIP target.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hsoc.protocol import (
    Command,
    Event,
    EventKind,
    RangeScan,
    RobotInfo,
    Sip,
    WorldDescription,
)

from . import raycast
from .collision import CONTACT_GAP, Collider, disc_free_fraction
from .commands import MODELS, RANGERS, SimCommands
from .geometry import Pose, compose, inverse, transform_point, wrap
from .motion import Drive, IdealDrive, PioneerDrive, Setpoints, odometry_increment
from .rangers import IDEAL_BEAMS, Ranger, make_ranger
from .raycast import Caster, Segments, prepare_segments
from .world import World, WorldError, load_world

#: The ray casters a simulator can use, by name (``Simulator(caster=...)``).
CASTERS: dict[str, Caster] = {"numpy": raycast.cast, "compiled": raycast.cast_compiled}
#: A Pioneer's battery, reported constant: the simulator does not drain it.
BATTERY_VOLTS = 13.0


@dataclass(slots=True)
class StepOutput:
    """Everything one cycle produced: the SIP, the scans (one per ranger), the events."""

    sip: Sip
    scans: list[RangeScan]
    events: list[Event]
    done: bool


class Simulator(SimCommands):
    """A simulated robot in a world: ``reset()``, then ``step(commands)`` once per cycle.

    ``ranger``: "laser" | "sonar" | "ideal"; ``model``: "ideal" (the paper's RS) | "realistic"
    (Saphira's SS); ``seed`` drives every random draw of the realistic model (odometry and sensor
    noise come from independent streams, so changing the ranger does not change the drift);
    ``step_budget``: steps after which the run is done; ``ideal_beams``: beams of the ideal ranger.
    ``caster``: the ray caster, ``"numpy"`` (:func:`~server.sim.raycast.cast`, the server's:
    no numba in its process) or ``"compiled"`` (:func:`~server.sim.raycast.cast_compiled`, the
    same readings several times faster on large worlds; the in-process benches use it).
    """

    def __init__(
        self,
        world: World | str,
        ranger: str = "laser",
        model: str = "ideal",
        seed: int = 0,
        cycle: float = 0.1,
        step_budget: int | None = None,
        ideal_beams: int = IDEAL_BEAMS,
        caster: str = "numpy",
    ) -> None:
        if caster not in CASTERS:
            raise ValueError(f"caster must be one of {', '.join(CASTERS)}, got {caster!r}")
        if ranger not in RANGERS:
            raise ValueError(f"ranger must be one of {', '.join(RANGERS)}, got {ranger!r}")
        if model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
        if not (isinstance(cycle, int | float) and math.isfinite(cycle) and cycle > 0):
            raise ValueError(f"cycle must be a positive number of seconds, got {cycle!r}")
        if step_budget is not None and (
            isinstance(step_budget, bool) or not isinstance(step_budget, int) or step_budget < 1
        ):
            raise ValueError(f"step_budget must be None or an integer >= 1, got {step_budget!r}")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        self.ranger_kind = ranger
        self.model = model
        self.cycle = float(cycle)
        self.step_budget = step_budget
        self._ideal_beams = ideal_beams
        self._caster = CASTERS[caster]
        self._ranger: Ranger = make_ranger(ranger, model, ideal_beams)
        self._ranger.caster = self._caster
        self._drive: Drive = (
            PioneerDrive(self.cycle) if model == "realistic" else IdealDrive(self.cycle)
        )
        self._seed = seed
        self._set_world(load_world(world) if isinstance(world, str) else world)
        self._pending: list[tuple[EventKind, dict[str, object]]] = []
        self._last_scan: RangeScan | None = None
        self._last_scan_pose: Pose | None = None
        #: In a shared world (server/multi.py): the true centres ``(K, 2)`` of the other robots,
        #: discs of this world's robot radius that block motion and rangers. None: alone.
        self.others: Callable[[], np.ndarray] | None = None
        self._advanced: list[tuple[EventKind, dict[str, object]]] | None = None
        first = self.reset(seed)
        # A caller that steps without calling reset() first still gets RESET and TARGET.
        self._pending = [(e.kind, e.data) for e in first.events]
        self._handlers = self._command_table()

    # ------------------------------------------------------------ public state

    @property
    def world(self) -> World:
        """The world being simulated (replaced by SIM_LOAD_WORLD)."""
        return self._world

    @property
    def seq(self) -> int:
        """Cycles since the last reset; the SIP and scans of a cycle carry it."""
        return self._seq

    @property
    def t(self) -> float:
        """Simulated time (s): ``seq * cycle``."""
        return self._seq * self.cycle

    @property
    def seed(self) -> int:
        """The seed of the current run (reset(None) keeps it)."""
        return self._seed

    @property
    def done(self) -> bool:
        """The target sequence is exhausted or the step budget spent."""
        return self._targets_done or self._budget_done

    @property
    def pose(self) -> Pose:
        """The true world pose (x, y, th): what the dashboard draws, not what the robot knows."""
        return self._pose

    @property
    def odometry(self) -> Pose:
        """The odometric pose, as the SIP reports it."""
        return self._odo

    @property
    def segments(self) -> Segments:
        """The world's segments prepared for the ray caster (replaced with the world)."""
        return self._segs

    @property
    def ranger(self) -> Ranger:
        """The simulated ranger (its geometry, range and error model)."""
        return self._ranger

    @property
    def target(self) -> tuple[float, float] | None:
        """The current target in the world frame, None when there is none."""
        if self._target_index < len(self._targets):
            return self._targets[self._target_index]
        return None

    # ------------------------------------------------------------ gymnasium contract

    def reset(self, seed: int | None = None) -> StepOutput:
        """Restart the world: start pose, fresh odometry, first target, counters and limits.

        ``seed`` None keeps the current one. Returns the seq-0 output with RESET and TARGET.
        """
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
            self._seed = seed
        odo_ss, sensor_ss = np.random.SeedSequence(self._seed).spawn(2)
        self._odo_rng = np.random.default_rng(odo_ss)
        self._sensor_rng = np.random.default_rng(sensor_ss)
        w = self._world
        self._seq = 0
        self._pose: Pose = w.robot_start
        self._odo: Pose = w.robot_start
        self._sp = Setpoints(vel=0.0, head=w.robot_start[2], rvel=None)
        self._drive.reset()
        self._enabled = True
        self._estopped = False
        self._targets: list[tuple[float, float]] = list(w.targets)
        self._target_index = 0
        self._targets_done = not self._targets
        self._budget_done = False
        self._done_reported = False
        self.captures = 0
        self.collisions = 0
        self._in_contact = False
        self._stall = False
        self._v = 0.0
        self._w = 0.0
        self._pending = []
        self._last_scan = None
        events = [
            self._event(
                EventKind.RESET, {"world": w.name, "seed": self._seed, "model": self.model}
            ),
        ]
        if self.target is not None:
            events.append(self._event(EventKind.TARGET, self._target_data()))
        # the scan observe() returns next, too: a server publishes the reset with observe(),
        # and a second reading would draw the realistic model's noise again (a different run
        # over zenoh than in process for the same seed)
        self._last_scan = self._scan()
        self._last_scan_pose = self._pose
        return StepOutput(self._sip(), [self._last_scan], events, self.done)

    def step(self, commands: Sequence[Command] = ()) -> StepOutput:
        """Apply ``commands`` in order, then advance one cycle (see the module docstring).

        A bad command raises SimCommandError before the cycle advances (earlier ones applied).
        """
        self.advance(commands)
        return self.complete()

    def advance(self, commands: Sequence[Command] = ()) -> None:
        """Steps 1-5 of :meth:`step`; :meth:`complete` does step 6. Split so that a process
        hosting many robots moves them all, then casts all their rangers in one batch."""
        for c in commands:
            self.apply(c)
        pending, self._pending = self._pending, []
        raw: list[tuple[EventKind, dict[str, object]]] = list(pending)
        self._move(raw)
        self._seq += 1
        self._check_capture(raw)
        if self.step_budget is not None and self._seq >= self.step_budget:
            self._budget_done = True
        if self.done and not self._done_reported:
            self._done_reported = True
            reason = "targets" if self._targets_done else "budget"
            raw.append((EventKind.DONE, self._done_data(reason)))
        self._advanced = raw

    def complete(self, raw_ranges: np.ndarray | None = None) -> StepOutput:
        """Step 6 of :meth:`step` after :meth:`advance`: read the ranger and build the output.

        ``raw_ranges``: this cycle's exact ranges from a batched cast (``ranger.batchable``);
        None casts here.
        """
        raw, self._advanced = self._advanced, None
        if raw is None:
            raise RuntimeError("Simulator.complete() needs a Simulator.advance() first")
        events = [self._event(k, d) for k, d in raw]
        self._last_scan = self._scan(raw_ranges)
        return StepOutput(self._sip(), [self._last_scan], events, self.done)

    def observe(self) -> StepOutput:
        """The current state without advancing a cycle, for a server to publish at once.

        Returns the events pending from commands applied since the last step (they will not be
        repeated by the next step), a fresh SIP, and the last scan -- re-read if the pose or the
        world changed since (SIM_SET_POSE, SIM_LOAD_WORLD, SIM_RESET).
        """
        pending, self._pending = self._pending, []
        if self._last_scan is None or self._last_scan_pose != self._pose:
            self._last_scan = self._scan()
        self._last_scan_pose = self._pose
        events = [self._event(k, d) for k, d in pending]
        return StepOutput(self._sip(), [self._last_scan], events, self.done)

    # ------------------------------------------------------------ descriptions

    def info(self, name: str, clock: str = "realtime") -> RobotInfo:
        """The robot's identity and geometry (the SYNC2 + CONFIG analogue)."""
        return RobotInfo(
            name=name,
            kind="sim",
            robot_class="Pioneer",
            subclass="P1",
            cycle=self.cycle,
            radius=self._world.robot_radius,
            max_vel=self._drive.max_vel,
            max_rvel=self._drive.max_rvel,
            sensors=(self._ranger.geometry(),),
            clock=clock,
            model=self.model,
            world=self._world.name,
        )

    def describe(self) -> WorldDescription:
        """The world as the dashboard draws it: bounds, obstacles, the current target sequence."""
        w = self._world
        return WorldDescription(
            name=w.name,
            size=w.size,
            obstacles=w.obstacles,
            targets=tuple(self._targets),
            target_radius=w.target_radius,
            robot_start=w.robot_start,
            robot_radius=w.robot_radius,
            target_index=self._target_index,
        )

    # ------------------------------------------------------------ the cycle

    def _set_world(self, world: World) -> None:
        x, y, _ = world.robot_start
        if not world.free(np.array([[x, y]]), world.robot_radius)[0]:
            # files are checked at load time; a World built in Python may not have been
            raise WorldError(
                f"{world.name}: robot start [{x:g}, {y:g}] (radius {world.robot_radius:g}) "
                "is not in free space"
            )
        self._world = world
        self._last_scan = None  # the next observe() reads the new world
        self._segs: Segments = prepare_segments(world.segments)
        edges = world.segments[:, 2:4] - world.segments[:, 0:2]
        norms = np.hypot(edges[:, 0], edges[:, 1])
        self._unit_edges = edges / np.where(norms > 0, norms, 1.0)[:, None]
        self._collider = Collider(world)

    def _move(self, raw: list[tuple[EventKind, dict[str, object]]]) -> None:
        """Steps 2-4: kinematics, collision, odometry."""
        x, y, th = self._pose
        r = self._world.robot_radius
        m = self._drive.advance(self._sp, self._odo[2])
        ds = m.ds
        self._stall = False
        if ds != 0.0:
            heading = th + m.along
            nx = x + ds * math.cos(heading)
            ny = y + ds * math.sin(heading)
            frac = self._collider.free_fraction(x, y, nx, ny)
            if self.others is not None:
                frac = min(frac, disc_free_fraction(x, y, nx, ny, self._other_centres(), 2 * r))
            if frac < 1.0:
                ds *= frac
                x += frac * (nx - x)
                y += frac * (ny - y)
                self._stall = True
                self._drive.stalled()
                if not self._in_contact:
                    self._in_contact = True
                    self.collisions += 1
                    pose = [x, y, wrap(th + m.dth)]
                    raw.append((EventKind.COLLISION, {"pose": pose, "n": self.collisions}))
            else:
                x, y = nx, ny
                if self._in_contact:
                    gap = r + CONTACT_GAP
                    self._in_contact = self._collider.clearance2(x, y) <= gap * gap
                    if not self._in_contact and self.others is not None:
                        near = self._other_centres() - (x, y)
                        reach = 2 * r + CONTACT_GAP
                        self._in_contact = bool(
                            np.any(np.einsum("ij,ij->i", near, near) <= reach**2)
                        )
        self._pose = (x, y, wrap(th + m.dth))
        # odometry: the encoders' view of the same motion
        ox, oy, oth = self._odo
        if self.model == "realistic":
            ds_o, dth_o = odometry_increment(ds, m.dth, self._odo_rng)
            along_o = dth_o * (m.along / m.dth) if m.dth != 0.0 else 0.0
        else:
            ds_o, dth_o, along_o = ds, m.dth, m.along
        self._v = ds_o / self.cycle
        self._w = dth_o / self.cycle
        if ds_o != 0.0:
            ox += ds_o * math.cos(oth + along_o)
            oy += ds_o * math.sin(oth + along_o)
        self._odo = (ox, oy, wrap(oth + dth_o))

    def _check_capture(self, raw: list[tuple[EventKind, dict[str, object]]]) -> None:
        """Step 5: capture the current target, present the next."""
        target = self.target
        if target is None:
            return
        x, y, th = self._pose
        if math.hypot(x - target[0], y - target[1]) > self._world.target_radius:
            return
        self.captures += 1
        raw.append(
            (
                EventKind.CAPTURE,
                {"target": list(target), "index": self._target_index, "pose": [x, y, th]},
            )
        )
        self._target_index += 1
        if self.target is not None:
            raw.append((EventKind.TARGET, self._target_data()))
        else:
            self._targets_done = True

    def _target_odo(self) -> tuple[float, float] | None:
        target = self.target
        if target is None:
            return None
        return transform_point(compose(self._odo, inverse(self._pose)), target)

    def _target_data(self) -> dict[str, object]:
        target = self.target
        assert target is not None
        odo = self._target_odo()
        assert odo is not None
        return {"target": list(target), "target_odom": list(odo), "index": self._target_index}

    def _done_data(self, reason: str) -> dict[str, object]:
        return {
            "reason": reason,
            "captures": self.captures,
            "collisions": self.collisions,
            "steps": self._seq,
        }

    def _event(self, kind: EventKind, data: dict[str, object]) -> Event:
        return Event(seq=self._seq, t=self.t, kind=kind, data=data)

    def _sip(self) -> Sip:
        ox, oy, oth = self._odo
        return Sip(
            seq=self._seq,
            t=self.t,
            x=ox,
            y=oy,
            th=oth,
            v=self._v,
            w=self._w,
            stall=self._stall,
            bumpers=0,
            motors=self._enabled,
            battery=BATTERY_VOLTS,
            target=self._target_odo(),
            captures=self.captures,
            collisions=self.collisions,
        )

    def _other_centres(self) -> np.ndarray:
        assert self.others is not None
        return np.asarray(self.others(), dtype=np.float64).reshape(-1, 2)

    def _scan(self, raw: np.ndarray | None = None) -> RangeScan:
        if raw is not None:
            ranges = self._ranger.finish(raw, self._sensor_rng)
        else:
            discs = (
                None if self.others is None else (self._other_centres(), self.world.robot_radius)
            )
            ranges = self._ranger.read(
                self._pose, self._segs, self._unit_edges, self._sensor_rng, discs
            )
        return RangeScan(
            seq=self._seq,
            t=self.t,
            device=self._ranger.device,
            ranges=ranges,
            angles=self._ranger.angles32,
            max_range=self._ranger.max_range,
        )
