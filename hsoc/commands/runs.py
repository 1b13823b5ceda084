"""``hsoc runs``: the run history of a data dir -- its runs listed, one exported as MCAP.

::

    hsoc runs list --data-dir /tmp/hsoc-data          # one run a line, newest first
    hsoc runs export RUN_ID run.mcap                  # for Foxglove / Lichtblick (docs/RUNS.md)
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

from hsoc.commands.common import add_data_dir_arg, data_dir_arg

#: the exit status of a run that cannot be exported or a history that cannot be read
EXIT_ERROR = 1


def cmd_export(args: argparse.Namespace) -> int:
    """``hsoc runs export RUN_ID FILE``: a run of the history as MCAP (docs/RUNS.md)."""
    from hsoc.client.history import HistoryError
    from hsoc.client.mcap_export import ExportError, export_run

    try:
        size = export_run(args.run_id, args.file, data_dir_arg(args))
    except (ExportError, HistoryError, ValueError) as e:
        print(f"hsoc: {e}", file=sys.stderr)
        return EXIT_ERROR
    print(f"hsoc: run {args.run_id} written to {args.file} ({size} bytes, MCAP)")
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    """``hsoc runs list``: the recorded runs, newest first, one a line (or one JSON object)."""
    from hsoc.client.history import DB_NAME, History, HistoryError, default_data_dir
    from hsoc.protocol.runs import RunQuery, summary_dict

    q = RunQuery(robot=args.robot, status=args.status, limit=args.limit or 1_000_000_000)
    given = data_dir_arg(args)
    where = Path(given) if given else default_data_dir()
    if not (where / DB_NAME).is_file():  # listing never makes a history
        print(f"hsoc: no run history in {where}", file=sys.stderr)
        return EXIT_ERROR
    try:
        history = History(where)
        try:
            page = history.list_runs(q)
        finally:
            history.close()
    except HistoryError as e:
        print(f"hsoc: {e}", file=sys.stderr)
        return EXIT_ERROR
    try:
        if args.json:
            out = {"runs": [summary_dict(s) for s in page.runs], "total": page.total}
            print(json.dumps(out), flush=True)
            return 0
        for s in page.runs:
            print(run_line(s))
        sys.stdout.flush()
    except BrokenPipeError:  # `hsoc runs list | head`: the reader has had all it wants
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no error at exit
        return 128 + signal.SIGPIPE
    if page.total > len(page.runs):
        print(
            f"hsoc: the newest {len(page.runs)} of {page.total} runs; --limit 0 lists all",
            file=sys.stderr,
        )
    return 0


def run_line(s: Any) -> str:
    """One run as ``hsoc runs list`` prints it: id, start, robot, controller, world, status,
    steps, captures (of the targets) and collisions."""
    started = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(s.started))
    caps = f"{s.captures}/{s.targets_total}" if s.targets_total else str(s.captures)
    return (
        f"{s.run_id}  {started}  {s.robot}  {s.controller}  {s.world or '-'}  {s.status}  "
        f"{s.steps} steps  {caps} captures  {s.collisions} collisions"
    )


def add_parser(sub: Any) -> None:
    from hsoc.protocol.runs import RUN_STATUSES

    p = sub.add_parser("runs", help="the run history: list the recorded runs, export one as MCAP")
    rs = p.add_subparsers(dest="runs", required=True)
    ls = rs.add_parser("list", help="the recorded runs, newest first, one a line")
    ls.add_argument("--robot", default=None, help="only this robot's runs (default: all)")
    ls.add_argument(
        "--status",
        default=None,
        choices=RUN_STATUSES,
        help="only the runs with this status (default: all)",
    )
    ls.add_argument(
        "--limit", type=int, default=50, help="the newest N runs; 0 = all (default %(default)s)"
    )
    ls.add_argument("--json", action="store_true", help="print one JSON object: runs, total")
    add_data_dir_arg(ls)
    ls.set_defaults(func=cmd_list)
    ex = rs.add_parser("export", help="write a recorded run as an MCAP file (Foxglove, Lichtblick)")
    ex.add_argument("run_id", metavar="RUN_ID", help="the run's id (hsoc runs list)")
    ex.add_argument("file", metavar="FILE", help="the MCAP file to write (whole or not at all)")
    add_data_dir_arg(ex)
    ex.set_defaults(func=cmd_export)
