"""Graph-branch losses (paper §3.6): Chamfer on the deformed vertices, keypoint-offset L1, and
the direct-parameter loss of the ablation.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

from sphpose_cli.geometry.camera import transform


def _nn_index(query: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """Index into ``ref`` (M, 3) of the nearest point of each ``query`` (N, 3) row (KD-tree)."""
    tree = cKDTree(ref.detach().cpu().double().numpy())
    _, idx = tree.query(query.detach().cpu().double().numpy(), k=1)
    return torch.as_tensor(idx, dtype=torch.int64, device=query.device)


def chamfer_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Symmetric Chamfer distance with L2 (not squared) distances (paper eq. "ave_Chamfer").

    ``d_CD(A, B) = mean_a min_b |a − b| + mean_b min_a |a − b|``. Nearest neighbours come from
    ``scipy.spatial.cKDTree`` (no N×M matrix); the distances are recomputed in torch on the
    gathered pairs, so gradients reach both sets (the argmin is piecewise constant).

    Args:
        a: (N, 3) float tensor, e.g. predicted vertices, metres.
        b: (M, 3) float tensor, e.g. ground-truth camera-facing surface points, metres.
    Returns:
        scalar tensor, metres.
    """
    ia = _nn_index(a, b)
    ib = _nn_index(b, a)
    d_ab = torch.linalg.vector_norm(a - b[ia], dim=1)
    d_ba = torch.linalg.vector_norm(b - a[ib], dim=1)
    return d_ab.mean() + d_ba.mean()


def keypoint_offset_targets(vertices: torch.Tensor, kp_cam: torch.Tensor) -> torch.Tensor:
    """Ground-truth keypoint offsets: keypoint minus vertex (the vertex votes vertex + offset).

    PVN3D stores the opposite sign (point − keypoint); the paper speaks of "the offset from the
    vertex position to each keypoint", which is this one.

    Args:
        vertices: (V, 3) metres camera frame (detached here: the target does not move them).
        kp_cam: (K+1, 3) ground-truth keypoints in the camera frame, metres.
    Returns:
        (V, K+1, 3) metres.
    """
    return kp_cam[None, :, :] - vertices.detach()[:, None, :]


def kp_offset_l1_loss(pred: torch.Tensor, target: torch.Tensor,
                      labels: torch.Tensor | None = None) -> torch.Tensor:
    """PVN3D's ``of_l1_loss`` (normalize=True, reduce=True) for one object (paper eq. "L1_loss").

    Per keypoint k: ``Σ_{v,xyz} w_v |pred − target| / (Σ_{v,xyz} w_v + 1e-3)`` with w the
    foreground label, then the mean over keypoints — the mean absolute coordinate error over
    foreground vertices.

    Args:
        pred, target: (V, K+1, 3) offsets, metres.
        labels: (V,) bool or float foreground weights (vertices on the object); None = all.
    Returns:
        scalar tensor, metres.
    """
    V = pred.shape[0]
    w = (torch.ones(V, dtype=pred.dtype, device=pred.device) if labels is None
         else (labels.to(pred.device).to(pred.dtype) > 1e-8).to(pred.dtype))
    w = w[:, None, None].expand_as(pred)
    num = (w * (pred - target).abs()).sum(dim=(0, 2))
    den = w.sum(dim=(0, 2)) + 1e-3
    return (num / den).mean()


def param_pose_loss(R_pred: torch.Tensor, t_pred: torch.Tensor, R_gt: torch.Tensor,
                    t_gt: torch.Tensor, model_pts: torch.Tensor) -> torch.Tensor:
    """ADD-style loss of the direct-parameter head: mean |R x + t − (R_gt x + t_gt)|.

    Args:
        R_pred, R_gt: (3, 3) model → camera; t_pred, t_gt: (3,) metres.
        model_pts: (N, 3) model points, metres, model frame.
    Returns:
        scalar tensor, metres.
    """
    diff = model_pts @ (R_pred - R_gt).T + (t_pred - t_gt)[None, :]
    return torch.linalg.vector_norm(diff, dim=1).mean()


def camera_facing_points(pts_m: np.ndarray, normals: np.ndarray, R_m2c: np.ndarray,
                         t_m2c: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` model surface points facing the camera, in the camera frame (Chamfer targets).

    A point faces the camera when its normal points towards the camera centre,
    ``(R n) · (0 − x_c) > 0``. Back-face culling only: self-occluded front faces of non-convex
    objects are kept (a renderer's visibility would remove them).

    Args:
        pts_m: (N, 3) model points, metres; normals: (N, 3) model-frame normals.
        R_m2c: (3, 3); t_m2c: (3,) metres.
        n: points to return (sampled with replacement if fewer face the camera).
        rng: numpy Generator.
    Returns:
        (n, 3) float64 metres, camera frame.
    """
    x_c = transform(pts_m, R_m2c, t_m2c)
    n_c = normals @ np.asarray(R_m2c).T
    facing = np.einsum("ij,ij->i", n_c, -x_c) > 0
    cand = x_c[facing] if facing.any() else x_c
    idx = rng.choice(len(cand), size=n, replace=len(cand) < n)
    return cand[idx]
