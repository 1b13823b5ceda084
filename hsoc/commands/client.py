"""``hsoc client``: one run, the runs daemon (``--serve``), or a run exported as MCAP."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
import uuid
from typing import Any

from hsoc import shutdown
from hsoc.affinity import add_cpus_arg
from hsoc.commands.common import (
    DEFAULT_ROBOT,
    EXIT_NOT_RECORDED,
    data_dir_arg,
    stop_on_signals,
    zenoh_user,
)
from hsoc.protocol.zconf import ZenohOptions, add_zenoh_args, open_session


def add_client_args(p: argparse.ArgumentParser, standalone: bool = True) -> None:
    """Client options; ``standalone`` False when the simulator's options (robot, seed) are there."""
    from hsoc.controller import registry

    if standalone:
        p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default r1)")
        p.add_argument("--seed", type=int, default=0, help="reset a simulator with this seed")

    def controller_name(text: str) -> str:
        try:
            registry.parse(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
        return text

    p.add_argument(
        "--controller",
        type=controller_name,
        default="blend",
        metavar="NAME[:OPTIONS]",
        help=f"one of {', '.join(registry.names())}; NAME+gradient is short for NAME "
        "--planner gradient; NAME:{JSON} sets its options (`hsoc controllers NAME` lists them) "
        "(default blend; cm for hsoc up)",
    )
    p.add_argument(
        "--planner",
        choices=["none", *registry.PLANNERS],
        default=None,
        help="gradient: steer the controller along a gradient plan over the map the client "
        "builds from the scans (docs/CONTROLLER.md, the planning layer); default none",
    )
    p.add_argument(
        "--map",
        default=None,
        metavar="FILE",
        help="with --planner: start the planner's grid from this map (any world or map file "
        "the simulator loads, or a shipped world's name), in the frame of the robot's poses",
    )
    p.add_argument("--steps", type=int, default=5000, help="decision budget; 0 = until done")
    p.add_argument("--no-reset", action="store_true", help="do not reset a simulator first")
    p.add_argument(
        "--keep-going",
        action="store_true",
        help="run the whole step budget even after the target sequence is exhausted",
    )
    p.add_argument(
        "--name",
        default=None,
        help="client name (default: USER.<random> with a zenoh --user, else client-<random>; "
        "with --serve, the daemon's name: default USER, else hsoc-client)",
    )
    p.add_argument(
        "--state",
        default=None,
        metavar="FILE",
        help="learned state: loaded at start if FILE exists, saved after every learning "
        "event and at the end (learning controllers only)",
    )
    p.add_argument("--freeze", action="store_true", help="act without learning")
    p.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the server")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line")
    p.add_argument(
        "--data-dir",
        default=None,
        metavar="DIR",
        help="run history and learned states (default $HSOC_DATA or ~/.local/share/hsoc)",
    )
    p.add_argument(
        "--worlds-dir",
        default=None,
        metavar="DIR",
        help="the daemon's runs may name a world file in DIR by its file name (world_0.world.gz;"
        " maps with their <stem>.task.toml), besides the shipped worlds (with --serve; hsoc up)",
    )


def controller_and_planner(args: argparse.Namespace) -> tuple[str, str]:
    """``--controller`` and ``--planner`` as a run request takes them: ``cm+gradient`` is
    ``cm`` with the gradient planner; ValueError when the two say different things."""
    from hsoc.controller import registry

    base, suffix = registry.split(registry.parse(args.controller)[0])
    planner = getattr(args, "planner", None)
    if suffix is not None and planner is not None and planner != suffix:
        raise ValueError(f"--controller {args.controller} and --planner {planner} disagree")
    return base, planner or suffix or "none"


def map_arg(args: argparse.Namespace, planner: str) -> Any:
    """``--map``'s segments (M, 4), or None; ValueError saying what is wrong."""
    path = getattr(args, "map", None)
    if path is None:
        return None
    if planner == "none":
        raise ValueError("--map is the planner's: add --planner gradient")
    from hsoc.server.sim import WorldError, load_world

    try:
        return load_world(path).segments
    except WorldError as e:
        raise ValueError(f"--map: {e}") from None


