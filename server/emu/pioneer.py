"""The Pioneer firmware emulator: the server side of the Pioneer protocol over the simulator.

A state machine over bytes, as P2OS/ARCOS (or PSOS on a Pioneer 1) is over its serial port:
client bytes go in, replies and one SIP per cycle come out, and what the client asks of the
motors goes to the simulator as SI commands (``protocol.Command``)::

    fw = PioneerFirmware(commands.append, subclass="p3dx")   # the sink gets SI commands
    port.write(fw.receive(data))       # SYNC echoes, the SYNC2 identity, CONFIGpac
    out = sim.step(commands)           # the caller steps the simulator...
    port.write(fw.on_step(out))        # ...and sends the SIP of that cycle (after OPEN)

What it does, in the reference's terms (``PIONEER-SICK-PROTOCOL.md``):

1. handshake (2.1): SYNC0/1/2 echoed, SYNC2 answered with name/class/subclass; until then ids
   0/1/2 are sync steps, afterwards PULSE/OPEN/CLOSE (:class:`protocol.pioneer.ServerHandshake`);
2. OPEN starts one standard SIP per cycle (4.1) in the robot's units (4.2): the odometric pose
   in the firmware's own frame (0, 0, 0 at OPEN, moved by SETO), wheel speeds, battery, stall
   bits from the simulator's stall flag, sonar readings (below);
3. commands (3) become SI commands through the unit table; CONFIG is answered with a CONFIGpac;
   SETO, SONAR and POLLING are handled here (a simulator reset sets the odometry to 0, 0, 0);
   MOVE and other motion the simulator lacks are ignored and counted;
4. the watchdog (2.2): no valid packet for ``watchdog`` seconds stops the robot; the next valid
   packet resumes the last velocity and heading setpoints.

Sonar readings come from whatever ranger the simulator has: each sonar reports the nearest
reading of the simulator's scan within its cone (the simulated sonars when ``ranger="sonar"``,
else the laser or ideal beams), clipped at the sonar range; a sonar no beam looks along is not
reported. Malformed input is counted by the stream parser and skipped; nothing raises.

The tables of what comes in are in ``server/emu/pioneer_in.py``; what goes out, built from the
simulator's state (sonar readings, MobileSim's laser packets, CONFIGpac), in
``server/emu/pioneer_out.py``.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

from hsoc.protocol import Cmd, Command, RangeScan, Sip
from hsoc.protocol.pioneer import Command as PCommand
from hsoc.protocol.pioneer import (
    ConfigPacket,
    Direction,
    PioneerCmd,
    PioneerError,
    PioneerStream,
    RobotIdentity,
    ServerHandshake,
    command_to_si,
    units_for,
    validate_command,
)
from hsoc.protocol.pioneer import Sip as PSip
from hsoc.server.sim.geometry import Pose, compose, inverse, wrap

from .pioneer_in import DIRECT, SIM_LRF_ENABLE, SIM_LRF_OTHER, lenient_int, pose_si
from .pioneer_out import (
    DEFAULT_WATCHDOG_S,
    SONAR_ANGLES_DEG,
    config_packet,
    sim_laser_packets,
    sonar_readings,
)

log = logging.getLogger(__name__)

#: P2OS ignores command packets whose byte count exceeds 200 (reference 1).
MAX_COMMAND_COUNT = 200
#: FLAGS bit 1: the first sonar array is on.
FLAG_SONAR = 0x0002


class StepLike(Protocol):
    """One simulator cycle as the emulators read it (``server.sim.StepOutput`` fits)."""

    @property
    def sip(self) -> Sip: ...

    @property
    def scans(self) -> Sequence[RangeScan]: ...


def family(subclass: str) -> str:
    """The sonar/SIP family of a subclass: p1 (PSOS: pion*, psos*) or p2 (P2OS/AROS/ARCOS)."""
    return "p1" if subclass.strip().lower().startswith(("pion", "psos")) else "p2"


@dataclass(slots=True)
class FirmwareStats:
    """What happened on the wire, for logs and tests."""

    packets: int = 0  # valid packets (good frame and checksum)
    sessions: int = 0  # OPENs
    syncs: int = 0  # sync steps answered
    sips: int = 0
    configs: int = 0  # CONFIGpacs sent
    forwarded: int = 0  # SI commands handed to the simulator
    ignored: int = 0  # valid, but nothing to do (unsupported, before OPEN, ...)
    bad_args: int = 0  # valid frame, argument does not decode
    watchdog_trips: int = 0
    resumes: int = 0
    by_cmd: dict[str, int] = field(default_factory=dict)


class PioneerFirmware:
    """The robot side of a Pioneer link over a simulator (see the module docstring).

    ``sink`` receives the SI commands for the simulator, tagged with ``client``; ``subclass``
    picks the unit table and the SYNC2 identity (``"p3dx"``, ``"p2dx"``, ``"pion1m"``, ...);
    ``watchdog`` seconds of silence stop the robot (0 disables it -- the zenoh server then runs
    its own); ``clock`` is the watchdog's time source. ``motors_at_open``: whether the motors
    are on after OPEN (default: off for P2/P3, as P2OS and ARCOS start; on for a Pioneer 1,
    which has no ENABLE command). ``extended_sip`` adds the ARCOS tail (ROTVEL, ...; default on
    for P2/P3, off for a Pioneer 1, whose PSOS SIP ends after DIGOUT). ``max_vel``/``max_rvel``
    (m/s, rad/s), ``cycle`` (s) and ``watchdog_report`` (s; default ``watchdog``, or 2 s when
    it is 0) are reported in CONFIGpac. Thread-safe: the transport's reader and the stepping
    loop may call it from different threads.
    """

    def __init__(
        self,
        sink: Callable[[Command], None],
        *,
        subclass: str = "p3dx",
        name: str = "hsoc",
        robot_class: str = "Pioneer",
        client: str = "pioneer",
        watchdog: float = DEFAULT_WATCHDOG_S,
        clock: Callable[[], float] = time.monotonic,
        motors_at_open: bool | None = None,
        extended_sip: bool | None = None,
        max_vel: float = 0.6,
        max_rvel: float = math.radians(100.0),
        cycle: float = 0.1,
        watchdog_report: float | None = None,
    ) -> None:
        self.sink = sink
        self.identity = RobotIdentity(name, robot_class, subclass)
        self.units = units_for(subclass)
        self.family = family(subclass)
        self.client = client
        self.watchdog = float(watchdog)
        self.clock = clock
        p1 = self.family == "p1"
        self.motors_at_open = p1 if motors_at_open is None else motors_at_open
        self.extended_sip = (not p1) if extended_sip is None else extended_sip
        self.max_vel = max_vel
        self.max_rvel = max_rvel
        self.cycle = cycle
        self.sonar_angles = SONAR_ANGLES_DEG[self.family]
        self.watchdog_report = self.watchdog if watchdog_report is None else watchdog_report
        self.stats = FirmwareStats()
        self._lock = threading.RLock()
        self._hs = ServerHandshake(self.identity)  # validates the identity strings now
        self._odo: Pose | None = None  # the simulator's odometric pose at the last cycle
        self._last_seq = -1  # the simulator's cycle number then (it restarts at a reset)
        self._reset_session()

    # ------------------------------------------------------------ session state

    def _reset_session(self) -> None:
        self._stream = PioneerStream(Direction.FROM_CLIENT, max_count=MAX_COMMAND_COUNT)
        self._hs.reset()
        self.is_open = False
        #: The firmware's odometry origin, a pose in the simulator's odometric frame.
        self._origin: Pose | None = None
        self._origin_target: Pose | None = (0.0, 0.0, 0.0)  # pose to rebase to at next state
        self._last_valid = self.clock()
        self._tripped = False
        self._sp_vel: float | None = None  # SI setpoints to resume after the watchdog
        self._sp_rot: Command | None = None  # RVEL/ROTATE, or HEAD in the simulator's frame
        self._sonar_on = True
        self._polled: frozenset[int] = frozenset(range(len(SONAR_ANGLES_DEG[self.family])))
        self._sim_laser = 0  # SIM_LRF_ENABLE: 0 off, 1 0x60 packets, 2 extended 0x61
        self._trans_max = round(self.max_vel * 1000)
        self._rot_max = round(math.degrees(self.max_rvel))
        self._accel = [300, 300, 100, 100]  # trans accel, decel (mm/s2); rot (deg/s2)

    @property
    def synced(self) -> bool:
        """The SYNC2 reply went out (ids 0/1/2 now mean PULSE/OPEN/CLOSE)."""
        return self._hs.synced

    def stream_stats(self) -> dict[str, int]:
        """The parser's counters: checksum errors, garbage bytes, ..."""
        with self._lock:
            return self._stream.stats()

    def connect(self) -> bytes:
        """A client arrived on the line (a TCP connection): start a fresh session."""
        with self._lock:
            self._end_session()
            return b""

    def disconnect(self) -> None:
        """The client is gone without CLOSE: stop the robot and release it."""
        with self._lock:
            self._end_session()

    def _end_session(self) -> None:
        if self.is_open:
            self._send(Command(Cmd.STOP))
            self._send(Command(Cmd.CLOSE))
        self._reset_session()

    # ------------------------------------------------------------ bytes in

    def receive(self, data: bytes) -> bytes:
        """Client bytes in; the immediate replies (SYNC echoes, identity, CONFIGpac) out."""
        with self._lock:
            return self._handle(self._stream.feed(data))

    def idle(self) -> bytes:
        """The line went quiet: give up on a half packet, recover what follows it."""
        with self._lock:
            if not self._stream.pending:
                return b""
            return self._handle(self._stream.flush())

    def _handle(self, items: Sequence[object]) -> bytes:
        out = bytearray()
        for item in items:
            if isinstance(item, PCommand):
                try:
                    out += self._on_command(item)
                except Exception:  # a bug here must not kill the line
                    log.exception("pioneer emulator: error handling %s", item.name)
        return bytes(out)

    def _on_command(self, cmd: PCommand) -> bytes:
        self.stats.packets += 1
        if not self._hs.synced:
            reply = self._hs.on_command(cmd)
            if reply is None:
                self.stats.ignored += 1  # a command before the handshake: the robot is deaf
                return b""
            self.stats.syncs += 1
            if self._hs.synced:
                log.info("pioneer emulator: synced as %s", self.identity)
            return reply
        n = cmd.number
        self.stats.by_cmd[cmd.name] = self.stats.by_cmd.get(cmd.name, 0) + 1
        if self.is_open:
            self._last_valid = self.clock()
            if self._tripped:
                self._resume()
        if n == PioneerCmd.OPEN:
            self._open()
            return b""
        if n == PioneerCmd.CLOSE:
            log.info("pioneer emulator: CLOSE, session ends")
            self._end_session()
            return b""
        if n == PioneerCmd.CONFIG:
            self.stats.configs += 1
            return self._config().encode()
        if not self.is_open:
            self.stats.ignored += 1  # servers not started: only OPEN/CLOSE/CONFIG count
            return b""
        try:
            self._command(cmd)
        except PioneerError as e:
            self.stats.bad_args += 1
            log.debug("pioneer emulator: %s", e)
        return b""

    def _open(self) -> None:
        if self.is_open:  # again: ask for control again (the server may have refused it)
            self._send(Command(Cmd.OPEN))
            return
        self.is_open = True
        self.stats.sessions += 1
        self._last_valid = self.clock()
        self._rebase((0.0, 0.0, 0.0))
        self._send(Command(Cmd.OPEN))
        if not self.motors_at_open:
            self._send(Command(Cmd.ENABLE, 0))
        log.info("pioneer emulator: OPEN, SIPs start (session %d)", self.stats.sessions)

    def _command(self, cmd: PCommand) -> None:
        """One command after OPEN (PioneerError for a bad argument)."""
        n = cmd.number
        if n == SIM_LRF_ENABLE:
            self._sim_laser = max(0, min(2, lenient_int(cmd)))
            return
        if n in SIM_LRF_OTHER:
            self.stats.ignored += 1
            return
        try:
            pc = PioneerCmd(n)
        except ValueError:
            self.stats.ignored += 1
            return
        validate_command(cmd)
        if pc == PioneerCmd.PULSE:
            self._send(Command(Cmd.PULSE))
        elif pc in DIRECT:
            self._motion(Command(DIRECT[pc], command_to_si(cmd, self.units)))
            self._note_limits(pc, cmd.int_arg())
        elif pc == PioneerCmd.HEAD:
            origin_th = self._origin[2] if self._origin else 0.0
            th = wrap(math.radians(cmd.int_arg()) + origin_th)
            self._motion(Command(Cmd.HEAD, th))
        elif pc == PioneerCmd.VEL2:
            left, right = cmd.high_low()
            lmm, rmm = left * self.units.vel2_divisor, right * self.units.vel2_divisor
            self._motion(Command(Cmd.VEL, (lmm + rmm) / 2000.0))
            self._motion(Command(Cmd.RVEL, (rmm - lmm) / 2.0 * self.units.diff_conv))
        elif pc == PioneerCmd.ENABLE:
            self._send(Command(Cmd.ENABLE, 1 if cmd.int_arg() else 0))
        elif pc in (PioneerCmd.STOP, PioneerCmd.E_STOP):
            self._sp_vel, self._sp_rot = None, None
            self._send(Command(Cmd.STOP if pc == PioneerCmd.STOP else Cmd.E_STOP))
        elif pc == PioneerCmd.SETO:
            p = cmd.pose()
            self._rebase((0.0, 0.0, 0.0) if p is None else pose_si(p))
        elif pc == PioneerCmd.SONAR:
            self._sonar_on = bool(cmd.int_arg())
        elif pc == PioneerCmd.POLLING:
            self._polled = frozenset(s - 1 for s in cmd.str_arg() if s >= 1)
        elif pc == PioneerCmd.SIM_SET_POSE:
            p = cmd.pose()
            assert p is not None
            self._send(Command(Cmd.SIM_SET_POSE, pose_si(p)))
            self._sp_vel, self._sp_rot = None, None
        elif pc == PioneerCmd.SIM_RESET:
            self._send(Command(Cmd.SIM_RESET))  # odometry 0 once it shows (on_step)
            self._sp_vel, self._sp_rot = None, None
        else:
            self.stats.ignored += 1

    def _note_limits(self, pc: PioneerCmd, value: int) -> None:
        """Keep SETV/SETRV/SETA/SETRA for CONFIGpac's "current" fields."""
        if pc == PioneerCmd.SETV:
            self._trans_max = value
        elif pc == PioneerCmd.SETRV:
            self._rot_max = value
        elif pc in (PioneerCmd.SETA, PioneerCmd.SETRA) and value:
            k = (0 if pc == PioneerCmd.SETA else 2) + (1 if value < 0 else 0)
            self._accel[k] = min(abs(value), 0xFFFF)

    def _motion(self, c: Command) -> None:
        """Send a motion command and remember it as the setpoint the watchdog resumes."""
        if c.cmd == Cmd.VEL:
            self._sp_vel = float(c.arg)  # type: ignore[arg-type]
        elif c.cmd in (Cmd.RVEL, Cmd.ROTATE, Cmd.HEAD):
            self._sp_rot = c
        elif c.cmd in (Cmd.DHEAD, Cmd.DCHEAD) and self._odo is not None:
            delta = float(c.arg)  # type: ignore[arg-type]
            base = self._odo[2]
            if c.cmd == Cmd.DCHEAD and self._sp_rot is not None and self._sp_rot.cmd == Cmd.HEAD:
                base = float(self._sp_rot.arg)  # type: ignore[arg-type]
            self._sp_rot = Command(Cmd.HEAD, wrap(base + delta), self.client)
        self._send(c)

    def _send(self, c: Command) -> None:
        c.client = self.client
        self.stats.forwarded += 1
        self.sink(c)

    def _rebase(self, target: Pose) -> None:
        """Make the firmware's odometry read ``target`` now (or at the next cycle)."""
        if self._odo is None:
            self._origin, self._origin_target = None, target
        else:
            self._origin = compose(self._odo, inverse(target))
            self._origin_target = None

    # ------------------------------------------------------------ the watchdog

    def _check_watchdog(self) -> None:
        if not self.is_open or self._tripped or self.watchdog <= 0:
            return
        if self.clock() - self._last_valid > self.watchdog:
            self._tripped = True
            self.stats.watchdog_trips += 1
            log.warning("pioneer emulator: watchdog, no packet for %.1f s: stop", self.watchdog)
            self.stats.forwarded += 1
            self.sink(Command(Cmd.STOP, client=self.client))

    def _resume(self) -> None:
        self._tripped = False
        self.stats.resumes += 1
        if self._sp_vel is not None:
            self._send(Command(Cmd.VEL, self._sp_vel))
        if self._sp_rot is not None:
            self._send(Command(self._sp_rot.cmd, self._sp_rot.arg))

    # ------------------------------------------------------------ one cycle out

    def on_step(self, out: StepLike) -> bytes:
        """A simulator cycle happened: the SIP (and MobileSim laser packets) to send, if open."""
        with self._lock:
            s = out.sip
            self._odo = (s.x, s.y, s.th)
            if s.seq < self._last_seq:
                # The simulator was reset (by anyone): its odometry jumped to the start pose.
                # The firmware's reads 0, 0, 0 there, as AMRISim's after SIM_RESET.
                self._origin_target = (0.0, 0.0, 0.0)
            self._last_seq = s.seq
            if self._origin_target is not None:
                self._rebase(self._origin_target)
            self._check_watchdog()
            if not self.is_open:
                return b""
            self.stats.sips += 1
            frame = self.sip(out).encode()
            if self._sim_laser:
                frame += self._sim_laser_packets(out)
            return frame

    def pose(self) -> Pose:
        """The firmware's odometric pose (m, m, rad) at the last cycle."""
        with self._lock:
            if self._odo is None:
                return (0.0, 0.0, 0.0)
            origin = self._origin or (0.0, 0.0, 0.0)
            return compose(inverse(origin), self._odo)

    def sip(self, out: StepLike) -> PSip:
        """The standard SIP for one cycle, in robot units."""
        with self._lock:
            s = out.sip
            x, y, th = self.pose()
            control = th
            if self._sp_rot is not None and self._sp_rot.cmd == Cmd.HEAD and self._origin:
                control = wrap(float(self._sp_rot.arg) - self._origin[2])  # type: ignore[arg-type]
            sonar = self._sonar(out.scans) if self._sonar_on else {}
            psip = PSip.from_si(
                self.units,
                x=x,
                y=y,
                th=th,
                v=s.v,
                w=s.w,
                battery=s.battery,
                sonar=sonar,
                motors_enabled=s.motors,
                left_stall=s.stall,
                right_stall=s.stall,
                front_bumpers=s.bumpers & 0x7F,
                rear_bumpers=(s.bumpers >> 8) & 0x7F,
                control=control,
                extended=self.extended_sip,
            )
            if self._sonar_on:
                psip = replace(psip, flags=psip.flags | FLAG_SONAR)
            return psip

    def _sonar(self, scans: Sequence[RangeScan]) -> dict[int, float]:
        """Sonar number -> metres from the best scan the simulator has (module docstring)."""
        return sonar_readings(scans, self.sonar_angles, self._polled)

    def _sim_laser_packets(self, out: StepLike) -> bytes:
        """MobileSim's 0x60/0x61 laser packets (after SIM_LRF_ENABLE), in chunks under 200 B."""
        scan = next((sc for sc in out.scans if sc.device == "laser"), None)
        if scan is None:
            return b""
        return sim_laser_packets(scan, self.pose(), extended=self._sim_laser == 2)

    def _config(self) -> ConfigPacket:
        """CONFIGpac (ARIA's field order) with this robot's settings."""
        return config_packet(
            self.identity,
            max_vel=self.max_vel,
            max_rvel=self.max_rvel,
            cycle=self.cycle,
            watchdog_report=self.watchdog_report,
            trans_max=self._trans_max,
            rot_max=self._rot_max,
            accel=self._accel,
        )
