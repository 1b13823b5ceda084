"""What ``hsoc bench navigate`` runs: the corpus's worlds, controllers, configurations, seeds,
the budget, and with ``--train`` the trained arms of its learning controllers.

BARN's budget is 100 s (1000 cycles); a world whose task is longer gets a longer one
(:func:`world_budget`). ``--quick`` runs a few worlds of the corpus in two configurations.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

from hsoc.bench.configs import CONFIGS
from hsoc.bench.corpus import WorldSpec, evenly, resolve
from hsoc.bench.specs import make_controller, parse_spec

#: The controllers a navigation bench compares, when they are registered.
CONTROLLERS = ("cm", "cm-paper", "ramp", "priority", "vfh", "vfhplus", "dwa")
#: BARN's budget: 100 s of 0.1 s cycles.
BUDGET = 1000
#: A longer task gets a longer budget: this many times the cycles its reference path takes at
#: the controllers' 0.3 m/s (BARN's 100 s is about 3 times its 10 m at 0.3 m/s), never less
#: than the plan's budget. BARN's worlds keep BARN's budget whatever their path (its protocol);
#: a generated world with five targets 40 m apart gets 4000.
BUDGET_FACTOR = 3.0
DRIVE_SPEED = 0.3

#: The simulator's cycle (s): ``server.sim.Simulator``'s default.
CYCLE_S = 0.1

#: ``--quick``: this many worlds of the corpus, spread over its difficulty order ...
QUICK_WORLDS = 3
#: ... in these configurations.
QUICK_CONFIGS: tuple[tuple[str, str], ...] = (("laser", "ideal"), ("sonar", "realistic"))


def world_budget(budget: int, reference_m: float | None) -> int:
    """The steps a run in a world of reference path ``reference_m`` gets (:data:`BUDGET_FACTOR`)."""
    if not reference_m:
        return budget
    return max(budget, math.ceil(BUDGET_FACTOR * reference_m / (DRIVE_SPEED * CYCLE_S)))


@dataclass(frozen=True)
class Plan:
    """What one bench runs: worlds, controllers, configurations, seeds and budget."""

    corpus: str
    worlds: tuple[WorldSpec, ...]
    controllers: tuple[str, ...]
    configs: tuple[tuple[str, str], ...]
    seeds: tuple[int, ...] = (0,)
    budget: int = BUDGET
    quick: bool = False
    #: ``--train``: the corpus the learning controllers first learn through, its worlds, and
    #: each trained arm's label -> the controller it trains (``cm@barn-train:40`` -> ``cm``)
    train: str | None = None
    train_worlds: tuple[WorldSpec, ...] = ()
    trained: tuple[tuple[str, str], ...] = ()

    @property
    def block(self) -> str:
        """The name of this bench's block in a Markdown file: the corpus, and the train
        corpus after an ``@``."""
        return self.corpus if self.train is None else f"{self.corpus}@{self.train}"


def make_plan(
    corpus: str,
    controllers: Sequence[str] | None = None,
    configs: Sequence[tuple[str, str]] | None = None,
    seeds: int = 1,
    budget: int = BUDGET,
    quick: bool = False,
    barn_dir: str | None = None,
    train: str | None = None,
) -> Plan:
    """A plan for ``corpus``; ``CorpusError``/``ValueError`` for a bad corpus or controller.

    ``train``: a corpus every learning controller of the plan (one that saves a state: ``cm``,
    ``cm-paper``) first learns through, one run per world in its order and per configuration,
    from a fresh module; its trained arm (``cm@TRAIN``) then runs every test cell from that
    state, still learning, beside the fresh one. The train worlds must not be test worlds.
    """
    from hsoc.controller import registry

    known = set(registry.names())
    if controllers is None:
        chosen = tuple(c for c in CONTROLLERS if c in known)
    else:
        for c in controllers:  # a name, or name:{json parameters}; ValueError says which
            parse_spec(c)
        chosen = tuple(controllers)
    specs = resolve(corpus, barn_dir=barn_dir)  # after the names: a typo is told at once
    cfgs = tuple(configs) if configs is not None else CONFIGS
    if quick:
        specs = evenly(specs, QUICK_WORLDS)
        cfgs = tuple(c for c in cfgs if c in QUICK_CONFIGS) or cfgs[:1]
    if seeds < 1 or budget < 1:
        raise ValueError("seeds and budget must be >= 1")
    plan = Plan(corpus, tuple(specs), chosen, cfgs, tuple(range(seeds)), budget, quick)
    return plan if train is None else _with_training(plan, train, barn_dir)


def _with_training(plan: Plan, train: str, barn_dir: str | None) -> Plan:
    """``plan`` with the trained arm of each of its learning controllers (:func:`make_plan`)."""
    train_specs = resolve(train, barn_dir=barn_dir)
    if plan.quick:
        train_specs = evenly(train_specs, QUICK_WORLDS)
    both = sorted({w.name for w in plan.worlds} & {w.name for w in train_specs})
    if both:
        raise ValueError(f"train and test worlds overlap: {', '.join(both[:5])}")
    learners = [c for c in plan.controllers if hasattr(make_controller(parse_spec(c)), "save")]
    if not learners:
        raise ValueError("--train needs a learning controller (cm, cm-paper)")
    trained = tuple((f"{c}@{train}", c) for c in learners)
    return replace(
        plan,
        controllers=plan.controllers + tuple(label for label, _ in trained),
        train=train,
        train_worlds=tuple(train_specs),
        trained=trained,
    )


def planned(specs: Sequence[str] | None, planner: str) -> list[str] | None:
    """``specs`` (None: :data:`CONTROLLERS`) each steered by ``planner``: ``dwa:{...}`` ->
    ``dwa+gradient:{...}``; a spec that names a planner already keeps its own. "none": as
    they are."""
    if planner == "none":
        return None if specs is None else list(specs)
    out = []
    for spec in CONTROLLERS if specs is None else specs:
        name, colon, rest = spec.partition(":")
        out.append(spec if "+" in name else f"{name}+{planner}{colon}{rest}")
    return out
