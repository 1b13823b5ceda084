"""The ``hsoc`` command: servers, clients, the embedded default, benchmarks.

::

    hsoc up                                   # simulator + controller client on loopback
    hsoc server sim --robot r1 --world table1 --ranger laser --model ideal --clock realtime
    hsoc client --robot r1 --controller oa --steps 5000 --json
    hsoc bench perf --json
    hsoc bench abuse                          # fuzz and flood beside a quiet baseline
    hsoc bench paper --out results/           # the paper's Tables I-IV, ours beside theirs
"""

from __future__ import annotations

import argparse
import contextlib
import faulthandler
import json
import logging
import os
import signal
import sys
import threading
import time
import uuid
from collections.abc import Sequence
from types import FrameType
from typing import Any

from hsoc import shutdown
from hsoc.affinity import add_cpus_arg, pin
from hsoc.protocol.zconf import DEFAULT_ENDPOINT, ZenohOptions, add_zenoh_args, open_session
from hsoc.worlds import comma_numbers

log = logging.getLogger("hsoc")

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


def _log_level_everywhere(parser: argparse.ArgumentParser, top: bool = True) -> None:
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
                _log_level_everywhere(child, top=False)


def _setup_logging(level: str) -> None:
    logging.basicConfig(
        level=getattr(logging, level.upper()),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )


def _stop_on_signals(stop: threading.Event) -> None:
    """SIGTERM/SIGINT set ``stop`` so sessions close in ``finally`` (never a hang at exit); a
    shutdown still running 5 s on is reported with every thread's stack, and a signal then
    exits at once (hsoc/shutdown.py)."""
    shutdown.stop_on_signals(stop)


# ---------------------------------------------------------------- server sim


def _add_sim_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default r1)")
    p.add_argument(
        "--world",
        default=DEFAULT_WORLD,
        help="shipped world name, or a world file: TOML, Gazebo .world/.sdf[.gz], map_server "
        ".yaml, ARIA .map (maps take a start and goal from <stem>.task.toml, --task or below)",
    )
    p.add_argument(
        "--start",
        type=comma_numbers(3),
        metavar="X,Y,DEG",
        default=None,
        help="the robot's start in the map's frame (m, m, heading in degrees)",
    )
    p.add_argument(
        "--goal", type=comma_numbers(2), metavar="X,Y", default=None, help="the goal, map frame (m)"
    )
    p.add_argument(
        "--task", default=None, metavar="FILE", help="a task sidecar (start, goal, ...) to use"
    )
    p.add_argument(
        "--ranger",
        choices=["laser", "sonar", "ideal"],
        default="laser",
        help="range sensor: the SICK laser, the Pioneer's sonar ring, or ideal beams "
        "(default laser)",
    )
    p.add_argument(
        "--model",
        choices=["ideal", "realistic"],
        default="ideal",
        help="ideal (exact readings) or realistic (laser noise; sonar cones, misses and "
        "dropouts; odometry drift) (default ideal)",
    )
    p.add_argument(
        "--clock",
        choices=["realtime", "lockstep"],
        default="realtime",
        help="realtime cycles, or one cycle per client SIM_STEP (deterministic; default realtime)",
    )
    p.add_argument("--speedup", type=float, default=1.0, help="realtime speed-up factor")
    p.add_argument("--seed", type=int, default=0, help="the simulator's first seed (default 0)")
    p.add_argument("--cycle", type=float, default=0.1, help="seconds per SIP cycle")
    p.add_argument(
        "--watchdog", type=float, default=2.0, help="seconds; 0 disables (lockstep has none)"
    )
    p.add_argument(
        "--control-lease",
        type=float,
        default=120.0,
        metavar="S",
        help="a realtime holder silent this long loses control (default 120; 0: never)",
    )
    p.add_argument("--step-budget", type=int, default=None, help="steps before DONE")
    tcp = p.add_argument_group("MobileSim-compatible TCP endpoint (docs/MOBILESIM.md)")
    tcp.add_argument(
        "--pioneer-tcp",
        type=int,
        metavar="PORT",
        default=None,
        help="also serve the robot as a Pioneer on this TCP port, as MobileSim (8101)",
    )
    tcp.add_argument(
        "--laser-tcp",
        type=int,
        metavar="PORT",
        default=None,
        help="also serve its laser as a SICK LMS/PLS on this TCP port (ARIA: 8102; "
        "needs --ranger laser)",
    )
    tcp.add_argument(
        "--pioneer-type",
        default="p3dx",
        help="SYNC2 subclass and unit table of the TCP Pioneer: p3dx, p2dx, pion1m, ...",
    )
    tcp.add_argument(
        "--pioneer-name",
        default="hsoc",
        help="SYNC2 robot name (ARIA treats a robot named MobileSim as a simulator)",
    )
    tcp.add_argument(
        "--laser-type",
        choices=LASER_TYPES,
        default="lms200",
        help="the SICK the laser port speaks: lms200 (8N1, mm) or pls (8E1, cm) (default lms200)",
    )
    tcp.add_argument("--tcp-host", default="127.0.0.1", help="address the TCP ports listen on")


