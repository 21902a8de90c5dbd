"""The per-object training losses of :class:`~sphpose_cli.model.network.PoseNet` (docs/network.md,
"Losses"): the rotation head's, the baseline's / parameter head's point loss, and the graph's
Chamfer and keypoint losses on the objects the graph stage ran on."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from sphpose_cli.model.centre_field import field_loss
from sphpose_cli.model.graph import (chamfer_distance, keypoint_offset_targets, kp_offset_l1_loss, params_to_pose,
                                     points_in_mask, pose_point_loss)
from sphpose_cli.model.symmetry import symmetric_targets


def total_loss(losses: dict, w) -> torch.Tensor:
    """The training loss: each term ``loss_<name>`` of ``losses`` times its weight ``w.w_<name>``
    (``cfg.loss``), summed in the dict's order."""
    terms = [getattr(w, "w_" + name[len("loss_"):]) * v for name, v in losses.items()]
    total = terms[0]
    for t in terms[1:]:
        total = total + t
    return total


def _np(x: torch.Tensor) -> np.ndarray:
    return x.detach().cpu().double().numpy()


def object_losses(net, out: dict, objs: list[dict], rng) -> dict:
    """Per-object losses. ``loss.sym_target`` ``canonical``/``orbit``: the rotation CE and the
    keypoint targets use the canonical member ``(R_c, t_c)`` of the GT pose's symmetry orbit
    (``model/symmetry.py``), ``orbit`` the CE over all of its cells; the Chamfer and
    parameter losses keep the GT pose (both are symmetric in the object's surface / ADD-S).
    With ``loss.w_trans`` > 0 and a baseline head, ``loss_trans`` is the L1 error of its
    translation, (|dx| + |dy| + |dz|) / diameter, averaged over the objects. With the centre
    field (``out["field"]``), ``loss_field`` is its offsets' L1 error to the GT centre. With the
    class head (``out["cls_logits"]``), ``loss_cls`` is its cross-entropy to the objects' classes."""
    m, w = net.cfg.model, net.cfg.loss
    dev, dt = out["boxes"].device, out["boxes"].dtype
    R_gt = torch.stack([torch.as_tensor(o["R"]) for o in objs]).to(dev, dt)
    t_gt = torch.stack([torch.as_tensor(o["t"]) for o in objs]).to(dev, dt)
    ci = out["cls"] - 1
    diam, sym, pts = net.diam[ci], net.sym[ci], net.loss_pts[ci]
    R_tg, t_tg, orbit = R_gt, t_gt, None
    if net.sym_groups is not None:
        R_tg, t_tg, orbit = symmetric_targets(out["R_ray"], R_gt, t_gt, ci, net.sym_groups, net.sym_members)
    res = {}
    if "cls_logits" in out:
        res["loss_cls"] = F.cross_entropy(out["cls_logits"], ci)
    if net.rot_head is not None:
        R_allo = out["R_ray"].transpose(1, 2) @ R_tg
        if orbit is None and w.sph_soft_sigma_deg <= 0:
            res["loss_sph"] = net.rot_head.loss(out["rot_out"], R_allo)
        else:
            res["loss_sph"] = net.rot_head.loss(out["rot_out"], R_allo, orbit, w.sph_soft_sigma_deg)
    params = []
    if net.baseline is not None:
        params.append(pose_point_loss(out["base_R"], out["base_t"], R_gt, t_gt, pts, sym, diam))
        if w.w_trans > 0:   # the baseline's translation on its own: L1 of the centre, diameters
            res["loss_trans"] = ((out["base_t"] - t_gt).abs().sum(-1) / diam).mean()
    if "field" in out:      # the centre field's offsets to the GT centre (ray frame, diameters)
        c_gt = (R_gt @ net.kp_model[ci, -1][:, :, None])[:, :, 0] + t_gt
        c_ray = (out["R_ray"].transpose(1, 2) @ c_gt[:, :, None])[:, :, 0]
        res["loss_field"] = field_loss(out["field"], out["field_pts"], out["field_ok"], c_ray, diam)
    if "heads" in out:
        # the graph stage ran on the first n objects (model.max_graph_instances)
        h, n = out["heads"], len(out["graphs"])
        objs, R_gt, t_gt, R_tg, t_tg = objs[:n], R_gt[:n], t_gt[:n], R_tg[:n], t_tg[:n]
        ci, diam, sym, pts = ci[:n], diam[:n], sym[:n], pts[:n]
        verts = h["vertices"]                                                             # (n, V, 3)
        tgt = np.stack([net.meta.visible_points(o["obj_id"], _np(R_gt[i]), _np(t_gt[i]), _np(out["K"][i]),
                                                 m.chamfer_points, rng) for i, o in enumerate(objs)])
        res["loss_cd"] = (chamfer_distance(verts, torch.as_tensor(tgt, device=dev, dtype=dt)) / diam).mean()
        kp_cam = net.kp_model[ci] @ R_tg.transpose(1, 2) + t_tg[:, None]                # (n, K+1, 3)
        kt = keypoint_offset_targets(verts, kp_cam) / diam[:, None, None, None]
        lab = np.stack([points_in_mask(uv, o["mask"]) for uv, o in zip(_np(h["uv"]), objs)])
        res["loss_kp"] = kp_offset_l1_loss(h["kp_offsets"], kt.clamp(-m.kp_clamp, m.kp_clamp),
                                           torch.as_tensor(lab, device=dev))
        if h["params"] is not None:
            params.append(pose_point_loss(*params_to_pose(h["params"], h["centre"]), R_gt, t_gt, pts, sym, diam))
    if params:
        res["loss_param"] = torch.stack(params).mean()
    return res
