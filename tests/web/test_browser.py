"""End to end in a real headless Chromium (Debian's /usr/bin/chromium, driven by Playwright):
``hsoc up`` (simulator + runs daemon + dashboard in one process) -> open the dashboard -> the
simulated robot is listed -> log in as an operator -> start a CM run -> the robot moves and the
counters rise -> stop it -> find it in the history with its learning curve.

Set ``HSOC_WEB_SCREENSHOT=path.png`` to keep a screenshot of the live view (docs/img/dashboard.png
is made so).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from typing import Any

import pytest
from web_helpers import wait_for
from zenoh_helpers import ROOT, endpoint, free_port, hsoc_cmd, stop

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
TOKEN = "e2e-operator-token-42"

pytestmark = [
    pytest.mark.timeout(240),
    pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} is not installed"),
]


@pytest.fixture(scope="module")
def up(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """``hsoc up --no-run`` on free ports, realtime 10 Hz, table3 (its default); its URL."""
    data = tmp_path_factory.mktemp("e2e-history")
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "HSOC_WEB_TOKENS": f"alice:{TOKEN}"}
    args = ["up", "--no-run", "--world", "table3", "--data-dir", str(data)]
    args += ["--listen", endpoint(free_port()), "--web-port", str(free_port())]
    proc = subprocess.Popen(
        hsoc_cmd(*args),
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        url = None
        assert proc.stdout is not None
        for _ in range(10):
            line = proc.stdout.readline()
            m = re.search(r"dashboard (http://\S+?)/ ", line)
            if m:
                url = m.group(1)
                break
        assert url, "hsoc up printed no dashboard URL"
        yield {"url": url, "proc": proc}
    finally:
        _, err = stop(proc)
        assert proc.returncode == 0, err[-2000:]


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    playwright = pytest.importorskip("playwright.sync_api")
    profile = tempfile.mkdtemp(prefix="hsoc-chromium-")
    with playwright.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()
            shutil.rmtree(profile, ignore_errors=True)


def _num(page: Any, sel: str) -> int:
    text = page.text_content(sel) or ""
    return int(text) if text.strip().isdigit() else -1


def test_the_page_runs_under_its_content_security_policy(up: dict[str, Any], browser: Any) -> None:
    """The other tests let Playwright evaluate strings in the page (``bypass_csp``); this one
    keeps the dashboard's policy: its own scripts, styles and WebSocket only, no eval, no
    framing. The page must list the robot and stream its steps without one violation."""
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    console: list[str] = []
    page.on("console", lambda m: console.append(m.text))
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    resp = page.goto(up["url"] + "/")
    assert resp is not None
    headers = resp.headers
    assert "frame-ancestors 'none'" in headers.get("content-security-policy", "")
    assert headers.get("x-frame-options") == "DENY"
    page.wait_for_selector("#robots li[data-robot=r1]", timeout=20_000)
    first = wait_for(lambda: _num(page, "#counter-step") >= 0 or None, 20, "a step")
    assert first
    step0 = _num(page, "#counter-step")
    wait_for(lambda: _num(page, "#counter-step") > step0 + 5, 20, "the steps to stream")
    violations = [c for c in console if "Content Security Policy" in c]
    assert not violations and not errors, (violations, errors)
    page.close()


def test_dashboard_end_to_end(up: dict[str, Any], browser: Any) -> None:
    page = browser.new_page(viewport={"width": 1400, "height": 1000}, bypass_csp=True)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(up["url"] + "/")

    # the simulated robot is listed, and its live view runs (viewers need no token)
    page.wait_for_selector("#robots li[data-robot=r1]", timeout=20_000)
    assert "sim" in (page.text_content("#robots li[data-robot=r1]") or "")
    page.wait_for_function("document.querySelector('#counter-step').textContent !== '–'")
    assert page.text_content("#whoami") == "viewer"

    # a viewer cannot start a run: the server says so (the page greys the form out)
    refused = page.evaluate(
        "fetch('/api/runs', {method: 'POST', headers: {'Content-Type': 'application/json'},"
        " body: JSON.stringify({robot: 'r1'})}).then(r => r.status)"
    )
    assert refused == 401

    # log in as an operator
    page.fill("#login-token", TOKEN)
    page.click("#login-btn")
    page.wait_for_function("document.querySelector('#whoami').textContent === 'operator alice'")
    page.wait_for_selector("#daemons li[data-daemon]", timeout=20_000)

    # start a CM run
    page.select_option("#run-controller", "cm")
    page.fill("#run-steps", "3000")
    page.fill("#run-seed", "7")
    page.click("#run-start")
    page.wait_for_function(
        "document.querySelector('#counter-run').textContent.startsWith('cm running')",
        timeout=20_000,
    )
    run_id = re.search(r"\((\S+)\)", page.text_content("#counter-run") or "")
    assert run_id, page.text_content("#counter-run")

    # the robot moves and the counters rise
    pose0 = page.evaluate("[app.view.live.sip.x, app.view.live.sip.y]")
    step0 = _num(page, "#counter-step")
    trail0 = page.evaluate("app.view.trail.length")
    wait_for(lambda: _num(page, "#counter-step") >= step0 + 30, 30, "the step counter to rise")
    pose1 = page.evaluate("[app.view.live.sip.x, app.view.live.sip.y]")
    moved = ((pose1[0] - pose0[0]) ** 2 + (pose1[1] - pose0[1]) ** 2) ** 0.5
    assert moved > 0.3, f"the robot moved only {moved:.2f} m"
    assert page.evaluate("app.view.trail.length") > trail0
    # the controller's own plots, as the cm declares them (telemetry_plots), drawn as they come
    outputs = '#controller-plots canvas[data-plot="Module outputs"]'
    wait_for(lambda: int(page.get_attribute(outputs, "data-points") or 0) > 10, 20, "y plots")
    neurons = '#controller-plots canvas[data-plot="Neurons"]'
    assert int(page.get_attribute(neurons, "data-points") or 0) > 0
    assert page.locator("#controller-plots canvas").count() == 3
    # ... and a learning event (a collision or a capture) comes, so the run has a learning curve
    wait_for(
        lambda: _num(page, "#counter-collisions") + _num(page, "#counter-captures") >= 1,
        120,
        "a collision or a capture",
    )
    # the CM's counters (its near misses: the virtual bumper) as it reports them, live
    near = '#controller-values dd[data-key="near_misses"]'
    wait_for(lambda: (page.text_content(near) or "").isdigit(), 20, "near misses")
    assert page.text_content("#controller-name") == "cm"
    fps = float(page.text_content("#counter-fps") or 0)
    assert 3 <= fps <= 15, f"live view at {fps} frames/s"
    shot = os.environ.get("HSOC_WEB_SCREENSHOT")
    if shot:
        page.wait_for_timeout(15_000)  # a longer trail for the picture
        page.screenshot(path=shot, full_page=True)

    # stop it
    page.click("#run-stop")
    page.wait_for_function(
        "document.querySelector('#counter-holder').textContent === 'free'", timeout=20_000
    )

    # find it in the history with its learning curve
    page.click("#tab-history")
    row = f"#history-table tr[data-run='{run_id.group(1)}']"
    page.wait_for_selector(row, timeout=20_000)
    cells = page.locator(f"{row} td").all_text_contents()
    assert "cm" in cells and "stopped" in cells, cells
    page.click(row)
    page.wait_for_selector("#run-detail:not([hidden])")
    page.wait_for_function("Number(document.querySelector('#detail-curve').dataset.points) > 1")
    page.wait_for_function("Number(document.querySelector('#detail-traj').dataset.points) > 5")
    href = page.get_attribute("#detail-download", "href") or ""
    assert href.endswith(f"/api/runs/{run_id.group(1)}/record.json")
    record = page.evaluate(f"fetch('{href}').then(r => r.json())")
    assert record["run_id"] == run_id.group(1) and record["controller"] == "cm"
    assert record["status"] == "stopped" and record["trajectory"]
    # the plotted learning curve is the record's: the origin and one point per learning event
    assert record["curve"], "a run with a collision or capture has a learning curve"
    assert int(page.get_attribute("#detail-curve", "data-points") or 0) == 1 + len(record["curve"])
    assert not errors, errors
    page.close()


def test_one_time_login_link_and_teleop_in_the_browser(up: dict[str, Any], browser: Any) -> None:
    """A fresh page logs in through the token in the URL, takes control, drives with the keyboard
    and releases; releasing the key stops the robot."""
    page = browser.new_page(viewport={"width": 1200, "height": 900}, bypass_csp=True)
    page.goto(f"{up['url']}/?token={TOKEN}")
    page.wait_for_function("document.querySelector('#whoami').textContent === 'operator alice'")
    assert "token" not in page.url, "the token is removed from the address bar"
    page.wait_for_selector("#robots li[data-robot=r1]", timeout=20_000)
    page.wait_for_function(
        "document.querySelector('#counter-holder').textContent === 'free'", timeout=20_000
    )
    page.click("#teleop-take")
    page.wait_for_function(
        "document.querySelector('#counter-holder').textContent === 'web.alice'", timeout=10_000
    )
    page.focus("#map")
    # forward; or backward if the last run left the robot against an obstacle in front
    for key in ("ArrowUp", "ArrowDown"):
        page.keyboard.down(key)
        try:
            wait_for(lambda: abs(page.evaluate("app.view.live.sip.v")) > 0.1, 5, "driving")
            break
        except AssertionError:
            page.keyboard.up(key)
    else:
        raise AssertionError("the robot did not drive forward nor backward")
    page.keyboard.up(key)
    wait_for(lambda: abs(page.evaluate("app.view.live.sip.v")) < 1e-6, 10, "stop on release")
    page.click("#teleop-release")
    page.wait_for_function(
        "document.querySelector('#counter-holder').textContent === 'free'", timeout=10_000
    )
    page.close()


def test_a_planned_run_draws_its_map_and_path_and_records_them(
    up: dict[str, Any], browser: Any
) -> None:
    """A run started with the gradient planner: the live view draws the map the client builds
    (occupied cells) and the planned path; the run's record keeps plan events with the map."""
    page = browser.new_page(viewport={"width": 1200, "height": 900}, bypass_csp=True)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{up['url']}/?token={TOKEN}")
    page.wait_for_function("document.querySelector('#whoami').textContent === 'operator alice'")
    page.wait_for_selector("#daemons li[data-daemon]", timeout=20_000)
    page.wait_for_function(
        "document.querySelector('#counter-holder').textContent === 'free'", timeout=20_000
    )
    page.select_option("#run-controller", "cm")
    page.select_option("#run-planner", "gradient")
    page.fill("#run-steps", "3000")
    page.click("#run-start")
    page.wait_for_function(
        "document.querySelector('#counter-run').textContent.startsWith('cm+gradient running')",
        timeout=20_000,
    )
    run_id = re.search(r"\((\S+)\)", page.text_content("#counter-run") or "")
    assert run_id
    # the map layer: occupied cells from the scans, a path of several points, drawn
    page.wait_for_function(
        "Number(document.querySelector('#map').dataset.planCells) > 20"
        " && Number(document.querySelector('#map').dataset.planPath) > 1",
        timeout=30_000,
    )
    assert page.evaluate("plan.image !== null && plan.image.width === plan.data.width")
    page.click("#run-stop")
    page.wait_for_function(
        "document.querySelector('#counter-holder').textContent === 'free'", timeout=20_000
    )
    record = page.evaluate(f"fetch('/api/runs/{run_id.group(1)}/record.json').then(r => r.json())")
    plans = [e for e in record["events"] if e["kind"] == "plan"]
    assert plans and all(len(e["data"]["path"]) >= 1 for e in plans[:-1]), plans[:2]
    assert "map" in plans[0]["data"] and "map" in plans[-1]["data"]  # the first and the last
    assert record["controller"] == "cm+gradient"
    assert not errors, errors
    page.close()
