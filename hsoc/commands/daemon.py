"""``hsoc daemon``: the runs daemon -- runs controllers on robots when asked over zenoh (by the
dashboard, or anyone with the ``runs`` keys: docs/RUNS.md), recording each in the history."""

from __future__ import annotations

import argparse
import sys
import threading
from typing import Any

from hsoc.affinity import add_cpus_arg
from hsoc.commands.common import (
    DEFAULT_ROBOT,
    add_data_dir_arg,
    add_worlds_dir_arg,
    data_dir_arg,
    stop_on_signals,
    zenoh_user,
)
from hsoc.protocol.zconf import ZenohOptions, add_zenoh_args, open_session


def cmd_daemon(args: argparse.Namespace) -> int:
    """Serve run requests until SIGTERM/SIGINT (exit 0: a daemon's normal end)."""
    from hsoc.client.history import HistoryError
    from hsoc.client.service import RunService
    from hsoc.protocol import keys

    robots = [r.strip() for r in args.robots.split(",") if r.strip()]
    name = args.name or zenoh_user(args) or "hsoc-client"
    try:
        keys.check_id(name, "client name")
        for r in robots:
            keys.check_id(r)
    except ValueError as e:
        print(f"hsoc: {e}", file=sys.stderr)
        return 2
    stop = threading.Event()
    stop_on_signals(stop)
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
    d = sub.add_parser(
        "daemon",
        help="the runs daemon: runs robots when asked over zenoh (the dashboard's)",
        description="The runs daemon: starts, stops and records runs on its robots when a "
        "dashboard or any zenoh peer asks (docs/RUNS.md); runs until SIGTERM or Ctrl-C.",
    )
    d.add_argument(
        "--name",
        default=None,
        help="the daemon's name: its keys are hsoc/client/NAME/... (default: the zenoh --user, "
        "else hsoc-client)",
    )
    d.add_argument(
        "--robots",
        default=DEFAULT_ROBOT,
        metavar="ID,ID",
        help="the robots the daemon may drive (default %(default)s)",
    )
    add_data_dir_arg(d)
    add_worlds_dir_arg(d)
    add_zenoh_args(d)
    add_cpus_arg(d)
    d.set_defaults(func=cmd_daemon)
