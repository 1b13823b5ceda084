"""The incremental SICK parser: ACK/NAK, resynchronisation, counters, directions, chunking.

Derandomised for the reason given in tests/pioneer/test_pioneer_stream.py (a garbage run can,
rarely, carry a frame with a valid CRC of its own).
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from stream_helpers import feed_in_chunks

from hsoc.protocol.sick import (
    ACK_BYTE,
    NAK_BYTE,
    Ack,
    Direction,
    ModeChange,
    ModeReply,
    Nak,
    Scan,
    SickStream,
    Telegram,
    TypeReply,
    VariantRequest,
    start_continuous,
    status_request,
    type_request,
)

replies = st.builds(
    Telegram.reply,
    st.integers(0, 255),
    st.binary(max_size=120).map(bytes),
    status=st.integers(0, 255),
    address=st.integers(0x80, 0xFF),
)
requests = st.builds(
    Telegram.request,
    st.integers(0, 255),
    st.binary(max_size=60).map(bytes),
    address=st.integers(0, 0x7F),
)


@st.composite
def garbage(draw: st.DrawFn, *, acks: bool) -> bytes:
    """Noise: random bytes (without ACK/NAK bytes when the caller counts those), STX fragments,
    truncated and corrupted telegrams."""
    parts: list[bytes] = []
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.integers(0, 4))
        if kind == 0:
            b = draw(st.binary(max_size=30))
            if not acks:
                b = b.replace(b"\x06", b"\x07").replace(b"\x15", b"\x16")
            parts.append(b)
        elif kind == 1:
            parts.append(
                draw(st.sampled_from([b"\x02", b"\x02\x80", b"\x02\x80\x05", b"\x02\x00\x01"]))
            )
        elif kind == 2:
            parts.append(b"\x02\x80" + draw(st.binary(min_size=2, max_size=2)))
        else:
            frame = bytearray(draw(replies).encode())
            if kind == 3:
                frame = frame[: draw(st.integers(1, len(frame) - 1))]
            else:  # one flipped bit in the payload or the CRC: CRC-16 catches every one
                i = draw(st.integers(4, len(frame) - 1))
                frame[i] ^= 1 << draw(st.integers(0, 7))
            parts.append(bytes(frame))
    return b"".join(parts)


@settings(max_examples=300, derandomize=True)
@given(
    st.lists(st.tuples(garbage(acks=False), replies), min_size=1, max_size=4),
    garbage(acks=False),
    st.lists(st.integers(0, 10_000), max_size=8),
)
def test_garbage_then_valid_telegrams_come_out_exactly(
    pieces: list[tuple[bytes, Telegram]], tail: bytes, cuts: list[int]
) -> None:
    data = b"".join(g + t.encode() for g, t in pieces) + tail
    stream = SickStream(Direction.FROM_SENSOR, decode=False)
    out = feed_in_chunks(stream, data, cuts)
    assert [x for x in out if isinstance(x, Telegram)] == [t for _, t in pieces]
    assert stream.pending == 0
    assert (
        stream.bytes_in == stream.telegram_bytes + stream.acks + stream.naks + stream.garbage_bytes
    )


@settings(max_examples=200, derandomize=True)
@given(st.lists(st.tuples(garbage(acks=False), requests), min_size=1, max_size=4))
def test_host_direction_too(pieces: list[tuple[bytes, Telegram]]) -> None:
    data = b"".join(g + t.encode() for g, t in pieces)
    stream = SickStream(Direction.TO_SENSOR, decode=False)
    out = stream.feed(data) + stream.flush()
    assert out == [t for _, t in pieces]


@settings(max_examples=150, derandomize=True)
@given(
    st.lists(st.one_of(replies, st.just(ACK_BYTE), st.just(NAK_BYTE)), min_size=1, max_size=8),
    st.lists(st.integers(0, 10_000), max_size=6),
)
def test_acks_naks_and_replies_in_order(items: list[Telegram | bytes], cuts: list[int]) -> None:
    data = b"".join(x if isinstance(x, bytes) else x.encode() for x in items)
    expected = [Ack() if x == ACK_BYTE else Nak() if x == NAK_BYTE else x for x in items]
    stream = SickStream(Direction.FROM_SENSOR, decode=False)
    assert feed_in_chunks(stream, data, cuts) == expected


@settings(max_examples=200, derandomize=True)
@given(st.binary(max_size=600), st.lists(st.integers(0, 10_000), max_size=6))
def test_chunking_does_not_change_the_result(data: bytes, cuts: list[int]) -> None:
    one = SickStream()
    whole = one.feed(data) + one.flush()
    many = SickStream()
    assert feed_in_chunks(many, data, cuts) == whole
    assert one.stats() == many.stats()


@settings(max_examples=300)
@given(st.binary(max_size=900))
def test_feed_never_raises_and_accounts_for_every_byte(data: bytes) -> None:
    for direction in (None, Direction.FROM_SENSOR, Direction.TO_SENSOR):
        s = SickStream(direction)
        s.feed(data)
        assert s.bytes_in == s.telegram_bytes + s.acks + s.naks + s.garbage_bytes + s.pending
        assert s.pending <= 4 + 812 + 2
        s.flush()
        assert s.pending == 0


def test_a_typical_exchange() -> None:
    """Host: mode change; sensor: ACK, A0 reply, then ACK and continuous scans."""
    scan = Scan.from_ranges(np.linspace(0.5, 8.0, 361), status=0x10)
    sensor = (
        ACK_BYTE + ModeReply(0).encode() + ACK_BYTE + TypeReply("LMS200;30106").encode()
        + scan.encode() + scan.encode()
    )  # fmt: skip
    stream = SickStream(Direction.FROM_SENSOR)
    out = stream.feed(sensor)
    assert out == [Ack(), ModeReply(0), Ack(), TypeReply("LMS200;30106"), scan, scan]
    assert (stream.acks, stream.telegrams) == (2, 4)
    host = SickStream(Direction.TO_SENSOR)
    req = start_continuous().encode() + VariantRequest(180, 50).encode() + status_request().encode()
    assert host.feed(req) == [ModeChange(0x24), VariantRequest(180, 50), status_request()]


def test_ack_bytes_inside_a_bad_telegram_are_data() -> None:
    good = Scan((6, 0x1506, 6) * 20).encode()  # values full of 0x06 / 0x15 bytes
    bad = bytearray(good)
    bad[-1] ^= 0x01
    stream = SickStream(Direction.FROM_SENSOR)
    out = stream.feed(ACK_BYTE + bytes(bad) + ACK_BYTE + good)
    assert out == [Ack(), Ack(), Scan((6, 0x1506, 6) * 20)]
    assert stream.checksum_errors == 1
    assert stream.acks == 2


def test_counters_and_direction_filter() -> None:
    good = ModeReply(0).encode()
    bad = bytearray(good)
    bad[6] ^= 0x40
    bad_len = b"\x02\x80\xff\x7f"  # LEN 32767 > 812
    stream = SickStream(Direction.FROM_SENSOR)
    out = stream.feed(b"\x02\x00\x01" + bytes(bad) + bad_len + good + b"\x02\x80\x10\x00")
    assert out == [ModeReply(0)]
    assert stream.checksum_errors == 1 and stream.length_errors == 1
    assert stream.pending == 4
    stream.flush()
    assert stream.truncated == 1
    assert stream.bytes_in == stream.telegram_bytes + stream.garbage_bytes
    # a host telegram is not a candidate for a FROM_SENSOR parser
    assert SickStream(Direction.FROM_SENSOR).feed(type_request().encode()) == []
    # ... and its bytes are outside any telegram there, so its CRC byte 0x15 reads as a NAK
    assert SickStream(Direction.FROM_SENSOR).feed(status_request().encode()) == [Nak()]


def test_undecodable_content_comes_back_raw_and_counted() -> None:
    tg = Telegram.reply(0xB0, b"\x05\x00\x01\x00")  # count 5, one value
    stream = SickStream(Direction.FROM_SENSOR)
    assert stream.feed(tg.encode()) == [tg]
    assert stream.decode_errors == 1
    assert stream.last_error is not None and "count word says 5 values" in stream.last_error
