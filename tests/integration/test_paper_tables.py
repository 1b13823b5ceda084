"""The paper's Tables I and II, over real zenoh between a server process and a client process.

Lockstep clock, so the runs are deterministic and as fast as the loop allows.
"""

from __future__ import annotations

import pytest
from zenoh_helpers import free_port, run_client, start_server, stop

CONFIGS = [(ranger, model) for model in ("ideal", "realistic") for ranger in ("laser", "sonar")]


@pytest.fixture
def server(request: pytest.FixtureRequest) -> object:
    world, ranger, model = request.param
    port = free_port()
    proc = start_server(
        port, "--world", world, "--ranger", ranger, "--model", model, "--clock", "lockstep"
    )
    yield port
    _out, err = stop(proc)
    assert proc.returncode == 0, err


@pytest.mark.parametrize("server", [("open", "laser", "ideal")], indirect=True)
def test_ts_captures_in_open_world(server: int) -> None:
    r = run_client(server, "--controller", "ts", "--steps", "3000")
    assert r["targets_total"] and r["captures"] == r["targets_total"]
    assert r["collisions"] == 0
    assert r["done"] is True


@pytest.mark.parametrize(
    "server", [("table1", ranger, model) for ranger, model in CONFIGS], indirect=True
)
def test_oa_explores_5000_steps_without_collision(server: int) -> None:
    """Table I: OA alone never collides (ideal and realistic models, laser and sonars)."""
    r = run_client(server, "--controller", "oa", "--steps", "5000", "--keep-going")
    assert r["steps"] == 5000
    assert r["collisions"] == 0


@pytest.mark.parametrize(
    "server", [("table2", ranger, model) for ranger, model in CONFIGS], indirect=True
)
def test_ts_blocked_by_obstacle_collides_and_never_captures(server: int) -> None:
    """Table II: with an obstacle between robot and target, TS alone collides and captures 0."""
    r = run_client(server, "--controller", "ts", "--steps", "1500")
    assert r["captures"] == 0
    assert r["collisions"] >= 1
