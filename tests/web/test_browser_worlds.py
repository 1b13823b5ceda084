"""Worlds from other tools' files in the dashboard, end to end in a real headless Chromium
(Debian's /usr/bin/chromium, driven by Playwright), one ``hsoc up`` per format: a BARN Gazebo
world as shipped, a map_server YAML + PGM and an ARIA ``.map`` (tests/web/world_files.py).

For each: ``hsoc up --no-run --world FILE --worlds-dir DIR`` -> the robot is listed in that world
-> the world the page holds is the loader's (name, size, obstacle count, start, goal) and the one
the API serves, and the map DRAWS it: the canvas is obstacle grey inside every obstacle, white in
the free space, empty outside the world's bounds -> an operator starts a run from the run form
without naming a world (the server's current one) -> the robot drives and the steps rise -> stop
-> the operator picks the next format's file from the form's world files (the daemon's worlds
folder) -> the map shows that world and the robot drives in it -> stop.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from web_helpers import wait_for
from world_files import BARN_GOAL, BARN_START, write_worlds
from zenoh_helpers import ROOT, endpoint, free_port, hsoc_cmd, stop

from hsoc.server.sim import World, load_world

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run"]
TOKEN = "e2e-worlds-token-42"
#: Realtime at 4x (40 cycles/s): a run's first steps and metres come quickly.
SPEEDUP = "4"
#: How far (m) and how many steps the robot must go for "it drives".
MOVED_M = 0.3
STEPS = 30
#: The page's map colours (web/static/app.js: map.draw), as canvas RGBA.
OBSTACLE = [156, 163, 175, 255]  # #9ca3af
FREE = [255, 255, 255, 255]  # the world's floor
OUTSIDE = [0, 0, 0, 0]  # nothing drawn
#: Pixels between a sampled point and any edge (a stroke covers 0.5 px each side of an edge, and
#: the pixel read may lie 1 px from the point); a BARN cylinder's square is 4.9 px wide.
EDGE_PX = 2.0
#: The inside test's ring, as a fraction of EDGE_PX (under 1: clear of the edge itself).
RING = 0.9
#: Keep samples this far (m) from what the page draws over the floor: the robot (its disc and
#: heading line, ~0.4 m), the targets (their circle and number) and the line between them.
ROBOT_KEEP_M = 0.7
TARGET_KEEP_M = 0.7
LINE_KEEP_M = 0.15
#: A drag of the map (CSS px, right and up): within the 16 px the fitted world leaves free at
#: the canvas's edges, so that every sample stays on the canvas.
PAN_PX = (7, -5)
#: Obstacles that must be sampled (the rest lie under the robot or a target), and floor points.
SAMPLED = 0.8
MIN_FLOOR = 10
#: Free-space samples: a grid of this pitch (m), kept where the floor is clear this far (m).
FREE_PITCH_M = 0.5
FREE_CLEAR_M = 0.15

pytestmark = [
    pytest.mark.timeout(240),
    pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} is not installed"),
]


@dataclass(frozen=True)
class Case:
    """One format: its file in the worlds folder, the extra ``hsoc up`` options, and the file
    the operator picks next from the dashboard."""

    fmt: str
    file: str
    args: tuple[str, ...]
    task: dict[str, Any]
    next_file: str


CASES = [
    Case(
        "barn",
        "world_0.world.gz",
        (f"--start={','.join(map(str, BARN_START))}", f"--goal={','.join(map(str, BARN_GOAL))}"),
        {"start": BARN_START, "goal": BARN_GOAL},
        "room.yaml",
    ),
    Case("mapserver", "room.yaml", (), {}, "lab.map"),
    Case("aria", "lab.map", (), {}, "world_0.world.gz"),
]


@dataclass
class Up:
    case: Case
    url: str
    world: World  # what the loader makes of the file, in this process
    worlds: Path


@pytest.fixture(scope="module")
def worlds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("worlds")
    write_worlds(d)
    return d


@pytest.fixture(scope="module", params=CASES, ids=[c.fmt for c in CASES])
def up(
    request: pytest.FixtureRequest, worlds: Path, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Up]:
    """``hsoc up --no-run --world FILE --worlds-dir DIR`` on free ports; its URL."""
    case: Case = request.param
    path = worlds / case.file
    data = tmp_path_factory.mktemp(f"history-{case.fmt}")
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "HSOC_WEB_TOKENS": f"alice:{TOKEN}"}
    args = ["up", "--no-run", "--world", str(path), *case.args, "--worlds-dir", str(worlds)]
    args += ["--speedup", SPEEDUP, "--data-dir", str(data)]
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
            m = re.search(r"dashboard (http://\S+?)/ ", proc.stdout.readline())
            if m:
                url = m.group(1)
                break
        assert url, "hsoc up printed no dashboard URL"
        yield Up(case, url, load_world(path, **case.task), worlds)
    finally:
        _, err = stop(proc)
        assert proc.returncode == 0, err[-2000:]


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    playwright = pytest.importorskip("playwright.sync_api")
    with playwright.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


# ------------------------------------------------------------------ what the map must show


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (m) of points ``p`` (n, 2) to the segment a-b."""
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    d: np.ndarray = np.linalg.norm(p - (a + t[:, None] * ab), axis=1)
    return d


