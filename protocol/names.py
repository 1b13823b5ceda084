"""What to say when a name is not one of the known ones: the closest known names first."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def unknown(what: str, name: str, known: Iterable[str]) -> str:
    """``unknown controller 'cn' (did you mean 'cm'?); known: blend, cm, ...``"""
    known = sorted(known)
    # one letter off in a short name ("cn") is half of it
    close = difflib.get_close_matches(name, known, n=3, cutoff=0.5 if len(name) <= 3 else 0.6)
    hint = f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""
    return f"unknown {what} {name!r}{hint}; known: {', '.join(known)}"
