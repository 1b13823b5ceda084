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

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

import msgpack

from .codec import _Reader, _tname, unpack_map
from .errors import ProtocolError
from .keys import check_id
from .packets import PROTOCOL_VERSION

#: A run's life: ``running`` until it ends as one of the other four.
RUN_STATUSES = ("running", "finished", "stopped", "interrupted", "failed")
#: Where a run was started: ``hsoc client`` (cli) or a daemon's run/start (daemon).
SOURCES = ("cli", "daemon")
MODELS = ("ideal", "realistic")
RANGERS = ("laser", "sonar", "ideal")
#: The planning layers a run may put over its controller (controller.registry's PLANNERS and
#: "none"; a test keeps the two equal).
PLANNERS = ("none", "gradient")
#: Error reply codes: bad_request (a field is wrong), unknown_robot, busy (the robot runs or is
#: controlled by someone else), not_found (no such run / state), unavailable (the history store
#: cannot be written), internal (a bug: the message says what failed).
ERROR_CODES = ("bad_request", "unknown_robot", "busy", "not_found", "unavailable", "internal")
#: The longest step budget a request may ask for (about 11.5 days of 10 Hz cycles).
MAX_STEPS = 10_000_000
#: The most runs one list reply carries.
MAX_LIMIT = 1000
MAX_TEXT = 200


# ---------------------------------------------------------------- packet types


@dataclass(slots=True)
class RunRequest:
    """Start a run (``run/start``). None for world/model/ranger: keep the robot's current one.

    ``steps`` 0 runs until the target sequence is done; ``seed`` None does not reset the
    simulator; ``initial_state`` is the id of an earlier run whose learned state the controller
    starts from (learning controllers only); ``planner`` "gradient" steers the controller along
    a gradient plan over the map the client builds from the scans (issue 29). ``options``: the
    controller's settings for a fresh controller (``controller.registry.describe`` lists them:
    ``{"speed": 0.4}``), its defaults where empty.
    """

    robot: str
    controller: str = "cm"
    planner: str = "none"
    world: str | None = None
    model: str | None = None
    ranger: str | None = None
    seed: int | None = 0
    steps: int = 5000
    learning: bool = True
    initial_state: str | None = None
    operator: str = ""
    until_done: bool = True
    options: dict[str, Any] = field(default_factory=dict)


#: A run request's options: at most this many, names at most MAX_NAME characters, values JSON
#: (numbers, text, true/false, nil, lists and maps of them) nested at most OPTION_DEPTH deep.
MAX_OPTIONS = 64
OPTION_DEPTH = 4


@dataclass(slots=True)
class RunStarted:
    """The reply to a run/start: the new run's id."""

    run_id: str
    robot: str


@dataclass(slots=True)
class RunStop:
    """Stop a run (``run/stop``): by id, or whatever runs on ``robot``."""

    run_id: str | None = None
    robot: str | None = None


@dataclass(slots=True)
class RunStopped:
    """The reply to a run/stop: the run and its status once stopped (or already ended)."""

    run_id: str
    status: str


@dataclass(slots=True)
class RunQuery:
    """Filters and paging of a ``runs`` listing (newest first)."""

    robot: str | None = None
    controller: str | None = None
    world: str | None = None
    status: str | None = None
    source: str | None = None
    limit: int = 50
    offset: int = 0


@dataclass(slots=True)
class RunSummary:
    """One run in a listing (and the ``run/changed`` publication when a run starts or ends).

    Times are Unix seconds; ``ended`` is None while running. ``budget`` is the requested step
    budget (0: until done); ``steps`` the decisions taken so far. ``controller`` is the name
    the run acted as: ``cm``, or ``cm+gradient`` for a request with a planner.
    """

    run_id: str
    robot: str
    controller: str
    status: str
    source: str
    client: str = ""
    world: str | None = None
    model: str | None = None
    ranger: str | None = None
    seed: int | None = None
    budget: int = 0
    learning: bool = False
    initial_state: str | None = None
    operator: str = ""
    started: float = 0.0
    ended: float | None = None
    steps: int = 0
    captures: int = 0
    collisions: int = 0
    server_losses: int = 0
    targets_total: int | None = None
    error: str | None = None
    has_state: bool = False