def _unobscured(w: World, pts: np.ndarray) -> np.ndarray:
    """Which points (n, 2) the page draws nothing over before a run: away from the robot, the
    targets and the dashed line from the robot to its target."""
    start = np.array(w.robot_start[:2])
    ok = np.linalg.norm(pts - start, axis=1) > ROBOT_KEEP_M
    for t in w.targets:
        ok &= np.linalg.norm(pts - np.array(t), axis=1) > w.target_radius + TARGET_KEEP_M
    if w.targets:
        ok &= _seg_dist(pts, start, np.array(w.targets[0])) > LINE_KEEP_M
    return ok


def obstacle_samples(w: World, scale: float) -> tuple[list[list[float]], list[list[float]]]:
    """Points in the obstacles where nothing else is drawn, one per obstacle: ``deep`` ones
    EDGE_PX inside (at the page's ``scale``, px per m), and for an obstacle too thin for that (an
    ARIA line is 2 cm: one pixel) ``thin`` ones on its middle line."""
    d = EDGE_PX / scale
    r = RING * d  # strictly inside for a candidate d from an edge
    ring = np.array([[0, 0], [r, 0], [-r, 0], [0, r], [0, -r], [r, r], [-r, -r], [r, -r], [-r, r]])
    deep: list[list[float]] = []
    thin: list[list[float]] = []
    for poly in w.obstacles:
        p = np.asarray(poly, dtype=float)
        (x0, y0), (x1, y1) = p.min(axis=0), p.max(axis=0)

        def axis(lo: float, hi: float) -> np.ndarray:
            if hi - lo < 2 * d:
                return np.array([(lo + hi) / 2])
            # an odd count, so that the middle of a one-cell-wide bar is a candidate
            return np.linspace(lo + d, hi - d, 2 * int((hi - lo) / d) + 1)

        cand = np.stack(np.meshgrid(axis(x0, x1), axis(y0, y1)), axis=-1).reshape(-1, 2)
        cand = cand[_unobscured(w, cand) & ~w.free(cand, 0.0)]
        if not len(cand):
            continue
        if x1 - x0 < 2 * d or y1 - y0 < 2 * d:
            thin.append(cand[len(cand) // 2].tolist())
            continue
        around = (cand[:, None, :] + ring[None, :, :]).reshape(-1, 2)
        inside = (~w.free(around, 0.0)).reshape(len(cand), len(ring)).all(axis=1)
        if inside.any():
            deep.append(cand[np.argmax(inside)].tolist())
    return deep, thin


def free_samples(w: World) -> list[list[float]]:
    """Grid points of the floor, clear of obstacles and of what the page draws over it."""
    xs = np.arange(FREE_PITCH_M / 2, w.size[0], FREE_PITCH_M)
    ys = np.arange(FREE_PITCH_M / 2, w.size[1], FREE_PITCH_M)
    pts = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    keep = w.free(pts, FREE_CLEAR_M) & _unobscured(w, pts)
    out: list[list[float]] = pts[keep].tolist()
    return out


#: Draw the map now and read the canvas's RGBA at world points [[x, y], ...] and, in pixels
#: from the world's bounds, just outside each of its four sides.
PIXELS_JS = """(pts) => {
  map.draw();
  const c = map.ctx, w = app.view.world.size;
  const at = (X, Y) => Array.from(c.getImageData(Math.floor(X), Math.floor(Y), 1, 1).data);
  const out = 6;
  return {
    points: pts.map(([x, y]) => at(map.X(x), map.Y(y))),
    outside: [at(map.X(0) - out, map.Y(w[1] / 2)), at(map.X(w[0]) + out, map.Y(w[1] / 2)),
              at(map.X(w[0] / 2), map.Y(0) + out), at(map.X(w[0] / 2), map.Y(w[1]) - out)],
  };
}"""


def check_page_world(page: Any, w: World) -> None:
    """The world the page holds is the loader's and the API's."""
    held = page.evaluate("app.view.world")
    served = page.evaluate("fetch('/api/robots/r1/world').then(r => r.json())")
    for got in (held, served):
        assert got["name"] == w.name
        assert got["size"] == pytest.approx(list(w.size), abs=1e-6)
        assert len(got["obstacles"]) == len(w.obstacles)
        assert got["robot_start"] == pytest.approx(list(w.robot_start), abs=1e-6)
        targets = np.asarray(got["targets"], dtype=float).reshape(-1, 2)
        assert targets == pytest.approx(np.asarray(w.targets, dtype=float), abs=1e-6)
    assert held["obstacles"] == served["obstacles"]


def check_map_draws(page: Any, w: World) -> None:
    """The canvas shows the world: grey in its obstacles, white on its floor, nothing beyond;
    and again where the operator drags the map (the page draws the world once per view)."""
    page.uncheck("#show-beams")
    page.uncheck("#show-trail")
    check_pixels(page, w)
    box = page.locator("#map").bounding_box()
    ox, oy = page.evaluate("[map.ox, map.oy]")
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + PAN_PX[0], cy + PAN_PX[1], steps=3)
    page.mouse.up()
    moved = page.evaluate(f"[map.ox - {ox}, map.oy - {oy}]")
    assert moved[0] > 0 and moved[1] < 0, f"the drag moved the map by {moved} px"
    check_pixels(page, w)
    page.click("#map-fit")
    page.check("#show-beams")
    page.check("#show-trail")


def check_pixels(page: Any, w: World) -> None:
    scale = page.evaluate("map.scale")
    deep, thin = obstacle_samples(w, scale)
    floor = free_samples(w)
    sampled = len(deep) + len(thin)
    assert sampled >= SAMPLED * len(w.obstacles), f"{sampled} of {len(w.obstacles)} obstacles"
    assert len(floor) >= MIN_FLOOR
    px = page.evaluate(PIXELS_JS, deep + thin + floor)
    got = px["points"]
    got_deep, got_thin, got_floor = got[: len(deep)], got[len(deep) : sampled], got[sampled:]
    wrong = [(p, c) for p, c in zip(deep, got_deep, strict=True) if c != OBSTACLE]
    assert not wrong, f"{len(wrong)} of {len(deep)} obstacle points not drawn grey: {wrong[:3]}"
    wrong = [(p, c) for p, c in zip(thin, got_thin, strict=True) if c == FREE or c[3] != 255]
    assert not wrong, f"{len(wrong)} of {len(thin)} thin obstacles not drawn: {wrong[:3]}"
    wrong = [(p, c) for p, c in zip(floor, got_floor, strict=True) if c != FREE]
    assert not wrong, f"{len(wrong)} of {len(floor)} floor points not white: {wrong[:3]}"
    assert px["outside"] == [OUTSIDE] * 4, px["outside"]


# ------------------------------------------------------------------ runs from the run form


def _num(page: Any, sel: str) -> int:
    text = page.text_content(sel) or ""
    return int(text) if text.strip().isdigit() else -1


def start_run(page: Any, world: str) -> str:
    """Start a VFH run from the form with ``world`` ("" keeps the current one); its id."""
    page.select_option("#run-controller", "vfh")
    page.select_option("#run-world", world)
    page.fill("#run-steps", "3000")
    page.fill("#run-seed", "1")
    old = page.text_content("#counter-run") or ""
    page.click("#run-start")
    wait_for(
        lambda: (
            (t := page.text_content("#counter-run") or "").startswith("vfh running") and t != old
        ),
        20,
        "the run to start",
    )
    m = re.search(r"\((\S+)\)", page.text_content("#counter-run") or "")
    assert m, page.text_content("#counter-run")
    return m.group(1)


def check_drives(page: Any, run_id: str, w: World) -> None:
    """The run's steps and the step counter rise, and the robot drives away from the world's
    start."""
    start = w.robot_start

    def run_steps() -> int:
        run = page.evaluate("app.view.live.run")
        return int(run["step"]) if run and run["run_id"] == run_id else -1

    def away() -> float:
        s = page.evaluate("app.view.live.sip")
        return math.hypot(s["x"] - start[0], s["y"] - start[1])

    wait_for(lambda: run_steps() >= STEPS, 30, "the run's steps to rise")
    wait_for(lambda: _num(page, "#counter-step") >= STEPS, 10, "the step counter to rise")
    wait_for(lambda: away() > MOVED_M, 30, f"the robot to drive {MOVED_M} m")
    step = _num(page, "#counter-step")
    wait_for(lambda: _num(page, "#counter-step") > step, 10, "the steps to go on rising")
    assert page.evaluate("app.view.trail.length") > 1


def stop_run(page: Any, run_id: str, world: World) -> None:
    page.click("#run-stop")
    page.wait_for_function(
        "document.querySelector('#counter-holder').textContent === 'free'", timeout=20_000
    )
    rec = page.evaluate(f"fetch('/api/runs/{run_id}').then(r => r.json())")
    assert rec["status"] == "stopped" and rec["world"] == world.name, rec
    assert rec["controller"] == "vfh" and rec["steps"] >= STEPS


def test_a_loaded_world_shows_and_drives_in_the_dashboard(up: Up, browser: Any) -> None:
    page = browser.new_page(viewport={"width": 1400, "height": 1000}, bypass_csp=True)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{up.url}/?token={TOKEN}")
    w = up.world

    # (a) the robot is listed in the loaded world, and the map shows that world
    page.wait_for_selector("#robots li[data-robot=r1]", timeout=20_000)
    wait_for(lambda: w.name in (page.text_content("#robots li[data-robot=r1]") or ""), 10, "it")
    page.wait_for_function("app.view && app.view.world && map.fitted", timeout=20_000)
    check_page_world(page, w)
    check_map_draws(page, w)

    # (b) an operator starts a run on the server's current world: the form names none
    page.wait_for_function("document.querySelector('#whoami').textContent === 'operator alice'")
    page.wait_for_selector("#daemons li[data-daemon]", timeout=20_000)
    run_id = start_run(page, "")
    check_drives(page, run_id, w)
    assert page.evaluate("app.view.world.name") == w.name, "the run kept the loaded world"

    # (c) stop it
    stop_run(page, run_id, w)

    # the form lists the worlds folder's files; a run on the next format's file drives there
    page.wait_for_selector("#run-world-files option", state="attached", timeout=10_000)
    files = page.eval_on_selector_all("#run-world-files option", "os => os.map(o => o.value)")
    assert files == ["lab.map", "room.yaml", "world_0.world.gz"]
    nxt = load_world(up.worlds / up.case.next_file)
    run_id = start_run(page, up.case.next_file)
    page.wait_for_function(
        f"app.view && app.view.world && app.view.world.name === '{nxt.name}'", timeout=20_000
    )
    check_page_world(page, nxt)
    assert page.evaluate("map.worldKey").startswith(nxt.name), "the map is fitted to it"
    check_drives(page, run_id, nxt)
    stop_run(page, run_id, nxt)
    assert not errors, errors
    page.close()