class _ServerWithEndpoint:
    """A robot server and its MobileSim endpoint, started and stopped together."""

    def __init__(self, server: object, endpoint: object) -> None:
        self.server = server
        self.endpoint = endpoint

    def run(self, stop: threading.Event) -> None:
        self.endpoint.start()  # type: ignore[attr-defined]
        try:
            self.server.run(stop)  # type: ignore[attr-defined]
        finally:
            self.endpoint.stop()  # type: ignore[attr-defined]


def _make_endpoint(args: argparse.Namespace, server: object, sim: object) -> object:
    """The MobileSim endpoint of ``--pioneer-tcp``/``--laser-tcp``, wired to ``server``."""
    from hsoc.server.emu import MobileSimEndpoint

    laser_port = getattr(args, "laser_tcp", None)
    if laser_port is not None and args.ranger != "laser":
        raise SystemExit(
            f"hsoc: --laser-tcp needs --ranger laser: the SICK emulator serves the simulator's "
            f"laser, and this robot has --ranger {args.ranger}"
        )
    try:
        ep = MobileSimEndpoint.for_server(
            server,
            sim,  # type: ignore[arg-type]
            pioneer_port=args.pioneer_tcp,
            laser_port=laser_port,
            host=args.tcp_host,
            subclass=args.pioneer_type,
            name=args.pioneer_name,
            laser_type=args.laser_type,
            watchdog=args.watchdog,
        )
    except OSError as e:
        raise SystemExit(f"hsoc: cannot listen on the TCP endpoint: {e}") from None
    except Exception as e:  # a bad --pioneer-type (identity too long)
        raise SystemExit(f"hsoc: {e}") from None
    print(f"hsoc: MobileSim endpoint: {ep.describe()}", flush=True)
    return ep


def _add_multi_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("many robots in one process (server/multi.py)")
    g.add_argument(
        "--robots",
        type=int,
        default=1,
        metavar="N",
        help="serve N robots, ids PREFIX1..PREFIXN (default 1: the one robot of --robot)",
    )
    g.add_argument("--robot-prefix", default="r", help="id prefix with --robots (default r)")
    g.add_argument(
        "--shared-world",
        action="store_true",
        help="with --robots: one world where the robots see and block each other (default: "
        "each robot in its own copy of the world)",
    )


def _server_worlds_dir(args: argparse.Namespace) -> Any:
    """The ``--worlds-dir`` a simulator server may load world files from, or None."""
    from hsoc.server.sim.worlds_dir import WorldsDir

    path = getattr(args, "worlds_dir", None)
    if path is None:
        return None
    try:
        return WorldsDir(path)
    except ValueError as e:
        raise SystemExit(f"hsoc: {e}") from None


def _make_multi_server(
    args: argparse.Namespace, session: object, world: object, worlds_dir: Any = None
) -> object:
    from hsoc.server.multi import MultiSimServer, make_sims
    from hsoc.server.sim import WorldError

    if args.pioneer_tcp is not None or args.laser_tcp is not None:
        raise SystemExit("hsoc: --pioneer-tcp/--laser-tcp serve one robot; not with --robots")
    try:
        sims = make_sims(
            world,  # type: ignore[arg-type]
            args.robots,
            shared=args.shared_world,
            prefix=args.robot_prefix,
            seed=args.seed,
            ranger=args.ranger,
            model=args.model,
            cycle=args.cycle,
            step_budget=args.step_budget,
        )
    except (WorldError, ValueError) as e:
        raise SystemExit(f"hsoc: {e}") from None
    return MultiSimServer(
        session,  # type: ignore[arg-type]
        sims,
        clock=args.clock,
        speedup=args.speedup,
        watchdog=args.watchdog,
        shared=args.shared_world,
        worlds_dir=worlds_dir,
        lease=getattr(args, "control_lease", 120.0),
    )


def _make_sim_server(args: argparse.Namespace, session: object) -> object:
    from hsoc.server.core import RobotServer
    from hsoc.server.sim import Simulator, WorldError, load_world
    from hsoc.server.simbackend import SimBackend

    try:
        world = load_world(
            args.world,
            start=getattr(args, "start", None),
            goal=getattr(args, "goal", None),
            task=getattr(args, "task", None),
        )
    except WorldError as e:
        raise SystemExit(f"hsoc: {e}") from None
    worlds_dir = _server_worlds_dir(args)
    if getattr(args, "robots", 1) != 1 or getattr(args, "shared_world", False):
        return _make_multi_server(args, session, world, worlds_dir)
    sim = Simulator(
        world,
        ranger=args.ranger,
        model=args.model,
        seed=args.seed,
        cycle=args.cycle,
        step_budget=args.step_budget,
    )
    server = RobotServer(
        session,  # type: ignore[arg-type]
        args.robot,
        SimBackend(sim, worlds_dir),
        clock=args.clock,
        speedup=args.speedup,
        watchdog=args.watchdog,
        lease=getattr(args, "control_lease", 120.0),
    )
    if getattr(args, "pioneer_tcp", None) is None and getattr(args, "laser_tcp", None) is None:
        return server
    return _ServerWithEndpoint(server, _make_endpoint(args, server, sim))


