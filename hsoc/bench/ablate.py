"""``hsoc bench ablate``: what each part of the ``cm`` earns, on worlds nobody tuned on.

A *part* is one named piece of the controller that can be switched off: one of the ``cm``'s
optional parts (``controller.parts``, left out with ``"without"``), or ``learning``, which
freezes the module untrained (:data:`PARTS`). The
bench runs BARN's protocol (:mod:`hsoc.bench.navigate`, one episode per world, configuration
and cell, from a fresh controller) for

- a **full factorial** over the ``--factors`` (default :data:`FACTORS`): every one of the
  ``2^k`` combinations of those parts on and off, everything else at its default; and
- **leave-one-out** over the ``--others`` (default: every other part): today's ``cm`` with
  that one part off.

A part's *effect* is what switching it on changes, paired run for run (same world,
configuration and, for a factor, the same levels of the other factors): the mean difference in
success and in collisions, with a 95 % confidence interval from resampling the worlds
(a bootstrap over worlds, :data:`BOOTSTRAP` resamples, seeded: the figures are reproducible).
A factor's effect is its main effect over the factorial; the factorial also gives every cell's
own success. The default corpus is BARN's shipped test worlds (the declared split,
:data:`hsoc.bench.corpus.SPLIT`), with the laser in both models.
"""

from __future__ import annotations

import itertools
import json
import os
import random
import statistics
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

from hsoc.bench.corpus import CorpusError, evenly
from hsoc.bench.files import rewrite_block, write_json
from hsoc.bench.grid import MAX_WORKERS
from hsoc.bench.navigate_plan import BUDGET, Plan, make_plan
from hsoc.bench.navigate_runs import run_local
from hsoc.bench.navigate_summary import document as navigate_document
from hsoc.bench.navigate_summary import rates
from hsoc.bench.navigate_text import md_table, plain_table
from hsoc.bench.progress import Progress
from hsoc.bench.provenance import code_at_start_and_end, code_version
from hsoc.controller.parts import CATALOGUE, DEFAULT_PARTS, droppable

#: Each part that can be switched off, and what it is: today's ``cm``'s optional parts
#: (``controller.parts``; the switch's "off" is the weighted output neuron), and learning.
PARTS: dict[str, str] = {
    **{n: CATALOGUE[n].what for n in DEFAULT_PARTS if droppable(n)},
    "learning": "learning at events (off: untrained and frozen)",
}
#: The default factorial: the parts that decide most (the issue's question is learning).
FACTORS = ("gap", "limiter", "switch", "learning")
#: The default configurations: the 361-beam laser, both models.
CONFIGS: tuple[tuple[str, str], ...] = (("laser", "ideal"), ("laser", "realistic"))
#: Bootstrap resamples of the worlds for each confidence interval, and its seed.
BOOTSTRAP = 2000
BOOTSTRAP_SEED = 28
#: ``--quick``: this many worlds and these factors, no leave-one-out.
QUICK_WORLDS = 3
QUICK_FACTORS = ("gap", "learning")
#: The generated block of a Markdown file (``--doc``).
DOC_BEGIN = "<!-- hsoc bench ablate: generated, do not edit by hand -->"
DOC_END = "<!-- end of hsoc bench ablate -->"


def spec_for(off: Sequence[str]) -> str:
    """The ``cm`` spec with the parts ``off`` switched off (``"cm"`` with none)."""
    params: dict[str, Any] = {}
    without = sorted(p for p in off if p != "learning")
    if without:
        params["without"] = without
    if "learning" in off:
        params["learning"] = False
    return "cm" if not params else "cm:" + json.dumps(params, sort_keys=True)


def cells(factors: Sequence[str], others: Sequence[str]) -> dict[str, frozenset[str]]:
    """Every cell's spec -> the parts it has off: the factorial over ``factors``, then today's
    ``cm`` without each of ``others`` (a spec already in the factorial is not repeated)."""
    for p in (*factors, *others):
        if p not in PARTS:
            raise ValueError(f"unknown part {p!r}; known: {', '.join(PARTS)}")
    if set(factors) & set(others):
        raise ValueError("a part is either a factor or left out one at a time, not both")
    out: dict[str, frozenset[str]] = {}
    for levels in itertools.product((True, False), repeat=len(factors)):
        off = frozenset(f for f, on in zip(factors, levels, strict=True) if not on)
        out.setdefault(spec_for(sorted(off)), off)
    for p in others:
        out.setdefault(spec_for([p]), frozenset([p]))
    return out


