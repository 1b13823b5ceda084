"""``hsoc router``: a zenoh router in a Python process (zenohd is not packaged here).

A zenoh session opened in ``mode: "router"`` *is* zenoh's router: it routes between the peers and
clients connected to it and to other routers it connects to, so hsoc scales out on zenoh's own
routing, not a home-made relay::

    hsoc router --listen tcp/0.0.0.0:7447                                   # one router
    hsoc router --listen tcp/0.0.0.0:7448 --connect tcp/hostA:7447          # a second, chained
    hsoc router --listen tcp/0.0.0.0:7447 --credentials users.txt --acl examples/acl-roles.json5

``--credentials`` (a ``user:password`` per line) turns zenoh's usrpwd authentication on: a node
without matching ``--user/--password`` cannot open a link to this router. ``--acl`` loads zenoh's
``access_control`` object (examples/acl-roles.json5). ``--tls-cert/--tls-key`` serve ``tls/``
listeners. Deployment recipes: docs/DEPLOY.md.
"""

from __future__ import annotations

import argparse
import logging
import threading

import zenoh

from hsoc.protocol.zconf import ZenohOptions, add_zenoh_args, open_session

log = logging.getLogger(__name__)

#: How often (s) the router logs its neighbours at info level.
STATUS_PERIOD_S = 10.0


def add_router_args(p: argparse.ArgumentParser) -> None:
    add_zenoh_args(p, modes=False)
    sec = p.add_argument_group("security")
    sec.add_argument(
        "--credentials",
        dest="credentials_file",
        metavar="FILE",
        default=None,
        help="usrpwd dictionary (a user:password per line): only nodes presenting one of them "
        "may connect",
    )
    sec.add_argument(
        "--acl",
        dest="acl_file",
        metavar="FILE",
        default=None,
        help="a JSON5 file with zenoh's access_control object (see examples/acl-roles.json5)",
    )
    sec.add_argument("--tls-cert", metavar="PEM", default=None, help="certificate for tls/ listen")
    sec.add_argument("--tls-key", metavar="PEM", default=None, help="private key for tls/ listen")


def describe(session: zenoh.Session) -> str:
    """One line: this router's id and the nodes linked to it, by kind (router, peer, client)."""
    kinds: dict[str, int] = {}
    for t in session.info.transports():
        kind = str(t.whatami).rsplit(".", 1)[-1].lower()
        kinds[kind] = kinds.get(kind, 0) + 1
    linked = ", ".join(f"{n} {k}(s)" for k, n in sorted(kinds.items())) or "nothing"
    return f"zid {session.zid()}, linked to {linked}"


def run_router(opts: ZenohOptions, stop: threading.Event) -> None:
    """Open the router session and route until ``stop`` is set; the session closes after."""
    if opts.mode != "router":
        raise ValueError(f"a router runs in zenoh mode router, not {opts.mode!r}")
    session = open_session(opts)
    try:
        auth = "usrpwd" if opts.credentials_file else "none"
        acl = opts.acl_file or "none"
        print(
            f"hsoc router: {session.zid()} listening on {', '.join(opts.listen) or '-'}, "
            f"connecting to {', '.join(opts.connect) or '-'}; auth {auth}, acl {acl}",
            flush=True,
        )
        while not stop.wait(STATUS_PERIOD_S):
            log.info("router %s", describe(session))
    finally:
        session.close()