def cmd_server_sim(args: argparse.Namespace) -> int:
    stop = threading.Event()
    _stop_on_signals(stop)
    session = open_session(ZenohOptions.from_args(args, "server"))
    try:
        server = _make_sim_server(args, session)
        ids = getattr(server, "ids", None)
        who = f"robot {args.robot}" if ids is None else f"{len(ids)} robots {ids[0]}..{ids[-1]}"
        print(
            f"hsoc: {who} ({args.world}, {args.ranger}, {args.model}, {args.clock}) serving",
            flush=True,
        )
        server.run(stop)  # type: ignore[attr-defined]
    finally:
        session.close()
    return 0


# ---------------------------------------------------------------- server pioneer


def cmd_server_pioneer(args: argparse.Namespace) -> int:
    from hsoc.server.core import RobotServer
    from hsoc.server.pioneer import PioneerBackend

    stop = threading.Event()
    _stop_on_signals(stop)
    session = open_session(ZenohOptions.from_args(args, "server"))
    backend = None
    try:
        backend = PioneerBackend(
            args.port,
            baud=args.baud,
            laser_url=args.laser,
            laser_type=args.laser_type,
            laser_baud=args.laser_baud,
        )
        server = RobotServer(
            session, args.robot, backend, watchdog=args.watchdog, lease=args.control_lease
        )
        laser = f", laser {args.laser_type} on {args.laser}" if args.laser else ""
        print(f"hsoc: robot {args.robot}: Pioneer on {args.port}{laser}; serving", flush=True)
        server.run(stop)
    finally:
        if backend is not None:
            backend.close()
        session.close()
    return 0


# ---------------------------------------------------------------- client


def _add_client_args(p: argparse.ArgumentParser, standalone: bool = True) -> None:
    """Client options; ``standalone`` False when the simulator's options (robot, seed) are there."""
    from hsoc.controller import registry

    if standalone:
        p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default r1)")
        p.add_argument("--seed", type=int, default=0, help="reset a simulator with this seed")

    def controller_name(text: str) -> str:
        try:
            registry.split(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
        return text

    p.add_argument(
        "--controller",
        type=controller_name,
        default="blend",
        metavar="NAME",
        help=f"one of {', '.join(registry.names())}; NAME+gradient is short for NAME "
        "--planner gradient (default blend)",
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


def _controller_and_planner(args: argparse.Namespace) -> tuple[str, str]:
    """``--controller`` and ``--planner`` as a run request takes them: ``cm+gradient`` is
    ``cm`` with the gradient planner; ValueError when the two say different things."""
    from hsoc.controller import registry

    base, suffix = registry.split(args.controller)
    planner = getattr(args, "planner", None)
    if suffix is not None and planner is not None and planner != suffix:
        raise ValueError(f"--controller {args.controller} and --planner {planner} disagree")
    return base, planner or suffix or "none"


def _known_map(args: argparse.Namespace, planner: str) -> Any:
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


def _zenoh_user(args: argparse.Namespace) -> str | None:
    """The zenoh user this process authenticates as (a router ACL binds client names to it:
    docs/SECURITY.md, *Roles*), or None."""
    return ZenohOptions.from_args(args, "client").username()


def _data_dir_arg(args: argparse.Namespace) -> str | None:
    return getattr(args, "data_dir", None)


def _run_client(args: argparse.Namespace, session: object, stop: threading.Event) -> int:
    """One run (``hsoc client``, and each of ``hsoc up``'s), recorded in the history of
    ``--data-dir`` and published as telemetry, through the daemon's own code path."""
    from pathlib import Path

    from hsoc.client.history import History, HistoryError
    from hsoc.client.robot import RobotClient
    from hsoc.client.service import RunFailed, Runner, declare_run_publishers
    from hsoc.controller import registry
    from hsoc.protocol.runs import RunRequest

    try:
        controller, planner = _controller_and_planner(args)
        known_map = _known_map(args, planner)
    except ValueError as e:
        print(f"hsoc: {e}", file=sys.stderr)
        return 2
    state = getattr(args, "state", None)
    if state is not None and not registry.learns(controller):
        print(f"hsoc: --state: controller {controller!r} has no learned state", file=sys.stderr)
        return 2
    try:
        history = History(_data_dir_arg(args))
    except HistoryError as e:
        print(f"hsoc: {e}", file=sys.stderr)
        return 2
    user = _zenoh_user(args)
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
        )
        progress = _Progress(enabled=not args.json)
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
            )
            print(json.dumps(out), flush=True)
        if runner.record_error is not None:
            return EXIT_NOT_RECORDED
        return 128 + signum if signum is not None else 0
    finally:
        robot.close()
        pubs.undeclare()
        history.close()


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


