"""The client daemon: runs on robots, asked for over zenoh, recorded in the history.

:class:`Runner` is one run from its request to its final record, the one code path of
``hsoc client`` (a single run) and of :class:`RunService` (the daemon: ``hsoc daemon``, or
embedded in ``hsoc up``)::

    svc = RunService(session, "ctl", data_dir, robots=["r1"])   # HistoryError: unusable dir
    # worlds_dir=DIR: a request may also name a world file in DIR (client/worlds_dir.py)
    svc.start()             # queryables + liveliness token; runs on request (docs/RUNS.md)
    ...
    svc.close()             # running runs end as "stopped"; everything undeclared

A run, in order: check the request (controller, initial state) -> ask the robot who it is ->
take control -> set the simulator's world/model/ranger -> record the run (status running) ->
the sync loop (client/daemon.py) with hooks that record events, the learning curve and the
trajectory, checkpoint the learned state at every learning event and publish telemetry at most
20 times a second -> the final status, truthfully: finished, stopped, or failed (with why). A
run whose process dies stays "running" on disk until the next History opened on that data dir
marks it interrupted; its last checkpoint is in ``states/``.

Zenoh callbacks only queue the query; two worker threads answer (one for run control, one for
reads), so a slow history read never delays a stop, and nothing heavy runs on a zenoh thread.
"""

from __future__ import annotations

import contextlib
import logging
import math
import queue
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import zenoh

from hsoc.client.daemon import RunConfig, RunResult, run_controller
from hsoc.client.history import History, HistoryError, RunRecorder
from hsoc.client.robot import Back, ClientError, ControlRefused, Lost, NoServerError, RobotClient
from hsoc.controller.state import StateError
from hsoc.protocol import Cmd, Event, EventKind, ProtocolError, RobotInfo, keys
from hsoc.protocol.names import unknown
from hsoc.protocol.plan import MAX_CELLS, MAX_PATH, PlanMap, encode_plan, pack_cells, plan_map_dict
from hsoc.protocol.runs import (
    ActiveRun,
    ClientStatus,
    RunError,
    RunEvent,
    RunQuery,
    RunRequest,
    RunStarted,
    RunStop,
    RunStopped,
    RunSummary,
    Telemetry,
    acting_name,
    decode_run,
    encode_run,
    field_of,
)

if TYPE_CHECKING:
    from hsoc.server.sim.worlds_dir import WorldsDir

log = logging.getLogger(__name__)

#: Telemetry samples per second per run, at most.
TELEMETRY_HZ = 20.0
#: Progress and buffered rows go to the history this often (and at every learning event).
FLUSH_S = 1.0
#: One trajectory pose every TRAJECTORY_EVERY decisions for the first TRAJECTORY_DENSE poses
#: (50 000 decisions), then one every TRAJECTORY_SPARSE, up to MAX_TRAJECTORY poses in all.
TRAJECTORY_EVERY = 5
TRAJECTORY_DENSE = 10_000
TRAJECTORY_SPARSE = 50
MAX_TRAJECTORY = 30_000
#: Events recorded per run at most (a run that stalls against a wall makes few: one per episode).
#: With MAX_TRAJECTORY this keeps a whole record (~95 B an event, ~35 B a pose, ~12 B a curve
#: point) inside the codec's 4 MiB payload limit (~3.2 MiB at worst).
MAX_EVENTS = 20_000
#: The plan's map and path are published this often (Hz). The run record keeps them as
#: ``plan`` events, within a budget that keeps a record well under the protocol's 4 MiB: the
#: path (its first ``PLAN_RECORD_POINTS`` points) every ``PLAN_RECORD_S`` seconds, at most
#: ``MAX_PLAN_EVENTS`` times; the map (zlib, at most ``MAX_RECORDED_MAP`` bytes) with the
#: first, then with every ``PLAN_MAP_EVERY``-th, ``MAX_PLAN_MAPS`` - 1 times, and at the end.
PLAN_HZ = 1.0
PLAN_RECORD_S = 5.0
PLAN_RECORD_POINTS = 100
MAX_PLAN_EVENTS = 300
PLAN_MAP_EVERY = 12
MAX_PLAN_MAPS = 5
MAX_RECORDED_MAP = 256 * 1024
#: How long a run/start waits for the robot's info, its control grant and the new settings.
START_TIMEOUT_S = 5.0
#: How long a run/stop (and close) waits for the run's thread to end.
STOP_TIMEOUT_S = 10.0
#: How long a new run waits for the previous run on its robot, already ended, to let go (s).
ENDING_JOIN_S = 5.0
#: Queued queries per worker; beyond, a query is answered "unavailable" at once.
QUERY_QUEUE = 256
#: MCAP exports waiting (more are answered "unavailable": retry).
EXPORT_QUEUE = 16

#: CoordinationModule.introspect() names -> telemetry fields.
_CM_TELEMETRY = {
    "y_OD": "y_od",
    "y_TA": "y_ta",
    "y_TD": "y_td",
    "w_OA": "w_oa",
    "w_TS": "w_ts",
    "n_OD": "neurons_od",
    "n_TA": "neurons_ta",
    "n_TD": "neurons_td",
    "near_misses": "near_misses",
}
#: ... of which these are counts (the rest are numbers in [0, 1] or weights).
_CM_COUNTS = ("neurons_od", "neurons_ta", "neurons_td", "near_misses")


