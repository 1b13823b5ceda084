"""The MobileSim-compatible endpoint end to end: a real ``hsoc server sim --pioneer-tcp P
--laser-tcp L`` subprocess (realtime clock), and clients that send, byte for byte, what ARIA's
simpleConnect / simpleMotionCommands / laserConnect, Player's sicklms200 and the Player/ROS p2os
driver send (PIONEER-SICK-PROTOCOL.md 1.2, 2.1, 6.2), over real TCP sockets.

One server serves the whole module; every test opens its own TCP session and closes it.
"""

from __future__ import annotations

import itertools
import math
import socket
import statistics
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import pytest
from zenoh_helpers import ROOT, endpoint, free_port, hsoc_cmd, session_to, start_server, stop

from hsoc.client.robot import RobotClient
from hsoc.protocol.pioneer import (
    ClientHandshake,
    ConfigPacket,
    Direction,
    PioneerStream,
    RobotIdentity,
    SyncEcho,
    close,
    dhead,
    encode_packet,
    pulse,
    units_for,
)
from hsoc.protocol.pioneer import Sip as PSip
from hsoc.protocol.sick import (
    LMS_8M_FORMAT,
    LMS_32M_FORMAT,
    Ack,
    ModeReply,
    RangeUnit,
    Scan,
    SickStream,
    Telegram,
    TypeReply,
    VariantReply,
)
from hsoc.protocol.sick import Direction as SickDirection

P3DX = units_for("p3dx")
H = bytes.fromhex
# ---- ARIA (reference 1.2 / 2.1): the exact frames simpleConnect & co. send
SYNC0, SYNC1, SYNC2 = H("FAFB03000000"), H("FAFB03010001"), H("FAFB03020002")
OPEN_1, CLOSE_1 = H("FAFB06013B0100023B"), H("FAFB06023B0100033B")
CONFIG_1, BATTERYINFO_1 = H("FAFB06123B0100133B"), H("FAFB063E3B01003F3B")
ENABLE_1, ENABLE_0 = H("FAFB06043B0100053B"), H("FAFB06043B0000043B")
SETV_2200, SETRV_500 = H("FAFB06063B98089E43"), H("FAFB060A3BF401FE3C")
VEL_200, VEL_250, VEL_M200 = (
    H("FAFB060B3BC800D33B"),
    H("FAFB060B3BFA00053B"),
    H("FAFB060B1BC800D31B"),
)
RVEL_10, RVEL_M10 = H("FAFB06153B0A001F3B"), H("FAFB06151B0A001F1B")
STOP, E_STOP, PULSE = H("FAFB031D001D"), H("FAFB03370037"), H("FAFB03000000")
SIM_RESET = encode_packet(225)
VEL_0 = encode_packet(11, H("3B0000"))
RVEL_0 = encode_packet(21, H("3B0000"))
# ---- SICK (reference 6.1 / 6.2)
LMS_RESET = H("02000100103412")
ARIA_VARIANT = Telegram.request(0x3B, H("B4000000")).encode()  # AriaCoda: resolution 0
INSTALL_LMS = H("02000A002000") + b"SICK_LMS" + H("BEC5")
ARIA_CONFIG = Telegram.request(0x77, H("000046000005010000020200") + bytes(20)).encode()
START, STOP_STREAM = H("0200020020243408"), H("0200020020253508")
BAUD_38400 = H("0200020020405008")
TYPE_REQ, VARIANT_05, READ_CONFIG = (
    H("020001003A1E12"),
    H("020005003BB40032003B1F"),
    H("02000100745012"),
)


@dataclass
class Ports:
    zenoh: int
    robot: int
    laser: int


@pytest.fixture(scope="module")
def ports() -> Iterator[Ports]:
    p = Ports(free_port(), free_port(), free_port())
    proc = start_server(
        p.zenoh,
        "--world",
        "open",
        "--ranger",
        "laser",
        "--pioneer-tcp",
        str(p.robot),
        "--laser-tcp",
        str(p.laser),
    )
    try:
        deadline = time.monotonic() + 20
        while True:
            try:
                socket.create_connection(("127.0.0.1", p.laser), timeout=0.5).close()
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    out, err = stop(proc)
                    raise RuntimeError(f"server did not start:\n{out}\n{err}") from None
                time.sleep(0.1)
        yield p
    finally:
        out, err = stop(proc)
        assert "Traceback" not in err, err


