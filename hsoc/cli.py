"""The ``hsoc`` command: servers, clients, the runs daemon and history, the embedded default,
benchmarks.

::

    hsoc up                                   # simulator + controller client on loopback
    hsoc server sim --robot r1 --world table1 --ranger laser --model ideal --clock realtime
    hsoc client --robot r1 --controller oa --steps 5000 --json
    hsoc daemon --name ctl --robots r1,r2     # the runs daemon: runs asked for over zenoh
    hsoc runs list                            # the recorded runs (`runs export ID FILE`: MCAP)
    hsoc bench perf --json
    hsoc bench abuse                          # fuzz and flood beside a quiet baseline
    hsoc bench paper --out results/           # the paper's Tables I-IV, ours beside theirs
"""

from __future__ import annotations

import argparse
import faulthandler
import os
import signal
import sys
from collections.abc import Sequence

from hsoc.affinity import pin
from hsoc.commands import bench, client, controllers, daemon, router, runs, server, up, web
from hsoc.commands.common import LASER_TYPES, Parser, log_level_everywhere, setup_logging

__all__ = ["LASER_TYPES", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="hsoc", description=__doc__.split("\n\n")[0].replace("``", "`"))
    p.add_argument("--version", action="version", version=f"hsoc {_version()}")
    sub = p.add_subparsers(dest="command", required=True)
    up.add_parser(sub)
    web.add_parser(sub)
    server.add_parser(sub)
    client.add_parser(sub)
    daemon.add_parser(sub)
    runs.add_parser(sub)
    router.add_parser(sub)
    controllers.add_parser(sub)
    from hsoc.acl import add_parser as add_acl_parser

    add_acl_parser(sub)

    from hsoc.worlds import add_worlds_parser

    add_worlds_parser(sub)

    bench.add_parser(sub)
    log_level_everywhere(p)
    return p


#: Options whose value is a comma-separated coordinate list that may start with a minus sign.
_COORDINATE_OPTIONS = ("--start", "--goal")


def _glue_coordinates(argv: Sequence[str]) -> list[str]:
    """``--start -2,3,90`` as ``--start=-2,3,90``: argparse takes "-2,3,90" for an option."""
    out: list[str] = []
    it = iter(argv)
    for a in it:
        if a in _COORDINATE_OPTIONS:
            nxt = next(it, None)
            if nxt is not None and nxt[:1] == "-" and (nxt[1:2].isdigit() or nxt[1:2] == "."):
                out.append(f"{a}={nxt}")
                continue
            out.append(a)
            if nxt is not None:
                out.append(nxt)
            continue
        out.append(a)
    return out


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("hsoc")
    except PackageNotFoundError:  # a checkout that was never installed
        return "unknown (not installed)"


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:2] == ["bench", "experiments"]:  # its own command line, --help included
        from hsoc.bench.experiments import main as main_experiments

        return main_experiments(argv[2:])
    parser = build_parser()
    if not argv:  # bare `hsoc`: what it can do, not an error
        parser.print_help()
        return 0
    args = parser.parse_args(_glue_coordinates(argv))
    setup_logging(args.log_level)
    # `kill -USR1 PID` prints every thread's Python stack to stderr, even while the main thread
    # is blocked inside zenoh: how a daemon that will not stop tells where it is stuck.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    if os.environ.get("RUST_LOG"):  # zenoh's own log (on stdout), as zenoh reads RUST_LOG
        if getattr(args, "json", False):
            print("hsoc: RUST_LOG ignored with --json (zenoh logs to stdout)", file=sys.stderr)
        else:
            import zenoh

            if not sys.stdout.isatty():
                os.environ.setdefault("NO_COLOR", "1")  # no terminal colour codes in a log
            zenoh.try_init_log_from_env()
    if getattr(args, "cpus", None):
        pin(args.cpus)  # before any session opens: zenoh's threads inherit it
    # a signal guard installed by the command stays until the process ends: a signal during
    # the interpreter's exit is handled (and a hang there reported) like one before it
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
