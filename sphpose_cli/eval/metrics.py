"""Pose error functions and the YCB-Video toolbox's AUC (docs/evaluation.md).

Conventions: ``x_c = R @ x_m + t``; rotations (3, 3) (batched (B, 3, 3)), translations (3,)
((B, 3)) and model points (N, 3) in **metres**, model frame. Errors are metres / degrees.

- ``add``: mean_i ‖(R_e x_i + t_e) − (R_g x_i + t_g)‖ (toolbox ``add.m``, bop_toolkit ``add``).
- ``adi`` (ADD-S): mean over the ground-truth-posed points of the distance to the nearest
  estimate-posed point (toolbox ``adi.m``, bop_toolkit ``adi``: ground truth → estimate).
  Computed in the estimate's model frame: the nearest neighbour of ``R_eᵀ(R_g x_i + t_g − t_e)``
  among the model points, with one KD-tree per object (:class:`PointIndex`). This equals the
  camera-frame distance because ``R_e`` is a rotation (readers project onto SO(3)).
- ``re_deg``: acos(clip((tr(R_e R_gᵀ) − 1)/2)) in degrees; ``te``: ‖t_g − t_e‖.
"""

from __future__ import annotations

import os

import numpy as np
from scipy.spatial import cKDTree

from sphpose_cli.geometry.camera import transform_points

try:  # optional: the same exact search, about twice as fast per query (OpenMP threads)
    from pykdtree.kdtree import KDTree as _PyKDTree
except ImportError:  # pragma: no cover - exercised where pykdtree is absent
    _PyKDTree = None

#: Instances per batch in the batched error functions (bounds temporary memory to ~50 MB).
BATCH = 256


class PointIndex:
    """Nearest-neighbour index over one object's model points (N, 3) float64, metres.

    Uses pykdtree when installed, else :class:`scipy.spatial.cKDTree`; both are exact and
    return Euclidean distances (agreement to ~1e-16 m is tested).

    Args:
        points: (N, 3) model points, model frame, metres.
        backend: "auto", "pykdtree" or "scipy".
        workers: query threads; default every core this process may use (:func:`default_threads`).
            pykdtree's OpenMP pool is set to it for each query (threadpoolctl), scipy's ``workers``.
    """

    def __init__(self, points: np.ndarray, backend: str = "auto", workers: int | None = None):
        self.points = np.ascontiguousarray(points, dtype=np.float64)
        if backend == "auto":
            backend = "pykdtree" if _PyKDTree is not None else "scipy"
        if backend == "pykdtree" and _PyKDTree is None:
            raise ValueError("pykdtree is not installed")
        self.backend = backend
        self.workers = int(workers) if workers is not None else default_threads()
        ck = cKDTree(self.points, leafsize=16)
        #: The points' order in the tree's leaves: queries made from points in this order visit
        #: the tree coherently (fewer cache misses); a mean over the points does not depend on it.
        self.order = np.asarray(ck.indices, dtype=np.int64)
        self._tree = _PyKDTree(self.points, leafsize=16) if backend == "pykdtree" else ck

    def nearest(self, queries: np.ndarray) -> np.ndarray:
        """Distance from each query (M, 3) metres to its nearest model point: (M,) float64."""
        q = np.ascontiguousarray(queries, dtype=np.float64).reshape(-1, 3)
        if self.backend == "pykdtree":
            with _openmp_threads(self.workers):
                d, _ = self._tree.query(q, k=1)
        else:
            d, _ = self._tree.query(q, k=1, workers=self.workers)
        return np.asarray(d, dtype=np.float64).reshape(-1)


