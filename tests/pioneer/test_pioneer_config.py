"""CONFIGpac (0x20) and the other server packets (reference section 4.3)."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsoc.protocol.pioneer import (
    ConfigPacket,
    EncoderPacket,
    PioneerError,
    RawPacket,
    SimLaserPacket,
    decode_packet,
)
from hsoc.protocol.pioneer.config import CONFIG_FIELD_NAMES, CONFIG_FIELDS, HIGH_TEMP_ABSENT

AMRISIM_LIKE = ConfigPacket(
    robot_type="Pioneer", subtype="p3dx", serial_number="SIM", rot_vel_top=500,
    trans_vel_top=2200, name="AMRISim", sip_cycle=100, host_baud=2, watchdog=2000,
    rot_vel_max=300, trans_vel_max=1800, reset_baud=2, drift_factor=-5,
    firmware_version="AMRISim", high_temp_shutdown=-127, bootloader_version="none",
    config_flags=0x12345678, gyro_fw_version=-1,
)  # fmt: skip


def test_fields_are_in_arias_order() -> None:
    assert tuple(n for n, _ in CONFIG_FIELDS) == CONFIG_FIELD_NAMES
    assert CONFIG_FIELD_NAMES[:5] == (
        "robot_type", "subtype", "serial_number", "reserved", "rot_vel_top",
    )  # fmt: skip
    assert CONFIG_FIELD_NAMES[-3:] == ("bootloader_version", "config_flags", "gyro_fw_version")


def test_round_trip_and_properties() -> None:
    frame = AMRISIM_LIKE.encode()
    assert len(frame) <= 200
    assert frame[3] == 0x20
    cfg = ConfigPacket.decode(decode_packet(frame))
    assert cfg == AMRISIM_LIKE
    assert cfg.watchdog_s == 2.0 and cfg.sip_cycle_s == 0.1 and cfg.can_autobaud
    # hand-checked start of the data: three NUL-terminated strings, the 0 byte, RotVelTop LE
    assert frame[4:22] == b"Pioneer\x00p3dx\x00SIM\x00" + b"\x00"
    assert frame[22:24] == struct.pack("<H", 500)


def test_short_packets_read_as_zero_like_aria() -> None:
    cfg = ConfigPacket.decode(RawPacket(0x20, b"Pioneer\x00p2dx\x00"))
    assert (cfg.robot_type, cfg.subtype, cfg.serial_number, cfg.watchdog) == (
        "Pioneer",
        "p2dx",
        "",
        0,
    )
    assert cfg.high_temp_shutdown == HIGH_TEMP_ABSENT
    half = AMRISIM_LIKE.data()[:40]
    assert ConfigPacket.decode(RawPacket(0x20, half)).robot_type == "Pioneer"


def test_encode_checks_ranges() -> None:
    with pytest.raises(PioneerError, match="watchdog=70000 out of range"):
        ConfigPacket(watchdog=70000).encode()
    with pytest.raises(PioneerError, match="not a CONFIGpac"):
        ConfigPacket.decode(RawPacket(0x21, b""))


@settings(max_examples=300)
@given(st.binary(max_size=200))
def test_decode_never_fails_on_config_data(data: bytes) -> None:
    ConfigPacket.decode(RawPacket(0x20, data))


def test_encoder_packet() -> None:
    e = EncoderPacket(-123456, 7890123)
    assert EncoderPacket.decode(decode_packet(e.encode())) == e
    with pytest.raises(PioneerError, match="8 data bytes"):
        EncoderPacket.decode(RawPacket(0x90, b"\x00"))


def test_sim_laser_packets() -> None:
    plain = SimLaserPacket(100, -200, 90, 181, 0, (1000, 2000, 65535))
    assert SimLaserPacket.decode(decode_packet(plain.encode())) == plain
    assert decode_packet(plain.encode()).ptype == 0x60
    ext = SimLaserPacket(1, 2, 3, 10, 5, (10, 20), (7, 8), ((0, 0), (1, 2)))
    frame = ext.encode()
    assert decode_packet(frame).ptype == 0x61
    assert SimLaserPacket.decode(decode_packet(frame)) == ext
    with pytest.raises(PioneerError, match="2 readings need 15 data bytes"):
        SimLaserPacket.decode(RawPacket(0x60, struct.pack("<hhhHHB", 0, 0, 0, 2, 0, 2) + b"\x00"))
