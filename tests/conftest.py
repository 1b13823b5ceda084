"""Shared pytest setup: make the helper modules in tests/ importable; keep run histories of
``hsoc client`` runs out of the user's ``~/.local/share/hsoc``; small file systems for the fault
tests of the run history and the learned state (a tmpfs of a given size, or read-only)."""

import contextlib
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(autouse=True, scope="session")
def _compiled_kernels() -> None:
    """The controller's numba kernels compiled before any test: the first call would otherwise
    compile them inside a test (2.5 s on a new machine, past a hypothesis deadline)."""
    from hsoc.controller import kernels

    kernels.warm_up()


@pytest.fixture(autouse=True, scope="session")
def _isolated_history(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Every process a test starts records its runs under a temporary HSOC_DATA."""
    old = os.environ.get("HSOC_DATA")
    os.environ["HSOC_DATA"] = str(tmp_path_factory.mktemp("hsoc-data"))
    yield
    if old is None:
        os.environ.pop("HSOC_DATA", None)
    else:
        os.environ["HSOC_DATA"] = old


Tmpfs = Callable[[Path, str], contextlib.AbstractContextManager[Path]]


@contextlib.contextmanager
def _tmpfs(where: Path, options: str) -> Iterator[Path]:
    where.mkdir(exist_ok=True)
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)], capture_output=True
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


@pytest.fixture
def tmpfs() -> Tmpfs:
    """``with tmpfs(dir, "size=600k") as d:`` a tmpfs mounted at ``dir`` (root only; the test
    is skipped where mounting is refused), unmounted afterwards."""
    return _tmpfs


@pytest.fixture
def read_only_dir(tmp_path: Path, tmpfs: Tmpfs) -> Iterator[Path]:
    """A directory nobody may write into: by its mode, or as root (which ignores modes) a
    read-only tmpfs."""
    ro = tmp_path / "ro"
    if os.geteuid() == 0:
        with tmpfs(ro, "ro,size=1m") as d:
            yield d
        return
    ro.mkdir()
    ro.chmod(0o500)
    try:
        yield ro
    finally:
        ro.chmod(0o700)