def default_threads() -> int:
    """Every core this process may run on (the CPU affinity mask), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _openmp_threads(n: int):
    """Context: OpenMP (pykdtree's libgomp) runs ``n`` threads; a no-op without threadpoolctl.

    A fresh ``threadpool_limits`` per call on purpose: a controller made once would miss OpenMP
    libraries loaded after it (torch's), and its library scan is small next to a batch of queries.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=n, user_api="openmp")


# --------------------------------------------------------------------------- single pose


def add(R_e: np.ndarray, t_e: np.ndarray, R_g: np.ndarray, t_g: np.ndarray, pts: np.ndarray) -> float:
    """ADD, metres: mean distance between corresponding model points under the two poses."""
    diff = transform_points(pts, R_e, t_e) - transform_points(pts, R_g, t_g)
    return float(np.linalg.norm(diff, axis=1).mean())


def adi(R_e: np.ndarray, t_e: np.ndarray, R_g: np.ndarray, t_g: np.ndarray, pts: np.ndarray,
        index: PointIndex | None = None) -> float:
    """ADD-S, metres: mean over GT-posed points of the distance to the nearest estimate-posed point.

    ``index`` is a :class:`PointIndex` over ``pts`` (built here when None).
    """
    index = index if index is not None else PointIndex(pts)
    return float(adi_batch(R_e[None], np.asarray(t_e)[None], R_g[None], np.asarray(t_g)[None], pts, index)[0])


def re_deg(R_e: np.ndarray, R_g: np.ndarray) -> np.ndarray:
    """Rotation error in degrees, (...) for R (..., 3, 3): acos(clip((tr(R_e R_gᵀ) − 1)/2))."""
    tr = np.einsum("...ij,...ij->...", np.asarray(R_e, dtype=np.float64), np.asarray(R_g, dtype=np.float64))
    return np.degrees(np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0)))


def te(t_e: np.ndarray, t_g: np.ndarray) -> np.ndarray:
    """Translation error ‖t_g − t_e‖, metres, (...) for t (..., 3)."""
    return np.linalg.norm(np.asarray(t_g, dtype=np.float64) - np.asarray(t_e, dtype=np.float64), axis=-1)


# --------------------------------------------------------------------------- batched


