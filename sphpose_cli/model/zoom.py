"""Zoom-in object crops and the object CNN (``model.crop_input=image``; ours, issue #13 item 6).

A 30-pixel object in a 160 × 120 frame is 4 cells of a stride-8 feature map: its rotation cues
are gone before the per-object stage sees them. As CDPN / GDR-Net do, each object is instead
cropped from the *image* at a fixed size (``zoom_size``², its square mask box resampled) and run
through a small CNN of its own, so cost grows with the number of objects, not the frame size.

Input channels per crop (:data:`ZOOM_CHANNELS` = 6): RGB in [0, 1]; the mask; the depth relative
to the mask's median depth, in object diameters, clamped to ±2 (0 where invalid or without
depth); the depth's validity. Crop coordinates are :mod:`sphpose_cli.model.crops`' (the box's
edges at ±1), so a crop map is sampled at image pixels through ``crops.uv_to_crop``.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from sphpose_cli.model.crops import crop_maps

ZOOM_CHANNELS = 6
DEPTH_CLAMP = 2.0


def zoom_inputs(rgb: torch.Tensor, depth: torch.Tensor | None, masks: torch.Tensor, img_idx: torch.Tensor,
                boxes: torch.Tensor, size: int, z_ref: torch.Tensor, diam: torch.Tensor) -> torch.Tensor:
    """The N objects' zoom-in crops.

    Args:
        rgb: (B, 3, H, W) float [0, 1]; depth: (B, 1, H, W) metres (0 invalid) or None.
        masks: (N, 1, H, W) float {0, 1}, each object's mask; img_idx: (N,) long.
        boxes: (N, 3) ``(c_u, c_v, side)`` pixels; size: Z, crop side in pixels.
        z_ref: (N,) metres, the reference depth (the mask's median); diam: (N,) metres.
    Returns:
        (N, 6, Z, Z) float: RGB, mask, relative depth (diameters), depth validity.
    """
    N = boxes.shape[0]
    own = torch.arange(N, device=boxes.device)
    parts = [crop_maps(rgb, img_idx, boxes, size), crop_maps(masks, own, boxes, size)]
    if depth is None:
        parts.append(rgb.new_zeros((N, 2, size, size)))
    else:
        valid = (depth > 0).to(rgb.dtype)
        # nearest-like validity: bilinear mixes of valid and invalid pixels count as invalid
        d = crop_maps(depth, img_idx, boxes, size)
        v = crop_maps(valid, img_idx, boxes, size)
        ok = (v > 0.999).to(rgb.dtype)
        rel = ((d - z_ref[:, None, None, None]) / diam[:, None, None, None]).clamp(-DEPTH_CLAMP, DEPTH_CLAMP)
        parts += [rel * ok, ok]
    return torch.cat(parts, dim=1)


def _conv(c_in: int, c_out: int, k: int = 3, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, k, stride=stride, padding=k // 2, bias=False), nn.BatchNorm2d(c_out),
                         nn.ReLU(inplace=True))


class ZoomCNN(nn.Module):
    """A small U-Net over zoom-in crops: encoder at strides 2, 4, 8, decoder back to 4 and 2.

    ``forward(x (N, 6, Z, Z)) -> [f4 (N, w2, Z/4, Z/4), f2 (n, w1, Z/2, Z/2)]``: ``f4`` feeds the
    rotation head (with the mask appended) and both feed the graph's vertex look-ups. The
    stride-8 stage gives every stride-4 cell the whole crop as context; the decoder fuses each
    skip with a 1×1 convolution before its 3×3 one (the step time is dominated by convolutions
    over N objects: ~1.6 GFLOP per 64 crops of 64² at the default widths, counted from the
    layer shapes).

    Args:
        widths: (w1, w2, w3) channels at strides 2, 4 and 8.
    """

    def __init__(self, widths: tuple[int, int, int]):
        super().__init__()
        w1, w2, w3 = widths
        self.e2 = nn.Sequential(_conv(ZOOM_CHANNELS, w1, stride=2), _conv(w1, w1))
        self.e4 = nn.Sequential(_conv(w1, w2, stride=2), _conv(w2, w2))
        self.e8 = nn.Sequential(_conv(w2, w3, stride=2), _conv(w3, w3))
        self.d4 = nn.Sequential(_conv(w3 + w2, w2, k=1), _conv(w2, w2))
        self.d2 = nn.Sequential(_conv(w2 + w1, w1, k=1), _conv(w1, w1))
        self.channels = [w2, w1]

    def forward(self, x: torch.Tensor, n_fine: int | None = None) -> list[torch.Tensor]:
        """``n_fine``: the stride-2 map of the first this many crops only (None: all; 0: none,
        ``[d4]`` alone). Only the graph reads it, and it runs on a few objects a training step
        (``model.max_graph_instances``; in training the stage's batch statistics are then theirs)
        and on none in the object phase (session 22)."""
        e2 = self.e2(x)
        e4 = self.e4(e2)
        e8 = self.e8(e4)
        d4 = self.d4(torch.cat([F.interpolate(e8, size=e4.shape[-2:], mode="bilinear", align_corners=False), e4], 1))
        n = x.shape[0] if n_fine is None else min(int(n_fine), x.shape[0])
        if n == 0:
            return [d4]
        up = F.interpolate(d4[:n], size=e2.shape[-2:], mode="bilinear", align_corners=False)
        return [d4, self.d2(torch.cat([up, e2[:n]], 1))]
