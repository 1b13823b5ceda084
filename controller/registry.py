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
import inspect
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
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


def make(name: str, /, **params: Any) -> Controller:
    """A fresh controller called ``name`` built with ``params`` (a ``+gradient`` name: wrapped
    in the planning layer, whose settings are the ``planner.*`` params); ValueError for an
    unknown name."""
    base, planner = split(name)
    prefix = "planner."
    settings = {k[len(prefix) :]: v for k, v in params.items() if k.startswith(prefix)}
    if settings and planner is None:
        raise TypeError(f"{name!r} has no planner for {', '.join(prefix + k for k in settings)}")
    own = {k: v for k, v in params.items() if not k.startswith(prefix)}
    cls = factory(base)
    _check_names(cls, own)
    check_options(_defaults(cls), own)
    return with_planner(cls(**own), planner, settings)


def _check_names(cls: Callable[..., Any], params: dict[str, Any]) -> None:
    """TypeError naming an option the class does not take, with the nearest it does (a class
    that takes any keyword, as the coordination module's parts do, checks its own)."""
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):
        return
    if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        return
    taken = [p.name for p in sig.parameters.values() if p.kind is not p.VAR_POSITIONAL]
    for k in params:
        if k not in taken:
            raise TypeError(unknown("option", k, taken))


#: The largest magnitude an option's number may have (each controller bounds its own further).
MAX_NUMBER = 1e9


def check_options(defaults: dict[str, Any], params: dict[str, Any], prefix: str = "") -> None:
    """TypeError naming an option given a value of another kind than its default's (a number
    for a number, true/false for a flag, text for text), or a number that is not finite or
    beyond +-MAX_NUMBER; options without a default in ``defaults`` are the class's own to
    check (and ValueError its ranges)."""
    for k, v in params.items():
        number = isinstance(v, int | float) and not isinstance(v, bool)
        if number and not (math.isfinite(v) and abs(v) <= MAX_NUMBER):
            raise TypeError(f"option '{prefix}{k}' must be a finite number within 1e9")
        d = defaults.get(k)
        if d is None:
            continue
        for kind, what in ((bool, "true or false"), (int | float, "a number"), (str, "text")):
            if isinstance(d, kind):
                ok = isinstance(v, kind) and (kind is bool or not isinstance(v, bool))
                if not ok:
                    raise TypeError(
                        f"option '{prefix}{k}' must be {what} (default {d!r}), got {v!r}"
                    )
                break


def with_planner(
    ctl: Controller, planner: str | None, settings: dict[str, Any] | None = None
) -> Controller:
    """``ctl`` steered by ``planner`` (one of :data:`PLANNERS`; None or "none": as it is),
    with the planning layer's ``settings`` (``controller.planned.Planned.from_settings``),
    checked by kind as every option is (:func:`check_options`)."""
    if planner is None or planner == "none":
        return ctl
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; known: none, {', '.join(PLANNERS)}")
    from .planned import Planned

    check_options(Planned.defaults(), settings or {}, "planner.")
    return Planned.from_settings(ctl, settings or {})


def parse(spec: str) -> tuple[str, dict[str, Any]]:
    """A controller as the command line and the benches write it: ``cm`` or
    ``cm:{"monotony.steps": 100}`` (a name, then optionally a JSON object of its options) ->
    ``(name, options)``. ValueError, quoting ``spec``, for an unknown name or bad JSON."""
    name, sep, text = spec.partition(":")
    try:
        split(name)
    except ValueError as e:
        raise ValueError(f"{spec!r}: {e}, each optionally +{'|+'.join(PLANNERS)}") from None
    if not sep:
        return name, {}
    try:
        options = json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as e:
        raise ValueError(f"{spec!r}: the options are not JSON ({e})") from e
    if not isinstance(options, dict):
        raise ValueError(f"{spec!r}: the options must be a JSON object")
    return name, options


def _no_constant(word: str) -> Any:
    raise json.JSONDecodeError(f"{word} is not a number JSON has", word, 0)


@dataclass(slots=True)
class Description:
    """What a controller says of itself (``hsoc controllers show``, ``/api/controllers``).

    ``options``: every setting it is built with and its default (what ``make(name, **options)``
    takes; JSON-ready: a default that is not a JSON value is shown by its repr);
    ``plots``: title -> the :meth:`~controller.base.Controller.introspect` values it asks to
    plot together; ``counters``: the values that are counts.
    """

    name: str
    summary: str
    learns: bool
    options: dict[str, Any] = field(default_factory=dict)
    plots: dict[str, tuple[str, ...]] = field(default_factory=dict)
    counters: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "summary": self.summary,
            "learns": self.learns,
            "options": self.options,
            "plots": {k: list(v) for k, v in self.plots.items()},
            "counters": list(self.counters),
        }


def describe(name: str) -> Description:
    """``name``'s description, from a controller built with its defaults: its options are its
    ``params()`` where it has that method (the coordination module's parts and their settings),
    else its constructor's keyword defaults. ValueError for an unknown name."""
    base, planner = split(name)
    cls = factory(base)
    ctl = make(name)
    inner = make(base)
    params = getattr(inner, "params", None)
    options = dict(params()) if callable(params) else _defaults(cls)
    if planner is not None:
        from .planned import Planned

        options.update({f"planner.{k}": v for k, v in Planned.defaults().items()})
    plots, counters = layout(ctl)
    return Description(
        name=name,
        summary=summary(base),
        learns=learns(name),
        options={k: _json_ready(v) for k, v in sorted(options.items())},
        plots=plots,
        counters=counters,
    )


def summary(name: str) -> str:
    """The first paragraph of the controller class's docstring (else its module's), on one line,
    without markup."""
    cls = factory(split(name)[0])
    doc = inspect.getdoc(cls) or inspect.getdoc(inspect.getmodule(cls)) or ""
    return doc.split("\n\n")[0].replace("\n", " ").replace("``", "")


def layout(ctl: Controller) -> tuple[dict[str, tuple[str, ...]], tuple[str, ...]]:
    """What ``ctl`` asks to plot (title -> introspect keys) and which of its values are
    counts: its ``telemetry_plots`` and ``telemetry_counters`` (none: nothing plotted, no
    counter; the dashboard still lists every value)."""
    inner = getattr(ctl, "inner", None)  # a planning layer reports what it steers
    if inner is not None and not hasattr(type(ctl), "telemetry_plots"):
        return layout(inner)
    plots = getattr(ctl, "telemetry_plots", None) or {}
    counters = getattr(ctl, "telemetry_counters", None) or ()
    return {str(k): _names(v) for k, v in plots.items()}, _names(counters)


def _names(v: Any) -> tuple[str, ...]:
    """A tuple of names; a lone string is one name (``("speed")`` written without its comma)."""
    return (v,) if isinstance(v, str) else tuple(map(str, v))


def _defaults(cls: Callable[..., Any]) -> dict[str, Any]:
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):
        return {}
    return {
        p.name: p.default
        for p in sig.parameters.values()
        if p.default is not inspect.Parameter.empty
        and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
    }


def _json_ready(v: Any) -> Any:
    if v is None or isinstance(v, bool | int | str):
        return v
    if isinstance(v, float):
        return v if math.isfinite(v) else repr(v)
    if isinstance(v, list | tuple):
        return [_json_ready(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _json_ready(x) for k, x in v.items()}
    return repr(v)
