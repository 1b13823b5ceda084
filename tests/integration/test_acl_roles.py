"""The shipped role ACL (examples/acl-roles.json5, made by ``hsoc acl``) on a real router: every
key and queryable of protocol.keys, tried by every role, is allowed exactly where
docs/SECURITY.md (*Roles*) says.

One ``hsoc router`` subprocess with usrpwd auth and the shipped ACL, plus a test-only ``audit``
user allowed everything: it listens, answers, publishes and declares on the other side of each
check. Each role is its own authenticated zenoh session in client mode (all traffic through the
router). A message counts as passed when it reaches the other side within a wait.
"""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh
from zenoh_helpers import ROOT, endpoint, free_port, start, stop, wait_until

from hsoc import acl
from hsoc.protocol import keys
from hsoc.protocol.zconf import ZenohOptions, open_session

SHIPPED = ROOT / "examples" / "acl-roles.json5"
#: the roles of the shipped file (its first line says the command that made it)
ROLES = acl.Roles(
    viewers=["viewer"],
    operators=["operator"],
    dashboards=["web"],
    robots={"robot": ["r1"]},
    daemons=["lab"],
)
USERS = [*ROLES.users(), "audit", "stranger"]  # stranger: credentials, no role
READERS = {"viewer", "operator", "web", "lab"}
ACTORS = {"operator", "web"}
#: how long a message has to arrive; a denied one never does
WAIT = 1.5

# ---------------------------------------------------------------- the matrix

#: (key, the roles that may put on it). One command key per owner of a client name.
PUTS: list[tuple[str, set[str]]] = [
    (keys.sip("r1"), {"robot"}),
    (keys.ranges("r1", "laser"), {"robot"}),
    (keys.event("r1"), {"robot"}),
    (keys.sip("r2"), set()),  # a robot id nobody serves
    *((keys.cmd("r1", f"{u}.x"), {u}) for u in ("operator", "web", "lab")),
    (keys.cmd("r1", "operator"), {"operator"}),
    (keys.cmd("r1", "viewer"), set()),
    (keys.cmd("r1", "robot"), set()),
    (keys.cmd("r1", "stranger"), set()),
    *((keys.estop("r1", f"{u}.x"), {u}) for u in ("operator", "web", "lab")),
    (keys.estop("r1", "viewer"), set()),
    (keys.telemetry("lab"), {"lab"}),
    (keys.plan("lab"), {"lab"}),
    (keys.run_changed("lab"), {"lab"}),
    (keys.telemetry("operator.x"), {"operator"}),
    (keys.telemetry("fake"), set()),
]
#: (key, the roles that may query it); the audit user answers
QUERIES: list[tuple[str, set[str]]] = [
    (keys.info("r1"), READERS),
    (keys.world("r1"), READERS),
    (keys.stats("r1"), READERS),
    (keys.stats_reset("r1"), ACTORS),
    (keys.client_status("lab"), READERS),
    (keys.runs("lab"), READERS),
    (keys.run_record("lab", "run1"), READERS),
    (keys.run_state("lab", "run1"), READERS),
    (keys.run_mcap("lab", "run1"), READERS),
    (keys.run_start("lab"), ACTORS),
    (keys.run_stop("lab"), ACTORS),
]
#: (key, the roles that may answer queries on it); the audit user asks
SERVES: list[tuple[str, set[str]]] = [
    *((k, {"robot"}) for k in (keys.info("r1"), keys.world("r1"), keys.stats("r1"))),
    (keys.stats_reset("r1"), {"robot"}),
    (keys.stats("r2"), set()),
    *(
        (k, {"lab"})
        for k in (
            keys.client_status("lab"),
            keys.runs("lab"),
            keys.run_record("lab", "run1"),
            keys.run_state("lab", "run1"),
            keys.run_mcap("lab", "run1"),
            keys.run_start("lab"),
            keys.run_stop("lab"),
        )
    ),
    (keys.run_start("fake"), set()),
]
#: (liveliness token key, the roles that may declare it); the audit user looks
TOKENS: list[tuple[str, set[str]]] = [
    (keys.alive("r1"), {"robot"}),
    (keys.alive("r9"), set()),
    (keys.client_alive("lab"), {"lab"}),
    (keys.client_alive("fake"), set()),
    *((keys.control("r1", f"{u}.x"), {u}) for u in ("operator", "web", "lab")),
    (keys.control("r1", "viewer"), set()),
]
#: (key, the roles whose subscriber hears the audit user's put there)
HEARS: list[tuple[str, set[str]]] = [
    (keys.sip("r1"), READERS),
    (keys.ranges("r1", "laser"), READERS),
    (keys.event("r1"), READERS),
    (keys.telemetry("lab"), READERS),
    (keys.plan("lab"), READERS),
    (keys.run_changed("lab"), READERS),
    (keys.cmd("r1", "operator.x"), {"robot"}),
    (keys.estop("r1", "operator.x"), {"robot"}),
]
#: (liveliness key expression, the roles that hear the audit user's tokens under it)
WATCHES: list[tuple[str, set[str]]] = [
    (keys.ALL_ROBOTS_ALIVE, READERS),
    (keys.client_alive("*"), READERS),
    (keys.control("r1"), {"robot"}),
]
#: protocol.keys functions that build no key of their own
NOT_KEYS = {"check_id", "robot_id_of", "robot", "client"}


