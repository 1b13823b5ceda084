"""``hsoc web``: the dashboard, served by uvicorn (also on a thread of ``hsoc up``)."""

from __future__ import annotations

import argparse
import contextlib
import signal
import threading
import time
from types import FrameType
from typing import Any

from hsoc.affinity import add_cpus_arg
from hsoc.protocol.zconf import ZenohOptions, add_zenoh_args


def add_web_args(p: argparse.ArgumentParser, prefix: str = "") -> None:
    g = p.add_argument_group("dashboard (docs/WEB.md)")
    g.add_argument(
        f"--{prefix}host", default="127.0.0.1", help="address to serve on (default %(default)s)"
    )
    g.add_argument(
        f"--{prefix}port", type=int, default=8080, help="HTTP port (default 8080; busy: the next)"
    )
    g.add_argument(
        "--token",
        action="append",
        default=[],
        metavar="[NAME:]TOKEN",
        help="an operator token, at least 8 characters (repeatable; also $HSOC_WEB_TOKENS, "
        "comma-separated); it shows in `ps`: prefer --token-file",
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
        help="seconds a connection has to send a complete request, head and body, and to start "
        "reading an answer it stopped reading (default 10; a slower one is closed: slowloris)",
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


def check_web_args(args: argparse.Namespace) -> None:
    """The dashboard's settings checked (tokens, hosts, origins) without starting anything:
    SystemExit saying what is wrong."""
    _web_settings(args, None, None)


def _uvicorn(app: Any, args: argparse.Namespace) -> Any:
    """The dashboard's uvicorn server, with the connection limits of ``args`` (web/conn.py)."""
    from hsoc.web.conn import make_server

    try:
        return make_server(app, args.header_timeout, args.max_connections)
    except ValueError as e:
        raise SystemExit(f"hsoc: {e}") from None


def start_web(args: argparse.Namespace, session: Any, login_token: str | None) -> _Web:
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


def add_parser(sub: Any) -> None:
    web = sub.add_parser("web", help="the dashboard (FastAPI): robots, live view, runs, teleop")
    add_web_args(web)
    add_zenoh_args(web)
    add_cpus_arg(web)
    web.set_defaults(func=cmd_web)
