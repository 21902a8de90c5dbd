"""Per-object pieces of the assembled network: crops, viewing-ray rotations, the baseline
(direct-parameter) head, the ``cnn`` point head, pose losses and masks from the segmentation.

Crop boxes are squares in pixels ``(c_u, c_v, side)`` around a mask's bounding box; crop
coordinates are ``grid_sample``'s ([-1, 1], u right, v down; ``x = (u − c_u) / (side / 2)``),
the frame of the rotation head's ``sample_points``. Rotations from a crop are *allocentric*:
``R_m2c = R_ray(c) @ R_allo`` with ``R_ray`` turning the optical axis onto the crop centre's
viewing ray, so the same appearance means the same ``R_allo`` anywhere in the image.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from scipy import ndimage

from sphpose_cli.model.graph import rot6d_to_R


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
    t = (2 * torch.arange(size, device=maps.device, dtype=maps.dtype) + 1) / size - 1     # (S,)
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


def ray_rotation(uv: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Rotation taking the optical axis (0, 0, 1) onto the viewing ray of pixel ``uv``.

    Args:
        uv: (N, 2) pixels; K: (N, 3, 3).
    Returns:
        (N, 3, 3), the minimal rotation (about ``z × d``), identity at the principal point.
    """
    x = (uv[:, 0] - K[:, 0, 2]) / K[:, 0, 0]
    y = (uv[:, 1] - K[:, 1, 2]) / K[:, 1, 1]
    d = F.normalize(torch.stack([x, y, torch.ones_like(x)], -1), dim=-1)
    # Rodrigues for a → d with a = e_z: R = I + [v]× + [v]×² / (1 + c), v = e_z × d, c = d_z.
    v = torch.stack([-d[:, 1], d[:, 0], torch.zeros_like(x)], -1)
    c = d[:, 2]
    Vx = torch.zeros(len(uv), 3, 3, dtype=uv.dtype, device=uv.device)
    Vx[:, 0, 2], Vx[:, 1, 2], Vx[:, 2, 0], Vx[:, 2, 1] = v[:, 1], -v[:, 0], -v[:, 1], v[:, 0]
    Vx[:, 0, 1], Vx[:, 1, 0] = -v[:, 2], v[:, 2]
    eye = torch.eye(3, dtype=uv.dtype, device=uv.device).expand_as(Vx)
    return eye + Vx + Vx @ Vx / (1 + c)[:, None, None]


class BaselineHead(nn.Module):
    """Direct pose regression from the pooled crop features (the paper's "baseline").

    Output per crop: allocentric 6D rotation and ``(du, dv, dz)``: the projected centre is
    ``c + (du, dv)·side/2`` and ``z = z_ref · exp(dz)``.
    """

    def __init__(self, c_in: int, hidden: int):
        super().__init__()
        self.conv = nn.Sequential(nn.Conv2d(c_in, hidden, 3, padding=1), nn.ReLU(inplace=True),
                                  nn.Conv2d(hidden, hidden, 3, stride=2, padding=1), nn.ReLU(inplace=True))
        self.mlp = nn.Sequential(nn.Linear(2 * hidden, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, 9))
        with torch.no_grad():
            self.mlp[-1].weight.mul_(0.01)
            self.mlp[-1].bias.copy_(torch.tensor([1.0, 0, 0, 0, 1.0, 0, 0, 0, 0]))

    def forward(self, crop: torch.Tensor) -> torch.Tensor:
        """crop (N, C, S, S) → (N, 9)."""
        x = self.conv(crop)
        return self.mlp(torch.cat([x.mean(dim=(2, 3)), x.amax(dim=(2, 3))], dim=1))


