"""Zenoh access control for an authenticated hsoc network: one user per role, default deny.

``hsoc acl`` writes the ``access_control`` object that ``hsoc router --acl`` loads, from who
plays which role (docs/SECURITY.md, *Roles*)::

    hsoc acl --viewer viewer --operator alice --dashboard web --robot robot:r1 --daemon lab

- **viewer**: reads everything (robot state, run telemetry and plans, the robots' and daemons'
  queryables and liveliness) and nothing else: no command, no run started or stopped, no
  publication, no queryable, no token, no stats reset.
- **operator**: a viewer that may also command and E-stop robots, but only as itself (client
  names ``<user>`` and ``<user>.<anything>``: the server takes the sender from the command and
  E-stop keys, so the router's check binds control to the authenticated user), hold their
  control tokens,
  start and stop runs and reset a robot's stats window. A **dashboard** is an operator: its
  teleop clients are ``<user>.<operator>``.
- **robot**: a robot server publishes its robots' state (SIPs, scans, events), answers their
  queryables, declares their liveliness token and receives their commands; nothing for another
  robot id.
- **daemon**: a runs daemon controls robots as ``<user>.<run>`` (as an operator), serves its
  queryables ``hsoc/client/<user>/**``, publishes its telemetry, plans and run changes and
  declares its liveliness token; it may not start or stop another daemon's runs.

A router passes a message only if it may enter from the sender's link (``ingress``) and leave
on the receiver's (``egress``), so every rule below comes in both directions. Anything not
listed is denied. Every node joins through the router in zenoh's client mode (a peer could link
to another peer directly, around the router's checks).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from hsoc.protocol import keys

#: Liveliness tokens of robot servers and runs daemons (what the directory and clients watch).
ALIVE = [keys.ALL_ROBOTS_ALIVE, keys.client_alive("*")]


def robot_publications(rid: str = "*") -> list[str]:
    return [_r(rid, "sip"), _r(rid, "ranges/*"), _r(rid, "event")]


def robot_queryables(rid: str = "*") -> list[str]:
    """What a robot server answers; the last, ``stats/reset``, is an operator's."""
    return [_r(rid, "info"), _r(rid, "world"), _r(rid, "stats"), _r(rid, "stats/reset")]


def daemon_publications(name: str = "*") -> list[str]:
    return [keys.telemetry(name), keys.plan(name), keys.run_changed(name)]


def daemon_read_queryables(name: str = "*") -> list[str]:
    return [
        _c(name, "status"),
        _c(name, "runs"),
        _c(name, "runs/*"),
        _c(name, "runs/*/state"),
        _c(name, "runs/*/mcap"),
    ]


def daemon_act_queryables(name: str = "*") -> list[str]:
    return [_c(name, "run/start"), _c(name, "run/stop")]


def _r(rid: str, rest: str) -> str:
    return f"{keys.PREFIX}/robot/{rid if rid == '*' else keys.check_id(rid)}/{rest}"


def _c(name: str, rest: str) -> str:
    if name != "*":
        keys.check_id(name.removesuffix(".$*"), "client name")
    return f"{keys.PREFIX}/client/{name}/{rest}"


def owned_names(user: str) -> list[str]:
    """The client names that ``user`` may command as: itself and ``<user>.<anything>``."""
    return [user, f"{user}.$*"]


@dataclass
class Roles:
    """Who plays which role: zenoh usrpwd user names (``robots`` maps a user to robot ids)."""

    viewers: list[str] = field(default_factory=list)
    operators: list[str] = field(default_factory=list)
    dashboards: list[str] = field(default_factory=list)
    robots: dict[str, list[str]] = field(default_factory=dict)
    daemons: list[str] = field(default_factory=list)

    def users(self) -> list[str]:
        return [*self.viewers, *self.operators, *self.dashboards, *self.robots, *self.daemons]

    def check(self) -> None:
        """Refuse a user in two roles, a name that is not a key chunk, or one with a ``.``
        (client names ``<user>.<x>`` belong to ``<user>``: a dotted user would share them)."""
        seen: set[str] = set()
        for user in self.users():
            keys.check_id(user, "user name")
            if "." in user:
                raise ValueError(f"user name {user!r} may not contain '.' (see owned_names)")
            if user in seen:
                raise ValueError(f"user {user!r} has two roles; give each role its own user")
            seen.add(user)
        for user, rids in self.robots.items():
            if not rids:
                raise ValueError(f"robot user {user!r} serves no robot id")
            for rid in rids:
                keys.check_id(rid)