class RunFailed(Exception):
    """A run that cannot start: the error reply's message, code and field."""

    def __init__(self, message: str, code: str = "bad_request", field: str | None = None) -> None:
        super().__init__(message)
        self.error = RunError(message=message, code=code, field=field)


def new_run_id() -> str:
    """A sortable, unique id that is one key chunk: ``20261214T105230-3f2a9c1e``."""
    return f"{time.strftime('%Y%m%dT%H%M%S', time.gmtime())}-{uuid.uuid4().hex[:8]}"


# ---------------------------------------------------------------- controllers and their state


def _learns(name: str) -> bool:
    """Whether controller ``name`` keeps a learned state; RunFailed for an unknown name."""
    from hsoc.controller import registry

    try:
        return registry.learns(name)
    except ValueError as e:
        raise RunFailed(str(e), field="controller") from None


def controller_with_state(
    name: str, load_from: Path | None = None, learning: bool = True, planner: str = "none"
) -> Any:
    """The controller called ``name``, restored from ``load_from`` if given (ValueError naming
    the file and the reason if it cannot be), frozen when ``learning`` is False, steered by
    ``planner`` ("none" or one of ``controller.registry.PLANNERS``)."""
    from hsoc.controller import registry

    controller: Any = registry.make(name)
    if load_from is not None:
        if not hasattr(controller, "load"):
            raise ValueError(f"controller {name!r} has no learned state to load")
        try:
            controller = type(controller).load(load_from)
        except StateError as e:
            raise ValueError(str(e)) from None
    if not learning and hasattr(controller, "learning"):
        controller.learning = False
    return registry.with_planner(controller, planner)


class StateCheckpoint:
    """Saves a learning controller's state to each path, atomically; never raises into the run
    (a failed save is logged and counted: the previous file is intact)."""

    def __init__(self, controller: Any, paths: Sequence[Path]) -> None:
        self.controller = controller
        self.paths = list(paths) if hasattr(controller, "save") else []
        self.saves = 0
        self.errors = 0
        self.last_error: str | None = None

    def __call__(self) -> None:
        frozen = not getattr(self.controller, "learning", True)
        if frozen and self.saves:
            return  # nothing changes while frozen: one copy is enough
        for p in self.paths:
            try:
                self.controller.save(p)
            except (StateError, OSError) as e:
                self.errors += 1
                self.last_error = str(e)
                if self.errors <= 10 or self.errors % 100 == 0:
                    log.error("learned state not saved (#%d): %s", self.errors, e)
        self.saves += 1


# ---------------------------------------------------------------- one run


@dataclass(slots=True)
class _Live:
    steps: int = 0
    captures: int = 0
    collisions: int = 0
    server_losses: int = 0
    pose: tuple[float, float, float] | None = None


