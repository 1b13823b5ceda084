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
from typing import TypeGuard, cast

import numpy as np

from hsoc.protocol import (
    Cmd,
    Command,
    Event,
    EventKind,
    RangeScan,
    RobotInfo,
    Sip,
    WorldDescription,
)
from hsoc.protocol.commands import ARG_KIND

from . import raycast
from .geometry import Pose, compose, inverse, transform_point, wrap
from .motion import Drive, IdealDrive, PioneerDrive, Setpoints, odometry_increment
from .rangers import IDEAL_BEAMS, Ranger, make_ranger
from .raycast import Caster, Segments, prepare_segments
from .world import World, WorldError, load_world

RANGERS = ("laser", "sonar", "ideal")
MODELS = ("ideal", "realistic")
#: The ray casters a simulator can use, by name (``Simulator(caster=...)``).
CASTERS: dict[str, Caster] = {"numpy": raycast.cast, "compiled": raycast.cast_compiled}
#: A Pioneer's battery, reported constant: the simulator does not drain it.
BATTERY_VOLTS = 13.0
#: Sub-steps of a long move are at most this fraction of the robot radius: a segment crossed
#: between two checks would come within half a radius of one of them, so it is always caught.
SUBSTEP_RADII = 1.0
#: Bisections locating the contact point of a blocked move: 2**-24 of a 5 cm step is 3 nm.
CONTACT_BISECTIONS = 24
#: A robot this close (m) to a surface after a blocked move is still touching it: the contact
#: episode goes on while it slides along or creeps off, and ends once it is clear by more.
CONTACT_GAP = 0.01

#: Commands a Pioneer accepts that the simulator has no use for: accepted, ignored. SIM_STEP is
#: the server's (it decides when to step).
_NO_OPS = frozenset({Cmd.PULSE, Cmd.OPEN, Cmd.CLOSE, Cmd.CONFIG, Cmd.SIM_STEP})
#: Motion commands: ignored (as a Pioneer ignores them) while the motors are off or e-stopped.
_MOTION = frozenset({Cmd.VEL, Cmd.HEAD, Cmd.DHEAD, Cmd.DCHEAD, Cmd.RVEL, Cmd.ROTATE})
_UNSUPPORTED = {
    Cmd.MOVE: "position moves are not simulated; use VEL",
    Cmd.VEL2: "wheel velocities are not simulated; use VEL and RVEL",
    Cmd.POLLING: "the sonar polling sequence is fixed in the simulator",
    Cmd.SONAR: "the simulated rangers cannot be switched off",
    Cmd.BUMPSTALL: "the simulator has no bumpers; collisions set the stall flag",
}


class SimCommandError(ValueError):
    """A command the simulator does not support, or whose argument is invalid."""


@dataclass(slots=True)
class StepOutput:
    """Everything one cycle produced: the SIP, the scans (one per ranger), the events."""

    sip: Sip
    scans: list[RangeScan]
    events: list[Event]
    done: bool


def _is_num(v: object) -> TypeGuard[int | float | np.integer | np.floating]:
    return (
        isinstance(v, int | float | np.integer | np.floating)
        and not isinstance(v, bool)
        and math.isfinite(float(v))
    )


def _as_float(arg: object) -> float:
    """An argument :func:`_check_arg` has already made a float."""
    assert isinstance(arg, float)
    return arg


