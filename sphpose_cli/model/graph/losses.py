"""Per-object losses (paper §3.6), N objects at once: Chamfer on the deformed vertices, the
keypoint-offset L1 (PVN3D), and the ADD / ADD-S point loss of the direct-pose heads (the
baseline and the graph's parameter head).
"""

from __future__ import annotations

import torch
from scipy.spatial import cKDTree


def _nn_index(query: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """Index into ``ref`` (M, 3) of the nearest point of each ``query`` (N, 3) row (KD-tree)."""
    tree = cKDTree(ref.detach().cpu().double().numpy())
    _, idx = tree.query(query.detach().cpu().double().numpy(), k=1)
    return torch.as_tensor(idx, dtype=torch.int64, device=query.device)


def chamfer_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Symmetric Chamfer distance with L2 (not squared) distances (paper eq. "ave_Chamfer").

    ``d_CD(A, B) = mean_a min_b |a − b| + mean_b min_a |a − b|``. Nearest neighbours come from
    ``scipy.spatial.cKDTree`` (no P×M matrix); the distances are recomputed in torch on the
    gathered pairs, so gradients reach both sets (the argmin is piecewise constant).

    Args:
        a: (..., P, 3) float tensor, e.g. predicted vertices, metres.
        b: (..., M, 3) float tensor, e.g. ground-truth camera-facing surface points, metres;
            the same leading (N objects) dimensions as ``a``; one KD-tree per object.
    Returns:
        (...) tensor, metres (a scalar for one object).
    """
    if a.dim() > 2:
        lead = a.shape[:-2]
        d = [chamfer_distance(x, y) for x, y in zip(a.reshape(-1, *a.shape[-2:]), b.reshape(-1, *b.shape[-2:]))]
        return torch.stack(d).reshape(lead)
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
        vertices: (..., V, 3) metres camera frame (detached here: the target does not move them).
        kp_cam: (..., K+1, 3) ground-truth keypoints in the camera frame, metres.
    Returns:
        (..., V, K+1, 3) metres.
    """
    return kp_cam[..., None, :, :] - vertices.detach()[..., :, None, :]


def kp_offset_l1_loss(pred: torch.Tensor, target: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """PVN3D's ``of_l1_loss`` (normalize=True, reduce=True) for N objects (paper eq. "L1_loss").

    Per object and keypoint k: ``Σ_{v,xyz} w_v |pred − target| / (Σ_{v,xyz} w_v + 1e-3)`` with w
    the foreground label (the 1e-3 keeps an object without foreground vertices at 0, not 0/0),
    then the mean over keypoints and objects: the mean absolute coordinate error over
    foreground vertices.

    Args:
        pred, target: (N, V, K+1, 3) offsets (metres, or diameters for both).
        labels: (N, V) bool foreground vertices (on the object's mask).
    Returns:
        scalar tensor, the unit of ``pred``.
    """
    w = labels.to(pred.dtype)[:, :, None, None].expand_as(pred)
    num = (w * (pred - target).abs()).sum(dim=(1, 3))
    den = w.sum(dim=(1, 3)) + 1e-3
    return (num / den).mean()


def pose_point_loss(R: torch.Tensor, t: torch.Tensor, R_gt: torch.Tensor, t_gt: torch.Tensor,
                    pts: torch.Tensor, symmetric: torch.Tensor, diam: torch.Tensor) -> torch.Tensor:
    """ADD (ADD-S for symmetric objects) between predicted and GT poses, in diameters, mean.

    Args:
        R, R_gt: (N, 3, 3) R_m2c; t, t_gt: (N, 3) metres; pts: (N, M, 3) model points, metres,
        model frame; symmetric: (N,) bool; diam: (N,) metres.
    Returns:
        scalar: mean over objects of mean_x |R x + t − (R_gt x + t_gt)| / diameter (ADD), or of
        mean_x min_y |R x + t − (R_gt y + t_gt)| / diameter (ADD-S, predicted → GT points).
    """
    p = pts @ R.transpose(1, 2) + t[:, None]
    g = pts @ R_gt.transpose(1, 2) + t_gt[:, None]
    add = (p - g).norm(dim=-1).mean(1)
    if bool(symmetric.any()):
        s = symmetric.nonzero().flatten()
        adds = torch.cdist(p[s], g[s]).amin(dim=2).mean(1)
        add = add.index_put((s,), adds)
    return (add / diam).mean()
