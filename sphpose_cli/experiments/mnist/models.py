"""The two classifiers of the rotated-MNIST table: a planar CNN and the spherical model.

The spherical model is one S2 and one SO(3) correlation, max-pooled over the SO(3) grid (the
paper's choice, not s2cnn's integration), BatchNorm and a linear classifier.
"""

from __future__ import annotations

import torch
from torch import nn

from sphpose_cli.model.sphere.fourier import SO3Fourier
from sphpose_cli.model.sphere.layers import S2Conv, SO3Act, SO3Conv, SO3Norm


class FlatCNN(nn.Module):
    """Planar baseline on the (2b x 2b) equirectangular image: two 5x5 convs, two FCs."""

    def __init__(self, size: int):
        super().__init__()
        self.features = nn.Sequential(nn.Conv2d(1, 32, 5, padding=2), nn.ReLU(), nn.MaxPool2d(2),
                                      nn.Conv2d(32, 64, 5, padding=2), nn.ReLU(), nn.MaxPool2d(2))
        self.fc = nn.Sequential(nn.Flatten(), nn.Linear(64 * (size // 4) ** 2, 128), nn.ReLU(), nn.Linear(128, 10))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, 2b, 2b) -> logits (B, 10)."""
        return self.fc(self.features(x[:, None]))


class SphericalClassifier(nn.Module):
    """S2 conv -> [norm] -> grid ReLU -> SO(3) conv -> [norm] -> max over the SO(3) grid ->
    BatchNorm -> linear.

    Args: L bandwidth; channels; ``act_grid`` / ``pool_grid`` SO(3) grid sizes per Euler angle
    of the ReLU (default 3L) and of the max-pool (default: the ReLU's grid; a max over a grid is
    only approximately invariant, which is all the paper's max-pooling claims); ``norm``: an
    equivariant :class:`SO3Norm` after each correlation (identity when False).
    """

    def __init__(self, L: int, s2_channels: int, so3_channels: int, act_grid: int = 0, pool_grid: int = 0,
                 norm: bool = False):
        super().__init__()
        self.s2 = S2Conv(1, s2_channels, L)
        self.norm1 = SO3Norm(s2_channels) if norm else nn.Identity()
        self.norm2 = SO3Norm(so3_channels, bias=False) if norm else nn.Identity()
        self.act = SO3Act(L, act_grid or max(3 * L, 2 * L + 2), "relu")
        self.so3 = SO3Conv(s2_channels, so3_channels, L)
        self.grid = self.act.grid if not pool_grid else SO3Fourier(L, pool_grid, pool_grid, pool_grid)
        self.bn = nn.BatchNorm1d(so3_channels)
        self.fc = nn.Linear(so3_channels, 10)

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        """f: (B, (L+1)^2) S2 coefficients -> logits (B, 10)."""
        F = self.norm2(self.so3(self.act(self.norm1(self.s2(f[:, None])))))
        pooled = self.grid.to_grid(F).flatten(2).amax(dim=2)  # max-pool over SO(3)
        return self.fc(self.bn(pooled))
