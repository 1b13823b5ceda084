"""The PNG of ``hsoc bench navigate --out``: success against difficulty band.

Needs matplotlib (the ``plots`` extra); without it the bench writes everything else and says so.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def write_plot(doc: Mapping[str, Any], path: str) -> str | None:
    """A PNG of success rate against difficulty band, one line per controller and one panel per
    configuration; the reason when it cannot be drawn (no matplotlib), else None."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return "no PNG: matplotlib is not installed (pip install 'hsoc[plots]')"
    bands = doc["summary"]["bands"]
    configs = doc["meta"]["configs"]
    labels: list[str] = []
    for b in sorted(bands, key=lambda b: b["order"]):
        if b["band"] not in labels:
            labels.append(b["band"])
    cols = min(2, len(configs))
    rows = (len(configs) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 3.6 * rows), squeeze=False)
    for ax, cfg in zip(axes.flat, configs, strict=False):
        for ctl in doc["meta"]["controllers"]:
            cells = [b for b in bands if b["controller"] == ctl and b["config"] == cfg]
            if not cells:
                continue
            ys = {b["band"]: b["success"] for b in cells}
            xs = [i for i, lab in enumerate(labels) if lab in ys]
            ax.plot(xs, [ys[labels[i]] for i in xs], marker="o", label=ctl)
        ax.set_title(cfg)
        ax.set_xticks(range(len(labels)), labels, rotation=20, fontsize=8)
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("success")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(configs) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(f"hsoc bench navigate: {doc['meta']['corpus']} (harder to the right)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return None