def _audited(users: Path, tmp: Path) -> Path:
    """The shipped ACL plus the test's ``audit`` subject, allowed everything."""
    text = "\n".join(ln for ln in SHIPPED.read_text().splitlines() if not ln.startswith("//"))
    obj: dict[str, Any] = json.loads(text)
    every = [f"{keys.PREFIX}/**", f"@{keys.PREFIX}/**"]
    obj["rules"].append(
        {
            "id": "audit",
            "permission": "allow",
            "flows": ["ingress", "egress"],
            "messages": [
                "put",
                "delete",
                "declare_subscriber",
                "query",
                "reply",
                "declare_queryable",
                "liveliness_token",
                "declare_liveliness_subscriber",
                "liveliness_query",
            ],
            "key_exprs": every,
        }
    )
    obj["subjects"].append({"id": "audit", "usernames": ["audit"]})
    obj["policies"].append({"rules": ["audit"], "subjects": ["audit"]})
    out = tmp / "acl.json5"
    out.write_text(json.dumps(obj))
    return out


@pytest.fixture(scope="module")
def net(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, zenoh.Session]]:
    tmp = tmp_path_factory.mktemp("acl")
    users = tmp / "users.txt"
    users.write_text("".join(f"{u}:{u}-secret\n" for u in USERS))
    port = free_port()
    proc = start(
        "router", "--listen", endpoint(port), "--credentials", str(users),
        "--acl", str(_audited(users, tmp)),
    )  # fmt: skip
    sessions: dict[str, zenoh.Session] = {}
    try:

        def up() -> bool:
            with socket.socket() as s:
                return s.connect_ex(("127.0.0.1", port)) == 0

        assert wait_until(up, 15), "the router does not listen"
        for u in USERS:
            sessions[u] = open_session(
                ZenohOptions(
                    mode="client", connect=[endpoint(port)], user=u, password=f"{u}-secret"
                )
            )
        yield sessions
    finally:
        for s in sessions.values():
            s.close()
        stop(proc)


def _roles(net: dict[str, zenoh.Session]) -> list[str]:
    return [u for u in net if u != "audit"]


def _passed(expected: list[tuple[str, set[str]]], got: set[tuple[str, str]]) -> None:
    want = {(k, u) for k, who in expected for u in who}
    tried = {k for k, _ in expected}
    got = {(k, u) for k, u in got if k in tried}
    assert got == want, (
        f"passed but should not: {sorted(got - want)}; blocked: {sorted(want - got)}"
    )


def test_the_shipped_file_is_what_hsoc_acl_makes() -> None:
    command = SHIPPED.read_text().splitlines()[1]
    assert acl.command_line(ROLES) in command
    assert SHIPPED.read_text() == acl.render(ROLES, acl.command_line(ROLES))


def test_every_key_of_the_protocol_is_in_the_matrix() -> None:
    """A key added to protocol.keys without a row here (and a rule in hsoc.acl) fails."""
    tried = {k for table in (PUTS, QUERIES, SERVES, TOKENS, HEARS, WATCHES) for k, _ in table}
    makers = {
        name: fn
        for name, fn in vars(keys).items()
        if callable(fn)
        and not name.startswith("_")
        and getattr(fn, "__module__", "") == keys.__name__
    }
    missing = []
    for name, fn in makers.items():
        if name in NOT_KEYS:
            continue
        args = {
            "rid": "r1", "name": "lab", "client": "operator.x", "device": "laser", "run_id": "run1",
        }  # fmt: skip
        code = fn.__code__
        made = fn(*(args[a] for a in code.co_varnames[: code.co_argcount] if a in args))
        if not any(_covers(made, k) for k in tried):
            missing.append(f"{name}: {made}")
    assert not missing, f"keys no ACL check tries: {missing}"


