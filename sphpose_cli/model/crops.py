"""Per-object look-ups in per-image maps (step 1 of the object stage): crop boxes, square crops,
bilinear samples of N objects' points, each in its own image, one ``grid_sample`` call per map.

Crop boxes are squares in pixels ``(c_u, c_v, side)`` around a mask's bounding box; crop
coordinates are ``grid_sample``'s ([-1, 1], u right, v down; ``x = (u − c_u) / (side / 2)``),
the frame of the rotation head's ``sample_points``. Rotations from a crop are allocentric
(``geometry.torch_rotations.ray_rotation``).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from sphpose_cli.model.heads import reference_depth


def mask_boxes(masks: list[np.ndarray], margin: float) -> np.ndarray:
    """Square crop boxes around masks.

    Args:
        masks: N (H, W) bool masks, each non-empty.
        margin: relative margin on each side of the bounding box's longer side.
    Returns:
        (N, 3) float64 ``(c_u, c_v, side)`` pixels; side = (1 + 2·margin)·max(w, h), ≥ 4.
    """
    out = np.zeros((len(masks), 3))
    for i, m in enumerate(masks):
        rows, cols = np.nonzero(m)
        u0, u1, v0, v1 = cols.min() - 0.5, cols.max() + 0.5, rows.min() - 0.5, rows.max() + 0.5
        side = max(u1 - u0, v1 - v0) * (1 + 2 * margin)
        out[i] = (0.5 * (u0 + u1), 0.5 * (v0 + v1), max(side, 4.0))
    return out


def jitter_boxes(boxes: torch.Tensor, shift: float, scale: float, u: torch.Tensor) -> torch.Tensor:
    """Crop boxes moved and resized at random, as GDR-Net's dynamic zoom-in does in training
    (``data.crop_shift``, ``data.crop_scale``): at inference a box comes from a predicted mask.

    Args:
        boxes: (N, 3) ``(c_u, c_v, side)`` pixels. shift: the largest move of the centre along
            each image axis, a fraction of the side. scale: the largest relative change of the
            side. u: (N, 3) uniform in [0, 1), the caller's seeded draw (u, v, side).
    Returns:
        (N, 3) ``(c_u + a_u·shift·side, c_v + a_v·shift·side, side·(1 + a_s·scale))`` with
        ``a = 2u − 1`` in [-1, 1).
    """
    a = (2 * u - 1).to(boxes)
    side = boxes[:, 2]
    return torch.stack([boxes[:, 0] + a[:, 0] * shift * side, boxes[:, 1] + a[:, 1] * shift * side,
                        side * (1 + a[:, 2] * scale)], 1)


def follow_box(z_ref: torch.Tensor, side_before: torch.Tensor, side_after: torch.Tensor) -> torch.Tensor:
    """The size prior ``fx · diameter / side`` of a box resized from ``side_before`` to
    ``side_after`` (both (N,) pixels): ``z_ref`` (N,) metres scaled by their ratio.

    Without depth the reference depth is read off the box, so a jittered box must move it as
    a predicted mask's box does at inference; the head's ``dz`` then learns the correction from
    what the crop shows, not a constant tied to the ground-truth box (session 25).
    """
    return z_ref * side_before / side_after


def jitter_crops(boxes: torch.Tensor, z_ref: torch.Tensor | None, d, u: torch.Tensor,
                 size_prior: bool) -> tuple[torch.Tensor, torch.Tensor | None]:
    """The training's crop jitter (``data.crop_shift`` / ``crop_scale`` of ``d``, the data config):
    ``boxes`` (N, 3) pixels moved by :func:`jitter_boxes` (``u`` (N, 3) the draw) and, when
    ``size_prior`` (no depth: ``z_ref`` (N,) metres is read off the box), ``z_ref`` following them
    (:func:`follow_box`). Returns the new ``(boxes, z_ref)``."""
    moved = jitter_boxes(boxes, d.crop_shift, d.crop_scale, u)
    if size_prior and z_ref is not None:
        z_ref = follow_box(z_ref, boxes[:, 2], moved[:, 2])
    return moved, z_ref


def crop_grid(size: int, like: torch.Tensor) -> torch.Tensor:
    """(S,) crop coordinates of the S cell centres along one side, in [-1, 1] (``like``'s device
    and dtype): cell j sits at ``(2 j + 1) / S − 1``, pixel ``c + that · side / 2``."""
    return (2 * torch.arange(size, device=like.device, dtype=like.dtype) + 1) / size - 1


def crop_maps(maps: torch.Tensor, img_idx: torch.Tensor, boxes: torch.Tensor, size: int,
              image_hw: tuple[int, int] | None = None) -> torch.Tensor:
    """Bilinear square crops of per-image maps (one ``grid_sample`` call for all boxes).

    Args:
        maps: (B, C, h, w) maps covering the whole (H, W) image (any resolution).
        img_idx: (N,) long image of each box. boxes: (N, 3) ``(c_u, c_v, side)`` image pixels.
        size: S, crop side in cells. image_hw: (H, W) of the image the boxes are in; default
            the maps' own size.
    Returns:
        (N, C, S, S); outside the image zeros.
    """
    B, C = maps.shape[:2]
    H, W = image_hw if image_hw is not None else maps.shape[-2:]
    N = boxes.shape[0]
    t = crop_grid(size, maps)                                                               # (S,)
    bx = boxes.to(maps)
    u = bx[:, None, 0] + t[None] * bx[:, None, 2] / 2                                      # (N, S)
    v = bx[:, None, 1] + t[None] * bx[:, None, 2] / 2
    gx = (2 * u + 1) / W - 1
    gy = (2 * v + 1) / H - 1
    grid = torch.stack([gx[:, None, :].expand(N, size, size), gy[:, :, None].expand(N, size, size)], -1)
    return grid_sample_per_image(maps, img_idx, grid, "zeros")


def grid_sample_per_image(maps: torch.Tensor, img_idx: torch.Tensor, grid: torch.Tensor,
                          padding_mode: str = "zeros") -> torch.Tensor:
    """Bilinear look-ups of per-object grids in their own image's map, one ``grid_sample`` call.

    The objects of each image are laid side by side in a padded (B, N_max·h, w, 2) grid, so the
    backward pass writes the maps' gradient once (slicing ``maps[b:b+1]`` per image costs a
    full-size zero fill of the gradient per slice, which dominated the CPU step time).

    Args:
        maps: (B, C, H, W). img_idx: (N,) long, image of each object.
        grid: (N, h, w, 2) ``grid_sample`` coordinates (align_corners=False) in [-1, 1].
        padding_mode: ``zeros`` | ``border``.
    Returns:
        (N, C, h, w), equal to ``grid_sample(maps[img_idx[i]:…+1], grid[i:i+1])`` per object.
    """
    B, C = maps.shape[:2]
    N, h, w, _ = grid.shape
    if N == 0:
        return maps.new_zeros((0, C, h, w))
    idx = img_idx.to(maps.device).long()
    counts = torch.bincount(idx, minlength=B)
    n_max = int(counts.max())
    order = torch.argsort(idx, stable=True)
    starts = torch.cumsum(counts, 0) - counts
    slot = torch.empty_like(idx)
    slot[order] = torch.arange(N, device=idx.device) - starts[idx[order]]
    big = grid.new_full((B, n_max, h, w, 2), -2.0)
    big[idx, slot] = grid.to(big.dtype)
    s = F.grid_sample(maps, big.reshape(B, n_max * h, w, 2), mode="bilinear", padding_mode=padding_mode,
                      align_corners=False)                                              # (B, C, n_max·h, w)
    s = s.reshape(B, C, n_max, h, w)
    return s[idx, :, slot]


def uv_to_crop(uv: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Pixels (N, P, 2) → crop coordinates (N, P, 2) of boxes (N, 3)."""
    return (uv - boxes[:, None, :2]) / (boxes[:, None, 2:3] / 2)