def _rule(rid: str, flow: str, messages: Sequence[str], exprs: Iterable[str]) -> dict[str, Any]:
    return {
        "id": rid,
        "permission": "allow",
        "flows": [flow],
        "messages": list(messages),
        "key_exprs": list(dict.fromkeys(exprs)),
    }


def _read_rules() -> list[dict[str, Any]]:
    """What every role but a robot may read."""
    pubs = [*robot_publications(), *daemon_publications()]
    queries = [*robot_queryables()[:3], *daemon_read_queryables()]
    return [
        _rule("read-in", "ingress", ["declare_subscriber"], pubs),
        _rule("read-query-in", "ingress", ["query"], queries),
        _rule(
            "read-alive-in", "ingress", ["declare_liveliness_subscriber", "liveliness_query"], ALIVE
        ),
        _rule("read-out", "egress", ["put"], pubs),
        _rule("read-reply-out", "egress", ["reply"], queries),
        _rule("read-alive-out", "egress", ["liveliness_token"], ALIVE),
    ]


def _control_rules(user: str) -> list[dict[str, Any]]:
    """Commanding robots as one of ``user``'s client names, and publishing those clients' run
    telemetry, plans and run changes (a run of ``hsoc client`` shows on the dashboard)."""
    names = owned_names(user)
    runs = [_c(n, rest) for n in names for rest in ("telemetry", "plan", "run/changed")]
    return [
        _rule(
            f"control-{user}-in",
            "ingress",
            ["put"],
            [*(_r("*", f"{k}/{n}") for k in ("cmd", "estop") for n in names), *runs],
        ),
        _rule(
            f"control-{user}-token-in",
            "ingress",
            ["liveliness_token"],
            [f"@{keys.PREFIX}/robot/*/control/{n}" for n in names],
        ),
    ]


def _publisher_rules() -> list[dict[str, Any]]:
    """Subscribers' declarations reach every role that publishes: zenoh filters at the writer,
    so a session that hears of no subscriber sends nothing. (A declaration says only that
    someone listens, and a wildcard one matches only a rule as wide: hence ``hsoc/**``.)"""
    return [_rule("subs-out", "egress", ["declare_subscriber"], [f"{keys.PREFIX}/**"])]


def _operator_rules() -> list[dict[str, Any]]:
    act = [*daemon_act_queryables(), robot_queryables()[3]]
    return [_rule("act-in", "ingress", ["query"], act), _rule("act-out", "egress", ["reply"], act)]


def _robot_rules(user: str, rids: Sequence[str]) -> list[dict[str, Any]]:
    pubs = [k for rid in rids for k in robot_publications(rid)]
    queryables = [k for rid in rids for k in robot_queryables(rid)]
    cmds = [k for rid in rids for k in (keys.cmd(rid, "*"), keys.estop(rid, "*"))]
    controls = [keys.control(rid) for rid in rids]
    return [
        _rule(f"robot-{user}-pub-in", "ingress", ["put"], pubs),
        _rule(f"robot-{user}-serve-in", "ingress", ["declare_queryable", "reply"], queryables),
        _rule(
            f"robot-{user}-alive-in",
            "ingress",
            ["liveliness_token"],
            [keys.alive(rid) for rid in rids],
        ),
        _rule(f"robot-{user}-listen-in", "ingress", ["declare_subscriber"], cmds),
        _rule(
            f"robot-{user}-control-in",
            "ingress",
            ["declare_liveliness_subscriber", "liveliness_query"],
            controls,
        ),
        # what reaches it: its commands, queries and control tokens
        _rule(f"robot-{user}-cmd-out", "egress", ["put"], cmds),
        _rule(f"robot-{user}-query-out", "egress", ["query"], queryables),
        _rule(f"robot-{user}-control-out", "egress", ["liveliness_token"], controls),
    ]


def _daemon_rules(user: str) -> list[dict[str, Any]]:
    """Serving runs as daemon ``user`` (its publications are a controlling client's)."""
    queryables = [*daemon_read_queryables(user), *daemon_act_queryables(user)]
    return [
        _rule(f"daemon-{user}-serve-in", "ingress", ["declare_queryable", "reply"], queryables),
        _rule(
            f"daemon-{user}-alive-in", "ingress", ["liveliness_token"], [keys.client_alive(user)]
        ),
        _rule(f"daemon-{user}-query-out", "egress", ["query"], queryables),
    ]