class Line:
    """One TCP client: frames out, typed packets in (with arrival times)."""

    def __init__(self, port: int, sick: bool = False) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2)
        self.sock.settimeout(0.05)
        self.stream: PioneerStream | SickStream = (
            SickStream(SickDirection.FROM_SENSOR) if sick else PioneerStream(Direction.FROM_SERVER)
        )

    def send(self, *frames: bytes) -> None:
        self.sock.sendall(b"".join(frames))

    def read(self, seconds: float) -> list[tuple[float, object]]:
        got: list[tuple[float, object]] = []
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            if not data:
                break
            now = time.monotonic()
            got += [(now, item) for item in self.stream.feed(data)]
        return got

    def until(self, pred: Callable[[object], bool], timeout: float = 2.0) -> list[object]:
        """Read until an item satisfies ``pred``; return everything read (the last one last)."""
        got: list[object] = []
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            items = [i for _, i in self.read(0.05)]
            for k, item in enumerate(items):
                if pred(item):
                    return got + items[: k + 1]
            got += items
        raise AssertionError(f"timed out; got {got[-5:]!r}")

    def sips(self, seconds: float) -> list[tuple[float, PSip]]:
        return [(t, s) for t, s in self.read(seconds) if isinstance(s, PSip)]

    def last_sip(self, seconds: float = 0.3) -> PSip:
        sips = self.sips(seconds)
        assert sips, "no SIP"
        return sips[-1][1]

    def close(self) -> None:
        self.sock.close()


def aria_connect(port: int) -> Line:
    """ARIA's handshake: each SYNCn after the previous echo, then OPEN 1, CONFIG, BATTERYINFO."""
    line = Line(port)
    got: list[object] = []
    for frame in (SYNC0, SYNC1, SYNC2):
        line.send(frame)
        got.append(line.until(lambda i: isinstance(i, SyncEcho | RobotIdentity))[-1])
    assert got == [SyncEcho(0), SyncEcho(1), RobotIdentity("hsoc", "Pioneer", "p3dx")]
    line.send(OPEN_1)
    return line


def aria_disconnect(line: Line) -> None:
    line.send(ENABLE_0)
    time.sleep(0.1)
    line.send(CLOSE_1)
    line.close()


def xy_th(sip: PSip) -> tuple[float, float, float]:
    si = sip.to_si(P3DX)
    return si.x, si.y, math.degrees(si.th)


def test_aria_simple_connect(ports: Ports) -> None:
    line = aria_connect(ports.robot)
    line.send(*([CONFIG_1] * 7), BATTERYINFO_1)
    items = line.read(1.2)
    configs = [i for _, i in items if isinstance(i, ConfigPacket)]
    assert len(configs) == 7 and configs[0].subtype == "p3dx" and configs[0].watchdog == 2000
    sips = [(t, s) for t, s in items if isinstance(s, PSip)]
    assert 9 <= len(sips) <= 14  # one per 100 ms cycle
    gaps = [b[0] - a[0] for a, b in itertools.pairwise(sips)]
    assert statistics.median(gaps) == pytest.approx(0.1, abs=0.04)
    first = sips[0][1]
    assert first.ptype == 0x32 and (first.xpos, first.ypos, first.thpos) == (0, 0, 0)
    assert not first.motors_enabled  # P2OS/ARCOS start with the motors off
    assert first.battery_x10 == 130 and len(first.sonars) == 8
    aria_disconnect(line)


