"""Controllers by name, for the command line and the dashboard."""

from __future__ import annotations

from collections.abc import Callable

from .base import Controller
from .innate import FixedBlend, ObstacleAvoidance, TargetSeeking

FACTORIES: dict[str, Callable[[], Controller]] = {
    "oa": ObstacleAvoidance,
    "ts": TargetSeeking,
    "blend": FixedBlend,
}


def names() -> list[str]:
    return sorted(FACTORIES)


def make(name: str) -> Controller:
    """A fresh controller called ``name``; ValueError listing the known ones otherwise."""
    try:
        return FACTORIES[name]()
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(names())}") from None