def _check_arg(cmd: Cmd, arg: object) -> object:
    """Validate ``arg`` against the protocol's argument kind of ``cmd``; return it normalised."""
    kind = ARG_KIND[cmd]
    bad = f"{cmd.name}: argument {arg!r} is invalid:"
    if kind == "none":
        if arg is not None:
            raise SimCommandError(f"{bad} {cmd.name} takes no argument")
        return None
    if kind == "opt_num":
        if arg is not None and not _is_num(arg):
            raise SimCommandError(f"{bad} must be a finite number or absent")
        return arg
    if kind == "num":
        if not _is_num(arg):
            raise SimCommandError(f"{bad} must be a finite number")
        return float(arg)
    if kind in ("int", "bool01", "opt_int", "pos_int_opt"):
        if arg is None and kind in ("opt_int", "pos_int_opt"):
            return None
        if kind == "bool01" and isinstance(arg, bool):
            return int(arg)
        if isinstance(arg, bool) or not isinstance(arg, int | np.integer):
            raise SimCommandError(f"{bad} must be an integer")
        a = int(arg)
        if kind == "bool01" and a not in (0, 1):
            raise SimCommandError(f"{bad} must be 0 or 1")
        if kind in ("opt_int", "pos_int_opt") and a < (1 if kind == "pos_int_opt" else 0):
            raise SimCommandError(f"{bad} must be >= {1 if kind == 'pos_int_opt' else 0}")
        return a
    if kind in ("vec2", "vec3"):
        n = 2 if kind == "vec2" else 3
        if (
            isinstance(arg, str | bytes)
            or not isinstance(arg, Sequence | np.ndarray)
            or len(arg) != n
            or not all(_is_num(x) for x in arg)
        ):
            raise SimCommandError(f"{bad} must be {n} finite numbers")
        return tuple(float(x) for x in arg)
    if kind == "str":
        if not isinstance(arg, str) or not arg:
            raise SimCommandError(f"{bad} must be a non-empty string")
        return arg
    raise AssertionError(f"unknown argument kind {kind}")  # pragma: no cover


class _Collider:
    """Disc-against-segments tests for one world, with a cache of the segments near the robot.

    Most cycles the robot is far from everything: the cache holds the segments within
    ``radius + CACHE_MARGIN + CONTACT_GAP`` of a centre, and while the robot stays within
    ``CACHE_MARGIN`` of that centre, only those can touch it (usually none, so the test is free).
    Moving further rebuilds the cache with one vectorised pass over all segments.
    """

    #: Radius (m) of the cached neighbourhood beyond the robot's own: about 20 ideal steps.
    CACHE_MARGIN = 1.0

    def __init__(self, world: World) -> None:
        seg = world.segments
        self.ax = np.ascontiguousarray(seg[:, 0])
        self.ay = np.ascontiguousarray(seg[:, 1])
        self.ex = seg[:, 2] - seg[:, 0]
        self.ey = seg[:, 3] - seg[:, 1]
        len2 = self.ex * self.ex + self.ey * self.ey
        self.inv_len2 = np.where(len2 > 0.0, 1.0 / np.where(len2 > 0.0, len2, 1.0), 0.0)
        self.radius = world.robot_radius
        self.r2 = world.robot_radius**2
        #: Segments this close to the cache centre are cached: enough for overlap tests and for
        #: the contact-gap test anywhere within CACHE_MARGIN of the centre.
        self.reach = self.radius + self.CACHE_MARGIN + CONTACT_GAP
        self._centre: tuple[float, float] | None = None
        self._near: list[tuple[float, float, float, float, float]] = []

    def _d2(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Squared distances ``(K, M)`` from the points ``x, y`` ``(K, 1)`` to every segment."""
        rx = x - self.ax
        ry = y - self.ay
        u = np.clip((rx * self.ex + ry * self.ey) * self.inv_len2, 0.0, 1.0)
        dx = rx - u * self.ex
        dy = ry - u * self.ey
        return dx * dx + dy * dy

    def _rebuild(self, x: float, y: float) -> None:
        reach = self.reach
        near = np.flatnonzero(self._d2(np.array([[x]]), np.array([[y]]))[0] < reach * reach)
        self._near = [
            (
                float(self.ax[i]),
                float(self.ay[i]),
                float(self.ex[i]),
                float(self.ey[i]),
                float(self.inv_len2[i]),
            )
            for i in near
        ]
        self._centre = (x, y)

    def clearance2(self, x: float, y: float) -> float:
        """Squared distance from (x, y) to the nearest segment, capped at the cache's reach."""
        c = self._centre
        if c is None or (x - c[0]) ** 2 + (y - c[1]) ** 2 > self.CACHE_MARGIN**2:
            self._rebuild(x, y)
        best = self.reach**2
        for ax, ay, ex, ey, inv in self._near:
            rx = x - ax
            ry = y - ay
            u = (rx * ex + ry * ey) * inv
            u = 0.0 if u < 0.0 else 1.0 if u > 1.0 else u
            dx = rx - u * ex
            dy = ry - u * ey
            d2 = dx * dx + dy * dy
            if d2 < best:
                best = d2
        return best

    def overlaps(self, x: float, y: float) -> bool:
        """Whether the robot disc at (x, y) overlaps a segment."""
        return self.clearance2(x, y) < self.r2

    def free_fraction(self, x0: float, y0: float, x1: float, y1: float) -> float:
        """How much of the move from a clear (x0, y0) to (x1, y1) the disc can make: 1.0 if all.

        1. test the end of each sub-step (at most a radius long) until one overlaps;
        2. bisect between it and the last clear one; return the clear bound (never overlapping).
        """
        n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / (SUBSTEP_RADII * self.radius)))
        dx, dy = x1 - x0, y1 - y0
        lo = 0.0
        for k in range(1, n + 1):
            hi = k / n
            if self.overlaps(x0 + hi * dx, y0 + hi * dy):
                for _ in range(CONTACT_BISECTIONS):
                    mid = 0.5 * (lo + hi)
                    if self.overlaps(x0 + mid * dx, y0 + mid * dy):
                        hi = mid
                    else:
                        lo = mid
                return lo
            lo = hi
        return 1.0