@dataclass(slots=True)
class RunList:
    """The reply to a ``runs`` query: one page of summaries and how many match in all."""

    runs: list[RunSummary]
    total: int
    limit: int
    offset: int


@dataclass(slots=True)
class RunEvent:
    """Something that happened in a run: a server event (collision, capture, target, watchdog,
    ...) or the client's own (server_lost, server_back, stop_requested).

    ``step``: the run's decisions so far; ``t``: seconds since the run started (wall clock);
    ``pose``: the robot's pose then (world frame for server events that carry one, else the
    odometric pose of the last SIP), or None.
    """

    step: int
    t: float
    kind: str
    pose: tuple[float, float, float] | None = None
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(slots=True)
class RunRecord:
    """Everything recorded of a run (``runs/<run_id>``).

    ``curve``: (step, captures, collisions) at each capture or collision (the learning curve);
    ``trajectory``: (step, x, y, th) odometric poses, decimated; ``pauses``: (lost, back) Unix
    times of each server loss (back None if it never returned); ``metrics``: the run's result
    counters (refused, watchdog_stops, elapsed_s, steps_per_s, ...) and, for a learning
    controller, its final introspection.
    """

    summary: RunSummary
    events: list[RunEvent] = field(default_factory=list)
    curve: list[tuple[int, int, int]] = field(default_factory=list)
    trajectory: list[tuple[int, float, float, float]] = field(default_factory=list)
    pauses: list[tuple[float, float | None]] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)


@dataclass(slots=True)
class Telemetry:
    """A run's live numbers (``telemetry``, at most 20 Hz per run).

    ``values``: what the controller reports now (its ``introspect()``, finite numbers only),
    whatever controller it is; ``plots``: title -> the values it asks to see plotted together;
    ``counters``: which values are counts. The dashboard renders these as they come, so a new
    controller's numbers appear without a change to the page or the protocol.
    """

    run_id: str
    robot: str
    status: str
    step: int
    captures: int
    collisions: int
    client: str = ""
    controller: str = ""
    t: float = 0.0  # Unix time of the sample
    pose: tuple[float, float, float] | None = None  # odometric, of the last SIP
    targets_total: int | None = None
    server_losses: int = 0
    values: dict[str, float] = field(default_factory=dict)
    plots: dict[str, list[str]] = field(default_factory=dict)
    counters: list[str] = field(default_factory=list)


#: Bounds of a telemetry's controller numbers: values, plots, names in a plot, a name's length.
MAX_VALUES = 64
MAX_PLOTS = 8
MAX_PLOT_NAMES = 8
MAX_NAME = 40


@dataclass(slots=True)
class ActiveRun:
    """A running run, as the status reply shows it."""

    run_id: str
    robot: str
    controller: str
    step: int
    captures: int
    collisions: int
    status: str = "running"


@dataclass(slots=True)
class ClientStatus:
    """The reply to ``status``: who the daemon is, which robots it drives, what runs now.

    ``history_errors`` counts failed writes to the history store (disk full, read-only) since
    the daemon started; ``last_error`` is the last one's message. ``worlds`` are the world files
    of its worlds folder that a run request may name besides the shipped worlds (``--worlds-dir``;
    optional: none from older senders).
    """

    name: str
    robots: list[str]
    running: list[ActiveRun]
    data_dir: str = ""
    history_errors: int = 0
    last_error: str | None = None
    worlds: list[str] = field(default_factory=list)


@dataclass(slots=True)
class RunError:
    """An error reply: ``message`` for a person, ``code`` (:data:`ERROR_CODES`) for a program."""

    message: str
    code: str = "bad_request"
    field: str | None = None


RunPacket = (
    RunRequest
    | RunStarted
    | RunStop
    | RunStopped
    | RunQuery
    | RunSummary
    | RunList
    | RunRecord
    | Telemetry
    | ClientStatus
    | RunError
)
R = TypeVar("R", bound=RunPacket)


# ---------------------------------------------------------------- readers


def _fail(r: _Reader, key: str, why: str) -> ProtocolError:
    return r.fail(key, why)


