"""Per-object CNN feature map -> hemisphere signal on a Driscoll-Healy grid (paper §3.1).

The crop is an orthographic view of the hemisphere that faces the camera: the crop point
``(u, v)`` (crop-normalised, [-1, 1], u right, v down; ``grid_sample``'s convention) sees the
sphere direction (camera frame) ``(u, v, -sqrt(1 - u^2 - v^2)) / radius``, i.e. in the sphere
frame of :mod:`.so3grid` ``x_s = (u', sqrt(1 - r'^2), v')`` with ``(u', v') = (u, v) / radius``:
the camera's viewing ray is e3nn's pole ``+y`` and the hemisphere is ``beta <= pi/2``.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as Fn

from sphpose_cli.model.sphere.layers import dh_s2_grid, s2_sh


def uv_to_sphere(uv: torch.Tensor, radius: float = 1.0) -> torch.Tensor:
    """Crop coords (..., 2) in [-1, 1] -> sphere-frame unit vectors (..., 3) on the visible half.

    Points outside the disc of ``radius`` are clamped onto its rim (the hemisphere's equator).
    """
    p = uv / radius
    r = p.norm(dim=-1, keepdim=True)
    p = torch.where(r > 1, p / r.clamp_min(1e-12), p)
    y = (1 - (p * p).sum(-1, keepdim=True)).clamp_min(0).sqrt()
    return torch.cat([p[..., :1], y, p[..., 1:]], dim=-1)


def sphere_to_uv(xyz: torch.Tensor, radius: float = 1.0) -> torch.Tensor:
    """Sphere-frame unit vectors (..., 3), ``y >= 0`` -> crop coords (..., 2): ``radius * (x, z)``."""
    return radius * torch.stack([xyz[..., 0], xyz[..., 2]], dim=-1)


def xyz_to_alpha_beta(xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Sphere-frame unit vectors (..., 3) -> e3nn angles alpha in [0, 2pi), beta in [0, pi]."""
    alpha = torch.atan2(xyz[..., 0], xyz[..., 2]) % (2 * math.pi)
    beta = torch.acos(xyz[..., 1].clamp(-1.0, 1.0))  # clamp: |y| can exceed 1 by rounding
    return alpha, beta


class HemisphereProjection(nn.Module):
    """(B, C_in, H, W) crop features -> (B, C_p, (L+1)^2) S2 coefficients of the hemisphere.

    A 1x1 conv maps C_in -> C_p; the map is bilinearly sampled at the hemisphere half
    (b x 2b points) of the bandwidth-``b`` DH grid; the back half is zero; DH quadrature
    with real spherical harmonics gives the coefficients up to ``L``.
    """

    def __init__(self, in_channels: int, out_channels: int, L: int, bandwidth: int, radius: float = 1.0):
        super().__init__()
        self.conv = nn.Conv2d(in_channels, out_channels, kernel_size=1)
        xyz, w, _ = dh_s2_grid(bandwidth)
        xyz, w = xyz[:bandwidth].reshape(-1, 3), w[:bandwidth].reshape(-1)  # beta < pi/2
        self.register_buffer("uv", sphere_to_uv(xyz, radius).float(), persistent=False)
        self.register_buffer("WY", (w[:, None] * s2_sh(L, xyz)).float(), persistent=False)

    def hemisphere(self, feat: torch.Tensor) -> torch.Tensor:
        """Feature values at the hemisphere grid points: (B, C_p, n_points)."""
        x = self.conv(feat)
        grid = self.uv[None, :, None, :].expand(x.shape[0], -1, -1, -1).to(x.dtype)
        return Fn.grid_sample(x, grid, mode="bilinear", padding_mode="border", align_corners=False)[..., 0]

    def forward(self, feat: torch.Tensor) -> torch.Tensor:
        return self.hemisphere(feat) @ self.WY


def sample_alpha_beta_map(amap: torch.Tensor, xyz: torch.Tensor) -> torch.Tensor:
    """Bilinear sample of a sphere map at directions.

    Args:
        amap: (B, C, n_beta, n_alpha + 1) values at ``beta_j = (j + 1/2) pi / n_beta`` (rows) and
            ``alpha_a = 2 pi a / n_alpha`` (columns; the last repeats column 0, alpha = 2 pi).
        xyz: (B, P, 3) sphere-frame unit vectors.
    Returns:
        (B, P, C).
    """
    n_beta, n_alpha = amap.shape[-2], amap.shape[-1] - 1
    alpha, beta = xyz_to_alpha_beta(xyz)
    gx = alpha / math.pi - 1  # columns 0..n_alpha span [-1, 1] with align_corners=True
    row = beta * n_beta / math.pi - 0.5
    gy = 2 * row / max(n_beta - 1, 1) - 1
    grid = torch.stack([gx, gy], dim=-1)[:, :, None, :].to(amap.dtype)
    out = Fn.grid_sample(amap, grid, mode="bilinear", padding_mode="border", align_corners=True)
    return out[..., 0].transpose(1, 2)
