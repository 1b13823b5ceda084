"""Pioneer framing, checksum and argument encoding (reference section 1)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsoc.protocol.errors import ProtocolError
from hsoc.protocol.pioneer import (
    MAX_PACKET_SIZE,
    ArgType,
    PioneerError,
    RawPacket,
    checksum,
    decode_args,
    decode_packet,
    encode_args,
    encode_int_arg,
    encode_packet,
    encode_str_arg,
)


def reference_checksum(body: bytes) -> int:
    c, i, n = 0, 0, len(body)
    while n > 1:
        c = (c + ((body[i] << 8) | body[i + 1])) & 0xFFFF
        i += 2
        n -= 2
    if n:
        c ^= body[i]
    return c


def test_error_type_is_a_protocol_error() -> None:
    assert issubclass(PioneerError, ProtocolError)


@settings(max_examples=300)
@given(st.binary(max_size=300))
def test_checksum_matches_the_reference_loop(body: bytes) -> None:
    assert checksum(body) == reference_checksum(body)


def test_checksum_odd_length_xors_the_last_byte() -> None:
    assert checksum(b"\x01") == 0x0001
    assert checksum(b"\x12\x34\x56") == 0x1234 ^ 0x56
    # overflow is ignored: 0xFFFF + 0x0002 wraps to 0x0001
    assert checksum(b"\xff\xff\x00\x02") == 0x0001


@settings(max_examples=200)
@given(st.integers(0, 255), st.binary(max_size=MAX_PACKET_SIZE - 6))
def test_frame_round_trip(ptype: int, data: bytes) -> None:
    frame = encode_packet(ptype, data)
    assert frame[:2] == b"\xfa\xfb"
    assert frame[2] == len(data) + 3 == len(frame) - 3
    assert frame[-2:] == checksum(frame[3:-2]).to_bytes(2, "big")
    assert decode_packet(frame) == RawPacket(ptype, data)


def test_size_limits() -> None:
    encode_packet(1, bytes(MAX_PACKET_SIZE - 6))
    with pytest.raises(PioneerError, match="more than the limit of 200"):
        encode_packet(1, bytes(MAX_PACKET_SIZE - 5))
    encode_packet(1, bytes(252), max_size=255 + 3)  # COUNT 255: the largest frame there is
    with pytest.raises(PioneerError, match="limit of 258"):
        encode_packet(1, bytes(253), max_size=1000)
    with pytest.raises(PioneerError, match="byte"):
        encode_packet(256)


@pytest.mark.parametrize(
    ("frame", "message"),
    [
        ("FA FB 03 00 00", "too short"),
        ("FB FA 03 00 00 00", "bad header"),
        ("FA FB 02 00 00 00", "minimum is 3"),
        ("FA FB 04 00 00 00", "length mismatch"),
        ("FA FB 03 00 00 01", r"expected 0x0000, got 0x0001"),
        ("FA FB 06 0B 3B FA 00 05 3C", "checksum error in packet type 0x0B"),
    ],
)
def test_decode_errors_say_what_and_where(frame: str, message: str) -> None:
    with pytest.raises(PioneerError, match=message):
        decode_packet(bytes.fromhex(frame))


def test_int_arg_encoding() -> None:
    assert encode_int_arg(0) == bytes((ArgType.INT, 0, 0))
    assert encode_int_arg(0x1234) == b"\x3b\x34\x12"
    assert encode_int_arg(-0x1234) == b"\x1b\x34\x12"  # absolute value after NINT
    assert encode_int_arg(65535) == b"\x3b\xff\xff"
    for bad in (65536, -65536):
        with pytest.raises(PioneerError, match="out of range"):
            encode_int_arg(bad)
    with pytest.raises(PioneerError):
        encode_int_arg(True)


def test_str_arg_encoding() -> None:
    assert encode_str_arg("hi") == b"\x2b\x02hi"
    assert encode_str_arg(b"hi", nul=True) == b"\x2b\x02hi\x00"  # ARIA's comStr
    with pytest.raises(PioneerError, match="255"):
        encode_str_arg(bytes(256))
    with pytest.raises(PioneerError, match="Latin-1"):
        encode_str_arg("\u20ac")


args_st = st.lists(st.one_of(st.integers(-65535, 65535), st.binary(max_size=40)), max_size=6)


@settings(max_examples=300)
@given(args_st)
def test_args_round_trip(args: list[int | bytes]) -> None:
    assert decode_args(encode_args(*args)) == tuple(args)


def test_decode_args_skips_arias_trailing_nul() -> None:
    assert decode_args(b"\x2b\x03abc\x00") == (b"abc",)
    assert decode_args(b"\x2b\x03abc\x00\x3b\x01\x00") == (b"abc", 1)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"\x3b\x01", "integer needs 2 bytes"),
        (b"\x2b", "without a length byte"),
        (b"\x2b\x05ab", "string of 5 bytes, only 2 follow"),
        (b"\x3b\x01\x00\x42", r"argument 2 at data offset 3: unknown argument type 0x42"),
    ],
)
def test_decode_args_errors(data: bytes, message: str) -> None:
    with pytest.raises(PioneerError, match=message):
        decode_args(data)


@settings(max_examples=500)
@given(st.binary(max_size=80))
def test_decode_args_raises_only_its_own_error(data: bytes) -> None:
    try:
        decode_args(data)
    except PioneerError:
        pass


@settings(max_examples=500)
@given(st.binary(max_size=80))
def test_decode_packet_raises_only_its_own_error(data: bytes) -> None:
    try:
        decode_packet(data)
    except PioneerError:
        pass