def add_batch(R_e: np.ndarray, t_e: np.ndarray, R_g: np.ndarray, t_g: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """ADD for B poses of one object: (B,) metres.

    Args:
        R_e, R_g: (B, 3, 3); t_e, t_g: (B, 3) metres; pts: (N, 3) metres, model frame.
    """
    out = np.empty(len(R_e))
    for s in range(0, len(R_e), BATCH):
        sl = slice(s, s + BATCH)
        dR = R_e[sl] - R_g[sl]                                   # (b, 3, 3)
        diff = pts @ dR.transpose(0, 2, 1) + (t_e[sl] - t_g[sl])[:, None, :]
        out[sl] = np.sqrt(np.einsum("bni,bni->bn", diff, diff)).mean(axis=1)
    return out


def adi_queries(R_e: np.ndarray, t_e: np.ndarray, R_g: np.ndarray, t_g: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """GT-posed points mapped into each estimate's model frame: (B, N, 3) metres.

    ``q_i = R_eᵀ (R_g x_i + t_g − t_e)``; its nearest model point is the ADD-S correspondence.
    """
    cam = pts @ np.transpose(R_g, (0, 2, 1)) + (t_g - t_e)[:, None, :]   # (B, N, 3): R_g x + t_g − t_e
    return cam @ R_e                                                       # rows: (R_eᵀ p)ᵀ = pᵀ R_e


def adi_batch(R_e: np.ndarray, t_e: np.ndarray, R_g: np.ndarray, t_g: np.ndarray, pts: np.ndarray,
              index: PointIndex) -> np.ndarray:
    """ADD-S for B poses of one object: (B,) metres. Arguments as :func:`add_batch`."""
    out = np.empty(len(R_e))
    n = len(pts)
    order = getattr(index, "order", None)
    if order is not None and len(order) == n:
        pts = pts[order]  # the GT points in the tree's order (same mean, faster queries)
    for s in range(0, len(R_e), BATCH):
        sl = slice(s, s + BATCH)
        q = adi_queries(R_e[sl], t_e[sl], R_g[sl], t_g[sl], pts)
        out[sl] = index.nearest(q.reshape(-1, 3)).reshape(-1, n).mean(axis=1)
    return out


def adi_bruteforce(R_e: np.ndarray, t_e: np.ndarray, R_g: np.ndarray, t_g: np.ndarray, pts: np.ndarray) -> float:
    """Reference ADD-S by an exact N×N search in the camera frame (``cdist``), metres. Slow."""
    from scipy.spatial.distance import cdist

    return float(cdist(transform_points(pts, R_g, t_g), transform_points(pts, R_e, t_e)).min(axis=1).mean())


# --------------------------------------------------------------------------- curves


def nan_to_inf(d: np.ndarray) -> np.ndarray:
    """Copy of ``d`` (float64) with NaN replaced by +inf: a NaN error is a failure (spec pitfall 1)."""
    d = np.array(d, dtype=np.float64, copy=True).reshape(-1)
    d[np.isnan(d)] = np.inf
    return d


#: the YCB-Video AUC limit, metres (fixed, not a diameter fraction).
AUC_MAX_M = 0.1


def vocap_auc_fraction(d: np.ndarray, max_dist: float = AUC_MAX_M) -> float:
    """Area under the accuracy-threshold curve, the YCB toolbox's ``VOCap``, literally. A fraction
    in [0, 1] (tables print ×100).

    Port of ``plot_accuracy_keyframe.m`` + ``VOCap.m``: ``D(D > max) = inf; d = sort(D);
    n = numel(d); acc = (1:n)/n``; keep finite ``rec = d``; ``mrec = [0; rec; max]``,
    ``mpre = [0; acc; acc(end)]``; running max of ``mpre``; sum the steps where ``mrec``
    changes, times ``1/max``. Closed form: ``m/n − (1/(max·n))·Σ_{j<m} d_(j)`` for the m sorted
    distances ≤ max (inclusive). No finite distance (or n = 0) gives 0 (PVN3D's ``cal_auc``).

    Args:
        d: (n,) distances, metres; inf (and NaN) = failure, still counted in n.
        max_dist: the curve's right end, metres (0.1 in the toolbox).
    """
    D = nan_to_inf(d)
    D[D > max_dist] = np.inf
    d_sorted = np.sort(D)
    n = d_sorted.size
    if n == 0:
        return 0.0
    acc = np.arange(1, n + 1, dtype=np.float64) / n
    keep = np.isfinite(d_sorted)
    rec, prec = d_sorted[keep], acc[keep]
    if rec.size == 0:
        return 0.0
    mrec = np.concatenate([[0.0], rec, [max_dist]])
    mpre = np.concatenate([[0.0], prec, [prec[-1]]])
    mpre = np.maximum.accumulate(mpre)
    i = np.nonzero(mrec[1:] != mrec[:-1])[0] + 1
    return float(np.sum((mrec[i] - mrec[i - 1]) * mpre[i]) * (1.0 / max_dist))


def acc_below(d: np.ndarray, thr, strict: bool = True) -> float:
    """Fraction of distances below a threshold, in [0, 1]; NaN/inf fail; 0 for n = 0.

    Args:
        d: (n,) distances, metres.
        thr: scalar or (n,) thresholds, metres (e.g. 0.1 × diameter per instance).
        strict: ``d < thr`` (LINEMOD 0.1d, DenseFusion's < 2 cm) when True, else ``d <= thr``.
    """
    D = nan_to_inf(d)
    if D.size == 0:
        return 0.0
    ok = D < thr if strict else D <= thr
    return float(np.mean(ok))


def accuracy_curve(d: np.ndarray, max_dist: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """The toolbox's plotted curve: sorted finite distances ≤ max (x, metres) and accuracy (y).

    Returns x (m,), y (m,) with ``y_j = j / n`` (n counts failures too).
    """
    D = nan_to_inf(d)
    D[D > max_dist] = np.inf
    d_sorted = np.sort(D)
    n = max(d_sorted.size, 1)
    y = np.arange(1, d_sorted.size + 1, dtype=np.float64) / n
    keep = np.isfinite(d_sorted)
    return d_sorted[keep], y[keep]
