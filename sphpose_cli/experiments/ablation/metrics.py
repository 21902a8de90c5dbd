"""Suite metrics (percent) from the evaluator's per-instance ``errors.csv``.

The file is read with the evaluator's own reader (:func:`sphpose_cli.eval.scoring.read_errors_csv`;
a missed detection is ``inf`` and stays in the denominator, ``../shared/specs/evaluation.md``,
pitfall 1). Our tables need subsets the evaluator's ``table_*.csv`` does not have (the symmetric
objects pooled), so the metrics are recomputed here with the evaluator's curve functions
(:func:`~sphpose_cli.eval.metrics.vocap_auc_fraction`, :func:`~sphpose_cli.eval.metrics.acc_below`),
times 100.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sphpose_cli.eval.metrics import AUC_MAX_M, acc_below, vocap_auc_fraction
from sphpose_cli.eval.scoring import read_errors_csv
from sphpose_cli.eval.tables import error_arrays
from sphpose_cli.experiments.ablation.suites import Metric


@dataclass
class Errors:
    """Per-instance errors: obj_id (N,) int64; add_m, adds_m (N,) float64 metres (inf = miss)."""

    obj_id: np.ndarray
    add_m: np.ndarray
    adds_m: np.ndarray


def load_errors(path: str | Path) -> Errors:
    """``errors.csv`` as arrays; a missing or malformed file is the reader's InputError naming it."""
    return Errors(*error_arrays(read_errors_csv(path)))


def compute_metric(metric: Metric, err: Errors, symmetric_ids: set[int],
                   diameters_m: dict[int, float]) -> tuple[float | None, int]:
    """Value (percent) of ``metric`` over ``err`` and the number of instances it pooled.

    symmetric_ids: the dataset's ADD(-S) symmetric set; diameters_m: {obj_id: metres}.
    ``auc``: VOCap AUC up to :data:`~sphpose_cli.eval.metrics.AUC_MAX_M`; ``acc01d``: share of
    instances with ``d < 0.1 × diameter`` (strict). Returns ``(None, 0)`` when the subset is
    empty (e.g. no symmetric object).
    """
    sym = np.isin(err.obj_id, sorted(symmetric_ids))
    sel = sym if metric.subset == "symmetric" else np.ones(err.obj_id.shape, bool)
    if not sel.any():
        return None, 0
    if metric.distance == "adds":
        d = err.adds_m
    elif metric.distance == "add":
        d = err.add_m
    elif metric.distance == "add_or_s":
        d = np.where(sym, err.adds_m, err.add_m)
    else:
        raise ValueError(f"unknown distance {metric.distance!r}")
    d = d[sel]
    if metric.kind == "auc":
        return 100.0 * vocap_auc_fraction(d, AUC_MAX_M), int(d.size)
    if metric.kind == "acc01d":
        ids = err.obj_id[sel]
        unknown = sorted(set(ids.tolist()) - set(diameters_m))
        if unknown:
            raise ValueError(f"no diameter for object(s) {unknown}")
        thr = 0.1 * np.array([diameters_m[int(i)] for i in ids], dtype=np.float64)
        return 100.0 * acc_below(d, thr, strict=True), int(d.size)
    raise ValueError(f"unknown metric kind {metric.kind!r}")
