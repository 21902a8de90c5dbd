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
    """Per-instance errors: obj_id (N,) int64; add_m, adds_m (N,) float64 metres (inf = miss);
    frame (N, 2) int64 ``(scene_id, im_id)`` of each instance, or None (no paired estimate)."""

    obj_id: np.ndarray
    add_m: np.ndarray
    adds_m: np.ndarray
    frame: np.ndarray | None = None


def load_errors(path: str | Path) -> Errors:
    """``errors.csv`` as arrays; a missing or malformed file is the reader's InputError naming it."""
    rows = read_errors_csv(path)
    frame = np.array([(r.scene_id, r.im_id) for r in rows], dtype=np.int64).reshape(-1, 2)
    return Errors(*error_arrays(rows), frame=frame)


def _distances(metric: Metric, err: Errors, symmetric_ids: set[int],
               diameters_m: dict[int, float]) -> tuple[np.ndarray, np.ndarray | None, np.ndarray] | None:
    """``(d (M,) metres, thr (M,) metres or None, sel (N,) bool)`` of ``metric``'s subset; None
    when it is empty. ``thr``: 0.1 × diameter per instance (``acc01d`` only)."""
    sym = np.isin(err.obj_id, sorted(symmetric_ids))
    sel = sym if metric.subset == "symmetric" else np.ones(err.obj_id.shape, bool)
    if not sel.any():
        return None
    if metric.distance == "adds":
        d = err.adds_m
    elif metric.distance == "add":
        d = err.add_m
    elif metric.distance == "add_or_s":
        d = np.where(sym, err.adds_m, err.add_m)
    else:
        raise ValueError(f"unknown distance {metric.distance!r}")
    if metric.kind == "auc":
        return d[sel], None, sel
    if metric.kind == "acc01d":
        ids = err.obj_id[sel]
        unknown = sorted(set(ids.tolist()) - set(diameters_m))
        if unknown:
            raise ValueError(f"no diameter for object(s) {unknown}")
        return d[sel], 0.1 * np.array([diameters_m[int(i)] for i in ids], dtype=np.float64), sel
    raise ValueError(f"unknown metric kind {metric.kind!r}")


def _score(metric: Metric, d: np.ndarray, thr: np.ndarray | None) -> float:
    """Percent: VOCap AUC of ``d`` (``auc``) or the share of ``d < thr`` (``acc01d``, strict)."""
    if metric.kind == "auc":
        return 100.0 * vocap_auc_fraction(d, AUC_MAX_M)
    return 100.0 * acc_below(d, thr, strict=True)


def compute_metric(metric: Metric, err: Errors, symmetric_ids: set[int],
                   diameters_m: dict[int, float]) -> tuple[float | None, int]:
    """Value (percent) of ``metric`` over ``err`` and the number of instances it pooled.

    symmetric_ids: the dataset's ADD(-S) symmetric set; diameters_m: {obj_id: metres}.
    ``auc``: VOCap AUC up to :data:`~sphpose_cli.eval.metrics.AUC_MAX_M`; ``acc01d``: share of
    instances with ``d < 0.1 × diameter`` (strict). Returns ``(None, 0)`` when the subset is
    empty (e.g. no symmetric object).
    """
    got = _distances(metric, err, symmetric_ids, diameters_m)
    if got is None:
        return None, 0
    d, thr, _ = got
    return _score(metric, d, thr), int(d.size)


def paired_noise(metric: Metric, a: Errors, b: Errors, symmetric_ids: set[int], diameters_m: dict[int, float],
                 n_boot: int = 1000, seed: int = 0) -> float | None:
    """Standard error (points) of ``metric(a) − metric(b)`` when both score the same instances.

    A bootstrap over the test *frames* (an image's instances share its clutter and occlusion, so
    a frame is resampled whole): ``n_boot`` draws of the frames with replacement, both variants
    scored on each draw, the standard deviation of the differences. It measures the test set's
    sampling noise for a paired comparison, not the spread over training seeds. None when ``a`` and
    ``b`` are not the same instances in the same order (or have no frame ids).
    """
    if a.frame is None or b.frame is None or a.obj_id.shape != b.obj_id.shape:
        return None
    if not (np.array_equal(a.obj_id, b.obj_id) and np.array_equal(a.frame, b.frame)):
        return None
    ga = _distances(metric, a, symmetric_ids, diameters_m)
    gb = _distances(metric, b, symmetric_ids, diameters_m)
    if ga is None or gb is None:
        return None
    frames, inv = np.unique(a.frame[ga[2]], axis=0, return_inverse=True)
    inv = np.asarray(inv).reshape(-1)
    rng = np.random.default_rng(seed)
    diffs = np.empty(n_boot)
    for k in range(n_boot):
        take = np.repeat(np.arange(inv.size), np.bincount(rng.integers(0, len(frames), len(frames)),
                                                          minlength=len(frames))[inv])
        diffs[k] = (_score(metric, ga[0][take], None if ga[1] is None else ga[1][take])
                    - _score(metric, gb[0][take], None if gb[1] is None else gb[1][take]))
    return float(np.std(diffs, ddof=1))
