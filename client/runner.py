"""One run from its request to its final record: :class:`Runner`, the one code path of
``hsoc client`` (a single run) and of the runs daemon (``client.service``).

A run, in order: check the request (controller, options, initial state) -> ask the robot who it
is -> take control -> set the simulator's world/model/ranger -> record the run (status running)
-> the sync loop (client/daemon.py) with hooks that record events, the learning curve and the
trajectory, checkpoint the learned state at every learning event and publish telemetry at most
20 times a second -> the final status, truthfully: finished, stopped, or failed (with why). A
run whose process dies stays "running" on disk until the next History opened on that data dir
marks it interrupted; its last checkpoint is in ``states/``.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import zenoh

from hsoc.client.daemon import RunConfig, RunResult, run_controller
from hsoc.client.history import History, HistoryError
from hsoc.client.recorder import RunRecorder
from hsoc.client.robot import Back, ClientError, ControlRefused, Lost, NoServerError, RobotClient
from hsoc.protocol import Event, EventKind, RobotInfo, keys
from hsoc.protocol.runs import (
    ActiveRun,
    RunEvent,
    RunRequest,
    RunSummary,
    Telemetry,
    acting_name,
    encode_run,
)

if TYPE_CHECKING:
    from hsoc.server.sim.worlds_dir import WorldsDir

from hsoc.client.run_controller import (
    IntrospectError,
    RunFailed,
    StateCheckpoint,
    controller_with_state,
    learns_or_fail,
    new_run_id,
    reported_values,
    telemetry_layout,
)
from hsoc.client.run_plan import PlanPublisher
from hsoc.client.run_world import configure, resolve_world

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
#: How long a run/start waits for the robot's info, its control grant and the new settings.
START_TIMEOUT_S = 5.0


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
        plan_pub = None if publishers is None else publishers.plan
        self.plan = PlanPublisher(self.run_id, self.req.robot, plan_pub)
        self.info: RobotInfo | None = None
        self.controller: Any = None
        #: what the controller asks the dashboard to plot, and its counts (bounded)
        self._layout: tuple[dict[str, list[str]], list[str]] = ({}, [])
        self._introspect_failed = False  # logged once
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
        learns = learns_or_fail(req.controller)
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
        learns_or_fail(req.controller)  # an unknown controller: a bad request naming the close ones
        try:
            self.controller = controller_with_state(
                req.controller, self._initial_state(), req.learning, req.planner, req.options
            )
        except ValueError as e:
            raise RunFailed(str(e), field="initial_state") from None
        self._layout = telemetry_layout(self.controller)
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
        self.world_arg, self.world_name = resolve_world(world, self.worlds)

    def _configure(self, info: RobotInfo, timeout: float) -> RobotInfo:
        """Set the simulator's model/ranger/world as asked; wait until its info shows them."""
        return configure(self.robot, self.req, info, self.world_arg, self.world_name, timeout)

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
            learning=bool(req.learning and learns_or_fail(req.controller)),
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
        if self.req.options:
            metrics["options"] = dict(self.req.options)
        with contextlib.suppress(IntrospectError):
            metrics["controller"] = reported_values(self.controller)  # finite, as telemetry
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
        if hasattr(self.controller, "plan_view") and self.plan.due(now):
            self._publish_plan(r, record=self.plan.record_due(now))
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
        try:
            t.values = reported_values(self.controller)
        except IntrospectError as e:  # the run goes on; telemetry without the controller's
            if not self._introspect_failed:
                log.warning("%s (telemetry goes on without its values)", e)
            self._introspect_failed = True
        t.plots, t.counters = self._layout
        return t

    def _publish_telemetry(self) -> None:
        if self.telemetry_pub is None:
            return
        try:
            self.telemetry_pub.put(encode_run(self.telemetry()))
        except Exception as e:  # a closing session: telemetry is best effort
            self.publish_errors += 1
            log.debug("telemetry not published: %s", e)

    def _publish_plan(self, r: RunResult, record: bool, with_map: bool = False) -> None:
        """Publish the plan's map and path (``client.run_plan``); with ``record`` also keep
        them in the run record as a ``plan`` event, within the events' budget."""
        keep = record and self.recorder is not None and self._events_n < MAX_EVENTS
        data = self.plan.publish(self.controller, keep, with_map)
        if data is None or self.recorder is None:
            return
        self._events_n += 1
        t = round(time.monotonic() - self._t0, 4)
        self.recorder.event(RunEvent(r.steps, t, "plan", r.final_pose, data))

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