def _disc_free_fraction(
    x0: float, y0: float, x1: float, y1: float, centres: np.ndarray, reach: float
) -> float:
    """How much of the move (x0, y0) -> (x1, y1) keeps the robot's centre ``reach`` (two radii)
    from every other robot's centre ``(K, 2)``: 1.0 if all of it. Robots already overlapping
    (placed so by a reset) may move apart but not closer."""
    if len(centres) == 0:
        return 1.0
    dx, dy = x1 - x0, y1 - y0
    fx = x0 - centres[:, 0]
    fy = y0 - centres[:, 1]
    a = dx * dx + dy * dy
    if a == 0.0:
        return 1.0
    b = fx * dx + fy * dy  # half the linear coefficient
    c = fx * fx + fy * fy - reach * reach
    inside = c <= 0.0
    closing = b < 0.0
    frac = 1.0
    if np.any(inside & closing):
        return 0.0
    disc = b * b - a * c
    hit = ~inside & (disc >= 0.0) & closing
    if np.any(hit):
        s = (-b[hit] - np.sqrt(disc[hit])) / a
        s = s[(s >= 0.0) & (s <= 1.0)]
        if s.size:
            # stop just short of contact, as the segment collider's bisection does
            frac = max(0.0, float(s.min()) - 1e-9)
    return frac


