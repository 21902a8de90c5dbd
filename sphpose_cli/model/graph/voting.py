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

from sphpose_cli.model.graph.config import GraphConfig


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
    v = votes if len(votes) <= cap else votes[rng.choice(len(votes), size=cap, replace=False)]
    seeds = v if len(v) <= n_seeds else v[rng.choice(len(v), size=n_seeds, replace=False)]
    s = seeds.copy()
    inv = -0.5 / (bandwidth_m * bandwidth_m)
    active = np.arange(len(s))                                   # seeds still moving
    for _ in range(max_iter):
        a = s[active]
        d2 = ((a[:, None, :] - v[None, :, :]) ** 2).sum(-1)     # (S_active, M)
        w = np.exp(d2 * inv)
        a_new = (w @ v) / np.maximum(w.sum(1, keepdims=True), 1e-300)
        moving = np.abs(a_new - a).max(axis=1) >= bandwidth_m * 1e-3
        s[active] = a_new
        active = active[moving]
        if len(active) == 0:
            break
    d2 = ((s[:, None, :] - v[None, :, :]) ** 2).sum(-1)
    support = (d2 < bandwidth_m * bandwidth_m).sum(1)
    return s[int(np.argmax(support))]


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
    for k in range(votes.shape[1] - 1):
        out[k] = meanshift_mode(votes[:, k], bw, rng, **args)
    return out
