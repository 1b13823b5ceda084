"""The bridge over real serial devices: pseudo-terminal pairs carry its traffic.

A Pioneer 1 firmware emulator and a SICK PLS emulator serve the master ends of two ptys; the
bridge, a separate ``hsoc server pioneer`` process, opens the slave ends (``/dev/pts/N``) through
pyserial -- 9600 8N1 for the robot, 9600 8E1 for the PLS, as on hardware. The device paths are
symlinks, as ``/dev/serial/by-id/...`` names are, so a "replugged" device can come back under
the same name.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from zenoh_helpers import endpoint, free_port, session_to, start, stop, wait_until

from hsoc.client.robot import RobotClient
from hsoc.protocol import Cmd, Event, EventKind, RangeScan, Sip, decode, keys
from hsoc.server.emu.pioneer import PioneerFirmware
from hsoc.server.emu.rig import SimRig
from hsoc.server.emu.sick import SickLaser
from hsoc.server.emu.transport import FdEndpoint, Pty, open_pty
from hsoc.server.sim import Simulator, load_world


class Bench:
    """The emulated robot and laser on ptys, and their by-id style symlinks."""

    def __init__(self, tmp: Path) -> None:
        self.rig = SimRig(Simulator(load_world("open"), ranger="laser"), speedup=1.0)
        self.robot_link = tmp / "pioneer"
        self.laser_link = tmp / "pls"
        self.robot = PioneerFirmware(self.rig.submit, subclass="pion1m")
        self.robot_pty = open_pty()
        self.robot_ep = FdEndpoint(self.robot, self.robot_pty.master)
        self.rig.attach(self.robot, self.robot_ep)
        os.symlink(self.robot_pty.path, self.robot_link)
        self.laser_pty: Pty | None = None
        self.laser_ep: FdEndpoint | None = None
        self.plug_laser()
        self.rig.start()

    def plug_laser(self) -> None:
        laser = SickLaser("PLS")
        self.laser_pty = open_pty()
        self.laser_ep = FdEndpoint(laser, self.laser_pty.master)
        if self.laser_link.is_symlink():
            self.laser_link.unlink()
        os.symlink(self.laser_pty.path, self.laser_link)
        self.rig.attach(laser, self.laser_ep)

    def unplug_laser(self) -> None:
        assert self.laser_ep is not None and self.laser_pty is not None
        self.laser_ep.stop()
        self.laser_pty.close()
        self.laser_link.unlink()

    def close(self) -> None:
        self.rig.stop()
        self.robot_pty.close()
        if self.laser_pty is not None:
            self.laser_pty.close()


@pytest.fixture
def bench(tmp_path: Path) -> Iterator[Bench]:
    b = Bench(tmp_path)
    yield b
    b.close()


def test_bridge_over_ptys_drives_the_robot_and_survives_an_unplugged_laser(bench: Bench) -> None:
    zport = free_port()
    bridge = start(
        "server",
        "pioneer",
        "--robot",
        "pty1",
        "--port",
        str(bench.robot_link),
        "--laser",
        str(bench.laser_link),
        "--laser-type",
        "pls",
        "--listen",
        endpoint(zport),
    )
    try:
        with session_to(zport) as s:
            sips: list[Sip] = []
            scans: list[RangeScan] = []
            events: list[Event] = []
            subs = [
                s.declare_subscriber(
                    keys.sip("pty1"), lambda x: sips.append(decode(x.payload.to_bytes(), Sip))
                ),
                s.declare_subscriber(
                    keys.ranges("pty1", "laser"),
                    lambda x: scans.append(decode(x.payload.to_bytes(), RangeScan)),
                ),
                s.declare_subscriber(
                    keys.event("pty1"), lambda x: events.append(decode(x.payload.to_bytes(), Event))
                ),
            ]
            rc = RobotClient(s, "pty1", name="ptytest")
            info = rc.wait_info(timeout=20)
            assert info.kind == "pioneer"
            assert wait_until(lambda: rc.info is not None and bool(sips) and sips[-1].motors, 20)
            assert wait_until(lambda: len(scans) > 3, 20), "no laser scans through the PLS pty"
            assert scans[-1].ranges.size == 361
            # the identity learnt over the handshake reaches the info queryable
            assert wait_until(lambda: rc.wait_info(timeout=2).subclass == "pion1m", 5)

            rc.take_control()
            x0 = sips[-1].x
            rc.send(Cmd.VEL, 0.2)
            assert wait_until(lambda: sips[-1].x - x0 > 0.1 and sips[-1].v > 0.1, 10)

            # unplug the laser mid-run: a clear fault, and the robot is told to stop
            bench.unplug_laser()
            assert wait_until(
                lambda: any(
                    e.kind == EventKind.FAULT and e.data.get("device") == "laser" for e in events
                ),
                6,
            ), [e.kind for e in events]
            fault = next(e for e in events if e.kind == EventKind.FAULT)
            assert "laser" in str(fault.data["message"])
            assert wait_until(lambda: abs(sips[-1].v) < 0.01, 5), "robot not stopped"

            # plug it back: the bridge reopens it and the scans resume
            n = len(scans)
            bench.plug_laser()
            assert wait_until(
                lambda: any(
                    e.kind == EventKind.RESUME and e.data.get("device") == "laser" for e in events
                ),
                10,
            )
            assert wait_until(lambda: len(scans) > n + 3, 10)
            rc.close()
            for sub in subs:
                sub.undeclare()
    finally:
        stop(bridge)
    # CLOSE on exit reached the robot: its session ended
    time.sleep(0.5)
    assert wait_until(lambda: not bench.robot.is_open, 3)
