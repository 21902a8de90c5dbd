"""Feature sampling (paper §3.3): Poisson-disc (or stratified) points inside a mask, bilinear
feature look-up for N objects.

Pixel convention (``geometry/camera.py``): the centre of pixel (row r, col c) is at (u, v) =
(c, r). A feature map of size (H_f, W_f) covering an (H, W) image has cells of
``H / H_f × W / W_f`` pixels; the centre of cell (i, j) is at ``u = (j + 0.5)·W/W_f − 0.5``.
With ``grid_sample(..., align_corners=False)`` a cell centre ``j`` has the normalised
coordinate ``(2j + 1)/W_f − 1``; substituting the cell ↔ pixel relation gives
``x_n = (2u + 1)/W − 1`` for every map, whatever its stride: the per-map rescaling of the
paper ("rescaled into feature maps from different layers according to their times of pooling")
is exactly this mapping. Outside the outermost cell centres values are clamped (``border``).
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.stats import qmc

from sphpose_cli.config import SAMPLERS
from sphpose_cli.errors import SphposeError
from sphpose_cli.model.crops import grid_sample_per_image, uv_to_crop

#: ``model.sampler`` values: scipy's Poisson-disc (the paper's) or the stratified stand-in.

# Bridson's maximal Poisson-disc sets in 2D hold about 0.55–0.65 points per r² of area;
# aiming at 0.5 leaves a margin so that one fill usually yields ≥ n points.
_DENSITY = 0.5
_RETRIES = 6


def points_in_mask(uv: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Which points fall on a True pixel of ``mask``.

    Args:
        uv: (N, 2) float pixels (u = column, v = row), pixel centres at integers.
        mask: (H, W) bool.
    Returns:
        (N,) bool; points outside the image are False.
    """
    cols = np.floor(uv[:, 0] + 0.5).astype(np.int64)
    rows = np.floor(uv[:, 1] + 0.5).astype(np.int64)
    H, W = mask.shape
    ok = (rows >= 0) & (rows < H) & (cols >= 0) & (cols < W)
    out = np.zeros(len(uv), dtype=bool)
    out[ok] = mask[rows[ok], cols[ok]]
    return out


def poisson_disc_in_mask(mask: np.ndarray, n: int, rng: np.random.Generator,
                         ncandidates: int = 15) -> np.ndarray:
    """Exactly ``n`` Poisson-disc points inside a mask (Bridson, via ``scipy.stats.qmc``).

    The radius is chosen from the mask area so that a maximal set holds ≥ n points; the
    mask's bounding box (pixel edges, ±0.5) is filled, points off the mask are dropped and
    ``n`` of the rest are kept at random (a subset of a Poisson-disc set is one too). If too
    few land inside, the radius shrinks by 0.8 and it retries. Pass a fresh random generator at
    training and ``np.random.default_rng(seed)`` at evaluation: the result is a pure function
    of the mask and the generator's state.

    Args:
        mask: (H, W) bool, at least one True pixel.
        n: number of points, ≥ 1.
        rng: numpy Generator.
        ncandidates: Bridson candidates per active sample.
    Returns:
        (n, 2) float64 pixels (u, v), all on True pixels of ``mask``.
    Raises:
        SphposeError: on an empty mask.
    """
    mask = np.asarray(mask, dtype=bool)
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        raise SphposeError("poisson_disc_in_mask: empty mask")
    lo = np.array([cols.min() - 0.5, rows.min() - 0.5])
    hi = np.array([cols.max() + 0.5, rows.max() + 0.5])
    radius = np.sqrt(_DENSITY * len(rows) / n)
    for _ in range(_RETRIES):
        engine = qmc.PoissonDisk(d=2, radius=radius, ncandidates=ncandidates, rng=rng,
                                 l_bounds=lo, u_bounds=hi)
        pts = engine.fill_space()
        pts = pts[points_in_mask(pts, mask)]
        if len(pts) >= n:
            keep = rng.choice(len(pts), size=n, replace=False)
            return pts[np.sort(keep)]
        radius *= 0.8
    # A mask of a few pixels cannot hold n separated points: fill with uniform jitter inside
    # random mask pixels (still exactly n points on the mask, no longer Poisson-disc).
    extra = n - len(pts)
    pick = rng.integers(0, len(rows), size=extra)
    jitter = rng.uniform(-0.5, 0.5, size=(extra, 2))
    more = np.stack([cols[pick], rows[pick]], axis=1) + jitter * 0.999
    return np.concatenate([pts, more], axis=0)


