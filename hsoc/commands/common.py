"""What every ``hsoc`` subcommand shares: defaults, exit codes, the log level, signals, the
did-you-mean of a misspelt choice; the options of those that run a controller or keep runs."""

from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
from dataclasses import dataclass
from typing import Any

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


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose misspelt subcommand or choice gets a did-you-mean, as a misspelt
    controller or world does (``unknown command 'deamon' (did you mean 'daemon'?); known: ...``);
    its subparsers are of this class too."""

    def _check_value(self, action: argparse.Action, value: Any) -> None:
        choices = action.choices
        if (
            choices is not None
            and value not in choices
            and all(isinstance(c, str) for c in choices)
        ):
            from hsoc.protocol.names import unknown

            what = "command" if isinstance(action, argparse._SubParsersAction) else "value"
            raise argparse.ArgumentError(action, unknown(what, str(value), choices))
        super()._check_value(action, value)


def add_data_dir_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--data-dir",
        default=None,
        metavar="DIR",
        help="run history and learned states (default $HSOC_DATA or ~/.local/share/hsoc)",
    )


def add_worlds_dir_arg(p: argparse.ArgumentParser, hidden: bool = False) -> None:
    p.add_argument(
        "--worlds-dir",
        default=None,
        metavar="DIR",
        help=argparse.SUPPRESS
        if hidden
        else "runs may name a world file in DIR by its file name (world_0.world.gz; maps with "
        "their <stem>.task.toml), besides the shipped worlds (default: none)",
    )


def add_controller_args(p: argparse.ArgumentParser) -> None:
    """``--controller``, ``--planner`` and ``--map``: what a run acts with (``hsoc client``,
    ``hsoc up``); :func:`run_choice` reads them."""
    from hsoc.controller import registry

    def controller_name(text: str) -> str:
        try:
            _, options = registry.parse(text)
            wire_options(options)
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
        "(default %(default)s)",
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
        "the simulator loads, or a shipped world's name), in the frame of the robot's poses "
        "(default: none, an empty grid)",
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


@dataclass(frozen=True, slots=True)
class RunChoice:
    """What ``--controller``, ``--planner`` and ``--map`` chose: the controller, the planner
    (``none`` or a name) and the known map's segments (or None)."""

    controller: str
    planner: str
    known_map: Any = None


def run_choice(args: argparse.Namespace) -> RunChoice | None:
    """The :class:`RunChoice` of ``args``, or None after saying on stderr what is wrong (the
    command then exits 2)."""
    try:
        controller, planner = controller_and_planner(args)
        return RunChoice(controller, planner, map_arg(args, planner))
    except ValueError as e:
        print(f"hsoc: {e}", file=sys.stderr)
        return None


def wire_options(options: dict[str, Any]) -> dict[str, Any]:
    """``options`` as a run request carries them, checked as the daemon checks a request's
    (protocol.runs: their number, names, depth, size); ValueError saying what is wrong."""
    from hsoc.protocol.run_fields import options_problem

    why = options_problem(options)
    if why is not None:
        raise ValueError(f"the options{why}")
    return options


def run_request(
    args: argparse.Namespace, choice: RunChoice, operator: str, initial_state: str | None = None
) -> Any:
    """The RunRequest of a run started from the command line (``hsoc client``, ``hsoc up``).
    A run from a learned state (``initial_state``) keeps that state's settings: of the options
    it takes only the planner's."""
    from hsoc.controller import registry
    from hsoc.protocol.runs import RunRequest

    options = registry.parse(args.controller)[1]
    if initial_state is not None:
        options = {k: v for k, v in options.items() if k.startswith("planner.")}

    return RunRequest(
        robot=args.robot,
        controller=choice.controller,
        planner=choice.planner,
        seed=None if args.no_reset else args.seed,
        steps=args.steps,
        learning=not getattr(args, "freeze", False),
        until_done=not args.keep_going,
        operator=operator,
        initial_state=initial_state,
        options=options,
    )
