"""The incremental Pioneer parser: resynchronisation, counters, directions, chunking.

The property tests are derandomised: a garbage byte run can, with probability ~2**-16 per
false header, itself form a frame with a valid checksum (the parser cannot tell it from a real
one), so a random seed could fail once in a blue moon; a fixed one is reproducible. The fuzz
script (tests/fuzz/run_parsers.py) measures how often that happens over a million inputs.
"""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
from stream_helpers import feed_in_chunks

from hsoc.protocol.pioneer import (
    Command,
    ConfigPacket,
    Direction,
    EncoderPacket,
    PioneerStream,
    RawPacket,
    RobotIdentity,
    Sip,
    SyncEcho,
    enable,
    encode_packet,
    pulse,
    units_for,
    vel,
)

raw_packets = st.builds(RawPacket, st.integers(0, 255), st.binary(max_size=60).map(bytes))


@st.composite
def garbage(draw: st.DrawFn) -> bytes:
    """Noise that looks like packets: random bytes, header fragments, truncated and
    corrupted frames."""
    parts: list[bytes] = []
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.integers(0, 4))
        if kind == 0:
            parts.append(draw(st.binary(max_size=30)))
        elif kind == 1:
            parts.append(
                draw(st.sampled_from([b"\xfa", b"\xfa\xfb", b"\xfa\xfb\x02", b"\xfb\xfa"]))
            )
        elif kind == 2:
            parts.append(b"\xfa\xfb" + bytes([draw(st.integers(0, 255))]))
        else:
            frame = bytearray(draw(raw_packets).encode())
            if kind == 3:  # truncated
                frame = frame[: draw(st.integers(1, len(frame) - 1))]
            else:  # one bit flipped in the data or the checksum (always detected)
                i = draw(st.integers(3, len(frame) - 1))
                frame[i] ^= 1 << draw(st.integers(0, 7))
            parts.append(bytes(frame))
    return b"".join(parts)


@settings(max_examples=400, derandomize=True)
@given(
    st.lists(st.tuples(garbage(), raw_packets), min_size=1, max_size=5),
    garbage(),
    st.lists(st.integers(0, 10_000), max_size=8),
)
def test_garbage_then_valid_packets_come_out_exactly(
    pieces: list[tuple[bytes, RawPacket]], tail: bytes, cuts: list[int]
) -> None:
    data = b"".join(g + p.encode() for g, p in pieces) + tail
    stream = PioneerStream(Direction.FROM_SERVER, decode=False)
    out = feed_in_chunks(stream, data, cuts)
    valid = [p for _, p in pieces]
    # the tail may hold a complete frame of its own only if we put one there; we never do
    assert out == valid
    s = stream.stats()
    assert s["pending"] == 0
    assert stream.bytes_in == stream.packet_bytes + stream.garbage_bytes  # every byte accounted
    assert stream.packets == len(valid)


@settings(max_examples=200, derandomize=True)
@given(st.binary(max_size=400), st.lists(st.integers(0, 10_000), max_size=6))
def test_chunking_does_not_change_the_result(data: bytes, cuts: list[int]) -> None:
    one = PioneerStream(Direction.FROM_CLIENT)
    whole = one.feed(data) + one.flush()
    many = PioneerStream(Direction.FROM_CLIENT)
    assert feed_in_chunks(many, data, cuts) == whole
    assert one.stats() == many.stats()


@settings(max_examples=300)
@given(st.binary(max_size=600))
def test_feed_never_raises_and_accounts_for_every_byte(data: bytes) -> None:
    for direction in Direction:
        stream = PioneerStream(direction)
        stream.feed(data)
        assert stream.bytes_in == stream.packet_bytes + stream.garbage_bytes + stream.pending
        assert stream.pending <= 258
        stream.flush()
        assert stream.bytes_in == stream.packet_bytes + stream.garbage_bytes


def test_counters() -> None:
    good = vel(100).encode()
    bad_ck = bytearray(good)
    bad_ck[-1] ^= 0xFF
    bad_len = b"\xfa\xfb\x02\x00\x00"
    stream = PioneerStream(Direction.FROM_CLIENT)
    out = stream.feed(b"\x11\x22" + bytes(bad_ck) + bad_len + good + b"\xfa\xfb\x10\x01")
    assert out == [vel(100)]
    assert stream.checksum_errors == 1
    assert stream.length_errors == 1
    assert stream.pending == 4  # a possible packet start waits for more bytes
    assert stream.flush() == []
    assert stream.truncated == 1
    assert stream.garbage_bytes == 2 + len(bad_ck) + len(bad_len) + 4
    assert stream.last_error is not None and "packet of count 16" in stream.last_error


def test_packet_inside_a_corrupted_packets_span_is_found() -> None:
    inner = pulse().encode()
    # a header whose COUNT (12) swallows the real packet that follows it
    fake = b"\xfa\xfb\x0c\x99\x98"
    stream = PioneerStream(Direction.FROM_CLIENT)
    out = stream.feed(fake + inner + b"\x00" * 8)
    assert out == [pulse()]
    assert stream.checksum_errors == 1


def test_max_count_rejects_long_frames_like_p2os() -> None:
    big = encode_packet(3, bytes(200), max_size=258)
    stream = PioneerStream(Direction.FROM_CLIENT, max_count=200)
    assert stream.feed(big + enable().encode()) == [enable()]
    assert stream.length_errors == 1


def test_trailing_fa_is_kept_for_the_next_feed() -> None:
    stream = PioneerStream(Direction.FROM_CLIENT)
    frame = pulse().encode()
    assert stream.feed(b"\x00" + frame[:1]) == []
    assert stream.pending == 1
    assert stream.feed(frame[1:]) == [pulse()]


def test_directions_decode_the_same_type_byte_differently() -> None:
    units = units_for("p3dx")
    sip = Sip.from_si(units, x=1.0, y=2.0, th=0.5, v=0.1)
    cfg = ConfigPacket(robot_type="Pioneer", subtype="p3dx", name="r1", watchdog=2000)
    ident = RobotIdentity("r1", "Pioneer", "p3dx")
    server_bytes = b"".join(
        x.encode() for x in (SyncEcho(0), SyncEcho(1), ident, sip, cfg, EncoderPacket(1, -1))
    ) + encode_packet(0xF0, b"\x01\x02")
    got = PioneerStream(Direction.FROM_SERVER).feed(server_bytes)
    assert got == [
        SyncEcho(0),
        SyncEcho(1),
        ident,
        sip,
        cfg,
        EncoderPacket(1, -1),
        RawPacket(0xF0, b"\x01\x02"),
    ]
    # 0x20 from a client is VEL2, not CONFIGpac
    client = PioneerStream(Direction.FROM_CLIENT).feed(encode_packet(0x20, b"\x3b\x01\xff"))
    assert client == [Command(0x20, b"\x3b\x01\xff")]


def test_undecodable_content_comes_back_raw_and_counted() -> None:
    short_sip = encode_packet(0x32, b"\x00" * 5)
    stream = PioneerStream(Direction.FROM_SERVER)
    assert stream.feed(short_sip) == [RawPacket(0x32, b"\x00" * 5)]
    assert stream.decode_errors == 1
    assert stream.last_error is not None and "SIP too short" in stream.last_error