def object_geometry(objs: list[dict], K: torch.Tensor, depth_np, diam_table: torch.Tensor, margin: float,
                    like: torch.Tensor, with_z_ref: bool) -> dict:
    """The crop geometry of N objects.

    Args:
        objs: dicts with ``b`` (image index), ``cls`` (1-based), ``mask`` (H, W) bool; K: (B, 3, 3);
        depth_np: (B, H, W) metres (0 invalid) or None; diam_table: (J,) metres per class − 1;
        margin: the crop margin (``model.crop_margin``); like: a tensor giving device and dtype;
        with_z_ref: compute the reference depth (:func:`~sphpose_cli.model.heads.reference_depth`).
    Returns:
        dict ``b``, ``cls`` (N,) long, ``mask`` (N, 1, H, W) float, ``boxes`` (N, 3) pixels,
        ``K`` (N, 3, 3), ``diam`` (N,) metres, ``z_ref`` (N,) metres or None.
    """
    dev, dt = like.device, like.dtype
    masks_np = [o["mask"] for o in objs]
    geo = dict(b=torch.tensor([o["b"] for o in objs], device=dev),
               cls=torch.tensor([o["cls"] for o in objs], device=dev),
               boxes=torch.tensor(mask_boxes(masks_np, margin), dtype=dt, device=dev),
               mask=torch.from_numpy(np.stack(masks_np)).to(dev, dt)[:, None], z_ref=None)
    geo["K"], geo["diam"] = K[geo["b"]].to(dt), diam_table[geo["cls"] - 1]
    if with_z_ref:
        geo["z_ref"] = torch.tensor([reference_depth(o["mask"], None if depth_np is None else depth_np[o["b"]],
                                                     float(d), float(bx[2]), float(k[0, 0]), margin)
                                     for o, d, bx, k in zip(objs, geo["diam"].tolist(), geo["boxes"], geo["K"])],
                                    device=dev, dtype=dt)
    return geo
