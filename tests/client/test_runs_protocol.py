"""The run interface's packets: round trips, and bad input refused naming the field."""

from __future__ import annotations

import msgpack
import pytest

from hsoc.controller import registry
from hsoc.protocol import ProtocolError
from hsoc.protocol.runs import (
    PLANNERS,
    ActiveRun,
    ClientStatus,
    RunError,
    RunEvent,
    RunList,
    RunPacket,
    RunQuery,
    RunRecord,
    RunRequest,
    RunStarted,
    RunStop,
    RunStopped,
    RunSummary,
    Telemetry,
    decode_run,
    encode_run,
    field_of,
)


def _summary() -> RunSummary:
    return RunSummary(
        run_id="20261214T105230-3f2a9c1e",
        robot="r1",
        controller="cm",
        status="finished",
        source="cli",
        client="ctl",
        world="table1",
        model="realistic",
        ranger="sonar",
        seed=4,
        budget=300,
        learning=True,
        started=1.5,
        ended=2.5,
        steps=300,
        captures=2,
        collisions=5,
        targets_total=4,
        has_state=True,
    )


@pytest.mark.parametrize(
    "packet",
    [
        RunRequest(robot="r1"),
        RunRequest(
            robot="r2",
            controller="oa",
            world="table2",
            model="realistic",
            ranger="sonar",
            seed=None,
            steps=0,
            learning=False,
            initial_state="20261214T105230-3f2a9c1e",
            operator="ann",
            until_done=False,
        ),
        RunRequest(robot="r1", controller="cm", planner="gradient"),
        RunStarted(run_id="x-1", robot="r1"),
        RunStop(run_id="x-1"),
        RunStop(robot="r1"),
        RunStopped(run_id="x-1", status="stopped"),
        RunQuery(),
        RunQuery(robot="r1", controller="cm", status="failed", source="cli", limit=5, offset=10),
        _summary(),
        RunList(runs=[_summary()], total=9, limit=1, offset=0),
        RunRecord(
            summary=_summary(),
            events=[
                RunEvent(3, 0.3, "collision", (1.0, 2.0, 0.1), {"n": 1}),
                RunEvent(4, 0.4, "x"),
            ],
            curve=[(3, 0, 1)],
            trajectory=[(0, 1.0, 2.0, 0.0)],
            pauses=[(10.0, 12.5), (20.0, None)],
            metrics={"refused": 0, "controller": {"n_OD": 3.0}},
        ),
        Telemetry(
            "x-1",
            "r1",
            "running",
            10,
            1,
            2,
            pose=(1.0, 2.0, 3.0),
            values={"y_OD": 0.5, "n_OD": 7.0, "near_misses": 4.0},
            plots={"outputs": ["y_OD"], "neurons": ["n_OD"]},
            counters=["n_OD", "near_misses"],
        ),
        ClientStatus("ctl", ["r1", "r2"], [ActiveRun("x-1", "r1", "cm", 10, 1, 2)], "/d", 1, "e"),
        RunError("robot 'r9' is unknown", "unknown_robot", "robot"),
    ],
)
def test_round_trip(packet: RunPacket) -> None:
    assert decode_run(encode_run(packet), type(packet)) == packet


def _req(**fields: object) -> bytes:
    return msgpack.packb({"v": 1, "type": "run_request", "robot": "r1", **fields})


@pytest.mark.parametrize(
    ("fields", "field", "words"),
    [
        ({"steps": -1}, "steps", "must be >= 0"),
        ({"steps": 10**9}, "steps", "must be <="),
        ({"steps": "many"}, "steps", "must be an integer"),
        ({"controller": "tele/pathy"}, "controller", "is invalid"),
        ({"planner": "astar"}, "planner", "not one of"),
        ({"model": "cartoon"}, "model", "not one of"),
        ({"ranger": "radar"}, "ranger", "not one of"),
        ({"world": "../etc/passwd"}, "world", "is invalid"),
        ({"robot": "r/1"}, "robot", "is invalid"),
        ({"robot": 7}, "robot", "must be a string"),
        ({"seed": -2}, "seed", "must be >= 0"),
        ({"learning": "yes"}, "learning", "true or false"),
        ({"initial_state": "a b"}, "initial_state", "is invalid"),
        ({"operator": "x" * 500}, "operator", "longer than"),
    ],
)
def test_a_bad_request_names_its_field(fields: dict[str, object], field: str, words: str) -> None:
    with pytest.raises(ProtocolError, match=words) as e:
        decode_run(_req(**fields), RunRequest)
    assert field_of(e.value) == field


def test_malformed_payloads_are_protocol_errors() -> None:
    for data in (b"\xc1garbage", msgpack.packb([1, 2]), msgpack.packb({"v": 9, "type": "x"})):
        with pytest.raises(ProtocolError):
            decode_run(data, RunRequest)
    with pytest.raises(ProtocolError, match="expected a run_request packet"):
        decode_run(encode_run(RunStop(run_id="a")), RunRequest)
    with pytest.raises(ProtocolError, match="'robot' is missing"):
        decode_run(msgpack.packb({"v": 1, "type": "run_request"}), RunRequest)


def test_empty_payloads_take_the_defaults_where_there_are_any() -> None:
    assert decode_run(None, RunQuery) == RunQuery()
    assert decode_run(b"", RunQuery) == RunQuery()
    with pytest.raises(ProtocolError, match="give run_id or robot"):
        decode_run(b"", RunStop)
    with pytest.raises(ProtocolError, match="limit"):
        decode_run(msgpack.packb({"v": 1, "type": "run_query", "limit": 0}), RunQuery)


def test_the_planner_list_is_the_registrys_and_the_dashboards() -> None:
    from typing import get_args

    from hsoc.web.models import Planner

    assert PLANNERS == ("none", *registry.PLANNERS) == get_args(Planner)


def test_a_request_without_a_planner_has_none() -> None:
    """Requests of before the planner field decode as they did: no planner."""
    assert decode_run(_req(), RunRequest).planner == "none"


def _tel(**fields: object) -> bytes:
    base = {"v": 1, "type": "telemetry", "run_id": "x-1", "robot": "r1", "status": "running"}
    return msgpack.packb({**base, "step": 1, "captures": 0, "collisions": 0, **fields})


@pytest.mark.parametrize(
    ("fields", "words"),
    [
        ({"values": {"y": float("nan")}}, "finite number"),
        ({"values": {"y": "high"}}, "finite number"),
        ({"values": {f"v{i}": 1.0 for i in range(65)}}, "at most 64 values"),
        ({"values": {"x" * 41: 1.0}}, "1 to 40 characters"),
        ({"values": [1.0]}, "must be a map"),
        ({"plots": {"a": "y_OD"}}, "at most 8 names"),
        ({"plots": {f"p{i}": [] for i in range(9)}}, "at most 8 plots"),
        ({"counters": ["n", 3]}, "printable names"),
        ({"client": "c" * 201}, "longer than 200"),  # every viewer gets it in every frame
    ],
)
def test_bad_telemetry_values_are_refused_by_name(fields: dict[str, object], words: str) -> None:
    with pytest.raises(ProtocolError, match=words):
        decode_run(_tel(**fields), Telemetry)


def test_telemetry_from_a_sender_without_values_decodes_empty() -> None:
    t = decode_run(_tel(), Telemetry)
    assert (t.values, t.plots, t.counters) == ({}, {}, [])