def _ci(diffs_by_world: Mapping[str, list[float]]) -> tuple[float, float, float]:
    """The mean of the paired differences and its 95 % bootstrap interval over worlds."""
    worlds = sorted(diffs_by_world)
    flat = [d for w in worlds for d in diffs_by_world[w]]
    if not flat:
        return 0.0, 0.0, 0.0
    mean = statistics.fmean(flat)
    rng = random.Random(BOOTSTRAP_SEED)
    means = []
    for _ in range(BOOTSTRAP):
        pick = [diffs_by_world[rng.choice(worlds)] for _ in worlds]
        vals = [d for ds in pick for d in ds]
        means.append(statistics.fmean(vals))
    means.sort()
    lo = means[int(0.025 * (BOOTSTRAP - 1))]
    hi = means[int(0.975 * (BOOTSTRAP - 1))]
    return mean, lo, hi


def effects(
    runs: Sequence[Mapping[str, Any]],
    offs: Mapping[str, frozenset[str]],
    factors: Sequence[str],
    others: Sequence[str],
) -> list[dict[str, Any]]:
    """Each part's effect (on minus off) on success and collisions, paired run for run, with
    95 % bootstrap intervals over worlds (module docstring)."""
    by: dict[tuple[frozenset[str], str, str, str, int], Mapping[str, Any]] = {}
    for r in runs:
        by[(offs[r["controller"]], r["world"], r["ranger"], r["model"], r["seed"])] = r
    keys = sorted({k[1:] for k in by})
    out = []
    for part in (*factors, *others):
        rest = [f for f in factors if f != part] if part in factors else []
        contexts = (
            [frozenset(c) for n in range(len(rest) + 1) for c in itertools.combinations(rest, n)]
            if part in factors
            else [frozenset()]
        )
        succ: dict[str, list[float]] = {}
        coll: dict[str, list[float]] = {}
        for ctx in contexts:
            for k in keys:
                on, off = by.get((ctx, *k)), by.get((ctx | {part}, *k))
                if on is None or off is None:
                    continue
                succ.setdefault(k[0], []).append(float(on["success"]) - float(off["success"]))
                coll.setdefault(k[0], []).append(float(on["collision"]) - float(off["collision"]))
        ds, dslo, dshi = _ci(succ)
        dc, dclo, dchi = _ci(coll)
        out.append(
            {
                "part": part,
                "what": PARTS[part],
                "design": "factorial" if part in factors else "leave-one-out",
                "pairs": sum(len(v) for v in succ.values()),
                "success": [round(ds, 4), round(dslo, 4), round(dshi, 4)],
                "collision": [round(dc, 4), round(dclo, 4), round(dchi, 4)],
            }
        )
    return out


