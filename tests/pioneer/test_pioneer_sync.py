"""The handshake (reference section 2.1): echoes, the identity reply, both state machines."""

from __future__ import annotations

import pytest

from hsoc.protocol.pioneer import (
    ClientHandshake,
    Command,
    Direction,
    PioneerError,
    PioneerStream,
    RawPacket,
    RobotIdentity,
    ServerHandshake,
    Sip,
    SyncEcho,
    command,
    decode_server_packet,
    open_,
    sync_request,
)


def test_identity_round_trip_and_limits() -> None:
    ident = RobotIdentity("AMRISim", "Pioneer", "p3dx")
    assert RobotIdentity.decode(RawPacket(2, ident.data())) == ident
    with pytest.raises(PioneerError, match="at most 20"):
        RobotIdentity("x" * 21).encode()
    with pytest.raises(PioneerError, match="NUL"):
        RobotIdentity("a\x00b").encode()


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"name\x00class\x00sub", "robot subclass at data offset 11 is not NUL-terminated"),
        (b"name", "robot name at data offset 0 is not NUL-terminated"),
    ],
)
def test_identity_decode_errors(data: bytes, message: str) -> None:
    with pytest.raises(PioneerError, match=message):
        RobotIdentity.decode(RawPacket(2, data))


def test_identity_keeps_trailing_bytes() -> None:
    ident = RobotIdentity.decode(RawPacket(2, b"a\x00b\x00c\x00\x01\x02"))
    assert ident == RobotIdentity("a", "b", "c", b"\x01\x02")
    assert ident.data() == b"a\x00b\x00c\x00\x01\x02"


def test_echoes_decode_as_sync_echo() -> None:
    assert decode_server_packet(RawPacket(0)) == SyncEcho(0)
    assert decode_server_packet(RawPacket(1)) == SyncEcho(1)
    assert SyncEcho(1).encode() == bytes.fromhex("FA FB 03 01 00 01")


def run_handshake(server: ServerHandshake, client: ClientHandshake) -> list[str]:
    """Client and server over two stream parsers, as they would run over a serial line."""
    to_server = PioneerStream(Direction.FROM_CLIENT)
    to_client = PioneerStream(Direction.FROM_SERVER)
    steps: list[str] = []
    wire = client.request()
    for _ in range(10):
        replies = b""
        for cmd in to_server.feed(wire):
            assert isinstance(cmd, Command)
            replies += server.on_command(cmd) or b""
        wire = b""
        for pkt in to_client.feed(replies):
            steps.append(client.on_packet(pkt))
            if steps[-1] == "next":
                wire = client.request()
        if client.done:
            break
    return steps


def test_full_handshake() -> None:
    ident = RobotIdentity("MyRobot", "Pioneer", "psos1m")
    server, client = ServerHandshake(ident), ClientHandshake()
    assert run_handshake(server, client) == ["next", "next", "done"]
    assert client.identity == ident and server.synced
    # after SYNC2, 0/1/2 are PULSE/OPEN/CLOSE: not the handshake's business
    assert server.on_command(Command(0)) is None
    server.reset()
    assert server.on_command(Command(0)) == SyncEcho(0).encode()


def test_server_adopts_the_clients_step_and_ignores_open_with_arg() -> None:
    server = ServerHandshake(RobotIdentity("r"))
    assert server.on_command(sync_request(1)) == SyncEcho(1).encode()  # AMRISim-tolerant
    assert server.on_command(open_(1)) is None  # "OPEN 1" is not SYNC1
    assert server.on_command(command(11, 100)) is None


def test_client_reacts_like_aria() -> None:
    client = ClientHandshake()
    assert client.on_packet(SyncEcho(1)) == "restart"  # wrong echo: back to SYNC0
    assert client.on_packet(SyncEcho(0)) == "next"
    assert client.step == 1
    assert client.on_packet(Sip()) == "close"  # robot still open from a previous session
    assert client.step == 0
    assert client.on_packet(RawPacket(0x33, b"")) == "close"
    assert client.on_packet(RobotIdentity("x")) == "restart"  # identity before SYNC2
    assert client.request() == bytes.fromhex("FA FB 03 00 00 00")