def _opt_int(r: _Reader, key: str, lo: int | None = None) -> int | None:
    if r.raw(key, optional=True) is None:
        return None
    return r.integer(key, lo=lo)


def _opt_num(r: _Reader, key: str) -> float | None:
    if r.raw(key, optional=True) is None:
        return None
    return r.number(key)


def acting_name(controller: str, planner: str) -> str:
    """The name a run records for ``controller`` under ``planner``: ``cm``, ``cm+gradient``."""
    return controller if planner == "none" else f"{controller}+{planner}"


def _choice(r: _Reader, key: str, allowed: tuple[str, ...], default: Any = ...) -> Any:
    v = r.raw(key, default)
    if v is None and default is None:
        return None
    if not isinstance(v, str) or v not in allowed:
        shown = repr(v) if isinstance(v, str) else _tname(v)
        raise _fail(r, key, f"is {shown}, not one of: {', '.join(allowed)}")
    return v


def _ident(r: _Reader, key: str, what: str, default: Any = ...) -> Any:
    v = r.raw(key, default)
    if v is None and default is None:
        return None
    if not isinstance(v, str):
        raise _fail(r, key, f"must be a string, got {_tname(v)}")
    try:
        return check_id(v, what)
    except ValueError as e:
        raise _fail(r, key, f"is invalid: {e}") from None


def _short_text(r: _Reader, key: str, default: Any = ...) -> str:
    v = r.text(key, default, nonempty=False)
    if len(v) > MAX_TEXT:
        raise _fail(r, key, f"is longer than {MAX_TEXT} characters")
    return v


def _pose(r: _Reader, key: str) -> tuple[float, float, float] | None:
    v = r.vec(key, 3, optional=True)
    return None if v is None else (v[0], v[1], v[2])


def _map(r: _Reader, key: str) -> dict[str, Any]:
    v = r.raw(key, {})
    if not isinstance(v, dict):
        raise _fail(r, key, f"must be a map, got {_tname(v)}")
    return v


def _rows(r: _Reader, key: str, width: int, kinds: str) -> list[tuple[Any, ...]]:
    """A list of fixed-width numeric rows; ``kinds`` per column: i (int), f (float), o (float
    or nil)."""
    out: list[tuple[Any, ...]] = []
    for i, row in enumerate(r.items(key, [])):
        if not isinstance(row, list | tuple) or len(row) != width:
            raise _fail(r, f"{key}[{i}]", f"must be a list of {width} numbers")
        vals: list[Any] = []
        for k, v in zip(kinds, row, strict=True):
            if k == "o" and v is None:
                vals.append(None)
            elif k == "i":
                if isinstance(v, bool) or not isinstance(v, int):
                    raise _fail(r, f"{key}[{i}]", f"must hold integers, got {_tname(v)}")
                vals.append(v)
            else:
                if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                    raise _fail(r, f"{key}[{i}]", f"must hold finite numbers, got {v!r}")
                vals.append(float(v))
        out.append(tuple(vals))
    return out


# ---------------------------------------------------------------- per-type codecs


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
        raise _fail(r, "steps", f"must be <= {MAX_STEPS}, got {steps}")
    return RunRequest(
        robot=_ident(r, "robot", "robot id"),
        controller=_ident(r, "controller", "controller", "cm"),
        planner=_choice(r, "planner", PLANNERS, "none"),
        world=_ident(r, "world", "world name", None),
        model=_choice(r, "model", MODELS, None),
        ranger=_choice(r, "ranger", RANGERS, None),
        seed=_opt_int(r, "seed", lo=0) if "seed" in r.m else 0,
        steps=steps,
        learning=r.flag("learning", True),
        initial_state=_ident(r, "initial_state", "run id", None),
        operator=_short_text(r, "operator", ""),
        until_done=r.flag("until_done", True),
        options=_options(r, "options"),
    )


def _options(r: _Reader, key: str) -> dict[str, Any]:
    m = _map(r, key)
    if len(m) > MAX_OPTIONS:
        raise _fail(r, key, f"must hold at most {MAX_OPTIONS} options, got {len(m)}")
    for k, v in m.items():
        name = _name(r, key, k)
        if not _json_value(v, OPTION_DEPTH):
            why = f"must be JSON (numbers, text, true/false, null, lists, maps) {OPTION_DEPTH} deep"
            raise _fail(r, f"{key}.{name}", why)
    return m


