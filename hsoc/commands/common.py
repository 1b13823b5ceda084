"""What every ``hsoc`` subcommand shares: defaults, exit codes, the log level, signals."""

from __future__ import annotations

import argparse
import logging
import os
import sys
import threading

from hsoc import shutdown
from hsoc.protocol.zconf import ZenohOptions

DEFAULT_ROBOT = "r1"
DEFAULT_WORLD = "table1"
#: ``hsoc client``'s exit status when the run went as asked but its record could not be
#: written to the history (a full or read-only disk): 2 = could not start, 3 = the run failed.
EXIT_NOT_RECORDED = 4


#: the SICK models every --laser-type takes
LASER_TYPES = ("lms200", "pls")
LOG_LEVELS = ("debug", "info", "warning", "error")
LOG_ENV = "HSOC_LOG"


def _log_level(text: str) -> str:
    level = text.strip().lower()
    if level not in LOG_LEVELS:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a log level: choose from {', '.join(LOG_LEVELS)}"
        )
    return level


def _default_log_level() -> str:
    env = os.environ.get(LOG_ENV)
    if env is None:
        return "warning"
    try:
        return _log_level(env)
    except argparse.ArgumentTypeError as e:
        raise SystemExit(f"hsoc: {LOG_ENV}: {e}") from None


def log_level_everywhere(parser: argparse.ArgumentParser, top: bool = True) -> None:
    """``--log-level`` before or after any subcommand (a subcommand's copy sets the value only
    when given, so it never overrides one given before it)."""
    parser.add_argument(
        "--log-level",
        type=_log_level,
        default=_default_log_level() if top else argparse.SUPPRESS,
        metavar="|".join(LOG_LEVELS),
        help=f"log level (default warning, or ${LOG_ENV})",
    )
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                log_level_everywhere(child, top=False)


def setup_logging(level: str) -> None:
    logging.basicConfig(
        level=getattr(logging, level.upper()),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )


def stop_on_signals(stop: threading.Event) -> None:
    """SIGTERM/SIGINT set ``stop`` so sessions close in ``finally`` (never a hang at exit); a
    shutdown still running 5 s on is reported with every thread's stack, and a signal then
    exits at once (hsoc/shutdown.py)."""
    shutdown.stop_on_signals(stop)


def zenoh_user(args: argparse.Namespace) -> str | None:
    """The zenoh user this process authenticates as (a router ACL binds client names to it:
    docs/SECURITY.md, *Roles*), or None."""
    return ZenohOptions.from_args(args, "client").username()


def data_dir_arg(args: argparse.Namespace) -> str | None:
    return getattr(args, "data_dir", None)
