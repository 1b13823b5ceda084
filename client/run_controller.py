"""A run's controller, from a request: built by name with its options, restored from a learned
state, frozen or learning, under its planner; what it reports for telemetry; its checkpoints.
And :class:`RunFailed`, the error of a run that cannot start."""

from __future__ import annotations

import logging
import math
import time
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hsoc.controller.state import StateError
from hsoc.protocol.runs import (
    MAX_NAME,
    MAX_PLOT_NAMES,
    MAX_VALUES,
    RunError,
)

log = logging.getLogger(__name__)


class RunFailed(Exception):
    """A run that cannot start: the error reply's message, code and field."""

    def __init__(self, message: str, code: str = "bad_request", field: str | None = None) -> None:
        super().__init__(message)
        self.error = RunError(message=message, code=code, field=field)


def new_run_id() -> str:
    """A sortable, unique id that is one key chunk: ``20261214T105230-3f2a9c1e``."""
    return f"{time.strftime('%Y%m%dT%H%M%S', time.gmtime())}-{uuid.uuid4().hex[:8]}"


# ---------------------------------------------------------------- controllers and their state


def learns_or_fail(name: str) -> bool:
    """Whether controller ``name`` keeps a learned state; RunFailed for an unknown name."""
    from hsoc.controller import registry

    try:
        return registry.learns(name)
    except ValueError as e:
        raise RunFailed(str(e), field="controller") from None


def controller_with_state(
    name: str,
    load_from: Path | None = None,
    learning: bool = True,
    planner: str = "none",
    options: dict[str, Any] | None = None,
) -> Any:
    """The controller called ``name`` built with ``options`` (its settings), restored from
    ``load_from`` if given (ValueError naming the file and the reason if it cannot be: a
    learned state keeps its own settings, so it takes no options), frozen when ``learning`` is
    False, steered by ``planner`` ("none" or one of ``controller.registry.PLANNERS``)."""
    from hsoc.controller import registry

    prefix = "planner."
    own = {k: v for k, v in (options or {}).items() if not k.startswith(prefix)}
    steer = {k[len(prefix) :]: v for k, v in (options or {}).items() if k.startswith(prefix)}
    if own and load_from is not None:
        why = "a run from a learned state keeps its settings: give no options but planner.*"
        raise RunFailed(why, field="options")
    if steer and planner == "none":
        raise RunFailed(f"{', '.join(prefix + k for k in steer)}: no planner", field="options")
    try:
        controller: Any = registry.make(name, **own)
    except RunFailed:
        raise
    except Exception as e:  # a constructor's own check, or a setting it could not take
        raise RunFailed(f"controller {name!r}: {_why(e)}"[:500], field="options") from None
    if load_from is not None:
        if not hasattr(controller, "load"):
            raise ValueError(f"controller {name!r} has no learned state to load")
        try:
            controller = type(controller).load(load_from)
        except StateError as e:
            raise ValueError(str(e)) from None
    if not learning and hasattr(controller, "learning"):
        controller.learning = False
    try:
        return registry.with_planner(controller, planner, steer)
    except Exception as e:
        raise RunFailed(f"planner {planner!r}: {_why(e)}"[:500], field="options") from None


def _why(e: Exception) -> str:
    """An option's error as one line: a check's own message, another error with its kind."""
    return str(e) if isinstance(e, TypeError | ValueError) else f"{type(e).__name__}: {e}"


class IntrospectError(Exception):
    """A controller's ``introspect()`` raised or gave no map."""


def _fits(name: object) -> bool:
    """A name telemetry carries (the decoder's rule, protocol.run_fields.short_name)."""
    return isinstance(name, str) and 0 < len(name) <= MAX_NAME and name.isprintable()


def telemetry_layout(controller: Any) -> tuple[dict[str, list[str]], list[str]]:
    """The controller's plots and counters (``registry.layout``) within the telemetry's bounds
    (``protocol.runs.MAX_*``): what does not fit is left out, not an error."""
    from hsoc.controller import registry

    try:
        plots, counters = registry.layout(controller)
    except Exception as e:  # a controller's declaration is its own; the run goes on without
        log.warning("%s: its telemetry_plots/counters are unusable: %r", controller, e)
        return {}, []
    fits = [n for n in counters if _fits(n)][:MAX_VALUES]
    kept = {t: [n for n in names if _fits(n)][:MAX_PLOT_NAMES] for t, names in plots.items()}
    return {t: names for t, names in kept.items() if _fits(t)}, fits


def reported_values(controller: Any) -> dict[str, float]:
    """What ``controller.introspect()`` reports, as telemetry carries it: finite numbers under
    names that fit, at most MAX_VALUES; {} if it raises or returns no map (the caller's
    :class:`IntrospectError` says why)."""
    try:
        values = controller.introspect() if hasattr(controller, "introspect") else {}
        items = list(values.items())
    except Exception as e:
        raise IntrospectError(f"{type(controller).__name__}.introspect() failed: {e!r}") from e
    out: dict[str, float] = {}
    for k, v in items:
        number = isinstance(v, int | float) and not isinstance(v, bool)
        if _fits(k) and number and math.isfinite(v):
            out[k] = float(v)
            if len(out) == MAX_VALUES:
                break
    return out


class StateCheckpoint:
    """Saves a learning controller's state to each path, atomically; never raises into the run
    (a failed save is logged and counted: the previous file is intact)."""

    def __init__(self, controller: Any, paths: Sequence[Path]) -> None:
        self.controller = controller
        self.paths = list(paths) if hasattr(controller, "save") else []
        self.saves = 0
        self.errors = 0
        self.last_error: str | None = None

    def __call__(self) -> None:
        frozen = not getattr(self.controller, "learning", True)
        if frozen and self.saves:
            return  # nothing changes while frozen: one copy is enough
        for p in self.paths:
            try:
                self.controller.save(p)
            except (StateError, OSError) as e:
                self.errors += 1
                self.last_error = str(e)
                if self.errors <= 10 or self.errors % 100 == 0:
                    log.error("learned state not saved (#%d): %s", self.errors, e)
        self.saves += 1


# ---------------------------------------------------------------- one run