def _json_value(v: Any, depth: int) -> bool:
    if v is None or isinstance(v, bool | int | str):
        return True
    if isinstance(v, float):
        return math.isfinite(v)
    if depth <= 0:
        return False
    if isinstance(v, list):
        return all(_json_value(x, depth - 1) for x in v)
    if isinstance(v, dict):
        return all(isinstance(k, str) and _json_value(x, depth - 1) for k, x in v.items())
    return False


def _enc_started(p: RunStarted) -> dict[str, Any]:
    return {"run_id": p.run_id, "robot": p.robot}


def _dec_started(r: _Reader) -> RunStarted:
    return RunStarted(run_id=_ident(r, "run_id", "run id"), robot=_ident(r, "robot", "robot id"))


def _enc_stop(p: RunStop) -> dict[str, Any]:
    return {"run_id": p.run_id, "robot": p.robot}


def _dec_stop(r: _Reader) -> RunStop:
    p = RunStop(
        run_id=_ident(r, "run_id", "run id", None), robot=_ident(r, "robot", "robot id", None)
    )
    if p.run_id is None and p.robot is None:
        raise _fail(r, "run_id", "is missing (give run_id or robot)")
    return p


def _enc_stopped(p: RunStopped) -> dict[str, Any]:
    return {"run_id": p.run_id, "status": p.status}


