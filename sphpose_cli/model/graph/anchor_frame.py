"""What the graph sees of its anchor (``model.graph_frame=coarse``; ours, issue #13 item 4).

With ``model.kp_anchor`` the graph predicts corrections of the coarse pose, but in the camera
frame its inputs hold the coarse rotation and not the coarse translation, and nothing tells a
vertex where the coarse-posed model surface lies: the anchor's error is not observable from the
inputs. Here each level-0 vertex (a depth-lifted surface point) is expressed in the coarse pose's
object frame and compared with the model surface there, the misfit an ICP step would read:

- ``p = R_coarseᵀ (x − t_coarse)``, the vertex in the coarse object frame;
- ``q − p``, the offset to its nearest model surface point ``q`` among those facing the camera
  under the anchor pose (back faces culled by the normals, where the model has them);
- ``(p − q) · n_q``, the signed point-to-plane distance (``n_q`` the model normal at ``q``; the
  distance ``|p − q|`` where the model has no normals),

all divided by the object's diameter. A rigid error of the anchor shows as a smooth field of
such offsets over the visible surface, for the GCN (and the global descriptor) to aggregate into
its residual. Measured (docs/network.md, "What the graph sees of its anchor"): in the CPU
budgets it does not learn to; the profiles keep ``camera``.
"""

from __future__ import annotations

import numpy as np
import torch

#: channels per vertex: p (3), q − p (3), point-to-plane (1)
ANCHOR_CHANNELS = 7


def anchor_frame_features(xyz: torch.Tensor, R: torch.Tensor, t: torch.Tensor, surf: torch.Tensor,
                          normals: torch.Tensor | None, diam: torch.Tensor) -> torch.Tensor:
    """Per-vertex misfit of the observed surface against the model under the anchor pose.

    Args:
        xyz: (N, V, 3) vertices, metres, camera frame.
        R: (N, 3, 3) ``R_m2c`` and t: (N, 3) ``t_m2c`` metres, the anchor (coarse) pose.
        surf: (N, M, 3) model surface points, metres, model frame; normals: (N, M, 3) unit
            outward normals there, or None.
        diam: (N,) object diameters, metres.
    Returns:
        (N, V, 7): ``p`` (3), ``q − p`` (3), the signed point-to-plane distance (1), in diameters.
    """
    p = torch.einsum("nji,nvj->nvi", R, xyz - t[:, None])                      # (N, V, 3) metres
    d = torch.cdist(p, surf)                                                   # (N, V, M)
    if normals is not None:
        # back-face culling under the anchor pose: a model point whose normal points away from
        # the camera (n · (q − c) > 0, c the camera centre in the model frame) cannot be seen, and
        # a front-face vertex displaced into the object would otherwise match the back face
        cam = torch.einsum("nji,nj->ni", R, -t)                                # (N, 3) model frame
        facing = ((surf - cam[:, None]) * normals).sum(-1) < 0                 # (N, M)
        d = d.masked_fill(~facing[:, None], float("inf"))
    idx = d.argmin(dim=2)                                                      # (N, V)
    q = torch.gather(surf, 1, idx[..., None].expand(-1, -1, 3))
    off = q - p
    if normals is not None:
        n_q = torch.gather(normals, 1, idx[..., None].expand(-1, -1, 3))
        plane = (-off * n_q).sum(-1, keepdim=True)
    else:
        plane = off.norm(dim=-1, keepdim=True)
    return torch.cat([p, off, plane], dim=-1) / diam[:, None, None]


def turn_residuals(kp_res: torch.Tensor, R: torch.Tensor) -> torch.Tensor:
    """Keypoint residuals predicted in the anchor's object frame, turned to the camera frame.

    Args:
        kp_res: (N, V, K+1, 3) residual offsets, object frame; R: (N, 3, 3) the anchor's ``R_m2c``.
    Returns:
        (N, V, K+1, 3) ``R · kp_res``, camera frame (same unit).
    """
    return torch.einsum("nij,nvkj->nvki", R, kp_res)


def anchor_pose(out: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """The anchor of the object stage's ``out`` (leading N), detached: ``R_coarse`` (N, 3, 3) and
    the centre field's translation with ``model.centre_field``, else the baseline head's (N, 3)
    metres. The graph corrects the coarse pose; it does not train it."""
    return out["R_coarse"].detach(), out.get("field_t", out["base_t"]).detach()


def anchor_misfit(out: dict, xyz: torch.Tensor, surf: torch.Tensor, normals: torch.Tensor | None,
                  diam: torch.Tensor) -> torch.Tensor:
    """:func:`anchor_frame_features` of N objects under their anchor (:func:`anchor_pose`).

    Args:
        out: the object stage's dict (``cls`` (N,) 1-based); xyz: (N, V, 3) vertices, metres,
            camera frame; surf (C, M, 3), normals (C, M, 3) or None: every class's model surface,
            metres, model frame; diam: (N,) metres.
    Returns:
        (N, V, 7) as :func:`anchor_frame_features`.
    """
    ci = out["cls"] - 1
    R, t = anchor_pose(out)
    return anchor_frame_features(xyz, R, t, surf[ci], None if normals is None else normals[ci], diam)


def anchored_offsets(heads: dict, kp_model: torch.Tensor, out: dict, diam: torch.Tensor,
                     turn: bool = False) -> torch.Tensor:
    """Keypoint offsets anchored on the coarse pose (``model.kp_anchor``): each vertex's offsets are
    the head's residual (turned by ``R_coarse`` when predicted in its object frame, ``turn``) plus
    the offsets from the vertex to ``R_coarse · kp_model + t_coarse`` (:func:`anchor_pose`).

    Args:
        heads: the graph head's dict (``vertices`` (N, V, 3) metres, ``kp_offsets`` (N, V, K+1, 3)
            diameters); kp_model: (N, K+1, 3) metres model frame; out: the object stage's dict;
            diam: (N,) metres.
    Returns:
        (N, V, K+1, 3) offsets, diameters, camera frame.
    """
    R, t = anchor_pose(out)
    kp_c = kp_model @ R.transpose(1, 2) + t[:, None]
    res = turn_residuals(heads["kp_offsets"], R) if turn else heads["kp_offsets"]
    return res + (kp_c[:, None] - heads["vertices"].detach()[:, :, None]) / diam[:, None, None, None]


def surface_tensors(meta, obj_ids: list[int]) -> dict[str, torch.Tensor | None]:
    """``surf_pts`` (C, M, 3) float32 metres, model frame, and ``surf_nrm`` (C, M, 3) unit normals
    (None when the dataset's models have none) of ``meta``'s objects ``obj_ids``, in that order."""
    pts = torch.tensor(np.stack([meta.model_points[i] for i in obj_ids]))
    nrm = None if meta.model_normals is None else torch.tensor(np.stack([meta.model_normals[i] for i in obj_ids]))
    return {"surf_pts": pts, "surf_nrm": nrm}
