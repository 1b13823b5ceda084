"""Packets of the client daemon's run interface (docs/RUNS.md): requests, replies, telemetry.

The daemon (``client/service.py``) answers queryables under ``hsoc/client/<name>/`` and publishes
telemetry; the dashboard and the tests speak to it with these types. Like the robot protocol,
every payload is a msgpack map with the protocol version ``v`` and a ``type``, and decoding
validates every field, raising :class:`ProtocolError` naming the field::

    data = encode_run(RunRequest(robot="r1", controller="cm", steps=2000))
    req = decode_run(data, RunRequest)      # ProtocolError("run_request: field 'steps' ...")

An error reply (``query.reply_err``) carries a :class:`RunError`: a message a person can act on,
a ``code`` a program can branch on (see :data:`ERROR_CODES`) and the offending ``field``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import msgpack

from . import run_fields as f
from .codec import _Reader, _tname, unpack_map
from .errors import ProtocolError
from .keys import check_id
from .packets import PROTOCOL_VERSION
from .run_packets import (
    ERROR_CODES,
    MAX_LIMIT,
    MAX_NAME,
    MAX_OPTIONS,
    MAX_PLOT_NAMES,
    MAX_PLOTS,
    MAX_STEPS,
    MAX_TEXT,
    MAX_VALUES,
    MODELS,
    OPTION_DEPTH,
    PLANNERS,
    RANGERS,
    RUN_STATUSES,
    SOURCES,
    ActiveRun,
    ClientStatus,
    R,
    RunError,
    RunEvent,
    RunList,
    RunPacket,
    RunQuery,
    RunRecord,
    RunRequest,
    RunStarted,
    RunStop,
    RunStopped,
    RunSummary,
    Telemetry,
    acting_name,
)

__all__ = [
    "ERROR_CODES",
    "MAX_LIMIT",
    "MAX_NAME",
    "MAX_OPTIONS",
    "MAX_PLOTS",
    "MAX_PLOT_NAMES",
    "MAX_STEPS",
    "MAX_TEXT",
    "MAX_VALUES",
    "MODELS",
    "OPTION_DEPTH",
    "PLANNERS",
    "RANGERS",
    "RUN_STATUSES",
    "SOURCES",
    "ActiveRun",
    "ClientStatus",
    "R",
    "RunError",
    "RunEvent",
    "RunList",
    "RunPacket",
    "RunQuery",
    "RunRecord",
    "RunRequest",
    "RunStarted",
    "RunStop",
    "RunStopped",
    "RunSummary",
    "Telemetry",
    "acting_name",
    "as_mapping",
    "decode_run",
    "encode_run",
    "field_of",
    "record_dict",
    "summary_dict",
    "telemetry_dict",
]


def _enc_request(p: RunRequest) -> dict[str, Any]:
    return {
        "robot": p.robot,
        "controller": p.controller,
        "planner": p.planner,
        "world": p.world,
        "model": p.model,
        "ranger": p.ranger,
        "seed": p.seed,
        "steps": p.steps,
        "learning": p.learning,
        "initial_state": p.initial_state,
        "operator": p.operator,
        "until_done": p.until_done,
        "options": p.options,
    }


def _dec_request(r: _Reader) -> RunRequest:
    steps = r.integer("steps", 5000, lo=0)
    if steps > MAX_STEPS:
        raise f.fail(r, "steps", f"must be <= {MAX_STEPS}, got {steps}")
    return RunRequest(
        robot=f.ident(r, "robot", "robot id"),
        controller=f.ident(r, "controller", "controller", "cm"),
        planner=f.choice(r, "planner", PLANNERS, "none"),
        world=f.ident(r, "world", "world name", None),
        model=f.choice(r, "model", MODELS, None),
        ranger=f.choice(r, "ranger", RANGERS, None),
        seed=f.opt_int(r, "seed", lo=0) if "seed" in r.m else 0,
        steps=steps,
        learning=r.flag("learning", True),
        initial_state=f.ident(r, "initial_state", "run id", None),
        operator=f.short_text(r, "operator", ""),
        until_done=r.flag("until_done", True),
        options=f.options_of(r, "options"),
    )


def _enc_started(p: RunStarted) -> dict[str, Any]:
    return {"run_id": p.run_id, "robot": p.robot}


def _dec_started(r: _Reader) -> RunStarted:
    return RunStarted(run_id=f.ident(r, "run_id", "run id"), robot=f.ident(r, "robot", "robot id"))


def _enc_stop(p: RunStop) -> dict[str, Any]:
    return {"run_id": p.run_id, "robot": p.robot}


def _dec_stop(r: _Reader) -> RunStop:
    p = RunStop(
        run_id=f.ident(r, "run_id", "run id", None), robot=f.ident(r, "robot", "robot id", None)
    )
    if p.run_id is None and p.robot is None:
        raise f.fail(r, "run_id", "is missing (give run_id or robot)")
    return p


def _enc_stopped(p: RunStopped) -> dict[str, Any]:
    return {"run_id": p.run_id, "status": p.status}


def _dec_stopped(r: _Reader) -> RunStopped:
    return RunStopped(
        run_id=f.ident(r, "run_id", "run id"), status=f.choice(r, "status", RUN_STATUSES)
    )


def _enc_query(p: RunQuery) -> dict[str, Any]:
    return {
        "robot": p.robot,
        "controller": p.controller,
        "world": p.world,
        "status": p.status,
        "source": p.source,
        "limit": p.limit,
        "offset": p.offset,
    }


def _dec_query(r: _Reader) -> RunQuery:
    limit = r.integer("limit", 50, lo=1)
    if limit > MAX_LIMIT:
        raise f.fail(r, "limit", f"must be <= {MAX_LIMIT}, got {limit}")
    return RunQuery(
        robot=f.ident(r, "robot", "robot id", None),
        controller=f.ident(r, "controller", "controller", None),
        world=f.ident(r, "world", "world name", None),
        status=f.choice(r, "status", RUN_STATUSES, None),
        source=f.choice(r, "source", SOURCES, None),
        limit=limit,
        offset=r.integer("offset", 0, lo=0),
    )


def _enc_summary(p: RunSummary) -> dict[str, Any]:
    return {
        "run_id": p.run_id,
        "robot": p.robot,
        "controller": p.controller,
        "status": p.status,
        "source": p.source,
        "client": p.client,
        "world": p.world,
        "model": p.model,
        "ranger": p.ranger,
        "seed": p.seed,
        "budget": p.budget,
        "learning": p.learning,
        "initial_state": p.initial_state,
        "operator": p.operator,
        "started": p.started,
        "ended": p.ended,
        "steps": p.steps,
        "captures": p.captures,
        "collisions": p.collisions,
        "server_losses": p.server_losses,
        "targets_total": p.targets_total,
        "error": p.error,
        "has_state": p.has_state,
    }


def _dec_summary(r: _Reader) -> RunSummary:
    return RunSummary(
        run_id=f.ident(r, "run_id", "run id"),
        robot=f.ident(r, "robot", "robot id"),
        controller=r.text("controller"),
        status=f.choice(r, "status", RUN_STATUSES),
        source=f.choice(r, "source", SOURCES),
        client=r.text("client", "", nonempty=False),
        world=r.opt_text("world"),
        model=r.opt_text("model"),
        ranger=r.opt_text("ranger"),
        seed=f.opt_int(r, "seed"),
        budget=r.integer("budget", 0, lo=0),
        learning=r.flag("learning", False),
        initial_state=r.opt_text("initial_state"),
        operator=r.text("operator", "", nonempty=False),
        started=r.number("started", 0.0),
        ended=f.opt_num(r, "ended"),
        steps=r.integer("steps", 0, lo=0),
        captures=r.integer("captures", 0, lo=0),
        collisions=r.integer("collisions", 0, lo=0),
        server_losses=r.integer("server_losses", 0, lo=0),
        targets_total=f.opt_int(r, "targets_total", lo=0),
        error=r.opt_text("error"),
        has_state=r.flag("has_state", False),
    )


def _enc_list(p: RunList) -> dict[str, Any]:
    return {
        "runs": [_enc_summary(s) for s in p.runs],
        "total": p.total,
        "limit": p.limit,
        "offset": p.offset,
    }


def _dec_list(r: _Reader) -> RunList:
    runs = [_dec_summary(f.reader_of(r, "runs", i, m)) for i, m in enumerate(r.items("runs"))]
    return RunList(
        runs=runs,
        total=r.integer("total", lo=0),
        limit=r.integer("limit", lo=0),
        offset=r.integer("offset", lo=0),
    )


def _enc_event(e: RunEvent) -> dict[str, Any]:
    return {
        "step": e.step,
        "t": e.t,
        "kind": e.kind,
        "pose": None if e.pose is None else list(e.pose),
        "data": e.data,
    }


def _dec_event(r: _Reader) -> RunEvent:
    return RunEvent(
        step=r.integer("step", lo=0),
        t=r.number("t"),
        kind=r.text("kind"),
        pose=f.pose_of(r, "pose"),
        data=f.map_of(r, "data"),
    )


def _enc_record(p: RunRecord) -> dict[str, Any]:
    return {
        **_enc_summary(p.summary),
        "events": [_enc_event(e) for e in p.events],
        "curve": [list(c) for c in p.curve],
        "trajectory": [list(t) for t in p.trajectory],
        "pauses": [list(x) for x in p.pauses],
        "metrics": p.metrics,
    }


def _dec_record(r: _Reader) -> RunRecord:
    events = [
        _dec_event(f.reader_of(r, "events", i, m)) for i, m in enumerate(r.items("events", []))
    ]
    return RunRecord(
        summary=_dec_summary(r),
        events=events,
        curve=f.rows_of(r, "curve", 3, "iii"),
        trajectory=f.rows_of(r, "trajectory", 4, "ifff"),
        pauses=f.rows_of(r, "pauses", 2, "fo"),
        metrics=f.map_of(r, "metrics"),
    )


def _enc_telemetry(p: Telemetry) -> dict[str, Any]:
    return {
        "run_id": p.run_id,
        "robot": p.robot,
        "status": p.status,
        "step": p.step,
        "captures": p.captures,
        "collisions": p.collisions,
        "client": p.client,
        "controller": p.controller,
        "t": p.t,
        "pose": None if p.pose is None else list(p.pose),
        "targets_total": p.targets_total,
        "server_losses": p.server_losses,
        "values": dict(p.values),
        "plots": {k: list(v) for k, v in p.plots.items()},
        "counters": list(p.counters),
    }


def _dec_telemetry(r: _Reader) -> Telemetry:
    return Telemetry(
        run_id=f.ident(r, "run_id", "run id"),
        robot=f.ident(r, "robot", "robot id"),
        status=f.choice(r, "status", RUN_STATUSES),
        step=r.integer("step", lo=0),
        captures=r.integer("captures", lo=0),
        collisions=r.integer("collisions", lo=0),
        client=f.short_text(r, "client", ""),
        controller=f.short_text(r, "controller", ""),
        t=r.number("t", 0.0),
        pose=f.pose_of(r, "pose"),
        targets_total=f.opt_int(r, "targets_total", lo=0),
        server_losses=r.integer("server_losses", 0, lo=0),
        values=f.values_of(r, "values"),
        plots=f.plots_of(r, "plots"),
        counters=f.names_of(r, "counters", MAX_VALUES),
    )


def _enc_active(a: ActiveRun) -> dict[str, Any]:
    return {
        "run_id": a.run_id,
        "robot": a.robot,
        "controller": a.controller,
        "step": a.step,
        "captures": a.captures,
        "collisions": a.collisions,
        "status": a.status,
    }


def _dec_active(r: _Reader) -> ActiveRun:
    return ActiveRun(
        run_id=f.ident(r, "run_id", "run id"),
        robot=f.ident(r, "robot", "robot id"),
        controller=r.text("controller"),
        step=r.integer("step", lo=0),
        captures=r.integer("captures", lo=0),
        collisions=r.integer("collisions", lo=0),
        status=f.choice(r, "status", RUN_STATUSES, "running"),
    )


def _enc_status(p: ClientStatus) -> dict[str, Any]:
    return {
        "name": p.name,
        "robots": list(p.robots),
        "running": [_enc_active(a) for a in p.running],
        "data_dir": p.data_dir,
        "history_errors": p.history_errors,
        "last_error": p.last_error,
        "worlds": list(p.worlds),
        "features": list(p.features),
    }


def _dec_status(r: _Reader) -> ClientStatus:
    robots = r.items("robots")
    for i, x in enumerate(robots):
        if not isinstance(x, str):
            raise f.fail(r, f"robots[{i}]", f"must be a string, got {_tname(x)}")
    worlds = r.items("worlds", [])
    for i, x in enumerate(worlds):
        if not isinstance(x, str):
            raise f.fail(r, f"worlds[{i}]", f"must be a string, got {_tname(x)}")
        try:
            check_id(x, "world")
        except ValueError as e:
            raise f.fail(r, f"worlds[{i}]", f"is invalid: {e}") from None
    return ClientStatus(
        name=r.text("name"),
        robots=list(robots),
        running=[
            _dec_active(f.reader_of(r, "running", i, m)) for i, m in enumerate(r.items("running"))
        ],
        data_dir=r.text("data_dir", "", nonempty=False),
        history_errors=r.integer("history_errors", 0, lo=0),
        last_error=r.opt_text("last_error"),
        worlds=list(worlds),
        features=f.names_of(r, "features", 32),
    )


def _enc_error(p: RunError) -> dict[str, Any]:
    return {"message": p.message, "code": p.code, "field": p.field}


def _dec_error(r: _Reader) -> RunError:
    return RunError(
        message=r.text("message"),
        code=f.choice(r, "code", ERROR_CODES),
        field=r.opt_text("field"),
    )


_ENCODERS: dict[type, tuple[str, Callable[[Any], dict[str, Any]]]] = {
    RunRequest: ("run_request", _enc_request),
    RunStarted: ("run_started", _enc_started),
    RunStop: ("run_stop", _enc_stop),
    RunStopped: ("run_stopped", _enc_stopped),
    RunQuery: ("run_query", _enc_query),
    RunSummary: ("run_summary", _enc_summary),
    RunList: ("run_list", _enc_list),
    RunRecord: ("run_record", _enc_record),
    Telemetry: ("telemetry", _enc_telemetry),
    ClientStatus: ("client_status", _enc_status),
    RunError: ("run_error", _enc_error),
}
_DECODERS: dict[str, tuple[type, Callable[[_Reader], Any]]] = {
    name: (cls, dec)
    for (cls, (name, _)), dec in zip(
        _ENCODERS.items(),
        (
            _dec_request,
            _dec_started,
            _dec_stop,
            _dec_stopped,
            _dec_query,
            _dec_summary,
            _dec_list,
            _dec_record,
            _dec_telemetry,
            _dec_status,
            _dec_error,
        ),
        strict=True,
    )
}
_PACKER = msgpack.Packer(use_bin_type=True)


# ---------------------------------------------------------------- public API


def encode_run(packet: RunPacket) -> bytes:
    """Serialise a run packet to msgpack bytes (with ``v`` and ``type``)."""
    try:
        tname, enc = _ENCODERS[type(packet)]
    except KeyError:
        raise TypeError(f"not a run packet: {type(packet).__name__}") from None
    body = enc(packet)
    body["v"] = PROTOCOL_VERSION
    body["type"] = tname
    return _PACKER.pack(body)


def decode_run(data: bytes | bytearray | memoryview | None, expect: type[R]) -> R:
    """Decode and validate one run packet of type ``expect``; ProtocolError naming the field.

    An empty payload (``b""`` or None: a query without one) decodes as ``expect`` with its
    defaults where every field has one (RunQuery, RunStop refuses it with the reason).
    """
    tname = _ENCODERS[expect][0]
    obj = {"v": PROTOCOL_VERSION, "type": tname} if not data else unpack_map(data)
    got = obj.get("type")
    if got != tname:
        raise ProtocolError(f"expected a {tname} packet, got {got!r}")
    _, dec = _DECODERS[tname]
    try:
        packet: R = dec(_Reader(obj, tname))
        return packet
    except ProtocolError:
        raise
    except (TypeError, ValueError, OverflowError) as e:
        raise ProtocolError(f"{tname}: malformed: {e}") from None


def field_of(err: ProtocolError) -> str | None:
    """The field a decoding error names (``"...: field 'steps' must be ..."``), or None."""
    msg = str(err)
    start = msg.find("field '")
    if start < 0:
        return None
    end = msg.find("'", start + 7)
    return msg[start + 7 : end] if end > 0 else None


def summary_dict(s: RunSummary) -> dict[str, Any]:
    """A summary as a plain dict (JSON-ready), with the wire's field names."""
    return _enc_summary(s)


def record_dict(rec: RunRecord) -> dict[str, Any]:
    """A record as a plain dict (JSON-ready: the download format), with the wire's names."""
    return _enc_record(rec)


def telemetry_dict(t: Telemetry) -> dict[str, Any]:
    return _enc_telemetry(t)


def as_mapping(packet: RunPacket) -> Mapping[str, Any]:
    """Any run packet as the map it travels as (without ``v``/``type``)."""
    return _ENCODERS[type(packet)][1](packet)
