"""``hsoc client``: one run of a controller on a robot, recorded in the run history (the runs
daemon is ``hsoc daemon``; ``--serve`` and ``--export-mcap`` are its deprecated spellings)."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
import uuid
from typing import TYPE_CHECKING, Any

from hsoc import shutdown
from hsoc.affinity import add_cpus_arg
from hsoc.commands import daemon, runs
from hsoc.commands.common import (
    DEFAULT_ROBOT,
    EXIT_NOT_RECORDED,
    add_controller_args,
    add_data_dir_arg,
    add_worlds_dir_arg,
    data_dir_arg,
    run_choice,
    run_request,
    stop_on_signals,
    zenoh_user,
)

if TYPE_CHECKING:
    import zenoh

    from hsoc.client.daemon import RunResult
from hsoc.protocol.zconf import ZenohOptions, add_zenoh_args, open_session


def add_client_args(p: argparse.ArgumentParser, standalone: bool = True) -> None:
    """Client options; ``standalone`` False when the simulator's options (robot, seed) are there."""
    if standalone:
        p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default %(default)s)")
        p.add_argument(
            "--seed", type=int, default=0, help="reset a simulator with this seed (default 0)"
        )
    add_controller_args(p)
    p.add_argument(
        "--steps", type=int, default=5000, help="decision budget; 0 = until done (default 5000)"
    )
    p.add_argument("--no-reset", action="store_true", help="do not reset a simulator first")
    p.add_argument(
        "--keep-going",
        action="store_true",
        help="run the whole step budget even after the target sequence is exhausted",
    )
    p.add_argument(
        "--name",
        default=None,
        help="client name (default: USER.<random> with a zenoh --user, else client-<random>)"
        if standalone
        else "the runs daemon's name (default up)",
    )
    p.add_argument(
        "--state",
        default=None,
        metavar="FILE",
        help="learned state: loaded at start if FILE exists, saved after every learning "
        "event and at the end (learning controllers only; default: none)",
    )
    p.add_argument("--freeze", action="store_true", help="act without learning")
    if standalone:
        p.add_argument(
            "--timeout",
            type=float,
            default=10.0,
            help="seconds to wait for the server (default 10)",
        )
    p.add_argument("--json", action="store_true", help="print the result as one JSON line")
    add_data_dir_arg(p)


def _run_client(args: argparse.Namespace, session: zenoh.Session, stop: threading.Event) -> int:
    """One run (``hsoc client``, and each of ``hsoc up``'s), recorded in the history of
    ``--data-dir`` and published as telemetry, through the daemon's own code path."""
    from pathlib import Path

    from hsoc.client.history import History, HistoryError
    from hsoc.client.robot import RobotClient
    from hsoc.client.run_controller import RunFailed
    from hsoc.client.runner import Runner, declare_run_publishers
    from hsoc.controller import registry

    choice = run_choice(args)
    if choice is None:
        return 2
    state = getattr(args, "state", None)
    if state is not None and not registry.learns(choice.controller):
        print(
            f"hsoc: --state: controller {choice.controller!r} has no learned state",
            file=sys.stderr,
        )
        return 2
    try:
        history = History(data_dir_arg(args))
    except HistoryError as e:
        print(f"hsoc: {e}", file=sys.stderr)
        return 2
    user = zenoh_user(args)
    name = args.name or (f"{user}.{uuid.uuid4().hex[:8]}" if user else None)
    robot = RobotClient(session, args.robot, name=name)
    pubs = declare_run_publishers(session, robot.name)
    try:
        req = run_request(args, choice, operator=os.environ.get("USER", ""))
        progress = Progress(enabled=not args.json)
        runner = Runner(
            session,
            robot,
            req,
            client=robot.name,
            source="cli",
            history=history,
            state_file=None if state is None else Path(state),
            publishers=pubs,
            progress=progress,
            known_map=choice.known_map,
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


def _say_counters(runner: Any) -> None:
    """The counts the run's controller reports (its ``telemetry_counters``), on one line."""
    t = runner.telemetry()
    shown = [f"{k} {round(t.values[k])}" for k in t.counters if k in t.values]
    if shown:
        print(f"{t.controller}: {'  '.join(shown)}", flush=True)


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
    if progress.enabled:
        _say_counters(runner)
    signum = shutdown.first_signal() if stop.is_set() else None
    if progress.enabled and signum is None and runner.record_error is None:
        print(f"hsoc: run {summary.run_id} {summary.status}, recorded in {history.data_dir}")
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

    def __call__(self, r: RunResult) -> None:
        now = time.monotonic()
        if not self.enabled or now < self._next or not r.steps:
            return
        self._next = now + self.interval
        self._print(r, final=False)

    def _print(self, r: RunResult, final: bool) -> None:
        total = getattr(r, "targets_total", None)
        caps = f"{r.captures}/{total}" if total else f"{r.captures}"
        line = f"step {r.steps:6d}  captures {caps:>7}  collisions {r.collisions:4d}"
        if self.tty:
            print("\r" + line, end="\n" if final else "", flush=True)
        elif line != self._last_line:
            print(line, flush=True)
        self._last_line = line

    def finish(self, r: RunResult) -> None:
        if self.enabled:
            self._print(r, final=True)


def cmd_client(args: argparse.Namespace) -> int:
    if args.export_mcap:  # deprecated: hsoc runs export
        print("hsoc: `client --export-mcap` is now `hsoc runs export`", file=sys.stderr)
        args.run_id, args.file = args.export_mcap
        return runs.cmd_export(args)
    if args.serve:  # deprecated: hsoc daemon
        print("hsoc: `client --serve` is now `hsoc daemon`", file=sys.stderr)
        args.robots = args.robots or args.robot
        return daemon.cmd_daemon(args)
    stop = threading.Event()
    stop_on_signals(stop)
    session = open_session(ZenohOptions.from_args(args, "client"))
    try:
        return _run_client(args, session, stop)
    finally:
        session.close()


def add_parser(sub: Any) -> None:
    cl = sub.add_parser("client", help="one run of a controller on a robot (recorded)")
    add_client_args(cl)
    # the old spellings of `hsoc daemon` and `hsoc runs export`, kept one release, not shown
    cl.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    cl.add_argument("--robots", default=None, help=argparse.SUPPRESS)
    add_worlds_dir_arg(cl, hidden=True)
    cl.add_argument("--export-mcap", nargs=2, default=None, help=argparse.SUPPRESS)
    add_zenoh_args(cl)
    add_cpus_arg(cl)
    cl.set_defaults(func=cmd_client)