class _Progress:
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
    _stop_on_signals(stop)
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
        size = export_run(run_id, path, _data_dir_arg(args))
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
    name = args.name or _zenoh_user(args) or "hsoc-client"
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
                session, name, _data_dir_arg(args), robots=robots, worlds_dir=args.worlds_dir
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


# ---------------------------------------------------------------- up


def cmd_up(args: argparse.Namespace) -> int:
    """The embedded default, in one process and one zenoh session: a simulator, the runs daemon
    and the dashboard; prints the dashboard URL with a one-time operator token and runs the
    default controller (the next run, seed + 1, when one finishes) so the robot moves."""
    import secrets

    from hsoc.client.history import HistoryError
    from hsoc.client.service import RunFailed, RunService
    from hsoc.controller import registry
    from hsoc.protocol.runs import RunRequest, acting_name

    try:
        controller, planner = _controller_and_planner(args)
        known_map = _known_map(args, planner)
    except ValueError as e:
        print(f"hsoc: {e}", file=sys.stderr)
        return 2
    if getattr(args, "state", None) is not None:
        print(
            "hsoc up: --state is for `hsoc client`; here every run's learned state is kept in "
            "the history (start a run from an earlier one's in the dashboard)",
            file=sys.stderr,
        )
        return 2
    stop = threading.Event()
    _stop_on_signals(stop)
    session = open_session(ZenohOptions.from_args(args, "server"))
    server_stop = threading.Event()
    svc = None
    web = None
    try:
        server = _make_sim_server(args, session)
        t = threading.Thread(target=server.run, args=(server_stop,), name="robot-server")  # type: ignore[attr-defined]
        t.start()
        try:
            try:
                svc = RunService(
                    session,
                    args.name or "up",
                    _data_dir_arg(args),
                    robots=[args.robot],
                    worlds_dir=args.worlds_dir,
                    known_map=known_map,
                )
            except (HistoryError, ValueError) as e:
                print(f"hsoc: {e}", file=sys.stderr)
                return 2
            svc.start()
            where = ", ".join(args.listen or [DEFAULT_ENDPOINT])
            print(
                f"hsoc up: robot {args.robot} in world {args.world} ({args.ranger}, "
                f"{args.model}), controller {acting_name(controller, planner)}; zenoh on {where}",
                flush=True,
            )
            if not args.no_web:
                login = secrets.token_urlsafe(24)
                web = _start_web(args, session, login_token=login)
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
            rc = 0
            first = True
            learned: str | None = None  # the last finished CM run: the next one goes on from it
            while not stop.is_set():
                req = RunRequest(
                    robot=args.robot,
                    controller=controller,
                    planner=planner,
                    seed=None if args.no_reset else args.seed,
                    steps=args.steps,
                    learning=not args.freeze,
                    operator="hsoc up",
                    until_done=not args.keep_going,
                    initial_state=learned,
                )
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
                        print(
                            f"hsoc up: run {status}; start the next one from the dashboard",
                            flush=True,
                        )
                        while not stop.wait(0.5):
                            pass
                        rc = 0
                    break
                if args.once:
                    break
                args.seed += 1
                if registry.learns(controller):
                    learned = run_id
                print(
                    f"hsoc up: next run, seed {args.seed}"
                    + (f", from the state learned in run {learned}" if learned else ""),
                    flush=True,
                )
            return rc
        finally:
            if web is not None:
                web.stop()
            if svc is not None:
                svc.close()
            server_stop.set()
            t.join(timeout=5)
    finally:
        session.close()


def _follow_run(svc: Any, run_id: str, stop: threading.Event, as_json: bool = False) -> str:
    """Print a run's progress once a second until it ends (or ``stop``: then stop it); with
    ``as_json`` only its summary at the end, as one JSON line."""
    from hsoc.protocol.runs import RunStop, summary_dict

    progress = _Progress(enabled=not as_json)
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


# ---------------------------------------------------------------- web