def _dec_stopped(r: _Reader) -> RunStopped:
    return RunStopped(
        run_id=_ident(r, "run_id", "run id"), status=_choice(r, "status", RUN_STATUSES)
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
        raise _fail(r, "limit", f"must be <= {MAX_LIMIT}, got {limit}")
    return RunQuery(
        robot=_ident(r, "robot", "robot id", None),
        controller=_ident(r, "controller", "controller", None),
        world=_ident(r, "world", "world name", None),
        status=_choice(r, "status", RUN_STATUSES, None),
        source=_choice(r, "source", SOURCES, None),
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
        run_id=_ident(r, "run_id", "run id"),
        robot=_ident(r, "robot", "robot id"),
        controller=r.text("controller"),
        status=_choice(r, "status", RUN_STATUSES),
        source=_choice(r, "source", SOURCES),
        client=r.text("client", "", nonempty=False),
        world=r.opt_text("world"),
        model=r.opt_text("model"),
        ranger=r.opt_text("ranger"),
        seed=_opt_int(r, "seed"),
        budget=r.integer("budget", 0, lo=0),
        learning=r.flag("learning", False),
        initial_state=r.opt_text("initial_state"),
        operator=r.text("operator", "", nonempty=False),
        started=r.number("started", 0.0),
        ended=_opt_num(r, "ended"),
        steps=r.integer("steps", 0, lo=0),
        captures=r.integer("captures", 0, lo=0),
        collisions=r.integer("collisions", 0, lo=0),
        server_losses=r.integer("server_losses", 0, lo=0),
        targets_total=_opt_int(r, "targets_total", lo=0),
        error=r.opt_text("error"),
        has_state=r.flag("has_state", False),
    )


def _sub(r: _Reader, key: str, i: int, m: object) -> _Reader:
    if not isinstance(m, dict):
        raise _fail(r, f"{key}[{i}]", f"must be a map, got {_tname(m)}")
    return _Reader(m, f"{r.what}: {key}[{i}]")


def _enc_list(p: RunList) -> dict[str, Any]:
    return {
        "runs": [_enc_summary(s) for s in p.runs],
        "total": p.total,
        "limit": p.limit,
        "offset": p.offset,
    }


def _dec_list(r: _Reader) -> RunList:
    runs = [_dec_summary(_sub(r, "runs", i, m)) for i, m in enumerate(r.items("runs"))]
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
        pose=_pose(r, "pose"),
        data=_map(r, "data"),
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
    events = [_dec_event(_sub(r, "events", i, m)) for i, m in enumerate(r.items("events", []))]
    return RunRecord(
        summary=_dec_summary(r),
        events=events,
        curve=_rows(r, "curve", 3, "iii"),
        trajectory=_rows(r, "trajectory", 4, "ifff"),
        pauses=_rows(r, "pauses", 2, "fo"),
        metrics=_map(r, "metrics"),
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
        run_id=_ident(r, "run_id", "run id"),
        robot=_ident(r, "robot", "robot id"),
        status=_choice(r, "status", RUN_STATUSES),
        step=r.integer("step", lo=0),
        captures=r.integer("captures", lo=0),
        collisions=r.integer("collisions", lo=0),
        client=r.text("client", "", nonempty=False),
        controller=r.text("controller", "", nonempty=False),
        t=r.number("t", 0.0),
        pose=_pose(r, "pose"),
        targets_total=_opt_int(r, "targets_total", lo=0),
        server_losses=r.integer("server_losses", 0, lo=0),
        values=_values(r, "values"),
        plots=_plots(r, "plots"),
        counters=_names(r, "counters", MAX_VALUES),
    )


def _name(r: _Reader, key: str, v: Any) -> str:
    if not isinstance(v, str) or not 0 < len(v) <= MAX_NAME or not v.isprintable():
        raise _fail(r, key, f"must hold printable names of 1 to {MAX_NAME} characters")
    return v


def _values(r: _Reader, key: str) -> dict[str, float]:
    m = _map(r, key)
    if len(m) > MAX_VALUES:
        raise _fail(r, key, f"must hold at most {MAX_VALUES} values, got {len(m)}")
    out: dict[str, float] = {}
    for k, v in m.items():
        name = _name(r, key, k)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise _fail(r, f"{key}.{name}", f"must be a finite number, got {_tname(v)}")
        out[name] = float(v)
    return out


def _names(r: _Reader, key: str, most: int) -> list[str]:
    v = r.raw(key, [])
    if not isinstance(v, list | tuple) or len(v) > most:
        raise _fail(r, key, f"must be a list of at most {most} names")
    return [_name(r, key, x) for x in v]


def _plots(r: _Reader, key: str) -> dict[str, list[str]]:
    m = _map(r, key)
    if len(m) > MAX_PLOTS:
        raise _fail(r, key, f"must hold at most {MAX_PLOTS} plots, got {len(m)}")
    out: dict[str, list[str]] = {}
    for title, names in m.items():
        t = _name(r, key, title)
        if not isinstance(names, list | tuple) or len(names) > MAX_PLOT_NAMES:
            raise _fail(r, f"{key}.{t}", f"must be a list of at most {MAX_PLOT_NAMES} names")
        out[t] = [_name(r, f"{key}.{t}", x) for x in names]
    return out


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
        run_id=_ident(r, "run_id", "run id"),
        robot=_ident(r, "robot", "robot id"),
        controller=r.text("controller"),
        step=r.integer("step", lo=0),
        captures=r.integer("captures", lo=0),
        collisions=r.integer("collisions", lo=0),
        status=_choice(r, "status", RUN_STATUSES, "running"),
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
    }


def _dec_status(r: _Reader) -> ClientStatus:
    robots = r.items("robots")
    for i, x in enumerate(robots):
        if not isinstance(x, str):
            raise _fail(r, f"robots[{i}]", f"must be a string, got {_tname(x)}")
    worlds = r.items("worlds", [])
    for i, x in enumerate(worlds):
        if not isinstance(x, str):
            raise _fail(r, f"worlds[{i}]", f"must be a string, got {_tname(x)}")
        try:
            check_id(x, "world")
        except ValueError as e:
            raise _fail(r, f"worlds[{i}]", f"is invalid: {e}") from None
    return ClientStatus(
        name=r.text("name"),
        robots=list(robots),
        running=[_dec_active(_sub(r, "running", i, m)) for i, m in enumerate(r.items("running"))],
        data_dir=r.text("data_dir", "", nonempty=False),
        history_errors=r.integer("history_errors", 0, lo=0),
        last_error=r.opt_text("last_error"),
        worlds=list(worlds),
    )


def _enc_error(p: RunError) -> dict[str, Any]:
    return {"message": p.message, "code": p.code, "field": p.field}


def _dec_error(r: _Reader) -> RunError:
    return RunError(
        message=r.text("message"),
        code=_choice(r, "code", ERROR_CODES),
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