def _covers(made: str, tried: str) -> bool:
    return made == tried or (made.endswith("/*") and tried.startswith(made[:-1]))


def test_puts_pass_only_from_their_owners(net: dict[str, zenoh.Session]) -> None:
    got: set[tuple[str, str]] = set()
    sub = net["audit"].declare_subscriber(
        f"{keys.PREFIX}/**", lambda s: got.add((str(s.key_expr), s.payload.to_bytes().decode()))
    )
    try:
        time.sleep(0.5)  # the subscriber's declaration reaches every publisher
        for u in _roles(net):
            for k, _ in PUTS:
                net[u].put(k, u.encode())
        time.sleep(WAIT)
    finally:
        sub.undeclare()
    _passed(PUTS, got)


def test_queries_pass_only_for_their_roles(net: dict[str, zenoh.Session]) -> None:
    qs = [
        net["audit"].declare_queryable(k, lambda q: q.reply(q.key_expr, b"audit"))
        for k, _ in QUERIES
    ]
    got: set[tuple[str, str]] = set()
    try:
        time.sleep(0.5)

        def answered(k: str, u: str) -> Callable[[zenoh.Reply], None]:
            return lambda r: got.add((k, u)) if r.ok is not None else None

        for u in _roles(net):
            for k, _ in QUERIES:
                net[u].get(k, answered(k, u), timeout=WAIT)
        time.sleep(WAIT + 0.5)
    finally:
        for q in qs:
            q.undeclare()
    _passed(QUERIES, got)


def test_queryables_answer_only_from_their_owners(net: dict[str, zenoh.Session]) -> None:
    decl = [
        net[u].declare_queryable(k, lambda q, u=u: q.reply(q.key_expr, u.encode()))
        for u in _roles(net)
        for k, _ in SERVES
    ]
    got: set[tuple[str, str]] = set()
    try:
        time.sleep(0.5)
        for k, _ in SERVES:
            for r in net["audit"].get(
                k,
                target=zenoh.QueryTarget.ALL,
                consolidation=zenoh.ConsolidationMode.NONE,
                timeout=WAIT,
            ):
                if r.ok is not None:
                    got.add((k, r.ok.payload.to_bytes().decode()))
    finally:
        for q in decl:
            q.undeclare()
    _passed(SERVES, got)


def test_tokens_are_seen_only_from_their_owners(net: dict[str, zenoh.Session]) -> None:
    got: set[tuple[str, str]] = set()
    audit = net["audit"]
    for u in _roles(net):
        toks = [net[u].liveliness().declare_token(k) for k, _ in TOKENS]
        try:
            time.sleep(0.5)
            for r in audit.liveliness().get(f"@{keys.PREFIX}/**", timeout=WAIT):
                if r.ok is not None:
                    got.add((str(r.ok.key_expr), u))
        finally:
            for t in toks:
                t.undeclare()
        assert wait_until(
            lambda: not list(audit.liveliness().get(f"@{keys.PREFIX}/**", timeout=0.5)), 5
        )
    _passed(TOKENS, got)


def test_subscribers_hear_only_what_their_role_reads(net: dict[str, zenoh.Session]) -> None:
    got: set[tuple[str, str]] = set()
    subs = [
        net[u].declare_subscriber(k, lambda s, k=k, u=u: got.add((k, u)))
        for u in _roles(net)
        for k, _ in HEARS
    ]
    watches = [
        net[u].liveliness().declare_subscriber(k, lambda s, k=k, u=u: got.add((k, u)))
        for u in _roles(net)
        for k, _ in WATCHES
    ]
    try:
        time.sleep(0.5)
        for k, _ in HEARS:
            net["audit"].put(k, b"audit")
        toks = [net["audit"].liveliness().declare_token(k.replace("*", "t")) for k, _ in WATCHES]
        time.sleep(WAIT)
        for t in toks:
            t.undeclare()
    finally:
        for s in [*subs, *watches]:
            s.undeclare()
    _passed([*HEARS, *WATCHES], got)
