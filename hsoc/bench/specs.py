"""Controllers as the benches name them: a registry name, or a name with parameters.

A spec is ``"cm"`` or ``("cm", {"vigilance": 0.8})``; on the command line ``cm`` or
``cm:{"vigilance": 0.8}`` (:func:`parse_spec`). :func:`spec_label` is the short, stable label a
result carries, :func:`make_controller` the controller itself, fresh or from a saved state.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Any

from hsoc.controller import registry
from hsoc.controller.base import Controller

#: A controller as a grid cell names it: a registry name, or a name with constructor overrides
#: (for ablations), e.g. ``("cm", {"vigilance": 0.8})``.
ControllerSpec = str | tuple[str, Mapping[str, Any]]


def spec_label(spec: ControllerSpec) -> str:
    """A short, stable label for a controller spec: ``cm``, ``cm[vigilance=0.8]`` or
    ``cm[without=hold+yield]`` (a list of names joined by ``+``; any other list or mapping as
    compact JSON)."""
    if isinstance(spec, str):
        return spec
    name, kwargs = spec
    if not kwargs:
        return name

    def show(v: Any) -> str:
        if isinstance(v, list | tuple) and all(isinstance(x, str) for x in v):
            return "+".join(v)
        if isinstance(v, list | tuple | dict):
            return json.dumps(v, sort_keys=True, separators=(",", ":"))
        return str(v)

    inner = ",".join(f"{k}={show(kwargs[k])}" for k in sorted(kwargs))
    return f"{name}[{inner}]"


def make_controller(
    spec: ControllerSpec | Controller,
    learning: bool | None = None,
    state: str | os.PathLike[str] | None = None,
) -> Controller:
    """A controller from a spec (or the instance itself), optionally loaded from a saved state.

    ``state`` names a file written by ``CoordinationModule.save``; the controller is then the
    saved one (its parameters come from the file, ``spec`` is only its label). A spec's
    parameters may hold ``"learning": false`` (``cm:{"learning": false}``): the module then
    acts untrained and frozen, as ``learning=False`` makes it. ``learning``
    False freezes a learning controller (it acts, it does not learn), True unfreezes it, None
    leaves it as it is (a fresh or loaded controller learns).
    """
    if state is not None:
        from hsoc.controller.state import load_controller

        ctl: Controller = load_controller(state)
        name, kw = (
            (spec, {}) if isinstance(spec, str) else spec if isinstance(spec, tuple) else ("", {})
        )
        if name:  # the saved module, steered by the spec's planner if it names one
            settings = {k[8:]: v for k, v in kw.items() if k.startswith("planner.")}
            ctl = registry.with_planner(ctl, registry.split(name)[1], settings)
    elif isinstance(spec, str):
        ctl = registry.make(spec)
    elif isinstance(spec, tuple):
        name, kwargs = spec
        params = dict(kwargs)
        frozen = params.pop("learning", None)  # a spec may freeze a learning controller
        ctl = registry.make(name, **params)
        if frozen is not None and learning is None:
            if not hasattr(ctl, "learning"):
                raise ValueError(f"{name!r} does not learn: 'learning' is not its parameter")
            ctl.learning = bool(frozen)
    else:
        ctl = spec
    if learning is not None and hasattr(ctl, "learning"):
        ctl.learning = learning
    return ctl


def parse_spec(text: str) -> ControllerSpec:
    """A controller spec from the command line: ``cm`` or ``cm:{"monotony.steps": 100}``
    (``controller.registry.parse``, as ``hsoc client --controller`` takes it).

    ValueError (with the text) if the name is not registered or the JSON is not an object.
    """
    name, options = registry.parse(text)
    return (name, options) if ":" in text else name
