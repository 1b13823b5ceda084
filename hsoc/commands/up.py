"""``hsoc up``: the embedded default -- simulator, runs daemon and dashboard on loopback."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import threading
import time
from typing import Any

from hsoc.affinity import add_cpus_arg
from hsoc.commands.client import Progress, add_client_args
from hsoc.commands.common import (
    RunChoice,
    add_worlds_dir_arg,
    data_dir_arg,
    run_choice,
    run_request,
    stop_on_signals,
)
from hsoc.commands.server import add_sim_args, make_sim_server
from hsoc.commands.web import add_web_args, check_web_args, start_web
from hsoc.protocol.zconf import DEFAULT_ENDPOINT, ZenohOptions, add_zenoh_args, open_session


def cmd_up(args: argparse.Namespace) -> int:
    """The embedded default, in one process and one zenoh session: a simulator, the runs daemon
    and the dashboard; prints the dashboard URL with a one-time operator token and runs the
    default controller (the next run, seed + 1, when one finishes) so the robot moves."""
    import secrets

    from hsoc.client.history import HistoryError
    from hsoc.client.service import RunService
    from hsoc.protocol.runs import acting_name

    choice = run_choice(args)
    if choice is None:
        return 2
    if getattr(args, "state", None) is not None:
        print(
            "hsoc up: --state is for `hsoc client`; here every run's learned state is kept in "
            "the history (start a run from an earlier one's in the dashboard)",
            file=sys.stderr,
        )
        return 2
    if not args.no_web:
        check_web_args(args)  # a bad token stops here, before anything has started
    stop = threading.Event()
    stop_on_signals(stop)
    session = open_session(ZenohOptions.from_args(args, "server"))
    server_stop = threading.Event()
    svc = None
    web = None
    try:
        server = make_sim_server(args, session)
        t = threading.Thread(target=server.run, args=(server_stop,), name="robot-server")
        t.start()
        try:
            try:
                svc = RunService(
                    session,
                    args.name or "up",
                    data_dir_arg(args),
                    robots=[args.robot],
                    worlds_dir=args.worlds_dir,
                    known_map=choice.known_map,
                )
            except (HistoryError, ValueError) as e:
                print(f"hsoc: {e}", file=sys.stderr)
                return 2
            svc.start()
            where = ", ".join(args.listen or [DEFAULT_ENDPOINT])
            acting = acting_name(choice.controller, choice.planner)
            runs = "no run (--no-run): start one from the dashboard" if args.no_run else acting
            print(
                f"hsoc up: robot {args.robot} in world {args.world} ({args.ranger}, "
                f"{args.model}), controller {runs}; zenoh on {where}",
                flush=True,
            )
            if not args.no_web:
                login = secrets.token_urlsafe(24)
                web = start_web(args, session, login_token=login)
                print(
                    f"hsoc up: dashboard {web.url}/  operator login (one-time): "
                    f"{web.url}/login?token={login}",
                    flush=True,
                )
            print(f"hsoc up: history in {svc.history.db_path}; Ctrl-C to stop", flush=True)
            if args.no_run:
                while not stop.wait(0.5):
                    pass
                return 0
            return _run_after_run(args, svc, choice, stop)
        finally:
            if web is not None:
                web.stop()
            if svc is not None:
                svc.close()
            server_stop.set()
            t.join(timeout=5)
    finally:
        session.close()


def _run_after_run(
    args: argparse.Namespace, svc: Any, choice: RunChoice, stop: threading.Event
) -> int:
    """The default runs, one after another (seed + 1; a learning controller from the last
    one's state), until Ctrl-C, ``--once``, or a run that does not finish: the dashboard's
    operators then start the next."""
    from hsoc.client.run_controller import RunFailed
    from hsoc.controller import registry

    rc = 0
    first = True
    learned: str | None = None  # the last finished CM run: the next one goes on from it
    while not stop.is_set():
        req = run_request(args, choice, operator="hsoc up", initial_state=learned)
        try:
            run_id = svc.start_run(req).run_id
        except RunFailed as e:
            print(f"hsoc up: run not started: {e}", file=sys.stderr)
            if first or args.once:
                return 3
            # e.g. an operator drives the robot: the dashboard starts the next run
            while not stop.wait(0.5):
                pass
            break
        first = False
        status = _follow_run(svc, run_id, stop, as_json=args.json)
        if status != "finished":
            rc = 0 if status == "stopped" else 3
            if not stop.is_set() and not args.once:
                # stopped (from the dashboard) or failed: the rest is the operators'
                print(f"hsoc up: run {status}; start the next one from the dashboard", flush=True)
                while not stop.wait(0.5):
                    pass
                rc = 0
            break
        if args.once:
            break
        args.seed += 1
        if registry.learns(choice.controller):
            learned = run_id
        print(
            f"hsoc up: next run, seed {args.seed}"
            + (f", from the state learned in run {learned}" if learned else ""),
            flush=True,
        )
    return rc


def _follow_run(svc: Any, run_id: str, stop: threading.Event, as_json: bool = False) -> str:
    """Print a run's progress once a second until it ends (or ``stop``: then stop it); with
    ``as_json`` only its summary at the end, as one JSON line."""
    from hsoc.protocol.runs import RunStop, summary_dict

    progress = Progress(enabled=not as_json)
    while True:
        if stop.is_set():
            with contextlib.suppress(Exception):
                svc.stop_run(RunStop(run_id=run_id))
        s = svc.history.summary(run_id)
        if s is not None and s.status != "running":
            progress.finish(s)
            if as_json:
                print(json.dumps(summary_dict(s)), flush=True)
            if s.error:
                print(f"hsoc up: run {run_id} {s.status}: {s.error}", file=sys.stderr)
            return str(s.status)
        if s is not None:
            progress(s)
        time.sleep(0.25)


def add_parser(sub: Any) -> None:
    up = sub.add_parser("up", help="simulator + controller client on loopback (the default job)")
    add_sim_args(up)
    add_client_args(up, standalone=False)
    add_worlds_dir_arg(up)
    up.add_argument("--once", action="store_true", help="exit after one run")
    up.add_argument("--no-run", action="store_true", help="start no run (the dashboard will)")
    up.add_argument("--no-web", action="store_true", help="without the dashboard")
    add_web_args(up, prefix="web-")
    # the main job shows the learning controller at work in the paper's Table III room
    up.set_defaults(func=cmd_up, speedup=1.0, controller="cm", world="table3")
    add_zenoh_args(up)
    add_cpus_arg(up)
