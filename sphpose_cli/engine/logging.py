"""Run-directory logs: ``metrics.jsonl`` (one JSON object a line) and ``loss_curve.png``.

Records carry ``"event"`` ("step" | "epoch"), ``"epoch"``, ``"global_step"`` (steps done when
written) and ``"world_size"``. On ``--resume`` the file is cut back to the checkpoint's
``global_step`` so that a killed run's extra lines do not appear twice.
"""

from __future__ import annotations

import json
import time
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


class TrainClock:
    """Training time, validation excluded, carried across resumes (the learning curve's x):
    ``wall_s`` seconds of the loop and ``cpu_s`` CPU seconds of this process. ``tick()`` adds
    the time since the last mark; ``mark()`` restarts it without adding (after validation)."""

    def __init__(self, wall_s: float = 0.0, cpu_s: float = 0.0):
        self.wall_s, self.cpu_s = wall_s, cpu_s
        self.mark()

    def mark(self) -> None:
        self._at = (time.perf_counter(), time.process_time())

    def tick(self) -> None:
        wall, cpu = self._at
        self.wall_s += time.perf_counter() - wall
        self.cpu_s += time.process_time() - cpu
        self.mark()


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


#: columns of ``learning_curve.csv``
CURVE_COLUMNS = ("train_min", "train_cpu_min", "epoch", "global_step", "val_adds_auc", "val_add_s_auc",
                 "rot_coarse_med_deg")


def write_learning_curve(metrics_path: str | Path, out_csv: str | Path, out_png: str | Path | None = None) -> int:
    """The validation metrics of a run against its training time (issue #13's learning curve).

    One row per validation of ``metrics.jsonl`` (validated epochs and ``train.val_minutes`` marks,
    by training time; a mark's ``epoch`` is the epochs completed, 0 in the object phase): ``train_min`` (wall minutes of training,
    validation excluded, summed over resumes), ``train_cpu_min`` (CPU minutes of the training
    process), ``epoch``, ``global_step``, ``val_adds_auc`` / ``val_add_s_auc`` (ALL ADD-S and
    ADD(-S) AUC, %), ``rot_coarse_med_deg`` (median symmetry-aware coarse-rotation error,
    degrees; empty without a rotation head). Written atomically; returns the row count.
    """
    import csv
    import io

    rows = sorted((r for r in read_metrics(metrics_path)
                   if r.get("event") in ("epoch", "val") and r.get("val_add_s_auc") is not None and "train_min" in r),
                  key=lambda r: r["train_min"])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CURVE_COLUMNS)
    for r in rows:
        w.writerow(["" if r.get(c) is None else (f"{r[c]:.6g}" if isinstance(r[c], float) else r[c])
                    for c in CURVE_COLUMNS])
    write_text(out_csv, buf.getvalue())
    if out_png is not None and rows:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        x = [r["train_min"] for r in rows]
        fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
        ax.plot(x, [r["val_adds_auc"] for r in rows], "o-", label="val ADD-S AUC")
        ax.plot(x, [r["val_add_s_auc"] for r in rows], "s-", label="val ADD(-S) AUC")
        ax.set_xlabel("training time (min, validation excluded)")
        ax.set_ylabel("AUC (%)")
        ax.set_ylim(0, 100)
        rot = [(xi, r["rot_coarse_med_deg"]) for xi, r in zip(x, rows) if r.get("rot_coarse_med_deg") is not None]
        if rot:
            ax2 = ax.twinx()
            ax2.plot([a for a, _ in rot], [b for _, b in rot], "^--", color="k", label="R_coarse median error")
            ax2.set_ylabel("R_coarse median error (deg)")
            ax2.set_ylim(0, 180)
            ax2.legend(fontsize=7, loc="upper center")
        ax.legend(fontsize=7, loc="upper left")
        fig.tight_layout()
        with atomic_path(out_png) as tmp:
            fig.savefig(tmp)
        plt.close(fig)
    return len(rows)
