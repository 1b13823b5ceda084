"""docs/EXTENDING.md as written: its toy controller, made a package of its own with one
entry-point line and no edit to hsoc, shows up in ``hsoc client --controller``, the dashboard's
run form and ``hsoc bench navigate``."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from zenoh_helpers import ROOT, endpoint, free_port, start, start_server, stop

DOC = ROOT / "docs" / "EXTENDING.md"

pytestmark = pytest.mark.timeout(240)


@pytest.fixture(scope="module")
def plugin(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The page's controller and entry point as an installed distribution; the environment
    that finds it."""
    site = tmp_path_factory.mktemp("site")
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S)
    toml = re.search(r'```toml\n\s*\[project.entry-points."hsoc.controllers"\]\n\s*(.*?)\n',
                     DOC.read_text())  # fmt: skip
    assert code and toml, "EXTENDING.md lost its code blocks"
    (site / "toy_controller.py").write_text(code.group(1))
    info = site / "toy_controller-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-controller\nVersion: 0.1\n")
    entry = toml.group(1).strip().replace('"', "")
    (info / "entry_points.txt").write_text(f"[hsoc.controllers]\n{entry}\n")
    path = os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path}


def _hsoc(env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hsoc", *args],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=180,
    )  # fmt: skip


def test_hsoc_client_runs_it(plugin: dict[str, str], tmp_path: Path) -> None:
    port = free_port()
    server = start_server(port, "--world", "table2", "--clock", "lockstep")
    try:
        got = _hsoc(plugin, "client", "--connect", endpoint(port), "--controller", "toy",
                    "--steps", "60", "--json", "--data-dir", str(tmp_path))  # fmt: skip
    finally:
        stop(server)
    assert got.returncode == 0, got.stderr[-2000:]
    result = json.loads(got.stdout.strip().splitlines()[-1])
    assert result["controller"] == "toy" and result["steps"] == 60


def test_the_dashboards_form_offers_it(
    plugin: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PYTHONPATH", plugin["PYTHONPATH"])  # start() passes it on
    hport = free_port()
    proc = start("web", "--port", str(hport), "--connect", endpoint(free_port()))
    base = f"http://127.0.0.1:{hport}"
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                with urllib.request.urlopen(f"{base}/api/options", timeout=3) as r:
                    options = json.loads(r.read())
                break
            except OSError:
                assert time.monotonic() < deadline, "the dashboard never answered"
                time.sleep(0.3)
        assert "toy" in options["controllers"]
        with urllib.request.urlopen(f"{base}/openapi.json", timeout=5) as r:
            assert '"toy"' in r.read().decode()  # the run body's enum
    finally:
        stop(proc)


def test_bench_navigate_runs_it(plugin: dict[str, str]) -> None:
    world = ROOT / "server" / "sim" / "worlds" / "table2.toml"
    got = _hsoc(
        plugin, "bench", "navigate", "--worlds", str(world), "--controllers", "toy",
        "--controller", 'toy:{"speed": 0.4}', "--configs", "laser:ideal", "--seeds", "1",
        "--budget", "80", "--json",
    )  # fmt: skip
    assert got.returncode == 0, got.stderr[-2000:]
    assert '"toy"' in got.stdout and 'toy:{\\"speed\\": 0.4}' in got.stdout, got.stdout[-800:]


def test_its_options_are_listed_and_taken(plugin: dict[str, str], tmp_path: Path) -> None:
    shown = _hsoc(plugin, "controllers", "toy", "--json")
    assert shown.returncode == 0, shown.stderr[-2000:]
    d = json.loads(shown.stdout)
    assert d["options"] == {"speed": 0.3, "caution": 0.6} and d["plots"] == {
        "Toy": ["nearest", "speed"]
    }
    assert d["summary"] == "Head for the target; a third of the speed when something is near."
    assert "toy" in _hsoc(plugin, "controllers").stdout
    port = free_port()
    server = start_server(port, "--world", "table2", "--clock", "lockstep")
    try:
        got = _hsoc(plugin, "client", "--connect", endpoint(port), "--controller",
                    'toy:{"speed": 0.15}', "--steps", "40", "--json",
                    "--data-dir", str(tmp_path))  # fmt: skip
        bad = _hsoc(plugin, "client", "--connect", endpoint(port), "--controller",
                    'toy:{"sped": 0.15}', "--steps", "40", "--data-dir", str(tmp_path))  # fmt: skip
        text = _hsoc(plugin, "client", "--connect", endpoint(port), "--controller", "toy",
                     "--steps", "40", "--data-dir", str(tmp_path))  # fmt: skip
    finally:
        stop(server)
    assert got.returncode == 0, got.stderr[-2000:]
    result = json.loads(got.stdout.strip().splitlines()[-1])
    assert result["controller"] == "toy" and result["options"] == {"speed": 0.15}
    assert 0 < result["values"]["speed"] <= 0.15  # Toy(speed=0.15) drove
    assert bad.returncode != 0 and "sped" in bad.stderr, bad.stderr[-800:]
    assert re.search(r"^toy: slowdowns \d+$", text.stdout, re.M), text.stdout  # its counters


def test_the_dashboard_shows_its_numbers_and_plot(plugin: dict[str, str], tmp_path: Path) -> None:
    zport, hport = free_port(), free_port()
    env = {**plugin, "HSOC_WEB_TOKENS": "alice:toy-secret"}
    log = (tmp_path / "up.log").open("w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "hsoc", "up", "--no-run", "--world", "table2",
         "--listen", endpoint(zport), "--web-port", str(hport), "--data-dir", str(tmp_path)],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=log, start_new_session=True,
    )  # fmt: skip
    base = f"http://127.0.0.1:{hport}"
    auth = {"Authorization": "Bearer toy-secret", "Content-Type": "application/json"}

    def call(path: str, body: dict[str, object] | None = None) -> dict[str, object]:
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(base + path, data=data, headers=auth)
        with urllib.request.urlopen(req, timeout=10) as r:
            got: dict[str, object] = json.loads(r.read())
            return got

    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                described = call("/api/controllers/toy")
                call("/api/robots/r1")
                break
            except OSError:
                assert proc.poll() is None, (tmp_path / "up.log").read_text()[-2000:]
                assert time.monotonic() < deadline, "the dashboard never answered"
                time.sleep(0.5)
        assert described["options"] == {"speed": 0.3, "caution": 0.6}
        body = {"robot": "r1", "controller": "toy", "options": {"speed": 0.2}, "steps": 0}
        for _ in range(40):  # the embedded daemon may not have announced itself yet
            try:
                started = call("/api/runs", body)
                break
            except urllib.error.HTTPError as e:
                assert e.code in (409, 503), e.read().decode()
                time.sleep(0.5)
        run: dict[str, object] = {}
        while time.monotonic() < deadline + 30:
            run = call("/api/robots/r1").get("run") or {}  # type: ignore[assignment]
            if run.get("run_id") == started["run_id"] and run.get("values"):
                break
            time.sleep(0.3)
        assert run.get("run_id") == started["run_id"], run
        values = run["values"]
        assert isinstance(values, dict) and set(values) == {"nearest", "speed", "slowdowns"}
        assert 0 < values["speed"] <= 0.2  # the run's options reached the controller
        assert run["plots"] == {"Toy": ["nearest", "speed"]} and run["counters"] == ["slowdowns"]
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        log.close()