class Runner:
    """One run on one robot. :meth:`prepare` (raises RunFailed), then :meth:`execute`."""

    def __init__(
        self,
        session: zenoh.Session,
        robot: RobotClient,
        request: RunRequest,
        *,
        client: str,
        source: str,
        history: History | None,
        state_file: Path | None = None,
        wait_server: float = 30.0,
        publishers: RunPublishers | None = None,
        progress: Callable[[RunResult], None] | None = None,
        worlds: WorldsDir | None = None,
        known_map: Any = None,
    ) -> None:
        self.session = session
        #: a known map's segments (M, 4) the planner's grid starts from (``hsoc client --map``)
        self.known_map = known_map
        self.progress = progress
        self.worlds = worlds
        #: What SIM_LOAD_WORLD is sent (a shipped name, or a file's path in ``worlds``) and the
        #: name the robot's info then shows; both None when the request names no world.
        self.world_arg: str | None = None
        self.world_name: str | None = None
        self.robot = robot
        self.req = request
        self.client = client
        self.source = source
        self.history = history
        self.state_file = state_file
        self.wait_server = wait_server
        self.run_id = new_run_id()
        self.telemetry_pub = None if publishers is None else publishers.telemetry
        self.changed_pub = None if publishers is None else publishers.changed
        self.plan_pub = None if publishers is None else publishers.plan
        self._next_plan = 0.0
        self._next_plan_record = 0.0
        self._plan_seq = 0
        self._plan_records = 0
        self._plan_maps = 0
        self.info: RobotInfo | None = None
        self.controller: Any = None
        self.recorder: RunRecorder | None = None
        #: Why the run's last write to the history failed (the record then says less than the
        #: run did: "interrupted" if it never got its end); None when it went in.
        self.record_error: str | None = None
        self.checkpoint: StateCheckpoint | None = None
        self.live = _Live()
        self.status = "running"
        self.summary: RunSummary | None = None
        self.result: RunResult | None = None
        self._t0 = time.monotonic()
        self._next_tel = 0.0
        self._next_flush = 0.0
        self._curve_n = 0
        self._traj_n = 0
        self._events_n = 0
        self.events_dropped = 0
        self._targets_total: int | None = None
        self.publish_errors = 0

    # ------------------------------------------------------------ preparation

    def _initial_state(self) -> Path | None:
        req = self.req
        learns = _learns(req.controller)
        if req.initial_state is None:
            if learns and self.state_file is not None:
                return self.state_file if self.state_file.exists() else None
            return None
        if not learns:
            raise RunFailed(
                f"initial_state: controller {req.controller!r} has no learned state",
                field="initial_state",
            )
        if self.history is None:
            raise RunFailed("initial_state: no history to take it from", field="initial_state")
        path = self.history.state_path(req.initial_state)
        if not path.is_file():
            raise RunFailed(
                f"initial_state: run {req.initial_state!r} has no learned state",
                code="not_found",
                field="initial_state",
            )
        return path

    def prepare(self, timeout: float = START_TIMEOUT_S) -> None:
        """Everything before the first decision; RunFailed (nothing recorded) if it cannot be."""
        req = self.req
        _learns(req.controller)  # an unknown controller: a bad request naming the close ones
        try:
            self.controller = controller_with_state(
                req.controller, self._initial_state(), req.learning, req.planner
            )
        except ValueError as e:
            raise RunFailed(str(e), field="initial_state") from None
        if self.known_map is not None:
            if not hasattr(self.controller, "seed_map"):
                raise RunFailed("a known map is for a planner: add --planner gradient", field="map")
            self.controller.seed_map(self.known_map)
        try:
            info = self.robot.wait_info(timeout=timeout)
        except NoServerError as e:
            raise RunFailed(str(e), code="unknown_robot", field="robot") from None
        if info.kind != "sim":
            for key, have in (("model", info.model), ("ranger", None), ("world", info.world)):
                want = getattr(req, key)
                if key == "ranger" and want is not None:
                    have = info.sensors[0].device if info.sensors else None
                if want is not None and want != have:
                    raise RunFailed(
                        f"{key}: robot {req.robot!r} is a {info.kind}: its {key} is "
                        f"{have!r} and cannot be changed to {want!r}",
                        field=key,
                    )
        if req.world is not None:
            self._resolve_world(req.world)
        try:
            self.robot.take_control(timeout=timeout)
        except ControlRefused as e:
            raise RunFailed(str(e), code="busy", field="robot") from None
        except NoServerError as e:
            raise RunFailed(str(e), code="unknown_robot", field="robot") from None
        try:
            if info.kind == "sim":
                info = self._configure(info, timeout)
            self.info = info
            self._begin(info)
        except BaseException:
            self.robot.release_control()
            raise

    def _resolve_world(self, world: str) -> None:
        """Set :attr:`world_arg` and :attr:`world_name` for a shipped world's name or a world
        file's name in the worlds folder (loaded here, so a bad file is refused before the run
        takes the robot); RunFailed saying why otherwise. Never a path from the request."""
        from hsoc.server.sim import WorldError, load_world, world_names

        known = world_names()
        if world in known:
            self.world_arg = self.world_name = world
            return
        if self.worlds is None:
            raise RunFailed(
                f"world: {unknown('shipped world', world, known)}",
                field="world",
            )
        try:
            path = self.worlds.resolve(world)
            loaded = load_world(path)
        except (ValueError, WorldError) as e:
            raise RunFailed(
                f"world: {e} (or a shipped world: {', '.join(known)})", field="world"
            ) from None
        self.world_arg, self.world_name = str(path), loaded.name

    def _configure(self, info: RobotInfo, timeout: float) -> RobotInfo:
        """Set the simulator's model/ranger/world as asked; wait until its info shows them."""
        req = self.req
        device = info.sensors[0].device if info.sensors else None
        parts = []
        if req.model is not None and req.model != info.model:
            parts.append(f"model={req.model}")
        if req.ranger is not None and req.ranger != device:
            parts.append(f"ranger={req.ranger}")
        sent: list[Cmd] = []
        if parts:
            self.robot.send(Cmd.SIM_CONFIGURE, ";".join(parts))
            sent.append(Cmd.SIM_CONFIGURE)
        # a file is loaded again even under the current world's name (it may be another file
        # of that name, or changed); the run's SIM_RESET follows it in the same command stream
        from_file = self.world_arg is not None and self.world_arg != self.world_name
        if self.world_arg is not None and (from_file or self.world_name != info.world):
            self.robot.send(Cmd.SIM_LOAD_WORLD, self.world_arg)
            sent.append(Cmd.SIM_LOAD_WORLD)
        if not sent:
            return info
        deadline = time.monotonic() + timeout
        while True:
            u = self.robot.next_update(timeout=0.1)
            if u is not None and not isinstance(u, Lost | Back):
                for ev in u.events:
                    if (
                        ev.kind == EventKind.REFUSED
                        and ev.data.get("client") == self.robot.name
                        and ev.data.get("cmd") in {c.name for c in sent}
                    ):
                        which = "world" if ev.data.get("cmd") == "SIM_LOAD_WORLD" else "model"
                        raise RunFailed(
                            f"the simulator refused: {ev.data.get('reason')}", field=which
                        )
            try:
                new = self.robot.wait_info(timeout=1.0)
            except NoServerError as e:
                raise RunFailed(str(e), code="unknown_robot", field="robot") from None
            dev = new.sensors[0].device if new.sensors else None
            if (
                (req.model is None or new.model == req.model)
                and (req.ranger is None or dev == req.ranger)
                and (self.world_name is None or new.world == self.world_name)
            ):
                return new
            if time.monotonic() > deadline:
                raise RunFailed(
                    f"robot {req.robot!r} did not take the new settings within {timeout:.0f} s",
                    code="internal",
                )

    def _summary(self, info: RobotInfo | None) -> RunSummary:
        req = self.req
        device = info.sensors[0].device if info is not None and info.sensors else req.ranger
        return RunSummary(
            run_id=self.run_id,
            robot=req.robot,
            controller=acting_name(req.controller, req.planner),
            status=self.status,
            source=self.source,
            client=self.client,
            world=info.world if info is not None else req.world,
            model=info.model if info is not None else req.model,
            ranger=device,
            seed=req.seed if info is None or info.kind == "sim" else None,
            budget=req.steps,
            learning=bool(req.learning and _learns(req.controller)),
            initial_state=req.initial_state,
            operator=req.operator,
            started=time.time(),
        )

    def _begin(self, info: RobotInfo) -> None:
        self.summary = self._summary(info)
        paths: list[Path] = []
        if self.history is not None:
            try:
                self.recorder = self.history.begin(self.summary)
            except HistoryError as e:
                raise RunFailed(str(e), code="unavailable") from None
            paths.append(self.history.state_path(self.run_id))
        if self.state_file is not None and self.summary.learning:
            paths.append(self.state_file)  # a frozen run leaves the user's file as it was
        self.checkpoint = StateCheckpoint(self.controller, paths)
        self._publish_changed()

    # ------------------------------------------------------------ the run

    def execute(self, should_stop: Callable[[], bool]) -> RunSummary:
        """Run the sync loop to its end; record and publish the final status. Never raises for
        a run's failure (the summary says it); only for a bug in the recording itself."""
        assert self.summary is not None, "prepare() first"
        req = self.req
        cfg = RunConfig(
            steps=req.steps,
            seed=req.seed,
            until_done=req.until_done,
            wait_server=self.wait_server,
        )
        self._t0 = time.monotonic()
        error: str | None = None
        stopped = False
        try:
            self.result = run_controller(
                self.robot,
                self.controller,
                cfg,
                on_progress=self._on_progress,
                should_stop=should_stop,
                checkpoint=self._on_checkpoint,
                on_event=self._on_event,
                on_resume=self._on_resume,
            )
            stopped = should_stop() or self.result.interrupted
        except ClientError as e:
            error = str(e)
        except Exception as e:  # a controller or hook bug: the record says so, the daemon lives
            log.exception("run %s failed", self.run_id)
            error = f"{type(e).__name__}: {e}"
        self.status = "failed" if error else "stopped" if stopped else "finished"
        return self._finish(error)

    def _finish(self, error: str | None) -> RunSummary:
        r = self.result
        if r is not None and hasattr(self.controller, "plan_view"):
            self._publish_plan(r, record=True, with_map=True)  # the map as the run left it
        if r is not None:
            self._sync_curve(r)
            self.live.steps, self.live.captures, self.live.collisions = (
                r.steps,
                r.captures,
                r.collisions,
            )
            self.live.server_losses = r.server_losses
        metrics: dict[str, Any] = {}
        if r is not None:
            metrics = {k: v for k, v in r.summary().items() if k not in ("robot", "controller")}
        if hasattr(self.controller, "introspect"):
            with contextlib.suppress(Exception):
                metrics["controller"] = {
                    k: float(v) for k, v in self.controller.introspect().items()
                }
        if self.events_dropped:
            metrics["events_dropped"] = self.events_dropped
        if self.checkpoint is not None:
            metrics["state_saves"] = self.checkpoint.saves
            if self.checkpoint.errors:
                metrics["state_errors"] = self.checkpoint.errors
        if r is not None and r.targets_total is not None:
            self._targets_total = r.targets_total
        if self.recorder is not None:
            self.recorder.progress(
                self.live.steps, self.live.captures, self.live.collisions, self.live.server_losses
            )
            if not self.recorder.finish(self.status, error, metrics, self._targets_total):
                self.record_error = (
                    self.recorder.history.last_error or "the history refused the run's end"
                )
                log.error("run %s: its record could not be written: %s", self.run_id,
                          self.record_error)  # fmt: skip
        s = self.summary
        assert s is not None
        s.status = self.status
        s.ended = time.time()
        s.steps, s.captures, s.collisions = (
            self.live.steps,
            self.live.captures,
            self.live.collisions,
        )
        s.server_losses = self.live.server_losses
        s.targets_total = self._targets_total
        s.error = error
        if self.record_error is not None and error is None:  # what the dashboard then shows
            s.error = f"the run's record could not be written: {self.record_error}"
        s.has_state = bool(self.checkpoint and self.checkpoint.saves and self.checkpoint.paths)
        self._publish_telemetry()
        self._publish_changed()
        log.info("run %s %s: %s", self.run_id, self.status, error or "")
        return s

    # ------------------------------------------------------------ hooks (the loop's thread)

    def _sync_curve(self, r: RunResult) -> None:
        if self.recorder is not None:
            while self._curve_n < min(len(r.curve), MAX_EVENTS):
                self.recorder.curve(*r.curve[self._curve_n])
                self._curve_n += 1
        else:
            self._curve_n = len(r.curve)

    def _on_event(self, r: RunResult, ev: Event | Lost | Back) -> None:
        self.result = r
        if self.recorder is None:
            return
        data: dict[str, Any]
        if isinstance(ev, Lost):
            self.recorder.lost()
            kind, pose, data = "server_lost", r.final_pose, {}
            self.live.server_losses = r.server_losses
            self.recorder.progress(
                self.live.steps, self.live.captures, self.live.collisions, r.server_losses
            )
        elif isinstance(ev, Back):
            self.recorder.back()
            kind, pose, data = "server_back", r.final_pose, {}
        else:
            kind, data = str(ev.kind), ev.data
            p = ev.data.get("pose")
            pose = (
                (float(p[0]), float(p[1]), float(p[2]))
                if isinstance(p, list | tuple)
                and len(p) == 3
                and all(isinstance(x, int | float) and math.isfinite(x) for x in p)
                else r.final_pose
            )
        if self._events_n >= MAX_EVENTS:
            self.events_dropped += 1
            return
        self._events_n += 1
        self.recorder.event(
            RunEvent(
                step=r.steps,
                t=round(time.monotonic() - self._t0, 4),
                kind=kind,
                pose=pose,
                data=data,
            )
        )
        if not isinstance(ev, Event) or ev.kind in (EventKind.DONE, EventKind.FAULT):
            self.recorder.flush()

    def _on_resume(self, info: RobotInfo) -> RobotInfo:
        """A server back from the dead has its own settings: give it the run's again."""
        req = self.req
        if info.kind != "sim" or all(v is None for v in (req.world, req.model, req.ranger)):
            return info
        device = info.sensors[0].device if info.sensors else None
        if (
            (req.model is None or req.model == info.model)
            and (req.ranger is None or req.ranger == device)
            and (self.world_name is None or self.world_name == info.world)
        ):
            return info
        self.robot.take_control()
        new = self._configure(info, START_TIMEOUT_S)
        log.warning("run %s: the server came back with other settings; set them again", self.run_id)
        if self.recorder is not None and self._events_n < MAX_EVENTS:
            self._events_n += 1
            self.recorder.event(
                RunEvent(
                    step=self.live.steps,
                    t=round(time.monotonic() - self._t0, 4),
                    kind="reconfigured",
                    data={"model": new.model, "world": new.world},
                )
            )
        return new

    def _on_progress(self, r: RunResult) -> None:
        self.result = r  # the partial result, should the loop raise
        if self.progress is not None:
            self.progress(r)
        live = self.live
        live.steps, live.captures, live.collisions = r.steps, r.captures, r.collisions
        live.server_losses = r.server_losses
        live.pose = r.final_pose
        if r.targets_total is not None and self._targets_total is None:
            self._targets_total = r.targets_total
            if self.recorder is not None:
                self.recorder.set_targets_total(r.targets_total)
        rec = self.recorder
        if (
            rec is not None
            and r.final_pose is not None
            and self._traj_n < MAX_TRAJECTORY
            and (r.steps - 1)
            % (TRAJECTORY_EVERY if self._traj_n < TRAJECTORY_DENSE else TRAJECTORY_SPARSE)
            == 0
        ):
            self._traj_n += 1
            rec.pose(r.steps - 1, *r.final_pose)
        now = time.monotonic()
        if now >= self._next_tel:
            self._next_tel = now + 1.0 / TELEMETRY_HZ
            self._publish_telemetry()
        if now >= self._next_plan and hasattr(self.controller, "plan_view"):
            self._next_plan = now + 1.0 / PLAN_HZ
            self._publish_plan(r, record=now >= self._next_plan_record)
            if now >= self._next_plan_record:
                self._next_plan_record = now + PLAN_RECORD_S
        if rec is not None and now >= self._next_flush:
            self._next_flush = now + FLUSH_S
            self._sync_curve(r)
            rec.progress(r.steps, r.captures, r.collisions, r.server_losses)
            rec.flush()

    def _on_checkpoint(self) -> None:
        if self.checkpoint is not None:
            self.checkpoint()
        r = self.result
        if r is not None and self.recorder is not None:
            self._sync_curve(r)
            self.recorder.progress(r.steps, r.captures, r.collisions, r.server_losses)
            self.recorder.flush()

    # ------------------------------------------------------------ publishing

    def telemetry(self) -> Telemetry:
        live = self.live
        t = Telemetry(
            run_id=self.run_id,
            robot=self.req.robot,
            status=self.status,
            step=live.steps,
            captures=live.captures,
            collisions=live.collisions,
            client=self.client,
            controller=acting_name(self.req.controller, self.req.planner),
            t=time.time(),
            pose=live.pose,
            targets_total=self._targets_total,
            server_losses=live.server_losses,
        )
        if _learns(self.req.controller) and hasattr(self.controller, "introspect"):
            intro = self.controller.introspect()
            for src, dst in _CM_TELEMETRY.items():
                v = intro.get(src)
                if v is not None and math.isfinite(v):
                    setattr(t, dst, int(v) if dst in _CM_COUNTS else float(v))
        return t

    def _publish_telemetry(self) -> None:
        if self.telemetry_pub is None:
            return
        try:
            self.telemetry_pub.put(encode_run(self.telemetry()))
        except Exception as e:  # a closing session: telemetry is best effort
            self.publish_errors += 1
            log.debug("telemetry not published: %s", e)

    def plan_map(self) -> PlanMap:
        """The planning layer's map and path now (``protocol.plan``)."""
        v = self.controller.plan_view()
        grid = v["grid"]
        self._plan_seq += 1
        return PlanMap(
            run_id=self.run_id,
            robot=self.req.robot,
            t=time.time(),
            cell=float(v["cell"]),
            origin=(float(v["origin"][0]), float(v["origin"][1])),
            width=int(grid.shape[1]),
            height=int(grid.shape[0]),
            cells=pack_cells(grid),
            path=[(round(x, 3), round(y, 3)) for x, y in v["path"][:MAX_PATH]],
            waypoint=v["waypoint"],
            seq=self._plan_seq,
        )

    def _publish_plan(self, r: RunResult, record: bool, with_map: bool = False) -> None:
        """Publish the plan's map and path; with ``record`` also keep them in the run record
        as a ``plan`` event, within the budget of ``PLAN_RECORD_S`` and the rest; with
        ``with_map`` the map whatever the count (the run's last)."""
        try:
            pm = self.plan_map()
        except Exception as e:  # a bug of the view must not end the run
            self.publish_errors += 1
            log.debug("plan view failed: %s", e)
            return
        if self.plan_pub is not None and pm.width * pm.height <= MAX_CELLS:
            try:
                self.plan_pub.put(encode_plan(pm))
            except Exception as e:
                self.publish_errors += 1
                log.debug("plan not published: %s", e)
        if not record or self.recorder is None or self._events_n >= MAX_EVENTS:
            return
        if self._plan_records >= MAX_PLAN_EVENTS and not with_map:
            return
        self._events_n += 1
        self._plan_records += 1
        path = [list(q) for q in pm.path[:PLAN_RECORD_POINTS]]
        data: dict[str, Any] = {"path": path, "waypoint": pm.waypoint}
        due = self._plan_records % PLAN_MAP_EVERY == 1 and self._plan_maps < MAX_PLAN_MAPS - 1
        if (due or with_map) and len(pm.cells) <= MAX_RECORDED_MAP:
            self._plan_maps += 1
            data["map"] = plan_map_dict(pm)
        self.recorder.event(
            RunEvent(
                step=r.steps,
                t=round(time.monotonic() - self._t0, 4),
                kind="plan",
                pose=r.final_pose,
                data=data,
            )
        )

    def _publish_changed(self) -> None:
        if self.changed_pub is None or self.summary is None:
            return
        try:
            self.changed_pub.put(encode_run(self.summary))
        except Exception as e:
            self.publish_errors += 1
            log.debug("run/changed not published: %s", e)

    def active(self) -> ActiveRun:
        return ActiveRun(
            run_id=self.run_id,
            robot=self.req.robot,
            controller=acting_name(self.req.controller, self.req.planner),
            step=self.live.steps,
            captures=self.live.captures,
            collisions=self.live.collisions,
            status=self.status,
        )


