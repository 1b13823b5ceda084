"""Controllers by name, for the command line and the dashboard."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .base import Controller
from .baselines import VFH, PriorityArbitration
from .cm import CoordinationModule
from .innate import FixedBlend, ObstacleAvoidance, TargetSeeking

FACTORIES: dict[str, Callable[..., Controller]] = {
    "oa": ObstacleAvoidance,
    "ts": TargetSeeking,
    "blend": FixedBlend,
    "cm": CoordinationModule,
    "priority": PriorityArbitration,
    "vfh": VFH,
}


def names() -> list[str]:
    return sorted(FACTORIES)


def make(name: str, **params: Any) -> Controller:
    """A fresh controller called ``name`` built with ``params``; ValueError for an unknown name."""
    try:
        factory = FACTORIES[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(names())}") from None
    return factory(**params)