def _add_web_args(p: argparse.ArgumentParser, prefix: str = "") -> None:
    g = p.add_argument_group("dashboard (docs/WEB.md)")
    g.add_argument(f"--{prefix}host", default="127.0.0.1", help="address to serve on")
    g.add_argument(
        f"--{prefix}port", type=int, default=8080, help="HTTP port (default 8080; busy: the next)"
    )
    g.add_argument(
        "--token",
        action="append",
        default=[],
        metavar="[NAME:]TOKEN",
        help="an operator token (repeatable; also $HSOC_WEB_TOKENS, comma-separated); it shows "
        "in `ps`: prefer --token-file",
    )
    g.add_argument(
        "--token-file",
        action="append",
        default=[],
        metavar="FILE",
        help="operator tokens, one [NAME:]TOKEN a line ('#' comments), kept out of `ps`",
    )
    g.add_argument(
        "--allowed-host",
        action="append",
        default=[],
        metavar="NAME",
        help="a host name the dashboard answers to besides IP addresses and localhost "
        "(repeatable; others get 421: DNS rebinding)",
    )
    g.add_argument(
        "--max-viewers",
        type=int,
        default=256,
        help="live WebSocket viewers at once (default 256; more are told 'too many viewers')",
    )
    g.add_argument(
        "--header-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds a connection has to send a complete request, head and body (default 10; "
        "a slower one is closed: slowloris)",
    )
    g.add_argument(
        "--max-connections",
        type=int,
        default=1000,
        metavar="N",
        help="HTTP and WebSocket connections open at once (default 1000; more are answered 503 "
        "and closed); keep it above --max-viewers",
    )
    g.add_argument(
        "--stream-hz", type=float, default=10.0, help="highest frame rate per viewer (default 10)"
    )
    g.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="another origin allowed to act and open WebSockets (e.g. https://robots.example)",
    )


class _Web:
    """The dashboard served by uvicorn on a thread of this process (``hsoc up``)."""

    def __init__(self, server: Any, thread: threading.Thread, url: str) -> None:
        self.server = server
        self.thread = thread
        self.url = url

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)


def _bind(host: str, port: int, tries: int = 10) -> Any:
    """A listening socket on ``port`` or, if it is taken, one of the next ``tries`` ports."""
    import socket

    last: OSError | None = None
    for p in range(port, port + tries) if port else [0]:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, p))
        except OSError as e:
            sock.close()
            last = e
            continue
        sock.listen(128)
        sock.set_inheritable(True)
        return sock
    raise SystemExit(
        f"hsoc: cannot serve the dashboard on {host}:{port}..{port + tries - 1}: {last}"
    )


def _web_settings(args: argparse.Namespace, session: Any, login_token: str | None) -> Any:
    from hsoc.web.settings import Settings, SettingsError, read_token_file

    try:
        tokens = [*args.token]
        for f in args.token_file:
            tokens += read_token_file(f)
        return Settings.from_env(
            zenoh=ZenohOptions.from_args(args, "client"),
            tokens=tokens,
            login_token=login_token,
            stream_hz=args.stream_hz,
            allowed_origins=tuple(args.allow_origin),
            allowed_hosts=tuple(args.allowed_host),
            max_viewers=args.max_viewers,
            session=session,
        )
    except SettingsError as e:
        raise SystemExit(f"hsoc: {e}") from None


def _uvicorn(app: Any, args: argparse.Namespace) -> Any:
    """The dashboard's uvicorn server, with the connection limits of ``args`` (web/conn.py)."""
    from hsoc.web.conn import make_server

    try:
        return make_server(app, args.header_timeout, args.max_connections)
    except ValueError as e:
        raise SystemExit(f"hsoc: {e}") from None


def _start_web(args: argparse.Namespace, session: Any, login_token: str | None) -> _Web:
    from hsoc.web.app import create_app

    app = create_app(_web_settings(args, session, login_token))
    sock = _bind(args.web_host, args.web_port)
    host, port = sock.getsockname()[:2]
    server = _uvicorn(app, args)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, name="web")
    thread.start()
    deadline = time.monotonic() + 10
    while not server.started and thread.is_alive() and time.monotonic() < deadline:
        time.sleep(0.02)
    if not server.started:
        raise SystemExit("hsoc: the dashboard did not start (see the log above)")
    return _Web(server, thread, f"http://{host}:{port}")


def cmd_web(args: argparse.Namespace) -> int:
    """``hsoc web``: the dashboard alone, a client-role zenoh node (session in the lifespan)."""
    import secrets

    from hsoc.web.app import create_app

    settings = _web_settings(args, None, None)
    login = None
    if not settings.tokens:
        login = settings.login_token = secrets.token_urlsafe(24)
    server = _uvicorn(create_app(settings), args)
    sock = _bind(args.host, args.port)
    host, port = sock.getsockname()[:2]
    url = f"http://{host}:{port}"
    if login is not None:
        print(
            f"hsoc web: dashboard {url}/  operator login (one-time; no --token or "
            f"$HSOC_WEB_TOKENS given): {url}/login?token={login}",
            flush=True,
        )
    else:
        print(f"hsoc web: dashboard {url}/  ({len(settings.tokens)} operator token(s))", flush=True)

    def on_signal(signum: int, frame: FrameType | None) -> None:
        if server.should_exit:  # a second Ctrl-C: do not wait for open connections
            server.force_exit = True
        server.should_exit = True

    # our handlers, not uvicorn's (which re-raise the signal after shutdown: exit status -15)
    server.capture_signals = contextlib.nullcontext
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    server.run(sockets=[sock])  # the lifespan closes the zenoh session on the way out
    return 0


# ---------------------------------------------------------------- router