def document(
    plan: Plan,
    worlds: Mapping[str, Mapping[str, Any]],
    runs: Sequence[Mapping[str, Any]],
    offs: Mapping[str, frozenset[str]],
    factors: Sequence[str],
    others: Sequence[str],
    wall_s: float,
    code: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The results file: the plan, every run, each cell's rates and each part's effect."""
    meta = navigate_document(plan, worlds, runs, wall_s, "2 local processes", code)["meta"]
    meta["bench"] = "ablate"
    meta["factors"], meta["others"] = list(factors), list(others)
    meta["worlds_run"] = sum(w["passable"] for w in worlds.values())
    cell_rows = []
    for spec, off in offs.items():
        rs = [r for r in runs if r["controller"] == spec]
        if rs:
            cell_rows.append({"spec": spec, "off": sorted(off)} | rates(rs))
    return {
        "bench": "ablate",
        "meta": meta,
        "cells": cell_rows,
        "effects": effects(runs, offs, factors, others),
        "runs": list(runs),
    }


def _signed(x: float) -> str:
    return f"{100 * x:+.1f}"


def _effect_rows(doc: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    head = ["part", "what it is", "design", "pairs", "Δ success, pp [95 % CI]", "Δ collision, pp"]
    rows = []
    for e in doc["effects"]:
        s, c = e["success"], e["collision"]
        rows.append(
            [
                e["part"],
                e["what"],
                e["design"],
                str(e["pairs"]),
                f"{_signed(s[0])} [{_signed(s[1])}, {_signed(s[2])}]",
                f"{_signed(c[0])} [{_signed(c[1])}, {_signed(c[2])}]",
            ]
        )
    return head, rows


def _cell_rows(doc: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    head = ["parts off", "runs", "success", "collision", "timeout"]
    rows = [
        [
            ", ".join(c["off"]) or "(none: today's cm)",
            str(c["runs"]),
            f"{100 * c['success']:.0f} %",
            f"{100 * c['collision']:.0f} %",
            f"{100 * c['timeout']:.0f} %",
        ]
        for c in sorted(doc["cells"], key=lambda c: (len(c["off"]), c["off"]))
    ]
    return head, rows


def _header(doc: Mapping[str, Any]) -> str:
    m = doc["meta"]
    code = m["code"].get("commit", m["code"].get("package"))
    dirty = " (dirty)" if m["code"].get("dirty") else ""
    if m["code"].get("changed_during_run"):
        dirty += " (CHANGED DURING THE RUN: not a result)"
    return (
        f"corpus {m['corpus']}: {m['worlds_run']} worlds "
        f"({', '.join(m['split']['worlds_in'])}), {', '.join(m['configs'])}; factorial over "
        f"{', '.join(m['factors'])}; leave-one-out: {', '.join(m['others']) or 'none'}; "
        f"{m['runs']} runs in {m['wall_s']} s; code {str(code)[:12]}{dirty}"
    )


def format_text(doc: Mapping[str, Any]) -> str:
    parts = [_header(doc), ""]
    for head, rows in (_effect_rows(doc), _cell_rows(doc)):
        parts.append(plain_table(head, rows))
        parts.append("")
    return "\n".join(parts).rstrip() + "\n"


def format_markdown(doc: Mapping[str, Any]) -> str:
    head, rows = _effect_rows(doc)
    chead, crows = _cell_rows(doc)
    return (
        _header(doc)
        + "\n\nWhat each part earns (on minus off, percentage points, paired run for run):\n\n"
        + md_table(head, rows)
        + "\n\nEvery cell:\n\n"
        + md_table(chead, crows)
        + "\n"
    )


def update_doc(path: str, doc: Mapping[str, Any]) -> None:
    """Rewrite ``path``'s ablate block; ValueError when it has none."""
    rewrite_block(path, DOC_BEGIN, DOC_END, format_markdown(doc))


def main(
    corpus: str = "barn",
    factors: Sequence[str] | None = None,
    others: Sequence[str] | None = None,
    configs: Sequence[tuple[str, str]] | None = None,
    budget: int = BUDGET,
    quick: bool = False,
    as_json: bool = False,
    markdown: bool = False,
    out_dir: str | None = None,
    workers: int = MAX_WORKERS,
    barn_dir: str | None = None,
    doc_file: str | None = None,
) -> int:
    """``hsoc bench ablate``: plan, run, print, write the files."""
    fs = tuple(factors) if factors is not None else (QUICK_FACTORS if quick else FACTORS)
    if others is None:
        others = () if quick else tuple(p for p in PARTS if p not in fs)
    try:
        offs = cells(fs, others)
        plan = make_plan(corpus, list(offs), configs or CONFIGS, 1, budget, False, barn_dir)
    except (CorpusError, ValueError) as e:
        print(f"hsoc bench ablate: {e}", file=sys.stderr)
        return 2
    if quick:
        plan = Plan(
            plan.corpus,
            tuple(evenly(list(plan.worlds), QUICK_WORLDS)),
            plan.controllers,
            plan.configs[:1],
            plan.seeds,
            plan.budget,
            True,
        )
    code = code_version()
    t0 = time.monotonic()
    worlds, runs = run_local(plan, workers, Progress("bench ablate", quiet=as_json))
    wall = time.monotonic() - t0
    doc = document(plan, worlds, runs, offs, fs, tuple(others), wall, code_at_start_and_end(code))
    notes = []
    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)
        path = os.path.join(out_dir, "ablate.json")
        write_json(path, doc)
        notes.append(f"wrote {path}")
    if doc_file is not None:
        try:
            update_doc(doc_file, doc)
        except (OSError, ValueError) as e:
            print(f"hsoc bench ablate: {e}", file=sys.stderr)
            return 2
        notes.append(f"rewrote the ablate block of {doc_file}")
    if as_json:
        print(json.dumps(doc))
    else:
        print(format_markdown(doc) if markdown else format_text(doc))
    for n in notes:
        print(f"bench ablate: {n}", file=sys.stderr)
    return 0