class Simulator:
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
        self._handlers: dict[Cmd, Callable[[object], None]] = {
            Cmd.ENABLE: self._cmd_enable,
            Cmd.E_STOP: self._cmd_estop,
            Cmd.STOP: lambda _: self.stop(),
            Cmd.SETV: self._cmd_setv,
            Cmd.SETRV: self._cmd_setrv,
            Cmd.SETA: self._cmd_seta,
            Cmd.SETRA: self._cmd_setra,
            Cmd.SETO: self._cmd_seto,
            Cmd.VEL: self._cmd_vel,
            Cmd.HEAD: self._cmd_head,
            Cmd.DHEAD: self._cmd_dhead,
            Cmd.DCHEAD: self._cmd_dchead,
            Cmd.RVEL: self._cmd_rvel,
            Cmd.ROTATE: self._cmd_rvel,
            Cmd.SIM_SET_POSE: self._cmd_set_pose,
            Cmd.SIM_RESET: self._cmd_reset,
            Cmd.SIM_LOAD_WORLD: self._cmd_load_world,
            Cmd.SIM_CONFIGURE: self._cmd_configure,
            Cmd.GOAL: self._cmd_goal,
        }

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

    # ------------------------------------------------------------ commands

    def apply(self, cmd: Command) -> None:
        """Apply one command now (SI arguments, see ``protocol.commands``).

        Raises SimCommandError for an unsupported command or an invalid argument; the state is
        unchanged then.
        """
        if not isinstance(cmd, Command) or not isinstance(cmd.cmd, Cmd):
            raise SimCommandError(f"not a protocol Command: {cmd!r}")
        c = cmd.cmd
        if c in _UNSUPPORTED:
            raise SimCommandError(f"{c.name} is not supported by the simulator: {_UNSUPPORTED[c]}")
        arg = _check_arg(c, cmd.arg)
        if c in _NO_OPS:
            return
        if c in _MOTION and not self._enabled:
            return
        handler = self._handlers.get(c)
        if handler is None:  # pragma: no cover - every Cmd is mapped above
            raise SimCommandError(f"{c.name} is not supported by the simulator")
        handler(arg)

    def stop(self) -> None:
        """Stop: velocity setpoint 0 and hold the current heading (the watchdog's action).

        The realistic drive decelerates within its limits, as a Pioneer does on STOP.
        """
        self._sp.vel = 0.0
        self._sp.rvel = None
        self._sp.head = self._odo[2]

    def _cmd_enable(self, arg: object) -> None:
        if arg == 1:
            self._enabled = True
            self._estopped = False
        else:
            self._motors_off()

    def _cmd_estop(self, _: object) -> None:
        self._motors_off()
        self._estopped = True

    def _motors_off(self) -> None:
        self.stop()
        self._drive.halt()
        self._enabled = False

    def _cmd_setv(self, arg: object) -> None:
        v = _as_float(arg)
        if v < 0:
            raise SimCommandError(f"SETV: the max velocity must be >= 0 m/s, got {v}")
        self._drive.max_vel = min(v, self._drive.vel_ceiling)

    def _cmd_setrv(self, arg: object) -> None:
        v = _as_float(arg)
        if v < 0:
            raise SimCommandError(f"SETRV: the max rotational velocity must be >= 0 rad/s, got {v}")
        self._drive.max_rvel = min(v, self._drive.rvel_ceiling)

    def _cmd_seta(self, arg: object) -> None:
        a = _as_float(arg)
        if a == 0:
            raise SimCommandError("SETA: 0 is not an acceleration (+ sets accel, - sets decel)")
        if a > 0:
            self._drive.accel = a
        else:
            self._drive.decel = -a

    def _cmd_setra(self, arg: object) -> None:
        a = _as_float(arg)
        if a == 0:
            raise SimCommandError("SETRA: 0 is not an acceleration (+ sets accel, - sets decel)")
        if a > 0:
            self._drive.rot_accel = a
        else:
            self._drive.rot_decel = -a

    def _cmd_seto(self, _: object) -> None:
        # the heading setpoint keeps its place relative to the robot
        self._sp.head = wrap(self._sp.head - self._odo[2])
        self._odo = (0.0, 0.0, 0.0)

    def _cmd_vel(self, arg: object) -> None:
        self._sp.vel = _as_float(arg)

    def _cmd_head(self, arg: object) -> None:
        self._sp.head = wrap(float(arg))  # type: ignore[arg-type]
        self._sp.rvel = None

    def _cmd_dhead(self, arg: object) -> None:
        self._sp.head = wrap(self._odo[2] + float(arg))  # type: ignore[arg-type]
        self._sp.rvel = None

    def _cmd_dchead(self, arg: object) -> None:
        base = self._odo[2] if self._sp.rvel is not None else self._sp.head
        self._sp.head = wrap(base + float(arg))  # type: ignore[arg-type]
        self._sp.rvel = None

    def _cmd_rvel(self, arg: object) -> None:
        self._sp.rvel = _as_float(arg)

    def _cmd_set_pose(self, arg: object) -> None:
        x, y, th = cast(tuple[float, float, float], arg)
        self._check_free("SIM_SET_POSE", x, y)
        odo_from_world = compose(self._odo, inverse(self._pose))
        self._pose = (x, y, wrap(th))
        self._odo = compose(odo_from_world, self._pose)
        self._sp.head = self._odo[2]
        self._sp.rvel = None
        self._drive.halt()
        self._in_contact = False

    def _cmd_reset(self, arg: object) -> None:
        out = self.reset(arg if isinstance(arg, int) else None)
        self._pending = [(e.kind, e.data) for e in out.events]

    def _cmd_load_world(self, arg: object) -> None:
        try:
            world = load_world(str(arg))
        except WorldError as e:
            raise SimCommandError(f"SIM_LOAD_WORLD: {e}") from None
        self.use_world(world)

    def use_world(self, world: World) -> None:
        """Simulate ``world`` from now on, from its start (SIM_LOAD_WORLD with the world loaded
        already: a server loads the file off its loop and hands the result here)."""
        try:
            self._set_world(world)
        except WorldError as e:
            raise SimCommandError(f"SIM_LOAD_WORLD: {e}") from None
        self._cmd_reset(None)

    def _cmd_configure(self, arg: object) -> None:
        """SIM_CONFIGURE "model=realistic;ranger=sonar": swap the model and/or the ranger, reset.

        Every key is checked before anything changes, so a bad argument leaves the state as it
        was. The reset keeps the seed and the world (a RESET event tells the clients).
        """
        wanted = {"model": self.model, "ranger": self.ranger_kind}
        allowed = {"model": MODELS, "ranger": RANGERS}
        for part in str(arg).split(";"):
            if not part.strip():
                continue
            key, sep, value = (s.strip() for s in part.partition("="))
            if not sep or key not in allowed:
                raise SimCommandError(
                    f"SIM_CONFIGURE: {part.strip()!r} is not key=value with key model or ranger"
                )
            if value not in allowed[key]:
                raise SimCommandError(
                    f"SIM_CONFIGURE: {key} must be one of {', '.join(allowed[key])}, got {value!r}"
                )
            wanted[key] = value
        self.model = wanted["model"]
        self.ranger_kind = wanted["ranger"]
        self._ranger = make_ranger(self.ranger_kind, self.model, self._ideal_beams)
        self._ranger.caster = self._caster
        # a fresh drive, as a server started with this model has (SETV/SETA limits start over)
        self._drive = (
            PioneerDrive(self.cycle) if self.model == "realistic" else IdealDrive(self.cycle)
        )
        self._cmd_reset(None)

    def _cmd_goal(self, arg: object) -> None:
        gx, gy = cast(tuple[float, float], arg)
        world_from_odo = compose(self._pose, inverse(self._odo))
        x, y = transform_point(world_from_odo, (gx, gy))
        w, h = self._world.size
        if not (0 < x < w and 0 < y < h):
            raise SimCommandError(
                f"GOAL: [{gx:g}, {gy:g}] (odometry) is [{x:.3f}, {y:.3f}] in the world, outside "
                f"[0, {w:g}] x [0, {h:g}]"
            )
        hit = self._world.blocking_obstacle((x, y), 0.0)
        if hit is not None:
            raise SimCommandError(
                f"GOAL: [{gx:g}, {gy:g}] (odometry) is inside obstacle[{hit}] of {self._world.name}"
            )
        self._targets = [(x, y)]
        self._target_index = 0
        self._targets_done = False
        if not self.done:
            self._done_reported = False
        self._pending.append((EventKind.TARGET, self._target_data()))

    def _check_free(self, what: str, x: float, y: float) -> None:
        w = self._world
        r = w.robot_radius
        W, H = w.size
        if not (r <= x <= W - r and r <= y <= H - r):
            raise SimCommandError(
                f"{what}: the robot (radius {r:g}) at [{x:g}, {y:g}] is not inside the world "
                f"[0, {W:g}] x [0, {H:g}]"
            )
        hit = w.blocking_obstacle((x, y), r)
        if hit is not None:
            raise SimCommandError(
                f"{what}: the robot (radius {r:g}) at [{x:g}, {y:g}] overlaps obstacle[{hit}]"
            )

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
        self._collider = _Collider(world)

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
                frac = min(frac, _disc_free_fraction(x, y, nx, ny, self._other_centres(), 2 * r))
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
