"""Transports: TCP (one client at a time, a fresh session per connection), a connected socket,
a pty master read by pyserial on the slave, the paced rig, and clean stops."""

from __future__ import annotations

import socket
import threading
import time

import pytest
import serial

from hsoc.protocol import Command
from hsoc.protocol.pioneer import Direction, PioneerStream, RobotIdentity, SyncEcho, open_, vel
from hsoc.protocol.pioneer import Sip as PSip
from hsoc.protocol.sick import PLS, Ack, ModeReply, SickStream, install_mode
from hsoc.protocol.sick import Direction as SickDirection
from hsoc.server.emu import (
    FdEndpoint,
    PioneerFirmware,
    SickLaser,
    SimRig,
    TcpEndpoint,
    open_pty,
    serve_socket,
    serve_tcp,
)
from hsoc.server.sim import Simulator, load_world

SYNCS = [bytes.fromhex(h) for h in ("FAFB03000000", "FAFB03010001", "FAFB03020002")]


def recv_items(sock: socket.socket, stream: PioneerStream, want: int, timeout: float = 2.0) -> list:
    items: list[object] = []
    sock.settimeout(0.1)
    deadline = time.monotonic() + timeout
    while len(items) < want and time.monotonic() < deadline:
        try:
            data = sock.recv(4096)
        except TimeoutError:
            continue
        if not data:
            break
        items += stream.feed(data)
    return items


def handshake(sock: socket.socket) -> list[object]:
    stream = PioneerStream(Direction.FROM_SERVER)
    got: list[object] = []
    for frame in SYNCS:
        sock.sendall(frame)
        got += recv_items(sock, stream, 1)
    return got


def test_tcp_one_client_at_a_time_and_a_fresh_session_per_connection() -> None:
    sent: list[Command] = []
    fw = PioneerFirmware(sent.append, watchdog=0.0)
    ep = serve_tcp(fw, port=0)
    try:
        a = socket.create_connection(("127.0.0.1", ep.port), timeout=2)
        assert handshake(a) == [SyncEcho(0), SyncEcho(1), RobotIdentity("hsoc")]
        a.sendall(open_(1).encode())
        assert ep.wait_connected(1.0)
        b = socket.create_connection(("127.0.0.1", ep.port), timeout=2)
        b.settimeout(2)
        assert b.recv(10) == b""  # a second client is accepted and closed at once
        b.close()
        a.close()
        deadline = time.monotonic() + 2
        while fw.is_open and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not fw.is_open and [c.cmd.name for c in sent[-2:]] == ["STOP", "CLOSE"]
        c = socket.create_connection(("127.0.0.1", ep.port), timeout=2)
        assert handshake(c)[0] == SyncEcho(0)  # a fresh session: the handshake again
        c.close()
        assert ep.stats.refused == 1 and ep.stats.sessions >= 2
    finally:
        ep.stop()
    assert not ep._thread.is_alive()  # type: ignore[union-attr]
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", ep.port), timeout=1)


def test_connected_socket_session_ends_with_the_peer() -> None:
    left, right = socket.socketpair()
    fw = PioneerFirmware(lambda c: None, watchdog=0.0)
    ep = serve_socket(fw, right)
    try:
        assert handshake(left)[2] == RobotIdentity("hsoc")
        left.close()
        ep._thread.join(2)  # type: ignore[union-attr]
        assert not ep._thread.is_alive()  # type: ignore[union-attr]
        assert right.fileno() == -1  # closed with the endpoint
    finally:
        ep.stop()


def test_pty_master_served_to_pyserial_on_the_slave() -> None:
    """What the bridge's tests do: the emulator on the master, pyserial on /dev/pts/N."""
    sim = Simulator(load_world("open"), ranger="laser")
    rig = SimRig(sim, speedup=4.0)
    robot = PioneerFirmware(rig.submit, subclass="p3dx")
    laser = SickLaser("PLS")
    robot_pty, laser_pty = open_pty(), open_pty()
    rig.attach(robot, FdEndpoint(robot, robot_pty.master))
    rig.attach(laser, FdEndpoint(laser, laser_pty.master))
    rig.start()
    try:
        port = serial.Serial(robot_pty.path, 9600, timeout=0.2)
        lport = serial.Serial(laser_pty.path, 9600, parity=PLS.parity, timeout=0.2)
        stream = PioneerStream(Direction.FROM_SERVER)
        got: list[object] = []
        for frame in SYNCS:
            port.write(frame)
            deadline = time.monotonic() + 2
            n = len(got)
            while len(got) == n and time.monotonic() < deadline:
                got += stream.feed(port.read(64))
        assert got == [SyncEcho(0), SyncEcho(1), RobotIdentity("hsoc")]
        port.write(open_().encode() + bytes.fromhex("FAFB06043B0100053B") + vel(300).encode())
        sips: list[PSip] = []
        deadline = time.monotonic() + 3
        while len(sips) < 8 and time.monotonic() < deadline:
            sips += [s for s in stream.feed(port.read(256)) if isinstance(s, PSip)]
        assert len(sips) >= 8 and sips[-1].ptype == 0x33
        lport.write(install_mode(PLS.password).encode())
        lstream = SickStream(SickDirection.FROM_SENSOR)
        items: list[object] = []
        deadline = time.monotonic() + 2
        while len(items) < 2 and time.monotonic() < deadline:
            items += lstream.feed(lport.read(64))
        assert items == [Ack(), ModeReply(0)]
        port.close()
        lport.close()
    finally:
        rig.stop()
        robot_pty.close()
        laser_pty.close()


def test_rig_paces_sips_at_the_cycle_rate() -> None:
    sim = Simulator(load_world("open"), ranger="sonar", cycle=0.05)
    rig = SimRig(sim)
    fw = PioneerFirmware(rig.submit, subclass="pion1m")
    ep = TcpEndpoint(fw, 0)
    rig.attach(fw, ep)
    with rig:
        sock = socket.create_connection(("127.0.0.1", ep.port), timeout=2)
        handshake(sock)
        sock.sendall(open_().encode())
        stream = PioneerStream(Direction.FROM_SERVER)
        recv_items(sock, stream, 1)
        t0 = time.monotonic()
        sips = [s for s in recv_items(sock, stream, 20, timeout=3.0) if isinstance(s, PSip)]
        rate = len(sips) / (time.monotonic() - t0)
        sock.close()
    assert len(sips) == 20 and 15 < rate < 25  # 20 Hz for a 50 ms cycle
    assert not any(t.name == "emu-rig" for t in threading.enumerate())