def _run_client(args: argparse.Namespace, session: object, stop: threading.Event) -> int:
    """One run (``hsoc client``, and each of ``hsoc up``'s), recorded in the history of
    ``--data-dir`` and published as telemetry, through the daemon's own code path."""
    from pathlib import Path

    from hsoc.client.history import History, HistoryError
    from hsoc.client.robot import RobotClient
    from hsoc.client.run_controller import RunFailed
    from hsoc.client.runner import Runner, declare_run_publishers
    from hsoc.controller import registry
    from hsoc.protocol.runs import RunRequest

    try:
        controller, planner = controller_and_planner(args)
        known_map = map_arg(args, planner)
    except ValueError as e:
        print(f"hsoc: {e}", file=sys.stderr)
        return 2
    state = getattr(args, "state", None)
    if state is not None and not registry.learns(controller):
        print(f"hsoc: --state: controller {controller!r} has no learned state", file=sys.stderr)
        return 2
    try:
        history = History(data_dir_arg(args))
    except HistoryError as e:
        print(f"hsoc: {e}", file=sys.stderr)
        return 2
    user = zenoh_user(args)
    name = args.name or (f"{user}.{uuid.uuid4().hex[:8]}" if user else None)
    robot = RobotClient(session, args.robot, name=name)  # type: ignore[arg-type]
    pubs = declare_run_publishers(session, robot.name)  # type: ignore[arg-type]
    try:
        req = RunRequest(
            robot=args.robot,
            controller=controller,
            planner=planner,
            seed=None if args.no_reset else args.seed,
            steps=args.steps,
            learning=not getattr(args, "freeze", False),
            until_done=not args.keep_going,
            operator=os.environ.get("USER", ""),
            options=registry.parse(args.controller)[1],
        )
        progress = Progress(enabled=not args.json)
        runner = Runner(
            session,  # type: ignore[arg-type]
            robot,
            req,
            client=robot.name,
            source="cli",
            history=history,
            state_file=None if state is None else Path(state),
            publishers=pubs,
            progress=progress,
            known_map=known_map,
        )
        loading = state is not None and os.path.exists(state)
        try:
            runner.prepare(timeout=args.timeout)
        except RunFailed as e:
            print(f"hsoc: {e}", file=sys.stderr)
            return 2
        if loading:
            print(f"hsoc: learned state loaded from {state}", file=sys.stderr)
        info = runner.info
        if not args.json and info is not None:
            print(f"hsoc: connected to {info.name} ({info.kind}, {info.clock}, world {info.world})")
        summary = runner.execute(stop.is_set)
        return _report(args, runner, summary, progress, history, state, stop)
    finally:
        robot.close()
        pubs.undeclare()
        history.close()


def _report(
    args: argparse.Namespace,
    runner: Any,
    summary: Any,
    progress: Progress,
    history: Any,
    state: str | None,
    stop: threading.Event,
) -> int:
    """What a finished run says (its result, a lost record, a signal) and its exit status."""
    if runner.record_error is not None:
        print(
            f"\nhsoc: run {summary.run_id}'s record could not be written to the history "
            f"({runner.record_error})",
            file=sys.stderr,
        )
    if summary.status == "failed":
        print(f"\nhsoc: {summary.error}", file=sys.stderr)
        return 3
    result = runner.result
    assert result is not None
    progress.finish(result)
    signum = shutdown.first_signal() if stop.is_set() else None
    if signum is not None:
        _say_interrupted(signum, summary.run_id, result.steps, runner, history, state)
    if args.json:
        out = result.summary()
        out.update(
            run_id=summary.run_id,
            status=summary.status,
            recorded=runner.record_error is None,
            record_error=runner.record_error,
            options=runner.req.options,
            values=runner.telemetry().values,
        )
        print(json.dumps(out), flush=True)
    if runner.record_error is not None:
        return EXIT_NOT_RECORDED
    return 128 + signum if signum is not None else 0


def _say_interrupted(
    signum: int, run_id: str, steps: int, runner: Any, history: Any, state: str | None
) -> None:
    """What a run stopped by a signal (Ctrl-C) left behind: its record and learned state."""
    name = signal.Signals(signum).name
    where = (
        f"recorded as stopped in {history.db_path}"
        if runner.record_error is None
        else "NOT recorded (see above)"
    )
    learning = runner.summary is not None and runner.summary.learning
    kept = f"; learned state saved to {state}" if state is not None and learning else ""
    print(f"\nhsoc: {name}: run {run_id} stopped after {steps} steps, {where}{kept}",
          file=sys.stderr)  # fmt: skip


