"""Controllers by name, for the command line, the runs daemon, the benches and the dashboard.

A controller is hsoc's (a line of :data:`FACTORIES`) or another package's: an entry point in the
``hsoc.controllers`` group (``toy = mypkg.toy:Toy``, docs/EXTENDING.md), found when hsoc asks
for the names. Every surface takes its names from here: ``hsoc client --controller``, a run
request, the dashboard's form, ``hsoc bench navigate --controllers``.

The names are known without importing any controller (:func:`names` is what every ``hsoc``
command line and the dashboard ask for); a controller's module, and with it numba's compiled
kernels, loads only when :func:`make` builds one (or :func:`learns` asks the class).
"""

from __future__ import annotations

import importlib
import importlib.metadata
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from hsoc.protocol.names import unknown

if TYPE_CHECKING:
    from .base import Controller

#: name -> (submodule of ``controller``, class).
FACTORIES: dict[str, tuple[str, str]] = {
    "oa": ("oa", "ObstacleAvoidance"),
    "ts": ("ts", "TargetSeeking"),
    "blend": ("innate", "FixedBlend"),
    "cm": ("cm", "CoordinationModule"),
    "cm-paper": ("cm_paper", "PaperCM"),
    "priority": ("baselines", "PriorityArbitration"),
    "vfh": ("baselines", "VFH"),
    "dwa": ("dwa", "DWA"),
    "vfhplus": ("vfhplus", "VFHPlus"),
    "ramp": ("ramp", "Ramp"),
}


#: The entry-point group other packages name their controllers in.
ENTRY_POINTS = "hsoc.controllers"


def _plugins() -> dict[str, importlib.metadata.EntryPoint]:
    found = importlib.metadata.entry_points(group=ENTRY_POINTS)
    return {ep.name: ep for ep in found if ep.name not in FACTORIES}


def names() -> list[str]:
    return sorted([*FACTORIES, *_plugins()])


def factory(name: str) -> Callable[..., Controller]:
    """The class called ``name``; ValueError for an unknown name."""
    if name in FACTORIES:
        module, cls = FACTORIES[name]
        built: Callable[..., Controller] = getattr(
            importlib.import_module(f".{module}", __package__), cls
        )
        return built
    plugin = _plugins().get(name)
    if plugin is None:
        raise ValueError(unknown("controller", name, names()))
    loaded: Callable[..., Controller] = plugin.load()
    return loaded


def learns(name: str) -> bool:
    """Whether the controller ``name`` (a ``+planner`` name: its controller) keeps a learned
    state: its class can ``save`` one and ``load`` it (the run history keeps it per run, and a
    run may start from one). ValueError for an unknown name."""
    cls = factory(split(name)[0])
    return callable(getattr(cls, "save", None)) and callable(getattr(cls, "load", None))


#: Planning layers a name may end with (``cm+gradient``: the cm steered along a gradient plan
#: over its own map, ``controller.planned``).
PLANNERS = ("gradient",)


def split(name: str) -> tuple[str, str | None]:
    """``"cm+gradient"`` -> ``("cm", "gradient")``, ``"cm"`` -> ``("cm", None)``; ValueError
    for an unknown controller or planner."""
    base, plus, planner = name.partition("+")
    factory(base)
    if not plus:
        return base, None
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r} in {name!r}; known: {', '.join(PLANNERS)}")
    return base, planner


def make(name: str, **params: Any) -> Controller:
    """A fresh controller called ``name`` built with ``params`` (a ``+gradient`` name: wrapped
    in the planning layer, whose settings are the ``planner.*`` params); ValueError for an
    unknown name."""
    base, planner = split(name)
    prefix = "planner."
    settings = {k[len(prefix) :]: v for k, v in params.items() if k.startswith(prefix)}
    if settings and planner is None:
        raise TypeError(f"{name!r} has no planner for {', '.join(prefix + k for k in settings)}")
    inner = factory(base)(**{k: v for k, v in params.items() if not k.startswith(prefix)})
    return with_planner(inner, planner, settings)


def with_planner(
    ctl: Controller, planner: str | None, settings: dict[str, Any] | None = None
) -> Controller:
    """``ctl`` steered by ``planner`` (one of :data:`PLANNERS`; None or "none": as it is),
    with the planning layer's ``settings`` (``controller.planned.Planned.from_settings``)."""
    if planner is None or planner == "none":
        return ctl
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; known: none, {', '.join(PLANNERS)}")
    from .planned import Planned

    return Planned.from_settings(ctl, settings or {})
