"""The standard SIP (reference section 4.1): layout, optional tail, bit fields, SI views."""

from __future__ import annotations

import math
import struct
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsoc.protocol.pioneer import (
    SIP_MOVING,
    SIP_STOPPED,
    Odometry,
    PioneerError,
    RawPacket,
    Sip,
    decode_packet,
    units_for,
)
from hsoc.protocol.pioneer.sip import TAIL_FIELDS

P3 = units_for("p3dx")
P1 = units_for("psos1m")


def sip_bytes(*, tail: bytes = b"", sonars: list[tuple[int, int]] | None = None) -> bytes:
    """A SIP's data written by hand at the reference's offsets (offset 0 = the type byte)."""
    sonars = sonars or []
    d = struct.pack(
        "<HHhhhBHhHBB", 100, 200, -1024, -50, 60, 121, 0x0301, 512, 0x0003, 45, len(sonars)
    )
    for num, rng in sonars:
        d += struct.pack("<BH", num, rng)
    return d + tail


def test_offsets_follow_the_reference_layout() -> None:
    data = sip_bytes(sonars=[(0, 1500), (7, 300)])
    sip = Sip.decode(RawPacket(SIP_MOVING, data))
    assert (sip.xpos, sip.ypos, sip.thpos, sip.lvel, sip.rvel) == (100, 200, -1024, -50, 60)
    assert (sip.battery, sip.stall_bumpers, sip.control, sip.flags, sip.compass) == (
        121, 0x0301, 512, 0x0003, 45,
    )  # fmt: skip
    assert sip.sonars == ((0, 1500), (7, 300))
    assert sip.grip_state is None and sip.extra == b""
    assert sip.moving
    # the reference's byte offsets, counted from the type byte
    full = bytes((SIP_MOVING,)) + data
    assert full[11] == 121  # BATTERY
    assert full[19] == 2  # SONAR COUNT
    assert full[20] == 0 and full[21:23] == (1500).to_bytes(2, "little")
    assert Sip.decode(RawPacket(SIP_MOVING, data)).data() == data


def test_bit_fields() -> None:
    sip = Sip(stall_bumpers=0x0100 | (0b101 << 9) | 0x0001 | (0b11 << 1), flags=1)
    assert sip.left_stall and sip.right_stall
    assert sip.front_bumpers == 0b101
    assert sip.rear_bumpers == 0b11
    assert sip.motors_enabled
    assert not Sip(flags=0x20).motors_enabled
    assert not Sip(ptype=SIP_STOPPED).moving


def test_tail_is_optional_field_by_field() -> None:
    base = sip_bytes()
    # ends after DIGOUT (P2OS / PSOS)
    psos = Sip.decode(RawPacket(0x32, base + bytes([1, 2, 3, 4, 5])))
    assert (psos.grip_state, psos.anport, psos.analog, psos.digin, psos.digout) == (1, 2, 3, 4, 5)
    assert psos.timer == 1 | (2 << 8)  # PSOS/Player: "input timer"
    assert psos.battery_x10 is None
    # ARCOS tail up to ROTVEL
    arcos_tail = bytes([0, 0, 0, 0, 0]) + struct.pack("<Hbh", 128, -1, -455)
    arcos = Sip.decode(RawPacket(0x32, base + arcos_tail))
    assert (arcos.battery_x10, arcos.charge_state, arcos.rotvel) == (128, -1, -455)
    assert arcos.fault_flags is None
    # every field, and bytes beyond them kept in extra
    vals = {
        "grip_state": 1, "anport": 2, "analog": 3, "digin": 4, "digout": 5, "battery_x10": 129,
        "charge_state": 2, "rotvel": 300, "fault_flags": 0x8001, "latvel": -5, "temperature": -127,
        "state_of_charge": 99, "uc_time": 123456789, "flags3": 0xDEADBEEF,
    }  # fmt: skip
    tail = b"".join(struct.pack("<" + code, vals[name]) for name, code in TAIL_FIELDS)
    full = Sip.decode(RawPacket(0x33, base + tail + b"\x99\x98"))
    for name, v in vals.items():
        assert getattr(full, name) == v
    assert full.extra == b"\x99\x98"
    assert full.data() == base + tail + b"\x99\x98"


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (bytes(18), "too short: 18 data bytes"),
        (sip_bytes()[:-1] + b"\x02", "sonar count 2 needs 25 data bytes, got 19"),
        (sip_bytes(tail=bytes(5) + b"\x01"), "field BATTERY_X10 at data offset 24 needs 2 bytes"),
    ],
)
def test_decode_errors(data: bytes, message: str) -> None:
    with pytest.raises(PioneerError, match=message):
        Sip.decode(RawPacket(0x32, data))


def test_not_a_sip() -> None:
    with pytest.raises(PioneerError, match="not a SIP"):
        Sip.decode(RawPacket(0x20, sip_bytes()))


def test_encode_checks_fields() -> None:
    with pytest.raises(PioneerError, match="xpos=70000 out of range"):
        Sip(xpos=70000).encode()
    with pytest.raises(PioneerError, match="rotvel is set but the earlier tail field grip_state"):
        Sip(rotvel=5).encode()
    with pytest.raises(PioneerError, match=r"0x30\.\.0x3F"):
        Sip(ptype=0x20).encode()


u16 = st.integers(0, 0xFFFF)
i16 = st.integers(-0x8000, 0x7FFF)
u8 = st.integers(0, 0xFF)