def baseline_pose(params: torch.Tensor, boxes: torch.Tensor, z_ref: torch.Tensor,
                  K: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Decode :class:`BaselineHead` output to ``R_m2c`` (N, 3, 3), ``t_m2c`` (N, 3) metres.

    Args:
        params: (N, 9); boxes: (N, 3) pixels; z_ref: (N,) metres; K: (N, 3, 3).
    """
    c = boxes[:, :2] + params[:, 6:8].clamp(-2, 2) * boxes[:, 2:3] / 2
    z = z_ref * torch.exp(params[:, 8].clamp(-2, 2))
    x = (c[:, 0] - K[:, 0, 2]) / K[:, 0, 0] * z
    y = (c[:, 1] - K[:, 1, 2]) / K[:, 1, 1] * z
    R = ray_rotation(boxes[:, :2], K) @ rot6d_to_R(params[:, :6])
    return R, torch.stack([x, y, z], -1)


class PointHead(nn.Module):
    """The ``cnn`` regression: a per-point MLP over the same inputs as the GCN (no graph).

    forward(h (N, V, C)) → (N, V, 3 + 3(K+1)): deformation and keypoint offsets (diameters).
    """

    def __init__(self, c_in: int, hidden: int, n_out: int):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(c_in, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, hidden),
                                 nn.ReLU(inplace=True), nn.Linear(hidden, n_out))
        with torch.no_grad():
            self.net[-1].weight.mul_(0.01)
            self.net[-1].bias.zero_()

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return self.net(h)


class GlobalContext(nn.Module):
    """A PointNet-style object descriptor broadcast to every vertex (ours; ``model.global_feature``).

    forward(h (N, V, C), valid (N, V) bool) → (N, C_out): a per-vertex MLP, then the max over the
    valid vertices (all when an object has none). The GCN's mean aggregation is local (a few
    hops), so without it a vertex sees little of the object's overall shape and orientation.
    """

    def __init__(self, c_in: int, hidden: int, c_out: int):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(c_in, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, c_out))

    def forward(self, h: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        y = self.net(h)
        ok = valid & valid.any(dim=1, keepdim=True) | ~valid.any(dim=1, keepdim=True)
        return y.masked_fill(~ok[..., None], float("-inf")).amax(dim=1)


def pose_point_loss(R: torch.Tensor, t: torch.Tensor, R_gt: torch.Tensor, t_gt: torch.Tensor,
                    pts: torch.Tensor, symmetric: torch.Tensor, diam: torch.Tensor) -> torch.Tensor:
    """ADD (ADD-S for symmetric objects) between predicted and GT poses, in diameters, mean.

    Args:
        R, R_gt: (N, 3, 3); t, t_gt: (N, 3) metres; pts: (N, M, 3) model points, metres;
        symmetric: (N,) bool; diam: (N,) metres.
    Returns:
        scalar: mean over objects of mean_x |R x + t − (R_gt x + t_gt)| / diameter (ADD), or of
        mean_x min_y |R x + t − (R_gt y + t_gt)| / diameter (ADD-S).
    """
    p = pts @ R.transpose(1, 2) + t[:, None]
    g = pts @ R_gt.transpose(1, 2) + t_gt[:, None]
    add = (p - g).norm(dim=-1).mean(1)
    if bool(symmetric.any()):
        s = symmetric.nonzero().flatten()
        adds = torch.cdist(p[s], g[s]).amin(dim=2).mean(1)
        add = add.index_put((s,), adds)
    return (add / diam).mean()


def kp_l1_batched(pred: torch.Tensor, target: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """PVN3D's keypoint-offset L1 (``graph.kp_offset_l1_loss``) for N objects at once, mean over N.

    Args:
        pred, target: (N, V, K+1, 3); labels: (N, V) bool foreground vertices.
    Returns:
        scalar: mean over objects and keypoints of Σ_{v,xyz} w|pred − target| / (Σ_{v,xyz} w + 1e-3).
    """
    w = labels.to(pred.dtype)[:, :, None, None].expand_as(pred)
    num = (w * (pred - target).abs()).sum(dim=(1, 3))
    den = w.sum(dim=(1, 3)) + 1e-3
    return (num / den).mean()


def depth_consistent_mask(mask: np.ndarray, depth_m: np.ndarray, band_m: float, min_px: int) -> np.ndarray:
    """Drop predicted-mask pixels whose depth is off the object: farther than ``band_m`` from
    the mask's median valid depth (a mask bleeding onto the table or a neighbour).

    Args:
        mask: (H, W) bool; depth_m: (H, W) metres, 0 = invalid (kept: no evidence against it);
        band_m: metres (the network passes a multiple of the object's diameter); min_px: if
            fewer pixels would survive, the mask is returned unchanged.
    Returns:
        (H, W) bool, a subset of ``mask``.
    """
    d = depth_m[mask]
    valid = d > 0
    if valid.sum() < min_px:
        return mask
    med = np.median(d[valid])
    keep = mask & ((depth_m <= 0) | (np.abs(depth_m - med) <= band_m))
    return keep if keep.sum() >= min_px else mask


def masks_from_logits(logits: torch.Tensor, min_px: int) -> list[list[tuple[int, np.ndarray, float]]]:
    """Object masks from segmentation logits: per class its largest connected component.

    Args:
        logits: (B, N+1, H, W). min_px: components smaller than this are dropped.
    Returns:
        per image a list of ``(cls, mask (H, W) bool, score)``, score = mean class probability
        over the mask.
    """
    prob = logits.softmax(dim=1)
    label = prob.argmax(dim=1).cpu().numpy()
    prob_np = prob.cpu().numpy()
    out = []
    for b in range(label.shape[0]):
        dets = []
        for c in np.unique(label[b]):
            if c == 0:
                continue
            comp, n = ndimage.label(label[b] == c)
            if n == 0:
                continue
            sizes = np.bincount(comp.ravel())[1:]
            k = int(np.argmax(sizes)) + 1
            if sizes[k - 1] < min_px:
                continue
            m = comp == k
            dets.append((int(c), m, float(prob_np[b, c][m].mean())))
        out.append(dets)
    return out