def test_aria_simple_motion_commands(ports: Ports) -> None:
    line = aria_connect(ports.robot)
    line.send(SIM_RESET, ENABLE_1, SETV_2200, SETRV_500)
    line.read(0.3)
    # VEL 200, re-sent every 500 ms (ARIA's state reflection), for 1.5 s
    start = xy_th(line.last_sip())
    assert start == pytest.approx((0.0, 0.0, 0.0), abs=0.002)  # SIM_RESET: odometry 0 (AMRISim)
    t0 = time.monotonic()
    for _ in range(3):
        line.send(VEL_200)
        line.read(0.5)
    t, sip = line.sips(0.3)[-1]
    x, y, _ = xy_th(sip)
    assert sip.ptype == 0x33 and sip.lvel == sip.rvel == 200
    assert math.hypot(x - start[0], y - start[1]) == pytest.approx(0.2 * (t - t0), abs=0.06)
    # RVEL 10 deg/s, then DHEAD -45
    line.send(VEL_0, RVEL_10)
    line.read(0.7)
    sip = line.last_sip()
    assert sip.rotvel == 100 and xy_th(sip)[2] > 5.0
    th0 = xy_th(sip)[2]
    line.send(RVEL_0, dhead(-45).encode())
    line.read(0.8)
    assert xy_th(line.last_sip())[2] == pytest.approx(th0 - 45.0, abs=3.0)
    # E_STOP while moving: stops at once, VEL is ignored until ENABLE 1
    line.send(VEL_200)
    line.read(0.4)
    line.send(E_STOP)
    line.read(0.3)
    line.send(VEL_200)
    sip = line.last_sip(0.5)
    assert sip.ptype == 0x32 and sip.lvel == sip.rvel == 0 and not sip.motors_enabled
    line.send(ENABLE_1, VEL_M200)  # backwards: NINT 200
    sip = line.last_sip(0.5)
    assert sip.ptype == 0x33 and sip.lvel == -200
    line.send(STOP)
    aria_disconnect(line)


def test_watchdog_stops_after_two_seconds_of_silence_and_resumes(ports: Ports) -> None:
    line = aria_connect(ports.robot)
    line.send(SIM_RESET, ENABLE_1, VEL_200)
    sent = time.monotonic()
    sips = line.sips(3.2)
    moving = [t - sent for t, s in sips if s.ptype == 0x33]
    stopped = [t - sent for t, s in sips if s.ptype == 0x32 and t - sent > 0.5]
    assert moving and stopped
    assert 1.7 <= stopped[0] <= 2.7 and max(moving) < stopped[0]  # the 2 s watchdog
    line.send(PULSE)  # any valid packet: back to the last setpoints
    sip = line.last_sip(0.6)
    assert sip.ptype == 0x33 and sip.lvel == 200
    line.send(STOP)
    aria_disconnect(line)


def test_p2os_connect_recover_and_drive(ports: Ports) -> None:
    """Player/ROS p2os: SYNCs and OPEN without arguments; a robot still open from an earlier
    session (SIPs while syncing) gets CLOSE and a new handshake."""
    line = Line(ports.robot)
    line.send(SYNC0)
    line.until(lambda i: i == SyncEcho(0))
    line.send(SYNC1)
    line.until(lambda i: i == SyncEcho(1))
    line.send(SYNC2)
    line.until(lambda i: isinstance(i, RobotIdentity))
    line.send(SYNC1)  # OPEN without an argument, as p2os sends it
    assert line.sips(0.5)
    hs = ClientHandshake()  # the client restarts without CLOSE: the robot is still open
    line.send(hs.request())
    steps: list[str] = []
    while not hs.done:
        items = [i for _, i in line.read(0.2)]
        assert items, "no reply while syncing"
        for item in items:
            step = hs.on_packet(item)
            steps.append(step)
            if step == "close":
                line.send(close().encode())
                time.sleep(0.2)
                line.read(0.2)
            if step in ("next", "close", "restart"):
                line.send(hs.request())
                break
    assert "close" in steps and hs.identity == RobotIdentity("hsoc", "Pioneer", "p3dx")
    line.send(SYNC1, SIM_RESET, ENABLE_1, VEL_250, RVEL_M10)  # OPEN, motors (cmd_motor_state)
    for _ in range(2):
        line.read(0.4)
        line.send(pulse().encode())
    sip = line.last_sip()
    x, _, th = xy_th(sip)
    assert x > 0.15 and th < -5.0 and sip.lvel > sip.rvel  # turning right
    line.send(STOP, SYNC2)  # CLOSE without an argument
    line.read(0.3)
    assert line.sips(0.4) == []
    line.close()


def sick_items(line: Line, seconds: float) -> list[object]:
    return [i for _, i in line.read(seconds)]


