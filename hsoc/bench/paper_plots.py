"""The paper bench's learning curves: ``curves_<config>.png``, one per configuration.

Tables III, IV and clutter side by side: the cumulative collisions against captures of each
controller, median line and min-max band over seeds, the paper's final count as a star. Needs
matplotlib (the ``plots`` extra); without it the bench writes everything else and says so.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

from hsoc.bench.configs import CONFIG_LABELS
from hsoc.bench.paper_layout import CM_AFTER, CM_PAPER, CURVE_CONTROLLERS, PAPER, VERSUS, WORLDS

#: Each controller's colour ...
_COLOURS = {
    "cm": "C3",
    CM_AFTER: "C1",
    CM_PAPER: "C4",
    "ramp": "C5",
    "priority": "C0",
    "vfh": "C2",
    "blend": "C7",
}
#: ... and line: dashed and dotted, so the baselines stay visible where they lie on top of each
#: other.
_STYLES: dict[str, Any] = {"priority": "--", "vfh": ":", "blend": "-.", "ramp": (0, (3, 1, 1, 1))}


def write_plots(doc: Mapping[str, Any], out_dir: str) -> list[str] | str:
    """``curves_<config>.png`` per configuration (Tables III, IV and clutter side by side): the
    cumulative collisions against captures of each controller, median line and min-max band
    over seeds, the paper's final count as a star. Returns the files written, or the reason
    none were (matplotlib missing)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return "matplotlib is not installed (pip install 'hsoc[plots]'): no PNG written"
    summary = doc["summary"]
    written = []
    panels = [t for t in VERSUS if t in summary]
    for cfg in CONFIG_LABELS.values():
        fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 3.4), sharey=True)
        for ax, table in zip(axes, panels, strict=True):
            _panel(ax, summary, table, cfg)
        axes[0].set_ylabel("cumulative collisions", fontsize=8)
        axes[1].legend(fontsize=7, loc="upper left")
        fig.suptitle(
            "collisions against captures, median and range over "
            f"{len(doc['meta']['plan']['seeds'])}"
            " seeds",
            fontsize=9,
        )
        fig.tight_layout()
        path = os.path.join(out_dir, f"curves_{cfg.replace('/', '_')}.png")
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written


def _panel(ax: Any, summary: Mapping[str, Any], table: str, cfg: str) -> None:
    """One table's curves in configuration ``cfg`` on ``ax``."""
    for ctl in CURVE_CONTROLLERS:
        s = summary.get(table, {}).get(ctl, {}).get(cfg)
        if s is None:
            continue
        pts = s["curve"]
        k = [p["captures"] for p in pts]
        med = [p["median"] for p in pts]
        lo = [p["min"] for p in pts]
        hi = [p["max"] for p in pts]
        col = _COLOURS.get(ctl, "k")
        # one more point half a capture on, so the last level (a lone k = 0 too) shows
        k.append(k[-1] + 0.5)
        med, lo, hi = med + med[-1:], lo + lo[-1:], hi + hi[-1:]
        ls = _STYLES.get(ctl, "-")
        ax.step(k, med, where="post", color=col, label=ctl, lw=1.6, ls=ls)
        ax.fill_between(k, lo, hi, step="post", color=col, alpha=0.15, lw=0)
        ax.plot([k[-2]], [med[-1]], "o", color=col, ms=3)
    if table in PAPER:
        p = PAPER[table][cfg]
        ax.plot([p["captures"]], [p["collisions"]], "k*", ms=9, label="paper (end)")
    name = f"Table {table}" if table in PAPER else table.capitalize()
    ax.set_title(f"{name} ({WORLDS[table]}), {cfg}", fontsize=9)
    ax.set_xlabel("captures", fontsize=8)
    ax.set_xlim(-0.3, 15.3)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)
