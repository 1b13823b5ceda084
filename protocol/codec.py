"""The msgpack codec: one :func:`encode`, one :func:`decode`, one error type.

Every payload is a msgpack map with the protocol version ``v`` and a ``type``. Decoding validates
every field and raises :class:`ProtocolError` -- never anything else -- for garbage bytes, a wrong
version, a missing field, a wrong type or a bad value::

    data = encode(Command(Cmd.DHEAD, 0.1, client="me"))
    cmd = decode(data, Command)          # ProtocolError if it is not a valid command

Range arrays travel as little-endian float32 ``bin`` fields: compact and decoded without a loop.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from typing import Any, TypeVar, overload

import msgpack
import numpy as np

from .commands import ARG_KIND, Cmd, parse_cmd
from .errors import ProtocolError
from .packets import (
    PROTOCOL_VERSION,
    Command,
    CommandBatch,
    Event,
    EventKind,
    Packet,
    RangeScan,
    RobotInfo,
    SensorGeometry,
    Sip,
    WorldDescription,
)

P = TypeVar("P", bound=Packet)

#: Upper bounds that keep a hostile payload from allocating much: no legitimate packet comes near.
MAX_PAYLOAD = 4 * 1024 * 1024
#: The longest string argument of a command (a world's name or path, a configuration).
MAX_TEXT_ARG = 1024
#: The most cycles one SIM_STEP may ask for (100 s of a 10 Hz robot); the server runs them one
#: a loop turn, so an E-stop or a signal gets through between any two.
MAX_SIM_STEP = 1000
#: A command's sender: empty (the key says who) or one key chunk, as ``keys.check_id`` has it.
_CLIENT = re.compile(r"^[A-Za-z0-9_.\-]{0,64}$")
MAX_BEAMS = 100_000
_F32 = np.dtype("<f4")


# ---------------------------------------------------------------- field readers


class _Reader:
    """Reads typed fields out of one decoded map, naming the packet type in every error."""

    __slots__ = ("m", "what")

    def __init__(self, m: Mapping[str, Any], what: str) -> None:
        self.m = m
        self.what = what

    def fail(self, key: str, reason: str) -> ProtocolError:
        return ProtocolError(f"{self.what}: field '{key}' {reason}")

    def raw(self, key: str, default: Any = ..., optional: bool = False) -> Any:
        if key in self.m:
            return self.m[key]
        if default is not ... or optional:
            return None if default is ... else default
        raise self.fail(key, "is missing")

    def integer(self, key: str, default: Any = ..., lo: int | None = None) -> int:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(key, f"must be an integer, got {_tname(v)}")
        if lo is not None and v < lo:
            raise self.fail(key, f"must be >= {lo}, got {v}")
        return v

    def number(self, key: str, default: Any = ..., lo: float | None = None) -> float:
        v = self.raw(key, default)
        return _finite(v, lambda r: self.fail(key, r), lo)

    def flag(self, key: str, default: Any = ...) -> bool:
        v = self.raw(key, default)
        if not isinstance(v, bool):
            raise self.fail(key, f"must be true or false, got {_tname(v)}")
        return v

    def text(self, key: str, default: Any = ..., nonempty: bool = True) -> str:
        v = self.raw(key, default)
        if not isinstance(v, str):
            raise self.fail(key, f"must be a string, got {_tname(v)}")
        if nonempty and not v:
            raise self.fail(key, "must not be empty")
        return v

    def opt_text(self, key: str) -> str | None:
        v = self.raw(key, optional=True)
        if v is None:
            return None
        if not isinstance(v, str):
            raise self.fail(key, f"must be a string or nil, got {_tname(v)}")
        return v

    def vec(self, key: str, n: int, default: Any = ..., optional: bool = False) -> Any:
        v = self.raw(key, default, optional)
        if v is None and optional:
            return None
        return _vec(v, n, lambda r: self.fail(key, r))

    def f32(self, key: str) -> np.ndarray:
        v = self.raw(key)
        if not isinstance(v, bytes):
            raise self.fail(key, f"must be float32 bytes, got {_tname(v)}")
        if len(v) % 4:
            raise self.fail(key, f"has {len(v)} bytes, not a whole number of float32")
        if len(v) // 4 > MAX_BEAMS:
            raise self.fail(key, f"has {len(v) // 4} values, more than {MAX_BEAMS}")
        a = np.frombuffer(v, dtype=_F32)  # a read-only view: no copy on little-endian hosts
        return a if a.dtype.isnative else a.astype(np.float32)

    def items(self, key: str, default: Any = ...) -> list[Any]:
        v = self.raw(key, default)
        if not isinstance(v, list):
            raise self.fail(key, f"must be a list, got {_tname(v)}")
        return v


def _short(v: object, n: int = 80) -> str:
    """``repr(v)``, clipped: an error must not repeat a sender's payload."""
    text = repr(v)
    return text if len(text) <= n else f"{text[:n]}... ({len(text)} characters)"


