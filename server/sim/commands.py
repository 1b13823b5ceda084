"""The simulator's command set: which commands it takes, their arguments, what each one does.

Each argument is checked against the protocol's kind for its command
(``protocol.commands.ARG_KIND``) and normalised; :class:`SimCommands` is the part of
:class:`~server.sim.simulator.Simulator` that applies one command at once
(:meth:`SimCommands.apply`), between cycles: setpoints, limits, the odometry frame, the pose, the
world, model and ranger, the goal. A command the simulator does not support, or a bad argument,
raises :class:`SimCommandError` and leaves the state as it was.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, TypeGuard, cast

import numpy as np

from hsoc.protocol import Cmd, Command, EventKind
from hsoc.protocol.commands import ARG_KIND

from .geometry import Pose, compose, inverse, transform_point, wrap
from .motion import Drive, IdealDrive, PioneerDrive, Setpoints
from .rangers import Ranger, make_ranger
from .raycast import Caster
from .world import World, WorldError, load_world

if TYPE_CHECKING:
    from .simulator import StepOutput

#: The rangers and the models a simulator can have (``Simulator(...)``, SIM_CONFIGURE).
RANGERS = ("laser", "sonar", "ideal")
MODELS = ("ideal", "realistic")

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


class SimCommands:
    """The commands of a :class:`~server.sim.simulator.Simulator`, applied between its cycles.

    A mixin: the state it reads and sets is the simulator's (declared below for the type
    checker), and it calls the simulator's reset and target bookkeeping.
    """

    cycle: float
    model: str
    ranger_kind: str
    _ideal_beams: int
    _caster: Caster
    _ranger: Ranger
    _drive: Drive
    _world: World
    _pose: Pose
    _odo: Pose
    _sp: Setpoints
    _enabled: bool
    _estopped: bool
    _in_contact: bool
    _targets: list[tuple[float, float]]
    _target_index: int
    _targets_done: bool
    _done_reported: bool
    _pending: list[tuple[EventKind, dict[str, object]]]
    _handlers: dict[Cmd, Callable[[object], None]]

    if TYPE_CHECKING:

        @property
        def done(self) -> bool: ...
        def reset(self, seed: int | None = None) -> StepOutput: ...
        def _set_world(self, world: World) -> None: ...
        def _target_data(self) -> dict[str, object]: ...

    def _command_table(self) -> dict[Cmd, Callable[[object], None]]:
        """Each supported command's handler (the argument already checked by :func:`_check_arg`)."""
        return {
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
        if handler is None:  # pragma: no cover - _command_table maps every Cmd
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
