"""Small file systems for the history's fault tests: a tmpfs of a given size, or read-only."""

from __future__ import annotations

import contextlib
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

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
