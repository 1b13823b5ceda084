"""Every SICK test vector of PIONEER-SICK-PROTOCOL.md section 6.1, bytes as printed there."""

from __future__ import annotations

import pytest

from hsoc.protocol.sick import (
    PLS_PASSWORD,
    Direction,
    Mode,
    ModeChange,
    ModeReply,
    SickCmd,
    SickStream,
    Telegram,
    VariantRequest,
    crc16,
    decode_any,
    decode_telegram,
    install_mode,
    reset,
    set_baud,
    start_continuous,
    status_request,
    stop_continuous,
    type_request,
    variant_request,
)

Built = ModeChange | VariantRequest | ModeReply | Telegram

# (name, builder output, bytes from the reference, expected typed decode)
VECTORS: list[tuple[str, Built, str, object]] = [
    (
        "start continuous all values",
        start_continuous(),
        "02 00 02 00 20 24 34 08",
        ModeChange(0x24),
    ),
    ("stop continuous", stop_continuous(), "02 00 02 00 20 25 35 08", ModeChange(0x25)),
    ("baud 38400", set_baud(38400), "02 00 02 00 20 40 50 08", ModeChange(0x40)),
    ("baud 19200", set_baud(19200), "02 00 02 00 20 41 51 08", ModeChange(0x41)),
    ("baud 9600", set_baud(9600), "02 00 02 00 20 42 52 08", ModeChange(0x42)),
    ("baud 500k", set_baud(500000), "02 00 02 00 20 48 58 08", ModeChange(0x48)),
    (
        "install mode, LMS password",
        install_mode(),
        "02 00 0A 00 20 00 53 49 43 4B 5F 4C 4D 53 BE C5",
        ModeChange(Mode.INSTALLATION, b"SICK_LMS"),
    ),
    (
        "install mode, PLS password",
        install_mode(PLS_PASSWORD),
        "02 00 0A 00 20 00 53 49 43 4B 5F 50 4C 53 CC FC",
        ModeChange(Mode.INSTALLATION, b"SICK_PLS"),
    ),
    ("status request", status_request(), "02 00 01 00 31 15 12", Telegram(0x31)),
    ("type request", type_request(), "02 00 01 00 3A 1E 12", Telegram(0x3A)),
    (
        "variant 180/0.5",
        variant_request(180, 50),
        "02 00 05 00 3B B4 00 32 00 3B 1F",
        VariantRequest(180, 50),
    ),
    (
        "variant 180/1",
        variant_request(180, 100),
        "02 00 05 00 3B B4 00 64 00 97 49",
        VariantRequest(180, 100),
    ),
    ("reset", reset(), "02 00 01 00 10 34 12", Telegram(SickCmd.RESET)),
    ("typical ACK reply", ModeReply(0, 0x10), "02 80 03 00 A0 00 10 16 0A", ModeReply(0, 0x10)),
]
IDS = [v[0] for v in VECTORS]


@pytest.mark.parametrize(("name", "built", "wire", "typed"), VECTORS, ids=IDS)
def test_vector_builds_exactly(name: str, built: Built, wire: str, typed: object) -> None:
    assert built.encode() == bytes.fromhex(wire)


@pytest.mark.parametrize(("name", "built", "wire", "typed"), VECTORS, ids=IDS)
def test_vector_decodes(name: str, built: Built, wire: str, typed: object) -> None:
    frame = bytes.fromhex(wire)
    assert decode_any(decode_telegram(frame)) == typed
    assert crc16(frame[:-2]) == frame[-2] | (frame[-1] << 8)
    direction = Direction.FROM_SENSOR if frame[1] & 0x80 else Direction.TO_SENSOR
    assert SickStream(direction).feed(frame) == [typed]
    assert SickStream().feed(frame) == [typed]


def test_arduino_pls_sketch_bytes() -> None:
    """The Arduino PLS sketch's hard-coded ``{0x2,0x0,0x2,0x0,0x20,0x24,0x34,0x8}``."""
    assert start_continuous().encode() == bytes([0x2, 0x0, 0x2, 0x0, 0x20, 0x24, 0x34, 0x8])


def test_reference_crc_function_agrees() -> None:
    def sick_crc16(data: bytes) -> int:  # the reference's code, verbatim
        crc, prev = 0, 0
        for b in data:
            if crc & 0x8000:  # noqa: SIM108
                crc = ((crc & 0x7FFF) << 1) ^ 0x8005
            else:
                crc = (crc << 1) & 0xFFFF
            crc ^= b | (prev << 8)
            prev = b
        return crc

    for _, _, wire, _ in VECTORS:
        frame = bytes.fromhex(wire)
        assert crc16(frame[:-2]) == sick_crc16(frame[:-2])