@dataclass(slots=True)
class RunPublishers:
    """A client's run publications: telemetry and the plan (DROP: latest wins), run/changed
    (BLOCK: none may be lost)."""

    telemetry: Any
    changed: Any
    plan: Any

    def undeclare(self) -> None:
        for pub in (self.telemetry, self.changed, self.plan):
            try:
                pub.undeclare()
            except Exception:  # the session may be closing
                pass


def declare_run_publishers(session: zenoh.Session, name: str) -> RunPublishers:
    """The run publishers of client ``name`` (:class:`RunPublishers`)."""
    drop, block = zenoh.CongestionControl.DROP, zenoh.CongestionControl.BLOCK
    return RunPublishers(
        telemetry=session.declare_publisher(keys.telemetry(name), congestion_control=drop),
        changed=session.declare_publisher(keys.run_changed(name), congestion_control=block),
        plan=session.declare_publisher(keys.plan(name), congestion_control=drop),
    )


# ---------------------------------------------------------------- the daemon


@dataclass(slots=True)
class _Running:
    runner: Runner
    stop: threading.Event
    thread: threading.Thread
    done: threading.Event = field(default_factory=threading.Event)


class RunService:
    """The daemon: answers the run interface of docs/RUNS.md for ``robots``.

    One run at a time per robot, each on its own thread. Thread-safe ``start``/``close``.
    """

    def __init__(
        self,
        session: zenoh.Session,
        name: str,
        data_dir: str | Path | None = None,
        robots: Sequence[str] = ("r1",),
        history: History | None = None,
        start_timeout: float = START_TIMEOUT_S,
        wait_server: float = 30.0,
        worlds_dir: str | Path | None = None,
        known_map: Any = None,
    ) -> None:
        self.session = session
        self.name = keys.check_id(name, "client name")
        #: a known map's segments the planner's grid of every planned run starts from
        self.known_map = known_map
        #: The world files a request may name besides the shipped worlds (ValueError: no folder).
        self.worlds: WorldsDir | None = None
        if worlds_dir is not None:
            from hsoc.server.sim.worlds_dir import WorldsDir

            self.worlds = WorldsDir(worlds_dir)
        self.robots = [keys.check_id(r) for r in robots]
        if not self.robots:
            raise ValueError("a run service needs at least one robot")
        self.history = history if history is not None else History(data_dir)
        self.start_timeout = start_timeout
        self.wait_server = wait_server
        self.bad_requests = 0
        self._lock = threading.Lock()
        self._running: dict[str, _Running] = {}
        self._starting: set[str] = set()
        self._control_q: queue.Queue[tuple[str, Any] | None] = queue.Queue(QUERY_QUEUE)
        self._read_q: queue.Queue[tuple[str, Any] | None] = queue.Queue(QUERY_QUEUE)
        # MCAP exports on their own worker: a long run's takes seconds, reads must not wait
        self._export_q: queue.Queue[tuple[str, Any] | None] = queue.Queue(EXPORT_QUEUE)
        self._entities: list[Any] = []
        self._workers: list[threading.Thread] = []
        self._token: Any = None
        self._pubs: RunPublishers | None = None
        self._closed = False
        self._started = False

    # ------------------------------------------------------------ lifetime

    def start(self) -> RunService:
        if self._started:
            return self
        self._started = True
        s, n = self.session, self.name
        self._pubs = declare_run_publishers(s, n)
        cq, rq = self._control_q, self._read_q

        def handler(q: queue.Queue[tuple[str, Any] | None], kind: str) -> Callable[[Any], None]:
            def on_query(query: zenoh.Query) -> None:
                try:
                    q.put_nowait((kind, query))
                except queue.Full:
                    with query:
                        query.reply_err(_err("the daemon is overloaded; retry", "unavailable"))

            return on_query

        self._entities = [
            self._pubs.telemetry,
            self._pubs.changed,
            self._pubs.plan,
            s.declare_queryable(keys.client_status(n), handler(rq, "status")),
            s.declare_queryable(keys.run_start(n), handler(cq, "start")),
            s.declare_queryable(keys.run_stop(n), handler(cq, "stop")),
            s.declare_queryable(keys.runs(n), handler(rq, "runs")),
            s.declare_queryable(keys.run_record(n), handler(rq, "record")),
            s.declare_queryable(keys.run_state(n), handler(rq, "state")),
            s.declare_queryable(keys.run_mcap(n), handler(self._export_q, "mcap")),
        ]
        for q, label in ((cq, "control"), (rq, "reads"), (self._export_q, "exports")):
            t = threading.Thread(target=self._work, args=(q,), name=f"runs-{label}", daemon=True)
            t.start()
            self._workers.append(t)
        self._token = s.liveliness().declare_token(keys.client_alive(n))
        log.info("run service %s: robots %s, history %s", n, self.robots, self.history.db_path)
        return self

    def close(self) -> None:
        """Stop running runs (they end as "stopped"), undeclare everything, close the store."""
        if self._closed:
            return
        self._closed = True
        with self._lock:
            running = list(self._running.values())
        for r in running:
            r.stop.set()
        for r in running:
            r.thread.join(STOP_TIMEOUT_S)
        if self._token is not None:
            with contextlib.suppress(Exception):
                self._token.undeclare()
        for ent in self._entities:
            with contextlib.suppress(Exception):
                ent.undeclare()
        self._entities = []
        for q in (self._control_q, self._read_q, self._export_q):
            with contextlib.suppress(queue.Full):
                q.put(None, timeout=1.0)
        for t in self._workers:
            t.join(5.0)
        self.history.close()

    def __enter__(self) -> RunService:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ the workers

    def _work(self, q: queue.Queue[tuple[str, Any] | None]) -> None:
        while True:
            item = q.get()
            if item is None:
                return
            kind, query = item
            with query:
                try:
                    getattr(self, f"_answer_{kind}")(query)
                except RunFailed as e:
                    if e.error.code == "bad_request":
                        self.bad_requests += 1
                    query.reply_err(encode_run(e.error))
                except HistoryError as e:
                    query.reply_err(_err(str(e), "unavailable"))
                except Exception as e:  # a bug: answer it, log it, keep serving
                    log.exception("run service: %s query failed", kind)
                    with contextlib.suppress(Exception):
                        query.reply_err(_err(f"{kind}: {type(e).__name__}: {e}", "internal"))

    @staticmethod
    def _payload(query: zenoh.Query) -> bytes | None:
        p = query.payload
        return None if p is None else p.to_bytes()

    @staticmethod
    def _decode(query: zenoh.Query, cls: Any) -> Any:
        try:
            return decode_run(RunService._payload(query), cls)
        except ProtocolError as e:
            raise RunFailed(str(e), field=field_of(e)) from None

    # ------------------------------------------------------------ answers

    def status(self) -> ClientStatus:
        with self._lock:
            running = [r.runner.active() for r in self._running.values()]
        return ClientStatus(
            name=self.name,
            robots=list(self.robots),
            running=running,
            data_dir=str(self.history.data_dir),
            history_errors=self.history.errors,
            last_error=self.history.last_error,
            worlds=self.worlds.names() if self.worlds is not None else [],
        )

    def _answer_status(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, encode_run(self.status()))

    def _answer_start(self, query: zenoh.Query) -> None:
        req: RunRequest = self._decode(query, RunRequest)
        started = self.start_run(req)
        query.reply(query.key_expr, encode_run(started))

    def start_run(self, req: RunRequest) -> RunStarted:
        """Prepare and start a run; RunFailed with the reason if it cannot start."""
        if self._closed:
            raise RunFailed("the run service is closing", code="unavailable")
        if req.robot not in self.robots:
            raise RunFailed(
                f"robot {req.robot!r} is not driven by {self.name!r} "
                f"(its robots: {', '.join(self.robots)})",
                code="unknown_robot",
                field="robot",
            )
        with self._lock:
            cur = self._running.get(req.robot)
        if cur is not None and cur.thread.is_alive() and cur.runner.status != "running":
            # its record says it ended; its thread is still letting go of the robot: a run
            # started the moment the last one ended (hsoc up, a quick operator) waits for that
            cur.thread.join(ENDING_JOIN_S)
        with self._lock:
            cur = self._running.get(req.robot)
            if cur is not None and cur.thread.is_alive():
                raise RunFailed(
                    f"robot {req.robot!r} is busy with run {cur.runner.run_id}",
                    code="busy",
                    field="robot",
                )
            if req.robot in self._starting:
                raise RunFailed(
                    f"robot {req.robot!r} is busy: a run is starting", code="busy", field="robot"
                )
            self._starting.add(req.robot)
        try:
            return self._start_run(req)
        finally:
            with self._lock:
                self._starting.discard(req.robot)

    def _start_run(self, req: RunRequest) -> RunStarted:
        robot = RobotClient(self.session, req.robot, name=f"{self.name}.{uuid.uuid4().hex[:6]}")
        runner = Runner(
            self.session,
            robot,
            req,
            client=self.name,
            source="daemon",
            history=self.history,
            wait_server=self.wait_server,
            publishers=self._pubs,
            worlds=self.worlds,
            known_map=None if req.planner == "none" else self.known_map,
        )
        try:
            runner.prepare(self.start_timeout)
        except BaseException:
            robot.close()
            raise
        stop = threading.Event()
        running: _Running
        thread = threading.Thread(
            target=lambda: self._run(running), name=f"run-{req.robot}", daemon=True
        )
        running = _Running(runner=runner, stop=stop, thread=thread)
        with self._lock:
            self._running[req.robot] = running
        thread.start()
        log.info("run %s started on %s (%s)", runner.run_id, req.robot, req.controller)
        return RunStarted(run_id=runner.run_id, robot=req.robot)

    def _run(self, running: _Running) -> None:
        runner = running.runner
        try:
            runner.execute(running.stop.is_set)
        finally:
            with contextlib.suppress(Exception):
                runner.robot.close()
            running.done.set()
            with self._lock:
                if self._running.get(runner.req.robot) is running:
                    del self._running[runner.req.robot]

    def _answer_stop(self, query: zenoh.Query) -> None:
        req: RunStop = self._decode(query, RunStop)
        query.reply(query.key_expr, encode_run(self.stop_run(req)))

    def stop_run(self, req: RunStop) -> RunStopped:
        with self._lock:
            target = None
            for r in self._running.values():
                if (req.run_id is None or r.runner.run_id == req.run_id) and (
                    req.robot is None or r.runner.req.robot == req.robot
                ):
                    target = r
                    break
        if target is None:
            if req.run_id is None:
                raise RunFailed(f"no run is running on robot {req.robot!r}", "not_found", "robot")
            s = self.history.summary(req.run_id)
            if s is None:
                raise RunFailed(f"no run {req.run_id!r}", "not_found", "run_id")
            return RunStopped(run_id=s.run_id, status=s.status)
        target.stop.set()
        if not target.done.wait(STOP_TIMEOUT_S):
            raise RunFailed(
                f"run {target.runner.run_id} did not stop within {STOP_TIMEOUT_S:.0f} s",
                "internal",
            )
        return RunStopped(run_id=target.runner.run_id, status=target.runner.status)

    def _answer_runs(self, query: zenoh.Query) -> None:
        q: RunQuery = self._decode(query, RunQuery)
        self.history.mark_interrupted()  # a CLI run on this data dir may have died since
        query.reply(query.key_expr, encode_run(self.history.list_runs(q)))

    def _run_id_of(self, query: zenoh.Query, suffix: str = "") -> str:
        key = str(query.key_expr)
        if suffix and key.endswith(suffix):
            key = key[: -len(suffix)]
        run_id = key.rsplit("/", 1)[-1]
        try:
            return keys.check_id(run_id, "run id")
        except ValueError as e:
            raise RunFailed(str(e), field="run_id") from None

    def _answer_record(self, query: zenoh.Query) -> None:
        run_id = self._run_id_of(query)
        self.history.mark_interrupted()
        rec = self.history.record(run_id)
        if rec is None:
            raise RunFailed(f"no run {run_id!r}", "not_found", "run_id")
        query.reply(query.key_expr, encode_run(rec))

    def _answer_state(self, query: zenoh.Query) -> None:
        run_id = self._run_id_of(query, "/state")
        path = self.history.state_path(run_id)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            if self.history.summary(run_id) is None:
                raise RunFailed(f"no run {run_id!r}", "not_found", "run_id") from None
            raise RunFailed(f"run {run_id!r} has no learned state", "not_found") from None
        except OSError as e:
            raise RunFailed(f"{path}: cannot read: {e.strerror or e}", "unavailable") from None
        query.reply(query.key_expr, data)

    def _answer_mcap(self, query: zenoh.Query) -> None:
        from hsoc.client.mcap_export import record_to_mcap, shipped_world

        run_id = self._run_id_of(query, "/mcap")
        self.history.mark_interrupted()
        rec = self.history.record(run_id)
        if rec is None:
            raise RunFailed(f"no run {run_id!r}", "not_found", "run_id")
        query.reply(query.key_expr, record_to_mcap(rec, shipped_world(rec.summary.world)))


def _err(message: str, code: str, field: str | None = None) -> bytes:
    return encode_run(RunError(message=message, code=code, field=field))
