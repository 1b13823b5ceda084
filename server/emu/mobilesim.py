"""The MobileSim-compatible endpoint: the robot server's simulated robot, also on TCP.

MobileSim (and its fork AMRISim) serves each simulated robot on TCP 8101 with exactly the bytes
a Pioneer sends on its serial port; ARIA, Player and ROS p2os connect to it as to a robot. This
puts the same simulated robot that is on zenoh there too, and its laser on a second port as a
SICK LMS200/PLS (ARIA's laser port is 8102)::

    server = RobotServer(session, "r1", SimBackend(sim))
    ep = MobileSimEndpoint.for_server(server, sim, pioneer_port=8101, laser_port=8102)
    ep.start(); server.run(stop); ep.stop()

There is one stepping loop, the robot server's: ``on_step`` (the server's hook) sends each
cycle's SIP and scan; the TCP client's commands go into the server's inbox
(``RobotServer.submit``) as those of a client named ``tcp-<port>``, which takes control with
OPEN like any zenoh client and is refused, like any second client, while another one holds it.
The server's watchdog is the firmware's here (the firmware's own is off), so the robot stops
after ``--watchdog`` seconds without a valid packet and resumes its setpoints on the next.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

from hsoc.protocol import Command
from hsoc.server.sim import Simulator

from .pioneer import PioneerFirmware, StepLike
from .sick import SickLaser
from .transport import CYCLE_WRITE_TIMEOUT_S, TcpEndpoint

log = logging.getLogger(__name__)

#: MobileSim's robot port and ARIA's default laser port (reference section 5).
PIONEER_PORT = 8101
LASER_PORT = 8102


class MobileSimEndpoint:
    """A Pioneer firmware emulator and (optionally) a SICK laser emulator on TCP ports.

    ``submit`` takes the firmware's SI commands (``RobotServer.submit``). The ports are bound at
    construction (an OSError says which is taken); ``start``/``stop`` run the endpoints.
    """

    def __init__(
        self,
        submit: Callable[[Command], None],
        *,
        pioneer_port: int | None = PIONEER_PORT,
        laser_port: int | None = None,
        host: str = "127.0.0.1",
        subclass: str = "p3dx",
        laser_type: str = "LMS",
        name: str = "hsoc",
        cycle: float = 0.1,
        max_vel: float = 0.6,
        max_rvel: float = math.radians(100.0),
        watchdog: float = 2.0,
    ) -> None:
        self.firmware: PioneerFirmware | None = None
        self.robot: TcpEndpoint | None = None
        self.laser: SickLaser | None = None
        self.laser_port: TcpEndpoint | None = None
        self.errors = 0
        try:
            if pioneer_port is not None:
                self.robot = TcpEndpoint(_Late(), pioneer_port, host)
                self.firmware = PioneerFirmware(
                    submit,
                    subclass=subclass,
                    name=name,
                    client=f"tcp-{self.robot.port}",
                    watchdog=0.0,  # the robot server's watchdog stops and resumes the robot
                    watchdog_report=watchdog,
                    max_vel=max_vel,
                    max_rvel=max_rvel,
                    cycle=cycle,
                )
                self.robot.device = self.firmware
            if laser_port is not None:
                self.laser = SickLaser(laser_type)
                self.laser_port = TcpEndpoint(self.laser, laser_port, host)
        except OSError:
            self.stop()
            raise

    @classmethod
    def for_server(cls, server: object, sim: Simulator, **kwargs: object) -> MobileSimEndpoint:
        """An endpoint wired to a ``RobotServer`` over ``sim``: its commands go to
        ``server.submit`` and ``server.on_step`` is set to send each cycle's output."""
        info = sim.info("mobilesim")
        ep = cls(
            server.submit,  # type: ignore[attr-defined]
            cycle=sim.cycle,
            max_vel=info.max_vel,
            max_rvel=info.max_rvel,
            **kwargs,  # type: ignore[arg-type]
        )
        server.on_step = ep.on_step  # type: ignore[attr-defined]
        return ep

    @property
    def endpoints(self) -> list[TcpEndpoint]:
        return [ep for ep in (self.robot, self.laser_port) if ep is not None]

    def describe(self) -> str:
        parts = []
        if self.robot is not None and self.firmware is not None:
            ident = self.firmware.identity
            parts.append(f"Pioneer {ident.subclass} on tcp {self.robot.host}:{self.robot.port}")
        if self.laser_port is not None and self.laser is not None:
            parts.append(
                f"SICK {self.laser.model.name} on tcp {self.laser_port.host}:{self.laser_port.port}"
            )
        return ", ".join(parts)

    def on_step(self, out: StepLike) -> None:
        """The robot server's per-cycle hook (its loop thread): send the SIP and the scan.

        Never raises: a bug here must not stop the robot server's loop."""
        try:
            if self.firmware is not None and self.robot is not None:
                self.robot.send(self.firmware.on_step(out), CYCLE_WRITE_TIMEOUT_S)
            if self.laser is not None and self.laser_port is not None:
                self.laser_port.send(self.laser.on_step(out), CYCLE_WRITE_TIMEOUT_S)
        except Exception:
            self.errors += 1
            if self.errors <= 10:
                log.exception("MobileSim endpoint: sending the cycle's output failed")

    def start(self) -> MobileSimEndpoint:
        for ep in self.endpoints:
            ep.start()
        log.info("MobileSim endpoint: %s", self.describe())
        return self

    def stop(self) -> None:
        for ep in self.endpoints:
            ep.stop()


class _Late:
    """A placeholder device until the firmware (which needs the bound port's number) exists."""

    def connect(self) -> bytes:
        return b""

    def receive(self, data: bytes) -> bytes:
        return b""

    def idle(self) -> bytes:
        return b""

    def disconnect(self) -> None:
        pass
