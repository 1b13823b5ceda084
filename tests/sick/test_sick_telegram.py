"""SICK telegram framing, CRC and the typed commands/replies (reference sections 6.1, 6.2)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsoc.protocol.errors import ProtocolError
from hsoc.protocol.sick import (
    ACK_BYTE,
    MAX_LEN,
    NAK_BYTE,
    Ack,
    Mode,
    ModeChange,
    ModeReply,
    Nak,
    SickError,
    SickReply,
    Telegram,
    TypeReply,
    VariantReply,
    VariantRequest,
    continuous_subrange,
    crc16,
    decode_reply,
    decode_request,
    decode_telegram,
    install_mode,
    nack_telegram,
    reply_code,
    set_baud,
    write_config,
)


def test_error_type_is_a_protocol_error() -> None:
    assert issubclass(SickError, ProtocolError)


def test_ack_nak_bytes() -> None:
    assert ACK_BYTE == b"\x06" == Ack().encode()
    assert NAK_BYTE == b"\x15" == Nak().encode()


def test_reply_codes_are_request_plus_0x80() -> None:
    pairs = {0x20: 0xA0, 0x30: 0xB0, 0x31: 0xB1, 0x32: 0xB2, 0x3A: 0xBA, 0x3B: 0xBB, 0x74: 0xF4}
    pairs[0x77] = 0xF7
    for req, rep in pairs.items():
        assert reply_code(req) == rep
    assert reply_code(0x10) == 0x90  # 0x91 is the reset ack, 0x90 the power-on telegram


requests = st.builds(
    Telegram.request,
    st.integers(0, 255),
    st.binary(max_size=MAX_LEN - 1),
    address=st.integers(0, 0x7F),
)
replies = st.builds(
    Telegram.reply,
    st.integers(0, 255),
    st.binary(max_size=MAX_LEN - 2),
    status=st.integers(0, 255),
    address=st.integers(0x80, 0xFF),
)


@settings(max_examples=200)
@given(st.one_of(requests, replies))
def test_telegram_round_trip(tg: Telegram) -> None:
    frame = tg.encode()
    n = len(tg.data) + (2 if tg.is_reply else 1)
    assert frame[0] == 0x02 and frame[1] == tg.address
    assert frame[2] | (frame[3] << 8) == n  # LEN little-endian, CMD through STATUS
    assert len(frame) == 4 + n + 2
    crc = crc16(frame[:-2])
    assert frame[-2:] == bytes((crc & 0xFF, crc >> 8))  # CRC LSB first
    assert decode_telegram(frame) == tg


@pytest.mark.parametrize(
    ("frame", "message"),
    [
        ("02 00 01 00 31 15", "too short"),
        ("03 00 01 00 31 15 12", "expected STX 0x02, got 0x03"),
        ("02 00 00 00 31 15 12", "bad LEN at offset 2: 0"),
        ("02 80 01 00 A0 00 00", r"bad LEN at offset 2: 1, expected 2\.\.812"),
        ("02 00 02 00 31 15 12", "length mismatch"),
        ("02 00 01 00 31 15 13", "CRC error in telegram 0x31: expected 0x1215, got 0x1315"),
    ],
)
def test_decode_errors(frame: str, message: str) -> None:
    with pytest.raises(SickError, match=message):
        decode_telegram(bytes.fromhex(frame))


def test_status_byte_rules() -> None:
    with pytest.raises(SickError, match="needs a status byte"):
        Telegram(0xA0, b"\x00", None, 0x80).encode()
    with pytest.raises(SickError, match="cannot carry a status byte"):
        Telegram(0x20, b"\x24", 0x10, 0x00).encode()
    with pytest.raises(SickError, match="exceeds the maximum"):
        Telegram.request(0x77, bytes(MAX_LEN)).encode()


@settings(max_examples=500)
@given(st.binary(max_size=40))
def test_decode_raises_only_its_own_error(data: bytes) -> None:
    try:
        decode_telegram(b"\x02" + data)
    except SickError:
        pass


def test_typed_requests() -> None:
    assert decode_request(install_mode().to_telegram()).password == b"SICK_LMS"  # type: ignore[union-attr]
    assert ModeChange(Mode.BAUD_38400).baud == 38400
    assert set_baud(500000).baud == 500000
    sub = continuous_subrange(1, 181)
    assert sub.to_telegram().data == b"\x27\x01\x00\xb5\x00"
    assert decode_request(sub.to_telegram()) == sub
    assert VariantRequest(180, 0).effective_resolution == 100  # AriaCoda sends 0
    cfg = write_config(bytes(32))
    assert decode_request(cfg) == cfg  # no typed form: stays a Telegram
    with pytest.raises(SickError, match="8-byte password"):
        ModeChange.from_telegram(Telegram.request(0x20, b"\x00SICK"))
    with pytest.raises(SickError, match="password must be 8 bytes"):
        install_mode(b"SICK")
    with pytest.raises(SickError, match="unsupported baud"):
        set_baud(115200)
    with pytest.raises(SickError, match="expected 4 data bytes"):
        VariantRequest.from_telegram(Telegram.request(0x3B, b"\xb4\x00"))


def test_typed_replies() -> None:
    for reply in (
        ModeReply(0),
        ModeReply(1, status=0x00),
        VariantReply(True, 180, 50),
        VariantReply(False, 100, 25),
        TypeReply("LMS200;30106"),
        TypeReply("LMS200;30106", power_on=True),
    ):
        assert decode_reply(decode_telegram(reply.encode())) == reply
    assert VariantReply(True, 180, 50).to_telegram().data == b"\x01\xb4\x00\x32\x00"
    assert TypeReply("LMS200;30106").model == "LMS"
    assert TypeReply("PLS101-312").model == "PLS"
    assert not ModeReply(1).ok
    nack = nack_telegram()
    assert nack.command == SickReply.NACK and decode_reply(nack) == nack
    with pytest.raises(SickError, match="expected 1 result byte"):
        ModeReply.from_telegram(Telegram.reply(0xA0, b""))
