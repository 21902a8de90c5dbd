"""The object centre voted by every masked depth pixel of a zoom-in crop (``model.centre_field``;
ours, issue #13 item 7).

The baseline head regresses one ``(du, dv, dz)`` per crop from pooled features and learns the
object's centre slowly (its image-plane error barely falls in the demo budget). As PVN3D does
for its centre keypoint, every pixel of the crop that sees the object in depth instead predicts
the 3D offset from its own back-projected point to the object's centre, and the centre is the
per-coordinate median of the votes: a dense, translation-equivariant target that a small
convolution learns in minutes, with occlusion handled by whichever pixels are visible.

Frames: points and offsets live in the crop's ray frame (``R_rayᵀ`` of camera coordinates,
``geometry.torch_rotations.ray_rotation``), so a crop rolled about its ray (the object phase's
augmentation) rolls its offset field with it; offsets are in object diameters.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from sphpose_cli.model.crops import crop_grid
from sphpose_cli.model.zoom import DEPTH_CLAMP

# zoom-in crop channels (model/zoom.py): RGB 0–2, mask 3, relative depth 4, validity 5
_MASK, _REL, _VALID = 3, 4, 5


def crop_points(x: torch.Tensor, boxes: torch.Tensor, K: torch.Tensor, z_ref: torch.Tensor,
                diam: torch.Tensor, R_ray: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Every crop pixel's back-projected depth point, in the crop's ray frame.

    Args:
        x: (N, 6, Z, Z) zoom-in crops (``model.zoom.zoom_inputs``), unrolled; boxes: (N, 3)
            ``(c_u, c_v, side)`` pixels; K: (N, 3, 3); z_ref: (N,) metres (the crops' reference
            depth); diam: (N,) metres; R_ray: (N, 3, 3) the crops' ray rotations.
    Returns:
        ``pts`` (N, 3, Z, Z) metres, ray frame (``R_rayᵀ p_cam``), and ``ok`` (N, 1, Z, Z) float
        {0, 1}: on the mask, depth valid and not clamped (the depth channel holds the depth
        only within ±``DEPTH_CLAMP`` diameters of ``z_ref``).
    """
    Z = x.shape[-1]
    g = crop_grid(Z, x)
    u = boxes[:, 0, None] + g[None] * boxes[:, 2, None] / 2                            # (N, Z) columns
    v = boxes[:, 1, None] + g[None] * boxes[:, 2, None] / 2                            # (N, Z) rows
    rel = x[:, _REL]
    d = z_ref[:, None, None] + rel * diam[:, None, None]                               # (N, Z, Z)
    X = (u[:, None, :] - K[:, 0, 2, None, None]) / K[:, 0, 0, None, None] * d
    Y = (v[:, :, None] - K[:, 1, 2, None, None]) / K[:, 1, 1, None, None] * d
    pts = torch.einsum("nji,njhw->nihw", R_ray, torch.stack([X, Y, d], 1))
    ok = (x[:, _MASK] > 0.5) & (x[:, _VALID] > 0.999) & (rel.abs() < DEPTH_CLAMP - 1e-3)
    return pts, ok[:, None].to(x.dtype)


class CentreField(nn.Module):
    """Per-pixel centre offsets from the object CNN's stride-4 map.

    ``forward(f (N, C, h, w), size Z) -> (N, 3, Z, Z)``: offset from each pixel's point to the
    object's centre, in object diameters, ray frame (bilinear upsampling of the stride-4
    prediction to the crop's pixels).
    """

    def __init__(self, c_in: int, hidden: int):
        super().__init__()
        self.net = nn.Sequential(nn.Conv2d(c_in, hidden, 3, padding=1), nn.ReLU(inplace=True),
                                 nn.Conv2d(hidden, 3, 1))
        with torch.no_grad():
            self.net[-1].weight.mul_(0.1)
            self.net[-1].bias.zero_()

    def forward(self, f: torch.Tensor, size: int) -> torch.Tensor:
        return F.interpolate(self.net(f), size=(size, size), mode="bilinear", align_corners=False)


def field_centre(field: torch.Tensor, pts: torch.Tensor, ok: torch.Tensor, diam: torch.Tensor) -> torch.Tensor:
    """The voted centres (N, 3) metres, ray frame: per coordinate, the median over the ``ok``
    pixels of ``pts + field · diam`` (NaN rows for crops without one). Shapes as
    :func:`field_loss`."""
    votes = pts + field * diam[:, None, None, None]
    votes = votes.masked_fill(ok <= 0.5, float("nan")).flatten(2)                      # (N, 3, Z²)
    return torch.nanmedian(votes, dim=2).values


def field_loss(field: torch.Tensor, pts: torch.Tensor, ok: torch.Tensor, centre: torch.Tensor,
               diam: torch.Tensor) -> torch.Tensor:
    """Mean L1 error of the offsets (summed over x, y, z; diameters) over each crop's ``ok``
    pixels, averaged over the crops that have any (0 when none does).

    Args:
        field: (N, 3, Z, Z) predicted offsets, diameters, ray frame; pts: (N, 3, Z, Z) metres,
            ray frame; ok: (N, 1, Z, Z) {0, 1}; centre: (N, 3) metres, ray frame, the GT centre;
            diam: (N,) metres.
    """
    target = (centre[:, :, None, None] - pts) / diam[:, None, None, None]
    err = ((field - target).abs().sum(1, keepdim=True) * ok).flatten(1).sum(1)
    n = ok.flatten(1).sum(1)
    has = n > 0
    if not bool(has.any()):
        return field.sum() * 0.0
    return (err[has] / n[has]).mean()


def field_outputs(head: CentreField, f4: torch.Tensor, x: torch.Tensor, boxes: torch.Tensor, K: torch.Tensor,
                  z_ref: torch.Tensor, diam: torch.Tensor, R_ray: torch.Tensor, R_coarse: torch.Tensor,
                  c_model: torch.Tensor, t_fallback: torch.Tensor | None) -> dict:
    """The field of N crops and the translation it gives.

    Args:
        head: the field; f4: (N, C, h, w) the object CNN's stride-4 map; x: (N, 6, Z, Z) the
            unrolled crops; boxes, K, z_ref, diam, R_ray: as :func:`crop_points`; R_coarse:
            (N, 3, 3) the coarse ``R_m2c``; c_model: (N, 3) metres, the model's centre keypoint;
            t_fallback: (N, 3) metres for crops without a valid pixel (None: the centre put on
            the crop's ray at distance ``z_ref``).
    Returns:
        dict ``field`` (N, 3, Z, Z), ``field_pts`` (N, 3, Z, Z), ``field_ok`` (N, 1, Z, Z) and
        ``field_t`` (N, 3) metres, detached: ``t_m2c`` putting the model's centre on the voted
        centre under ``R_coarse``.
    """
    pts, ok = crop_points(x, boxes, K, z_ref, diam, R_ray)
    field = head(f4, x.shape[-1])
    with torch.no_grad():
        c = R_ray @ field_centre(field, pts, ok, diam)[:, :, None]
        t = c[:, :, 0] - (R_coarse @ c_model[:, :, None])[:, :, 0]
        if t_fallback is None:
            t_fallback = R_ray[:, :, 2] * z_ref[:, None] - (R_coarse @ c_model[:, :, None])[:, :, 0]
        t = torch.where(torch.isfinite(t), t, t_fallback.detach())
    return {"field": field, "field_pts": pts, "field_ok": ok, "field_t": t}
