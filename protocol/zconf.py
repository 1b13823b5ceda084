"""Zenoh configuration shared by every hsoc process.

Explicit endpoints, multicast scouting off (it finds nothing on a loopback-only host, see
ZENOH-NOTES.md), a 1 s link lease so a frozen peer is noticed in about a second. Robot servers (and
``hsoc up``) listen on ``tcp/127.0.0.1:7447`` by default; clients, dashboards and bridges connect
there and listen on an ephemeral loopback port so that zenoh's gossip can link them directly::

    session = open_session(ZenohOptions.from_args(args, role="client"))

Through routers (``hsoc router``, docs/DEPLOY.md) a process either stays a peer that connects to
a router, or runs in zenoh's client mode (``--zenoh-mode client``: it never listens, everything
goes through the router). Credentials (``--user``/``--password``, or the environment variables
``HSOC_ZENOH_USER``/``HSOC_ZENOH_PASSWORD`` so a password need not show in ``ps``) and a TLS root
certificate (``--tls-ca``, for ``tls/`` endpoints) are carried the same way by every process.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

log = logging.getLogger(__name__)

DEFAULT_PORT = 7447
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
#: Link lease in ms: a frozen peer is seen in ~0.75 s instead of ~9 s with zenoh's 10 s default.
LEASE_MS = 1000
#: The zenoh modes an hsoc process may take (``router`` is ``hsoc router``'s alone).
MODES = ("peer", "client", "router")
#: Environment variables read when --user/--password are not given.
ENV_USER = "HSOC_ZENOH_USER"
ENV_PASSWORD = "HSOC_ZENOH_PASSWORD"


@dataclass(slots=True)
class ZenohOptions:
    """Where a process listens and connects, in which zenoh mode, with which credentials.

    ``user``/``password``: zenoh usrpwd credentials this process presents (both or neither).
    ``tls_ca``: root CA certificate (PEM) that ``tls/`` endpoints are verified against.
    ``tls_cert``/``tls_key``: certificate and key this process serves on ``tls/`` listeners.
    ``credentials_file``: a ``user:password`` per line that peers connecting here must match.
    ``acl_file``: a JSON5 file holding zenoh's ``access_control`` object.
    """

    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    config_file: str | None = None
    mode: str = "peer"
    user: str | None = None
    password: str | None = None
    tls_ca: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None
    credentials_file: str | None = None
    acl_file: str | None = None

    @classmethod
    def for_role(cls, role: str) -> ZenohOptions:
        """Defaults: a server listens on 7447; everything else connects to it."""
        if role == "server":
            return cls(listen=[DEFAULT_ENDPOINT], connect=[])
        if role == "router":
            return cls(listen=[DEFAULT_ENDPOINT], connect=[], mode="router")
        return cls(listen=["tcp/127.0.0.1:0"], connect=[DEFAULT_ENDPOINT])

    @classmethod
    def from_args(cls, args: argparse.Namespace, role: str) -> ZenohOptions:
        opts = cls.for_role(role)
        opts.config_file = getattr(args, "zenoh_config", None)
        if opts.config_file:
            opts.listen, opts.connect = [], []  # the file's, unless given on the command line
        mode = getattr(args, "zenoh_mode", None)
        if mode is not None:
            opts.mode = mode
        if opts.mode == "client":
            opts.listen = []  # a zenoh client never listens: everything goes via its router
            if role == "server":
                opts.connect = []
        if getattr(args, "listen", None) is not None:
            opts.listen = list(args.listen)
        if getattr(args, "connect", None) is not None:
            opts.connect = list(args.connect)
        opts.user = getattr(args, "user", None) or os.environ.get(ENV_USER) or None
        opts.password = getattr(args, "password", None) or os.environ.get(ENV_PASSWORD) or None
        opts.tls_ca = getattr(args, "tls_ca", None)
        for name in ("tls_cert", "tls_key", "credentials_file", "acl_file"):
            if getattr(args, name, None) is not None:
                setattr(opts, name, getattr(args, name))
        opts.check()
        return opts

    def username(self) -> str | None:
        """The usrpwd user this process authenticates as (``user``, else the config file's
        ``transport/auth/usrpwd/user``), or None. A router ACL binds client names to it."""
        if self.user is not None or self.config_file is None:
            return self.user
        try:
            got = json.loads(
                zenoh.Config.from_file(self.config_file).get_json("transport/auth/usrpwd/user")
            )
        except (zenoh.ZError, ValueError):
            return None
        return got if isinstance(got, str) and got else None

    def check(self) -> None:
        """Refuse contradictory options with a message that says what to change."""
        if self.mode not in MODES:
            raise SystemExit(f"zenoh mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.mode == "client" and not self.connect and not self.config_file:
            raise SystemExit(
                "--zenoh-mode client needs --connect ENDPOINT (the router to go through)"
            )
        if self.mode == "client" and self.listen:
            raise SystemExit("--zenoh-mode client cannot --listen: a zenoh client never listens")
        if (self.user is None) != (self.password is None):
            raise SystemExit(
                f"zenoh credentials need both a user and a password (--user/--password or "
                f"{ENV_USER}/{ENV_PASSWORD})"
            )
        if (self.tls_cert is None) != (self.tls_key is None):
            raise SystemExit("a TLS listener needs both --tls-cert and --tls-key")
        for what, path in (
            ("--tls-ca", self.tls_ca),
            ("--tls-cert", self.tls_cert),
            ("--tls-key", self.tls_key),
            ("credentials file", self.credentials_file),
            ("ACL file", self.acl_file),
        ):
            if path is not None and not Path(path).is_file():
                raise SystemExit(f"{what} {path} does not exist")


def add_zenoh_args(parser: argparse.ArgumentParser, modes: bool = True) -> None:
    """The zenoh options every hsoc command takes (``modes``: offer --zenoh-mode)."""
    g = parser.add_argument_group("zenoh")
    g.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    g.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"zenoh endpoint to connect to (repeatable; default {DEFAULT_ENDPOINT} for clients)",
    )
    g.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="a zenoh JSON5 config file; --listen/--connect given too override its endpoints",
    )
    if modes:
        g.add_argument(
            "--zenoh-mode",
            choices=["peer", "client"],
            default=None,
            help="zenoh mode: peer (default) or client (never listens; all traffic via --connect, "
            "a router)",
        )
    g.add_argument("--user", default=None, help=f"zenoh usrpwd user (or ${ENV_USER})")
    g.add_argument("--password", default=None, help=f"zenoh usrpwd password (or ${ENV_PASSWORD})")
    g.add_argument(
        "--tls-ca", metavar="PEM", default=None, help="root CA that tls/ endpoints must match"
    )


def _read_json5_file(path: str, what: str) -> str:
    """The text of a JSON5 file, checked by zenoh's own parser so errors name the file."""
    text = Path(path).read_text()
    try:
        zenoh.Config.from_json5("{}").insert_json5("access_control", text)
    except Exception as e:
        raise SystemExit(f"{what} {path} is not valid: {e}") from None
    return text


