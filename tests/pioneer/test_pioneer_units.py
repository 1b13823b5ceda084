"""Unit tables (reference section 4.2) and position unwrapping."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsoc.protocol.pioneer import GENERIC, UNIT_TABLES, PioneerError, units_for, unwrap_pos
from hsoc.protocol.pioneer.units import round_half_away, signed_pos

#: name: (AngleConvFactor, units/rev, DistConvFactor, VelConvFactor, RangeConvFactor, Vel2Divisor)
TABLE_4_2 = {
    "pion1m": (0.0061359, 1024, 0.05066, 2.5332, 0.1734, 4),
    "psos1m": (0.0061359, 1024, 0.05066, 2.5332, 0.1734, 4),
    "psos43m": (0.0061359, 1024, 0.05066, 2.5332, 0.1734, 4),
    "pion1x": (0.0061359, 1024, 0.05066, 2.5332, 0.1734, 4),
    "psos1x": (0.0061359, 1024, 0.05066, 2.5332, 0.1734, 4),
    "p2dx": (0.001534, 4096, 0.84, 1.0, 0.268, 20),
    "p2de": (0.001534, 4096, 0.969, 1.0, 0.268, 20),
    "p2df": (0.001534, 4096, 0.485, 1.0, 0.268, 20),
    "p2d8": (0.001534, 4096, 0.485, 1.0, 1.0, 20),
    "p3dx": (0.00153, 4096, 0.485, 1.0, 1.0, 20),
    "generic": (0.001534, 4096, 1.0, 1.0, 1.0, 20),
}


@pytest.mark.parametrize("name", sorted(TABLE_4_2))
def test_tables_are_the_reference_values(name: str) -> None:
    t = UNIT_TABLES[name]
    assert (
        t.angle_conv,
        t.units_per_rev,
        t.dist_conv,
        t.vel_conv,
        t.range_conv,
        t.vel2_divisor,
    ) == TABLE_4_2[name]


def test_p1_and_p2_specifics() -> None:
    assert units_for("psos1m").diff_conv == pytest.approx(1 / 300)
    assert units_for("p2dx").diff_conv == units_for("p3dx").diff_conv == 0.0056
    assert units_for("pionat").dist_conv == 0.07
    assert units_for("pionat").units_per_rev == 1024
    # the angle factors are 2*pi / units-per-rev, to the precision the table gives
    assert units_for("psos1m").angle_conv == pytest.approx(2 * math.pi / 1024, rel=1e-5)
    assert units_for("p2dx").angle_conv == pytest.approx(2 * math.pi / 4096, rel=1e-3)


def test_units_for_is_case_insensitive_and_falls_back() -> None:
    assert units_for("P3DX").name == "p3dx"
    assert units_for("  PSOS1M ").name == "psos1m"
    assert units_for("nosuchbot") is GENERIC
    with pytest.raises(PioneerError, match="no unit table"):
        units_for("nosuchbot", strict=True)


def test_conversions() -> None:
    p1, p3 = units_for("psos1m"), units_for("p3dx")
    assert p1.angle_rad(256) == pytest.approx(math.pi / 2)  # 1024 units/rev
    assert p3.angle_rad(1024) == pytest.approx(math.pi / 2)  # 4096 units/rev
    assert p3.angle_rad(2048) == pytest.approx(math.pi)
    assert p3.angle_rad(-1024) == pytest.approx(-math.pi / 2)
    assert p3.angle_rad(3072) == pytest.approx(-math.pi / 2)
    assert p1.dist_m(1000) == pytest.approx(0.05066)
    assert p1.vel_m_s(100) == pytest.approx(0.25332)
    assert p1.range_m(1000) == pytest.approx(0.1734)
    assert p3.battery_v(121) == pytest.approx(12.1)
    assert p3.rot_vel_rad_s(-100, 100) == pytest.approx(0.56)  # (r - l)/2 * diff
    assert p3.pos_units(-0.000485) == 0x7FFF  # 15-bit two's complement
    assert signed_pos(0x7FFF) == -1 and signed_pos(0x3FFF) == 0x3FFF


@settings(max_examples=300)
@given(st.floats(-math.pi, math.pi), st.sampled_from(sorted(UNIT_TABLES)))
def test_angle_round_trip(th: float, name: str) -> None:
    t = UNIT_TABLES[name]
    back = t.angle_rad(t.angle_units(th))
    err = math.remainder(back - th, 2 * math.pi)
    assert abs(err) <= math.pi / t.units_per_rev + 1e-9


@settings(max_examples=300)
@given(st.floats(-0.5, 0.5), st.floats(-1.0, 1.0), st.sampled_from(sorted(UNIT_TABLES)))
def test_wheel_speeds_give_back_v_and_w(v: float, w: float, name: str) -> None:
    t = UNIT_TABLES[name]
    left, right = t.wheel_vel_units(v, w)
    assert (t.vel_m_s(left) + t.vel_m_s(right)) / 2 == pytest.approx(v, abs=t.vel_conv / 1000)
    tol = t.vel_conv * t.diff_conv
    assert t.rot_vel_rad_s(left, right) == pytest.approx(w, abs=tol)


@settings(max_examples=300)
@given(st.integers(0, 0x7FFF), st.integers(-0x0FFF, 0x0FFF))
def test_unwrap_pos(start: int, delta: int) -> None:
    assert unwrap_pos(start, (start + delta) & 0x7FFF) == delta


def test_round_half_away() -> None:
    assert [round_half_away(x) for x in (0.5, 1.5, 2.5, -0.5, -1.5, -2.5, 0.49)] == [
        1, 2, 3, -1, -2, -3, 0,
    ]  # fmt: skip
    with pytest.raises(PioneerError, match="non-finite"):
        round_half_away(float("inf"))
