"""Suite metrics from the evaluator's per-instance ``errors.csv`` (percent).

``errors.csv`` (``sphpose eval``): one row per ground-truth instance,
``scene_id,im_id,obj_id,object,found,add_m,adds_m,re_deg,te_m``; distances in metres. A missing
detection (``found`` false, an empty or non-finite distance) counts as ``inf``: it stays in the
denominator (``../shared/specs/evaluation.md``, pitfall 1).

Our tables need subsets the evaluator's ``table_*.csv`` does not have (the symmetric objects
pooled), so the metrics are recomputed here with the evaluator's own curve functions
(:mod:`sphpose_cli.eval.metrics`: ``vocap_auc``, ``acc_below``).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sphpose_cli.ablation.suites import Metric
from sphpose_cli.errors import InputError

AUC_MAX_M = 0.1  # YCB-Video AUC limit, metres (fixed, not a diameter fraction)


@dataclass
class Errors:
    """Per-instance errors: obj_id (N,) int64; add_m, adds_m (N,) float64 metres (inf = miss)."""

    obj_id: np.ndarray
    add_m: np.ndarray
    adds_m: np.ndarray


def _distance(text: str | None, found: bool) -> float:
    if not found or text is None or text.strip() == "":
        return math.inf
    try:
        v = float(text)
    except ValueError:
        return math.inf
    return v if math.isfinite(v) else math.inf


def _truthy(text: str | None) -> bool:
    return str(text).strip().lower() in {"1", "true", "yes", "y", "t"}


def load_errors(path: str | Path) -> Errors:
    """Read ``errors.csv``; a missing file or column is an :class:`InputError` naming it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "errors.csv not found (did sphpose eval run?)")
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        need = {"obj_id", "found", "add_m", "adds_m"}
        missing = need - set(reader.fieldnames or [])
        if missing:
            raise InputError(path, f"missing column(s) {', '.join(sorted(missing))}")
        ids, add, adds = [], [], []
        for i, row in enumerate(reader, start=2):
            try:
                ids.append(int(row["obj_id"]))
            except (TypeError, ValueError):
                raise InputError(path, f"bad obj_id {row['obj_id']!r}", line=i) from None
            found = _truthy(row["found"])
            add.append(_distance(row["add_m"], found))
            adds.append(_distance(row["adds_m"], found))
    return Errors(np.asarray(ids, dtype=np.int64), np.asarray(add, dtype=np.float64),
                  np.asarray(adds, dtype=np.float64))


def vocap_auc(d_m: np.ndarray, max_m: float = AUC_MAX_M) -> float:
    """The YCB-Video toolbox AUC (``VOCap``) of distances ``d_m`` (N,) metres, in percent.

    The evaluator's :func:`sphpose_cli.eval.metrics.vocap_auc` ×100: with d₍₁₎ ≤ … ≤ d₍ₘ₎ the
    distances ≤ ``max_m`` and n = N (misses included), ``m/n − (1/(max_m·n))·Σ_{j<m} d₍ⱼ₎``.
    """
    from sphpose_cli.eval.metrics import vocap_auc as _vocap

    return 100.0 * _vocap(np.asarray(d_m, dtype=np.float64), max_m)


def accuracy_01d(d_m: np.ndarray, diameter_m: np.ndarray, fraction: float = 0.1) -> float:
    """LINEMOD accuracy in percent: share of instances with ``d < fraction × diameter`` (strict).

    d_m, diameter_m: (N,) metres (per instance). Empty input → 0.
    """
    from sphpose_cli.eval.metrics import acc_below

    thr = fraction * np.asarray(diameter_m, dtype=np.float64)
    return 100.0 * acc_below(np.asarray(d_m, dtype=np.float64), thr, strict=True)


def compute_metric(metric: Metric, err: Errors, symmetric_ids: set[int],
                   diameters_m: dict[int, float]) -> tuple[float | None, int]:
    """Value (percent) of ``metric`` over ``err`` and the number of instances it pooled.

    symmetric_ids: the dataset's ADD(-S) symmetric set; diameters_m: {obj_id: metres}.
    Returns ``(None, 0)`` when the subset is empty (e.g. no symmetric object).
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
        return vocap_auc(d), int(d.size)
    if metric.kind == "acc01d":
        ids = err.obj_id[sel]
        unknown = sorted(set(ids.tolist()) - set(diameters_m))
        if unknown:
            raise ValueError(f"no diameter for object(s) {unknown}")
        diam = np.array([diameters_m[int(i)] for i in ids], dtype=np.float64)
        return accuracy_01d(d, diam), int(d.size)
    raise ValueError(f"unknown metric kind {metric.kind!r}")
