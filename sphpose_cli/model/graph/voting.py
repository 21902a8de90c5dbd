"""Keypoint voting (paper §4.1 "Hough voting manner", after PVN3D's ``MeanShiftTorch``).

Every vertex casts one vote per keypoint, ``vertex + kp_offset``. Per keypoint a Gaussian
MeanShift (bandwidth in metres) runs from a subset of the votes (seeds) over at most
``vote_cap`` votes, so the cost is O(seeds · cap · iterations) instead of O(N²); the mode with
the most votes within one bandwidth wins. As in PVN3D, the centre's cluster selects the voting
vertices of the other keypoints.
"""

from __future__ import annotations

import numpy as np
import torch

from sphpose_cli.config import GraphConfig


def _np(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().double().numpy()
    return np.asarray(x, dtype=np.float64)


def meanshift_mode(votes: np.ndarray, bandwidth_m: float, rng: np.random.Generator,
                   cap: int = 1000, n_seeds: int = 128, max_iter: int = 300) -> np.ndarray:
    """Densest mode of 3D votes by Gaussian MeanShift.

    Args:
        votes: (N, 3) metres, N ≥ 1.
        bandwidth_m: Gaussian σ and the neighbourhood radius counting a mode's support, metres.
        rng: picks the capped subset and the seeds (seeded → deterministic).
        cap: at most this many votes enter the kernel sums.
        n_seeds: starting points, drawn from the (capped) votes.
        max_iter: iteration cap; a seed stops once it moves < bandwidth·1e-3 (all stopped: done).
    Returns:
        (3,) the mode with the most votes within ``bandwidth_m``, metres.
    """
    return meanshift_modes(np.asarray(votes, np.float64)[None], bandwidth_m, rng, cap, n_seeds, max_iter)[0]


def meanshift_modes(votes: np.ndarray, bandwidth_m: float, rng: np.random.Generator,
                    cap: int = 1000, n_seeds: int = 128, max_iter: int = 300) -> np.ndarray:
    """:func:`meanshift_mode` for G independent vote sets of equal size at once (vectorised).

    Every set uses the same capped subset and seed rows (one draw from ``rng``), so the sets
    cost one batched kernel sum per iteration instead of G Python loops.

    Args:
        votes: (G, N, 3) metres, N ≥ 1. bandwidth_m, cap, n_seeds, max_iter: as
            :func:`meanshift_mode`.
    Returns:
        (G, 3) the mode of each set with the most votes within ``bandwidth_m``, metres.
    """
    votes = np.asarray(votes, np.float64)
    G, N, _ = votes.shape
    v = votes if N <= cap else votes[:, rng.choice(N, size=cap, replace=False)]
    M = v.shape[1]
    s = (v if M <= n_seeds else v[:, rng.choice(M, size=n_seeds, replace=False)]).copy()   # (G, S, 3)
    inv = -0.5 / (bandwidth_m * bandwidth_m)
    vv = (v * v).sum(-1)                                          # (G, M)
    active = np.ones(s.shape[:2], dtype=bool)                     # seeds still moving
    for _ in range(max_iter):
        rows = np.nonzero(active.any(axis=1))[0]
        if len(rows) == 0:
            break
        a = s[rows]                                                # (g, S, 3)
        d2 = (a * a).sum(-1)[:, :, None] + vv[rows, None, :] - 2.0 * a @ v[rows].transpose(0, 2, 1)
        w = np.exp(np.maximum(d2, 0.0) * inv)                      # (g, S, M)
        a_new = (w @ v[rows]) / np.maximum(w.sum(-1, keepdims=True), 1e-300)
        moving = np.abs(a_new - a).max(axis=-1) >= bandwidth_m * 1e-3
        upd = active[rows]
        a[upd] = a_new[upd]
        s[rows] = a
        active[rows] = upd & moving
    d2 = ((s[:, :, None, :] - v[:, None, :, :]) ** 2).sum(-1)      # (G, S, M)
    support = (d2 < bandwidth_m * bandwidth_m).sum(-1)
    return s[np.arange(G), np.argmax(support, axis=1)]


def vote_keypoints(points, kp_offsets, cfg: GraphConfig, voters=None,
                   rng: np.random.Generator | None = None) -> np.ndarray:
    """Cluster every keypoint's votes into one position.

    Args:
        points: (V, 3) vertex positions (decoder ``vertices``), metres camera frame; numpy or
            torch.
        kp_offsets: (V, K+1, 3) keypoint − vertex, metres; the last keypoint is the centre.
        cfg: uses ``vote_bandwidth_m``, ``vote_cap``, ``vote_seeds``, ``vote_max_iter``,
            ``eval_seed``.
        voters: optional (V,) bool, vertices allowed to vote (e.g. those on the mask).
        rng: numpy Generator; default ``default_rng(cfg.eval_seed)``.
    Returns:
        (K+1, 3) float64 keypoints, metres camera frame.
    """
    pts, off = _np(points), _np(kp_offsets)
    votes = pts[:, None, :] + off                                     # (V, K+1, 3)
    rng = np.random.default_rng(cfg.eval_seed) if rng is None else rng
    if voters is not None:
        m = np.asarray(voters, dtype=bool)
        if m.sum() >= 3:
            votes = votes[m]
    bw = cfg.vote_bandwidth_m
    args = dict(cap=cfg.vote_cap, n_seeds=cfg.vote_seeds, max_iter=cfg.vote_max_iter)
    centre = meanshift_mode(votes[:, -1], bw, rng, **args)
    near = np.linalg.norm(votes[:, -1] - centre, axis=1) < bw
    if near.sum() >= 3:
        votes = votes[near]
    out = np.empty((votes.shape[1], 3))
    out[-1] = centre
    out[:-1] = meanshift_modes(votes[:, :-1].transpose(1, 0, 2), bw, rng, **args)
    return out