@st.composite
def sips(draw: st.DrawFn) -> Sip:
    ntail = draw(st.integers(0, len(TAIL_FIELDS)))
    ranges = {
        "B": u8,
        "b": st.integers(-128, 127),
        "H": u16,
        "h": i16,
        "I": st.integers(0, 2**32 - 1),
    }
    tail = {name: draw(ranges[code]) for name, code in TAIL_FIELDS[:ntail]}
    extra = draw(st.binary(max_size=4)) if ntail == len(TAIL_FIELDS) else b""
    return Sip(
        draw(st.integers(0x30, 0x3F)),
        draw(u16), draw(u16), draw(i16), draw(i16), draw(i16), draw(u8), draw(u16), draw(i16),
        draw(u16), draw(u8),
        sonars=tuple(draw(st.lists(st.tuples(u8, u16), max_size=16))),
        extra=extra,
        **tail,
    )  # fmt: skip


@settings(max_examples=300)
@given(sips())
def test_round_trip(sip: Sip) -> None:
    assert Sip.decode(decode_packet(sip.encode())) == sip


def test_to_si() -> None:
    sip = Sip(
        SIP_MOVING, xpos=1000, ypos=0x7FFF, thpos=1024, lvel=100, rvel=300, battery=125,
        sonars=((2, 1000),), flags=1,
    )  # fmt: skip
    si = sip.to_si(P3)
    assert si.x == pytest.approx(0.485)
    assert si.y == pytest.approx(-0.000485)  # 15-bit, read as signed
    assert si.th == pytest.approx(math.pi / 2)
    assert (si.left_vel, si.right_vel, si.v) == pytest.approx((0.1, 0.3, 0.2))
    assert si.w == pytest.approx(100 * 0.0056)  # no ROTVEL: from the wheels
    assert si.battery == pytest.approx(12.5)
    assert si.sonar == {2: pytest.approx(1.0)}
    assert si.motors_enabled and si.moving
    # ROTVEL (0.1 deg/s) and BATTERYX10 win when present
    arcos = replace(sip, grip_state=0, anport=0, analog=0, digin=0, digout=0, battery_x10=131,
                    charge_state=0, rotvel=-450)  # fmt: skip
    assert arcos.to_si(P3).w == pytest.approx(math.radians(-45))
    assert arcos.to_si(P3).battery == pytest.approx(13.1)
    # Pioneer 1 units
    p1 = Sip(xpos=1000, thpos=512, lvel=10, rvel=10, sonars=((0, 1000),)).to_si(P1)
    assert p1.x == pytest.approx(0.05066)
    assert p1.th == pytest.approx(math.pi)
    assert p1.v == pytest.approx(0.025332)
    assert p1.sonar[0] == pytest.approx(0.1734)


@settings(max_examples=200)
@given(
    st.floats(-7.0, 7.0), st.floats(-7.0, 7.0), st.floats(-3.1, 3.1),
    st.floats(-1.0, 1.0), st.floats(-2.0, 2.0), st.sampled_from(["p3dx", "p2dx", "psos1m"]),
)  # fmt: skip
def test_from_si_to_si(x: float, y: float, th: float, v: float, w: float, model: str) -> None:
    units = units_for(model)
    if model == "psos1m":  # 15 bits x 0.05066 mm: +-0.83 m before the wrap
        x, y = x / 10, y / 10
    sip = Sip.from_si(units, x=x, y=y, th=th, v=v, w=w, battery=12.3, sonar={0: 2.0, 4: 0.5})
    si = Sip.decode(decode_packet(sip.encode())).to_si(units)
    assert si.x == pytest.approx(x, abs=units.dist_conv / 1000)
    assert si.y == pytest.approx(y, abs=units.dist_conv / 1000)
    assert abs(math.remainder(si.th - th, 2 * math.pi)) <= math.pi / units.units_per_rev + 1e-9
    assert si.v == pytest.approx(v, abs=units.vel_conv / 1000)
    assert si.w == pytest.approx(w, abs=0.002)  # ROTVEL in 0.1 deg/s
    assert si.battery == pytest.approx(12.3)
    assert si.sonar[4] == pytest.approx(0.5, abs=units.range_conv / 1000)
    assert si.moving == (sip.lvel != 0 or sip.rvel != 0)


def test_from_si_without_extended_tail_ends_after_digout() -> None:
    sip = Sip.from_si(P1, x=0.1, y=0.0, th=0.0, extended=False)
    assert sip.digout == 0 and sip.battery_x10 is None
    assert len(sip.data()) == 19 + 5


def test_odometry_unwraps_the_15_bit_positions() -> None:
    odo = Odometry(P1)
    x_units = 0x7F00
    first = odo.update(Sip(xpos=x_units))
    assert first[0] == pytest.approx(P1.dist_m(x_units - 0x8000))  # starts signed
    total = 0
    for _ in range(100):  # drive forward 0x0800 units per cycle, past several wraps
        x_units = (x_units + 0x800) & 0x7FFF
        total += 0x800
        x, _, _ = odo.update(Sip(xpos=x_units))
    assert x == pytest.approx(P1.dist_m(0x7F00 - 0x8000 + total))
    odo.reset()
    assert odo.update(Sip(xpos=5))[0] == pytest.approx(P1.dist_m(5))


@settings(max_examples=500)
@given(st.integers(0x30, 0x3F), st.binary(max_size=120))
def test_decode_raises_only_its_own_error(ptype: int, data: bytes) -> None:
    try:
        Sip.decode(RawPacket(ptype, data))
    except PioneerError:
        pass
