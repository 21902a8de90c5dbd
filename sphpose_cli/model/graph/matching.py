"""Filling the graph: vertex ↔ sample assignment (paper §3.4 and its matching ablation).

Each grid vertex is connected to its ``top_n`` closest Poisson-disc samples in the image. The
paper's *bipartite* matching then keeps one sample per vertex and no sample twice (Hungarian,
``scipy.optimize.linear_sum_assignment``); *closest* matching takes each vertex's nearest sample,
which repeats some samples and misses others (the "repeat and missing points" of the paper).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from sphpose_cli.config import MATCHINGS
from sphpose_cli.errors import SphposeError

# Cost added to pairs outside a vertex's top-N. Larger than any pixel distance, so the
# Hungarian solution uses as few such pairs as possible (none when a top-N matching exists),
# and still prefers the nearer ones among them.
_OUTSIDE_TOP_N = 1e6


def top_n_candidates(vertices_uv: np.ndarray, samples_uv: np.ndarray,
                     top_n: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``top_n`` closest samples of every vertex (KD-tree).

    Args:
        vertices_uv: (V, 2) pixels; samples_uv: (P, 2) pixels.
        top_n: neighbours per vertex (clipped to P).
    Returns:
        dist: (V, N) float64 pixels, ascending per row; idx: (V, N) int64 sample indices.
    """
    k = min(top_n, len(samples_uv))
    dist, idx = cKDTree(samples_uv).query(vertices_uv, k=k)
    return dist.reshape(len(vertices_uv), k), idx.reshape(len(vertices_uv), k).astype(np.int64)


def match_closest(vertices_uv: np.ndarray, samples_uv: np.ndarray) -> np.ndarray:
    """Closest matching: each vertex takes its nearest sample (duplicates allowed).

    Returns:
        (V,) int64 sample index per vertex.
    """
    return top_n_candidates(vertices_uv, samples_uv, 1)[1][:, 0]


def match_bipartite(vertices_uv: np.ndarray, samples_uv: np.ndarray, top_n: int) -> np.ndarray:
    """Bipartite matching on the top-N graph: one-to-one, minimum total pixel distance.

    The cost of a pair is its distance, plus a large constant outside the vertex's top-N
    neighbours. With P ≥ V every vertex gets a distinct sample; with P < V the V − P
    vertices left over take their nearest sample (so some repeat; only for tiny masks).

    Args:
        vertices_uv: (V, 2) pixels; samples_uv: (P, 2) pixels.
        top_n: neighbours per vertex considered free of the penalty.
    Returns:
        (V,) int64 sample index per vertex.
    """
    V = len(vertices_uv)
    d = np.linalg.norm(vertices_uv[:, None, :] - samples_uv[None, :, :], axis=-1)
    _, idx = top_n_candidates(vertices_uv, samples_uv, top_n)
    inside = np.zeros_like(d, dtype=bool)
    inside[np.arange(V)[:, None], idx] = True
    cost = np.where(inside, d, d + _OUTSIDE_TOP_N)
    rows, cols = linear_sum_assignment(cost)
    assign = np.argmin(d, axis=1).astype(np.int64)
    assign[rows] = cols
    return assign


def match(vertices_uv: np.ndarray, samples_uv: np.ndarray, top_n: int, method: str) -> np.ndarray:
    """Vertex → sample assignment by ``method`` (``"bipartite"`` or ``"closest"``).

    Returns:
        (V,) int64 sample index per vertex.
    """
    if method == "bipartite":
        return match_bipartite(vertices_uv, samples_uv, top_n)
    if method == "closest":
        return match_closest(vertices_uv, samples_uv)
    raise SphposeError(f"unknown matching {method!r}; expected one of {MATCHINGS}")


def assignment_cost(vertices_uv: np.ndarray, samples_uv: np.ndarray, assign: np.ndarray) -> float:
    """Total pixel distance of an assignment, Σ_v |uv_v − s_assign[v]|."""
    return float(np.linalg.norm(vertices_uv - samples_uv[assign], axis=1).sum())
