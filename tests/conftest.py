"""Shared pytest setup: make the helper modules in tests/ importable; keep run histories of
``hsoc client`` runs out of the user's ``~/.local/share/hsoc``."""

import os
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))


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
