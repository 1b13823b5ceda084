"""The SICK LMS200 / PLS emulator as a pure state machine: request telegrams in, ACK + replies
and one scan per cycle out (reference section 6; request bytes are its test vectors)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.protocol.sick import (
    LMS_8M_FORMAT,
    LMS_32M_FORMAT,
    PLS_FORMAT,
    Ack,
    Direction,
    ModeReply,
    Nak,
    RangeUnit,
    Scan,
    SickStream,
    Telegram,
    TypeReply,
    VariantReply,
    continuous_subrange,
    read_config,
    status_request,
)
from hsoc.server.emu import SickLaser
from hsoc.server.sim import Simulator, StepOutput, load_world

START = bytes.fromhex("0200020020243408")
STOP = bytes.fromhex("0200020020253508")
BAUD_38400 = bytes.fromhex("0200020020405008")
BAUD_500K = bytes.fromhex("0200020020485808")
INSTALL_LMS = bytes.fromhex("02000A002000") + b"SICK_LMS" + bytes.fromhex("BEC5")
INSTALL_PLS = bytes.fromhex("02000A002000") + b"SICK_PLS" + bytes.fromhex("CCFC")
STATUS = bytes.fromhex("02000100311512")
TYPE = bytes.fromhex("020001003A1E12")
VARIANT_05 = bytes.fromhex("020005003BB40032003B1F")
VARIANT_1 = bytes.fromhex("020005003BB40064009749")
RESET = bytes.fromhex("02000100103412")


@pytest.fixture(scope="module")
def step() -> StepOutput:
    sim = Simulator(load_world("table1"), ranger="laser")
    return sim.step()


def talk(laser: SickLaser, *frames: bytes) -> list[object]:
    host = SickStream(Direction.FROM_SENSOR)
    out: list[object] = []
    for f in frames:
        out += host.feed(laser.receive(f))
    return out


def scans(laser: SickLaser, step: StepOutput) -> list[Scan]:
    host = SickStream(Direction.FROM_SENSOR)
    return [s for s in host.feed(laser.on_step(step)) if isinstance(s, Scan)]


def test_every_reply_starts_with_an_ack_byte_and_the_typical_reply() -> None:
    laser = SickLaser("LMS")
    raw = laser.receive(START)
    assert raw == b"\x06" + bytes.fromhex("02800300A00010160A")  # the reference's typical ACK
    assert laser.streaming


def test_install_mode_password_per_variant() -> None:
    lms, pls = SickLaser("LMS"), SickLaser("PLS")
    assert talk(lms, INSTALL_LMS) == [Ack(), ModeReply(0)]
    assert lms.installation
    assert talk(lms, INSTALL_PLS) == [Ack(), ModeReply(1)]  # wrong password for an LMS
    assert talk(pls, INSTALL_PLS) == [Ack(), ModeReply(0)]
    assert (lms.parity, pls.parity, lms.bytesize, pls.stopbits) == ("N", "E", 8, 1)
    assert (lms.password, pls.password) == (b"SICK_LMS", b"SICK_PLS")


def test_lms_streams_361_values_in_mm_value_0_at_minus_90(step: StepOutput) -> None:
    laser = SickLaser("LMS")
    assert scans(laser, step) == []  # not streaming yet
    talk(laser, INSTALL_LMS, VARIANT_05, START)
    (scan,) = scans(laser, step)
    assert len(scan.values) == 361 and scan.units == RangeUnit.MM
    sim = step.scans[0]
    want = np.minimum(np.rint(sim.ranges.astype(np.float64) * 1000), 8191)  # 8 m mode: 13 bits
    assert np.array_equal(scan.distances(LMS_8M_FORMAT), want)
    assert scan.angles_rad()[0] == pytest.approx(-math.pi / 2)
    assert float(sim.angles[0]) == pytest.approx(-math.pi / 2)


def test_lms_variants_resample_the_laser(step: StepOutput) -> None:
    laser = SickLaser("LMS")
    assert talk(laser, VARIANT_1)[1] == VariantReply(True, 180, 100)
    talk(laser, START)
    (scan,) = scans(laser, step)
    assert len(scan.values) == 181
    full = np.rint(step.scans[0].ranges.astype(np.float64) * 1000)
    assert np.array_equal(scan.distances(), np.minimum(full[::2], 8191))
    # AriaCoda sends resolution 0: accepted as 1 deg
    aria = Telegram.request(0x3B, bytes.fromhex("B4000000")).encode()
    assert talk(laser, aria)[1] == VariantReply(True, 180, 0)
    assert laser.resolution == 100
    assert talk(laser, Telegram.request(0x3B, bytes.fromhex("64003200")).encode())[1] == (
        VariantReply(True, 100, 50)
    )
    assert len(scans(laser, step)[0].values) == 201
    refused = talk(laser, Telegram.request(0x3B, bytes.fromhex("64001900")).encode())  # 0.25
    assert refused[1] == VariantReply(False, 100, 25) and laser.resolution == 50


def test_pls_is_fixed_180_half_degree_in_cm_and_refuses_lms_requests(
    step: StepOutput,
) -> None:
    laser = SickLaser("PLS")
    talk(laser, INSTALL_PLS, START)
    (scan,) = scans(laser, step)
    assert len(scan.values) == 361 and scan.units == RangeUnit.CM
    want = np.rint(step.scans[0].ranges.astype(np.float64) * 100)
    assert np.array_equal(scan.distances(PLS_FORMAT), want)
    for req in (TYPE, VARIANT_05, read_config().encode()):
        got = talk(laser, req)
        assert got[0] == Ack() and isinstance(got[1], Telegram) and got[1].command == 0x92


def test_stop_continuous_and_one_shot_request(step: StepOutput) -> None:
    laser = SickLaser("LMS")
    talk(laser, START)
    assert len(scans(laser, step)) == 1
    assert talk(laser, STOP) == [Ack(), ModeReply(0)]
    assert scans(laser, step) == []
    got = talk(laser, Telegram.request(0x30, b"\x01").encode())  # values once: the last scan
    assert got[0] == Ack() and isinstance(got[1], Scan) and len(got[1].values) == 361


def test_baud_change_is_acknowledged_and_recorded() -> None:
    laser = SickLaser("PLS")
    assert laser.baud == 9600
    talk(laser, INSTALL_PLS)
    assert talk(laser, BAUD_38400) == [Ack(), ModeReply(0)]
    assert laser.baud == 38400 and laser.installation  # still in installation mode (Player)
    talk(laser, BAUD_500K)
    assert laser.baud == 500000
    laser.connect()  # a new session: power-up state
    assert laser.baud == 9600 and not laser.streaming


def test_reset_answers_91_then_the_power_on_telegram() -> None:
    laser = SickLaser("LMS")
    talk(laser, START)
    got = talk(laser, RESET)
    assert got[0] == Ack()
    assert isinstance(got[1], Telegram) and got[1].command == 0x91
    assert got[2] == TypeReply("LMS200;30106", power_on=True)
    assert not laser.streaming


def test_type_status_and_bad_crc() -> None:
    laser = SickLaser("LMS")
    assert talk(laser, TYPE)[1] == TypeReply("LMS200;30106")
    st = talk(laser, STATUS)[1]
    assert isinstance(st, Telegram) and st.command == 0xB1
    assert st.data[107:111] == bytes.fromhex("B4003200")  # 180 deg, 0.5 deg
    assert status_request().encode() == STATUS
    bad = bytearray(START)
    bad[-1] ^= 0x55
    assert talk(laser, bytes(bad)) == [Nak()]
    assert not laser.streaming


def test_aria_config_selects_32m_mode_in_mm(step: StepOutput) -> None:
    """ARIA's laserConnect: 77 00 00 46 00 00 05 01 00 00 02 02 00...; needs install mode."""
    config = bytes.fromhex("000046000005010000020200") + bytes(20)
    laser = SickLaser("LMS")
    write = Telegram.request(0x77, config).encode()
    refused = talk(laser, write)[1]
    assert isinstance(refused, Telegram) and refused.data[0] == 0  # not in installation mode
    talk(laser, INSTALL_LMS)
    ok = talk(laser, write)[1]
    assert isinstance(ok, Telegram) and ok.command == 0xF7 and ok.data[0] == 1
    assert laser.scan_format is LMS_32M_FORMAT and laser.units == RangeUnit.MM
    got = talk(laser, read_config().encode())[1]
    assert isinstance(got, Telegram) and got.command == 0xF4 and got.data == config
    talk(laser, START)
    (scan,) = scans(laser, step)
    far = np.minimum(np.rint(step.scans[0].ranges.astype(np.float64) * 1000), 32767)
    assert np.array_equal(scan.distances(LMS_32M_FORMAT), far)


def test_subrange_streams_b7(step: StepOutput) -> None:
    laser = SickLaser("LMS")
    talk(laser, continuous_subrange(11, 20).encode())
    host = SickStream(Direction.FROM_SENSOR)
    (tg,) = host.feed(laser.on_step(step))
    assert isinstance(tg, Telegram) and tg.command == 0xB7
    assert tg.data[:4] == bytes.fromhex("0B001400") and (tg.data[4] | tg.data[5] << 8) & 0x3FF == 10


def test_unknown_request_gets_a_nack_telegram_and_garbage_is_skipped() -> None:
    laser = SickLaser("LMS")
    got = talk(laser, b"\x99\x42\x17" + Telegram.request(0x55).encode() + START)
    assert got[0] == Ack() and isinstance(got[1], Telegram) and got[1].command == 0x92
    assert got[2:] == [Ack(), ModeReply(0)]
    assert laser.stats.nacks == 1 and laser.stream_stats()["garbage_bytes"] >= 3