def _tname(v: object) -> str:
    return "nil" if v is None else type(v).__name__


def _finite(v: object, fail: Callable[[str], ProtocolError], lo: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise fail(f"must be a number, got {_tname(v)}")
    f = float(v)
    if not math.isfinite(f):
        raise fail(f"must be finite, got {f}")
    if lo is not None and f < lo:
        raise fail(f"must be >= {lo}, got {f}")
    return f


def _vec(v: object, n: int, fail: Callable[[str], ProtocolError]) -> tuple[float, ...]:
    if not isinstance(v, list | tuple) or len(v) != n:
        raise fail(f"must be a list of {n} numbers, got {_tname(v)}")
    return tuple(_finite(x, fail) for x in v)


def _f32bytes(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=_F32).tobytes()


# ---------------------------------------------------------------- per-type encoders


def _enc_sip(p: Sip) -> dict[str, Any]:
    return {
        "seq": p.seq,
        "t": p.t,
        "pose": [p.x, p.y, p.th],
        "vel": [p.v, p.w],
        "stall": p.stall,
        "bump": p.bumpers,
        "motors": p.motors,
        "batt": p.battery,
        "target": None if p.target is None else [p.target[0], p.target[1]],
        "caps": p.captures,
        "cols": p.collisions,
        "ctl": p.controller,
        "nev": p.nev,
    }


def _dec_sip(r: _Reader) -> Sip:
    x, y, th = r.vec("pose", 3)
    v, w = r.vec("vel", 2)
    tgt = r.vec("target", 2, optional=True)
    return Sip(
        seq=r.integer("seq", lo=0),
        t=r.number("t"),
        x=x,
        y=y,
        th=th,
        v=v,
        w=w,
        stall=r.flag("stall"),
        bumpers=r.integer("bump", lo=0),
        motors=r.flag("motors"),
        battery=r.number("batt"),
        target=None if tgt is None else (tgt[0], tgt[1]),
        captures=r.integer("caps", 0, lo=0),
        collisions=r.integer("cols", 0, lo=0),
        controller=r.opt_text("ctl"),
        nev=r.integer("nev", 0, lo=0),
    )


def _enc_ranges(p: RangeScan) -> dict[str, Any]:
    return {
        "seq": p.seq,
        "t": p.t,
        "dev": p.device,
        "ranges": _f32bytes(p.ranges),
        "angles": _f32bytes(p.angles),
        "max": p.max_range,
    }


def _dec_ranges(r: _Reader) -> RangeScan:
    ranges = r.f32("ranges")
    angles = r.f32("angles")
    if ranges.shape != angles.shape:
        raise r.fail("angles", f"has {angles.size} values for {ranges.size} ranges")
    # min >= 0 is False for a NaN too; max < inf catches +inf: two passes instead of four
    if ranges.size and not (ranges.min() >= 0.0 and ranges.max() < np.inf):
        raise r.fail("ranges", "must be finite and non-negative")
    if not np.isfinite(angles).all():
        raise r.fail("angles", "must be finite")
    return RangeScan(
        seq=r.integer("seq", lo=0),
        t=r.number("t"),
        device=r.text("dev"),
        ranges=ranges,
        angles=angles,
        max_range=r.number("max", lo=0.0),
    )


def _enc_event(p: Event) -> dict[str, Any]:
    return {"seq": p.seq, "t": p.t, "kind": str(p.kind), "data": p.data, "n": p.n}


def _dec_event(r: _Reader) -> Event:
    kind = r.text("kind")
    try:
        k = EventKind(kind)
    except ValueError:
        known = ", ".join(e.value for e in EventKind)
        raise r.fail("kind", f"is {_short(kind)}, not one of: {known}") from None
    data = r.raw("data", {})
    if not isinstance(data, dict):
        raise r.fail("data", f"must be a map, got {_tname(data)}")
    return Event(
        seq=r.integer("seq", lo=0), t=r.number("t"), kind=k, data=data, n=r.integer("n", 0, lo=0)
    )


def _enc_cmd(p: Command) -> dict[str, Any]:
    arg = list(p.arg) if isinstance(p.arg, tuple) else p.arg
    return {"cmd": p.cmd.name, "arg": arg, "client": p.client, "n": p.n}


def _cmd_arg(r: _Reader, raw: object, arg: object, where: str = "") -> tuple[Cmd, Any]:
    try:
        cmd = parse_cmd(raw)
    except (KeyError, ValueError):
        raise r.fail(
            f"{where}cmd", f"is {_short(raw)}, not a known command name or number"
        ) from None
    return cmd, _check_arg(cmd, arg, lambda why: r.fail(f"{where}arg", f"of {cmd.name} {why}"))


def _client(r: _Reader) -> str:
    name = r.text("client", "", nonempty=False)
    if not _CLIENT.fullmatch(name):
        raise r.fail("client", f"must be empty or 1-64 of A-Z a-z 0-9 _ . -, got {_short(name)}")
    return name


def _dec_cmd(r: _Reader) -> Command:
    cmd, arg = _cmd_arg(r, r.raw("cmd"), r.raw("arg", None))
    return Command(cmd=cmd, arg=arg, client=_client(r), n=r.integer("n", 0))


#: The most commands one batch may carry; a cycle needs a handful.
MAX_BATCH = 64


def _enc_cmds(p: CommandBatch) -> dict[str, Any]:
    cmds = [[c.name, list(a) if isinstance(a, tuple) else a] for c, a in p.cmds]
    return {"cmds": cmds, "client": p.client, "n": p.n}


def _dec_cmds(r: _Reader) -> CommandBatch:
    items = r.items("cmds")
    if not 1 <= len(items) <= MAX_BATCH:
        raise r.fail("cmds", f"must hold 1 to {MAX_BATCH} commands, got {len(items)}")
    cmds = []
    for i, item in enumerate(items):
        if not isinstance(item, list) or len(item) != 2:
            raise r.fail(f"cmds[{i}]", f"must be a [command, argument] pair, got {_tname(item)}")
        cmds.append(_cmd_arg(r, item[0], item[1], f"cmds[{i}]."))
    return CommandBatch(cmds=tuple(cmds), client=_client(r), n=r.integer("n", 0))


def _check_arg(
    cmd: Cmd, arg: object, fail: Callable[[str], ProtocolError]
) -> float | int | str | tuple[float, ...] | None:
    """Validate a command's argument against :data:`ARG_KIND`."""
    kind = ARG_KIND[cmd]
    if kind == "none":
        if arg is not None:
            raise fail(f"must be absent, got {_tname(arg)}")
        return None
    if kind in ("opt_num",):
        return None if arg is None else _finite(arg, fail)
    if kind == "num":
        return _finite(arg, fail)
    if kind in ("int", "bool01", "opt_int", "pos_int_opt"):
        if arg is None and kind in ("opt_int", "pos_int_opt"):
            return None
        if isinstance(arg, bool) or not isinstance(arg, int):
            raise fail(f"must be an integer, got {_tname(arg)}")
        if kind == "bool01" and arg not in (0, 1):
            raise fail(f"must be 0 or 1, got {arg}")
        if kind == "opt_int" and arg < 0:
            raise fail(f"must be >= 0, got {arg}")
        if kind == "pos_int_opt" and not 1 <= arg <= MAX_SIM_STEP:
            raise fail(f"must be between 1 and {MAX_SIM_STEP}, got {_short(arg)}")
        return arg
    if kind in ("vec2", "vec3"):
        return _vec(arg, 2 if kind == "vec2" else 3, fail)
    if kind == "str":
        if not isinstance(arg, str) or not arg:
            raise fail(f"must be a non-empty string, got {_tname(arg)}")
        if len(arg) > MAX_TEXT_ARG:
            raise fail(f"must be at most {MAX_TEXT_ARG} characters, got {len(arg)}")
        return arg
    raise AssertionError(f"unknown argument kind {kind}")  # pragma: no cover


def _enc_geometry(g: SensorGeometry) -> dict[str, Any]:
    return {
        "dev": g.device,
        "angles": _f32bytes(np.asarray(g.angles)),
        "max": g.max_range,
        "mount": list(g.mount),
        "cone": g.cone,
    }


def _dec_geometry(m: object, i: int) -> SensorGeometry:
    if not isinstance(m, dict):
        raise ProtocolError(f"info: sensors[{i}] must be a map, got {_tname(m)}")
    r = _Reader(m, f"info: sensors[{i}]")
    angles = r.f32("angles")
    if not np.all(np.isfinite(angles)):
        raise r.fail("angles", "must be finite")
    return SensorGeometry(
        device=r.text("dev"),
        angles=tuple(float(a) for a in angles),
        max_range=r.number("max", lo=0.0),
        mount=r.vec("mount", 3),
        cone=r.number("cone", 0.0, lo=0.0),
    )


def _enc_info(p: RobotInfo) -> dict[str, Any]:
    return {
        "name": p.name,
        "kind": p.kind,
        "class": p.robot_class,
        "subclass": p.subclass,
        "cycle": p.cycle,
        "radius": p.radius,
        "max_vel": p.max_vel,
        "max_rvel": p.max_rvel,
        "sensors": [_enc_geometry(g) for g in p.sensors],
        "clock": p.clock,
        "model": p.model,
        "world": p.world,
        "watchdog": p.watchdog,
        "protocol": p.protocol,
    }


def _one_of(r: _Reader, key: str, allowed: tuple[str, ...]) -> str:
    v = r.text(key)
    if v not in allowed:
        raise r.fail(key, f"is {_short(v)}, not one of: {', '.join(allowed)}")
    return v


def _dec_info(r: _Reader) -> RobotInfo:
    cycle = r.number("cycle", lo=0.0)
    if cycle <= 0:
        raise r.fail("cycle", "must be positive")
    return RobotInfo(
        name=r.text("name"),
        kind=_one_of(r, "kind", ("sim", "pioneer")),
        robot_class=r.text("class"),
        subclass=r.text("subclass", nonempty=False),
        cycle=cycle,
        radius=r.number("radius", lo=0.0),
        max_vel=r.number("max_vel", lo=0.0),
        max_rvel=r.number("max_rvel", lo=0.0),
        sensors=tuple(_dec_geometry(g, i) for i, g in enumerate(r.items("sensors"))),
        clock=_one_of(r, "clock", ("realtime", "lockstep")),
        model=r.text("model"),
        world=r.opt_text("world"),
        watchdog=r.number("watchdog", lo=0.0),
        protocol=r.integer("protocol", lo=1),
    )


def _enc_world(p: WorldDescription) -> dict[str, Any]:
    return {
        "name": p.name,
        "size": list(p.size),
        "obstacles": [[list(pt) for pt in poly] for poly in p.obstacles],
        "targets": [list(t) for t in p.targets],
        "target_radius": p.target_radius,
        "robot_start": list(p.robot_start),
        "robot_radius": p.robot_radius,
        "target_index": p.target_index,
    }


def _failer(r: _Reader, key: str) -> Callable[[str], ProtocolError]:
    return lambda why: r.fail(key, why)


def _dec_world(r: _Reader) -> WorldDescription:
    obstacles = []
    for i, poly in enumerate(r.items("obstacles")):
        if not isinstance(poly, list) or len(poly) < 3:
            raise r.fail(f"obstacles[{i}]", "must be a list of at least 3 points")
        obstacles.append(tuple(_vec(pt, 2, _failer(r, f"obstacles[{i}]")) for pt in poly))
    targets = tuple(
        _vec(t, 2, _failer(r, f"targets[{j}]")) for j, t in enumerate(r.items("targets"))
    )
    w, h = r.vec("size", 2)
    if w <= 0 or h <= 0:
        raise r.fail("size", f"must be positive, got [{w}, {h}]")
    return WorldDescription(
        name=r.text("name"),
        size=(w, h),
        obstacles=tuple(obstacles),  # type: ignore[arg-type]
        targets=targets,  # type: ignore[arg-type]
        target_radius=r.number("target_radius", lo=0.0),
        robot_start=r.vec("robot_start", 3),
        robot_radius=r.number("robot_radius", lo=0.0),
        target_index=r.integer("target_index", 0, lo=0),
    )


_ENCODERS: dict[type, tuple[str, Callable[[Any], dict[str, Any]]]] = {
    Sip: ("sip", _enc_sip),
    RangeScan: ("ranges", _enc_ranges),
    Event: ("event", _enc_event),
    Command: ("cmd", _enc_cmd),
    CommandBatch: ("cmds", _enc_cmds),
    RobotInfo: ("info", _enc_info),
    WorldDescription: ("world", _enc_world),
}
_DECODERS: dict[str, tuple[type, Callable[[_Reader], Any]]] = {
    "sip": (Sip, _dec_sip),
    "ranges": (RangeScan, _dec_ranges),
    "event": (Event, _dec_event),
    "cmd": (Command, _dec_cmd),
    "cmds": (CommandBatch, _dec_cmds),
    "info": (RobotInfo, _dec_info),
    "world": (WorldDescription, _dec_world),
}
_PACKER = msgpack.Packer(use_bin_type=True)


# ---------------------------------------------------------------- public API


def encode(packet: Packet) -> bytes:
    """Serialise a packet to msgpack bytes (with the protocol version and its type)."""
    try:
        tname, enc = _ENCODERS[type(packet)]
    except KeyError:
        raise TypeError(f"not a protocol packet: {type(packet).__name__}") from None
    body = enc(packet)
    body["v"] = PROTOCOL_VERSION
    body["type"] = tname
    return _PACKER.pack(body)


def _no_ext(code: int, data: bytes) -> object:
    raise ProtocolError(f"msgpack extension type {code} is not part of the protocol")


def unpack_map(data: bytes | bytearray | memoryview) -> dict[Any, Any]:
    """msgpack bytes -> the packet's map, its size and protocol version checked (ProtocolError).

    The first step of every decoder (robot packets here, run packets in ``protocol.runs``).
    """
    if len(data) > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {len(data)} bytes exceeds the limit of {MAX_PAYLOAD}")
    try:
        obj = msgpack.unpackb(data, raw=False, strict_map_key=True, ext_hook=_no_ext)
    except ProtocolError:
        raise
    except Exception as e:  # msgpack raises a zoo of types (ExtraData, FormatError, ...)
        raise ProtocolError(f"not a msgpack packet: {type(e).__name__}: {e}") from None
    if not isinstance(obj, dict):
        raise ProtocolError(f"packet must be a msgpack map, got {_tname(obj)}")
    v = obj.get("v")
    if v != PROTOCOL_VERSION:
        raise ProtocolError(
            f"protocol version {_short(v)} is not supported (this side speaks {PROTOCOL_VERSION})"
        )
    return obj


@overload
def decode(data: bytes | bytearray | memoryview, expect: type[P]) -> P: ...
@overload
def decode(data: bytes | bytearray | memoryview, expect: None = None) -> Packet: ...


def decode(data: bytes | bytearray | memoryview, expect: type[P] | None = None) -> Packet:
    """Decode and validate one packet; raise :class:`ProtocolError` for anything malformed.

    With ``expect``, a valid packet of another type is refused too.
    """
    obj = unpack_map(data)
    tname = obj.get("type")
    if not isinstance(tname, str) or tname not in _DECODERS:
        raise ProtocolError(f"unknown packet type {_short(tname)}; known: {', '.join(_DECODERS)}")
    cls, dec = _DECODERS[tname]
    if expect is not None and cls is not expect:
        raise ProtocolError(f"expected a {_ENCODERS[expect][0]} packet, got {tname}")
    try:
        packet: Packet = dec(_Reader(obj, tname))
        return packet
    except ProtocolError:
        raise
    except (TypeError, ValueError, OverflowError) as e:  # e.g. an unhashable key inside data
        raise ProtocolError(f"{tname}: malformed: {e}") from None
