"""What the Pioneer firmware emulator builds from the simulator's state for the client.

The sonar readings of a SIP, taken from whatever ranger the simulator has
(:func:`sonar_readings`: each sonar reports the nearest reading within its cone, clipped at the
sonar range), MobileSim's simulated-laser packets (:func:`sim_laser_packets`) and the CONFIGpac
(:func:`config_packet`). Pure functions of their arguments; ``server/emu/pioneer.py`` holds
the firmware's state and calls them.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence

import numpy as np

from hsoc.protocol import RangeScan
from hsoc.protocol.pioneer import ConfigPacket, RobotIdentity, SimLaserPacket
from hsoc.server.sim.geometry import Pose

#: Sonar directions (deg, CCW from forward) by sonar number: a Pioneer 1's seven (two sides,
#: five front) and the eight front sonars of a P2/P3 (the rear ring sees nothing in a 2D
#: simulator whose rangers look forward). The same tables as the bridge's.
SONAR_ANGLES_DEG: dict[str, tuple[float, ...]] = {
    "p1": (90.0, 30.0, 15.0, 0.0, -15.0, -30.0, -90.0),
    "p2": (90.0, 50.0, 30.0, 10.0, -10.0, -30.0, -50.0, -90.0),
}
#: Main lobe of a Polaroid transducer: a sonar reports the nearest beam within half of it.
SONAR_CONE_DEG = 25.0
#: Polaroid range (m): nearer readings are clipped here, as the sonar reports no echo.
SONAR_MAX_M = 5.0
#: Preference when the simulator publishes more than one scan.
_SONAR_SOURCES = ("sonar", "laser", "ideal")
#: AMRISim's watchdog default (s): reported in CONFIGpac in ms.
DEFAULT_WATCHDOG_S = 2.0
#: Readings per simulated-laser packet (0x60): 11 header bytes + 2 per reading stay under 200.
SIM_LASER_CHUNK = 90


def sonar_readings(
    scans: Sequence[RangeScan], angles_deg: Sequence[float], polled: Collection[int]
) -> dict[int, float]:
    """Sonar number -> metres from the best scan the simulator has (the module docstring), for
    the sonars at ``angles_deg`` (deg, CCW from forward) whose numbers are ``polled``."""
    by_device = {sc.device: sc for sc in scans}
    scan = next((by_device[d] for d in _SONAR_SOURCES if d in by_device), None)
    if scan is None and scans:
        scan = scans[0]
    if scan is None or len(scan.ranges) == 0:
        return {}
    angles = np.asarray(scan.angles, dtype=np.float64)
    ranges = np.asarray(scan.ranges, dtype=np.float64)
    half = math.radians(SONAR_CONE_DEG) / 2.0
    out: dict[int, float] = {}
    for num, deg in enumerate(angles_deg):
        if num not in polled:
            continue
        near = np.abs(angles - math.radians(deg)) <= half + 1e-9
        if near.any():
            out[num] = float(min(ranges[near].min(), SONAR_MAX_M))
    return out


def sim_laser_packets(scan: RangeScan, pose: Pose, extended: bool) -> bytes:
    """MobileSim's 0x60 laser packets (0x61 with ``extended``: zero reflectances) of ``scan``
    seen from the firmware's odometric ``pose``, in chunks under 200 B."""
    x, y, th = pose
    mm = np.clip(np.rint(np.asarray(scan.ranges, dtype=np.float64) * 1000.0), 0, 0xFFFF)
    vals = [int(v) for v in mm]
    head = (
        _clip16(round(x * 1000.0)),
        _clip16(round(y * 1000.0)),
        _clip16(round(math.degrees(th))),
    )
    frames = bytearray()
    for first in range(0, len(vals), SIM_LASER_CHUNK):
        chunk = tuple(vals[first : first + SIM_LASER_CHUNK])
        ext = (0,) * len(chunk) if extended else None
        pkt = SimLaserPacket(*head, total=len(vals), first=first, ranges=chunk, reflectance=ext)
        frames += pkt.encode()
    return bytes(frames)


def config_packet(
    identity: RobotIdentity,
    *,
    max_vel: float,
    max_rvel: float,
    cycle: float,
    watchdog_report: float,
    trans_max: int,
    rot_max: int,
    accel: Sequence[int],
) -> ConfigPacket:
    """CONFIGpac (ARIA's field order) with a robot's settings: top speeds ``max_vel`` (m/s)
    and ``max_rvel`` (rad/s), the SIP ``cycle`` and ``watchdog_report`` (s; 0: the default),
    the current ``trans_max`` (mm/s), ``rot_max`` (deg/s) and ``accel`` (trans accel, decel
    in mm/s2; rot accel, decel in deg/s2)."""
    return ConfigPacket(
        robot_type=identity.robot_class,
        subtype=identity.subclass,
        serial_number="hsoc-emu",
        rot_vel_top=_u16(math.degrees(max_rvel)),
        trans_vel_top=_u16(max_vel * 1000.0),
        rot_acc_top=_u16(accel[2]),
        trans_acc_top=_u16(accel[0]),
        pwm_max=1000,
        name=identity.name,
        sip_cycle=max(1, min(255, round(cycle * 1000.0))),
        host_baud=0,  # 9600; irrelevant on TCP
        front_sonar=1,
        watchdog=_u16(1000.0 * (watchdog_report or DEFAULT_WATCHDOG_S)),
        rot_vel_max=_u16(rot_max),
        trans_vel_max=_u16(trans_max),
        rot_accel=accel[2],
        rot_decel=accel[3],
        trans_accel=accel[0],
        trans_decel=accel[1],
        reset_baud=0,  # cannot autobaud: ARIA then sends no HOSTBAUD
        firmware_version="hsoc-emu 1.0",
        high_temp_shutdown=-128,
    )


def _u16(x: float) -> int:
    return max(0, min(0xFFFF, round(x)))


def _clip16(x: int) -> int:
    return max(-0x8000, min(0x7FFF, x))
