"""Every Pioneer test vector of PIONEER-SICK-PROTOCOL.md (sections 1.1, 1.2, 2.1), bytes as
printed there: the builders produce them, and the decoders and the stream read them back."""

from __future__ import annotations

import pytest

from hsoc.protocol.pioneer import (
    Command,
    Direction,
    PioneerCmd,
    PioneerStream,
    RobotIdentity,
    checksum,
    close,
    command,
    config_request,
    decode_packet,
    decode_server_packet,
    e_stop,
    enable,
    open_,
    polling,
    pulse,
    rvel,
    seto,
    setrv,
    setv,
    sonar,
    stop,
    sync_request,
    vel,
    vel2,
)


def hx(s: str) -> bytes:
    return bytes.fromhex(s)


# (name, builder output, bytes from the reference)
CLIENT_VECTORS: list[tuple[str, Command, str]] = [
    ("SYNC0", sync_request(0), "FA FB 03 00 00 00"),
    ("PULSE", pulse(), "FA FB 03 00 00 00"),
    ("SYNC1", sync_request(1), "FA FB 03 01 00 01"),
    ("OPEN (no arg)", open_(), "FA FB 03 01 00 01"),
    ("SYNC2", sync_request(2), "FA FB 03 02 00 02"),
    ("CLOSE (no arg)", close(), "FA FB 03 02 00 02"),
    ("OPEN int 1 (ARIA)", open_(1), "FA FB 06 01 3B 01 00 02 3B"),
    ("CLOSE int 1 (ARIA)", close(1), "FA FB 06 02 3B 01 00 03 3B"),
    ("ENABLE 1", enable(True), "FA FB 06 04 3B 01 00 05 3B"),
    ("ENABLE 0", enable(False), "FA FB 06 04 3B 00 00 04 3B"),
    ("CONFIG 1", config_request(), "FA FB 06 12 3B 01 00 13 3B"),
    ("SETV 2200", setv(2200), "FA FB 06 06 3B 98 08 9E 43"),
    ("SETRV 500", setrv(500), "FA FB 06 0A 3B F4 01 FE 3C"),
    ("VEL 250", vel(250), "FA FB 06 0B 3B FA 00 05 3B"),
    ("VEL 200", vel(200), "FA FB 06 0B 3B C8 00 D3 3B"),
    ("VEL -200", vel(-200), "FA FB 06 0B 1B C8 00 D3 1B"),
    ("RVEL 10", rvel(10), "FA FB 06 15 3B 0A 00 1F 3B"),
    ("RVEL -10", rvel(-10), "FA FB 06 15 1B 0A 00 1F 1B"),
    ("SONAR 1", sonar(True), "FA FB 06 1C 3B 01 00 1D 3B"),
    ("STOP", stop(), "FA FB 03 1D 00 1D"),
    ("E_STOP", e_stop(), "FA FB 03 37 00 37"),
    ("SETO", seto(), "FA FB 03 07 00 07"),
    ("POLLING (7 sonars)", polling(range(1, 8)), "FA FB 0C 03 2B 07 01 02 03 04 05 06 07 16 3B"),
    # 1.1: VEL2 left=-1, right=+1, as ARIA and as Player send it
    ("VEL2 -1/+1 (ARIA)", vel2(-1, 1), "FA FB 06 20 1B FF 00 1F 1B"),
    ("VEL2 -1/+1 (Player)", vel2(-1, 1, style="player"), "FA FB 06 20 3B 01 FF 22 3A"),
    # 2.1: the ARIA trace's BATTERYINFO 1
    ("BATTERYINFO 1", command(PioneerCmd.BATTERYINFO, 1), "FA FB 06 3E 3B 01 00 3F 3B"),
]

SYNC2_REPLY = "FA FB 1A 02 " + (b"MyRobot\0Pioneer\0psos1m\0".hex(" ")) + " EC 1B"


@pytest.mark.parametrize(
    ("name", "cmd", "wire"), CLIENT_VECTORS, ids=[v[0] for v in CLIENT_VECTORS]
)
def test_client_vector_builds_exactly(name: str, cmd: Command, wire: str) -> None:
    assert cmd.encode() == hx(wire)


@pytest.mark.parametrize(
    ("name", "cmd", "wire"), CLIENT_VECTORS, ids=[v[0] for v in CLIENT_VECTORS]
)
def test_client_vector_decodes(name: str, cmd: Command, wire: str) -> None:
    frame = hx(wire)
    pkt = decode_packet(frame)
    assert Command.from_packet(pkt) == cmd
    body = frame[3:-2]
    assert checksum(body) == (frame[-2] << 8) | frame[-1]
    stream = PioneerStream(Direction.FROM_CLIENT)
    assert stream.feed(frame) == [cmd]


def test_vector_arguments_read_back() -> None:
    assert Command.from_packet(decode_packet(hx("FA FB 06 0B 1B C8 00 D3 1B"))).int_arg() == -200
    assert Command.from_packet(decode_packet(hx("FA FB 06 06 3B 98 08 9E 43"))).int_arg() == 2200
    poll = Command.from_packet(decode_packet(hx("FA FB 0C 03 2B 07 01 02 03 04 05 06 07 16 3B")))
    assert poll.str_arg() == bytes(range(1, 8))
    # 1.1: both VEL2 forms decode to low (right) = +1, high (left) = -1
    for wire in ("FA FB 06 20 1B FF 00 1F 1B", "FA FB 06 20 3B 01 FF 22 3A"):
        assert Command.from_packet(decode_packet(hx(wire))).high_low() == (-1, 1)


def test_sync2_reply_vector() -> None:
    ident = RobotIdentity("MyRobot", "Pioneer", "psos1m")
    assert ident.encode() == hx(SYNC2_REPLY)
    assert decode_server_packet(decode_packet(hx(SYNC2_REPLY))) == ident
    assert PioneerStream(Direction.FROM_SERVER).feed(hx(SYNC2_REPLY)) == [ident]


def test_reference_checksum_function_agrees() -> None:
    """The reference's loop, verbatim, against the struct-based implementation."""

    def pioneer_checksum(body: bytes) -> int:
        c, i, n = 0, 0, len(body)
        while n > 1:
            c = (c + ((body[i] << 8) | body[i + 1])) & 0xFFFF
            i += 2
            n -= 2
        if n:
            c ^= body[i]
        return c

    for _, _, wire in CLIENT_VECTORS:
        body = hx(wire)[3:-2]
        assert checksum(body) == pioneer_checksum(body)
    body = hx(SYNC2_REPLY)[3:-2]
    assert checksum(body) == pioneer_checksum(body) == 0xEC1B