def access_control(roles: Roles) -> dict[str, Any]:
    """The ``access_control`` object for ``roles`` (``hsoc router --acl`` loads it)."""
    roles.check()
    read, act, publish = _read_rules(), _operator_rules(), _publisher_rules()
    rules = [*read, *act, *publish]
    read_ids = [r["id"] for r in read]
    act_ids = [r["id"] for r in act]
    pub_ids = [r["id"] for r in publish]
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []

    def grant(user: str, own: list[dict[str, Any]], shared: list[str]) -> None:
        rules.extend(own)
        subjects.append({"id": user, "usernames": [user]})
        policies.append({"rules": [*shared, *(r["id"] for r in own)], "subjects": [user]})

    for user in roles.viewers:
        grant(user, [], read_ids)
    for user in [*roles.operators, *roles.dashboards]:
        grant(user, _control_rules(user), [*read_ids, *act_ids, *pub_ids])
    for user, rids in roles.robots.items():
        grant(user, _robot_rules(user, rids), pub_ids)
    for user in roles.daemons:
        grant(user, [*_control_rules(user), *_daemon_rules(user)], [*read_ids, *pub_ids])
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def render(roles: Roles, command: str) -> str:
    """The ACL as a JSON5 file (JSON with a comment saying how it was made)."""
    body = json.dumps(access_control(roles), indent=2)
    return (
        "// zenoh access control for an hsoc router (docs/SECURITY.md, *Roles*): default deny,\n"
        f"// one user per role. Made by `{command}`;\n"
        "// load it with `hsoc router --credentials users.txt --acl FILE`.\n"
        f"{body}\n"
    )


def _robot_arg(text: str) -> tuple[str, list[str]]:
    user, _, ids = text.partition(":")
    return user, ids.split(",") if ids else [user]


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "acl",
        help="write a router ACL (default deny) for viewer/operator/robot/daemon users",
        description="Print zenoh's access_control object for `hsoc router --acl`, one zenoh "
        "usrpwd user per role (docs/SECURITY.md, Roles). Each option is repeatable.",
    )
    p.add_argument(
        "--viewer",
        action="append",
        default=[],
        metavar="USER",
        help="reads everything, acts on nothing",
    )
    p.add_argument(
        "--operator",
        action="append",
        default=[],
        metavar="USER",
        help="a viewer that commands robots as USER or USER.x and starts runs",
    )
    p.add_argument(
        "--dashboard",
        action="append",
        default=[],
        metavar="USER",
        help="an `hsoc web` process: an operator whose teleop clients are USER.x",
    )
    p.add_argument(
        "--robot",
        action="append",
        default=[],
        metavar="USER[:ID,...]",
        help="a robot server serving robot ids ID (default: the id USER)",
    )
    p.add_argument(
        "--daemon",
        action="append",
        default=[],
        metavar="USER",
        help="a runs daemon named USER (`hsoc daemon --name USER`)",
    )
    p.add_argument(
        "-o",
        "--output",
        default=None,
        metavar="FILE",
        help="write FILE instead of printing (default: print)",
    )
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    roles = Roles(
        viewers=args.viewer,
        operators=args.operator,
        dashboards=args.dashboard,
        robots=dict(_robot_arg(r) for r in args.robot),
        daemons=args.daemon,
    )
    try:
        text = render(roles, command_line(roles))
    except ValueError as e:
        raise SystemExit(f"hsoc acl: {e}") from None
    if args.output:
        with open(args.output, "w", encoding="utf-8") as f:
            f.write(text)
    else:
        print(text, end="")
    return 0


def command_line(roles: Roles) -> str:
    """The ``hsoc acl`` command that makes ``roles``' file."""
    parts = ["hsoc acl"]
    parts += [f"--viewer {u}" for u in roles.viewers]
    parts += [f"--operator {u}" for u in roles.operators]
    parts += [f"--dashboard {u}" for u in roles.dashboards]
    parts += [
        f"--robot {u}" + ("" if ids == [u] else ":" + ",".join(ids))
        for u, ids in roles.robots.items()
    ]
    parts += [f"--daemon {u}" for u in roles.daemons]
    return " ".join(parts)
