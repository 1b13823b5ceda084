"""The built wheel, installed into a fresh venv, is the whole program: one top-level package
(``hsoc``), its data files, and ``hsoc up --no-run`` serving the dashboard from the install.

The wheel is built as a user builds it (``pip wheel``, build isolation: setuptools comes from
the package index). The fresh venv sees this environment's third-party packages through a
``.pth`` line instead of downloading them again; this checkout's own (editable) hsoc stays out
of it, and the processes run outside the repository.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import time
import urllib.request
import venv
import zipfile
from pathlib import Path

import pytest
from zenoh_helpers import free_port

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.timeout(300)
#: what the copy the wheel is built from leaves out
SKIP = (".venv", ".git", "build", "dist", "*.egg-info", "__pycache__", ".*_cache", ".hypothesis")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    # from a copy: pip builds in the source tree, and this one's build/ would be left behind
    src = tmp_path_factory.mktemp("src") / "hsoc"
    shutil.copytree(ROOT, src, symlinks=True, ignore=shutil.ignore_patterns(*SKIP))
    got = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert got.returncode == 0, got.stderr[-3000:]
    (whl,) = out.glob("hsoc-*.whl")
    return whl


@pytest.fixture(scope="module")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with the wheel installed; returns its bin directory."""
    env_dir = tmp_path_factory.mktemp("venv")
    venv.create(env_dir, with_pip=True)
    bin_dir = env_dir / "bin"
    site = Path(
        subprocess.check_output(
            [bin_dir / "python", "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            text=True,
        ).strip()
    )
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    got = subprocess.run(
        [bin_dir / "python", "-m", "pip", "install", "-q", "--no-deps", str(wheel)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert got.returncode == 0, got.stderr[-3000:]
    return bin_dir


def test_the_wheel_holds_one_top_level_package_with_its_data(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/", 1)[0] for n in names if not n.split("/", 1)[0].endswith(".dist-info")}
    assert tops == {"hsoc"}, tops
    for wanted in (
        "hsoc/py.typed",
        "hsoc/web/static/index.html",
        "hsoc/web/static/app.js",
        "hsoc/server/sim/worlds/table1.toml",
        "hsoc/protocol/keys.py",
    ):
        assert wanted in names, wanted
    meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
    text = zipfile.ZipFile(wheel).read(meta).decode()
    assert re.search(r"^Requires-Dist: pydantic", text, re.M), "pydantic is not declared"
    assert re.search(r"^License-Expression: MIT", text, re.M)
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)


def test_the_install_imports_as_hsoc_only(installed: Path, tmp_path: Path) -> None:
    probe = (
        "import importlib.util, hsoc.protocol, hsoc.web.app\n"
        "print(hsoc.protocol.__file__)\n"
        "print([n for n in ('client', 'server', 'protocol', 'web', 'controller')"
        " if importlib.util.find_spec(n) is not None])\n"
    )
    got = subprocess.run(
        [installed / "python", "-c", probe], cwd=tmp_path, capture_output=True, text=True
    )
    assert got.returncode == 0, got.stderr
    where, leaked = got.stdout.splitlines()
    assert str(installed.parent) in where, where  # the venv's copy, not this checkout
    assert leaked == "[]", leaked


def test_hsoc_up_from_the_install_serves_the_dashboard(installed: Path, tmp_path: Path) -> None:
    port, zport = free_port(), free_port()
    env = {**os.environ, "HOME": str(tmp_path)}
    proc = subprocess.Popen(
        [installed / "hsoc", "up", "--no-run", "--web-port", str(port),
         "--listen", f"tcp/127.0.0.1:{zport}", "--data-dir", str(tmp_path / "data")],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        page = api = None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and page is None:
            assert proc.poll() is None, proc.communicate()[1][-3000:]
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as r:
                    page = r.read().decode()
            except OSError:
                time.sleep(0.3)
        assert page is not None, "the dashboard never answered"
        assert "<title>" in page and "app.js" in page
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/openapi.json", timeout=5) as r:
            api = json.loads(r.read())
        assert "/api/robots" in api["paths"]
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=20)
    assert "Traceback" not in err, err[-3000:]