def stratified_mask_samples(mask: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Exactly ``n`` well-spread random points on a mask (stratified / jittered-grid sampling).

    A vectorised stand-in for :func:`poisson_disc_in_mask` (``model.sampler=stratified``):
    scipy's ``qmc.PoissonDisk`` runs a Python loop per point (≈0.1 s per object on 2 cores),
    which alone would exceed the ``mini`` training budget. Every mask pixel gets a uniform jitter
    inside itself; a square grid of side ``s`` (random offset) keeps one random point per
    occupied cell; ``s`` is chosen for ≈1.3·n cells and shrinks by 0.8 until ≥ n are occupied;
    n of them are kept at random. Masks with fewer than n pixels repeat pixels (fresh jitter).

    Args:
        mask: (H, W) bool, at least one True pixel. n: points. rng: numpy Generator.
    Returns:
        (n, 2) float64 pixels (u, v), all on True pixels of ``mask``.
    Raises:
        SphposeError: on an empty mask.
    """
    rows, cols = np.nonzero(np.asarray(mask, bool))
    A = len(rows)
    if A == 0:
        raise SphposeError("stratified_mask_samples: empty mask")
    base = np.stack([cols, rows], axis=1).astype(np.float64)
    s = np.sqrt(A / (1.3 * n))
    for _ in range(8):
        if A < n:
            break
        pts = base + rng.uniform(-0.5, 0.5, size=(A, 2)) * 0.999   # 0.999: stay inside the pixel
        cell = np.floor((pts + rng.uniform(0, s, size=2)) / s).astype(np.int64)
        key = cell[:, 0] * 1_000_003 + cell[:, 1]
        perm = rng.permutation(A)
        _, first = np.unique(key[perm], return_index=True)
        if len(first) >= n:
            pick = perm[first[rng.choice(len(first), size=n, replace=False)]]
            return pts[np.sort(pick)]
        s *= 0.8
    pick = rng.integers(0, A, size=n)
    return base[pick] + rng.uniform(-0.5, 0.5, size=(n, 2)) * 0.999


def mask_samples(mask: np.ndarray, n: int, rng: np.random.Generator, sampler: str = "poisson",
                 ncandidates: int = 15) -> np.ndarray:
    """``n`` points on a mask by ``sampler`` (:data:`SAMPLERS`): (n, 2) float64 pixels (u, v)."""
    if sampler == "poisson":
        return poisson_disc_in_mask(mask, n, rng, ncandidates)
    if sampler == "stratified":
        return stratified_mask_samples(mask, n, rng)
    raise SphposeError(f"model.sampler must be one of {SAMPLERS}, got {sampler!r}")


def uv_to_grid(uv: torch.Tensor, image_hw: tuple[int, int]) -> torch.Tensor:
    """Pixel coordinates to ``grid_sample`` coordinates (align_corners=False), any map size.

    Args:
        uv: (..., 2) float pixels (u, v), pixel centres at integers.
        image_hw: (H, W) of the image the pixels refer to.
    Returns:
        (..., 2) normalised (x, y), -1 and 1 at the image's outer pixel edges.
    """
    H, W = image_hw
    scale = uv.new_tensor([2.0 / W, 2.0 / H])
    return (uv + 0.5) * scale - 1.0


def sample_feature_maps(feature_maps: list[torch.Tensor], img_idx: torch.Tensor, uv: torch.Tensor,
                        image_hw: tuple[int, int], boxes: torch.Tensor | None = None) -> torch.Tensor:
    """Bilinear look-up of whole-image multi-scale maps at N objects' pixels, concatenated.

    One ``grid_sample`` call per map for all objects (``crops.grid_sample_per_image``); outside
    the outermost cell centres values are clamped (``border``).

    Args:
        feature_maps: list of (B, C_i, H_i, W_i) float tensors, each covering the whole image
            (stride ``H / H_i``; non-integer strides are fine).
        img_idx: (N,) long, the image of each object.
        uv: (N, P, 2) float pixels (u, v) of the image, pixel centres at integers.
        image_hw: (H, W) image size in pixels.
        boxes: None, or (N, 3) ``(c_u, c_v, side)`` pixels: the maps are then per-object crops
            (B = N, ``img_idx`` = 0..N-1) each covering its square box (``model/crops.py``,
            the zoom-in crops of ``model/zoom.py``).
    Returns:
        (N, P, ΣC_i) features, differentiable w.r.t. the maps (and uv).
    """
    if not feature_maps:
        raise SphposeError("sample_feature_maps: no feature maps")
    flat = uv_to_grid(uv, image_hw) if boxes is None else uv_to_crop(uv, boxes.to(uv))
    grid = flat[:, :, None, :]                                                         # (N, P, 1, 2)
    vals = [grid_sample_per_image(m, img_idx, grid, "border")[..., 0].transpose(1, 2) for m in feature_maps]
    return torch.cat(vals, dim=2)