def test_laser_aria_lms_init_sequence(ports: Ports) -> None:
    """ARIA's laserConnect on TCP: 10, wait for 90, variant (resolution 0), install mode,
    config (32 m / mm), 20 24; then one 0xB0 scan per cycle."""
    line = Line(ports.laser, sick=True)
    line.send(LMS_RESET)
    got = line.until(lambda i: isinstance(i, TypeReply) and i.power_on)
    assert got[0] == Ack() and "LMS200" in got[-1].text  # type: ignore[attr-defined]
    line.send(ARIA_VARIANT)
    assert line.until(lambda i: isinstance(i, VariantReply))[-1] == VariantReply(True, 180, 0)
    line.send(INSTALL_LMS)
    assert line.until(lambda i: isinstance(i, ModeReply))[-1] == ModeReply(0)
    line.send(ARIA_CONFIG)
    cfg = line.until(lambda i: isinstance(i, Telegram) and i.command == 0xF7)[-1]
    assert cfg.data[0] == 1  # type: ignore[attr-defined]
    line.send(START)
    assert line.until(lambda i: isinstance(i, ModeReply))[-1] == ModeReply(0)
    t0 = time.monotonic()
    scans = [s for s in sick_items(line, 1.0) if isinstance(s, Scan)]
    assert 7 <= len(scans) / (time.monotonic() - t0) <= 13  # one per 100 ms cycle
    scan = scans[-1]
    assert len(scan.values) == 181 and scan.units == RangeUnit.MM  # 1 deg (AriaCoda's 0)
    r = scan.ranges_m(LMS_32M_FORMAT)
    assert (r > 0.2).all() and (r < 14.2).all()  # inside the 10 x 10 m room
    line.send(STOP_STREAM)
    line.read(0.3)
    assert not [s for s in sick_items(line, 0.4) if isinstance(s, Scan)]
    line.close()


def test_laser_player_sicklms200_sequence(ports: Ports) -> None:
    """Player's sicklms200 setup: install mode, 38400, type, variant 180/0.5, 74 -> 77, 20 24."""
    line = Line(ports.laser, sick=True)
    line.send(INSTALL_LMS)
    assert line.until(lambda i: isinstance(i, ModeReply))[-1] == ModeReply(0)
    line.send(BAUD_38400)
    assert line.until(lambda i: isinstance(i, ModeReply))[-1] == ModeReply(0)
    line.send(TYPE_REQ)
    assert line.until(lambda i: isinstance(i, TypeReply))[-1] == TypeReply("LMS200;30106")
    line.send(VARIANT_05)
    assert line.until(lambda i: isinstance(i, VariantReply))[-1] == VariantReply(True, 180, 50)
    line.send(READ_CONFIG)
    f4 = line.until(lambda i: isinstance(i, Telegram) and i.command == 0xF4)[-1]
    config = bytearray(f4.data)  # type: ignore[attr-defined]
    config[5], config[6] = 0x01, 0x01  # Player: packet[6] intensity, packet[7] = 1 mm
    line.send(Telegram.request(0x77, bytes(config)).encode())
    line.until(lambda i: isinstance(i, Telegram) and i.command == 0xF7)
    line.send(START)
    scan = line.until(lambda i: isinstance(i, Scan))[-1]
    assert isinstance(scan, Scan) and len(scan.values) == 361 and scan.units == RangeUnit.MM
    assert (scan.ranges_m(LMS_8M_FORMAT) > 0.2).all()
    line.close()


def test_tcp_client_is_refused_while_a_zenoh_client_holds_control(ports: Ports) -> None:
    with session_to(ports.zenoh) as session:
        zc = RobotClient(session, "r1", name="zc")
        try:
            zc.wait_info(timeout=5.0)
            zc.take_control()
            line = aria_connect(ports.robot)
            line.send(ENABLE_1, VEL_200)
            sips = line.sips(1.0)
            assert sips and all(s.xpos == 0 and s.ptype == 0x32 for _, s in sips)  # refused
            assert zc.stats()["holder"] == "zc"
            zc.release_control()
            time.sleep(0.3)
            line.send(OPEN_1, ENABLE_1, VEL_200)  # ask again: granted now
            sip = line.last_sip(1.0)
            assert sip.ptype == 0x33 and sip.xpos != 0
            assert zc.stats()["holder"] == f"tcp-{ports.robot}"
            line.send(STOP)
            aria_disconnect(line)
        finally:
            zc.close()


def test_laser_endpoint_needs_the_laser_ranger() -> None:
    proc = subprocess.run(
        hsoc_cmd(
            "server",
            "sim",
            "--ranger",
            "sonar",
            "--laser-tcp",
            str(free_port()),
            "--listen",
            endpoint(free_port()),
        ),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode != 0 and "--laser-tcp needs --ranger laser" in proc.stderr
