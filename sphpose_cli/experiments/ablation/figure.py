"""The summary figure: one panel per suite, bars per variant (ours filled, the paper's hatched)."""

from __future__ import annotations

from pathlib import Path

from sphpose_cli.experiments.ablation.suites import SUITES
from sphpose_cli.experiments.ablation.tables import Row
from sphpose_cli.utils.atomic import atomic_path


def summary_figure(path: Path, tables: dict[str, list[Row]]) -> Path:
    """Write a PNG with one bar panel per suite in ``tables`` ({suite: rows}), first metric.

    Missing values (failed runs) are drawn as absent bars with "n/a" under the variant.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in tables if n in SUITES]
    cols = min(3, max(1, len(names)))
    rows_n = (len(names) + cols - 1) // cols
    fig, axes = plt.subplots(rows_n, cols, figsize=(4.2 * cols, 3.2 * rows_n), squeeze=False)
    for ax in axes.flat[len(names):]:
        ax.axis("off")
    for ax, name in zip(axes.flat, names):
        suite = SUITES[name]
        metric = suite.metrics[0]
        rows = tables[name]
        x = list(range(len(rows)))
        ours = [r.values.get(metric.column) for r in rows]
        paper = [suite.paper.get(r.variant, {}).get(metric.column) for r in rows]
        w = 0.38
        ax.bar([i - w / 2 for i in x], [v or 0.0 for v in ours], w, label="ours", color="tab:blue")
        ax.bar([i + w / 2 for i in x], [v or 0.0 for v in paper], w, label="paper",
               facecolor="none", edgecolor="tab:gray", hatch="//")
        for i, v in enumerate(ours):
            if v is not None:
                ax.text(i - w / 2, v + 1, f"{v:.0f}", ha="center", va="bottom", fontsize=7)
        ax.set_xticks(x, [r.variant + ("\n(n/a)" if v is None else "") for r, v in zip(rows, ours)],
                      fontsize=8)
        ax.set_ylim(0, 118)  # headroom for the legend and labels
        ax.set_title(f"{name}: {metric.label or metric.column}", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    if names:
        axes.flat[0].legend(fontsize=7, loc="upper center", ncol=2, frameon=False)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return Path(path)
