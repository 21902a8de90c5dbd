"""Accuracy-threshold curves as the YCB toolbox draws them (``plot_accuracy_keyframe.m``).

For each object: accuracy (fraction of instances, failures counted) against the distance
threshold from 0 to 0.1 m, for ADD and ADD-S, the VOCap AUC in the legend. One overview figure
``ALL.png`` pools every instance (ADD, ADD-S, ADD(-S)). matplotlib (Agg) is imported here only.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Sequence

import numpy as np

from sphpose_cli.eval.metrics import AUC_MAX_M, accuracy_curve, vocap_auc_fraction
from sphpose_cli.eval.scoring import ErrorRow
from sphpose_cli.eval.tables import ObjectSpec


def _panel(ax, d: np.ndarray, label: str, title: str, xlabel: str, color: str = "tab:red") -> None:
    x, y = accuracy_curve(d, AUC_MAX_M)
    auc = 100.0 * vocap_auc_fraction(d, AUC_MAX_M)
    xs = np.concatenate([[0.0], x, [AUC_MAX_M]])
    ys = np.concatenate([[0.0], y, [y[-1] if len(y) else 0.0]])
    ax.plot(xs, ys, color=color, linewidth=2.5, label=f"{label} AUC: {auc:.2f}")
    ax.set_xlim(0.0, AUC_MAX_M)
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("accuracy")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right")


def _figure(ncols: int):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.0 * ncols, 4.2))
    return fig, [fig.add_subplot(1, ncols, k + 1) for k in range(ncols)]


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def plot_curves(rows: Sequence[ErrorRow], objects: Sequence[ObjectSpec], out_dir: str | Path,
                label: str) -> list[Path]:
    """Write ``out_dir/<obj_id>_<name>.png`` per object with instances and ``out_dir/ALL.png``.

    Args:
        rows: error rows (metres).
        objects: dataset objects (order, names, symmetry).
        out_dir: folder for the PNGs (created).
        label: the method's name in the legends.
    Returns:
        the written paths.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    obj = np.array([r.obj_id for r in rows], dtype=np.int64)
    add = np.array([r.add_m for r in rows], dtype=np.float64)
    adds = np.array([r.adds_m for r in rows], dtype=np.float64)
    written = []
    for o in objects:
        m = obj == o.obj_id
        if not m.any():
            continue
        fig, (a1, a2) = _figure(2)
        _panel(a1, add[m], label, f"{o.name} (ADD)", "Average distance threshold in meter (non-symmetry)")
        _panel(a2, adds[m], label, f"{o.name} (ADD-S)", "Average distance threshold in meter (symmetry)",
               color="tab:blue")
        fig.tight_layout()
        path = out_dir / f"{o.obj_id:06d}_{_safe(o.name)}.png"
        fig.savefig(path, dpi=90)
        written.append(path)
    sym = np.isin(obj, [o.obj_id for o in objects if o.symmetric])
    fig, (a1, a2, a3) = _figure(3)
    _panel(a1, add, label, f"ALL, {len(rows)} instances (ADD)", "Average distance threshold in meter")
    _panel(a2, adds, label, "ALL (ADD-S)", "Average distance threshold in meter", color="tab:blue")
    _panel(a3, np.where(sym, adds, add), label, "ALL (ADD(-S))", "Average distance threshold in meter",
           color="tab:green")
    fig.tight_layout()
    path = out_dir / "ALL.png"
    fig.savefig(path, dpi=90)
    written.append(path)
    return written
