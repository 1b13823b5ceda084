"""The ``hsoc`` command: servers, clients, the embedded default, benchmarks.

::

    hsoc up                                   # simulator + controller client on loopback
    hsoc server sim --robot r1 --world table1 --ranger laser --model ideal --clock realtime
    hsoc client --robot r1 --controller oa --steps 5000 --json
    hsoc bench perf --json
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from types import FrameType
from typing import Any

from hsoc.zconf import DEFAULT_ENDPOINT, ZenohOptions, add_zenoh_args, open_session

log = logging.getLogger("hsoc")

DEFAULT_ROBOT = "r1"
DEFAULT_WORLD = "table1"


def _setup_logging(level: str) -> None:
    logging.basicConfig(
        level=getattr(logging, level.upper(), logging.INFO),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )


def _stop_on_signals(stop: threading.Event) -> None:
    """SIGTERM/SIGINT set ``stop`` so sessions close in ``finally`` (never a hang at exit)."""

    def handler(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


# ---------------------------------------------------------------- server sim


def _add_sim_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default r1)")
    p.add_argument("--world", default=DEFAULT_WORLD, help="shipped world name or a TOML path")
    p.add_argument("--ranger", choices=["laser", "sonar", "ideal"], default="laser")
    p.add_argument("--model", choices=["ideal", "realistic"], default="ideal")
    p.add_argument("--clock", choices=["realtime", "lockstep"], default="realtime")
    p.add_argument("--speedup", type=float, default=1.0, help="realtime speed-up factor")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cycle", type=float, default=0.1, help="seconds per SIP cycle")
    p.add_argument("--watchdog", type=float, default=2.0, help="seconds; 0 disables")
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
    tcp.add_argument("--laser-type", choices=["lms", "pls"], default="lms")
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
    from server.emu import MobileSimEndpoint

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


def _make_sim_server(args: argparse.Namespace, session: object) -> object:
    from server.core import RobotServer
    from server.sim import Simulator, WorldError, load_world
    from server.simbackend import SimBackend

    try:
        world = load_world(args.world)
    except WorldError as e:
        raise SystemExit(f"hsoc: {e}") from None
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
        SimBackend(sim),
        clock=args.clock,
        speedup=args.speedup,
        watchdog=args.watchdog,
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
        print(
            f"hsoc: robot {args.robot} ({args.world}, {args.ranger}, {args.model}, "
            f"{args.clock}) serving",
            flush=True,
        )
        server.run(stop)  # type: ignore[attr-defined]
    finally:
        session.close()
    return 0


# ---------------------------------------------------------------- server pioneer


def cmd_server_pioneer(args: argparse.Namespace) -> int:
    from server.core import RobotServer
    from server.pioneer import PioneerBackend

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
        server = RobotServer(session, args.robot, backend, watchdog=args.watchdog)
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
    from controller import registry

    if standalone:
        p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default r1)")
        p.add_argument("--seed", type=int, default=0, help="reset a simulator with this seed")
    p.add_argument("--controller", choices=registry.names(), default="blend")
    p.add_argument("--steps", type=int, default=5000, help="decision budget; 0 = until done")
    p.add_argument("--no-reset", action="store_true", help="do not reset a simulator first")
    p.add_argument(
        "--keep-going",
        action="store_true",
        help="run the whole step budget even after the target sequence is exhausted",
    )
    p.add_argument("--name", default=None, help="client name (default: random)")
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


def _run_client(args: argparse.Namespace, session: object, stop: threading.Event) -> int:
    from client.daemon import RunConfig, RunResult, run_controller
    from client.robot import ClientError, RobotClient

    robot = RobotClient(session, args.robot, name=args.name)  # type: ignore[arg-type]
    try:
        try:
            info = robot.wait_info(timeout=args.timeout)
        except ClientError as e:
            print(f"hsoc: {e}", file=sys.stderr)
            return 2
        if not args.json:
            print(f"hsoc: connected to {info.name} ({info.kind}, {info.clock}, world {info.world})")
        try:
            controller, checkpoint = _controller_with_state(args)
        except ValueError as e:
            print(f"hsoc: {e}", file=sys.stderr)
            return 2
        progress = _Progress(enabled=not args.json)
        cfg = RunConfig(
            steps=args.steps,
            seed=None if args.no_reset else args.seed,
            until_done=not args.keep_going,
        )
        try:
            result: RunResult = run_controller(
                robot,
                controller,
                cfg,
                on_progress=progress,
                should_stop=stop.is_set,
                checkpoint=checkpoint,
            )
        except ClientError as e:
            print(f"\nhsoc: {e}", file=sys.stderr)
            return 3
        progress.finish(result)
        summary = result.summary()
        if args.json:
            print(json.dumps(summary), flush=True)
        return 0
    finally:
        robot.close()


def _controller_with_state(args: argparse.Namespace) -> tuple[Any, Any]:
    """The controller of ``--controller``, loaded from ``--state`` if that file exists, and the
    checkpoint that saves it (None without ``--state``). A corrupt or incompatible file is
    refused (ValueError with the reason) and left untouched."""
    from controller import registry

    controller: Any = registry.make(args.controller)
    path = getattr(args, "state", None)
    if path is None:
        if getattr(args, "freeze", False) and hasattr(controller, "learning"):
            controller.learning = False
        return controller, None
    if not hasattr(controller, "save"):
        raise ValueError(f"--state: controller {args.controller!r} has no learned state")
    if os.path.exists(path):
        controller = type(controller).load(path)  # raises with the file and the reason
        print(f"hsoc: learned state loaded from {path}", file=sys.stderr)
    if getattr(args, "freeze", False):
        controller.learning = False

    def checkpoint() -> None:
        if getattr(controller, "learning", True):
            controller.save(path)

    return controller, checkpoint


class _Progress:
    """A one-line, once-a-second progress report on the terminal."""

    def __init__(self, enabled: bool, interval: float = 1.0) -> None:
        self.enabled = enabled
        self.interval = interval
        self._next = 0.0
        self.tty = sys.stdout.isatty()

    def __call__(self, r: object) -> None:
        now = time.monotonic()
        if not self.enabled or now < self._next:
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
        if self.tty and not final:
            print("\r" + line, end="", flush=True)
        else:
            print(line, flush=True)

    def finish(self, r: object) -> None:
        if self.enabled:
            if self.tty:
                print()
            self._print(r, final=True)


def cmd_client(args: argparse.Namespace) -> int:
    stop = threading.Event()
    _stop_on_signals(stop)
    session = open_session(ZenohOptions.from_args(args, "client"))
    try:
        return _run_client(args, session, stop)
    finally:
        session.close()


# ---------------------------------------------------------------- up


def cmd_up(args: argparse.Namespace) -> int:
    """The embedded default: a simulator and a controller client sharing one zenoh session."""
    stop = threading.Event()
    _stop_on_signals(stop)
    session = open_session(ZenohOptions.from_args(args, "server"))
    server_stop = threading.Event()
    try:
        server = _make_sim_server(args, session)
        t = threading.Thread(target=server.run, args=(server_stop,), name="robot-server")  # type: ignore[attr-defined]
        t.start()
        where = ", ".join(args.listen or [DEFAULT_ENDPOINT])
        print(
            f"hsoc up: robot {args.robot} in world {args.world} ({args.ranger}, {args.model}), "
            f"controller {args.controller}; zenoh on {where}",
            flush=True,
        )
        print("hsoc up: Ctrl-C to stop", flush=True)
        try:
            rc = 0
            while not stop.is_set():
                rc = _run_client(args, session, stop)
                if args.once or rc != 0 or stop.is_set():
                    break
                args.seed += 1
                print(f"hsoc up: next run, seed {args.seed}", flush=True)
            return rc
        finally:
            server_stop.set()
            t.join(timeout=5)
    finally:
        session.close()


# ---------------------------------------------------------------- bench


def cmd_bench_perf(args: argparse.Namespace) -> int:
    from hsoc.bench import run_perf

    figures = run_perf(quick=args.quick, out=None if args.json else sys.stdout)
    if args.json:
        print(json.dumps(figures))
    return 0


# ---------------------------------------------------------------- main


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hsoc", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--log-level", default=os.environ.get("HSOC_LOG", "warning"), help="debug|info|warning"
    )
    sub = p.add_subparsers(dest="command", required=True)

    up = sub.add_parser("up", help="simulator + controller client on loopback (the default job)")
    _add_sim_args(up)
    _add_client_args(up, standalone=False)
    up.add_argument("--once", action="store_true", help="exit after one run")
    up.set_defaults(func=cmd_up, speedup=1.0)
    add_zenoh_args(up)

    srv = sub.add_parser("server", help="a robot server")
    srv_sub = srv.add_subparsers(dest="backend", required=True)
    sim = srv_sub.add_parser("sim", help="a simulated robot")
    _add_sim_args(sim)
    add_zenoh_args(sim)
    sim.set_defaults(func=cmd_server_sim)

    pio = srv_sub.add_parser("pioneer", help="a real Pioneer (+ SICK PLS/LMS) over serial")
    pio.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default r1)")
    pio.add_argument(
        "--port", required=True, help="serial device or pyserial URL (socket://host:8101)"
    )
    pio.add_argument("--baud", type=int, default=9600, help="robot baud rate (default 9600)")
    pio.add_argument("--laser", default=None, help="laser serial device or URL")
    pio.add_argument("--laser-type", choices=["pls", "lms200"], default="pls")
    pio.add_argument("--laser-baud", type=int, default=9600)
    pio.add_argument("--watchdog", type=float, default=2.0, help="seconds; 0 disables")
    add_zenoh_args(pio)
    pio.set_defaults(func=cmd_server_pioneer)

    cl = sub.add_parser("client", help="the controller client daemon for one robot")
    _add_client_args(cl)
    add_zenoh_args(cl)
    cl.set_defaults(func=cmd_client)

    bench = sub.add_parser("bench", help="benchmarks")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    perf = bench_sub.add_parser("perf", help="simulator, controller and zenoh loop figures")
    perf.add_argument("--json", action="store_true")
    perf.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    perf.set_defaults(func=cmd_bench_perf)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _setup_logging(args.log_level)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
