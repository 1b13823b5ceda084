"""Schemathesis against the app's own OpenAPI schema: no request, however odd, gets a 5xx.

The app is served by a real uvicorn on a loopback port, connected to a real simulator and runs
daemon, and every generated request goes over HTTP, as a viewer and as an operator (so the fuzzer
also reaches teleop and run control with valid credentials).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from web_helpers import AUTH, Stack, serve, wait_for

from hsoc.web.app import create_app
from hsoc.web.settings import Settings

pytestmark = pytest.mark.timeout(600)

schema = schemathesis.openapi.from_dict(create_app(Settings()).openapi())


@pytest.fixture(scope="module")
def base_url(stack: Stack) -> Iterator[str]:
    """The app under uvicorn, with r1 and the runs daemon seen."""
    import httpx2

    with serve(create_app(stack.settings())) as url:

        def ready() -> bool:
            robots: list[dict[str, Any]] = httpx2.get(f"{url}/api/robots").json()
            daemons = httpx2.get(f"{url}/api/health").json()["daemons"]
            return any(r["id"] == "r1" and r["info"] for r in robots) and bool(daemons)

        wait_for(ready, 60, "r1 and the runs daemon seen by the app")
        yield url


@schema.parametrize()
@settings(
    max_examples=12,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    derandomize=True,
)
def test_viewer_requests_never_get_a_5xx(case: Any, base_url: str) -> None:
    case.call_and_validate(base_url=base_url, checks=[not_a_server_error], timeout=30)


@schema.parametrize()
@settings(
    max_examples=12,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    derandomize=True,
)
def test_operator_requests_never_get_a_5xx(case: Any, base_url: str) -> None:
    case.call_and_validate(base_url=base_url, headers=AUTH, checks=[not_a_server_error], timeout=30)
    time.sleep(0.01)