class Progress:
    """A one-line, once-a-second progress report on the terminal: redrawn in place on a tty;
    otherwise (a pipe, a log) a line a second, leaving out a line that would repeat the last
    one and the lines before the run's first step."""

    def __init__(self, enabled: bool, interval: float = 1.0) -> None:
        self.enabled = enabled
        self.interval = interval
        self._next = 0.0
        self.tty = sys.stdout.isatty()
        self._last_line = ""

    def __call__(self, r: object) -> None:
        now = time.monotonic()
        if not self.enabled or now < self._next or not r.steps:  # type: ignore[attr-defined]
            return
        self._next = now + self.interval
        self._print(r, final=False)

    def _print(self, r: object, final: bool) -> None:
        total = getattr(r, "targets_total", None)
        caps = f"{r.captures}/{total}" if total else f"{r.captures}"  # type: ignore[attr-defined]
        line = (
            f"step {r.steps:6d}  captures {caps:>7}  "  # type: ignore[attr-defined]
            f"collisions {r.collisions:4d}"  # type: ignore[attr-defined]
        )
        if self.tty:
            print("\r" + line, end="\n" if final else "", flush=True)
        elif line != self._last_line:
            print(line, flush=True)
        self._last_line = line

    def finish(self, r: object) -> None:
        if self.enabled:
            self._print(r, final=True)


def cmd_client(args: argparse.Namespace) -> int:
    if args.export_mcap:
        return _export_mcap(args)
    stop = threading.Event()
    stop_on_signals(stop)
    if args.serve:
        return _serve(args, stop)
    session = open_session(ZenohOptions.from_args(args, "client"))
    try:
        return _run_client(args, session, stop)
    finally:
        session.close()


def _export_mcap(args: argparse.Namespace) -> int:
    """``hsoc client --export-mcap RUN_ID FILE``: a run of the history as MCAP (docs/RUNS.md)."""
    from hsoc.client.history import HistoryError
    from hsoc.client.mcap_export import ExportError, export_run

    run_id, path = args.export_mcap
    try:
        size = export_run(run_id, path, data_dir_arg(args))
    except (ExportError, HistoryError, ValueError) as e:
        print(f"hsoc: {e}", file=sys.stderr)
        return 1
    print(f"hsoc: run {run_id} written to {path} ({size} bytes, MCAP)")
    return 0


def _serve(args: argparse.Namespace, stop: threading.Event) -> int:
    """``hsoc client --serve``: the daemon, until SIGTERM/SIGINT (docs/RUNS.md)."""
    from hsoc.client.history import HistoryError
    from hsoc.client.service import RunService
    from hsoc.protocol import keys

    robots = [r.strip() for r in (args.robots or args.robot).split(",") if r.strip()]
    name = args.name or zenoh_user(args) or "hsoc-client"
    try:
        keys.check_id(name, "client name")
        for r in robots:
            keys.check_id(r)
    except ValueError as e:
        print(f"hsoc: {e}", file=sys.stderr)
        return 2
    session = open_session(ZenohOptions.from_args(args, "client"))
    try:
        try:
            svc = RunService(
                session, name, data_dir_arg(args), robots=robots, worlds_dir=args.worlds_dir
            )
        except (HistoryError, ValueError) as e:
            print(f"hsoc: {e}", file=sys.stderr)
            return 2
        try:
            svc.start()
            for rid in svc.history.interrupted:
                print(f"hsoc: run {rid} was interrupted (its process died)", file=sys.stderr)
            print(
                f"hsoc: client daemon {name} serving robots {', '.join(robots)}; "
                f"history {svc.history.db_path}",
                flush=True,
            )
            while not stop.wait(0.5):
                pass
        finally:
            svc.close()
    finally:
        session.close()
    return 0


def add_parser(sub: Any) -> None:
    cl = sub.add_parser("client", help="the controller client daemon for one robot")
    add_client_args(cl)
    cl.add_argument(
        "--serve",
        action="store_true",
        help="daemon mode: wait for run requests over zenoh (docs/RUNS.md) instead of one run",
    )
    cl.add_argument(
        "--robots",
        default=None,
        metavar="ID,ID",
        help="with --serve: the robots the daemon may drive (default: --robot)",
    )
    cl.add_argument(
        "--export-mcap",
        nargs=2,
        default=None,
        metavar=("RUN_ID", "FILE"),
        help="write a recorded run (of --data-dir) as an MCAP file for Foxglove, and exit",
    )
    add_zenoh_args(cl)
    add_cpus_arg(cl)
    cl.set_defaults(func=cmd_client)
