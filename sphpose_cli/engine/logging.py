"""Run-directory logs: ``metrics.jsonl`` (one JSON object a line) and ``loss_curve.png``.

Records carry ``"event"`` ("step" | "epoch"), ``"epoch"``, ``"global_step"`` (steps done when
written) and ``"world_size"``. On ``--resume`` the file is cut back to the checkpoint's
``global_step`` so that a killed run's extra lines do not appear twice.
"""

from __future__ import annotations

import json
from pathlib import Path

from sphpose_cli.utils.atomic import atomic_path, write_text


class MetricsLog:
    """Append-only JSONL writer; ``enabled=False`` (ranks > 0) writes nothing."""

    def __init__(self, path: str | Path, enabled: bool = True):
        self.path = Path(path)
        self.enabled = enabled

    def write(self, record: dict) -> None:
        if not self.enabled:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()

    def truncate_to(self, global_step: int) -> None:
        """Keep only records with ``global_step <= global_step`` (atomic rewrite)."""
        if not self.enabled or not self.path.is_file():
            return
        keep = [ln for ln in read_metrics(self.path) if int(ln.get("global_step", 0)) <= global_step]
        write_text(self.path, "".join(json.dumps(r) + "\n" for r in keep))


def read_metrics(path: str | Path) -> list[dict]:
    """All records of a ``metrics.jsonl`` (a torn last line from a killed run is skipped)."""
    out = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def plot_loss_curve(metrics_path: str | Path, out_png: str | Path) -> None:
    """Plot step losses (thin) and epoch means (dots) and validation ADD(-S) AUC (right axis)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    recs = read_metrics(metrics_path)
    steps = [r for r in recs if r.get("event") == "step"]
    epochs = [r for r in recs if r.get("event") == "epoch"]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    if steps:
        ax.plot([r["global_step"] for r in steps], [r["loss"] for r in steps], lw=0.8, label="loss (step)")
        for key in sorted({k for r in steps for k in r if k.startswith("loss_")}):
            ax.plot([r["global_step"] for r in steps if key in r], [r[key] for r in steps if key in r],
                    lw=0.6, alpha=0.6, label=key)
    if epochs:
        ax.plot([r["global_step"] for r in epochs], [r["loss"] for r in epochs], "o", label="loss (epoch)")
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    ax.set_yscale("log")
    val = [r for r in epochs if r.get("val_add_s_auc") is not None]
    if val:
        ax2 = ax.twinx()
        ax2.plot([r["global_step"] for r in val], [r["val_add_s_auc"] for r in val], "s-", color="k",
                 label="val ADD(-S) AUC")
        ax2.set_ylabel("val ADD(-S) AUC (%)")
        ax2.set_ylim(0, 100)
    ax.legend(fontsize=6, loc="upper right")
    fig.tight_layout()
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp)
    plt.close(fig)