def cmd_router(args: argparse.Namespace) -> int:
    from hsoc.router import run_router

    stop = threading.Event()
    _stop_on_signals(stop)
    run_router(ZenohOptions.from_args(args, "router"), stop)
    return 0


# ---------------------------------------------------------------- bench


def cmd_bench_web(args: argparse.Namespace) -> int:
    from hsoc.bench_web import main_web

    if args.viewers < 1:
        raise SystemExit("hsoc: --viewers must be at least 1")
    return main_web(args.viewers, 5.0 if args.quick else args.seconds, args.json)


def cmd_bench_soak(args: argparse.Namespace) -> int:
    from hsoc.bench_soak import main_soak

    seconds = args.seconds if args.seconds is not None else args.minutes * 60
    return main_soak(seconds, args.viewers, args.sample, args.json, router=args.router)


def cmd_bench_abuse(args: argparse.Namespace) -> int:
    from hsoc.bench_abuse import main_abuse

    return main_abuse(args.seconds, args.attacks, args.json)


def cmd_bench_perf(args: argparse.Namespace) -> int:
    from hsoc.bench import run_perf

    figures = run_perf(quick=args.quick, out=None if args.json else sys.stdout)
    if args.json:
        print(json.dumps(figures))
    return 0


def cmd_bench_paper(args: argparse.Namespace) -> int:
    from hsoc.bench_paper import main_paper

    return main_paper(
        quick=args.quick,
        as_json=args.json,
        out_dir=args.out,
        workers=args.workers,
        seeds=args.seeds,
        markdown=args.markdown,
        from_file=args.load,
        doc_file=args.doc,
    )


def _configs(text: str) -> list[tuple[str, str]]:
    """``laser:ideal,sonar:realistic`` -> [("laser", "ideal"), ("sonar", "realistic")]."""
    out = []
    for part in text.split(","):
        ranger, _, model = part.strip().partition(":")
        if ranger not in ("laser", "sonar", "ideal") or model not in ("ideal", "realistic"):
            raise argparse.ArgumentTypeError(
                f"{part!r}: write RANGER:MODEL, RANGER laser|sonar|ideal, MODEL ideal|realistic"
            )
        out.append((ranger, model))
    return out


def cmd_bench_navigate(args: argparse.Namespace) -> int:
    from hsoc.bench_navigate import main as main_navigate
    from hsoc.bench_navigate import planned

    chosen = (args.controllers.split(",") if args.controllers else []) + (args.controller or [])
    return main_navigate(
        args.worlds,
        controllers=planned(chosen or None, args.planner),
        configs=args.configs,
        seeds=args.seeds,
        budget=args.budget,
        quick=args.quick,
        as_json=args.json,
        markdown=args.markdown,
        out_dir=args.out,
        workers=args.workers,
        cluster=args.cluster,
        cluster_timeout=args.cluster_timeout,
        barn_dir=args.barn_dir,
        doc_file=args.doc,
        from_file=args.load,
        train=args.train,
    )


def cmd_bench_ablate(args: argparse.Namespace) -> int:
    from hsoc.bench_ablate import main as main_ablate

    def parts(text: str | None) -> list[str] | None:
        if text is None:
            return None
        return [] if text == "none" else [p for p in text.split(",") if p]

    return main_ablate(
        args.worlds,
        factors=parts(args.factors),
        others=parts(args.others),
        configs=args.configs,
        budget=args.budget,
        quick=args.quick,
        as_json=args.json,
        markdown=args.markdown,
        out_dir=args.out,
        workers=args.workers,
        barn_dir=args.barn_dir,
        doc_file=args.doc,
    )


def cmd_bench_scale(args: argparse.Namespace) -> int:
    from hsoc.bench_scale import run_scale

    figures = run_scale(quick=args.quick, out=None if args.json else sys.stdout)
    if args.json:
        print(json.dumps(figures))
    return 0


