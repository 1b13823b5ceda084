"""``hsoc router``: a zenoh router in this process."""

from __future__ import annotations

import argparse
import threading
from typing import Any

from hsoc.affinity import add_cpus_arg
from hsoc.commands.common import stop_on_signals
from hsoc.protocol.zconf import ZenohOptions


def cmd_router(args: argparse.Namespace) -> int:
    from hsoc.router import run_router

    stop = threading.Event()
    stop_on_signals(stop)
    run_router(ZenohOptions.from_args(args, "router"), stop)
    return 0


def add_parser(sub: Any) -> None:
    rt = sub.add_parser("router", help="a zenoh router (with optional auth, TLS and ACL)")
    from hsoc.router import add_router_args

    add_router_args(rt)
    add_cpus_arg(rt)
    rt.set_defaults(func=cmd_router)
