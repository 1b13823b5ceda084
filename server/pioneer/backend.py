"""A real Pioneer (and optionally a SICK PLS/LMS laser) as a robot-server backend.

The bridge publishes exactly the packets the simulator publishes: SIPs in SI units, range scans
("laser" from the SICK, "sonar" from the SIP's sonar readings averaged over the last few cycles
as the paper does), collision events from the stall/bumper bits (one per contact episode), and
targets given by GOAL commands with captures detected from odometry. Zenoh commands become
Pioneer packets in robot units; a PULSE goes out whenever nothing was sent for ``PULSE_S``. A lost
serial link or a silent laser gives a FAULT event and the robot is told to stop; the links retry
by themselves. ::

    backend = PioneerBackend("socket://localhost:8101", laser_url="socket://localhost:8102")
    RobotServer(session, "pioneer1", backend).run(stop)
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from hsoc.protocol import (
    Cmd,
    Command,
    Event,
    EventKind,
    RangeScan,
    RobotInfo,
    SensorGeometry,
    Sip,
    WorldDescription,
)
from hsoc.protocol.pioneer import (
    Odometry,
    PioneerError,
    command_from_si,
    dhead,
    pulse,
    units_for,
    vel,
)
from hsoc.protocol.pioneer import Sip as PioneerSip
from hsoc.protocol.sick import LMS2XX, PLS, Scan, SensorModel

from .link import LaserLink, LinkFault, PioneerLink

log = logging.getLogger(__name__)

#: ARIA sends PULSE whenever it has sent nothing for 500 ms; we stay well inside that.
PULSE_S = 0.4
#: Sonar readings averaged per sonar: the paper reads each sonar several times and averages.
SONAR_AVERAGE = 3
#: Pioneer 1 sonar range (m): readings at or beyond it mean "no echo".
SONAR_MAX_M = 5.0
#: Capture radius (m) for GOAL targets, as the simulator's default target radius.
CAPTURE_RADIUS_M = 0.3
#: Sonar directions (deg, CCW from forward) by robot family: the Pioneer 1's seven (five front,
#: two sides), and the eight front sonars of a P2/P3 (sonar numbers 0..7).
SONAR_ANGLES_DEG = {
    "p1": (90.0, 30.0, 15.0, 0.0, -15.0, -30.0, -90.0),
    "p2": (90.0, 50.0, 30.0, 10.0, -10.0, -30.0, -50.0, -90.0),
}
LASER_MODELS: dict[str, SensorModel] = {"pls": PLS, "lms200": LMS2XX}
#: Body radius (m) by family, for the robot info.
RADIUS_M = {"p1": 0.25, "p2": 0.26}


def _family(subclass: str) -> str:
    s = subclass.lower()
    return "p1" if s.startswith(("pion", "psos")) else "p2"


@dataclass(slots=True)
class _Frame:
    sip: Sip
    scans: list[RangeScan]
    events: list[Event] = field(default_factory=list)
    done: bool = False


class PioneerBackend:
    """Serve a real Pioneer (``kind = "pioneer"``) over one or two serial links."""

    kind = "pioneer"

    def __init__(
        self,
        port: str,
        baud: int = 9600,
        laser_url: str | None = None,
        laser_type: str = "pls",
        laser_baud: int = 9600,
        cycle: float = 0.1,
        capture_radius: float = CAPTURE_RADIUS_M,
    ) -> None:
        if laser_type not in LASER_MODELS:
            raise ValueError(f"laser type must be one of {', '.join(LASER_MODELS)}")
        self.cycle = cycle
        self.capture_radius = capture_radius
        self._lock = threading.Lock()
        self._pending: list[tuple[EventKind, dict[str, object]]] = []
        self._sip: PioneerSip | None = None
        self._sip_fresh = False
        self._scan: Scan | None = None
        self._units = units_for("p3dx")
        self._odometry = Odometry(self._units)
        self._pose = (0.0, 0.0, 0.0)
        self._sonar_hist: dict[int, deque[float]] = {}
        self._seq = 0
        self._target: tuple[float, float] | None = None
        self.captures = 0
        self.collisions = 0
        self._in_contact = False
        self._last_motion: dict[Cmd, Command] = {}
        self.info_version = 0
        self.robot = PioneerLink(port, baud, self._on_fault, self._on_sip)
        self.laser_model = LASER_MODELS[laser_type]
        self.laser: LaserLink | None = None
        if laser_url:
            self.laser = LaserLink(
                laser_url, laser_baud, self.laser_model, self._on_fault, self._on_scan
            )
        self.robot.start()
        if self.laser is not None:
            self.laser.start()

    # ------------------------------------------------------------ link callbacks (threads)

    def _on_fault(self, f: LinkFault) -> None:
        kind = EventKind.RESUME if f.up else EventKind.FAULT
        with self._lock:
            self._pending.append((kind, {"device": f.device, "message": f.message}))
            if f.device == "robot" and f.up:
                ident = self.robot.identity
                if ident is not None:
                    self._units = units_for(ident.subclass)
                self._odometry = Odometry(self._units)
                self.info_version += 1
        if not f.up:
            self.stop()  # a dead laser: the robot must not drive blind

    def _on_sip(self, sip: PioneerSip) -> None:
        with self._lock:
            self._sip = sip
            self._sip_fresh = True
            self._pose = self._odometry.update(sip)
            for num, raw in sip.sonars:
                r = min(self._units.range_m(raw), SONAR_MAX_M)
                self._sonar_hist.setdefault(num, deque(maxlen=SONAR_AVERAGE)).append(r)

    def _on_scan(self, scan: Scan) -> None:
        with self._lock:
            self._scan = scan

    # ------------------------------------------------------------ Backend

    def _sonar_angles(self) -> tuple[float, ...]:
        ident = self.robot.identity
        return SONAR_ANGLES_DEG[_family(ident.subclass if ident else "pion1m")]

    def info(self, name: str, clock: str) -> RobotInfo:
        ident = self.robot.identity
        subclass = ident.subclass if ident else "unknown"
        sensors = []
        if self.laser is not None:
            angles = tuple(float(a) for a in np.radians(np.linspace(-90.0, 90.0, 361)))
            sensors.append(SensorGeometry("laser", angles, self.laser_model.max_range_m))
        sensors.append(
            SensorGeometry(
                "sonar",
                tuple(sorted(math.radians(a) for a in self._sonar_angles())),
                SONAR_MAX_M,
                cone=math.radians(25.0),
            )
        )
        return RobotInfo(
            name=name,
            kind="pioneer",
            robot_class=ident.robot_class if ident else "Pioneer",
            subclass=subclass,
            cycle=self.cycle,
            radius=RADIUS_M[_family(subclass)],
            max_vel=0.6,
            max_rvel=math.radians(100.0),
            sensors=tuple(sensors),
            clock=clock,
            model="real",
            world=None,
        )

    def world(self) -> WorldDescription | None:
        return None

    def _send(self, data: bytes) -> None:
        self.robot.write(data)

    def apply(self, cmd: Command) -> None:
        c = cmd.cmd
        if c in (Cmd.OPEN, Cmd.CLOSE, Cmd.PULSE):
            self._send(pulse().encode())  # session-level on zenoh; the serial session stays open
            return
        if c == Cmd.GOAL:
            assert isinstance(cmd.arg, tuple)
            with self._lock:
                self._target = (float(cmd.arg[0]), float(cmd.arg[1]))
                self._pending.append((EventKind.TARGET, {"target": list(self._target)}))
            return
        if not self.robot.connected:
            raise ValueError(f"{c.name}: the robot link is down (see the fault events)")
        try:
            packet = command_from_si(c, cmd.arg, self._units)
        except PioneerError as e:
            raise ValueError(str(e)) from None
        if c in (Cmd.VEL, Cmd.RVEL, Cmd.ROTATE):
            self._last_motion[c] = cmd
        elif c in (Cmd.STOP, Cmd.E_STOP):
            self._last_motion.clear()
        if c == Cmd.SETO:
            with self._lock:
                self._odometry.reset()
        self._send(packet.encode())

    def _sonar_scan(self, seq: int, t: float) -> RangeScan | None:
        if not self._sonar_hist:
            return None
        angles_deg = self._sonar_angles()
        # sonar number n looks along angles_deg[n]; publish sorted by angle as the simulator does
        pairs = []
        for n, a in enumerate(angles_deg):
            hist = self._sonar_hist.get(n)
            r = float(np.mean(hist)) if hist else SONAR_MAX_M
            pairs.append((math.radians(a), r))
        pairs.sort()
        return RangeScan(
            seq=seq,
            t=t,
            device="sonar",
            ranges=np.array([r for _, r in pairs], dtype=np.float32),
            angles=np.array([a for a, _ in pairs], dtype=np.float32),
            max_range=SONAR_MAX_M,
        )

    def _laser_scan(self, seq: int, t: float) -> RangeScan | None:
        scan = self._scan
        if scan is None or self.laser is None:
            return None
        ranges = scan.ranges_m(self.laser_model.scan_format)
        max_r = self.laser_model.max_range_m
        ranges = np.where((ranges <= 0) | (ranges > max_r), max_r, ranges)
        return RangeScan(
            seq=seq,
            t=t,
            device="laser",
            ranges=ranges.astype(np.float32),
            angles=scan.angles_rad().astype(np.float32),
            max_range=max_r,
        )

    def _frame(self, advance: bool) -> _Frame:
        with self._lock:
            if advance:
                self._seq += 1
            seq, t = self._seq, self._seq * self.cycle
            sip = self._sip
            x, y, th = self._pose
            events_raw, self._pending = self._pending, []
            si = sip.to_si(self._units) if sip is not None else None
            stall = bool(
                si and (si.left_stall or si.right_stall or si.front_bumpers or si.rear_bumpers)
            )
            if advance and sip is not None:
                if stall and not self._in_contact:
                    self.collisions += 1
                    events_raw.append(
                        (EventKind.COLLISION, {"pose": [x, y, th], "n": self.collisions})
                    )
                self._in_contact = stall
                tgt = self._target
                if tgt is not None and math.hypot(tgt[0] - x, tgt[1] - y) <= self.capture_radius:
                    self.captures += 1
                    self._target = None
                    events_raw.append(
                        (EventKind.CAPTURE, {"target": list(tgt), "pose": [x, y, th]})
                    )
                    events_raw.append((EventKind.DONE, {"reason": "targets"}))
            scans = [s for s in (self._laser_scan(seq, t), self._sonar_scan(seq, t)) if s]
            out = Sip(
                seq=seq,
                t=t,
                x=x,
                y=y,
                th=th,
                v=si.v if si else 0.0,
                w=si.w if si else 0.0,
                stall=stall,
                bumpers=(si.front_bumpers | si.rear_bumpers << 8) if si else 0,
                motors=si.motors_enabled if si else False,
                battery=si.battery if si else 0.0,
                target=self._target,
                captures=self.captures,
                collisions=self.collisions,
            )
        events = [Event(seq=seq, t=t, kind=k, data=d) for k, d in events_raw]
        return _Frame(out, scans, events)

    def step(self) -> _Frame:
        if time.monotonic() - self.robot.last_tx > PULSE_S:
            self._send(pulse().encode())
        return self._frame(advance=True)

    def observe(self) -> _Frame:
        return self._frame(advance=False)

    def stop(self) -> None:
        self._send(vel(0).encode())
        self._send(dhead(0).encode())

    def resume(self) -> None:
        for c in list(self._last_motion.values()):
            try:
                self.apply(c)
            except ValueError:
                pass

    def close(self) -> None:
        self.stop()
        self.robot.shutdown()
        if self.laser is not None:
            self.laser.shutdown()
