"""Zenoh configuration shared by every hsoc process.

Explicit endpoints, multicast scouting off (it finds nothing on a loopback-only host, see
ZENOH-NOTES.md), a 1 s link lease so a frozen peer is noticed in about a second. Robot servers (and
``hsoc up``) listen on ``tcp/127.0.0.1:7447`` by default; clients, dashboards and bridges connect
there and listen on an ephemeral loopback port so that zenoh's gossip can link them directly::

    session = open_session(ZenohOptions.from_args(args, role="client"))
"""

from __future__ import annotations

import argparse
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

log = logging.getLogger(__name__)

DEFAULT_PORT = 7447
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
#: Link lease in ms: a frozen peer is seen in ~0.75 s instead of ~9 s with zenoh's 10 s default.
LEASE_MS = 1000


@dataclass(slots=True)
class ZenohOptions:
    """Where a process listens and connects, and in which zenoh mode."""

    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    config_file: str | None = None
    mode: str = "peer"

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
        if getattr(args, "listen", None) is not None:
            opts.listen = list(args.listen)
        if getattr(args, "connect", None) is not None:
            opts.connect = list(args.connect)
        opts.config_file = getattr(args, "zenoh_config", None)
        return opts


def add_zenoh_args(parser: argparse.ArgumentParser) -> None:
    """The zenoh options every hsoc command takes."""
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
    return conf


def open_session(opts: ZenohOptions) -> zenoh.Session:
    """Open a session, turning zenoh's terse errors into one a person can act on."""
    try:
        return zenoh.open(make_config(opts))
    except zenoh.ZError as e:
        msg = str(e)
        hint = ""
        if "Address already in use" in msg or "bind" in msg.lower():
            hint = " (is another hsoc server or up already listening there? use --listen)"
        raise SystemExit(f"cannot open zenoh session on {opts.listen}: {msg}{hint}") from None
