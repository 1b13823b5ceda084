"""Zenoh key expressions: the one place that spells them (and how their puts are sent).

Robot ids and client names become one key chunk each, so they may not contain ``/``, ``*``, ``$``,
``?``, ``#`` or whitespace, and may not start with ``@``.
"""

from __future__ import annotations

import re

PREFIX = "hsoc"
#: zenoh "express" (send each message at once, no batching) for every put on these keys:
#: measured slower here, both per put (10-30 us against 1-2 us) and for the lockstep loop, so
#: off. See docs/PERFORMANCE.md.
EXPRESS = False
_ID = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")


def check_id(name: str, what: str = "robot id") -> str:
    """Return ``name`` if it is usable as one key chunk, else raise ValueError saying why."""
    if not _ID.fullmatch(name):
        raise ValueError(
            f"{what} {name!r} must be 1-64 characters of letters, digits, '_', '-' or '.'"
        )
    return name


def robot(rid: str) -> str:
    return f"{PREFIX}/robot/{check_id(rid)}"


def sip(rid: str) -> str:
    return f"{robot(rid)}/sip"


def ranges(rid: str, device: str = "*") -> str:
    return f"{robot(rid)}/ranges/{device}"


def event(rid: str) -> str:
    return f"{robot(rid)}/event"


def cmd(rid: str, client: str = "*") -> str:
    """Where ``client`` sends its commands to a robot: one key per sender, so that the server
    knows who sent a command from the key, and a router's ACL can let each user publish on its
    own key only (docs/SECURITY.md). ``"*"``: every client's (the server subscribes there)."""
    return f"{robot(rid)}/cmd/{client if client == '*' else check_id(client, 'client name')}"


def estop(rid: str, client: str = "*") -> str:
    """Where ``client`` E-stops a robot: a put of anything. A key of its own, apart from the
    commands: the server never queues it behind them (a flood of commands cannot hold an E-stop
    back), and a router's ACL can grant stopping apart from driving. ``"*"``: everyone's."""
    return f"{robot(rid)}/estop/{client if client == '*' else check_id(client, 'client name')}"


def info(rid: str) -> str:
    return f"{robot(rid)}/info"


def world(rid: str) -> str:
    return f"{robot(rid)}/world"


def stats(rid: str) -> str:
    """Queryable: the server's counters (commands, bad packets, refusals, latency)."""
    return f"{robot(rid)}/stats"


def stats_reset(rid: str) -> str:
    """Queryable: answers as :func:`stats` does, then starts new latency and lateness windows.
    A key of its own (not a parameter) so that a router's ACL can grant it apart from reading."""
    return f"{robot(rid)}/stats/reset"


def alive(rid: str) -> str:
    """Liveliness token of a robot server."""
    return f"@{PREFIX}/robot/{check_id(rid)}"


ALL_ROBOTS_ALIVE = f"@{PREFIX}/robot/*"


def control(rid: str, client: str = "*") -> str:
    """Liveliness token of a client that has taken control of a robot (kept until it closes).

    When the token of the client holding control vanishes, the server stops the robot and
    releases control.
    """
    c = client if client == "*" else check_id(client, "client name")
    return f"@{PREFIX}/robot/{check_id(rid)}/control/{c}"


def client(name: str) -> str:
    return f"{PREFIX}/client/{check_id(name, 'client name')}"


def client_alive(name: str = "*") -> str:
    n = name if name == "*" else check_id(name, "client name")
    return f"@{PREFIX}/client/{n}"


def robot_id_of(key: str) -> str | None:
    """The robot id in a robot key or liveliness key, or None."""
    parts = key.split("/")
    if len(parts) >= 3 and parts[0] in (PREFIX, "@" + PREFIX) and parts[1] == "robot":
        return parts[2]
    return None


# ---------------------------------------------------------------- the client daemon (RUNS.md)


def client_status(name: str) -> str:
    """Queryable: the daemon's name, robots and running runs (ClientStatus)."""
    return f"{client(name)}/status"


def run_start(name: str) -> str:
    """Queryable: RunRequest -> RunStarted, or a RunError reply."""
    return f"{client(name)}/run/start"


def run_stop(name: str) -> str:
    """Queryable: RunStop -> RunStopped, or a RunError reply."""
    return f"{client(name)}/run/stop"


def run_changed(name: str = "*") -> str:
    """Publication: a RunSummary each time a run starts or ends."""
    n = name if name == "*" else check_id(name, "client name")
    return f"{PREFIX}/client/{n}/run/changed"


def runs(name: str) -> str:
    """Queryable: RunQuery (optional) -> RunList."""
    return f"{client(name)}/runs"


def run_record(name: str, run_id: str = "*") -> str:
    """Queryable: the full RunRecord of one run."""
    r = run_id if run_id == "*" else check_id(run_id, "run id")
    return f"{client(name)}/runs/{r}"


def run_state(name: str, run_id: str = "*") -> str:
    """Queryable: the learned-state file bytes of one run (controller/state.py format)."""
    return f"{run_record(name, run_id)}/state"


def run_mcap(name: str, run_id: str = "*") -> str:
    """Queryable: the run's record as an MCAP file (client/mcap_export.py; Foxglove opens it)."""
    return f"{run_record(name, run_id)}/mcap"


def telemetry(name: str = "*") -> str:
    """Publication: Telemetry of the runs of one client (``*``: of every client)."""
    n = name if name == "*" else check_id(name, "client name")
    return f"{PREFIX}/client/{n}/telemetry"


def plan(name: str = "*") -> str:
    """Publication: the planning layer's map and path of one client's runs (protocol.plan)."""
    n = name if name == "*" else check_id(name, "client name")
    return f"{PREFIX}/client/{n}/plan"
