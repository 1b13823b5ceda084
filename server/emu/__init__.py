"""Firmware emulators: the simulated robot as a Pioneer and a SICK laser speak on their wires.

The simulator knows nothing of Pioneer packets or SICK telegrams; these emulators stand where
the robot's firmware and the laser's electronics would, so any client written for the real
hardware (ARIA, Player/ROS p2os, the ``server/pioneer`` bridge) can drive the simulated robot::

    rig = SimRig(Simulator(load_world("table1"), ranger="laser"))
    robot = PioneerFirmware(rig.submit, subclass="p3dx")
    laser = SickLaser("LMS")
    rig.attach(robot, TcpEndpoint(robot, port=8101))
    rig.attach(laser, TcpEndpoint(laser, port=8102))
    rig.start(); ...; rig.stop()

``hsoc server sim --pioneer-tcp 8101 --laser-tcp 8102`` does the same next to zenoh, with the
robot server's loop as the one stepping loop (:class:`MobileSimEndpoint`). See docs/MOBILESIM.md.
"""

from .mobilesim import MobileSimEndpoint
from .pioneer import FirmwareStats, PioneerFirmware
from .rig import SimRig
from .sick import LaserStats, SickLaser
from .transport import (
    Device,
    Endpoint,
    FdEndpoint,
    Pty,
    SocketEndpoint,
    TcpEndpoint,
    open_pty,
    serve_fd,
    serve_socket,
    serve_tcp,
)

__all__ = [
    "Device",
    "Endpoint",
    "FdEndpoint",
    "FirmwareStats",
    "LaserStats",
    "MobileSimEndpoint",
    "PioneerFirmware",
    "Pty",
    "SickLaser",
    "SimRig",
    "SocketEndpoint",
    "TcpEndpoint",
    "open_pty",
    "serve_fd",
    "serve_socket",
    "serve_tcp",
]
