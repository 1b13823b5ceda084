"""``hsoc server sim`` and ``hsoc server pioneer``: a robot server, simulated or a real Pioneer."""

from __future__ import annotations

import argparse
import threading
from typing import TYPE_CHECKING, Any, Protocol

from hsoc.affinity import add_cpus_arg
from hsoc.commands.common import DEFAULT_ROBOT, DEFAULT_WORLD, LASER_TYPES, stop_on_signals
from hsoc.protocol.zconf import ZenohOptions, add_zenoh_args, open_session
from hsoc.worlds import comma_numbers

if TYPE_CHECKING:
    import zenoh

    from hsoc.server.core import RobotServer
    from hsoc.server.emu import MobileSimEndpoint
    from hsoc.server.sim import Simulator, World


class Serving(Protocol):
    """What ``hsoc server sim`` and ``hsoc up`` run: a robot server (or several) until ``stop``."""

    def run(self, stop: threading.Event) -> None: ...


def add_sim_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default r1)")
    p.add_argument(
        "--world",
        default=DEFAULT_WORLD,
        help="shipped world name, or a world file: TOML, Gazebo .world/.sdf[.gz], map_server "
        ".yaml, ARIA .map (maps take a start and goal from <stem>.task.toml, --task or below; "
        "default %(default)s)",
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
    p.add_argument(
        "--speedup", type=float, default=1.0, help="realtime speed-up factor (default 1)"
    )
    p.add_argument("--seed", type=int, default=0, help="the simulator's first seed (default 0)")
    p.add_argument("--cycle", type=float, default=0.1, help="seconds per SIP cycle (default 0.1)")
    p.add_argument(
        "--watchdog",
        type=float,
        default=2.0,
        help="seconds (default 2); 0 disables (lockstep has none)",
    )
    p.add_argument(
        "--control-lease",
        type=float,
        default=120.0,
        metavar="S",
        help="a realtime holder silent this long loses control (default 120; 0: never)",
    )
    p.add_argument("--step-budget", type=int, default=None, help="steps before DONE")
    _add_tcp_args(p)


def _add_tcp_args(p: argparse.ArgumentParser) -> None:
    """The simulator's MobileSim-compatible endpoint (ARIA's programs connect to it)."""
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
        help="SYNC2 subclass and unit table of the TCP Pioneer: p3dx, p2dx, pion1m, ... "
        "(default p3dx)",
    )
    tcp.add_argument(
        "--pioneer-name",
        default="hsoc",
        help="SYNC2 robot name (ARIA treats a robot named MobileSim as a simulator; default hsoc)",
    )
    tcp.add_argument(
        "--laser-type",
        choices=LASER_TYPES,
        default="lms200",
        help="the SICK the laser port speaks: lms200 (8N1, mm) or pls (8E1, cm) (default lms200)",
    )
    tcp.add_argument(
        "--tcp-host",
        default="127.0.0.1",
        help="address the TCP ports listen on (default %(default)s)",
    )


class _ServerWithEndpoint:
    """A robot server and its MobileSim endpoint, started and stopped together."""

    def __init__(self, server: RobotServer, endpoint: MobileSimEndpoint) -> None:
        self.server = server
        self.endpoint = endpoint

    def run(self, stop: threading.Event) -> None:
        self.endpoint.start()
        try:
            self.server.run(stop)
        finally:
            self.endpoint.stop()


def _make_endpoint(
    args: argparse.Namespace, server: RobotServer, sim: Simulator
) -> MobileSimEndpoint:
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
            sim,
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
    args: argparse.Namespace, session: zenoh.Session, world: World, worlds_dir: Any = None
) -> Serving:
    from hsoc.server.multi import MultiSimServer, make_sims
    from hsoc.server.sim import WorldError

    if args.pioneer_tcp is not None or args.laser_tcp is not None:
        raise SystemExit("hsoc: --pioneer-tcp/--laser-tcp serve one robot; not with --robots")
    try:
        sims = make_sims(
            world,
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
        session,
        sims,
        clock=args.clock,
        speedup=args.speedup,
        watchdog=args.watchdog,
        shared=args.shared_world,
        worlds_dir=worlds_dir,
        lease=getattr(args, "control_lease", 120.0),
    )


def make_sim_server(args: argparse.Namespace, session: zenoh.Session) -> Serving:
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
        session,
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
    stop_on_signals(stop)
    session = open_session(ZenohOptions.from_args(args, "server"))
    try:
        server = make_sim_server(args, session)
        ids = getattr(server, "ids", None)
        who = f"robot {args.robot}" if ids is None else f"{len(ids)} robots {ids[0]}..{ids[-1]}"
        print(
            f"hsoc: {who} ({args.world}, {args.ranger}, {args.model}, {args.clock}) serving",
            flush=True,
        )
        server.run(stop)
    finally:
        session.close()
    return 0


# ---------------------------------------------------------------- server pioneer


def cmd_server_pioneer(args: argparse.Namespace) -> int:
    from hsoc.server.core import RobotServer
    from hsoc.server.pioneer import PioneerBackend

    stop = threading.Event()
    stop_on_signals(stop)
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


def add_parser(sub: Any) -> None:
    srv = sub.add_parser("server", help="a robot server")
    srv_sub = srv.add_subparsers(dest="backend", required=True)
    sim = srv_sub.add_parser("sim", help="a simulated robot")
    add_sim_args(sim)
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
    pio.add_argument("--watchdog", type=float, default=2.0, help="seconds (default 2); 0 disables")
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