def make_config(opts: ZenohOptions) -> zenoh.Config:
    """Build the zenoh Config for ``opts`` (a config file first, then our settings on top)."""
    if opts.config_file:
        path = Path(opts.config_file)
        if not path.is_file():
            raise SystemExit(f"zenoh config file {path} does not exist")
        try:
            conf = zenoh.Config.from_file(str(path))
        except Exception as e:
            raise SystemExit(f"zenoh config file {path} is not valid: {e}") from None
    else:
        conf = zenoh.Config()
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("transport/link/tx/lease", str(LEASE_MS))
        conf.insert_json5("mode", json.dumps(opts.mode))
    if not opts.config_file or opts.listen:
        conf.insert_json5("listen/endpoints", json.dumps(opts.listen))
    if not opts.config_file or opts.connect:
        conf.insert_json5("connect/endpoints", json.dumps(opts.connect))
    if opts.config_file and opts.mode != "peer":
        conf.insert_json5("mode", json.dumps(opts.mode))
    if opts.user is not None and opts.password is not None:
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(opts.user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(opts.password))
    if opts.credentials_file is not None:
        conf.insert_json5(
            "transport/auth/usrpwd/dictionary_file",
            json.dumps(str(Path(opts.credentials_file).resolve())),
        )
    if opts.tls_ca is not None:
        conf.insert_json5(
            "transport/link/tls/root_ca_certificate", json.dumps(str(Path(opts.tls_ca).resolve()))
        )
    if opts.tls_cert is not None and opts.tls_key is not None:
        conf.insert_json5(
            "transport/link/tls/listen_certificate", json.dumps(str(Path(opts.tls_cert).resolve()))
        )
        conf.insert_json5(
            "transport/link/tls/listen_private_key", json.dumps(str(Path(opts.tls_key).resolve()))
        )
    if opts.acl_file is not None:
        conf.insert_json5("access_control", _read_json5_file(opts.acl_file, "ACL file"))
    return conf


def open_session(opts: ZenohOptions) -> zenoh.Session:
    """Open a session, turning zenoh's terse errors into one line a person can act on."""
    try:
        return zenoh.open(make_config(opts))
    except zenoh.ZError as e:
        raise SystemExit(session_error(opts, str(e))) from None


#: where in zenoh's Rust source an error was raised (" at /root/.cargo/.../tcp.rs:61.")
_RUST_AT = re.compile(r"\s+at\s+/\S+?\.rs:\d+\.?")
_TAKEN = re.compile(r"bound to (\S+?):\s*\[")


def session_error(opts: ZenohOptions, msg: str) -> str:
    """One line for a session that would not open: what failed and what to change."""
    if "Address already in use" in msg:
        got = _TAKEN.search(msg)
        where = got.group(1) if got else " or ".join(opts.listen) or "its endpoint"
        return (
            f"hsoc: {where} is taken (another hsoc server, up or router listens there?): "
            f"stop it, or listen elsewhere with --listen ENDPOINT"
        )
    short = _RUST_AT.sub("", msg).strip()
    hint = ""
    if "Unable to connect" in msg:
        hint = (
            " (is the router or server running there? with auth on, are --user/--password "
            "right? for tls/ endpoints, is --tls-ca the CA that signed its certificate?)"
        )
    where = f"listen {opts.listen}, connect {opts.connect}"
    return f"cannot open zenoh session ({opts.mode}; {where}): {short}{hint}"
