"""Spherical learning branch (issue #5, paper §3.1): S2/SO(3) correlations on e3nn, the SO(3)
rotation grid and its one ``R_m2c <-> index`` mapping, the spherical and MLP rotation heads.

Public API::

    from sphpose_cli.model.sphere import SphereConfig, build_rotation_head
    head = build_rotation_head(SphereConfig.for_profile("small"), in_channels=128)
    out = head(feat)            # feat (B, 128, H, W) -> {"R", "logits", "point_feat", ...}
    loss = head.loss(out, R_gt) # R_gt (B, 3, 3) R_m2c
    pf = head.sample_points(out, uv)  # uv (B, P, 2) crop coords -> (B, P, head.out_channels)
"""

from sphpose_cli.config import SphereConfig
from sphpose_cli.model.sphere.head import MLPHead, SphericalHead, build_rotation_head
from sphpose_cli.model.sphere.so3grid import R_to_index, grid_resolution, index_to_R

__all__ = ["SphereConfig", "build_rotation_head", "SphericalHead", "MLPHead", "R_to_index",
           "index_to_R", "grid_resolution"]
