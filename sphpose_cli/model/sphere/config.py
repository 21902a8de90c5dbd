"""Configuration of the spherical learning branch (paper §3.1, §4.1 "Implementation Details")."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from sphpose_cli.model.sphere.so3grid import VALID_GRIDS


@dataclass
class SphereConfig:
    """The rotation head: hemisphere projection, one S2 + four SO(3) correlations, grid readout.

    Paper values: ``grid = 20`` (G20, its default), one S2 and four SO(3) layers. The paper
    gives no bandwidth or channel counts; ``lmax`` and channels follow the CPU timings of
    ``docs/spherical.md`` (L = 6: ~0.2 s fwd+bwd at batch 8 on 2 cores; L = 10 is 20x slower).

    Attributes:
        head: "sphere" (correlation on the SO(3) grid, CE loss) or "mlp" (6D regression; the
            ablation's "MLP" column).
        grid: G, samples per Euler angle; G^3 output rotations (10, 20, 60, 120).
        lmax: bandwidth L of every spherical layer.
        in_channels: channels of the CNN crop feature map (overridden by the network's value).
        proj_channels: channels after the 1x1 conv, projected onto the hemisphere.
        proj_bandwidth: Driscoll-Healy bandwidth b of the hemisphere grid (2b x 2b sphere grid,
            b x 2b on the hemisphere); finer than lmax to avoid aliasing.
        proj_radius: radius of the hemisphere's disc in crop-normalised coordinates (1 = the
            disc inscribed in the crop).
        s2_channels: output channels of the S2 correlation.
        so3_channels: output channels of the four SO(3) correlations (last is 1: the logits).
        act: grid nonlinearity ("relu", "softplus", "square", "identity").
        act_grid: SO(3) grid size per Euler angle for the nonlinearity (0: 4 * lmax).
        point_size: side of the orthographic feature image behind ``sample_points``.
        mlp_hidden: hidden width of the MLP head.
        max_dense_logits: above B * G^3 elements, logits are never materialised at once
            (loss and argmax stream over beta chunks).
    """

    head: str = "sphere"
    grid: int = 20
    lmax: int = 6
    in_channels: int = 128
    proj_channels: int = 32
    proj_bandwidth: int = 16
    proj_radius: float = 1.0
    s2_channels: int = 16
    so3_channels: tuple[int, ...] = field(default=(16, 16, 16, 1))
    act: str = "relu"
    act_grid: int = 0
    point_size: int = 32
    mlp_hidden: int = 256
    max_dense_logits: int = 1 << 24

    def __post_init__(self) -> None:
        self.so3_channels = tuple(int(c) for c in self.so3_channels)
        if self.head not in ("sphere", "mlp"):
            raise ValueError(f"SphereConfig.head must be 'sphere' or 'mlp', got {self.head!r}")
        if self.grid not in VALID_GRIDS:
            raise ValueError(f"SphereConfig.grid must be one of {VALID_GRIDS}, got {self.grid}")
        if self.lmax < 1:
            raise ValueError(f"SphereConfig.lmax must be >= 1, got {self.lmax}")
        if len(self.so3_channels) < 1 or self.so3_channels[-1] != 1:
            raise ValueError("SphereConfig.so3_channels must end with 1 (the logit channel)")
        if self.proj_bandwidth < self.lmax + 1:
            raise ValueError("SphereConfig.proj_bandwidth must be >= lmax + 1")

    @property
    def act_grid_size(self) -> int:
        """Grid size per Euler angle of the nonlinearity (>= 2 lmax + 2)."""
        return self.act_grid if self.act_grid else max(4 * self.lmax, 2 * self.lmax + 2)

    @classmethod
    def for_profile(cls, name: str, **overrides) -> "SphereConfig":
        """Profile defaults: "mini" (L=4, tests/ablations), "small" (L=6), "paper" (L=10)."""
        profiles = {
            "mini": dict(lmax=4, proj_channels=16, proj_bandwidth=8, s2_channels=8,
                         so3_channels=(8, 8, 8, 1), point_size=16, mlp_hidden=64),
            "small": dict(lmax=6, proj_channels=16, s2_channels=12, so3_channels=(12, 12, 12, 1),
                          act_grid=14),
            "paper": dict(lmax=10, proj_bandwidth=24, s2_channels=32, so3_channels=(32, 32, 32, 1)),
        }
        if name not in profiles:
            raise ValueError(f"unknown profile {name!r}; expected mini, small or paper")
        return replace(cls(), **{**profiles[name], **overrides})
