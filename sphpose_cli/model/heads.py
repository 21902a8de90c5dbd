"""Per-object pose heads outside the graph branch: the baseline (direct 6D + translation
regression from the crop, the paper's "baseline") with its decoding, and the PointNet-style
global object descriptor fed to every vertex (``model.global_feature``). All take N objects."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn

from sphpose_cli.geometry.torch_rotations import ray_rotation, rot6d_to_R


class BaselineHead(nn.Module):
    """Direct pose regression from the pooled crop features (the paper's "baseline").

    Output per crop: allocentric 6D rotation and ``(du, dv, dz)``: the projected centre is
    ``c + (du, dv)·side/2`` and ``z = z_ref · exp(dz)``. The MLP reads the conv map's global mean
    and max; with ``spatial`` also the map average-pooled to 8×8 and flattened
    (``model.base_spatial``), so the output can depend on where in the crop a feature lies.
    """

    SPATIAL = 8

    def __init__(self, c_in: int, hidden: int, spatial: bool = False, centre: str = "regress"):
        super().__init__()
        # softargmax (model.base_centre): (du, dv) also gets the expectation of a heatmap over the
        # crop's pixels, in half-sides of the crop (−1 … 1); zero weights start it at the centre
        self.heat = nn.Conv2d(c_in, 1, 3, padding=1) if centre.startswith("softargmax") else None
        self.heat_detached = centre == "softargmax_detached"    # its gradient stops at the crop
        if self.heat is not None:
            nn.init.zeros_(self.heat.weight)
            nn.init.zeros_(self.heat.bias)
        self.conv = nn.Sequential(nn.Conv2d(c_in, hidden, 3, padding=1), nn.ReLU(inplace=True),
                                  nn.Conv2d(hidden, hidden, 3, stride=2, padding=1), nn.ReLU(inplace=True))
        self.spatial = None
        if spatial:
            self.spatial = nn.Sequential(nn.AdaptiveAvgPool2d(self.SPATIAL), nn.Conv2d(hidden, 16, 1),
                                         nn.ReLU(inplace=True), nn.Flatten(), nn.Linear(16 * self.SPATIAL ** 2, hidden),
                                         nn.ReLU(inplace=True))
        n_in = (3 if spatial else 2) * hidden
        self.mlp = nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, 9))
        with torch.no_grad():
            self.mlp[-1].weight.mul_(0.01)
            self.mlp[-1].bias.copy_(torch.tensor([1.0, 0, 0, 0, 1.0, 0, 0, 0, 0]))

    def forward(self, crop: torch.Tensor) -> torch.Tensor:
        """crop (N, C, S, S) → (N, 9)."""
        x = self.conv(crop)
        parts = [x.mean(dim=(2, 3)), x.amax(dim=(2, 3))] + ([self.spatial(x)] if self.spatial is not None else [])
        out = self.mlp(torch.cat(parts, dim=1))
        if self.heat is None:
            return out
        heat = self.heat(crop.detach() if self.heat_detached else crop)[:, 0]
        return torch.cat([out[:, :6], out[:, 6:8] + soft_argmax(heat), out[:, 8:]], dim=1)


def soft_argmax(logits: torch.Tensor) -> torch.Tensor:
    """The expected pixel position of a heatmap, in the crop's normalised coordinates.

    Args:
        logits: (N, H, W) heatmap logits over the crop's pixels.
    Returns:
        (N, 2) ``(x, y)`` in (−1, 1): pixel centres at ``(2 j + 1) / W − 1`` (x, columns) and
        ``(2 i + 1) / H − 1`` (y, rows), weighted by the softmax over all pixels.
    """
    N, H, W = logits.shape
    p = torch.softmax(logits.reshape(N, -1), dim=1).reshape(N, H, W)
    xs = (2 * torch.arange(W, dtype=p.dtype, device=p.device) + 1) / W - 1
    ys = (2 * torch.arange(H, dtype=p.dtype, device=p.device) + 1) / H - 1
    return torch.stack([(p.sum(1) * xs).sum(1), (p.sum(2) * ys).sum(1)], dim=1)


def baseline_pose(params: torch.Tensor, boxes: torch.Tensor, z_ref: torch.Tensor,
                  K: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Decode :class:`BaselineHead` output to ``R_m2c`` (N, 3, 3), ``t_m2c`` (N, 3) metres.

    Args:
        params: (N, 9); boxes: (N, 3) pixels; z_ref: (N,) metres; K: (N, 3, 3).
    """
    # The clamps bound the decoded centre to ±2 half-sides of the crop centre and z to
    # z_ref·e^±2: an untrained head cannot send the pose (and the point loss) to infinity.
    c = boxes[:, :2] + params[:, 6:8].clamp(-2, 2) * boxes[:, 2:3] / 2
    z = z_ref * torch.exp(params[:, 8].clamp(-2, 2))
    x = (c[:, 0] - K[:, 0, 2]) / K[:, 0, 0] * z
    y = (c[:, 1] - K[:, 1, 2]) / K[:, 1, 1] * z
    R = ray_rotation(boxes[:, :2], K) @ rot6d_to_R(params[:, :6])
    return R, torch.stack([x, y, z], -1)



def reference_depth(mask: np.ndarray, depth_m: np.ndarray | None, diam_m: float, side_px: float, fx: float,
                    margin: float) -> float:
    """``z_ref`` of :func:`baseline_pose`, metres: the median valid depth on the mask, else the
    size prior ``fx · diameter / bbox side`` (the box side without the crop margin).

    Args:
        mask: (H, W) bool; depth_m: (H, W) metres (0 invalid) or None; diam_m: object diameter;
        side_px: crop side (pixels, margin included); fx: focal length, pixels; margin: the crop's
        relative margin (``model.crop_margin``).
    """
    if depth_m is not None:
        d = depth_m[mask]
        d = d[d > 0]
        if len(d):
            return float(np.median(d))
    return float(fx * diam_m / max(side_px / (1 + 2 * margin), 1.0))   # max(·, 1 px): no division by ~0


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


