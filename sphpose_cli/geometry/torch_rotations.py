"""Differentiable rotations in torch: the 6D representation ↔ matrices, viewing-ray rotations.

Conventions as ``geometry/rotations.py`` (docs/conventions.md): column vectors, ``x_c = R_m2c @
x_m + t_m2c``; leading ``(...)`` dimensions broadcast (N objects or none: one rule). Kept apart
from the numpy modules so that ``sphpose eval`` (which reads ``geometry/``) never imports torch.

Gradient safety, the reason for each guard:
- :func:`rot6d_to_R` normalises with ``F.normalize`` (it divides by ``max(|a|, 1e-12)``): a zero
  first column, or a second column parallel to the first, gives a finite (degenerate) matrix and
  finite gradients instead of NaN. The heads start far from it (their last bias is the
  identity's 6D) and Gram–Schmidt is smooth everywhere else, angles 0 and π included.
- :func:`ray_rotation` divides by ``1 + c`` with ``c = d_z = 1 / |(x, y, 1)|`` ∈ (0, 1] for every
  pixel: 1 + c ∈ (1, 2], so no guard is needed; the general Rodrigues formula for a → d fails
  only at d = −a (angle π), a ray behind the camera, which no pixel has. The normalised ray has
  norm ≥ 1 before normalising, so ``F.normalize``'s eps never acts.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def rot6d_to_R(x: torch.Tensor) -> torch.Tensor:
    """6D rotation representation (Zhou et al. 2019) to a matrix by Gram–Schmidt.

    Args:
        x: (..., 6) the first two columns (a1, a2) of the matrix, concatenated.
    Returns:
        (..., 3, 3) rotation with columns b1 = a1/|a1|, b2 ⟂ b1 in span(a1, a2), b3 = b1 × b2.
        Inverse of :func:`R_to_rot6d` on rotations: ``rot6d_to_R(R_to_rot6d(R)) == R``.
    """
    a1, a2 = x[..., :3], x[..., 3:6]
    b1 = F.normalize(a1, dim=-1)
    b2 = F.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def R_to_rot6d(R: torch.Tensor) -> torch.Tensor:
    """The 6D representation of rotations: (..., 3, 3) → (..., 6), columns 0 and 1 concatenated."""
    return R[..., :, :2].transpose(-1, -2).reshape(*R.shape[:-2], 6)


def ray_rotation(uv: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Rotation taking the optical axis (0, 0, 1) onto the viewing ray of pixel ``uv``.

    Crops see an object *allocentrically*: ``R_m2c = ray_rotation(c, K) @ R_allo`` with ``c`` the
    crop centre, so the same appearance means the same ``R_allo`` anywhere in the image.

    Args:
        uv: (..., 2) pixels; K: (..., 3, 3) pixels.
    Returns:
        (..., 3, 3), the minimal rotation (about ``e_z × d``), identity at the principal point;
        its third column is the unit ray ``d``.
    """
    x = (uv[..., 0] - K[..., 0, 2]) / K[..., 0, 0]
    y = (uv[..., 1] - K[..., 1, 2]) / K[..., 1, 1]
    d = F.normalize(torch.stack([x, y, torch.ones_like(x)], -1), dim=-1)
    # Rodrigues for a → d with a = e_z: R = I + [v]× + [v]×² / (1 + c), v = e_z × d, c = d_z.
    v = torch.stack([-d[..., 1], d[..., 0], torch.zeros_like(x)], -1)
    c = d[..., 2]
    Vx = torch.zeros(*uv.shape[:-1], 3, 3, dtype=uv.dtype, device=uv.device)
    Vx[..., 0, 2], Vx[..., 1, 2], Vx[..., 2, 0], Vx[..., 2, 1] = v[..., 1], -v[..., 0], -v[..., 1], v[..., 0]
    Vx[..., 0, 1], Vx[..., 1, 0] = -v[..., 2], v[..., 2]
    eye = torch.eye(3, dtype=uv.dtype, device=uv.device).expand_as(Vx)
    return eye + Vx + Vx @ Vx / (1 + c)[..., None, None]   # 1 + c ∈ (1, 2]: see the module docstring


def geodesic_angle(R_a: torch.Tensor, R_b: torch.Tensor) -> torch.Tensor:
    """Angle (radians) between rotations (..., 3, 3): ``acos((tr(R_a^T R_b) - 1) / 2)``."""
    tr = (R_a * R_b).sum(dim=(-1, -2))
    # clamp: rounding can push |cos| a hair past 1, where acos is NaN
    return torch.acos(((tr - 1) / 2).clamp(-1.0, 1.0))