# ---------------------------------------------------------------- main


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hsoc", description=__doc__.split("\n\n")[0])
    p.add_argument("--version", action="version", version=f"hsoc {_version()}")
    sub = p.add_subparsers(dest="command", required=True)

    up = sub.add_parser("up", help="simulator + controller client on loopback (the default job)")
    _add_sim_args(up)
    _add_client_args(up, standalone=False)
    up.add_argument("--once", action="store_true", help="exit after one run")
    up.add_argument("--no-run", action="store_true", help="start no run (the dashboard will)")
    up.add_argument("--no-web", action="store_true", help="without the dashboard")
    _add_web_args(up, prefix="web-")
    # the main job shows the learning controller at work in the paper's Table III room
    up.set_defaults(func=cmd_up, speedup=1.0, controller="cm", world="table3")
    add_zenoh_args(up)
    add_cpus_arg(up)

    web = sub.add_parser("web", help="the dashboard (FastAPI): robots, live view, runs, teleop")
    _add_web_args(web)
    add_zenoh_args(web)
    add_cpus_arg(web)
    web.set_defaults(func=cmd_web)

    srv = sub.add_parser("server", help="a robot server")
    srv_sub = srv.add_subparsers(dest="backend", required=True)
    sim = srv_sub.add_parser("sim", help="a simulated robot")
    _add_sim_args(sim)
    sim.add_argument(
        "--worlds-dir",
        default=None,
        metavar="DIR",
        help="SIM_LOAD_WORLD may load a world file of DIR besides the shipped worlds, and no "
        "other path (default: the shipped worlds only)",
    )
    _add_multi_args(sim)
    add_zenoh_args(sim)
    add_cpus_arg(sim)
    sim.set_defaults(func=cmd_server_sim)

    pio = srv_sub.add_parser("pioneer", help="a real Pioneer (+ SICK PLS/LMS) over serial")
    pio.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default r1)")
    pio.add_argument(
        "--port", required=True, help="serial device or pyserial URL (socket://host:8101)"
    )
    pio.add_argument("--baud", type=int, default=9600, help="robot baud rate (default 9600)")
    pio.add_argument("--laser", default=None, help="laser serial device or URL")
    pio.add_argument(
        "--laser-type",
        choices=LASER_TYPES,
        default="pls",
        help="the SICK on --laser: pls or lms200 (default pls, the paper's robot's)",
    )
    pio.add_argument(
        "--laser-baud", type=int, default=9600, help="the laser's baud rate (default 9600)"
    )
    pio.add_argument("--watchdog", type=float, default=2.0, help="seconds; 0 disables")
    pio.add_argument(
        "--control-lease",
        type=float,
        default=120.0,
        metavar="S",
        help="a realtime holder silent this long loses control (default 120; 0: never)",
    )
    add_zenoh_args(pio)
    add_cpus_arg(pio)
    pio.set_defaults(func=cmd_server_pioneer)

    cl = sub.add_parser("client", help="the controller client daemon for one robot")
    _add_client_args(cl)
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

    rt = sub.add_parser("router", help="a zenoh router (with optional auth, TLS and ACL)")
    from hsoc.router import add_router_args

    add_router_args(rt)
    add_cpus_arg(rt)
    rt.set_defaults(func=cmd_router)
    from hsoc.acl import add_parser as add_acl_parser

    add_acl_parser(sub)

    from hsoc.worlds import add_worlds_parser

    add_worlds_parser(sub)

    bench = sub.add_parser("bench", help="benchmarks")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    perf = bench_sub.add_parser("perf", help="simulator, controller and zenoh loop figures")
    perf.add_argument("--json", action="store_true", help="one JSON document on stdout")
    perf.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    perf.set_defaults(func=cmd_bench_perf)
    bweb = bench_sub.add_parser("web", help="dashboard load: WebSocket viewers on a 10 Hz robot")
    bweb.add_argument("--viewers", type=int, default=20, help="concurrent viewers (default 20)")
    bweb.add_argument("--seconds", type=float, default=20.0, help="seconds per phase")
    bweb.add_argument("--quick", action="store_true", help="5 s per phase (a smoke run)")
    bweb.add_argument("--json", action="store_true", help="one JSON document on stdout")
    bweb.set_defaults(func=cmd_bench_web)
    soak = bench_sub.add_parser(
        "soak", help="a long real-time run: learning client, dashboard viewers, memory, losses"
    )
    soak.add_argument("--minutes", type=float, default=30.0, help="soak length (default 30)")
    soak.add_argument("--seconds", type=float, default=None, help="soak length in seconds")
    soak.add_argument("--viewers", type=int, default=5, help="WebSocket viewers (default 5)")
    soak.add_argument("--sample", type=float, default=None, metavar="S", help="sample every S s")
    soak.add_argument("--router", action="store_true", help="every process behind an hsoc router")
    soak.add_argument("--json", action="store_true", help="one JSON document on stdout")
    soak.set_defaults(func=cmd_bench_soak)
    abuse = bench_sub.add_parser(
        "abuse", help="fuzz and flood: the loop's lateness and memory under attack, beside quiet"
    )
    abuse.add_argument(
        "--seconds",
        type=float,
        default=30.0,
        help="seconds per phase (default 30: a p99 of 300 cycles, not their maximum)",
    )
    abuse.add_argument(
        "--attacks",
        default=None,
        metavar="NAMES",
        help="the attacks to run, comma-separated, in this order (default all: oversize, "
        "many-senders, fuzz, refused, sim-step)",
    )
    abuse.add_argument("--json", action="store_true", help="one JSON document on stdout")
    abuse.set_defaults(func=cmd_bench_abuse)
    scale = bench_sub.add_parser(
        "scale", help="robots stepped in real time by one process; latency through a router"
    )
    scale.add_argument("--json", action="store_true", help="one JSON document on stdout")
    scale.add_argument("--quick", action="store_true", help="a smoke run")
    scale.set_defaults(func=cmd_bench_scale)
    paper = bench_sub.add_parser(
        "paper", help="the paper's Tables I-IV and the transfer test, ours beside theirs"
    )
    ablate = bench_sub.add_parser(
        "ablate",
        help="what each part of the cm earns: a factorial over its parts on the test worlds",
    )
    for b in (paper, ablate):
        b.add_argument("--json", action="store_true", help="one JSON document on stdout")
        b.add_argument("--quick", action="store_true", help="few seeds and steps (a smoke run)")
        b.add_argument("--out", metavar="DIR", default=None, help="write the result file here")
        b.add_argument("--workers", type=int, default=2, help="worker processes (at most 2)")
    paper.add_argument(
        "--seeds", type=int, default=None, metavar="N", help="seeds 10..10+N-1 (default 10)"
    )
    paper.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    paper.add_argument(
        "--load", metavar="FILE", default=None, help="print/plot a results.json instead of running"
    )
    paper.add_argument(
        "--doc", metavar="FILE", default=None, help="rewrite the paper block of a Markdown file"
    )
    paper.set_defaults(func=cmd_bench_paper)
    nav = bench_sub.add_parser(
        "navigate", help="BARN's protocol on any corpus: success, SPL and score per controller"
    )
    nav.add_argument(
        "--worlds",
        default="barn",
        help="barn (BARN's shipped test worlds), barn-train[:COUNT], barn-all, "
        "generated:FAMILY:COUNT[:FIRST], a folder or a world file (default barn)",
    )
    nav.add_argument("--controllers", default=None, help="comma-separated (default: all)")
    nav.add_argument(
        "--controller",
        action="append",
        default=None,
        metavar="SPEC",
        help="one more controller with parameters, NAME:{JSON}, e.g. 'dwa:{\"horizon\": 2}' "
        "(repeatable; its label is the text as given)",
    )
    nav.add_argument(
        "--planner",
        choices=["none", "gradient"],
        default="none",
        help="gradient: every controller steered along the gradient plan (NAME+gradient); "
        "mix both with NAME+gradient in --controllers (default none)",
    )
    nav.add_argument(
        "--configs", type=_configs, default=None, help="RANGER:MODEL,... (default: all four)"
    )
    nav.add_argument("--seeds", type=int, default=1, help="runs per world and cell (seeds 0..N-1)")
    nav.add_argument("--budget", type=int, default=1000, help="steps per run (BARN: 1000 = 100 s)")
    nav.add_argument("--barn-dir", default=None, help="BARN's worlds (default $HSOC_BARN_DIR)")
    nav.add_argument("--cluster", default=None, metavar="ADDRESS", help="a Dask scheduler")
    nav.add_argument(
        "--cluster-timeout",
        type=float,
        default=None,
        metavar="S",
        help="seconds to wait for the scheduler (default 10)",
    )
    nav.add_argument("--json", action="store_true", help="one JSON document on stdout")
    nav.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    nav.add_argument("--quick", action="store_true", help="3 worlds, 2 configurations")
    nav.add_argument("--out", metavar="DIR", default=None, help="write navigate.json and a PNG")
    nav.add_argument("--workers", type=int, default=2, help="local worker processes (at most 2)")
    nav.add_argument(
        "--doc", metavar="FILE", default=None, help="rewrite this corpus's block of a Markdown file"
    )
    nav.add_argument(
        "--load", metavar="FILE", default=None, help="print (and --doc) a saved navigate.json"
    )
    nav.add_argument(
        "--train",
        metavar="CORPUS",
        default=None,
        help="each learning controller first learns through this corpus (one run per world), "
        "then runs the test worlds from that state beside a fresh one (e.g. barn-train:40)",
    )
    nav.set_defaults(func=cmd_bench_navigate)
    ablate.add_argument(
        "--worlds", default="barn", help="a corpus, as bench navigate's (default barn: test)"
    )
    ablate.add_argument(
        "--factors",
        default=None,
        metavar="PARTS",
        help="comma-separated parts for the full factorial (default gap,limiter,switch,learning)",
    )
    ablate.add_argument(
        "--others",
        default=None,
        metavar="PARTS",
        help="parts left out one at a time (default: every other part; 'none': none)",
    )
    ablate.add_argument(
        "--configs", type=_configs, default=None, help="RANGER:MODEL,... (default the laser, both)"
    )
    ablate.add_argument("--budget", type=int, default=1000, help="steps per run (default 1000)")
    ablate.add_argument("--barn-dir", default=None, help="BARN's worlds (default $HSOC_BARN_DIR)")
    ablate.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    ablate.add_argument(
        "--doc", metavar="FILE", default=None, help="rewrite the ablate block of a Markdown file"
    )
    ablate.set_defaults(func=cmd_bench_ablate)
    _log_level_everywhere(p)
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
    args = build_parser().parse_args(_glue_coordinates(sys.argv[1:] if argv is None else argv))
    _setup_logging(args.log_level)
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
