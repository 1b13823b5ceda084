"""The msgpack codec: round trips for every packet type, and only ProtocolError for bad input."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsoc.protocol import (
    Cmd,
    Command,
    CommandBatch,
    Event,
    EventKind,
    ProtocolError,
    RangeScan,
    RobotInfo,
    SensorGeometry,
    Sip,
    WorldDescription,
    decode,
    encode,
    keys,
)
from hsoc.protocol.commands import ARG_KIND

finite = st.floats(allow_nan=False, allow_infinity=False, width=64, min_value=-1e9, max_value=1e9)
pos = st.floats(min_value=0.0, max_value=1e6, allow_nan=False)
f32 = st.floats(min_value=0.0, max_value=1e4, allow_nan=False, width=32)
small_int = st.integers(min_value=0, max_value=2**40)
#: A command's sender: empty or one key chunk (protocol.keys.check_id).
clients = st.from_regex(r"\A[A-Za-z0-9_.\-]{0,64}\Z")
name = st.text(
    alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=1, max_size=20
)
pt2 = st.tuples(finite, finite)

sips = st.builds(
    Sip,
    seq=small_int,
    t=finite,
    x=finite,
    y=finite,
    th=finite,
    v=finite,
    w=finite,
    stall=st.booleans(),
    bumpers=st.integers(0, 0xFFFF),
    motors=st.booleans(),
    battery=finite,
    target=st.none() | pt2,
    captures=small_int,
    collisions=small_int,
    controller=st.none() | name,
    nev=small_int,
)


@st.composite
def scans(draw: st.DrawFn) -> RangeScan:
    n = draw(st.integers(0, 400))
    ranges = np.array(draw(st.lists(f32, min_size=n, max_size=n)), dtype=np.float32)
    angles = np.array(
        draw(st.lists(st.floats(-4, 4, width=32), min_size=n, max_size=n)), dtype=np.float32
    )
    return RangeScan(draw(small_int), draw(finite), draw(name), ranges, angles, draw(pos))


msgpack_leaf = st.none() | st.booleans() | st.integers(-(2**63), 2**63 - 1) | finite | st.text()
data_maps = st.dictionaries(
    st.text(max_size=10),
    st.recursive(msgpack_leaf, lambda c: st.lists(c, max_size=4), max_leaves=8),
    max_size=5,
)
events = st.builds(
    Event,
    seq=small_int,
    t=finite,
    kind=st.sampled_from(list(EventKind)),
    data=data_maps,
    n=small_int,
)


@st.composite
def commands(draw: st.DrawFn) -> Command:
    cmd = draw(st.sampled_from(list(Cmd)))
    kind = ARG_KIND[cmd]
    arg: object
    if kind == "none":
        arg = None
    elif kind == "opt_num":
        arg = draw(st.none() | finite)
    elif kind == "num":
        arg = draw(finite)
    elif kind == "int":
        arg = draw(st.integers(-1000, 1000))
    elif kind == "bool01":
        arg = draw(st.sampled_from([0, 1]))
    elif kind == "opt_int":
        arg = draw(st.none() | st.integers(0, 2**31))
    elif kind == "pos_int_opt":
        arg = draw(st.none() | st.integers(1, 1000))
    elif kind == "vec2":
        arg = draw(st.tuples(finite, finite))
    elif kind == "vec3":
        arg = draw(st.tuples(finite, finite, finite))
    else:
        arg = draw(name)
    return Command(cmd, arg, client=draw(clients), n=draw(small_int))  # type: ignore[arg-type]


geoms = st.builds(
    SensorGeometry,
    device=name,
    angles=st.lists(st.floats(-4, 4, width=32), max_size=50).map(tuple),
    max_range=pos,
    mount=st.tuples(finite, finite, finite),
    cone=pos,
)
infos = st.builds(
    RobotInfo,
    name=name,
    kind=st.sampled_from(["sim", "pioneer"]),
    robot_class=name,
    subclass=st.text(max_size=5),
    cycle=st.floats(min_value=1e-3, max_value=10),
    radius=pos,
    max_vel=pos,
    max_rvel=pos,
    sensors=st.lists(geoms, max_size=3).map(tuple),
    clock=st.sampled_from(["realtime", "lockstep"]),
    model=name,
    world=st.none() | name,
    watchdog=pos,
    protocol=st.just(1),
)
worlds = st.builds(
    WorldDescription,
    name=name,
    size=st.tuples(st.floats(0.1, 1e3), st.floats(0.1, 1e3)),
    obstacles=st.lists(st.lists(pt2, min_size=3, max_size=6).map(tuple), max_size=5).map(tuple),
    targets=st.lists(pt2, max_size=10).map(tuple),
    target_radius=pos,
    robot_start=st.tuples(finite, finite, finite),
    robot_radius=pos,
    target_index=st.integers(0, 100),
)
batches = st.builds(
    CommandBatch,
    cmds=st.lists(commands().map(lambda c: (c.cmd, c.arg)), min_size=1, max_size=8).map(tuple),
    client=clients,
    n=small_int,
)
packets = sips | scans() | events | commands() | batches | infos | worlds


@settings(max_examples=300)
@given(packets)
def test_round_trip(packet: object) -> None:
    back = decode(encode(packet))  # type: ignore[arg-type]
    assert type(back) is type(packet)
    assert back == packet


@settings(max_examples=100)
@given(packets)
def test_expect_refuses_other_types(packet: object) -> None:
    data = encode(packet)  # type: ignore[arg-type]
    other = Sip if not isinstance(packet, Sip) else Command
    with pytest.raises(ProtocolError, match="expected"):
        decode(data, other)


@settings(max_examples=2000)
@given(st.binary(max_size=300))
def test_arbitrary_bytes_raise_only_protocol_error(data: bytes) -> None:
    try:
        decode(data)
    except ProtocolError:
        pass


@settings(max_examples=1000)
@given(packets, st.data())
def test_mutated_packets_raise_only_protocol_error(packet: object, data: st.DataObject) -> None:
    raw = bytearray(encode(packet))  # type: ignore[arg-type]
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(raw)))
    try:
        decode(bytes(raw[:cut]))
    except ProtocolError:
        pass


@settings(max_examples=500)
@given(
    st.dictionaries(
        st.sampled_from(
            [
                "v",
                "type",
                "seq",
                "t",
                "pose",
                "cmd",
                "arg",
                "kind",
                "ranges",
                "angles",
                "data",
                "name",
                "sensors",
            ]
        ),
        st.recursive(
            msgpack_leaf | st.binary(max_size=16),
            lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=3), c, max_size=3),
            max_leaves=10,
        ),
    ),
    st.sampled_from(["sip", "ranges", "event", "cmd", "info", "world"]),
)
def test_wrong_fields_raise_only_protocol_error(m: dict[str, object], tname: str) -> None:
    m = {**m, "v": 1, "type": tname}
    try:
        decode(msgpack.packb(m, use_bin_type=True))
    except ProtocolError:
        pass


def _cmd_map(**kw: object) -> bytes:
    return msgpack.packb({"v": 1, "type": "cmd", "client": "c", "n": 1, **kw})


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        (b"", "not a msgpack packet"),
        (b"\xc1", "not a msgpack packet"),
        (msgpack.packb([1, 2]), "must be a msgpack map"),
        (msgpack.packb({"v": 99, "type": "sip"}), "protocol version 99 is not supported"),
        (msgpack.packb({"type": "sip"}), "protocol version None"),
        (msgpack.packb({"v": 1, "type": "nope"}), "unknown packet type 'nope'"),
        (_cmd_map(cmd="FLY"), "field 'cmd' is 'FLY', not a known command"),
        (_cmd_map(cmd="DHEAD"), "field 'arg' of DHEAD must be a number, got nil"),
        (_cmd_map(cmd="DHEAD", arg="left"), "must be a number, got str"),
        (_cmd_map(cmd="DHEAD", arg=math.nan), "must be finite"),
        (_cmd_map(cmd="ENABLE", arg=2), "must be 0 or 1"),
        (_cmd_map(cmd="STOP", arg=1), "must be absent"),
        (_cmd_map(cmd="SIM_SET_POSE", arg=[1, 2]), "must be a list of 3 numbers"),
        (_cmd_map(cmd="SIM_STEP", arg=0), "between 1 and 1000"),
        (_cmd_map(cmd="SIM_LOAD_WORLD", arg=""), "non-empty string"),
        (msgpack.packb({"v": 1, "type": "cmds", "cmds": []}), "must hold 1 to 64 commands"),
        (msgpack.packb({"v": 1, "type": "cmds", "cmds": [["DHEAD"]]}), r"cmds\[0\]' must be a"),
        (
            msgpack.packb({"v": 1, "type": "cmds", "cmds": [["VEL", 0.1], ["DHEAD", "x"]]}),
            r"cmds\[1\].arg' of DHEAD must be a number",
        ),
        (msgpack.packb({"v": 1, "type": "sip", "seq": 1}), "sip: field 'pose' is missing"),
        (
            msgpack.packb({"v": 1, "type": "event", "seq": 1, "t": 0.0, "kind": "boom"}),
            "field 'kind' is 'boom'",
        ),
        (
            msgpack.packb(
                {
                    "v": 1,
                    "type": "ranges",
                    "seq": 1,
                    "t": 0.0,
                    "dev": "laser",
                    "ranges": b"\x00\x00\x80\x3f",
                    "angles": b"",
                    "max": 5.0,
                },
                use_bin_type=True,
            ),
            "has 0 values for 1 ranges",
        ),
        (
            msgpack.packb(
                {
                    "v": 1,
                    "type": "ranges",
                    "seq": 1,
                    "t": 0.0,
                    "dev": "laser",
                    "ranges": b"\x00\x00\x80",
                    "angles": b"",
                    "max": 5.0,
                },
                use_bin_type=True,
            ),
            "not a whole number of float32",
        ),
    ],
)
def test_clear_messages(payload: bytes, message: str) -> None:
    with pytest.raises(ProtocolError, match=message.replace("(", r"\(").replace(")", r"\)")):
        decode(payload)


def test_command_by_number_and_name() -> None:
    by_num = decode(_cmd_map(cmd=13, arg=0.25), Command)
    by_name = decode(_cmd_map(cmd="dhead", arg=0.25), Command)
    assert by_num == by_name
    assert by_num.cmd is Cmd.DHEAD and by_num.cmd == 13
    assert decode(_cmd_map(cmd="STEP"), Command).cmd is Cmd.SIM_STEP


def test_pioneer_numbers() -> None:
    expected = {
        "PULSE": 0,
        "OPEN": 1,
        "CLOSE": 2,
        "ENABLE": 4,
        "SETO": 7,
        "VEL": 11,
        "HEAD": 12,
        "DHEAD": 13,
        "RVEL": 21,
        "STOP": 29,
        "E_STOP": 55,
        "SIM_STEP": 64,
        "SIM_SET_POSE": 224,
        "SIM_RESET": 225,
    }
    assert {k: int(Cmd[k]) for k in expected} == expected


def test_keys() -> None:
    assert keys.sip("r1") == "hsoc/robot/r1/sip"
    assert keys.ranges("r1", "laser") == "hsoc/robot/r1/ranges/laser"
    assert keys.alive("r1") == "@hsoc/robot/r1"
    assert keys.control("r1", "me") == "@hsoc/robot/r1/control/me"
    assert keys.robot_id_of("@hsoc/robot/r7") == "r7"
    assert keys.robot_id_of("hsoc/robot/r7/sip") == "r7"
    for bad in ["", "a/b", "a*", "@x", "a b", "x" * 65]:
        with pytest.raises(ValueError):
            keys.sip(bad)


def test_encode_refuses_non_packets() -> None:
    with pytest.raises(TypeError):
        encode({"v": 1})  # type: ignore[arg-type]
