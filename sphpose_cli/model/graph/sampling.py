"""Feature sampling (paper §3.3): Poisson-disc points inside a mask, bilinear feature look-up.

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
import torch.nn.functional as F
from scipy.stats import qmc

from sphpose_cli.errors import SphposeError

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


def uv_to_grid(uv: torch.Tensor, image_hw: tuple[int, int]) -> torch.Tensor:
    """Pixel coordinates to ``grid_sample`` coordinates (align_corners=False), any map size.

    Args:
        uv: (N, 2) float pixels (u, v), pixel centres at integers.
        image_hw: (H, W) of the image the pixels refer to.
    Returns:
        (1, 1, N, 2) normalised (x, y) in [-1, 1] at the image's outer pixel edges.
    """
    H, W = image_hw
    scale = uv.new_tensor([2.0 / W, 2.0 / H])
    return ((uv + 0.5) * scale - 1.0).view(1, 1, -1, 2)


def sample_feature_maps(feature_maps: list[torch.Tensor], uv: torch.Tensor,
                        image_hw: tuple[int, int]) -> torch.Tensor:
    """Bilinear look-up of multi-scale feature maps at pixel positions, concatenated.

    Args:
        feature_maps: list of (1, C_i, H_i, W_i) float tensors, each covering the whole image
            (stride ``H / H_i``; non-integer strides are fine).
        uv: (N, 2) float pixels (u, v) of the image, pixel centres at integers.
        image_hw: (H, W) image size in pixels.
    Returns:
        (N, ΣC_i) features, differentiable w.r.t. the maps (and uv).
    """
    if not feature_maps:
        raise SphposeError("sample_feature_maps: no feature maps")
    grid = uv_to_grid(uv.to(feature_maps[0].dtype), image_hw)
    out = []
    for fm in feature_maps:
        if fm.dim() != 4 or fm.shape[0] != 1:
            raise SphposeError(f"feature map must be (1, C, H, W), got {tuple(fm.shape)}")
        s = F.grid_sample(fm, grid, mode="bilinear", padding_mode="border", align_corners=False)
        out.append(s[0, :, 0, :].transpose(0, 1))
    return torch.cat(out, dim=1)
