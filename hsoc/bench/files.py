"""What the benches write: result files (JSON, replaced atomically) and the generated blocks of
Markdown docs (``--doc``), which are rewritten in place between their markers, never appended."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Any


def rewrite_block(path: str, begin: str, end: str, body: str) -> None:
    """Replace what lies between the markers ``begin`` and ``end`` of the Markdown file
    ``path`` with ``body``, atomically; ValueError when the file has no such block (a bench
    never appends to a file blindly). Every bench's ``--doc`` goes through here."""
    with open(path, encoding="utf-8") as f:
        text = f.read()
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"{path}: no block '{begin}' ... '{end}' to rewrite")
    new = text[: i + len(begin)] + "\n" + body + text[j:]
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(new)
    os.replace(tmp, path)


def write_json(path: str, doc: Mapping[str, Any]) -> None:
    """Write ``doc`` to ``path`` as one line of JSON, through a temporary file (atomically)."""
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(doc, f)
        f.write("\n")
    os.replace(tmp, path)
