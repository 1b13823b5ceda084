"""The run interface's packets as Python values (docs/RUNS.md): what the client daemon, the
dashboard and the tests exchange, and the bounds every field keeps; ``protocol.runs`` puts them
on the wire and takes them off it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, TypeVar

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
#: ... and at most this many bytes in all, encoded (a record keeps them in its metrics).
MAX_OPTION_BYTES = 8192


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
    optional: none from older senders). ``features``: what of the interface it takes beyond
    version 1's first form (:data:`FEATURES`; none from older senders, which ignore a run
    request's ``options``: the dashboard then refuses to send them).
    """

    name: str
    robots: list[str]
    running: list[ActiveRun]
    data_dir: str = ""
    history_errors: int = 0
    last_error: str | None = None
    worlds: list[str] = field(default_factory=list)
    features: list[str] = field(default_factory=list)


#: What a daemon of this build takes: ``options`` (a run request's controller settings).
FEATURES = ("options",)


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


def acting_name(controller: str, planner: str) -> str:
    """The name a run records for ``controller`` under ``planner``: ``cm``, ``cm+gradient``."""
    return controller if planner == "none" else f"{controller}+{planner}"
