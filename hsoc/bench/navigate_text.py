"""The tables of ``hsoc bench navigate``, as plain text and as Markdown, and the generated block
of a Markdown file (``--doc``) they fill.

Per controller and configuration: the success (collision) rate and the mean BARN score; run for
run, the learner against its twin without learning (and a trained arm against its fresh one);
success by difficulty band.
"""

from __future__ import annotations

import os
import re
import shutil
from collections.abc import Mapping
from typing import Any

from hsoc.bench.configs import config_label
from hsoc.bench.files import rewrite_block
from hsoc.bench.navigate_plan import BUDGET_FACTOR
from hsoc.bench.summary import sign_test


def _pct(x: float) -> str:
    """A rate as a whole percentage."""
    return f"{100 * x:.0f}%"


def _rows(doc: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    """The main table: per controller and configuration, success (collisions) and score."""
    table = doc["summary"]["table"]
    configs = doc["meta"]["configs"]
    head = ["controller", *configs]
    rows = []
    for ctl in doc["meta"]["controllers"]:
        row = [ctl]
        for cfg in configs:
            s = table.get(ctl, {}).get(cfg)
            row.append(
                "-"
                if s is None
                else f"{_pct(s['success'])} ({_pct(s['collision'])} col) {s['score']:.3f}"
            )
        rows.append(row)
    return head, rows


def _band_rows(doc: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    """Success per controller, configuration and difficulty band."""
    bands = doc["summary"]["bands"]
    labels: list[str] = []
    for b in bands:
        if b["band"] not in labels:
            labels.append(b["band"])
    head = ["controller", "config", *labels]
    cell = {(b["controller"], b["config"], b["band"]): b for b in bands}
    rows = []
    for ctl in doc["meta"]["controllers"]:
        for cfg in doc["meta"]["configs"]:
            vals = [cell.get((ctl, cfg, lab)) for lab in labels]
            if all(v is None for v in vals):
                continue
            rows.append(
                [ctl, cfg]
                + ["-" if v is None else f"{_pct(v['success'])} of {v['runs']}" for v in vals]
            )
    return head, rows


def plain_table(head: list[str], rows: list[list[str]]) -> str:
    """``head`` and ``rows`` as a plain-text table, columns padded to their widest cell."""
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def md_table(head: list[str], rows: list[list[str]]) -> str:
    """``head`` and ``rows`` as a Markdown table."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _header(doc: Mapping[str, Any]) -> str:
    """The line above the tables: the corpus, the plan, the run's time and its code."""
    m = doc["meta"]
    n_worlds = sum(w["passable"] for w in doc["worlds"].values())
    code = str(m["code"].get("commit", m["code"].get("package")))[:12]
    if m["code"].get("dirty"):
        code += " (dirty)"
    if m["code"].get("changed_during_run"):
        code += " (CHANGED DURING THE RUN: not a result)"
    trained = ""
    if m.get("train"):
        t = m["train"]
        met = "; ".join(
            f"{x['controller']} {x['config']}: {x['captures']} captures, {x['collisions']} "
            f"collisions"
            for x in t["met"]
        )
        trained = (
            f"; the @ arms first learned through {t['corpus']} ({len(t['worlds'])} worlds, "
            f"{', '.join(t['split'])}; {met})"
        )
    return (
        f"corpus {m['corpus']}: {n_worlds} worlds ({', '.join(m['split']['worlds_in'])}), "
        f"{len(m['controllers'])} controllers, {len(m['configs'])} configurations, "
        f"{len(m['seeds'])} seed(s), budget {m['budget_steps']} steps (BARN's; other worlds: "
        f"{BUDGET_FACTOR:g}x a longer reference path's); {m['runs']} runs in "
        f"{m['wall_s']} s ({m['engine']}); code {code}{trained}"
    )


#: Controllers compared run for run when a bench has both: the learner and its twin without
#: learning (``ramp``: the same innate parts, a fixed switch).
PAIRS = (("cm", "ramp"),)


def _pair_rows(doc: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    """Per pair of :data:`PAIRS` in the bench and per configuration, the runs on the same world
    and seed compared by :func:`hsoc.bench.summary.sign_test` (captures, collisions; BARN: a
    success beats a failure, a timeout beats a collision)."""
    ctls = doc["meta"]["controllers"]
    by: dict[tuple[str, str, str, int], dict[str, tuple[int, int]]] = {}
    for r in doc["runs"]:
        key = (r["world"], r["ranger"], r["model"], r["seed"])
        by.setdefault(key, {})[r["controller"]] = (int(r["captures"]), int(r["collision"]))
    head = ["pair", "config", "pairs", "first better", "second better", "neither", "p (first)"]
    rows = []
    arms = (doc["meta"].get("train") or {}).get("arms", {})
    pairs_of = [*PAIRS, *((a, b) for a, b in arms.items()), *((a, "ramp") for a in arms)]
    for a, b in pairs_of:
        if a not in ctls or b not in ctls:
            continue
        for ranger, model in sorted({(k[1], k[2]) for k in by}):
            pairs = [(v[a], v[b]) for k, v in by.items() if k[1:3] == (ranger, model)]
            pairs = [(x, y) for x, y in pairs if x is not None and y is not None]
            better, worse, neither, p = sign_test(pairs)
            rows.append(
                [
                    f"{a} vs {b}",
                    config_label(ranger, model),
                    str(len(pairs)),
                    str(better),
                    str(worse),
                    str(neither),
                    f"{p:.2g}",
                ]
            )
    return head, rows


def format_text(doc: Mapping[str, Any]) -> str:
    """The tables as plain text: success (collision rate) and mean BARN score per cell."""
    parts = [_header(doc), "", "success (collisions) mean score", plain_table(*_rows(doc))]
    head, pairs = _pair_rows(doc)
    if pairs:
        parts += ["", "run for run (sign test)", plain_table(head, pairs)]
    parts += ["", "success by difficulty band", plain_table(*_band_rows(doc))]
    if doc["impassable"]:
        parts += ["", "impassable, not run: " + ", ".join(doc["impassable"])]
    return "\n".join(parts)


def format_markdown(doc: Mapping[str, Any]) -> str:
    """The same tables as Markdown."""
    parts = [_header(doc), "", "Success (collision rate) and mean BARN score:", ""]
    parts += [md_table(*_rows(doc))]
    head, pairs = _pair_rows(doc)
    if pairs:
        parts += [
            "",
            "Run for run, same world and seed (sign test; p: the chance of the first's wins or "
            "more if each decided pair were a coin toss):",
            "",
            md_table(head, pairs),
        ]
    parts += ["", "Success by difficulty band:", "", md_table(*_band_rows(doc))]
    if doc["impassable"]:
        parts += ["", "Impassable, not run: " + ", ".join(doc["impassable"])]
    return "\n".join(parts)


# ---------------------------------------------------------------- the generated block of a doc

#: The block of a Markdown file that ``--doc FILE`` rewrites (one per corpus).
DOC_BEGIN = "<!-- hsoc bench navigate --worlds {corpus}: generated, do not edit by hand -->"
DOC_END = "<!-- end of hsoc bench navigate --worlds {corpus} -->"


def update_doc(path: str, doc: Mapping[str, Any], png: str | None = None) -> None:
    """Rewrite ``path``'s block for this corpus with the Markdown tables; ``png`` is copied
    beside it, to ``img/navigate_<corpus>.png``, and linked. ``ValueError`` when the file has
    no such block (it is never appended blindly)."""
    corpus = doc["meta"].get("block", doc["meta"]["corpus"])
    begin, end = DOC_BEGIN.format(corpus=corpus), DOC_END.format(corpus=corpus)
    with open(path, encoding="utf-8") as f:
        text = f.read()
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:  # checked before the PNG is copied
        raise ValueError(f"{path}: no block '{begin}' ... '{end}' to rewrite")
    body = format_markdown(doc)
    if png is not None:
        rel = f"img/navigate_{re.sub(r'[^A-Za-z0-9_-]+', '_', corpus).strip('_')}.png"
        dest = os.path.join(os.path.dirname(os.path.abspath(path)), rel)
        os.makedirs(os.path.dirname(dest), exist_ok=True)
        if os.path.abspath(png) != dest:
            shutil.copyfile(png, dest)
        body += f"\n\n![success against difficulty, {corpus}]({rel})"
    rewrite_block(path, begin, end, body + "\n")
